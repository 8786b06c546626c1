# Terminal UI pieces of the CLI (the progress bar), a library so that they are unit-tested.
kinetrack_library(kinetrack_cli SOURCES progress_bar.cpp DEPS fmt::fmt)

configure_file(version.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/apps/version.h @ONLY)
add_executable(kinetrack main.cpp app_config.cpp cmd_orient.cpp cmd_evaluate.cpp cmd_config.cpp cmd_info.cpp
               cmd_import.cpp cmd_simulate.cpp cmd_process.cpp)
target_include_directories(kinetrack PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated ${PROJECT_SOURCE_DIR})
target_compile_definitions(kinetrack PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(kinetrack PRIVATE kinetrack_cli kinetrack_simulation kinetrack_body kinetrack_ahrs kinetrack_io kinetrack_eval kinetrack_config
                      CLI11::CLI11 spdlog::spdlog fmt::fmt)
kinetrack_warnings(kinetrack)
