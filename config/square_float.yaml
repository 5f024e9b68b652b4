# The square scenario (config/square.yaml, the same in every other key) flown
# with the float H-NMPC and L-NMPC (h_nmpc_float, l_nmpc_float: config/h_nmpc.yaml
# and config/l_nmpc.yaml generated with scalar float) and the NMHE (double).
name: square_float
duration_s: 60.0
sample_s: 0.01              # control loop period and measurement rate
controllers: float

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
