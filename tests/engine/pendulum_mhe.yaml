# Test problem of the estimator's general measurement model
# (tests/engine/test_mhe.cpp, MheSolver.NonlinearSensors*): a damped pendulum of
# unknown stiffness c (an estimated parameter), angle a, rate w, driven by a
# measured angular acceleration b. Its sensors are nonlinear and one depends on
# the control: the bob's horizontal position L sin(a) and an accelerometer
# across the rod, L (b - c sin(a) - 0.1 w), so that the Gauss-Newton blocks
# Q, S and R are all dense where the outputs are. At the newest node the
# accelerometer's control is not in the window: its terminal output is the
# model without it, weighted 0 (it counts once the window has moved on, as a
# stage output with its control).
name: pendulum_mhe
description: Pendulum estimator with nonlinear sensors (test problem)
kind: estimator
model: pendulum.yaml

states:
  - {name: a, unit: rad}
  - {name: w, unit: rad/s}
  - {name: c, unit: 1/s^2, scale: 10, min: 5, max: 20, doc: stiffness}
controls:
  - {name: b, unit: rad/s^2, doc: applied angular acceleration (measured)}

dynamics:
  a: w
  w: b - c*sin(a) - 0.1*w
  c: 0

cost:
  stage:
    outputs: [L*sin(a), L*(b - c*sin(a) - 0.1*w), b]
    weights: [1/0.01^2, 1/0.05^2, 1/0.02^2]
  terminal:
    outputs: [L*sin(a), L*(-c*sin(a) - 0.1*w)]
    weights: [1/0.01^2, 0]

estimator:
  arrival_weights: [1/0.1^2, 1/0.1^2, 1/0.3^2]
  arrival_prior: [0, 0, 10]
  process_noise_weights: [1/0.001^2, 1/0.01^2, 1/0.01^2]

horizon: {N: 20, interval_s: 0.02}
integrator: {method: rk4, steps: 2}
