#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

// The replacements below forward to glibc's own functions (glibc_allocation.hpp:
// replaced in dynamic executables, wrapped by the link in static ones).
#include "glibc_allocation.hpp"

namespace {
std::atomic<std::size_t> g_allocations{0};
thread_local int g_active_scopes = 0;
void note() {
  if (g_active_scopes > 0) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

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

namespace nmpc::test {

AllocationScope::AllocationScope() : start_(g_allocations.load()) { ++g_active_scopes; }
AllocationScope::~AllocationScope() { --g_active_scopes; }
std::size_t AllocationScope::count() const { return g_allocations.load() - start_; }

}  // namespace nmpc::test
