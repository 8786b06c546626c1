kinetrack_test(gnss_devices_test SOURCES nmea_test.cpp ubx_test.cpp gnss_playback_test.cpp
               DEPS kinetrack_gnss_devices kinetrack_io)

# libFuzzer runs of the byte-level parsers (tests/fuzz/README.md).
foreach(parser_runs nmea:40000 ubx:250000)
  string(REPLACE ":" ";" pr ${parser_runs})
  list(GET pr 0 parser)
  list(GET pr 1 runs)
  add_test(NAME fuzz.${parser} COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
           ${PROJECT_BINARY_DIR} ${parser} ${runs} ${CMAKE_CURRENT_SOURCE_DIR}/corpus_${parser}
           ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${parser}.cpp ${PROJECT_SOURCE_DIR}/devices/gnss/${parser}.cpp
           ${PROJECT_SOURCE_DIR}/devices/gnss/gnss_fix.cpp)
  set_tests_properties(fuzz.${parser} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
endforeach()
