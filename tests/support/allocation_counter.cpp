#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

// glibc's own entry points, so that the replacements below can forward to them.
extern "C" void* __libc_malloc(std::size_t);
extern "C" void* __libc_calloc(std::size_t, std::size_t);
extern "C" void* __libc_realloc(void*, std::size_t);
extern "C" void __libc_free(void*);

namespace {
std::atomic<std::size_t> g_allocations{0};
thread_local int g_active_scopes = 0;
void note() {
  if (g_active_scopes > 0) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

extern "C" void* malloc(std::size_t n) {
  note();
  return __libc_malloc(n);
}
extern "C" void* calloc(std::size_t n, std::size_t size) {
  note();
  return __libc_calloc(n, size);
}
extern "C" void* realloc(void* p, std::size_t n) {
  note();
  return __libc_realloc(p, n);
}
extern "C" void free(void* p) { __libc_free(p); }

void* operator new(std::size_t n) {
  note();
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }

namespace nmpc::test {

AllocationScope::AllocationScope() : start_(g_allocations.load()) { ++g_active_scopes; }
AllocationScope::~AllocationScope() { --g_active_scopes; }
std::size_t AllocationScope::count() const { return g_allocations.load() - start_; }

}  // namespace nmpc::test
