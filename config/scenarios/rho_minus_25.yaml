# Figures 5.7a-b, 8.7: air density shifted -25 % (0.004842 -> 0.0036315 slug/ft^3) in the
# plant only; the controller keeps its nominal design.  Perturbation V +15, theta -0.05.
# With the observer the thesis (3.3.5) finds "at the lower bound the system oscillates"
# (the rig's verdicts: README scenario table).
scenario:
  description: "plant rho shifted -25 % (0.0036315 slug/ft^3), perturbation V +15, theta -0.05"
  figures: "5.7a-b, 8.7"
  duration_s: 10.0
  initial_offset: {V: 15.0, theta: -0.05}
  plant_overrides: ["aircraft.rho=0.0036315"]
  expected_verdict: {observer: oscillatory, full_state: stable}
