#!/usr/bin/env python3
"""Checks an nmpc-bench --worst-case JSON file: what the bench reports must be
there and consistent, and each solver's last closed-loop solution must match
Ipopt's on the same problem. Timings are reported, never judged (see README)."""
import json
import math
import sys


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def check_stats(where, s):
    for k in ("median", "p99", "max"):
        if not (isinstance(s.get(k), (int, float)) and math.isfinite(s[k]) and s[k] >= 0):
            fail(f"{where}.{k} = {s.get(k)!r}")
    if not s["median"] <= s["p99"] <= s["max"]:
        fail(f"{where}: median {s['median']} <= p99 {s['p99']} <= max {s['max']} does not hold")


def check_layout(where, node):
    """Each node's members fit in it (where "overlaps", alternatives in one
    block such as a union, each on its own); returns the bytes its members
    list."""
    kids = node.get("members", [])
    union = node.get("overlaps", False) is True
    total = max((k["bytes"] for k in kids), default=0) if union else sum(k["bytes"] for k in kids)
    if kids and total > node["bytes"]:
        fail(f"{where}/{node['name']}: members {total} B > {node['bytes']} B")
    for k in kids:
        if k["bytes"] <= 0:
            fail(f"{where}/{node['name']}/{k['name']}: {k['bytes']} B")
        check_layout(f"{where}/{node['name']}", k)
    return total


def main(path):
    d = json.load(open(path))
    forced = {"h_nmpc": ("active_set_change", "cold_interior_point", "iteration_cap"),
              "l_nmpc": ("active_set_change", "cold_interior_point", "iteration_cap"),
              "nmhe": ("cold_interior_point", "iteration_cap"),
              "h_nmpc_float": ("active_set_change", "cold_interior_point", "iteration_cap"),
              "l_nmpc_float": ("active_set_change", "cold_interior_point", "iteration_cap")}
    # The float controllers against Ipopt on the double problem: float rounding
    # (eps 1.2e-7; measured 5.7e-8 and 4.1e-8 relative, 2026-12-22).
    objective_tolerance = {"h_nmpc_float": 1e-6, "l_nmpc_float": 1e-6}
    for name, paths in forced.items():
        if name not in d:
            fail(f"no {name}")
        f = d[name]
        if f["failures"] != 0:
            fail(f"{name}: {f['failures']} failures")
        for k in ("preparation_us", "feedback_us", "total_us"):
            check_stats(f"{name}.{k}", f[k])
        rti, ipopt = f["objective"]["rti"], f["objective"]["ipopt"]
        rel = abs(rti - ipopt) / max(1e-12, abs(ipopt))
        if not rel <= objective_tolerance.get(name, 1e-8):
            fail(f"{name}: objective {rti!r} vs Ipopt's {ipopt!r} (relative {rel:.2e})")
        obj = f["memory_bytes"]["object"]
        if f["layout"].get("bytes") != obj:
            fail(f"{name}: layout {f['layout'].get('bytes')} B, sizeof {obj} B")
        if check_layout(name, f["layout"]) < obj // 2:
            fail(f"{name}: the layout lists under half of the object")
        if sum(p["steps"] for p in f["paths"].values()) != f["steps"]:
            fail(f"{name}: the paths' steps do not add up to {f['steps']}")
        for p in paths:
            w = f["worst_case"].get(p)
            if w is None or w["steps"] <= 0:
                fail(f"{name}: forced path {p} did not run")
            check_stats(f"{name}.worst_case.{p}.feedback_us", w["feedback_us"])
            # Every forced path, the cap included, ends usable: the interior
            # point's answer is polished to the exact solution (all three solvers).
            if w["failures"] != 0:
                fail(f"{name}: forced path {p}: {w['failures']} of {w['steps']} steps failed")
            if w["stack_bytes"] <= 0:
                fail(f"{name}: forced path {p} reports no stack")
            if p != "active_set_change" and w["qp_iterations_max"] < 1:
                fail(f"{name}: forced path {p} took no interior-point iteration")
        print(f"{name}: objective relative to Ipopt {rel:.1e}, object {obj} B, "
              f"worst-path stack {max(w['stack_bytes'] for w in f['worst_case'].values())} B")
    print("OK")


if __name__ == "__main__":
    main(sys.argv[1])
