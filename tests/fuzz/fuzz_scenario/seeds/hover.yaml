# Take-off and hover at 1.5 m for a few seconds with nominal K_F and K_tau: the
# short scenario of the firmware's real-time and packet-fuzz tests.
name: hover
duration_s: 6.0
sample_s: 0.01
waypoints:
  - {t_s: 0.0, position_m: [0.0, 0.0, 1.5]}
reference_preview: true
parameter_variation:
  nominal_until_s: 1000.0   # no variation in this run
  period_s: 20.0
  amplitude: 0.2
rates_hz: {nmhe: 100, h_nmpc: 100, l_nmpc: 100}
noise:
  seed: 7
  measurement_sigma:
    position_m: 0.03
    velocity_m_s: 0.045
    attitude_rad: 0.022
    rate_rad_s: 0.224
    rotor_speed_rad_s: 0.003
    tilt_rad: 0.002
  process_sigma:
    force_N: 0.02
    moment_N_m: 0.002
plant:
  rtol: 1.0e-8
  atol: 1.0e-8
