#!/usr/bin/env python3
"""The split cascade in the loop: tricopter-fc (NMHE + H-NMPC + allocation; native, or
aarch64 under qemu-aarch64) with --mcu, the L-NMPC on the Cortex-M7 image l-nmpc-link
under qemu-system-arm (mps2-an500, UART0 on a QEMU chardev TCP server), the host
simulator's CVODE plant in lock-step over the SITL protocol (sitl_test.py's helpers).

usage: split_sitl_test.py CHECK --sim SIM --fc FC --mcu-image ELF --qemu QEMU --config DIR --work DIR
  CHECK: short       4 s (take-off, hover): the link clean (every sample answered, no CRC
                     reject, no timeout), the MCU's command the loop's, the position RMSE
                     within 5 % of the in-process run's
         mcu_killed  the MCU killed 4 s into a 9 s flight: the flight computer sees the
                     link go, its own L-NMPC flies on, the supervisor enters the safe mode
                     and descends; the plant never leaves its bounds
         fc_stalled  the flight computer stopped (SIGSTOP) for 3 s: the MCU times out
                     (its link-loss frames, counted), the flight goes on
         square      config/square.yaml (the full flight; scripts/split_sitl.sh): the
                     acceptance figures, RMSE vs the in-process run's (within 5 %),
                     the link figures
FC may be several words (an emulator and the binary).
"""
import argparse
import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sitl_test import Firmware, check_acceptance, fail, free_port, run_sim, summary  # noqa: E402


class Mcu:
    """l-nmpc-link under qemu-system-arm, UART0 served on 127.0.0.1:port."""

    def __init__(self, a, name):
        self.port = free_port(socket.SOCK_STREAM)
        self.out_path = os.path.join(a.work, name + ".mcu.txt")
        self.out = open(self.out_path, "w")
        cmd = [a.qemu, "-M", "mps2-an500", "-nographic", "-monitor", "none",
               "-semihosting-config", "enable=on,target=native", "-kernel", a.mcu_image,
               "-append", str(a.mcu_link_timeout_ms),
               "-chardev", "socket,id=uart0,host=127.0.0.1,port=%d,server=on,wait=off,nodelay=on" % self.port,
               "-serial", "chardev:uart0"]
        print("mcu: " + " ".join(shlex.quote(c) for c in cmd), flush=True)
        self.proc = subprocess.Popen(cmd, stdout=self.out, stderr=subprocess.STDOUT)
        deadline = time.time() + 30
        while "l-nmpc-link: waiting" not in self.text():
            if self.proc.poll() is not None:
                fail("qemu-system-arm exited before the MCU started:\n" + self.text())
            if time.time() > deadline:
                fail("the MCU did not start within 30 s:\n" + self.text())
            time.sleep(0.05)

    def text(self):
        with open(self.out_path) as f:
            return f.read()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        self.out.close()


def short_scenario(a, name, duration_s):
    """config/square.yaml cut to duration_s (the first way-point: take-off and hover)."""
    with open(os.path.join(a.config, "square.yaml")) as f:
        text = f.read()
    text, n = re.subn(r"(?m)^duration_s:.*$", "duration_s: %.1f" % duration_s, text)
    if n != 1:
        fail("square.yaml has no duration_s line")
    path = os.path.join(a.work, name + ".yaml")
    model = os.path.relpath(os.path.join(os.path.abspath(a.config), "tricopter.yaml"), os.path.abspath(a.work))
    text = "model: %s\n" % model + text
    with open(path, "w") as f:
        f.write(text)
    return path


def fly_split(a, name, scenario, during=None):
    """One flight: the MCU, the flight computer with --mcu, the simulator; the three
    summaries (simulator, flight computer, MCU's text)."""
    mcu = Mcu(a, name)
    fc_json = os.path.join(a.work, name + ".fc.json")
    fw = Firmware(a.fc, a.work, name, ["--mcu", "tcp:127.0.0.1:%d" % mcu.port, "--mcu-timeout", str(a.mcu_timeout),
                                      "--rti-scheme", a.rti_scheme, "--summary-json", fc_json])
    out = os.path.join(a.work, name)
    result = {}
    if during:
        t = threading.Thread(target=lambda: result.update(during(fw, mcu)))
        t.start()
    rc, text, secs = run_sim(a.sim, ["--scenario", scenario, "--out", out, "--sitl", "127.0.0.1:%d" % fw.port,
                                     "--sitl-timeout", "20"])
    if during:
        t.join()
    fw_rc = fw.wait()
    mcu.stop()
    print(text)
    print(fw.text())
    print(mcu.text())
    if rc != 0:
        fail("tricopter-sim --sitl failed (rc %d)" % rc)
    if fw_rc != 0:
        fail("tricopter-fc exited with %d" % fw_rc)
    with open(fc_json) as f:
        fc = json.load(f)
    print("%s: flown in %.1f s" % (name, secs))
    return summary(out), fc, mcu.text()


