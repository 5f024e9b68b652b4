// Replacing glibc's allocation functions to count them, in dynamic and in static
// executables (allocation_counter.cpp, tests/engine/test_ocp_qp_ipm.cpp).
//
// Dynamic executables (host builds): a malloc (calloc, realloc, free, memalign...)
// defined in the executable replaces glibc's for everyone, glibc and libstdc++
// included, and forwards to glibc's own entry point __libc_malloc.
// Static executables (the aarch64 build): libc.a defines malloc and __libc_malloc
// in one object, so a second malloc is a duplicate definition. The link wraps
// glibc's functions instead (ld --wrap=malloc etc., NMPC_WRAP_GLIBC_ALLOCATION,
// both set in the CMakeLists that builds the replacement): every reference to
// malloc, glibc's and libstdc++'s included, goes to __wrap_malloc, and
// __real_malloc is glibc's. The same calls are counted either way.
//
// NMPC_REPLACE(malloc) names the replacement, NMPC_GLIBC(malloc) glibc's original.
#pragma once

#include <cstddef>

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
void NMPC_GLIBC(free)(void*);
}
