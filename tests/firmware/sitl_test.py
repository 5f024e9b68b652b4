#!/usr/bin/env python3
"""Software-in-the-loop tests: tricopter-fc (native, or aarch64 under qemu-aarch64)
against tricopter-sim's CVODE plant over the UDP link.

usage: sitl_test.py CHECK --sim SIM --fc FC [--fc-arg ARG ...] --config DIR --work DIR
  CHECK: square    the square scenario in lock-step meets the acceptance figures
                   and is within 1 % of the in-process run's position RMSE
         fuzz      thousands of bad packets at the firmware's port while it flies:
                   the flight is identical to an undisturbed one, every bad packet counted
         kill      the firmware killed mid-flight: the simulator ends with a clear
                   error within its timeout, the log so far readable
         realtime  the plant paced by the wall clock, the firmware on its own timer:
                   take-off and hover, deadline misses and latency reported
         replay    the firmware replays a host in-process run's measurements and gives
                   the recorded commands (to the log's precision)
FC may be several words (an emulator and the binary).
"""
import argparse
import csv
import json
import os
import random
import shlex
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def free_port(kind=socket.SOCK_DGRAM):
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Firmware:
    """tricopter-fc --sitl PORT as a child process, its output in a file."""

    def __init__(self, fc, work, name, extra=()):
        self.port = free_port()
        self.out_path = os.path.join(work, name + ".fc.txt")
        self.out = open(self.out_path, "w")
        cmd = fc + ["--sitl", str(self.port), "--no-realtime"] + list(extra)
        print("firmware: " + " ".join(shlex.quote(c) for c in cmd), flush=True)
        self.proc = subprocess.Popen(cmd, stdout=self.out, stderr=subprocess.STDOUT)
        deadline = time.time() + 60
        while "listening on" not in self.text():
            if self.proc.poll() is not None:
                fail("tricopter-fc exited before listening:\n" + self.text())
            if time.time() > deadline:
                fail("tricopter-fc did not start listening within 60 s")
            time.sleep(0.05)

    def text(self):
        with open(self.out_path) as f:
            return f.read()

    def wait(self, timeout=60):
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            fail("tricopter-fc did not exit after the run:\n" + self.text())
        self.out.close()
        return rc


def run_sim(sim, args, timeout=900):
    cmd = [sim, "--no-plots", "--quiet"] + args
    print("simulator: " + " ".join(shlex.quote(c) for c in cmd), flush=True)
    t0 = time.time()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
    return p.returncode, p.stdout, time.time() - t0


def summary(out_dir):
    with open(os.path.join(out_dir, "summary.json")) as f:
        return json.load(f)


