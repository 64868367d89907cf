# Monte Carlo dispersion (random sampling): the catalog perturbation (V +15 ft/s, theta -0.05)
# flown by the rig's sampled loop (T = 0.05 s, 12-bit converters) with the plant's centre of
# gravity and air density dispersed (plant only: the controller keeps its nominal design) and
# Gaussian noise on the pitch sensor.
campaign:
  description: "perturbation: Xcg ~ N(0.2, 0.4) ft, rho +-20 %, pitch-sensor noise 0-0.6 mrad"
  scenario: perturbation
  sampling: random
  runs: 200
  seed: 1
  dispersions:
    aircraft.Xcg: {distribution: normal, mean: 0.2, std: 0.4}
    aircraft.rho: {distribution: uniform, low: 0.0038736, high: 0.0058104}
    sensor_noise.pitch_rad: {distribution: uniform, low: 0.0, high: 0.0006}
