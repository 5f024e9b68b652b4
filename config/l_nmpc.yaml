# L-NMPC: attitude level of the cascade (spec section 3).
# Controls are the low level's rotor shares Omega+ and the tilt; the high
# level's shares Omega* (from the allocation) are online data, and each rotor's
# thrust is the sum of the two shares: Omega_i^2 = Omega*_i^2 + Omega+_i^2.
name: l_nmpc
description: Attitude NMPC of the tilt-rotor tricopter (low level of the cascade)
kind: controller
model: tricopter.yaml

states:
  - {name: phi, unit: rad, doc: roll}
  - {name: theta, unit: rad, doc: pitch}
  - {name: psi, unit: rad, doc: yaw}
  - {name: p, unit: rad/s, doc: roll rate}
  - {name: q, unit: rad/s, doc: pitch rate}
  - {name: r, unit: rad/s, doc: yaw rate}
controls:
  - {name: Om1, unit: rad/s, min: 0, max: 700, doc: low level's rotor-1 share Omega+_1}
  - {name: Om2, unit: rad/s, min: 0, max: 700, doc: low level's rotor-2 share Omega+_2}
  - {name: Om3, unit: rad/s, min: 0, max: 700, doc: low level's rotor-3 share Omega+_3}
  - {name: mu, unit: rad, min: -25*pi/180, max: 25*pi/180, doc: tilt of the back rotor}
parameters:
  - {name: KF, unit: N s^2, default: KF0, doc: thrust coefficient (NMHE estimate)}
  - {name: Ktau, unit: N m s^2, default: Ktau0, doc: drag-moment coefficient (NMHE estimate)}
online_data:
  - {name: Om1_hi, unit: rad/s, default: 0, doc: high level's rotor-1 share Omega*_1}
  - {name: Om2_hi, unit: rad/s, default: 0, doc: high level's rotor-2 share Omega*_2}
  - {name: Om3_hi, unit: rad/s, default: 0, doc: high level's rotor-3 share Omega*_3}
  - {name: Md_x, unit: N m, default: 0, doc: disturbance moment about x_B (NMHE estimate)}
  - {name: Md_y, unit: N m, default: 0, doc: disturbance moment about y_B (NMHE estimate)}

definitions:
  W1: Om1_hi^2 + Om1^2
  W2: Om2_hi^2 + Om2^2
  W3: Om3_hi^2 + Om3^2
  F1: KF*W1
  F2: KF*W2
  F3: KF*W3
  tau_x: F2*l4 - F1*l2 + Md_x
  tau_y: F3*cos(mu)*l1 - (F1 + F2)*l3 + Ktau*W3*sin(mu) + Md_y
  tau_z: Ktau*W1 - Ktau*W2 - Ktau*W3*cos(mu) + F3*sin(mu)*l1
  A: -p*q*Ixz + q*r*(Iyy - Izz)
  C: q*r*Ixz + p*q*(Ixx - Iyy)
  G: Ixx*Izz - Ixz^2

dynamics:
  phi: p + sin(phi)*tan(theta)*q + cos(phi)*tan(theta)*r
  theta: cos(phi)*q - sin(phi)*r
  psi: sin(phi)/cos(theta)*q + cos(phi)/cos(theta)*r
  p: (A*Izz - C*Ixz + tau_x*Izz - tau_z*Ixz)/G
  q: ((Izz - Ixx)/Iyy)*p*r - (Ixz/Iyy)*(r^2 - p^2) + tau_y/Iyy
  r: (C*Ixx - A*Ixz + tau_z*Ixx - tau_x*Ixz)/G

cost:
  stage:
    outputs:   [phi, theta, psi, p, q, r, Om1, Om2, Om3, mu]
    weights:   [25, 35, 22, 0.2, 0.2, 0.2, 1e-4, 1.3e-4, 1.3e-5, 20]
    reference: [0, 0, 0, 0, 0, 0, 595, 605, 544, 0.173]
  terminal:
    outputs:   [phi, theta, psi, p, q, r]
    weights:   [30, 40, 25, 1, 1, 1]
    reference: [0, 0, 0, 0, 0, 0]

horizon: {N: 30, interval_s: 0.01}
integrator: {method: rk4, steps: 2}
