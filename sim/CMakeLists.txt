# Host simulator: CVODE plant, noise, scenario runner (tricopter-sim), report and plots.
