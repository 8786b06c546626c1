kinetrack_test(c3d_test SOURCES c3d_test.cpp c3d_export_test.cpp DEPS kinetrack_c3d kinetrack_models)

# libFuzzer run of the C3D reader (tests/fuzz/README.md), seeds: small files of every processor and storage format.
add_test(NAME fuzz.c3d COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} c3d 20000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_c3d
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_c3d.cpp ${PROJECT_SOURCE_DIR}/io/c3d/c3d_reader.cpp
         ${PROJECT_SOURCE_DIR}/io/c3d/c3d_file.cpp ${PROJECT_SOURCE_DIR}/io/csv.cpp -- -lfmt)
set_tests_properties(fuzz.c3d PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
