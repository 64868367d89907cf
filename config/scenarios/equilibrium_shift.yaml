# Figures 5.5a-b, 8.5a-b: the nominal design flown about another equilibrium,
# V = 170 ft/s, theta = 0.06 rad, with the perturbation V +15, theta -0.05.
# The elevator rides its +-0.5 rad deviation limit for over 10 % of the run: "saturated".
scenario:
  description: "equilibrium shift to V = 170 ft/s, theta = 0.06 rad, perturbation V +15, theta -0.05"
  figures: "5.5a-b, 8.5a-b"
  duration_s: 10.0
  equilibrium: {V: 170.0, H: 2000.0, theta: 0.06}
  initial_offset: {V: 15.0, theta: -0.05}
  expected_verdict: {observer: saturated, full_state: saturated}
