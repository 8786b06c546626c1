kinetrack_test(uwb_devices_test SOURCES dwm1001_test.cpp dwm1001_playback_test.cpp dwm1001_emulator_test.cpp
               DEPS kinetrack_uwb kinetrack_transport kinetrack_io)

add_test(NAME fuzz.dwm1001 COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} dwm1001 150000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_dwm1001
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_dwm1001.cpp ${PROJECT_SOURCE_DIR}/devices/uwb/dwm1001.cpp)
set_tests_properties(fuzz.dwm1001 PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
