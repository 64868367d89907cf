# The flight computer (R. L. Jackson 1977, chapter 3, Appendices A, B, D; ERRATA 10-15).
# Units: the LQR and observer work on the scaled augmented model (V, H, x6 divided by 100,
# ERRATA 10); the law takes and returns physical units (ft/s, rad, ft; rad deviations, 0..1).
controller:
  design: continuous              # continuous (thesis) | discrete (dlqr + discrete observer at T)
  weights:
    # Appendix D's "C" is sqrt(diag Q) (ERRATA 11); states alpha, V/100, theta, q, H/100, x6/100, x7
    Q_sqrt_diag: [0.05, 1.2, 0.05, 0.1, 0.25, 2.5, 2.5]
    # Appendix D prints R inverted (ERRATA 12): diag(1/10, 1/0.14, 1/2)
    R_diag: [0.1, 7.142857142857143, 0.5]
  observer:
    gain: thesis                  # thesis (ERRATA 15) | riccati (dual LQR) | place (poles below)
    thesis_K:                     # rows alpha, q; columns V, theta, H, x6, x7 (scaled units)
      - [72.49, -0.74, 0.0, 0.0, 0.0]
      - [0.079, 98.99, 0.0, 0.0, 0.0]
    riccati_Q_diag: [1.0, 1.0]                      # on [alpha, q]
    riccati_R_diag: [1.9e-4, 1.02e-4, 10000.0, 1.0, 1.0]  # on [V/100, theta, H/100, x6/100, x7]
    poles: [-13.0, -100.0]        # [1/s] for gain: place (eig of G1 = A22 - K A12)
  law:
    sample_time_s: 0.05           # T [s]; critical T per setting: `rig predict` (README)
    observer_discretization: zoh  # zoh (exact) | euler | tustin
    integrator_discretization: euler  # euler | backward_euler | trapezoid
    computation_delay_s: 0.0      # tau [s], 0 <= tau < T: command applied tau after the sample
    delay_one_sample: false       # true: the law returns the previous sample's command
    measurement: observer         # observer (V, theta, H measured) | full_state
    limits:                       # elevator, flap: deviation from trim [rad]; throttle absolute
      elevator_dev_rad: [-0.5, 0.5]
      flap_dev_rad: [-0.5, 0.5]
      throttle: [0.0, 1.0]
  analysis:                       # rig predict: rho(T) scan and bisection of the critical T
    T_min: 0.002                  # [s]
    T_max: 0.3                    # [s]; no crossing below it -> critical_T null
    points: 150
    tolerance_s: 1.0e-4           # [s]
