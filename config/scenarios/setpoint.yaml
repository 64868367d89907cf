# Figures 5.4a-d, 8.4a-b, 8.8d: set-point change V -15 ft/s, theta +0.05 rad.
scenario:
  description: "set-point change V -15 ft/s, theta +0.05 rad"
  figures: "5.4a-d, 8.4a-b, 8.8d"
  duration_s: 10.0
  setpoint_offset: {V: -15.0, theta: 0.05}
  expected_verdict: {observer: stable, full_state: stable}
