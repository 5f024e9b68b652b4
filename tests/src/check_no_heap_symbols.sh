#!/usr/bin/env bash
# Link-time proof that the flight loop neither allocates nor throws: fails when one
# of the given static libraries (or object files) has an undefined reference to
#   the heap:       malloc, calloc, realloc, free, aligned_alloc, posix_memalign,
#                   memalign, valloc, pvalloc, any operator new/delete (_Znw*, _Zna*,
#                   _Zdl*, _Zda*);
#   exceptions:     __cxa_allocate_exception, __cxa_throw, __cxa_rethrow,
#                   __cxa_begin_catch, and libstdc++'s std::__throw_* helpers (what
#                   std::array::at, std::vector etc. call; they throw even when the
#                   caller is compiled with -fno-exceptions).
# _Unwind_Resume and __gxx_personality_v0 (cleanups of code compiled with
# exceptions, which propagate an exception but raise none) are listed, not refused.
# Prints every offending symbol with the object file that references it.
#
# usage: check_no_heap_symbols.sh NM LIBRARY...   (NM: the target's nm, ${CMAKE_NM})
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 NM LIBRARY..." >&2
  exit 2
fi
nm=$1
shift
# The demangler next to nm (aarch64-linux-gnu-nm -> aarch64-linux-gnu-c++filt), or none.
cxxfilt="${nm%nm}c++filt"
command -v "$cxxfilt" >/dev/null 2>&1 || cxxfilt=cat

forbidden='^(malloc|calloc|realloc|free|aligned_alloc|posix_memalign|memalign|valloc|pvalloc|_Znw.*|_Zna.*|_Zdl.*|_Zda.*|__cxa_allocate_exception|__cxa_throw|__cxa_rethrow|__cxa_begin_catch|_ZSt[0-9]+__throw_.*)$'
noted='^(_Unwind_Resume|__gxx_personality_v0)$'

failed=0
for lib in "$@"; do
  # A library nm cannot read, or one without a single definition, proves nothing.
  defined=$("$nm" --defined-only --format=posix "$lib" | grep -c ' [TtDdBbRrWwVv] ' || true)
  if [ "$defined" -eq 0 ]; then
    echo "FAIL $lib: no defined symbols (not a library nm can read?)"
    failed=1
    continue
  fi
  # posix format with -A: "lib.a[member.o]: symbol U" (U/w: undefined).
  undefined=$("$nm" --undefined-only --format=posix -A "$lib" | awk '{sub(/:$/, "", $1); print $1, $2}')
  bad=$(printf '%s\n' "$undefined" | awk -v re="$forbidden" '$2 ~ re')
  note=$(printf '%s\n' "$undefined" | awk -v re="$noted" '$2 ~ re')
  name=$(basename "$lib")
  if [ -n "$bad" ]; then
    echo "FAIL $name: heap or exception references"
    printf '%s\n' "$bad" | while read -r where sym; do
      echo "  $sym ($(printf '%s' "$sym" | "$cxxfilt")) in $where"
    done
    failed=1
  else
    echo "ok   $name: no heap or exception references ($defined symbols defined)"
  fi
  if [ -n "$note" ]; then
    printf '%s\n' "$note" | while read -r where sym; do
      echo "  note: $sym in $where (unwinding cleanup, allowed)"
    done
  fi
done
exit "$failed"
