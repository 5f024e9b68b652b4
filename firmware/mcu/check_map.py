#!/usr/bin/env python3
"""Checks a Cortex-M7 image's link map (ld -Map) for what a heap-free,
exception-free image must not link: an allocator (malloc, free, calloc,
realloc, _sbrk's callers, operator new/delete) or C++ exception machinery
(__cxa_*, _Unwind_*, the personality routine). Only what was kept counts: the
map's part from "Linker script and memory map" on (input sections linked and
the symbols they define), not the discarded-sections list.

  check_map.py MAP
  check_map.py --no-double OBJDUMP ELF MAP   also: no call to the software
      double-precision routines (__aeabi_d*, __aeabi_[fil]2d, ...) in ELF's
      disassembly and none linked (a float image on a single-precision FPU)."""
import re
import subprocess
import sys

FORBIDDEN = re.compile(
    r"(?<![\w.])(_?malloc|_malloc_r|_?free|_free_r|_?calloc|_calloc_r|_?realloc|_realloc_r|_Znw[jm]\w*|_Zna[jm]\w*|"
    r"_Zdl\w+|_Zda\w+|__cxa_\w+|_Unwind_\w+|__gxx_personality_v0|__aeabi_unwind_cpp_\w+)(?![\w])")
DOUBLE = re.compile(r"__aeabi_(d\w+|[fil]2d|ui2d|ul2d|f2d|d2f)\b|__(add|sub|mul|div)df3\b|__extendsfdf2\b")


def kept(map_text):
    i = map_text.find("Linker script and memory map")
    if i < 0:
        sys.exit("check_map: not an ld map file")
    return map_text[i:]


def main():
    args = sys.argv[1:]
    double_check = args and args[0] == "--no-double"
    if double_check:
        objdump, elf, map_path = args[1:4]
    else:
        (map_path,) = args
    text = kept(open(map_path).read())
    bad = sorted({m.group(1) for m in FORBIDDEN.finditer(text)})
    if bad:
        print(f"check_map: {map_path} links {', '.join(bad)}")
        return 1
    print(f"check_map: {map_path}: no allocator, operator new/delete or exception machinery linked")
    if double_check:
        dis = subprocess.run([objdump, "-d", elf], check=True, capture_output=True, text=True).stdout
        calls = sorted({m.group(0) for m in DOUBLE.finditer(dis)} | {m.group(0) for m in DOUBLE.finditer(text)})
        f64 = len(re.findall(r"\tv\w+\.f64\t", dis))
        if calls or f64:
            print(f"check_map: {elf} does double-precision arithmetic: {', '.join(calls)}; {f64} .f64 instructions")
            return 1
        print(f"check_map: {elf}: no software double routine called or linked, no .f64 instruction")
    return 0


if __name__ == "__main__":
    sys.exit(main())
