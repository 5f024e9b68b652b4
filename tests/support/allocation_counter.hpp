// Counts heap allocations (malloc, calloc, realloc, operator new) made by this
// thread's code between construction and destruction of a scope, so that tests
// can assert that solvers and generated functions never allocate.
// Linking nmpc_test_support replaces the global allocation functions (under
// AddressSanitizer: installs the sanitizer's allocation hook instead).
#pragma once

#include <cstddef>

namespace nmpc::test {

class AllocationScope {
 public:
  AllocationScope();
  ~AllocationScope();
  AllocationScope(const AllocationScope&) = delete;
  AllocationScope& operator=(const AllocationScope&) = delete;
  // Allocations counted since construction.
  std::size_t count() const;

 private:
  std::size_t start_;
};

}  // namespace nmpc::test
