# NMHE: moving horizon estimation of the full state and of K_F, K_tau
# (spec section 3). The parameters are appended as constant states; the applied
# controls are measured, so the measurement is z = [x (12); u (4)].
# Disturbance states (decision, beyond the spec): a horizontal force fixed in F_E
# (Fd_x, Fd_y: wind) and a roll and pitch moment in F_B (Md_x, Md_y: a weak rotor,
# a displaced centre of mass), random walks handed to the H-NMPC and the L-NMPC
# as online data, so that both are offset-free. Without them one weak rotor's
# roll moment can only be explained by K_F and K_tau: with rotor 1 at 75 % the
# estimate ran to both bounds within 0.1 s and the vehicle crashed
# (config/scenarios/rotor_loss.yaml), and a steady 1 N wind left a 0.4 m offset.
# The vertical force and the yaw moment have none: there they would compete with
# K_F and K_tau, which the estimator learns from exactly those two channels.
# Window: N = 30 intervals, i.e. 30 measurements z at nodes 0..29 plus the state
# measurement at node 30 (the terminal output).
name: nmhe
description: Moving horizon estimator of the tricopter's state, K_F and K_tau
kind: estimator
model: tricopter.yaml

states:
  - {name: x, unit: m}
  - {name: y, unit: m}
  - {name: z, unit: m}
  - {name: u, unit: m/s}
  - {name: v, unit: m/s}
  - {name: w, unit: m/s}
  - {name: phi, unit: rad}
  - {name: theta, unit: rad}
  - {name: psi, unit: rad}
  - {name: p, unit: rad/s}
  - {name: q, unit: rad/s}
  - {name: r, unit: rad/s}
  # The solver works with KF/KF0 and Ktau/Ktau0 (scale), so that the weights
  # below are on O(1) quantities; estimates are reported in SI units.
  - {name: KF, unit: N s^2, scale: KF0, min: 4.11e-6, max: 9.59e-6, doc: thrust coefficient}
  - {name: Ktau, unit: N m s^2, scale: Ktau0, min: 2.47e-7, max: 5.75e-7, doc: drag-moment coefficient}
  - {name: Fd_x, unit: N, min: -5, max: 5, doc: disturbance force along x_E}
  - {name: Fd_y, unit: N, min: -5, max: 5, doc: disturbance force along y_E}
  - {name: Md_x, unit: N m, min: -1, max: 1, doc: disturbance moment about x_B}
  - {name: Md_y, unit: N m, min: -1, max: 1, doc: disturbance moment about y_B}
controls:
  - {name: Om1, unit: rad/s, doc: applied rotor-1 speed (measured)}
  - {name: Om2, unit: rad/s, doc: applied rotor-2 speed (measured)}
  - {name: Om3, unit: rad/s, doc: applied rotor-3 speed (measured)}
  - {name: mu, unit: rad, doc: applied tilt (measured)}

definitions:
  F1: KF*Om1^2
  F2: KF*Om2^2
  F3: KF*Om3^2
  tau_x: F2*l4 - F1*l2 + Md_x
  tau_y: F3*cos(mu)*l1 - (F1 + F2)*l3 + Ktau*Om3^2*sin(mu) + Md_y
  tau_z: Ktau*Om1^2 - Ktau*Om2^2 - Ktau*Om3^2*cos(mu) + F3*sin(mu)*l1
  A: -p*q*Ixz + q*r*(Iyy - Izz)
  C: q*r*Ixz + p*q*(Ixx - Iyy)
  G: Ixx*Izz - Ixz^2

dynamics:
  x: cos(theta)*cos(psi)*u + (sin(phi)*sin(theta)*cos(psi) - cos(phi)*sin(psi))*v + (cos(phi)*sin(theta)*cos(psi) + sin(phi)*sin(psi))*w
  y: cos(theta)*sin(psi)*u + (sin(phi)*sin(theta)*sin(psi) + cos(phi)*cos(psi))*v + (cos(phi)*sin(theta)*sin(psi) - sin(phi)*cos(psi))*w
  z: -sin(theta)*u + sin(phi)*cos(theta)*v + cos(phi)*cos(theta)*w
  # The disturbance force in F_B is R_EB^T [Fd_x, Fd_y, 0].
  u: r*v - q*w + g*sin(theta) + (cos(theta)*cos(psi)*Fd_x + cos(theta)*sin(psi)*Fd_y)/m
  v: p*w - r*u - g*sin(phi)*cos(theta) - F3*sin(mu)/m + ((sin(phi)*sin(theta)*cos(psi) - cos(phi)*sin(psi))*Fd_x + (sin(phi)*sin(theta)*sin(psi) + cos(phi)*cos(psi))*Fd_y)/m
  w: q*u - p*v - g*cos(phi)*cos(theta) + (F1 + F2 + F3*cos(mu))/m + ((cos(phi)*sin(theta)*cos(psi) + sin(phi)*sin(psi))*Fd_x + (cos(phi)*sin(theta)*sin(psi) - sin(phi)*cos(psi))*Fd_y)/m
  phi: p + sin(phi)*tan(theta)*q + cos(phi)*tan(theta)*r
  theta: cos(phi)*q - sin(phi)*r
  psi: sin(phi)/cos(theta)*q + cos(phi)/cos(theta)*r
  p: (A*Izz - C*Ixz + tau_x*Izz - tau_z*Ixz)/G
  q: ((Izz - Ixx)/Iyy)*p*r - (Ixz/Iyy)*(r^2 - p^2) + tau_y/Iyy
  r: (C*Ixx - A*Ixz + tau_z*Ixx - tau_x*Ixz)/G
  KF: 0
  Ktau: 0
  Fd_x: 0
  Fd_y: 0
  Md_x: 0
  Md_y: 0

