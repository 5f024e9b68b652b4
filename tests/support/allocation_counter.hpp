// The tests' one heap allocation counter: counts the allocations this thread
// makes while an AllocationScope lives, so that tests can assert that solvers,
// generated functions and C APIs never allocate.
//
// Linking nmpc_test_support (tests/CMakeLists.txt) replaces every allocation
// entry point: malloc, calloc, realloc, memalign, posix_memalign, aligned_alloc,
// valloc, pvalloc and every operator new and new[] (plain, nothrow,
// std::align_val_t, std::align_val_t with nothrow; an over-aligned Eigen object
// under -march=native takes the aligned forms). Under AddressSanitizer the
// sanitizer's allocation hook counts instead; it sees every one of them too.
// tests/support/test_allocation_counter.cpp checks each entry point.
//
// Preconditions and scope:
//  * Per thread: a scope counts the allocations of its own thread (its callees
//    in glibc and libstdc++ included), never another thread's.
//  * Scopes nest; each counts from its own construction.
//  * A free, delete or a realloc to size 0 is not an allocation; a realloc
//    that returns memory is one, moved or not.
//
// Eigen's own guard (EIGEN_RUNTIME_NO_MALLOC): in a translation unit that
// defines EIGEN_RUNTIME_NO_MALLOC before it includes Eigen, EigenNoMallocScope
// is an AllocationScope that also forbids Eigen's heap allocations while it
// lives (Eigen::internal::set_is_malloc_allowed(false)), so that a failure
// names the allocating line. Preconditions: every translation unit of the
// executable that includes Eigen defines the macro (it changes Eigen's inline
// allocation functions); Eigen checks the flag with eigen_assert, which NDEBUG
// compiles out, so the translation unit also undefines NDEBUG before its first
// include (as test_no_allocation.cpp does); the flag is one per process, not
// per thread. The counter catches the same allocations either way.
#pragma once

#include <cstddef>

#if defined(EIGEN_RUNTIME_NO_MALLOC)
#include <Eigen/Core>
#endif

namespace nmpc::test {

class AllocationScope {
 public:
  AllocationScope();
  AllocationScope(const AllocationScope&) = delete;
  AllocationScope& operator=(const AllocationScope&) = delete;
  // Allocations of this thread since construction.
  std::size_t count() const;

 private:
  std::size_t start_;
};

#if defined(EIGEN_RUNTIME_NO_MALLOC)
class EigenNoMallocScope : public AllocationScope {
 public:
  EigenNoMallocScope() : was_allowed_(Eigen::internal::is_malloc_allowed()) {
    Eigen::internal::set_is_malloc_allowed(false);
  }
  ~EigenNoMallocScope() { Eigen::internal::set_is_malloc_allowed(was_allowed_); }

 private:
  bool was_allowed_;
};
#endif

}  // namespace nmpc::test
