#!/usr/bin/env python3
"""Plots of a tricopter-mc campaign: reads DIR/runs.csv, writes into DIR
  hist_tracking.png    histograms of the position and attitude RMSE
  hist_estimation.png  histograms of the K_F / K_tau errors after settling
  hist_envelope.png    histograms of the lowest altitude, the largest tilt, saturated samples, fallbacks
  scatter_mismatch.png norm of the position RMSE against each drawn mismatch (passed / failed)
and prints the names of the files it wrote, one a line (tricopter-mc lists them in report.md).

usage: mc_report.py DIR
Exit status 3 (and the reason on the last line) when matplotlib cannot be imported:
the campaign's report then says so, and nothing else fails.
"""
import csv
import math
import os
import sys


def load(directory):
    with open(os.path.join(directory, "runs.csv"), newline="") as f:
        return list(csv.DictReader(f))


def values(rows, column):
    # Runs that did not complete have empty figures: left out, as in the report's percentiles.
    return [float(r[column]) for r in rows if r[column] != ""]


def histograms(plt, rows, columns, path):
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns), 3.0), squeeze=False)
    for ax, (column, label) in zip(axes[0], columns):
        v = values(rows, column)
        ax.hist(v, bins=max(5, min(30, len(v) // 3)), color="tab:blue", edgecolor="white", lw=0.5)
        ax.set_xlabel(label)
        ax.grid(True, lw=0.3)
    axes[0][0].set_ylabel("runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(directory):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        print(f"matplotlib is missing ({e}); install python3-matplotlib (scripts/setup.sh) for the PNGs")
        return 3
    rows = load(directory)
    written = []

    def out(name):
        written.append(name)
        return os.path.join(directory, name)

    histograms(plt, rows, [("rmse_x_m", "position RMSE x [m]"), ("rmse_y_m", "y [m]"), ("rmse_z_m", "z [m]"),
                           ("rmse_phi_deg", "attitude RMSE phi [deg]"), ("rmse_theta_deg", "theta [deg]"),
                           ("rmse_psi_deg", "psi [deg]")], out("hist_tracking.png"))
    histograms(plt, rows, [("KF_error", "K_F error after settling"), ("Ktau_error", "K_tau error after settling")],
               out("hist_estimation.png"))
    histograms(plt, rows, [("min_altitude_m", "lowest altitude after lift-off [m]"),
                           ("max_tilt_rad", "largest tilt [rad]"),
                           ("actuator_saturated_samples", "saturated samples"),
                           ("fallback_samples", "fallback samples")], out("hist_envelope.png"))

    mismatch = [("mass_factor", "mass / model"), ("inertia_factor", "inertia / model"),
                ("arm_length_factor", "arm lengths / model"), ("motor_lag_s", "motor lag [s]"),
                ("variation_amplitude", "K variation amplitude"), ("noise_scale", "noise scale")]
    fig, axes = plt.subplots(1, len(mismatch), figsize=(3.0 * len(mismatch), 3.0), sharey=True, squeeze=False)
    done = [r for r in rows if r["rmse_x_m"] != ""]
    norm = [math.sqrt(sum(float(r[c]) ** 2 for c in ("rmse_x_m", "rmse_y_m", "rmse_z_m"))) for r in done]
    for ax, (column, label) in zip(axes[0], mismatch):
        for passed, colour, name in (("1", "tab:green", "passed"), ("0", "tab:red", "failed")):
            pts = [(float(r[column]), n) for r, n in zip(done, norm) if r["passed"] == passed]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=10, c=colour, label=name)
        ax.set_xlabel(label)
        ax.grid(True, lw=0.3)
    axes[0][0].set_ylabel("|position RMSE| [m]")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out("scatter_mismatch.png"), dpi=110)
    plt.close(fig)
    for name in written:
        print(name)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
