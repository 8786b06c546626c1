# io/stream: the MXTP codec, the position input, the conversions, loopback UDP/TCP end to end, the CLI over
# loopback, and short libFuzzer runs of the two byte-level decoders.
kinetrack_test(stream_test
  SOURCES mxtp_test.cpp position_input_test.cpp mxtp_convert_test.cpp network_test.cpp corruption_test.cpp
          position_playback_test.cpp
  DEPS kinetrack_stream kinetrack_transport kinetrack_io kinetrack_models)

# stream + listen over loopback through the CLI (needs the kinetrack binary).
if(TARGET kinetrack)
  add_test(NAME cli.stream_listen
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_stream_test.sh $<TARGET_FILE:kinetrack> ${PROJECT_SOURCE_DIR})
  set_tests_properties(cli.stream_listen PROPERTIES TIMEOUT 120)
endif()

# libFuzzer harnesses (tests/fuzz/README.md): 10 s each from the seed corpora.
add_test(NAME fuzz.mxtp COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} mxtp 60000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_mxtp
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_mxtp.cpp ${PROJECT_SOURCE_DIR}/io/stream/mxtp.cpp)
set_tests_properties(fuzz.mxtp PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
add_test(NAME fuzz.position_input COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} position_input 400000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_position_input
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_position_input.cpp ${PROJECT_SOURCE_DIR}/io/stream/position_input.cpp
         ${PROJECT_SOURCE_DIR}/engine/math/frames.cpp ${PROJECT_SOURCE_DIR}/engine/math/so3.cpp -- -lz)
set_tests_properties(fuzz.position_input PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
