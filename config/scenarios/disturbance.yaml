# Figures 5.3a-d, 8.3a-b, 8.8c: constant disturbance added to xdot (section 3.3.2b):
# V_dot +10 ft/s^2, theta_dot +0.08 rad/s (a headwind, or an inaccurate reading).
scenario:
  description: "constant disturbance V_dot +10 ft/s^2, theta_dot +0.08 rad/s"
  figures: "5.3a-d, 8.3a-b, 8.8c"
  duration_s: 10.0
  disturbance: {V: 10.0, theta: 0.08}
  expected_verdict: {observer: stable, full_state: stable}