def read_log(out_dir):
    with open(os.path.join(out_dir, "log.csv"), newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    for i, r in enumerate(body):
        if len(r) != len(header):
            fail("log.csv row %d has %d cells, the header %d" % (i + 2, len(r), len(header)))
        for c in r:
            float(c)
    return header, body


def fly_sitl(a, name, scenario, sim_extra=(), fc_extra=(), during=None):
    out = os.path.join(a.work, name)
    fw = Firmware(a.fc, a.work, name, fc_extra)
    result = {}
    if during:
        t = threading.Thread(target=lambda: result.update(during(fw)))
        t.start()
    rc, text, secs = run_sim(a.sim, ["--scenario", scenario, "--out", out, "--sitl", "127.0.0.1:%d" % fw.port]
                             + list(sim_extra))
    if during:
        t.join()
    fw_rc = fw.wait()
    print(text)
    print(fw.text())
    if rc != 0:
        fail("tricopter-sim --sitl failed (rc %d)" % rc)
    if fw_rc != 0:
        fail("tricopter-fc exited with %d" % fw_rc)
    print("%s: flown in %.1f s" % (name, secs))
    return out, result


def check_acceptance(s, label):
    rmse = s["rmse_position_m"]
    att = s["rmse_attitude_deg"]
    paper = s["paper"]["rmse_attitude_deg"]
    for axis, limit in (("x", 0.25), ("y", 0.25), ("z", 0.17)):
        if not rmse[axis] <= limit:
            fail("%s: position RMSE %s = %.4f m > %.2f m" % (label, axis, rmse[axis], limit))
    for axis in ("phi", "theta", "psi"):
        if not att[axis] <= paper[axis]:
            fail("%s: attitude RMSE %s = %.3f deg above the paper's %.2f" % (label, axis, att[axis], paper[axis]))
    if s["bound_violations"] != 0:
        fail("%s: %d bound violations" % (label, s["bound_violations"]))
    if s["solver_failures"] != 0:
        fail("%s: %d solver failures" % (label, s["solver_failures"]))
    for k in ("K_F", "K_tau"):
        if not s["param_error_after_settle"][k] <= 0.05:
            fail("%s: %s error %.4f > 5 %%" % (label, k, s["param_error_after_settle"][k]))


def check_link_clean(s, label):
    l = s["sitl"]
    if not l["firmware_reported"]:
        fail(label + ": the firmware sent no report")
    if (l["packets_rejected"] != l["duplicates"] or l["duplicates"] > l["retransmissions"] or l["command_timeouts"]
            or l["firmware"]["packets_rejected"] != l["firmware"]["rejected_by_reason"]["duplicate"]
            or l["firmware"]["rejected_by_reason"]["duplicate"] > l["retransmissions"]):
        fail(label + ": rejected packets or timeouts on a clean link: " + json.dumps(l))
    if l["firmware"]["samples"] != s["samples"]:
        fail("%s: the firmware answered %d samples of %d" % (label, l["firmware"]["samples"], s["samples"]))


def square(a):
    scheme = a.rti_scheme
    scenario = os.path.join(a.config, "square.yaml")
    ref_out = os.path.join(a.work, "square-in-process")
    rc, text, secs = run_sim(a.sim, ["--scenario", scenario, "--out", ref_out, "--rti-scheme", scheme])
    print(text)
    if rc != 0:
        fail("in-process run failed")
    out, _ = fly_sitl(a, "square-sitl", scenario, fc_extra=["--rti-scheme", scheme])
    s, ref = summary(out), summary(ref_out)
    check_acceptance(s, "SITL")
    check_link_clean(s, "SITL")
    for axis in ("x", "y", "z"):
        got, want = s["rmse_position_m"][axis], ref["rmse_position_m"][axis]
        rel = abs(got - want) / want
        print("position RMSE %s: SITL %.5f m, in-process %.5f m, difference %.3f %%" % (axis, got, want, 100 * rel))
        if rel > 0.01:
            fail("SITL position RMSE %s differs from the in-process run's by %.2f %% (> 1 %%)" % (axis, 100 * rel))
    print("PASS: square in the loop, %s, latency %s us" % (scheme, json.dumps(s["sitl"]["latency_us"])))


# --- packets for the fuzzer (the layout of firmware/protocol/sitl_protocol.hpp)
MAGIC = b"TRIC"


VERSION = 2  # firmware/protocol/sitl_protocol.hpp kVersion


def datagram(version, mtype, seq, stamp, payload):
    body = MAGIC + struct.pack("<BBHIQ", version, mtype, len(payload), seq, stamp) + payload
    return body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)


def measurement_payload(rng):
    vals = [rng.uniform(-1, 1) for _ in range(12)] + [800.0, 800.0, 800.0, 0.0] + [0.0, 0.0, 1.5] * 31
    return struct.pack("<%dd" % len(vals), *vals)


def bad_packets(rng, n):
    """n datagrams the firmware must refuse, with the reason each must be counted under."""
    out = []
    for i in range(n):
        kind = i % 8
        good = datagram(VERSION, 1, 0, 0, measurement_payload(rng))
        if kind == 0:
            out.append((bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 1200))), None))
        elif kind == 1:  # one flipped bit after the magic: CRC
            b = bytearray(good)
            pos = rng.randrange(8, len(b))
            b[pos] ^= 1 << rng.randrange(8)
            out.append((bytes(b), "bad_crc"))
        elif kind == 2:
            out.append((good[: rng.randrange(0, len(good))], "truncated"))
        elif kind == 3:
            out.append((datagram(VERSION + 1, 1, 5, 0, measurement_payload(rng)), "bad_version"))
        elif kind == 4:  # a command sent to the firmware
            out.append((datagram(VERSION, 2, 5, 0, bytes(333)), "bad_type"))
        elif kind == 5:
            out.append((datagram(VERSION, 1, 5, 0, measurement_payload(rng)[:-8]), "bad_length"))
        elif kind == 6:  # valid but older than what the simulator already sent
            out.append((good, "stale"))
        else:
            out.append((b"XRIC" + good[4:], "bad_magic"))
    return out


