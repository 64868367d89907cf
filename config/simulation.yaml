# Plant integration settings shared by every harness (offline, lockstep, real time).
simulation:
  plant_step_s: 0.001        # [s] fixed RK4 step h of the plant (the AD-5's integration)
  divergence:                # leaving any range ends a run with the verdict "diverged"
    V_ft_s: [60.0, 400.0]
    alpha_rad: [-0.8, 0.8]
    theta_rad: [-1.2, 1.2]
    q_rad_s: [-5.0, 5.0]
    H_ft: [-5000.0, 30000.0]
