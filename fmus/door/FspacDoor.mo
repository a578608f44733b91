// Modelica rendering of fmus/door/model.c (documentation; the FMU is built from the C source).
model FspacDoor "FSPAC door apparatus: door, rail-and-link drive, friction (thesis Sec. 4.1)"
  import Modelica.Units.SI;
  parameter SI.MomentOfInertia door_inertia = 5.0;
  parameter Real hinge_damping(unit="N.m.s/rad") = 0.5;
  parameter SI.Mass moving_mass = 3.0 "drive inertia reflected to the slider";
  parameter Real viscous(unit="N.s/m") = 20.0;
  parameter SI.Force coulomb = 4.0;
  parameter SI.Force static = 6.0;
  parameter SI.Velocity stribeck_velocity = 5e-4;
  parameter SI.Velocity smoothing_velocity = 5e-5;
  parameter SI.Length l1 = 0.3 "hinge to the door-link pin";
  parameter SI.Length l2 = 0.6 "link";
  parameter SI.Length rail_offset = -0.2 "< 0: x rail at y = offset (linear motor); >= 0: y rail at x = offset (ballscrew)";
  input SI.Force actuator_force;
  input SI.Torque external_torque;
  output SI.Angle door_angle = theta;
  output SI.AngularVelocity door_velocity = omega;
  output SI.Length slider_position = s;
  output SI.Torque drive_torque = h * actuator_force;
  SI.Angle theta(start = 1.0908307824964558, fixed = true);
  SI.AngularVelocity omega(start = 0, fixed = true);
  SI.Length s "slider position on the rail";
  Real h(unit="m/rad") "transmission ds/dtheta";
protected
  Real ax = if rail_offset >= 0 then 0 else 1;
  Real ay = if rail_offset >= 0 then 1 else 0;
  Real px = if rail_offset >= 0 then rail_offset else 0;
  Real py = if rail_offset >= 0 then 0 else rail_offset;
  Real br = if rail_offset >= 0 then -1 else 1 "assembly branch";
  Real dx = px - l1 * cos(theta), dy = py - l1 * sin(theta);
  Real da = dx * ax + dy * ay;
  Real disc = da^2 - (dx^2 + dy^2) + l2^2;
  Real dda = l1 * sin(theta) * ax - l1 * cos(theta) * ay "d(da)/dtheta";
  Real ddisc = 2 * da * dda - 2 * (dx * l1 * sin(theta) - dy * l1 * cos(theta)) "d(disc)/dtheta";
  Real v_slider = h * omega;
  Real friction = viscous * v_slider + (coulomb + (static - coulomb) * exp(-(v_slider / stribeck_velocity)^2)) * tanh(v_slider / smoothing_velocity);
equation
  s = -da + br * sqrt(disc);
  h = -dda + br * ddisc / (2 * sqrt(disc)) "ds/dtheta, as in model.c";
  der(theta) = omega;
  (door_inertia + moving_mass * h^2) * der(omega) + moving_mass * h * der(h) * omega = h * (actuator_force - friction) + external_torque - hinge_damping * omega;
  annotation(Documentation(info = "<html>See fmus/door/readme.md. The C source computes h = ds/dtheta analytically and dh/dtheta by central differences.</html>"));
end FspacDoor;
