#include "bench/alloc_count.h"

#include <cstddef>

#ifdef KINETRACK_BENCH_COUNT_ALLOCS
extern "C" {
void* __libc_malloc(std::size_t) noexcept;
void* __libc_calloc(std::size_t, std::size_t) noexcept;
void* __libc_realloc(void*, std::size_t) noexcept;
}
namespace {
std::uint64_t g_allocs = 0;  // the benchmarks are single-threaded
}
extern "C" void* malloc(std::size_t n) noexcept {
  ++g_allocs;
  return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t n, std::size_t size) noexcept {
  ++g_allocs;
  return __libc_calloc(n, size);
}
extern "C" void* realloc(void* p, std::size_t n) noexcept {
  ++g_allocs;
  return __libc_realloc(p, n);
}
namespace kt::bench {
bool alloc_counting() { return true; }
std::uint64_t alloc_count() { return g_allocs; }
}  // namespace kt::bench
#else
namespace kt::bench {
bool alloc_counting() { return false; }
std::uint64_t alloc_count() { return 0; }
}  // namespace kt::bench
#endif
