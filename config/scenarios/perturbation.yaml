# Figures 5.1a-f and 8.1a-d: initial perturbation V +15 ft/s, theta -0.05 rad (a gust).
scenario:
  description: "initial perturbation V +15 ft/s, theta -0.05 rad"
  figures: "5.1a-f, 8.1a-d"
  duration_s: 10.0
  initial_offset: {V: 15.0, theta: -0.05}
  expected_verdict: {observer: stable, full_state: stable}
