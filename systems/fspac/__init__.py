"""Force-sensorless power assist control: velocity estimator, disturbance and force observers,
model impedance and the feedback gains (constant, VD-TG)."""