def in_process(a, name, scenario):
    out = os.path.join(a.work, name)
    rc, text, _ = run_sim(a.sim, ["--scenario", scenario, "--out", out, "--rti-scheme", a.rti_scheme])
    if rc != 0:
        print(text)
        fail("in-process run failed")
    return summary(out)


def link_figures(fc):
    l = fc["mcu_link"]
    return ("frames %d sent, %d answered; MCU %d received; CRC rejects fc %d / MCU %d; timeouts fc %d / MCU %d; "
            "disconnected %d; late %d; round trip [us] median %.0f p99 %.0f max %.0f; link-lost samples %d; "
            "max |MCU command - loop command| %.3g" % (
                l["sent"], l["answered"], l["mcu_frames_received"], l["crc_rejects"], l["mcu_crc_rejects"],
                l["timeouts"], l["mcu_timeouts"], l["disconnected"], l["late"], l["round_trip_us"]["median"],
                l["round_trip_us"]["p99"], l["round_trip_us"]["max"], l["link_lost_samples"],
                l["max_command_difference"]))


def check_clean(fc, s, label):
    l = fc["mcu_link"]
    if l["answered"] != fc["samples"] or l["sent"] != fc["samples"]:
        fail("%s: %d of %d samples answered by the MCU" % (label, l["answered"], fc["samples"]))
    if l["timeouts"] or l["crc_losses"] or l["disconnected"] or l["crc_rejects"] or l["mcu_crc_rejects"] \
            or l["link_lost_samples"] or l["mcu_sequence_missed"]:
        fail(label + ": a clean link had losses: " + json.dumps(l))
    if l["mcu_frames_received"] != l["sent"]:
        fail("%s: the MCU received %d of %d frames" % (label, l["mcu_frames_received"], l["sent"]))
    if not l["max_command_difference"] <= 1e-6:
        fail("%s: the MCU's command differs from the loop's by %g" % (label, l["max_command_difference"]))
    if fc["samples"] != s["samples"]:
        fail("%s: the firmware answered %d samples of %d" % (label, fc["samples"], s["samples"]))


def compare_rmse(s, ref, label, limit=0.05):
    worst = 0.0
    for axis in ("x", "y", "z"):
        got, want = s["rmse_position_m"][axis], ref["rmse_position_m"][axis]
        rel = (got - want) / want
        worst = max(worst, abs(rel))
        print("position RMSE %s: split %.5f m, in-process %.5f m, difference %+.3f %%" % (axis, got, want, 100 * rel))
    if worst > limit:
        fail("%s: split position RMSE differs from the in-process run's by %.2f %% (> %.0f %%)"
             % (label, 100 * worst, 100 * limit))


def short(a):
    scenario = short_scenario(a, "short", 4.0)
    ref = in_process(a, "short-in-process", scenario)
    s, fc, _ = fly_split(a, "short-split", scenario)
    check_clean(fc, s, "short")
    if s["bound_violations"] or s["solver_failures"]:
        fail("short: %d bound violations, %d solver failures" % (s["bound_violations"], s["solver_failures"]))
    compare_rmse(s, ref, "short")
    print("PASS: split cascade, 4 s: " + link_figures(fc))


