# Global sensitivity (Sobol indices, SALib): a Saltelli plan over three plant parameters,
# N = 64 base samples -> N (d + 2) = 320 runs.  Truncated normals keep the parameters in a
# physical range.
campaign:
  description: "perturbation: Sobol indices of Xcg, rho and Cla (plant only)"
  scenario: perturbation
  sampling: saltelli
  runs: 64
  seed: 3
  dispersions:
    aircraft.Xcg: {distribution: uniform, low: -0.6, high: 0.6}
    aircraft.rho: {distribution: truncnormal, mean: 0.004842, std: 0.0006, low: 0.0038, high: 0.0058}
    aircraft.Cla: {distribution: uniform, low: 4.16, high: 5.08}
  figures: [settling_time_s, overshoot_theta_rad, peak_elevator, theta_dev_at_1.2_s]
