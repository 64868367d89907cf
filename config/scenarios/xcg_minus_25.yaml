# Figures 5.6a-b, 8.6: centre of gravity shifted -25 % (0.2 -> 0.15 ft) in the plant only;
# the controller keeps its nominal design.  Perturbation V +15, theta -0.05.
scenario:
  description: "plant Xcg shifted -25 % (0.15 ft), perturbation V +15, theta -0.05"
  figures: "5.6a-b, 8.6"
  duration_s: 10.0
  initial_offset: {V: 15.0, theta: -0.05}
  plant_overrides: ["aircraft.Xcg=0.15"]
  expected_verdict: {observer: stable, full_state: stable}