# Weights (decision, replacing the spec's): every weight is 1/sigma^2, the
# Gaussian maximum-a-posteriori reading of V, W and P_L. The measurement sigmas
# are the spec's; the process-noise sigmas match what moves the vehicle between
# two samples (10 ms) in the simulator, not the spec's 0.1-0.89 per step. With
# the spec's literal diag(sigma^2)^(-1/2) = 1/sigma and its 0.14 m/s, 0.17 rad/s
# and 0.89 (of nominal) process noise per step, the velocity noise explains any
# thrust and K_F, K_tau are not observable: they wander by 12-15 % RMS and end
# up biased (measured; README "NMHE tuning").
cost:
  # Measurement residuals z_k - h(x_k, u_k).
  stage:
    outputs: [x, y, z, u, v, w, phi, theta, psi, p, q, r, Om1, Om2, Om3, mu]
    weights: [1/0.03^2, 1/0.03^2, 1/0.03^2, 1/0.045^2, 1/0.045^2, 1/0.045^2,
              1/0.022^2, 1/0.022^2, 1/0.022^2, 1/0.224^2, 1/0.224^2, 1/0.224^2,
              1/0.003^2, 1/0.003^2, 1/0.003^2, 1/0.002^2]
  terminal:
    outputs: [x, y, z, u, v, w, phi, theta, psi, p, q, r]
    weights: [1/0.03^2, 1/0.03^2, 1/0.03^2, 1/0.045^2, 1/0.045^2, 1/0.045^2,
              1/0.022^2, 1/0.022^2, 1/0.022^2, 1/0.224^2, 1/0.224^2, 1/0.224^2]

estimator:
  # Arrival cost |[x_L; p] - prior|^2 with the spec's P_L sigmas (0.1 for the
  # states, 0.032 for the scaled parameters); the prior (SI units) is the spec's
  # initial one, then the previous window's estimate of its second node.
  arrival_weights: [1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2,
                    1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2, 1/0.1^2,
                    1/0.032^2, 1/0.032^2,
                    1/0.3^2, 1/0.3^2, 1/0.05^2, 1/0.05^2]
  # The disturbances' prior: none, with 0.3 N and 0.05 N m of doubt.
  arrival_prior: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5e-6, 3e-7, 0, 0, 0, 0]
  # Arrival update (decision, measured on config/square.yaml): the filter update
  # (the information the window's first node carries to its second, as an
  # information-form Kalman filter would) instead of the paper's fixed weights
  # with the previous estimate of the second node as the prior. Fixed weights cap
  # what the estimator knows of K_F, K_tau at the prior's 3.2 %: their error 2 s
  # after a change was 3.7 / 4.8 % with them and 2.9 / 2.3 % with the filter, the
  # position RMSE within 1 % (0.167 / 0.186 / 0.136 m vs 0.168 / 0.187 / 0.139 m).
  arrival_update: filter
  # Additive process noise w_k on the discrete map, x_{k+1} = f_d(x_k, u_k) + w_k,
  # per 10 ms step: position 1 mm, velocity 3 mm/s, attitude 1 mrad, rates
  # 0.01 rad/s, K_F/K_F0 0.003 and K_tau/K_tau0 0.004 (random walks that follow
  # a 20 % step within about a second), the disturbance force 0.01 N and moment
  # 0.002 N m (a weak rotor's 0.4 N m within ~0.5 s). K_tau's was 0.002 before
  # the disturbance states; with them a K_tau step is first taken up in part by
  # Md_x (the roll and yaw equations share tau_x and tau_z through I_xz) and its
  # error 2 s after a change was 8.8 %; at 0.004 it is 3.5 % (config/square.yaml).
  process_noise_weights: [1/0.001^2, 1/0.001^2, 1/0.001^2, 1/0.003^2, 1/0.003^2, 1/0.003^2,
                          1/0.001^2, 1/0.001^2, 1/0.001^2, 1/0.01^2, 1/0.01^2, 1/0.01^2,
                          1/0.003^2, 1/0.004^2,
                          1/0.01^2, 1/0.01^2, 1/0.002^2, 1/0.002^2]

horizon: {N: 30, interval_s: 0.01}
integrator: {method: rk4, steps: 2}
# QP budget (decision, measured with nmpc-bench --worst-case and the tests):
# the interior point (OcpQpForwardRiccati's last resort) costs one forward
# factorisation of the window per iteration, ~0.13 ms on the bench machine in
# its slow state. From its cold start it needed 6 iterations on the bench
# loop's windows and 9-10 on tests/engine/test_mhe's windows with K_F on its
# bound; 12 leaves a margin (the default 30 allowed ~6 ms of the 10 ms
# period). Its answer is then polished: its active set held as equalities and
# solved exactly, each polish iteration one more factorisation; 2 bound the
# worst case at 14 factorisations. Fewer interior-point iterations leave the
# polish a set it does not settle in a few iterations on test_mhe's windows
# with K_F on its bound (cap 5-8 with 2-8 polish iterations: 6-28 windows of
# FollowsParameterStepsOnTheNoisyPlant not usable). A window whose polish does
# not settle is applied if the interior point's iterate is primal feasible
# (kQpMaxIterations).
qp: {max_iterations: 12, polish_iterations: 2}
