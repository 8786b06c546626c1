kinetrack_test(xbus_codec_test SOURCES xbus_codec_test.cpp DEPS kinetrack_xbus)
kinetrack_test(xbus_driver_test SOURCES xbus_driver_test.cpp DEPS kinetrack_xbus kinetrack_io)

# libFuzzer run of the Xbus decoder and MTData2 parser (tests/fuzz/README.md).
add_test(NAME fuzz.xbus COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} xbus 150000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_xbus
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_xbus.cpp ${PROJECT_SOURCE_DIR}/devices/xbus/xbus_codec.cpp)
set_tests_properties(fuzz.xbus PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)

# The CLI test runs `kinetrack emulate xbus` when the CLI is built (it skips otherwise).
if(TARGET kinetrack)
  target_compile_definitions(xbus_driver_test PRIVATE KINETRACK_CLI="$<TARGET_FILE:kinetrack>")
endif()
