#pragma once
// Heap-allocation counting for the benchmark programs (optional, KINETRACK_BENCH_COUNT_ALLOCS, default ON):
// alloc_count.cpp interposes malloc/calloc/realloc over glibc's (operator new alone would miss Eigen, which
// allocates through std::malloc) and counts every call. The benchmarks are single-threaded; the counter is not
// atomic. Without the option, alloc_counting() is false and alloc_count() stays 0.
#include <cstdint>

namespace kt::bench {
bool alloc_counting();
std::uint64_t alloc_count();
}  // namespace kt::bench
