// One block of memory for two workspaces that are never needed at the same
// time, so that an object is about the larger one's size, not their sum: the
// RTI's linearisation and its QP solution, the active-set factorisation and
// the interior-point fallback.
//
// The owner switches by constructing the one it needs in place (use_first(),
// use_second(): a no-op while it is already in use); that ends the other's
// lifetime without its destructor, so both must be trivially destructible.
// The first is in use after construction (default-constructed). first() and
// second() give the one in use without a switch; reading the other is a
// precondition violation. Names supplies the layout's labels of the two
// (static constexpr const char* kFirst, kSecond). No allocation.
#pragma once

#include <new>
#include <type_traits>
#include <utility>

#include "nmpc/memory_layout.hpp"

namespace nmpc {

template <class A, class B, class Names>
class SharedWorkspace {
  static_assert(std::is_trivially_destructible<A>::value && std::is_trivially_destructible<B>::value,
                "a shared workspace ends its members' lifetimes without destructors");

 public:
  SharedWorkspace() : u_() {}

  // A, constructed from args if B was in use.
  template <class... Args>
  A& use_first(Args&&... args) {
    if (!first_) {
      ::new (static_cast<void*>(&u_.a)) A(std::forward<Args>(args)...);
      first_ = true;
    }
    return u_.a;
  }
  // B, constructed from args if A was in use.
  template <class... Args>
  B& use_second(Args&&... args) {
    if (first_) {
      ::new (static_cast<void*>(&u_.b)) B(std::forward<Args>(args)...);
      first_ = false;
    }
    return u_.b;
  }
  bool first_in_use() const { return first_; }
  A& first() { return u_.a; }
  const A& first() const { return u_.a; }
  B& second() { return u_.b; }
  const B& second() const { return u_.b; }

  // Bytes per alternative (memory_layout.hpp); they overlap.
  static constexpr bool kLayoutOverlaps = true;
  template <class V>
  static void layout(V& v) {
    layout_member<A>(v, Names::kFirst);
    layout_member<B>(v, Names::kSecond);
  }

 private:
  union Storage {
    A a;
    B b;
    Storage() : a() {}
  };
  Storage u_;
  bool first_ = true;
};

}  // namespace nmpc
