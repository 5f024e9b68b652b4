#!/usr/bin/env python3
"""The Cortex-M7 replay test: runs a replay image (replay_image.cpp) under
qemu-system-arm over recorded samples FIRST..FIRST+COUNT-1 and compares its
controls with the host's L-NMPC on the same inputs (l-nmpc-replay):

  double image: max |u_image - u_host(double)| <= 1e-8, statuses equal
  float image:  max |u_image - u_host(float)| and |u_image - u_host(double)|
                within the float tolerance of
                tests/engine/test_float_controllers.cpp (kLowBound: 2.5e-3 rad/s
                for the rotor shares, 5e-6 rad for the tilt), statuses equal

QEMU runs with -icount shift=0 (one instruction = 1 ns of virtual time, so the
25 MHz SysTick ticks every 40 instructions; the image's `calib` line measures
that ratio on a loop of known length): --json FILE writes the instructions
per phase (preparation = data + preparation() + shift, feedback, total;
median and max), the painted stack and sizeof the solver."""
import argparse
import json
import shlex
import statistics
import struct
import subprocess
import sys

LOW_BOUND = (2.5e-3, 2.5e-3, 2.5e-3, 5e-6)  # tests/engine/test_float_controllers.cpp kLowBound
DOUBLE_BOUND = 1e-8


def parse_u(text, scalar):
    fmt, n = (">d", 16) if scalar == "double" else (">f", 8)
    out = {}
    for line in text.splitlines():
        f = line.split()
        if f and f[0] == "u":
            out[int(f[1])] = (int(f[2]), [struct.unpack(fmt, bytes.fromhex(h.rjust(n, "0")))[0] for h in f[3:]])
    return out


def host(tool, scalar, inputs, first, count, flight=False):
    cmd = [tool, scalar, inputs, str(first), str(count)] + (["--flight"] if flight else [])
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"replay_test: {' '.join(cmd)} failed: {r.stderr}")
    return parse_u(r.stdout, scalar)


def compare(a, b, what):
    worst = [0.0] * 4
    statuses = 0
    for k in a:
        sa, ua = a[k]
        sb, ub = b[k]
        statuses += sa != sb
        for i in range(4):
            worst[i] = max(worst[i], abs(ua[i] - ub[i]))
    print(f"replay_test: {what}: max |difference| per control {['%.3g' % w for w in worst]}, "
          f"{statuses} statuses differ")
    return worst, statuses


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scalar", choices=("double", "float"), required=True)
    ap.add_argument("--image", required=True)
    ap.add_argument("--host-replay", required=True)
    ap.add_argument("--inputs", required=True, help="the recording (CSV)")
    ap.add_argument("--image-first", type=int, required=True, help="the sample of the image's data row 0")
    ap.add_argument("--first", type=int, required=True)
    ap.add_argument("--count", type=int, required=True)
    ap.add_argument("--qemu", required=True, help="qemu-system-arm and its machine options")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()

    cmd = shlex.split(a.qemu) + ["-icount", "shift=0", "-kernel", a.image,
                                 "-append", f"{a.first - a.image_first} {a.count}"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    out = r.stdout + r.stderr  # QEMU writes the semihosting console to stderr
    if r.returncode != 0 or "end" not in out.split():
        sys.exit(f"replay_test: {' '.join(cmd)}: status {r.returncode}\n{out[-3000:]}")
    image = parse_u(out, a.scalar)
    want = list(range(a.first, a.first + a.count))
    if sorted(image) != want:
        sys.exit(f"replay_test: the image printed samples {min(image, default=None)}..{max(image, default=None)}, "
                 f"not {want[0]}..{want[-1]}")
    ok = True
    reference = host(a.host_replay, a.scalar, a.inputs, a.first, a.count)
    worst, statuses = compare(image, reference, f"{a.scalar} image vs host {a.scalar} L-NMPC")
    bound = [DOUBLE_BOUND] * 4 if a.scalar == "double" else LOW_BOUND
    ok &= statuses == 0 and all(w <= b for w, b in zip(worst, bound))
    figures = {"samples": a.count, "first_sample": a.first,
               "max_difference_vs_host": dict(zip(("Om1", "Om2", "Om3", "mu"), worst)),
               "bound": dict(zip(("Om1", "Om2", "Om3", "mu"), bound))}
    if a.scalar == "float":
        ref_d = host(a.host_replay, "double", a.inputs, a.first, a.count)
        worst_d, _ = compare(image, ref_d, "float image vs host double L-NMPC")
        ok &= all(w <= b for w, b in zip(worst_d, LOW_BOUND))
        figures["max_difference_vs_host_double"] = dict(zip(("Om1", "Om2", "Om3", "mu"), worst_d))
    failed = sum(1 for k in image if image[k][0] != 0)
    print(f"replay_test: {failed} of {a.count} samples with a status other than kSuccess")

    ticks = {}
    calib = stack = solver = None
    for line in out.splitlines():
        f = line.split()
        if f and f[0] == "c":
            ticks[int(f[1])] = [int(x) for x in f[2:5]]
        elif f and f[0] == "calib":
            calib = (int(f[1]), int(f[2]))
        elif f and f[0] == "stack":
            stack = int(f[1])
        elif f and f[0] == "solver":
            solver = int(f[1])
        elif f and f[0] == "double_calls":
            figures["software_double_calls"] = {"arithmetic": int(f[1]), "conversions": int(f[2])}
    if a.scalar == "float":
        # No double arithmetic at all; conversions only of the QP solver's
        # double options (3 a sample, count_double_calls.cpp) and a few more
        # in the first sample (a cold start).
        n = figures.get("software_double_calls", {"arithmetic": -1, "conversions": -1})
        print(f"replay_test: software double-precision routines called by the float replay: "
              f"{n['arithmetic']} arithmetic, {n['conversions']} conversions ({a.count} samples)")
        ok &= n["arithmetic"] == 0 and 0 <= n["conversions"] <= 3 * a.count + 8
    per_tick = calib[0] / calib[1]
    if abs(per_tick - 40.0) > 0.01:
        print(f"replay_test: {per_tick} instructions per SysTick tick, not 40 (qemu -icount shift=0, 25 MHz)")
        ok = False

    def stats(values):  # max_from_step_1: without the cold start (no trajectory to warm-start from)
        v = [round(x * 40) for x in values]
        return {"median": statistics.median(v), "max": max(v), "max_from_step_1": max(v[1:], default=v[0])}

    prep = [ticks[k][0] + ticks[k][2] for k in want]
    fb = [ticks[k][1] for k in want]
    figures["instructions_per_step"] = {"preparation": stats(prep), "feedback": stats(fb),
                                        "total": stats([p + q for p, q in zip(prep, fb)])}
    figures["instruction_counting"] = ("qemu-system-arm -icount shift=0: SysTick (25 MHz) ticks x 40 instructions "
                                       f"(calibrated: {calib[0]} instructions = {calib[1]} ticks); resolution "
                                       "40 instructions per phase")
    figures["stack_bytes"] = stack
    figures["solver_bytes"] = solver
    figures["statuses_not_success"] = failed
    ips = figures["instructions_per_step"]
    print(f"replay_test: instructions per step: preparation median {ips['preparation']['median']} max "
          f"{ips['preparation']['max']}, feedback median {ips['feedback']['median']} max {ips['feedback']['max']}, "
          f"total median {ips['total']['median']} max {ips['total']['max']}; stack {stack} B; solver {solver} B")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(figures, f, indent=2)
    if not ok:
        print("replay_test: FAILED")
        return 1
    print("replay_test: passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
