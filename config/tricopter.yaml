# Tilt-rotor tricopter: Table I of Mehndiratta & Kayacan (ACC 2018) and the
# physical limits of the rotors and the tilt servo. SI units throughout.
# Every constant may be used by name in the expressions of an OCP file.
name: tricopter
constants:
  m:     {value: 1.412,   unit: kg,       doc: mass}
  g:     {value: 9.81,    unit: m/s^2,    doc: gravitational acceleration}
  l1:    {value: 0.357,   unit: m,        doc: back rotor arm (along -x_B)}
  l2:    {value: 0.2845,  unit: m,        doc: right rotor arm (along -y_B)}
  l3:    {value: 0.149,   unit: m,        doc: front rotors' arm (along +x_B)}
  l4:    {value: 0.2755,  unit: m,        doc: left rotor arm (along +y_B)}
  Ixx:   {value: 0.0149,  unit: kg m^2,   doc: inertia about x_B}
  Iyy:   {value: 0.0219,  unit: kg m^2,   doc: inertia about y_B}
  Izz:   {value: 0.0344,  unit: kg m^2,   doc: inertia about z_B}
  Ixz:   {value: 0.0202,  unit: kg m^2,   doc: product of inertia x_B z_B}
  KF0:   {value: 6.85e-6, unit: N s^2,    doc: nominal thrust coefficient}
  Ktau0: {value: 3.35e-7, unit: N m s^2,  doc: nominal drag-moment coefficient}
# Physical actuator limits (decision: the paper states only the solvers' bounds;
# these are what the plant saturates at, wider than any solver bound).
limits:
  rotor_speed_rad_s: {min: 0.0, max: 1100.0}
  tilt_rad: {min: -0.5236, max: 0.5236}
