#include "allocation_counter.hpp"

#include <cerrno>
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
// Per thread, and trivially initialised: an allocation function may run on a
// thread before any constructor would have (and TLS of the executable itself
// needs no allocation to reach).
thread_local std::size_t t_allocations = 0;
void note() { ++t_allocations; }
}  // namespace

#if defined(NMPC_SANITIZER_ALLOCATOR)
// Under AddressSanitizer (the asan and fuzz presets) the sanitizer's allocator
// must serve every allocation: a replacement forwarding to glibc would hide
// heap errors from it and crash on memory one of its interceptors allocated
// (strdup, ...) and the replacement's free then hands to glibc. The sanitizer
// calls a hook on every allocation it serves instead: the malloc family,
// memalign, posix_memalign, aligned_alloc, valloc, pvalloc and every operator
// new all end in its one Allocate(). Declared here: GCC ships no
// <sanitizer/allocator_interface.h>.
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
// Replacing glibc's allocation functions, in dynamic and in static executables.
//
// Dynamic executables (host builds): a malloc (calloc, memalign, ...) defined
// in the executable replaces glibc's for everyone, glibc and libstdc++
// included, and forwards to glibc's own entry point __libc_malloc.
// Static executables (the aarch64 build): libc.a defines malloc and
// __libc_malloc in one object, so a second malloc is a duplicate definition.
// The link wraps glibc's functions instead (ld --wrap=malloc etc. and
// NMPC_WRAP_GLIBC_ALLOCATION, both set in tests/CMakeLists.txt): every
// reference to malloc, glibc's and libstdc++'s included, goes to __wrap_malloc,
// and __real_malloc is glibc's. The same calls are counted either way.
// NMPC_REPLACE(malloc) names the replacement, NMPC_GLIBC(malloc) glibc's original.
#if defined(NMPC_WRAP_GLIBC_ALLOCATION)
#define NMPC_REPLACE(name) __wrap_##name
#define NMPC_GLIBC(name) __real_##name
#else
#define NMPC_REPLACE(name) name
#define NMPC_GLIBC(name) __libc_##name
#endif

extern "C" {
void* NMPC_GLIBC(malloc)(std::size_t);
void* NMPC_GLIBC(calloc)(std::size_t, std::size_t);
void* NMPC_GLIBC(realloc)(void*, std::size_t);
void* NMPC_GLIBC(memalign)(std::size_t, std::size_t);
void* NMPC_GLIBC(valloc)(std::size_t);
void* NMPC_GLIBC(pvalloc)(std::size_t);
void NMPC_GLIBC(free)(void*);
}

namespace {
bool power_of_two(std::size_t a) { return a != 0 && (a & (a - 1)) == 0; }
}  // namespace

// glibc exports no __libc_posix_memalign or __libc_aligned_alloc: both are
// memalign with the argument checks of their own specification.
extern "C" {
void* NMPC_REPLACE(malloc)(std::size_t n) {
  note();
  return NMPC_GLIBC(malloc)(n);
}
void* NMPC_REPLACE(calloc)(std::size_t n, std::size_t size) {
  note();
  return NMPC_GLIBC(calloc)(n, size);
}
void* NMPC_REPLACE(realloc)(void* p, std::size_t n) {
  if (p == nullptr || n != 0) note();  // realloc(p, 0) frees p
  return NMPC_GLIBC(realloc)(p, n);
}
void* NMPC_REPLACE(memalign)(std::size_t alignment, std::size_t n) {
  note();
  return NMPC_GLIBC(memalign)(alignment, n);
}
int NMPC_REPLACE(posix_memalign)(void** p, std::size_t alignment, std::size_t n) {
  if (!power_of_two(alignment) || alignment % sizeof(void*) != 0) return EINVAL;
  note();
  void* q = NMPC_GLIBC(memalign)(alignment, n);
  if (q == nullptr) return ENOMEM;
  *p = q;
  return 0;
}
void* NMPC_REPLACE(aligned_alloc)(std::size_t alignment, std::size_t n) {
  if (!power_of_two(alignment)) {
    errno = EINVAL;
    return nullptr;
  }
  note();
  return NMPC_GLIBC(memalign)(alignment, n);
}
void* NMPC_REPLACE(valloc)(std::size_t n) {
  note();
  return NMPC_GLIBC(valloc)(n);
}
void* NMPC_REPLACE(pvalloc)(std::size_t n) {
  note();
  return NMPC_GLIBC(pvalloc)(n);
}
void NMPC_REPLACE(free)(void* p) { NMPC_GLIBC(free)(p); }
}  // extern "C"

// Every operator new counts once and takes glibc's memory directly (not
// through the malloc above, which would count it twice); every operator delete
// returns it to glibc's free.
namespace {
void* glibc_allocate(std::size_t n, std::size_t alignment) noexcept {
  if (n == 0) n = 1;  // a distinct pointer for every new of size 0
  return alignment <= __STDCPP_DEFAULT_NEW_ALIGNMENT__ ? NMPC_GLIBC(malloc)(n) : NMPC_GLIBC(memalign)(alignment, n);
}
// What the standard asks of a throwing operator new: call the new handler
// until the allocation succeeds, bad_alloc without one.
void* counted_new(std::size_t n, std::size_t alignment) {
  note();
  for (;;) {
    if (void* p = glibc_allocate(n, alignment)) return p;
    const std::new_handler handler = std::get_new_handler();
    if (handler == nullptr) throw std::bad_alloc();
    handler();
  }
}
void* counted_new_nothrow(std::size_t n, std::size_t alignment) noexcept {
  try {
    return counted_new(n, alignment);
  } catch (...) {
    return nullptr;
  }
}
std::size_t alignment_of(std::align_val_t a) { return static_cast<std::size_t>(a); }
}  // namespace

void* operator new(std::size_t n) { return counted_new(n, 0); }
void* operator new[](std::size_t n) { return counted_new(n, 0); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept { return counted_new_nothrow(n, 0); }
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept { return counted_new_nothrow(n, 0); }
void* operator new(std::size_t n, std::align_val_t a) { return counted_new(n, alignment_of(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_new(n, alignment_of(a)); }
void* operator new(std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_new_nothrow(n, alignment_of(a));
}
void* operator new[](std::size_t n, std::align_val_t a, const std::nothrow_t&) noexcept {
  return counted_new_nothrow(n, alignment_of(a));
}
void operator delete(void* p) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, std::size_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, std::size_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, const std::nothrow_t&) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, std::align_val_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, std::align_val_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { NMPC_GLIBC(free)(p); }
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { NMPC_GLIBC(free)(p); }
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { NMPC_GLIBC(free)(p); }
#endif

namespace nmpc::test {

AllocationScope::AllocationScope() : start_(t_allocations) {}
std::size_t AllocationScope::count() const { return t_allocations - start_; }

}  // namespace nmpc::test
