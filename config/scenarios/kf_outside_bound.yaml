# The plant's K_F is 1.6 times nominal, outside the NMHE's bound (1.4): the
# estimate sits at its bound, which must be flagged, and the vehicle must still fly.
name: kf_outside_bound
model: ../tricopter.yaml
duration_s: 25.0
sample_s: 0.01
waypoints:
  - {t_s: 0.0,  position_m: [0.0, 0.0, 1.5]}
  - {t_s: 10.0, position_m: [1.5, 0.0, 1.5]}
reference_preview: true
parameter_variation: {nominal_until_s: 1000.0, period_s: 20.0, amplitude: 0.2}   # none
rates_hz: {nmhe: 100, h_nmpc: 100, l_nmpc: 100}
plant: {rtol: 1.0e-8, atol: 1.0e-8}
noise:
  seed: 2018
  measurement_sigma: {position_m: 0.03, velocity_m_s: 0.045, attitude_rad: 0.022, rate_rad_s: 0.224, rotor_speed_rad_s: 0.003, tilt_rad: 0.002}
  process_sigma: {force_N: 0.02, moment_N_m: 0.002}
plant_mismatch: {KF_factor: 1.6}
acceptance:
  min_altitude_after_liftoff_m: 0.2
  max_tilt_rad: 0.6
  max_ground_contacts_after_liftoff: 0
  max_nonfinite_samples: 0
  max_solver_failures: 0
  recovery: {after_s: 10.0, error_m: 0.1, within_s: 8.0, hold_s: 0.5}
  required_health: [parameter_at_bound]
