# Figures 5.2a-b, 8.2a-b, 8.8b: initial perturbation V -10 ft/s, theta +0.1 rad.
scenario:
  description: "initial perturbation V -10 ft/s, theta +0.1 rad"
  figures: "5.2a-b, 8.2a-b, 8.8b"
  duration_s: 10.0
  initial_offset: {V: -10.0, theta: 0.1}
  expected_verdict: {observer: stable, full_state: stable}
