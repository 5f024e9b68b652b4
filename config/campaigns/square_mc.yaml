# Monte Carlo campaign of the square (tricopter-mc, README "Monte Carlo
# campaigns"): config/square.yaml's mission, noise and solvers. For each run
# tricopter-mc replaces the noise seed, the initial position, the K_F/K_tau
# variation's amplitude and phase, the plant's mass, inertia, arm lengths and
# motor lag and the noise scale with values drawn from the campaign seed
# (sim/monte_carlo.hpp, VariantDistribution); everything else is as written here.
name: square_mc
model: ../tricopter.yaml
duration_s: 60.0
sample_s: 0.01              # control loop period and measurement rate

# Position set-point from each time on (piecewise constant), [m] in F_E (z up).
waypoints:
  - {t_s: 0.0,  position_m: [0.0, 0.0, 1.5]}
  - {t_s: 10.0, position_m: [1.5, 0.0, 1.5]}
  - {t_s: 20.0, position_m: [1.5, 1.5, 1.5]}
  - {t_s: 30.0, position_m: [0.0, 1.5, 1.5]}
  - {t_s: 40.0, position_m: [0.0, 0.0, 1.5]}

# The mission is known ahead: the H-NMPC's stage k tracks the set-point due
# k intervals from now (its 0.3 s horizon sees a step coming). false: every
# stage tracks the current set-point.
reference_preview: true

# K_F and K_tau: nominal (tricopter.yaml) until `nominal_until_s`, then a square
# wave of the given period and relative amplitude, +amplitude first.
parameter_variation:
  nominal_until_s: 10.0
  period_s: 20.0
  amplitude: 0.2

# Rates of the three solvers [Hz]; each must divide the sample rate (1/sample_s).
rates_hz: {nmhe: 100, h_nmpc: 100, l_nmpc: 100}

noise:
  seed: 2018
  # Measurement noise (eq. 10), standard deviations: the sigmas behind the NMHE's V.
  measurement_sigma:
    position_m: 0.03
    velocity_m_s: 0.045
    attitude_rad: 0.022
    rate_rad_s: 0.224
    rotor_speed_rad_s: 0.003
    tilt_rad: 0.002
  # Process noise (eq. 9): body force and moment disturbances held over each sample.
  process_sigma:
    force_N: 0.02
    moment_N_m: 0.002

plant:
  rtol: 1.0e-8
  atol: 1.0e-8

# What a run must do to pass (the keys of config/README.md, "acceptance"). Issue
# #5's figures for the nominal plant, widened only where the drawn mismatch
# moves them (measured: 100 runs, seed 2018, before these criteria were set;
# README "Monte Carlo campaigns"):
acceptance:
  # The survival common to config/scenarios/ (none of these is widened).
  min_altitude_after_liftoff_m: 0.2
  max_tilt_rad: 0.6
  max_ground_contacts_after_liftoff: 0
  max_nonfinite_samples: 0
  max_solver_failures: 0
  max_safe_mode_entries: 0
  # Issue #5: 0.25 / 0.25 / 0.17 m. x and y unchanged (measured max 0.178 /
  # 0.192 m); z widened by 0.03 m: a heavier plant with a slow rotor lag takes
  # off and settles later (measured max 0.165 m against 0.139 m nominal, which
  # would leave 0.005 m of margin).
  max_rmse_position_m: [0.25, 0.25, 0.20]
  # Issue #5: 5 %. The NMHE's model keeps the nominal mass, so the K_F it learns
  # is the one that explains the plant's thrust-to-weight: a mass factor m
  # biases it by |1/m - 1|, up to 11.1 % for m = 0.9 (measured: K_F error minus
  # that bias <= 5.9 %; K_tau moves with it, the largest K_tau errors all in
  # runs with m <= 0.92). 5 % + 11.1 %, rounded up.
  max_KF_error_after_settle: 0.17
  # K_tau (learnt from the yaw balance against K_F's thrust) carries K_F's mass
  # bias, and since the moment-disturbance states (config/nmhe.yaml) the inertia
  # mismatch too: the disturbance moment takes up part of each K_tau step before
  # K_tau does (measured on the 20-run test campaign: K_tau error minus the mass
  # bias up to 7.3 %, m = 0.906 with inertia x 0.82; 17.7 % in all). 11.1 % +
  # 7.3 %, rounded up; it was 0.17 before the disturbance states.
  max_Ktau_error_after_settle: 0.20
