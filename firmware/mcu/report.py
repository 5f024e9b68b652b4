#!/usr/bin/env python3
"""The Cortex-M7 part of scripts/firmware-report.sh (issue 12): per image
(l_nmpc_double: double-precision FPU; l_nmpc_float: single-precision FPU,
-mfpu=fpv5-sp-d16) the sizes, the painted stack of one step and the
instructions per RTI step over the whole recorded replay under
qemu-system-arm -icount (replay_test.py, which also checks the controls
against the host's), and the STM32H743 link's use of its memories. Writes the
key "cortex_m7" of the JSON file (other keys kept).

  report.py --json FILE [--quick] [--check]

Needs build-cortex-m7/ built (cmake --workflow --preset cortex-m7, after the
host build build/). --quick replays 100 samples instead of all."""
import argparse
import json
import math
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUILD = os.path.join(ROOT, "build-cortex-m7")
MCU = os.path.join(BUILD, "firmware", "mcu")
CPI = 1.0  # the estimate's cycles per instruction (see "estimate_480MHz")


def cache(name):
    for line in open(os.path.join(BUILD, "CMakeCache.txt")):
        if line.startswith(name + ":"):
            return line.split("=", 1)[1].strip()
    sys.exit(f"report: {name} not in build-cortex-m7/CMakeCache.txt")


def size(elf):
    """text (vector table, code, constants), data, bss (the stack's reserved section apart)."""
    s = sections(elf)
    return (sum(s.get(k, 0) for k in (".isr_vector", ".text_cold", ".itcm_text", ".text", ".ARM.exidx")),
            s.get(".data", 0), s.get(".bss", 0))


def symbol_bytes(elf, name):
    out = subprocess.run(["arm-none-eabi-nm", "-S", "-C", elf], check=True, capture_output=True, text=True).stdout
    for line in out.splitlines():
        f = line.split(maxsplit=3)
        if len(f) == 4 and f[3] == name:
            return int(f[1], 16)
    return 0


