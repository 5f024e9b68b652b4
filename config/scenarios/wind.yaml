# Wind from t = 5 s: 1 N steady along x_E plus 0.5 N turbulence per horizontal
# axis (first-order filtered noise, 1 s correlation time, its own seed), while
# flying the first legs of the square. No controller models the wind.
name: wind
model: ../tricopter.yaml
duration_s: 40.0
sample_s: 0.01
# The first three legs of the square (config/square.yaml), 40 s.
waypoints:
  - {t_s: 0.0,  position_m: [0.0, 0.0, 1.5]}
  - {t_s: 10.0, position_m: [1.5, 0.0, 1.5]}
  - {t_s: 20.0, position_m: [1.5, 1.5, 1.5]}
  - {t_s: 30.0, position_m: [0.0, 1.5, 1.5]}
reference_preview: true
parameter_variation: {nominal_until_s: 10.0, period_s: 20.0, amplitude: 0.2}
rates_hz: {nmhe: 100, h_nmpc: 100, l_nmpc: 100}
plant: {rtol: 1.0e-8, atol: 1.0e-8}
noise:
  seed: 2018
  measurement_sigma: {position_m: 0.03, velocity_m_s: 0.045, attitude_rad: 0.022, rate_rad_s: 0.224, rotor_speed_rad_s: 0.003, tilt_rad: 0.002}
  process_sigma: {force_N: 0.02, moment_N_m: 0.002}
faults:
  - {kind: wind, t_s: 5.0, mean_force_N: [1.0, 0.0, 0.0], turbulence_sigma_N: [0.5, 0.5, 0.0], correlation_time_s: 1.0, seed: 77}
acceptance:
  min_altitude_after_liftoff_m: 0.2
  # The square's own peak tilt (0.48 rad) plus what holds a 2 N gust (the mean
  # plus 2 sigma of the turbulence): asin(2 / (m g)) = 0.15 rad.
  max_tilt_rad: 0.65
  max_ground_contacts_after_liftoff: 0
  max_nonfinite_samples: 0
  max_rmse_position_m: [0.3494, 0.3071, 0.2848]   # the paper's square figures
  max_solver_failures: 0
