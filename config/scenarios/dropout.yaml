# No measurement reaches the flight loop for 0.3 s at t = 15 s, in hover: the
# loop flies on its prediction and restarts the NMHE window afterwards.
name: dropout
model: ../tricopter.yaml
duration_s: 22.0
sample_s: 0.01
waypoints:
  - {t_s: 0.0,  position_m: [0.0, 0.0, 1.5]}
reference_preview: true
parameter_variation: {nominal_until_s: 1000.0, period_s: 20.0, amplitude: 0.2}   # none
rates_hz: {nmhe: 100, h_nmpc: 100, l_nmpc: 100}
plant: {rtol: 1.0e-8, atol: 1.0e-8}
noise:
  seed: 2018
  measurement_sigma: {position_m: 0.03, velocity_m_s: 0.045, attitude_rad: 0.022, rate_rad_s: 0.224, rotor_speed_rad_s: 0.003, tilt_rad: 0.002}
  process_sigma: {force_N: 0.02, moment_N_m: 0.002}
faults:
  - {kind: measurement_dropout, t_s: 15.0, duration_s: 0.3}
acceptance:
  min_altitude_after_liftoff_m: 0.2
  max_tilt_rad: 0.6
  max_ground_contacts_after_liftoff: 0
  max_nonfinite_samples: 0
  max_solver_failures: 0
  recovery: {after_s: 15.3, error_m: 0.1, within_s: 3.0, hold_s: 0.5}
  required_health: [measurement_missing]