def udp_drops(fw_port):
    """The kernel's per-socket drop counts (/proc/net/udp), for a failure message."""
    try:
        with open("/proc/net/udp") as f:
            return [l.split()[1] + " drops " + l.split()[-1] for l in f.readlines()[1:] if l.split()[-1] != "0"]
    except OSError:
        return "unknown"


def fuzz(a):
    scenario = os.path.join(a.config, a.scenario or "square.yaml")
    clean, _ = fly_sitl(a, "fuzz-clean", scenario, sim_extra=["--sitl-timeout", "30"])
    rng = random.Random(2018)
    packets = bad_packets(rng, a.packets)

    def attack(fw):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        time.sleep(a.attack_after)  # the flight has started: sequence 0 is stale by now
        for i, (p, _) in enumerate(packets):
            s.sendto(p, ("127.0.0.1", fw.port))
            if i % 20 == 19:
                time.sleep(0.002)  # stay below the socket buffer: every packet must arrive to be counted
        return {"sent": len(packets)}

    fuzzed, result = fly_sitl(a, "fuzz-attacked", scenario, sim_extra=["--sitl-timeout", "30"], during=attack)
    s = summary(fuzzed)
    fw = s["sitl"]["firmware"]
    print("fuzzer sent %d bad packets; the firmware rejected %d: %s" % (result["sent"], fw["packets_rejected"],
                                                                        json.dumps(fw["rejected_by_reason"])))
    # Retransmissions of the simulator's own (lost) measurements are refused as duplicates too.
    own = fw["rejected_by_reason"]["duplicate"]
    if own > s["sitl"]["retransmissions"]:
        fail("%d duplicates counted but only %d retransmissions" % (own, s["sitl"]["retransmissions"]))
    if fw["packets_rejected"] - own != result["sent"]:
        fail("the firmware counted %d rejected packets of %d bad ones (+%d duplicates); kernel drops on its port: %s"
             % (fw["packets_rejected"] - own, result["sent"], own, udp_drops(fw_port=None)))
    for reason in ("bad_crc", "truncated", "bad_version", "bad_type", "bad_length", "stale", "bad_magic"):
        want = sum(1 for _, r in packets if r == reason)
        if fw["rejected_by_reason"][reason] < want:
            fail("%s: %d counted, %d sent" % (reason, fw["rejected_by_reason"][reason], want))
    if s["sitl"]["packets_rejected"] != s["sitl"]["duplicates"] or s["sitl"]["command_timeouts"]:
        fail("the simulator saw bad commands or timeouts: " + json.dumps(s["sitl"]))
    if fw["samples"] != s["samples"]:
        fail("the firmware answered %d samples of %d" % (fw["samples"], s["samples"]))
    h1, rows1 = read_log(clean)
    h2, rows2 = read_log(fuzzed)
    keep = [i for i, name in enumerate(h1) if not name.endswith("_us")]
    if h1 != h2 or len(rows1) != len(rows2):
        fail("the logs differ in shape")
    for k, (r1, r2) in enumerate(zip(rows1, rows2)):
        if [r1[i] for i in keep] != [r2[i] for i in keep]:
            fail("the attacked flight differs from the clean one at row %d" % (k + 2))
    print("PASS: %d bad packets refused and counted; the flight identical to the undisturbed one (%d samples)"
          % (result["sent"], len(rows1)))


def kill(a):
    scenario = os.path.join(a.config, "square.yaml")
    out = os.path.join(a.work, "kill")
    timeout_s = 3.0
    fw = Firmware(a.fc, a.work, "kill")
    cmd = [a.sim, "--no-plots", "--quiet", "--scenario", scenario, "--out", out, "--sitl", "127.0.0.1:%d" % fw.port,
           "--sitl-timeout", str(timeout_s)]
    sim = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(a.kill_after)
    if sim.poll() is not None:
        fail("the simulator ended before the firmware was killed:\n" + sim.stdout.read())
    fw.proc.send_signal(signal.SIGKILL)
    killed = time.time()
    fw.wait()
    try:
        text, _ = sim.communicate(timeout=timeout_s + 20)
    except subprocess.TimeoutExpired:
        sim.kill()
        fail("the simulator did not end within %.0f s of the firmware's death" % (timeout_s + 20))
    took = time.time() - killed
    print(text)
    if sim.returncode == 0:
        fail("the simulator exited 0 after losing the firmware")
    if "no command from the firmware" not in text:
        fail("no clear error message")
    if took > timeout_s + 5:
        fail("the simulator took %.1f s to give up (timeout %.0f s)" % (took, timeout_s))
    header, rows = read_log(out)
    if not rows or len(rows) >= 6001:
        fail("log.csv has %d rows: not a flight cut short" % len(rows))
    print("PASS: firmware killed after %.1f s; the simulator gave up after %.1f s with a clear error; "
          "log.csv readable with %d complete rows" % (a.kill_after, took, len(rows)))