def sections(elf):
    out = subprocess.run(["arm-none-eabi-size", "-A", elf], check=True, capture_output=True, text=True).stdout
    return {f[0]: int(f[1]) for f in (l.split() for l in out.splitlines()[2:]) if len(f) == 3}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args()
    first, samples = int(cache("NMPC_REPLAY_FIRST")), int(cache("NMPC_REPLAY_SAMPLES"))
    count = 100 if a.quick else samples
    test_first = int(cache("NMPC_REPLAY_TEST_FIRST")) if a.quick else first
    qemu = (f"{cache('NMPC_QEMU_SYSTEM_ARM')} -M mps2-an500 -nographic -monitor none -serial none "
            "-semihosting-config enable=on,target=native")
    report = {
        "what": "the generated L-NMPC on a bare-metal Cortex-M7 (firmware/mcu/): replay of config/square.yaml's "
                f"recorded L-NMPC inputs, samples {test_first}..{test_first + count - 1} (the set-point step at "
                "sample 1000), under qemu-system-arm -M mps2-an500",
        "toolchain": subprocess.run(["arm-none-eabi-g++", "--version"], capture_output=True, text=True).stdout
                     .splitlines()[0] + ", -O3, -mcpu=cortex-m7 -mthumb -mfloat-abi=hard, newlib-nano",
        "qemu": subprocess.run([qemu.split()[0], "--version"], capture_output=True, text=True).stdout.splitlines()[0],
    }
    for scalar, fpu in (("double", "fpv5-d16 (double-precision FPU: STM32H7)"),
                        ("float", "fpv5-sp-d16 (single-precision FPU: STM32F7)")):
        elf = os.path.join(MCU, f"l_nmpc_{scalar}.elf")
        fig_path = os.path.join(MCU, f"report-{scalar}.json")
        r = subprocess.run([sys.executable, os.path.join(ROOT, "firmware", "mcu", "replay_test.py"),
                            "--scalar", scalar, "--image", elf, "--host-replay", cache("NMPC_HOST_L_NMPC_REPLAY"),
                            "--inputs", os.path.join(MCU, "record", "l_nmpc_inputs.csv"),
                            "--image-first", str(first), "--first", str(test_first), "--count", str(count),
                            "--qemu", qemu, "--json", fig_path], capture_output=True, text=True)
        sys.stderr.write(r.stdout)
        if r.returncode != 0:
            sys.exit(f"report: the {scalar} replay failed:\n{r.stdout}{r.stderr}")
        fig = json.load(open(fig_path))
        text, data, bss = size(elf)
        inputs = symbol_bytes(elf, "mcu::kReplayData")
        ips = fig["instructions_per_step"]
        entry = {
            "image": os.path.relpath(elf, ROOT), "fpu": fpu,
            "text": text, "data": data, "bss": bss,
            "text_without_recorded_inputs": text - inputs, "recorded_inputs_bytes": inputs,
            "solver_bytes": fig["solver_bytes"],
            "stack_reserved_bytes": sections(elf).get(".stack", 0),
            "stack_bytes": fig["stack_bytes"],
            "stack_method": "painted: the deepest use below main's frame over every replayed step",
            "instructions_per_step": ips,
            "instruction_counting": fig["instruction_counting"],
            "phases": "preparation: set p, online data, references + preparation() + shift(); feedback: "
                      "feedback(x0) + reading u0 (l_nmpc_replay.hpp, as src/flight_loop_impl.hpp)",
            "estimate_480MHz": {
                "cpi": CPI,
                "assumption": "1 cycle per instruction: code and data in TCM (zero wait states, no cache misses); "
                              "the M7 dual-issues (CPI < 1 on integer code) but VDIV/VSQRT take 14-30 cycles; "
                              "not measured on silicon",
                "total_median_ms": round(ips["total"]["median"] * CPI / 480e6 * 1e3, 3),
                "total_max_ms": round(ips["total"]["max"] * CPI / 480e6 * 1e3, 3),
                "total_max_from_step_1_ms": round(ips["total"]["max_from_step_1"] * CPI / 480e6 * 1e3, 3),
                "feedback_median_us": round(ips["feedback"]["median"] * CPI / 480e6 * 1e6, 1),
            },
            "replay": {k: fig[k] for k in fig if k.startswith("max_difference") or k in (
                "bound", "samples", "first_sample", "statuses_not_success", "software_double_calls")},
        }
        report[f"l_nmpc_{scalar}"] = entry
    h7 = os.path.join(MCU, "l_nmpc_double_stm32h743.elf")
    s = sections(h7)
    report["stm32h743_link"] = {
        "image": os.path.relpath(h7, ROOT),
        "what": "link-only (firmware/targets/stm32h743/): the double L-NMPC's code and constants in ITCM, its "
                "solver, .data, .bss and the stack in DTCM; the interior-point fallback and the recorded inputs in "
                "flash; a link that does not fit fails (ctest McuImage.stm32h743_overflow_fails)",
        "itcm_bytes": s.get(".itcm_text", 0), "itcm_capacity": 64 * 1024,
        "dtcm_bytes": s.get(".data", 0) + s.get(".bss", 0) + s.get(".stack", 0), "dtcm_capacity": 128 * 1024,
        "dtcm_stack_reserved": s.get(".stack", 0),
        "flash_bytes": s.get(".isr_vector", 0) + s.get(".text_cold", 0) + s.get(".text", 0) + s.get(".ARM.exidx", 0)
                       + s.get(".itcm_text", 0) + s.get(".data", 0),
        "flash_capacity": 2048 * 1024,
    }
    doc = {}
    if os.path.exists(a.json):
        try:
            doc = json.load(open(a.json))
        except ValueError:
            doc = {}
    if not isinstance(doc, dict):
        doc = {}
    doc["cortex_m7"] = report
    os.makedirs(os.path.dirname(os.path.abspath(a.json)), exist_ok=True)
    with open(a.json, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
    print(f"firmware report, Cortex-M7 ({count} samples from {test_first}; qemu -icount shift=0)")
    for scalar in ("double", "float"):
        e = report[f"l_nmpc_{scalar}"]
        i = e["instructions_per_step"]
        print(f"  l_nmpc_{scalar:<7} text {e['text']} ({e['text_without_recorded_inputs']} without the inputs) "
              f"data {e['data']} bss {e['bss']} stack {e['stack_bytes']} B")
        print(f"    instructions/step  preparation {i['preparation']['median']:.0f} (max {i['preparation']['max']}), "
              f"feedback {i['feedback']['median']:.0f} (max {i['feedback']['max']}), total "
              f"{i['total']['median']:.0f} (max {i['total']['max']}) -> {e['estimate_480MHz']['total_median_ms']} ms "
              f"(max {e['estimate_480MHz']['total_max_ms']}, {e['estimate_480MHz']['total_max_from_step_1_ms']} after "
              f"the cold start) at 480 MHz, CPI {CPI}")
    h = report["stm32h743_link"]
    print(f"  stm32h743 link      ITCM {h['itcm_bytes']}/{h['itcm_capacity']}  DTCM {h['dtcm_bytes']}/"
          f"{h['dtcm_capacity']}  flash {h['flash_bytes']}/{h['flash_capacity']} bytes")
    if a.check:
        bad = []
        for scalar in ("double", "float"):
            e = report[f"l_nmpc_{scalar}"]
            values = [e[k] for k in ("text", "data", "bss", "stack_bytes")]
            values += [e["instructions_per_step"][p][q] for p in ("preparation", "feedback", "total")
                       for q in ("median", "max")]
            if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
                bad.append(f"l_nmpc_{scalar}: {values}")
        if bad:
            sys.exit("firmware-report check (cortex_m7): " + "; ".join(bad))
        print("firmware-report check (cortex_m7): every figure present, positive and finite")


if __name__ == "__main__":
    main()
