// The allocation counter itself (allocation_counter.hpp): every entry point it
// replaces is counted once per call, releases are not, a region that allocates
// nothing counts zero, other threads are not counted, and Eigen's guard fires.
// Without these, an EXPECT_EQ(scope.count(), 0u) elsewhere could not fail.

// Eigen's guard (EigenNoMallocScope) reports through eigen_assert: on in this
// file whatever the build type.
#undef NDEBUG
#define EIGEN_RUNTIME_NO_MALLOC

#include "allocation_counter.hpp"

#include <gtest/gtest.h>

#include <Eigen/Core>

#include <malloc.h>

#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <new>
#include <thread>

namespace {

using nmpc::test::AllocationScope;

// Called through a volatile pointer, an allocation function is an opaque call:
// the compiler may not drop a malloc/free pair or a new/delete pair it sees
// through (GCC does at -O2).
template <class F>
F* opaque(F* f) {
  F* volatile p = f;
  return p;
}

constexpr std::size_t kAlign = 64;  // above __STDCPP_DEFAULT_NEW_ALIGNMENT__ (16)

bool aligned(const void* p, std::size_t a) { return reinterpret_cast<std::uintptr_t>(p) % a == 0; }

// Runs allocate() (which returns the memory) and release(memory) in a scope:
// the allocation counts one, the release none. (Read before any EXPECT: a
// failure message allocates.)
template <class Allocate, class Release>
void expect_one_allocation(const char* what, Allocate allocate, Release release, std::size_t alignment = 1) {
  AllocationScope scope;
  void* p = allocate();
  const std::size_t allocated = scope.count();
  const bool is_aligned = aligned(p, alignment);
  if (p != nullptr) release(p);
  const std::size_t released = scope.count();
  EXPECT_NE(p, nullptr) << what;
  EXPECT_EQ(allocated, 1u) << what;
  EXPECT_EQ(released, allocated) << what << ": release counted";
  EXPECT_TRUE(is_aligned) << what;
}

TEST(AllocationCounter, CountsTheMallocFamily) {
  const auto free_ = opaque(&std::free);
  const auto release = [free_](void* p) { free_(p); };
  expect_one_allocation("malloc", [] { return opaque(&std::malloc)(16); }, release);
  expect_one_allocation("calloc", [] { return opaque(&std::calloc)(4, 8); }, release);
  expect_one_allocation("realloc(nullptr, n)", [] { return opaque(&std::realloc)(nullptr, 16); }, release);
  expect_one_allocation(
      "posix_memalign",
      [] {
        void* p = nullptr;
        EXPECT_EQ(opaque(&posix_memalign)(&p, kAlign, 100), 0);
        return p;
      },
      release, kAlign);
  expect_one_allocation("aligned_alloc", [] { return opaque(&aligned_alloc)(kAlign, 128); }, release, kAlign);
  expect_one_allocation("memalign", [] { return opaque(&memalign)(kAlign, 100); }, release, kAlign);
  expect_one_allocation("valloc", [] { return opaque(&valloc)(100); }, release);
  expect_one_allocation("pvalloc", [] { return opaque(&pvalloc)(100); }, release);

  // realloc of an existing block counts one more, its realloc to 0 (a free) none.
  void* p = opaque(&std::malloc)(16);
  AllocationScope scope;
  void* q = opaque(&std::realloc)(p, 1 << 16);
  const std::size_t grown = scope.count();
  if (q != nullptr) p = q;
  p = opaque(&std::realloc)(p, 0);
  const std::size_t freed = scope.count();
  free_(p);  // null, or whatever realloc(p, 0) handed out
  EXPECT_NE(q, nullptr);
  EXPECT_EQ(grown, 1u);
  EXPECT_EQ(freed, 1u);
}

TEST(AllocationCounter, CountsEveryOperatorNew) {
  using New = void*(std::size_t);
  using NewNothrow = void*(std::size_t, const std::nothrow_t&);
  using NewAligned = void*(std::size_t, std::align_val_t);
  using NewAlignedNothrow = void*(std::size_t, std::align_val_t, const std::nothrow_t&);
  using Delete = void(void*) noexcept;
  using DeleteSized = void(void*, std::size_t) noexcept;
  using DeleteNothrow = void(void*, const std::nothrow_t&) noexcept;
  using DeleteAligned = void(void*, std::align_val_t) noexcept;
  using DeleteSizedAligned = void(void*, std::size_t, std::align_val_t) noexcept;
  using DeleteAlignedNothrow = void(void*, std::align_val_t, const std::nothrow_t&) noexcept;
  constexpr std::size_t n = 24;
  const auto al = std::align_val_t{kAlign};
  const auto& nt = std::nothrow;

  const auto new_ = opaque<New>(&::operator new);
  const auto new_array = opaque<New>(&::operator new[]);
  expect_one_allocation("new", [&] { return new_(n); }, [](void* p) { opaque<Delete>(&::operator delete)(p); });
  expect_one_allocation("new, sized delete", [&] { return new_(n); },
                        [](void* p) { opaque<DeleteSized>(&::operator delete)(p, n); });
  expect_one_allocation("new[]", [&] { return new_array(n); },
                        [](void* p) { opaque<Delete>(&::operator delete[])(p); });
  expect_one_allocation("new[], sized delete[]", [&] { return new_array(n); },
                        [](void* p) { opaque<DeleteSized>(&::operator delete[])(p, n); });
  expect_one_allocation("new nothrow", [&] { return opaque<NewNothrow>(&::operator new)(n, nt); },
                        [&](void* p) { opaque<DeleteNothrow>(&::operator delete)(p, nt); });
  expect_one_allocation("new[] nothrow", [&] { return opaque<NewNothrow>(&::operator new[])(n, nt); },
                        [&](void* p) { opaque<DeleteNothrow>(&::operator delete[])(p, nt); });
  expect_one_allocation(
      "new aligned", [&] { return opaque<NewAligned>(&::operator new)(n, al); },
      [&](void* p) { opaque<DeleteAligned>(&::operator delete)(p, al); }, kAlign);
  expect_one_allocation(
      "new aligned, sized delete", [&] { return opaque<NewAligned>(&::operator new)(n, al); },
      [&](void* p) { opaque<DeleteSizedAligned>(&::operator delete)(p, n, al); }, kAlign);
  expect_one_allocation(
      "new[] aligned", [&] { return opaque<NewAligned>(&::operator new[])(n, al); },
      [&](void* p) { opaque<DeleteAligned>(&::operator delete[])(p, al); }, kAlign);
  expect_one_allocation(
      "new[] aligned, sized delete[]", [&] { return opaque<NewAligned>(&::operator new[])(n, al); },
      [&](void* p) { opaque<DeleteSizedAligned>(&::operator delete[])(p, n, al); }, kAlign);
  expect_one_allocation(
      "new aligned nothrow", [&] { return opaque<NewAlignedNothrow>(&::operator new)(n, al, nt); },
      [&](void* p) { opaque<DeleteAlignedNothrow>(&::operator delete)(p, al, nt); }, kAlign);
  expect_one_allocation(
      "new[] aligned nothrow", [&] { return opaque<NewAlignedNothrow>(&::operator new[])(n, al, nt); },
      [&](void* p) { opaque<DeleteAlignedNothrow>(&::operator delete[])(p, al, nt); }, kAlign);
}

// What the solvers' code would do: a new-expression of an over-aligned type
// (a fixed-size Eigen object with AVX-512 packets) and a dynamic Eigen matrix.
TEST(AllocationCounter, CountsEigenAndOverAlignedNewExpressions) {
  struct alignas(kAlign) OverAligned {
    double v[8];
  };
  {
    AllocationScope scope;
    OverAligned* volatile p = new OverAligned();
    EXPECT_EQ(scope.count(), 1u);
    EXPECT_TRUE(aligned(p, kAlign));
    delete p;
  }
  {
    AllocationScope scope;
    Eigen::MatrixXd m = Eigen::MatrixXd::Zero(8, 8);
    EXPECT_GE(scope.count(), 1u);
    EXPECT_EQ(m.sum(), 0.0);
  }
}

TEST(AllocationCounter, ARegionWithoutAllocationCountsZeroAndScopesNest) {
  AllocationScope outer;
  Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Identity();
  Eigen::Matrix<double, 6, 1> x = Eigen::Matrix<double, 6, 1>::Ones();
  for (int i = 0; i < 100; ++i) x = 0.5 * (a * x + x);
  EXPECT_EQ(outer.count(), 0u);
  EXPECT_DOUBLE_EQ(x(0), 1.0);
  {
    AllocationScope inner;
    opaque(&std::free)(opaque(&std::malloc)(8));
    EXPECT_EQ(inner.count(), 1u);
  }
  AllocationScope later;
  const std::size_t in_later = later.count(), in_outer = outer.count();
  EXPECT_EQ(in_later, 0u);
  EXPECT_EQ(in_outer, 1u);
}

TEST(AllocationCounter, CountsThisThreadOnly) {
  std::atomic<int> stage{0};
  std::size_t counted_there = 0;
  std::thread other([&] {
    while (stage.load() != 1) std::this_thread::yield();
    AllocationScope scope;
    for (int i = 0; i < 10; ++i) opaque(&std::free)(opaque(&std::malloc)(32));
    counted_there = scope.count();
    stage.store(2);
  });
  {
    AllocationScope scope;  // opened after std::thread allocated its state
    stage.store(1);
    while (stage.load() != 2) std::this_thread::yield();
    EXPECT_EQ(scope.count(), 0u);
  }
  other.join();
  EXPECT_EQ(counted_there, 10u);
}

TEST(AllocationCounterDeathTest, EigenNoMallocScopeStopsAnEigenAllocation) {
  EXPECT_DEATH(
      {
        nmpc::test::EigenNoMallocScope scope;
        Eigen::MatrixXd m(8, 8);
        m.setZero();
      },
      "heap allocation is forbidden");
  // Restored on leaving the scope.
  { nmpc::test::EigenNoMallocScope scope; }
  EXPECT_TRUE(Eigen::internal::is_malloc_allowed());
}

}  // namespace
