kinetrack_test(can_test SOURCES can_test.cpp can_emulator_test.cpp DEPS kinetrack_can kinetrack_io)

# libFuzzer run of the CAN wire form and the MTi / insole CAN decoders (tests/fuzz/README.md).
add_test(NAME fuzz.can COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} can 100000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_can
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_can.cpp ${PROJECT_SOURCE_DIR}/devices/can/can_frame.cpp
         ${PROJECT_SOURCE_DIR}/devices/can/mti_can.cpp ${PROJECT_SOURCE_DIR}/devices/can/insole_can.cpp)
set_tests_properties(fuzz.can PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
