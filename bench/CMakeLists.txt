# Google Benchmark programs (not run as tests): ns per sample of the orientation engine, and predict/update cost of
# the generic ESKF core at full-body sizes. Run: build/bench/kinetrack_bench --benchmark_min_time=0.5
option(KINETRACK_BENCH_COUNT_ALLOCS
       "kinetrack_bench: count heap allocations (interposes malloc/calloc/realloc) and report them per sample/iteration"
       ON)

# Heap-allocation counting (alloc_count.h), shared by the programs that report allocations.
add_library(kinetrack_bench_alloc OBJECT alloc_count.cpp)
if(KINETRACK_BENCH_COUNT_ALLOCS)
  target_compile_definitions(kinetrack_bench_alloc PRIVATE KINETRACK_BENCH_COUNT_ALLOCS)
endif()
target_include_directories(kinetrack_bench_alloc PRIVATE ${PROJECT_SOURCE_DIR})
kinetrack_warnings(kinetrack_bench_alloc)

add_executable(kinetrack_bench ahrs_bench.cpp eskf_bench.cpp recording_bench.cpp $<TARGET_OBJECTS:kinetrack_bench_alloc>)
target_link_libraries(kinetrack_bench PRIVATE kinetrack_ahrs kinetrack_io benchmark::benchmark benchmark::benchmark_main)
target_compile_definitions(kinetrack_bench PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(KINETRACK_BENCH_COUNT_ALLOCS)
  target_compile_definitions(kinetrack_bench PRIVATE KINETRACK_BENCH_COUNT_ALLOCS)
endif()
kinetrack_warnings(kinetrack_bench)

# Throughput of the full-body engine per suit size (issue 4's speed target: >= 100x real time for 17 sensors at
# 120 Hz on one core) and the split of a frame into filter, outputs and contacts. docs/performance.md.
# Run: build/bench/kinetrack_body_bench
add_executable(kinetrack_body_bench body_bench.cpp)
target_link_libraries(kinetrack_body_bench PRIVATE kinetrack_body kinetrack_simulation kinetrack_sim_suit
                                                   benchmark::benchmark)
target_compile_definitions(kinetrack_body_bench PRIVATE KINETRACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
kinetrack_warnings(kinetrack_body_bench)

# The UWB module's cost per epoch, ranges and TDoA, and a fixed pass's fingerprint (bit-identity across builds).
# docs/aiding_plugins.md. Run: build/bench/kinetrack_uwb_bench --benchmark_min_time=1
add_executable(kinetrack_uwb_bench uwb_bench.cpp $<TARGET_OBJECTS:kinetrack_bench_alloc>)
target_link_libraries(kinetrack_uwb_bench PRIVATE kinetrack_aiding kinetrack_nav benchmark::benchmark)
kinetrack_warnings(kinetrack_uwb_bench)
