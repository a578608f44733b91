// Modelica rendering of fmus/two_link_arm/model.c (documentation; the FMU is built from the C source).
model TwoLinkArm "Two-link planar arm, horizontal plane (infinity-norm and NLPDC papers, Table I/II)"
  import Modelica.Units.SI;
  parameter SI.Length l1 = 1, l2 = 1;
  parameter SI.Mass m1 = 5, m2 = 5;
  parameter SI.Length com1 = 0.5, com2 = 0.5;
  parameter SI.MomentOfInertia inertia1 = 5/3, inertia2 = 5/3 "about the COM (ERRATA: exactly 5/3)";
  parameter Real damping1(unit="N.m.s/rad") = 0, damping2(unit="N.m.s/rad") = 0;
  input SI.Torque T1, T2;
  output SI.Position x = l1 * cos(q1) + l2 * cos(q1 + q2);
  output SI.Position y = l1 * sin(q1) + l2 * sin(q1 + q2);
  output SI.Velocity xdot = der(x);
  output SI.Velocity ydot = der(y);
  SI.Angle q1(start = 0, fixed = true), q2(start = Modelica.Constants.pi / 2, fixed = true);
  SI.AngularVelocity qd1(start = 0, fixed = true), qd2(start = 0, fixed = true);
protected
  Real M11 = inertia1 + inertia2 + m1 * com1^2 + m2 * (l1^2 + com2^2 + 2 * l1 * com2 * cos(q2));
  Real M12 = inertia2 + m2 * (com2^2 + l1 * com2 * cos(q2));
  Real M22 = inertia2 + m2 * com2^2;
  Real h = -m2 * l1 * com2 * sin(q2);
equation
  der(q1) = qd1;
  der(q2) = qd2;
  M11 * der(qd1) + M12 * der(qd2) + h * (2 * qd1 * qd2 + qd2^2) + damping1 * qd1 = T1;
  M12 * der(qd1) + M22 * der(qd2) - h * qd1^2 + damping2 * qd2 = T2;
end TwoLinkArm;
