kinetrack_test(mvnx_test SOURCES mvnx_test.cpp DEPS kinetrack_mvnx kinetrack_models pugixml::pugixml)

# Well-formedness of an MVNX export checked by libxml2's xmllint (skipped with 77 when xmllint is absent).
add_executable(mvnx_sample_writer mvnx_sample_writer.cpp)
target_link_libraries(mvnx_sample_writer PRIVATE kinetrack_mvnx)
kinetrack_warnings(mvnx_sample_writer)
add_test(NAME mvnx_xmllint
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/xmllint_check.sh $<TARGET_FILE:mvnx_sample_writer>
                 ${CMAKE_CURRENT_BINARY_DIR}/mvnx_xmllint_sample.mvnx)
set_tests_properties(mvnx_xmllint PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)

# libFuzzer run of the MVNX reader (tests/fuzz/README.md): the harness and io/mvnx/mvnx.cpp are instrumented, the
# model/io libraries it needs link from the build.
add_test(NAME fuzz.mvnx COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh ${PROJECT_SOURCE_DIR}
         ${PROJECT_BINARY_DIR} mvnx 60000 ${CMAKE_CURRENT_SOURCE_DIR}/corpus_mvnx
         ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_mvnx.cpp ${PROJECT_SOURCE_DIR}/io/mvnx/mvnx.cpp ${PROJECT_SOURCE_DIR}/io/csv.cpp
         -- $<TARGET_FILE:kinetrack_io> $<TARGET_FILE:kinetrack_models> $<TARGET_FILE:kinetrack_config>
         $<TARGET_FILE:kinetrack_time> -lpugixml -lfmt -lyaml-cpp -lz)
set_tests_properties(fuzz.mvnx PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