def realtime(a):
    scenario = os.path.join(a.config, "hover.yaml")
    out, _ = fly_sitl(a, "realtime", scenario, sim_extra=["--sitl-realtime", "--sitl-timeout", "5"],
                      fc_extra=["--pace", "timer"])
    s = summary(out)
    l = s["sitl"]
    header, rows = read_log(out)
    z = [float(r[header.index("z")]) for r in rows]
    t = [float(r[header.index("t")]) for r in rows]
    hover = [zz for tt, zz in zip(t, z) if tt >= 3.0]
    zerr = max(abs(zz - 1.5) for zz in hover)
    print("real time: %d samples, %d without their command in time, firmware deadline misses %d, latency %s us, "
          "max |z - 1.5| after 3 s %.3f m" % (s["samples"], l["command_timeouts"], l.get("deadline_misses", -1),
                                              json.dumps(l.get("latency_us")), zerr))
    if not l["firmware_reported"]:
        fail("no report from the firmware")
    if l["command_timeouts"] > 0.1 * s["samples"]:
        fail("%d of %d samples had no command in time" % (l["command_timeouts"], s["samples"]))
    if zerr > 0.25:
        fail("did not take off and hover: |z - 1.5| = %.3f m after 3 s" % zerr)
    print("PASS: real-time take-off and hover")


def replay(a):
    scenario = os.path.join(a.config, "square.yaml")
    out = os.path.join(a.work, "recorded")
    rc, text, _ = run_sim(a.sim, ["--scenario", scenario, "--out", out, "--rti-scheme", "prepare_then_feedback"])
    if rc != 0:
        print(text)
        fail("in-process run failed")
    result = os.path.join(a.work, "replay.json")
    cmd = a.fc + ["--replay", os.path.join(out, "log.csv"), "--rti-scheme", "prepare_then_feedback", "--no-realtime",
                  "--max-samples", str(a.samples), "--summary-json", result]
    print("firmware: " + " ".join(shlex.quote(c) for c in cmd), flush=True)
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=900)
    print(p.stdout)
    if p.returncode != 0:
        fail("the replay failed")
    with open(result) as f:
        r = json.load(f)["replay"]
    d = r["max_command_difference"]
    if r["compared"] != a.samples:
        fail("%d commands compared, %d replayed" % (r["compared"], a.samples))
    # log.csv keeps 10 significant digits of the ~800 rad/s commands: 1e-7 is its resolution.
    if max(d[:3]) > 1e-5 or d[3] > 1e-7:
        fail("the replayed commands differ from the recorded ones by %s (rad/s, rad)" % d)
    print("PASS: %d samples replayed; largest difference from the recorded commands %.2g rad/s, %.2g rad"
          % (r["compared"], max(d[:3]), d[3]))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("check", choices=["square", "fuzz", "kill", "realtime", "replay"])
    p.add_argument("--sim", required=True)
    p.add_argument("--fc", required=True, help="the firmware command (may include an emulator)")
    p.add_argument("--config", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--rti-scheme", default="prepare_then_feedback")
    p.add_argument("--packets", type=int, default=4000)
    p.add_argument("--kill-after", type=float, default=1.0)
    p.add_argument("--samples", type=int, default=6001, help="replay: samples to replay")
    p.add_argument("--scenario", help="fuzz: the scenario file in --config (default square.yaml; its flight must "
                   "outlast the attack)")
    p.add_argument("--attack-after", type=float, default=0.3, help="fuzz: seconds from the start to the attack")
    a = p.parse_args()
    a.fc = shlex.split(a.fc)
    os.makedirs(a.work, exist_ok=True)
    {"square": square, "fuzz": fuzz, "kill": kill, "realtime": realtime, "replay": replay}[a.check](a)


if __name__ == "__main__":
    main()
