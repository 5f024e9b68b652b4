# H-NMPC: position level of the cascade (spec section 3).
# The attitude is commanded (controls phi_c, theta_c, psi_c); the body rates and
# the low level's latest rotor share enter as online data, so that the force
# model stays unbiased at hover (spec: "consistent internal models").
name: h_nmpc
description: Position NMPC of the tilt-rotor tricopter (high level of the cascade)
kind: controller
model: tricopter.yaml

states:
  - {name: x, unit: m, doc: position x_E}
  - {name: y, unit: m, doc: position y_E}
  - {name: z, unit: m, doc: position z_E (up)}
  - {name: u, unit: m/s, doc: velocity along x_B}
  - {name: v, unit: m/s, doc: velocity along y_B}
  - {name: w, unit: m/s, doc: velocity along z_B}
controls:
  - {name: phi_c, unit: rad, min: -pi/4, max: pi/4, doc: commanded roll}
  - {name: theta_c, unit: rad, min: -pi/4, max: pi/4, doc: commanded pitch}
  - {name: psi_c, unit: rad, doc: commanded yaw}
  - {name: Fz_c, unit: N, min: 0.01*m*g, max: m*g, doc: high level's share of the collective thrust}
parameters:
  - {name: KF, unit: N s^2, default: KF0, doc: thrust coefficient (NMHE estimate)}
online_data:
  - {name: p, unit: rad/s, default: 0, doc: measured roll rate}
  - {name: q, unit: rad/s, default: 0, doc: measured pitch rate}
  - {name: r, unit: rad/s, default: 0, doc: measured yaw rate}
  - {name: mu, unit: rad, default: 0, doc: current tilt of the back rotor}
  - {name: Om1_lo, unit: rad/s, default: 0, doc: low level's rotor-1 share Omega+_1}
  - {name: Om2_lo, unit: rad/s, default: 0, doc: low level's rotor-2 share Omega+_2}
  - {name: Om3_lo, unit: rad/s, default: 0, doc: low level's rotor-3 share Omega+_3}
  - {name: Fd_x, unit: N, default: 0, doc: disturbance force along x_E (NMHE estimate)}
  - {name: Fd_y, unit: N, default: 0, doc: disturbance force along y_E (NMHE estimate)}

definitions:
  Fz: Fz_c + KF*(Om1_lo^2 + Om2_lo^2 + Om3_lo^2*cos(mu))
  Fy: -(Fz_c/3)*tan(mu) - KF*Om3_lo^2*sin(mu)
  cph: cos(phi_c)
  sph: sin(phi_c)
  cth: cos(theta_c)
  sth: sin(theta_c)
  cps: cos(psi_c)
  sps: sin(psi_c)

dynamics:
  x: cth*cps*u + (sph*sth*cps - cph*sps)*v + (cph*sth*cps + sph*sps)*w
  y: cth*sps*u + (sph*sth*sps + cph*cps)*v + (cph*sth*sps - sph*cps)*w
  z: -sth*u + sph*cth*v + cph*cth*w
  # The disturbance force in F_B is R_EB^T [Fd_x, Fd_y, 0].
  u: r*v - q*w + g*sth + (cth*cps*Fd_x + cth*sps*Fd_y)/m
  v: p*w - r*u - g*sph*cth + Fy/m + ((sph*sth*cps - cph*sps)*Fd_x + (sph*sth*sps + cph*cps)*Fd_y)/m
  w: q*u - p*v - g*cph*cth + Fz/m + ((cph*sth*cps + sph*sps)*Fd_x + (cph*sth*sps - sph*cps)*Fd_y)/m

cost:
  stage:
    outputs:   [x, y, z, u, v, w, phi_c, theta_c, psi_c, Fz_c]
    weights:   [35, 35, 20, 3.5, 5, 3, 30, 30, 50, 0.005]
    reference: [0, 0, 0, 0, 0, 0, -0.0414, 0, 0, 0.5*m*g]
  terminal:
    outputs:   [x, y, z, u, v, w]
    weights:   [50, 50, 30, 4, 6, 4]
    reference: [0, 0, 0, 0, 0, 0]

horizon: {N: 30, interval_s: 0.01}
integrator: {method: rk4, steps: 2}
