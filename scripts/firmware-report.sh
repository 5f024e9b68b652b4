#!/usr/bin/env bash
# The aarch64 firmware report (issue 9, section 5): what the flight program costs
# on the target, printed and written as JSON under the key "aarch64".
#
#   scripts/firmware-report.sh [--json FILE] [--quick] [--check]
#
#   binary        build-aarch64/firmware/tricopter-fc: text, data, bss, file size
#   object_bytes  sizeof FlightLoop::Estimator, HighSolver, LowSolver, FlightLoop,
#                 as compiled for aarch64 (fc-probe under qemu-aarch64; the host's
#                 beside them)
#   stack         peak stack of one FlightLoop step (feedback + prepare), by stack
#                 painting over a replay of a real log (take-off included): aarch64
#                 (qemu-aarch64) and host; the largest -fstack-usage frames of
#                 src/flight_loop.cpp for aarch64
#   instructions  x86-64 HOST instructions of one step from callgrind (feedback,
#                 prepare, total; counted per call, the steps only), feedback_first
#   replay        latency (measurement received -> command sent) and step time of
#                 tricopter-fc --replay for both RTI schemes: under qemu-aarch64 (a
#                 correctness run, not a speed figure) and natively on the host
#
# Builds what is missing: the host build (build/, preset default) and the cross
# build (build-aarch64/, preset aarch64) get only the targets needed built; the
# replay log comes from tricopter-sim (config/square.yaml) into
# out/firmware-report/. valgrind cannot run AVX-512 code: where build/ is
# compiled for such a CPU (-march=native), callgrind runs an x86-64-v3 build of
# fc-probe (AVX2 + FMA) in build-callgrind/ instead, and the report says so.
#
# Then the Cortex-M7 images (issue 12), under the key "cortex_m7"
# (firmware/mcu/report.py): per image, l_nmpc_double and l_nmpc_float, text,
# data, bss, the painted stack of one step and the instructions per RTI step
# (preparation, feedback, total: median, max) over the recorded replay under
# qemu-system-arm -icount, with a 480 MHz estimate; the STM32H743 link's ITCM,
# DTCM and flash. Builds build-cortex-m7/ (preset cortex-m7) where missing.
#
# --json FILE  where the JSON goes (default out/firmware-report/firmware-report.json);
#              other top-level keys already in FILE are kept
# --quick      fewer samples everywhere (for a test), the same keys
# --check      afterwards, check that every figure is present, positive and finite
# --only T     only T: aarch64 or cortex-m7 (default both)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD

json=out/firmware-report/firmware-report.json quick=0 check=0 only=
while [ $# -gt 0 ]; do
  case "$1" in
    --only) [ $# -ge 2 ] && { [ "$2" = aarch64 ] || [ "$2" = cortex-m7 ]; } ||
              { echo "firmware-report.sh: --only aarch64 or cortex-m7" >&2; exit 2; }
            only="$2"; shift 2 ;;
    --json) [ $# -ge 2 ] || { echo "firmware-report.sh: --json needs a file" >&2; exit 2; }
            json="$2"; shift 2 ;;
    --quick) quick=1; shift ;;
    --check) check=1; shift ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
    *) echo "firmware-report.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
