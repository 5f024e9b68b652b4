#!/usr/bin/env python3
"""Checks a Cortex-M7 image's link map (ld -Map) for what a heap-free,
exception-free image must not link: an allocator (malloc, free, calloc,
realloc, _sbrk's callers, operator new/delete) or C++ exception machinery
(__cxa_*, _Unwind_*, the personality routine). Only what was kept counts: the
map's part from "Linker script and memory map" on (input sections linked and
the symbols they define), not the discarded-sections list.

  check_map.py MAP"""
import re
import sys

FORBIDDEN = re.compile(
    r"(?<![\w.])(_?malloc|_malloc_r|_?free|_free_r|_?calloc|_calloc_r|_?realloc|_realloc_r|_Znw[jm]\w*|_Zna[jm]\w*|"
    r"_Zdl\w+|_Zda\w+|__cxa_\w+|_Unwind_\w+|__gxx_personality_v0|__aeabi_unwind_cpp_\w+)(?![\w])")


def kept(map_text):
    i = map_text.find("Linker script and memory map")
    if i < 0:
        sys.exit("check_map: not an ld map file")
    return map_text[i:]


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: check_map.py MAP")
    map_path = sys.argv[1]
    text = kept(open(map_path).read())
    bad = sorted({m.group(1) for m in FORBIDDEN.finditer(text)})
    if bad:
        print(f"check_map: {map_path} links {', '.join(bad)}")
        return 1
    print(f"check_map: {map_path}: no allocator, operator new/delete or exception machinery linked")
    return 0


if __name__ == "__main__":
    sys.exit(main())
