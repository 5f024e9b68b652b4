// An independent implementation of the tricopter's equations of motion
// (tricopter-spec.md section 2), written with rotation matrices rather than
// expanded sums, to check the generated model against. Test use only.
#pragma once

#include <Eigen/Dense>

#include <cmath>

namespace spec {

struct Constants {
  double m = 1.412, g = 9.81, l1 = 0.357, l2 = 0.2845, l3 = 0.149, l4 = 0.2755;
  double Ixx = 0.0149, Iyy = 0.0219, Izz = 0.0344, Ixz = 0.0202;
};

using Vec12 = Eigen::Matrix<double, 12, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;

// x = [pos_E, vel_B, (phi, theta, psi), omega_B]; u = [Omega1..3, mu].
inline Vec12 dynamics(const Vec12& x, const Vec4& u, double KF, double Ktau, const Constants& c = {}) {
  const double ph = x(6), th = x(7), ps = x(8);
  const Eigen::Vector3d v = x.segment<3>(3), w = x.segment<3>(9);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(ps, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(th, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(ph, Eigen::Vector3d::UnitX())).toRotationMatrix();
  Eigen::Matrix3d T;
  T << 1, std::sin(ph) * std::tan(th), std::cos(ph) * std::tan(th),
       0, std::cos(ph), -std::sin(ph),
       0, std::sin(ph) / std::cos(th), std::cos(ph) / std::cos(th);

  const double mu = u(3);
  const Eigen::Vector3d F = KF * u.head<3>().cwiseAbs2();
  const Eigen::Vector3d tau = Ktau * u.head<3>().cwiseAbs2();
  // Rotor thrust axes and positions in F_B; moments are r x F plus the drag torques.
  const Eigen::Vector3d axis3(0, -std::sin(mu), std::cos(mu));
  const Eigen::Vector3d r1(c.l3, -c.l2, 0), r2(c.l3, c.l4, 0), r3(-c.l1, 0, 0);
  const Eigen::Vector3d f1 = F(0) * Eigen::Vector3d::UnitZ(), f2 = F(1) * Eigen::Vector3d::UnitZ(),
                        f3 = F(2) * axis3;
  const Eigen::Vector3d force = f1 + f2 + f3;
  // Drag torques: rotor 1 (CW) +z, rotors 2 and 3 (CCW) -z along their axes.
  // tau3 acts about rotor 3's axis: (0, -sin mu, cos mu) * (-tau3) gives y = +tau3 sin mu.
  const Eigen::Vector3d moment = r1.cross(f1) + r2.cross(f2) + r3.cross(f3) +
                                 tau(0) * Eigen::Vector3d::UnitZ() - tau(1) * Eigen::Vector3d::UnitZ() -
                                 tau(2) * axis3;

  Eigen::Matrix3d I;
  I << c.Ixx, 0, c.Ixz, 0, c.Iyy, 0, c.Ixz, 0, c.Izz;
  // Gravity in F_B is R' (0, 0, -g); Newton in the rotating frame: vdot = -w x v + F/m + R'g.
  const Eigen::Vector3d gravity_B = R.transpose() * Eigen::Vector3d(0, 0, -c.g);
  const Eigen::Vector3d vdot = -w.cross(v) + force / c.m + gravity_B;
  const Eigen::Vector3d wdot = I.inverse() * (moment - w.cross(I * w));

  Vec12 xdot;
  xdot << R * v, vdot, T * w, wdot;
  return xdot;
}

}  // namespace spec