def mcu_killed(a):
    scenario = short_scenario(a, "killed", 9.0)
    kill_after_samples = 400  # 4 s of flight: airborne, near the set-point

    def kill(fw, mcu):
        deadline = time.time() + 240
        while time.time() < deadline:
            log = os.path.join(a.work, "mcu_killed.fc_log.csv")
            if os.path.exists(log) and sum(1 for _ in open(log)) > kill_after_samples:
                mcu.proc.send_signal(signal.SIGKILL)
                return {"killed": time.time()}
            time.sleep(0.05)
        return {}

    a_fc = a.fc
    a.fc = a.fc + ["--log", os.path.join(a.work, "mcu_killed.fc_log.csv")]
    s, fc, _ = fly_split(a, "mcu_killed", scenario, during=kill)
    a.fc = a_fc
    l = fc["mcu_link"]
    print(link_figures(fc))
    if l["answered"] < kill_after_samples - 5 or l["answered"] >= fc["samples"]:
        fail("mcu_killed: %d of %d samples answered: the MCU was not killed mid-flight" % (l["answered"], fc["samples"]))
    lost = fc["samples"] - l["answered"]
    if l["link_lost_samples"] != lost or l["disconnected"] + l["timeouts"] + l["crc_losses"] != lost:
        fail("mcu_killed: %d samples unanswered but %d link-lost samples, %d disconnected, %d timeouts"
             % (lost, l["link_lost_samples"], l["disconnected"], l["timeouts"]))
    if l["safe_mode_samples"] == 0:
        fail("mcu_killed: the supervisor never entered the safe mode")
    if s["bound_violations"]:
        fail("mcu_killed: %d bound violations after the link loss" % s["bound_violations"])
    print("PASS: MCU killed after %d samples: %d samples on the flight computer's own L-NMPC, the supervisor "
          "%d samples in safe mode (hold, then descent), %d landed samples, no bound violation"
          % (l["answered"], lost, l["safe_mode_samples"], l["landed_samples"]))


def fc_stalled(a):
    scenario = short_scenario(a, "stalled", 6.0)
    a.mcu_link_timeout_ms = 1000  # the stall (3 s) is three of the MCU's timeouts, well inside the fc's

    def stall(fw, mcu):
        time.sleep(a.stall_after)
        fw.proc.send_signal(signal.SIGSTOP)
        time.sleep(3.0)
        fw.proc.send_signal(signal.SIGCONT)
        return {}

    s, fc, mcu_text = fly_split(a, "fc_stalled", scenario, during=stall)
    l = fc["mcu_link"]
    print(link_figures(fc))
    if l["mcu_timeouts"] < 1 or "link lost" not in mcu_text or "link back" not in mcu_text:
        fail("fc_stalled: the MCU did not time out and recover (%d timeouts)" % l["mcu_timeouts"])
    if l["mcu_link_lost_frames"] < 1:
        fail("fc_stalled: the flight computer saw none of the MCU's link-loss frames")
    if s["bound_violations"]:
        fail("fc_stalled: %d bound violations" % s["bound_violations"])
    print("PASS: flight computer stalled 3 s: the MCU timed out %d times (safe command, flagged), came back"
          % l["mcu_timeouts"])


def square(a):
    scenario = a.scenario or os.path.join(a.config, "square.yaml")
    ref = in_process(a, "square-in-process", scenario)
    s, fc, _ = fly_split(a, "square-split", scenario)
    check_acceptance(s, "split")
    check_clean(fc, s, "split")
    compare_rmse(s, ref, "square")
    print("split: latency [us] %s, step [us] %s" % (json.dumps(fc["latency_us"]), json.dumps(fc["step_us"])))
    print("PASS: square, split cascade (%s): %s" % (a.rti_scheme, link_figures(fc)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("check", choices=["short", "mcu_killed", "fc_stalled", "square"])
    p.add_argument("--sim", required=True)
    p.add_argument("--fc", required=True, help="the flight computer's command (may include an emulator)")
    p.add_argument("--mcu-image", required=True)
    p.add_argument("--qemu", default="qemu-system-arm")
    p.add_argument("--config", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--rti-scheme", default="prepare_then_feedback")
    # Lock-step SITL on a shared machine: the plant waits, so the wall-clock
    # deadlines only have to catch a dead peer, not a slow one (emulated round
    # trips reached 1 s under load; a vehicle's would be ~3 samples).
    p.add_argument("--mcu-timeout", type=float, default=5.0,
                   help="the flight computer's deadline for the MCU's answer [s]")
    p.add_argument("--mcu-link-timeout-ms", type=int, default=10000, help="the MCU's link timeout [ms]")
    p.add_argument("--stall-after", type=float, default=2.0)
    p.add_argument("--scenario", help="square: the scenario file (default config/square.yaml)")
    a = p.parse_args()
    a.fc = shlex.split(a.fc)
    os.makedirs(a.work, exist_ok=True)
    globals()[a.check](a)


if __name__ == "__main__":
    main()
