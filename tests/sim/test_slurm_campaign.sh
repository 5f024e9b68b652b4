#!/usr/bin/env bash
# Issue #10 section 4: a tricopter-mc campaign through a REAL single-node Slurm.
#   test_slurm_campaign.sh TRICOPTER_MC SCENARIO
# Starts munged, slurmctld -D and slurmd -D on localhost from a slurm.conf in a
# temporary folder (no cgroups, free ports), waits for the node to be idle, flies
# the 8-run campaign locally and as `tricopter-mc --slurm` (an array of 4 slices
# and a dependent merge job), waits for the merge by polling squeue, and checks
# that runs.csv (all but the wall_* columns) and report.json's figures are the
# local campaign's. Stops every daemon on exit, failure and interruption alike.
# Exit 77 (ctest SKIP_RETURN_CODE) only where the daemons cannot be started.
set -uo pipefail
MC=$1
SCENARIO=$2
RUNS=8
TASKS=4
SEED=123

skip() { echo "SKIP: $*"; exit 77; }
fail() { echo "FAIL: $*"; FAILED=1; exit 1; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

for tool in munged mungekey slurmctld slurmd sbatch squeue sinfo scontrol python3; do
  command -v "$tool" >/dev/null 2>&1 || skip "$tool is not installed (slurm-wlm, munge: bash scripts/setup.sh)"
done
[ "$(id -u)" -eq 0 ] || skip "slurmd and munged are started as root here, and this is user $(id -un)"

T0=$(now)
D=$(mktemp -d /tmp/mc_slurm.XXXXXX)
chmod 0755 "$D"  # munged refuses a folder others can write to
FAILED=0
CTLD_PID=""
SLURMD_PID=""

cleanup() {
  local rc=$?
  if [ -n "$CTLD_PID" ]; then
    SLURM_CONF="$D/slurm.conf" scontrol shutdown >/dev/null 2>&1
    for _ in $(seq 50); do  # both end within ~1 s
      alive=0
      for pid in $CTLD_PID $SLURMD_PID; do kill -0 "$pid" 2>/dev/null && alive=1; done
      [ "$alive" -eq 0 ] && break
      sleep 0.1
    done
  fi
  for pid in $CTLD_PID $SLURMD_PID; do kill -9 "$pid" 2>/dev/null; done
  if [ -f "$D/munged.pid" ]; then
    munged_pid=$(cat "$D/munged.pid")
    kill "$munged_pid" 2>/dev/null
    # It writes its seed file as it ends: wait, or that file outlives the rm below.
    for _ in $(seq 50); do kill -0 "$munged_pid" 2>/dev/null || break; sleep 0.1; done
  fi
  if [ "$FAILED" -ne 0 ] || { [ "$rc" -ne 0 ] && [ "$rc" -ne 77 ]; }; then
    for log in slurmctld.log slurmd.log munged.log; do
      [ -f "$D/$log" ] && { echo "--- $log (last lines)"; tail -n 15 "$D/$log"; }
    done
    for out in "$D"/slurm/slurm/*.out; do
      [ -f "$out" ] && { echo "--- $out"; tail -n 5 "$out"; }
    done
  fi
  rm -rf "$D"
  echo "MonteCarlo.slurm: $(since "$T0") s in all"
}
trap cleanup EXIT
trap 'fail "interrupted"' INT TERM

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

# munge: key, socket, pid and seed files in the one root-owned 0755 folder.
mungekey --create --keyfile="$D/munge.key" >/dev/null 2>&1 || skip "mungekey --create failed"
munged --key-file="$D/munge.key" --socket="$D/munge.sock" --pid-file="$D/munged.pid" \
  --seed-file="$D/munged.seed" --log-file="$D/munged.log" >/dev/null 2>&1 ||
  skip "munged did not start: $(tail -n 1 "$D/munged.log" 2>/dev/null)"

mkdir -p "$D/state" "$D/spool"
cat > "$D/slurm.conf" <<EOF
ClusterName=mctest
SlurmctldHost=localhost
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
AuthType=auth/munge
AuthInfo=socket=$D/munge.sock
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MailProg=/bin/true
NodeName=localhost CPUs=$(nproc)
PartitionName=debug Nodes=ALL Default=YES State=UP
EOF
export SLURM_CONF="$D/slurm.conf"
slurmctld -D >/dev/null 2>&1 &
CTLD_PID=$!
slurmd -D >/dev/null 2>&1 &
SLURMD_PID=$!
state=""
for _ in $(seq 300); do
  state=$(sinfo -h -n localhost -o %t 2>/dev/null)
  [ "$state" = "idle" ] && break
  kill -0 "$CTLD_PID" 2>/dev/null && kill -0 "$SLURMD_PID" 2>/dev/null || break
  sleep 0.1
done
if [ "$state" != "idle" ]; then
  why="node state '${state:-none}'"
  kill -0 "$CTLD_PID" 2>/dev/null || why="slurmctld ended: $(tail -n 1 "$D/slurmctld.log" 2>/dev/null)"
  kill -0 "$SLURMD_PID" 2>/dev/null || why="slurmd ended: $(tail -n 1 "$D/slurmd.log" 2>/dev/null)"
  skip "Slurm did not come up within 30 s ($why)"
fi
echo "Slurm idle after $(since "$T0") s"

# The same campaign locally, for the comparison.
T_LOCAL=$(now)
"$MC" --scenario "$SCENARIO" --runs $RUNS --seed $SEED --jobs 2 --out "$D/local" >/dev/null 2>"$D/local.err" ||
  { [ $? -eq 2 ] && fail "local campaign: $(tail -n 3 "$D/local.err")"; }
echo "local campaign: $(since "$T_LOCAL") s"

T_SLURM=$(now)
ids=$("$MC" --slurm --slurm-tasks $TASKS --scenario "$SCENARIO" --runs $RUNS --seed $SEED --out "$D/slurm" 2>&1) ||
  fail "submission: $ids"
ARRAY=$(sed -n 's/^array_job_id=//p' <<<"$ids")
MERGE=$(sed -n 's/^merge_job_id=//p' <<<"$ids")
[ -n "$ARRAY" ] && [ -n "$MERGE" ] || fail "no job ids in: $ids"
echo "submitted: array job $ARRAY ($TASKS tasks), merge job $MERGE"
# The merge waits on the whole array (afterok); poll until both have left the queue.
left=""
for _ in $(seq 3000); do
  left=$(squeue -h -j "$ARRAY,$MERGE" -o "%i %T %r" 2>&1) || fail "squeue: $left"
  [ -z "$left" ] && break
  sleep 0.1
done
[ -z "$left" ] || fail "jobs still queued after 300 s: $left"
echo "Slurm campaign (submission to merged report): $(since "$T_SLURM") s"

# Every array task and the merge completed with exit code 0 (scontrol keeps them for MinJobAge, 300 s).
tasks_done=$(scontrol -o show job "$ARRAY" | grep -c "JobState=COMPLETED .*ExitCode=0:0" || true)
[ "$tasks_done" -eq $TASKS ] || fail "array tasks: $(scontrol -o show job "$ARRAY" | grep -o 'ArrayTaskId=[^ ]*\|JobState=[^ ]*\|ExitCode=[^ ]*' | tr '\n' ' ')"
merge_state=$(scontrol -o show job "$MERGE" | grep -o 'JobState=[^ ]* .*ExitCode=[^ ]*' | sed 's/ .* / /')
ls "$D"/slurm/slurm/task-"$ARRAY"_*.out >/dev/null 2>&1 || fail "no task output in $D/slurm/slurm"
[ -f "$D/slurm/report.json" ] || fail "the merge job ($merge_state) wrote no report.json"

python3 - "$D/local" "$D/slurm" <<'EOF' || fail "Slurm campaign differs from the local one"
import csv, json, sys
def rows(d):
    with open(d + "/runs.csv", newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in csv.DictReader(f)]
def report(d):
    with open(d + "/report.json") as f:
        r = json.load(f)
    return {k: r[k] for k in ("runs", "completed", "passed", "failed_runs", "figures")}, r["worst_run"]["index"]
local, slurm = rows(sys.argv[1]), rows(sys.argv[2])
ok = len(local) == 8 and local == slurm
ok = ok and all(r["completed"] == "1" for r in local)
ok = ok and report(sys.argv[1]) == report(sys.argv[2])
print("runs.csv (deterministic columns) and report figures equal:", ok, "-", len(local), "runs,",
      sum(r["passed"] == "1" for r in slurm), "passed")
sys.exit(0 if ok else 1)
EOF
echo "PASS"
