# Plant integration settings shared by every harness (offline, lockstep, real time).
simulation:
  plant_step_s: 0.001        # [s] fixed RK4 step h of the plant (the AD-5's integration)
  divergence:                # leaving any range ends a run with the verdict "diverged"
    V_ft_s: [60.0, 400.0]
    alpha_rad: [-0.8, 0.8]
    theta_rad: [-1.2, 1.2]
    q_rad_s: [-5.0, 5.0]
    H_ft: [-5000.0, 30000.0]
  response:                  # how a recorded response is judged (summary.json, envelope, sweep)
    settle_band_V_ft_s: 1.0        # settled: |V - Vref| within this band ...
    settle_band_theta_rad: 0.005   # ... and |theta - theta_ref| within this one, to the end
    saturated_fraction: 0.1        # verdict "saturated" if any control saturates longer than this share
    marginal_growth_per_s: 0.01    # |growth rate| below this is "marginal" (sweep), above 0 grows
    oscillatory_damping: 0.1       # lightly damped: dominant closed-loop pole damping ratio below this
