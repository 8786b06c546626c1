cmake_minimum_required(VERSION 3.25)
project(kinetrack VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Full-body inertial motion capture and aided navigation engine")

# Release by default: the engine is numerical code and a Debug build is ~20x slower.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)  # later: aiding plugins load as shared libraries

find_program(KINETRACK_CCACHE ccache)
if(KINETRACK_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${KINETRACK_CCACHE})
  message(STATUS "kinetrack: using ccache (${KINETRACK_CCACHE})")
endif()

option(KINETRACK_BUILD_TESTS "Build the unit tests" ON)
option(KINETRACK_BUILD_BENCH "Build the Google Benchmark programs" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(KinetrackDependencies)
include(KinetrackTarget)

if(KINETRACK_BUILD_TESTS)
  enable_testing()
endif()

add_subdirectory(engine)
add_subdirectory(config)
add_subdirectory(models)
add_subdirectory(io)
add_subdirectory(sim)
add_subdirectory(sim/errors)
add_subdirectory(sim/suit)
add_subdirectory(sim/aiding)
add_subdirectory(eval)
# Formats, streaming, devices and navigation (issues 5-7): one folder each, each with its own CMakeLists.txt.
foreach(dir io/c3d io/mvnx io/export io/stream devices aiding engine/zupt engine/nav engine/pipeline)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
add_subdirectory(apps)
add_subdirectory(examples)

if(KINETRACK_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(KINETRACK_BUILD_BENCH)
  add_subdirectory(bench)
endif()
