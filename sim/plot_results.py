#!/usr/bin/env python3
"""Plots of a tricopter-sim run (the paper's Figs. 3-6): reads DIR/log.csv and
DIR/summary.json, writes PNG files into DIR.

usage: plot_results.py DIR
"""
import csv
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(directory):
    with open(os.path.join(directory, "log.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    cols = {k: [float(r[k]) for r in rows] for k in rows[0].keys()}
    with open(os.path.join(directory, "summary.json")) as f:
        summary = json.load(f)
    return cols, summary


def bounded(ax, t, values, label, bounds=None):
    ax.plot(t, values, lw=1.0, label=label)
    if bounds:
        for b in bounds:
            ax.axhline(b, color="k", ls=":", lw=0.8)
    ax.set_ylabel(label)
    ax.grid(True, lw=0.3)


def main(directory):
    c, s = load(directory)
    t = c["t"]
    b = s["bounds"]
    out = []

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(c["x"], c["y"], c["z"], lw=1.0, label="flown")
    ax.plot(c["x_ref"], c["y_ref"], c["z_ref"], "k--", lw=0.8, label="reference")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    ax.set_title("square trajectory")
    out.append(("path3d.png", fig))

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, k in zip(axes, ["x", "y", "z"]):
        ax.plot(t, c[k + "_ref"], "k--", lw=0.8, label="reference")
        ax.plot(t, c[k], lw=1.0, label="true")
        ax.plot(t, c[k + "_est"], lw=0.6, alpha=0.7, label="NMHE estimate")
        ax.set_ylabel(k + " [m]")
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    out.append(("position.png", fig))

    def commands(file, title, names, bounds):
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 8), sharex=True)
        for ax, (k, label), bnd in zip(axes, names, bounds):
            bounded(ax, t, c[k], label, [v for v in bnd if v is not None])
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
        out.append((file, fig))

    commands("h_nmpc_commands.png", "H-NMPC commands and bounds",
             [("phi_cmd", "phi* [rad]"), ("theta_cmd", "theta* [rad]"), ("psi_cmd", "psi* [rad]"), ("Fz_cmd", "Fz* [N]")],
             b["h_nmpc_controls"])
    commands("l_nmpc_commands.png", "L-NMPC commands and bounds",
             [("Om1_lo", "Omega+1 [rad/s]"), ("Om2_lo", "Omega+2 [rad/s]"), ("Om3_lo", "Omega+3 [rad/s]"),
              ("mu_lo", "mu [rad]")],
             b["l_nmpc_controls"])

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, k in zip(axes, ["phi", "theta", "psi"]):
        ax.plot(t, c[k + "_cmd"], "k--", lw=0.8, label="H-NMPC command")
        ax.plot(t, c[k], lw=1.0, label="true")
        ax.set_ylabel(k + " [rad]")
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    out.append(("attitude.png", fig))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, k, label in zip(axes, ["KF", "Ktau"], ["K_F [N s^2]", "K_tau [N m s^2]"]):
        ax.plot(t, c[k + "_true"], "k--", lw=1.0, label="truth")
        ax.plot(t, c[k + "_est"], lw=1.0, label="NMHE estimate")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    out.append(("parameters.png", fig))

    for name, fig in out:
        fig.tight_layout()
        fig.savefig(os.path.join(directory, name), dpi=110)
        plt.close(fig)
    print("plots: " + ", ".join(os.path.join(directory, n) for n, _ in out))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
