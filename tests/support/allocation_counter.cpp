#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

#if defined(__SANITIZE_ADDRESS__)
#define NMPC_SANITIZER_ALLOCATOR 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define NMPC_SANITIZER_ALLOCATOR 1
#endif
#endif

namespace {
std::atomic<std::size_t> g_allocations{0};
thread_local int g_active_scopes = 0;
void note() {
  if (g_active_scopes > 0) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

#if defined(NMPC_SANITIZER_ALLOCATOR)
// Under AddressSanitizer (the asan preset) the sanitizer's allocator must serve
// every allocation: a replacement forwarding to glibc would hide heap errors
// from it and crash on memory one of its interceptors allocated (strdup, ...)
// and the replacement's free then hands to glibc. The sanitizer calls a hook
// on every allocation it serves instead (malloc family and operator new alike).
// Declared here: GCC ships no <sanitizer/allocator_interface.h>.
extern "C" int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void*, std::size_t),
                                                         void (*free_hook)(const volatile void*));
namespace {
void on_malloc(const volatile void*, std::size_t) { note(); }
void on_free(const volatile void*) {}  // the sanitizer installs no hook pair without one
const int g_hooks_installed = [] {
  if (__sanitizer_install_malloc_and_free_hooks(on_malloc, on_free) == 0) std::abort();  // counting nothing
  return 1;
}();
}  // namespace
#else
// The replacements below forward to glibc's own functions (glibc_allocation.hpp:
// replaced in dynamic executables, wrapped by the link in static ones).
#include "glibc_allocation.hpp"

extern "C" void* NMPC_REPLACE(malloc)(std::size_t n) {
  note();
  return NMPC_GLIBC(malloc)(n);
}
extern "C" void* NMPC_REPLACE(calloc)(std::size_t n, std::size_t size) {
  note();
  return NMPC_GLIBC(calloc)(n, size);
}
extern "C" void* NMPC_REPLACE(realloc)(void* p, std::size_t n) {
  note();
  return NMPC_GLIBC(realloc)(p, n);
}
extern "C" void NMPC_REPLACE(free)(void* p) { NMPC_GLIBC(free)(p); }

void* operator new(std::size_t n) {
  note();
  if (void* p = NMPC_GLIBC(malloc)(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, std::size_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, std::size_t) noexcept { NMPC_GLIBC(free)(p); }
#endif

namespace nmpc::test {

AllocationScope::AllocationScope() : start_(g_allocations.load()) { ++g_active_scopes; }
AllocationScope::~AllocationScope() { --g_active_scopes; }
std::size_t AllocationScope::count() const { return g_allocations.load() - start_; }

}  // namespace nmpc::test
