// Memory layout of the engine's objects: the bytes of each data member,
// recursively, for reports such as nmpc-bench's (where the static storage of a
// solver goes).
//
// A class describes itself with a static member function
//
//   template <class V> static void layout(V& v) {
//     layout_member<decltype(a_)>(v, "a_");
//     layout_member<decltype(b_)>(v, "b_");   // b_'s own members too, if it has layout()
//   }
//
// listing its data members in declaration order. The visitor V receives
// v.begin(name, bytes, overlaps) for each member, then the members of the
// member's type (if that type has layout()), then v.end(). Padding is what a
// type's sizeof exceeds the sum of its members by, unless overlaps: then the
// members are alternatives in one block of memory (a union, or a type that
// declares static constexpr bool kLayoutOverlaps = true, like
// SharedWorkspace), and the type is about the largest one's size. Everything
// is a compile-time size: no object is needed, nothing is evaluated.
#pragma once

#include <cstddef>
#include <type_traits>
#include <utility>

namespace nmpc {

// Whether T has a static layout(V&).
template <class T, class V, class = void>
struct HasLayout : std::false_type {};
template <class T, class V>
struct HasLayout<T, V, std::void_t<decltype(T::layout(std::declval<V&>()))>> : std::true_type {};

// Whether the members of T overlap: a union, or T::kLayoutOverlaps.
template <class T, class = void>
struct LayoutOverlaps : std::is_union<T> {};
template <class T>
struct LayoutOverlaps<T, std::void_t<decltype(T::kLayoutOverlaps)>> : std::bool_constant<T::kLayoutOverlaps> {};

// Reports one member of type T named `name` to v, with its own members.
template <class T, class V>
void layout_member(V& v, const char* name) {
  v.begin(name, sizeof(T), LayoutOverlaps<T>::value);
  if constexpr (HasLayout<T, V>::value) T::layout(v);
  v.end();
}

// Reports members that are listed together (of one type, or small ones) as
// one entry: `names` and their total bytes.
template <class V>
void layout_group(V& v, const char* names, std::size_t bytes) {
  v.begin(names, bytes, false);
  v.end();
}

}  // namespace nmpc
