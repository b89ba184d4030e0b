// The malloc interposer behind malloc_count.h (one per test program).
#include "malloc_count.h"

#include <atomic>
#include <cstddef>

namespace {
std::atomic<bool> counting{false};
std::atomic<long> allocations{0};
}  // namespace

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define VASCULAB_COUNTS_MALLOC 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define VASCULAB_COUNTS_MALLOC 0
#endif
#endif
#ifndef VASCULAB_COUNTS_MALLOC
#define VASCULAB_COUNTS_MALLOC 1
extern "C" void* __libc_malloc(std::size_t size);
extern "C" void* __libc_calloc(std::size_t count, std::size_t size);
extern "C" void* __libc_realloc(void* p, std::size_t size);
namespace {
void count_one() {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace
// (gcc turns malloc + memset 0 into calloc, so calloc and realloc are counted too)
extern "C" void* malloc(std::size_t size) noexcept {
  count_one();
  return __libc_malloc(size);
}
extern "C" void* calloc(std::size_t count, std::size_t size) noexcept {
  count_one();
  return __libc_calloc(count, size);
}
extern "C" void* realloc(void* p, std::size_t size) noexcept {
  count_one();
  return __libc_realloc(p, size);
}
#endif

namespace vasculab::test {

bool malloc_counting_available() { return VASCULAB_COUNTS_MALLOC != 0; }

void start_counting_mallocs() {
  allocations = 0;
  counting = true;
}

long stop_counting_mallocs() {
  counting = false;
  return allocations.load();
}

}  // namespace vasculab::test
