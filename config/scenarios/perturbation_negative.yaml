# Figures 5.2a-b, 8.2a-b, 8.8b: initial perturbation V -10 ft/s, theta +0.1 rad.
# The larger pitch offset drives the elevator into its limit: "saturated".
scenario:
  description: "initial perturbation V -10 ft/s, theta +0.1 rad"
  figures: "5.2a-b, 8.2a-b, 8.8b"
  duration_s: 10.0
  initial_offset: {V: -10.0, theta: 0.1}
  expected_verdict: {observer: saturated, full_state: saturated}
