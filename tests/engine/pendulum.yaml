# A pendulum, the model of the estimator test problem pendulum_mhe.yaml.
name: pendulum
constants:
  L: {value: 0.5, unit: m, doc: rod length}