case "$json" in /*) ;; *) json="$root/$json" ;; esac

# The Cortex-M7 part: the host tools it takes from build/, then build-cortex-m7/.
cortex_m7_report() {
  local log=out/firmware-report/cortex-m7-build.log
  mkdir -p out/firmware-report "$(dirname "$json")"
  for tool in arm-none-eabi-g++ qemu-system-arm; do
    command -v "$tool" >/dev/null || { echo "firmware-report: needs $tool (scripts/setup.sh --firmware)" >&2; return 1; }
  done
  {
    [ -f build/build.ninja ] || cmake --preset default
    cmake --build build --target nmpc-codegen tricopter-sim l-nmpc-replay
    [ -f build-cortex-m7/build.ninja ] || cmake --preset cortex-m7
    cmake --build build-cortex-m7
  } >"$log" 2>&1 || { cat "$log" >&2; return 1; }
  local args=(--json "$json")
  [ "$quick" = 1 ] && args+=(--quick)
  [ "$check" = 1 ] && args+=(--check)
  python3 firmware/mcu/report.py "${args[@]}"
}
if [ "$only" = cortex-m7 ]; then
  cortex_m7_report
  exit
fi

# The log: config/square.yaml at 100 Hz, 6001 rows over 60 s, lift-off within the
# first ~0.3 s. Full: the whole log for the replays and the stack, its first 1200
# steps under callgrind (~0.1 s a step there; the first way-point and K_F change,
# at 10 s, included). Quick: the first 400 samples and 100 steps.
if [ "$quick" = 1 ]; then
  samples=400 cg_steps=100 mode=quick
else
  samples=0 cg_steps=1200 mode=full
fi

# Each run works in its own folder (runs may overlap); it becomes
# out/firmware-report/last-MODE/ at the end (the callgrind dumps removed), or
# stays where it is when the run fails.
out=out/firmware-report
mkdir -p "$out" "$(dirname "$json")"
work=$(mktemp -d "$out/run.XXXXXX")
trap 'rc=$?; [ $rc -eq 0 ] || echo "firmware-report: failed ($rc); its files: $work" >&2' EXIT
t_start=$(date +%s.%N)
stamp() { date +%s.%N; }
say() { echo "firmware-report: $*" >&2; }
for tool in cmake python3 qemu-aarch64 aarch64-linux-gnu-size valgrind; do
  command -v "$tool" >/dev/null || { say "needs $tool (scripts/setup.sh --firmware; valgrind)"; exit 1; }
done

# --- builds -----------------------------------------------------------------
t0=$(stamp)
if [ -f build/build.ninja ]; then
  cmake --build build --target tricopter-sim tricopter-fc fc-probe >"$work/build-host.log" 2>&1 ||
    { cat "$work/build-host.log" >&2; exit 1; }
else
  say "configuring the host build (build/)"
  { cmake --preset default && cmake --build build --target tricopter-sim tricopter-fc fc-probe; } \
    >"$work/build-host.log" 2>&1 || { cat "$work/build-host.log" >&2; exit 1; }
fi
if [ -f build-aarch64/build.ninja ]; then
  cmake --build build-aarch64 --target tricopter-fc fc-probe >"$work/build-aarch64.log" 2>&1 ||
    { cat "$work/build-aarch64.log" >&2; exit 1; }
else
  say "configuring the aarch64 build (build-aarch64/)"
  { cmake --preset aarch64 && cmake --build build-aarch64 --target tricopter-fc fc-probe; } \
    >"$work/build-aarch64.log" 2>&1 || { cat "$work/build-aarch64.log" >&2; exit 1; }
fi
t_build_main=$(python3 -c "print(round($(stamp) - $t0, 1))")

# --- the replay log ---------------------------------------------------------
t0=$(stamp)
log=$out/square/log.csv
sim=build/sim/tricopter-sim
if [ ! -f "$log" ] || [ "$sim" -nt "$log" ] || [ config/square.yaml -nt "$log" ] || [ config/tricopter.yaml -nt "$log" ]; then
  say "recording $log (tricopter-sim, config/square.yaml)"
  "$sim" --scenario config/square.yaml --out "$work/square" --no-plots --quiet >"$work/sim.log" 2>&1 ||
    { cat "$work/sim.log" >&2; exit 1; }
  mkdir -p "$out/square"
  mv -f "$work/square/summary.json" "$out/square/summary.json"
  mv -f "$work/square/log.csv" "$log"  # a rename: a run reading the old log keeps reading it whole
fi
t_log=$(python3 -c "print(round($(stamp) - $t0, 1))")

# Two lanes side by side (2 CPUs): A, the runs under qemu-aarch64; this shell,
# callgrind. Their timings are not figures;
# the host's native runs come after, alone.
# --- lane A (background): everything under qemu-aarch64 -------------------------
max_samples=()
[ "$samples" -gt 0 ] && max_samples=(--max-samples "$samples")
(
  t0=$(stamp)
  qemu-aarch64 build-aarch64/bench/fc-probe --replay "$log" --samples "$samples" >"$work/probe-aarch64.json"
  echo "qemu_probe $(python3 -c "print(round($(stamp) - $t0, 1))")" >"$work/lane-a.times"
  for scheme in feedback_first prepare_then_feedback; do
    t0=$(stamp)
    qemu-aarch64 build-aarch64/firmware/tricopter-fc --replay "$log" --no-realtime --pace freerun \
      --rti-scheme "$scheme" "${max_samples[@]}" --summary-json "$work/emulated-$scheme.json" \
      >"$work/emulated-$scheme.out"
    echo "qemu_replay_$scheme $(python3 -c "print(round($(stamp) - $t0, 1))")" >>"$work/lane-a.times"
  done
) >"$work/lane-a.log" 2>&1 &
lane_a=$!

# --- the flight loop's frames: the cross build compiles src/flight_loop.cpp with
# -fstack-usage (src/CMakeLists.txt), so the .su file is the shipped object's own.
su_file=build-aarch64/src/CMakeFiles/tricopter_flight_loop.dir/flight_loop.cpp.su
[ -s "$su_file" ] || { say "no $su_file: build-aarch64/ predates its -fstack-usage (rebuild it)"; exit 1; }
cp "$su_file" "$work/flight_loop.su"

# --- this shell: callgrind, on a host build valgrind can run ----------------------
t0=$(stamp)
cg_build=build cg_flags="$(sed -n 's/^CMAKE_CXX_FLAGS_RELEASE:STRING=//p' build/CMakeCache.txt)"
if grep -q '^NMPC_NATIVE_ARCH:BOOL=ON' build/CMakeCache.txt; then cg_flags="$cg_flags -march=native"; fi
if ! (valgrind --tool=none -q build/bench/fc-probe --replay "$log" --samples 30; exit $?) \
    >"$work/valgrind-probe.out" 2>&1; then
  cg_build=build-callgrind
  cg_flags="-O3 -DNDEBUG -march=x86-64-v3 (valgrind $(valgrind --version | sed 's/valgrind-//') cannot run the AVX-512 code of build/, -march=native)"
  if [ ! -f build-callgrind/build.ninja ]; then
    say "configuring build-callgrind/ (x86-64-v3: build/ runs AVX-512 code valgrind cannot decode)"
    cmake -S . -B build-callgrind -G Ninja -DCMAKE_BUILD_TYPE=Release -DNMPC_NATIVE_ARCH=OFF \
      -DCMAKE_CXX_FLAGS=-march=x86-64-v3 >"$work/build-callgrind.log" 2>&1 ||
      { cat "$work/build-callgrind.log" >&2; exit 1; }
  fi
  cmake --build build-callgrind --target fc-probe >>"$work/build-callgrind.log" 2>&1 ||
    { cat "$work/build-callgrind.log" >&2; exit 1; }
fi
t_build_cg=$(python3 -c "print(round($(stamp) - $t0, 1))")

t0=$(stamp)
mkdir -p "$work/callgrind"
valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no \
  --callgrind-out-file="$work/callgrind/callgrind.out" \
  "$cg_build/bench/fc-probe" --replay "$log" --samples "$cg_steps" --rti-scheme feedback_first --callgrind \
  >"$work/probe-callgrind.json" 2>"$work/callgrind.log" || { cat "$work/callgrind.log" >&2; exit 1; }
t_cg=$(python3 -c "print(round($(stamp) - $t0, 1))")

wait "$lane_a" || { cat "$work/lane-a.log" >&2; say "the qemu-aarch64 runs failed"; exit 1; }

# --- host, natively (alone: these are timings) ---------------------------------
t0=$(stamp)
build/bench/fc-probe --replay "$log" --samples "$samples" >"$work/probe-host.json"
for scheme in feedback_first prepare_then_feedback; do
  build/firmware/tricopter-fc --replay "$log" --no-realtime --pace freerun --rti-scheme "$scheme" \
    "${max_samples[@]}" --summary-json "$work/host-$scheme.json" >"$work/host-$scheme.out"
done
t_host=$(python3 -c "print(round($(stamp) - $t0, 1))")

aarch64-linux-gnu-size -B build-aarch64/firmware/tricopter-fc >"$work/size.txt"
t_total=$(python3 -c "print(round($(stamp) - $t_start, 1))")

# --- the report --------------------------------------------------------------
export FR_MODE=$mode FR_LOG=$log FR_WORK=$work FR_JSON=$json FR_CG_BUILD=$cg_build FR_CG_FLAGS=$cg_flags
export FR_T_BUILD_MAIN=$t_build_main FR_T_LOG=$t_log FR_T_BUILD_CG=$t_build_cg FR_T_CG=$t_cg
export FR_T_HOST=$t_host FR_T_TOTAL=$t_total
export FR_QEMU="$(qemu-aarch64 --version | head -1)" FR_VALGRIND="$(valgrind --version)"
export FR_CROSS_FLAGS="$(sed -n 's/^NMPC_AARCH64_CPU_FLAGS:STRING=//p' build-aarch64/CMakeCache.txt)"
export FR_CROSS_CXX="$(aarch64-linux-gnu-g++ -dumpfullversion 2>/dev/null || aarch64-linux-gnu-g++ -dumpversion)"
python3 - <<'EOF'
import glob, json, math, os, re, statistics

env = os.environ
work = env["FR_WORK"]

def load(name):
    with open(os.path.join(work, name)) as f:
        return json.load(f)

def cpu_model():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown CPU"

host_cpu = f"{cpu_model()}, {os.cpu_count()} CPUs"

# 1. the binary
fields = open(os.path.join(work, "size.txt")).read().split("\n")[1].split()
binary_path = "build-aarch64/firmware/tricopter-fc"
binary = {"path": binary_path, "text": int(fields[0]), "data": int(fields[1]), "bss": int(fields[2]),
          "file_bytes": os.path.getsize(binary_path), "tool": "aarch64-linux-gnu-size (Berkeley)"}

# 2., 3. the probes
pa, ph = load("probe-aarch64.json"), load("probe-host.json")
assert pa["target"] == "aarch64" and ph["target"] == "x86_64", (pa["target"], ph["target"])

su_entries = []
for line in open(glob.glob(os.path.join(work, "flight_loop.su"))[0]):
    where_name, size, kind = line.rstrip("\n").rsplit("\t", 2)
    m = re.match(r"(.*?):(\d+):(\d+):(.*)", where_name)
    su_entries.append({"function": m.group(4), "where": f"{os.path.relpath(m.group(1))}:{m.group(2)}",
                       "bytes": int(size), "kind": kind})
su_entries.sort(key=lambda e: -e["bytes"])
members = [e for e in su_entries if "tricopter::FlightLoop::" in e["function"]]

stack = {
    "method": "stack painting (bench/stack_meter.hpp, fc-probe): peak of FlightLoop feedback() + prepare() "
              "over the replay's first samples on a painted 1 MiB thread stack, the empty thread's use subtracted",
    "rti_scheme": pa["replay"]["rti_scheme"],
    "samples": pa["replay"]["samples"],
    "liftoff_sample": pa["flight"]["liftoff_sample"],
    "aarch64_bytes": pa["stack"]["peak_bytes"],
    "aarch64_run": "fc-probe under qemu-aarch64",
    "host_bytes": ph["stack"]["peak_bytes"],
    "host_run": "fc-probe of build/ (x86-64), native",
    "stack_usage": {
        "what": "gcc -fstack-usage of src/flight_loop.cpp in build-aarch64/ (its own compile): frames of the "
                "functions in the flight loop's translation unit (FlightLoop and the solver templates it "
                "instantiates); one frame each, not a call chain",
        "largest_bytes": su_entries[0]["bytes"],
        "largest": su_entries[0],
        "largest_flight_loop_member_bytes": members[0]["bytes"] if members else 0,
        "largest_flight_loop_member": members[0] if members else None,
        "top": su_entries[:5],
    },
}

# 4. callgrind: one dump per feedback() and per prepare() call
regions = {"feedback": {}, "prepare": {}}
prefix = "desc: Trigger: Client Request: "
for path in glob.glob(os.path.join(work, "callgrind", "callgrind.out.*")):
    trigger, total = None, None
    with open(path) as f:
        for line in f:
            if line.startswith(prefix):
                trigger = line[len(prefix):].strip()
            elif line.startswith("totals:") or (total is None and line.startswith("summary:")):
                total = int(line.split()[1])
    if trigger is None:
        continue
    what, k = trigger.split()
    regions[what][int(k)] = total if total is not None else 0
pc = load("probe-callgrind.json")
steps = pc["replay"]["samples"]
for what in regions:
    assert sorted(regions[what]) == list(range(steps)), f"callgrind: {len(regions[what])} {what} dumps, {steps} steps"

def figures(per_step):
    values = [per_step[k] for k in range(steps)]
    worst = max(range(steps), key=lambda k: values[k])
    later = max(range(1, steps), key=lambda k: values[k])
    return {"mean": round(statistics.fmean(values), 1), "median": statistics.median(values),
            "max": values[worst], "max_step": worst, "min": min(values),
            "max_from_step_1": values[later], "max_from_step_1_step": later}

total = {k: regions["feedback"][k] + regions["prepare"][k] for k in range(steps)}
instructions = {
    "label": "x86-64 HOST instructions (callgrind Ir), not aarch64: instructions per FlightLoop call over the "
             "counted steps, collection on only around feedback() and prepare() (start-up, the log and the "
             "replay copies not counted)",
    "valgrind": env["FR_VALGRIND"],
    "build": env["FR_CG_BUILD"],
    "flags": env["FR_CG_FLAGS"],
    "rti_scheme": pc["replay"]["rti_scheme"],
    "steps": steps,
    "liftoff_sample": pc["flight"]["liftoff_sample"],
    "note": "step 0 is the cold start: in feedback_first, a feedback() with no prepare() before it prepares "
            "the solvers itself; max_from_step_1 leaves it out",
    "feedback": figures(regions["feedback"]),
    "prepare": figures(regions["prepare"]),
    "total": figures(total),
}

# 5. the replays
def replay(prefix):
    out = {}
    for scheme in ("feedback_first", "prepare_then_feedback"):
        s = load(f"{prefix}-{scheme}.json")
        out[scheme] = {"samples": s["samples"], "latency_us": s["latency_us"], "step_us": s["step_us"],
                       "solver_failures": s["solver_failures"], "deadline_misses": s["deadline_misses"],
                       "max_command_difference": s["replay"]["max_command_difference"]}
    return out

replays = {
    "command": "tricopter-fc --replay LOG --no-realtime --pace freerun --rti-scheme S",
    "latency": "measurement received -> command sent [us]; step: feedback + preparation [us]; "
               "max_command_difference: largest |command - the log's recorded command| (Om1..3 rad/s, mu rad); "
               "the log was flown with log.rti_scheme, so only that scheme's replay is expected to match it",
    "emulated": {"label": f"aarch64 build under {env['FR_QEMU']} on {host_cpu}: emulated, a correctness run, "
                          "not a speed figure", **replay("emulated")},
    "host": {"label": f"host build (build/, x86-64) natively on {host_cpu}", "cpu": host_cpu, **replay("host")},
}

rows = pa["replay"]["rows"]
with open(os.path.join(os.path.dirname(env["FR_LOG"]), "summary.json")) as f:
    log_summary = json.load(f)
report = {
    "mode": env["FR_MODE"],
    "log": {"path": env["FR_LOG"], "scenario": "config/square.yaml", "rows": rows,
            "rti_scheme": log_summary.get("rti_scheme", "unknown")},
    "toolchain": f"aarch64-linux-gnu-g++ {env['FR_CROSS_CXX']} ({env['FR_CROSS_FLAGS']}, -O3, static)",
    "binary": binary,
    "object_bytes": pa["object_bytes"],
    "object_bytes_host": ph["object_bytes"],
    "stack": stack,
    "instructions": instructions,
    "replay": replays,
    "timing_s": {"builds": float(env["FR_T_BUILD_MAIN"]), "log": float(env["FR_T_LOG"]),
                 "callgrind_build": float(env["FR_T_BUILD_CG"]), "callgrind_run": float(env["FR_T_CG"]),
                 "host_runs": float(env["FR_T_HOST"]), "total": float(env["FR_T_TOTAL"])},
}
for line in open(os.path.join(work, "lane-a.times")):
    fields = line.split()
    report["timing_s"][fields[0]] = float(fields[1])

path = env["FR_JSON"]
doc = {}
if os.path.exists(path):
    try:
        with open(path) as f:
            doc = json.load(f)
        if not isinstance(doc, dict):
            doc = {}
    except ValueError:
        doc = {}
doc["aarch64"] = report
with open(path, "w") as f:
    json.dump(doc, f, indent=2)
    f.write("\n")

# The printed report.
ob, oh = report["object_bytes"], report["object_bytes_host"]
print(f"firmware report, aarch64 ({env['FR_MODE']}; log {env['FR_LOG']}, {rows} rows)")
print(f"  tricopter-fc            text {binary['text']}  data {binary['data']}  bss {binary['bss']}  "
      f"file {binary['file_bytes']} bytes")
print(f"  objects [bytes]         {'aarch64':>10} {'x86-64':>10}")
for key in ("estimator", "high_solver", "low_solver", "flight_loop"):
    print(f"    {key:<21} {ob[key]:>10} {oh[key]:>10}")
print(f"  stack of one step       aarch64 {stack['aarch64_bytes']} B, host {stack['host_bytes']} B "
      f"(painted, {stack['samples']} samples, {stack['rti_scheme']}; lift-off at sample {stack['liftoff_sample']})")
su = stack["stack_usage"]
print(f"    -fstack-usage         largest frame {su['largest_bytes']} B: {su['largest']['function'][:90]}")
print(f"  x86-64 host instructions per step (callgrind, {steps} steps, {instructions['rti_scheme']}, "
      f"{instructions['build']})")
for key in ("feedback", "prepare", "total"):
    f = instructions[key]
    print(f"    {key:<21} mean {f['mean']:>9.0f}  median {f['median']:>9.0f}  max {f['max']:>9} (step {f['max_step']}), "
          f"from step 1 {f['max_from_step_1']:>9} (step {f['max_from_step_1_step']})")
for where in ("emulated", "host"):
    print(f"  {replays[where]['label']}")
    for scheme in ("feedback_first", "prepare_then_feedback"):
        r = replays[where][scheme]
        la, st = r["latency_us"], r["step_us"]
        print(f"    {scheme:<22} {r['samples']:>5} samples  latency median {la['median']:.1f} p99 {la['p99']:.1f} "
              f"max {la['max']:.1f} us; step median {st['median']:.1f} p99 {st['p99']:.1f} max {st['max']:.1f} us")
shown = os.path.relpath(path) if not os.path.relpath(path).startswith("..") else path
print(f"  took {report['timing_s']['total']} s; JSON: {shown} (key \"aarch64\")")
EOF

rm -rf "$work/callgrind" "$out/last-$mode"
mv "$work" "$out/last-$mode"
work=$out/last-$mode

if [ "$check" = 1 ]; then
  FR_JSON=$json python3 - <<'EOF'
import json, math, os
doc = json.load(open(os.environ["FR_JSON"]))["aarch64"]
missing, bad = [], []

def get(path):
    node = doc
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            missing.append(path)
            return None
        node = node[key]
    return node

positive = ["binary.text", "binary.data", "binary.bss", "binary.file_bytes", "stack.aarch64_bytes",
            "stack.host_bytes", "stack.samples", "stack.stack_usage.largest_bytes", "instructions.steps"]
positive += [f"{w}.{k}" for w in ("object_bytes", "object_bytes_host")
             for k in ("estimator", "high_solver", "low_solver", "flight_loop")]
positive += [f"instructions.{r}.{s}" for r in ("feedback", "prepare", "total")
             for s in ("mean", "median", "max", "max_from_step_1")]
positive += [f"replay.{w}.{scheme}.{q}.{s}" for w in ("emulated", "host")
             for scheme in ("feedback_first", "prepare_then_feedback")
             for q in ("latency_us", "step_us") for s in ("median", "p99", "max")]
positive += [f"replay.{w}.{scheme}.samples" for w in ("emulated", "host")
             for scheme in ("feedback_first", "prepare_then_feedback")]
for path in positive:
    v = get(path)
    if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0):
        bad.append(f"{path} = {v!r}")
for path in ("instructions.label", "replay.emulated.label", "replay.host.label", "replay.host.cpu"):
    if not get(path):
        bad.append(f"{path} empty")

def walk(node, path):  # every number anywhere: finite
    if isinstance(node, dict):
        for k, v in node.items():
            walk(v, f"{path}.{k}" if path else k)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            walk(v, f"{path}[{i}]")
    elif isinstance(node, float) and not math.isfinite(node):
        bad.append(f"{path} = {node!r}")

walk(doc, "")
if doc.get("stack", {}).get("liftoff_sample", -1) < 0:
    bad.append("the replay never lifted off (stack.liftoff_sample < 0)")
if missing or bad:
    for m in missing:
        print(f"firmware-report check: missing {m}")
    for b in bad:
        print(f"firmware-report check: {b}")
    raise SystemExit(1)
print(f"firmware-report check: {len(positive)} figures present, positive and finite")
EOF
fi

[ "$only" = aarch64 ] || cortex_m7_report
