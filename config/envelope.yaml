# Operating envelope (thesis section 3.3.5) and the gain schedule (chapter 5's proposal):
# `rig envelope`.  Each axis is swept one at a time from `start` to `stop` in `points` values;
# V, Xcg and rho points carry the base scenario's perturbation (V +15, theta -0.05), the
# set-point and disturbance axes start at trim.  Xcg and rho shift the plant only.
envelope:
  duration_s: 15.0                # [s] simulated per point
  base_scenario: perturbation     # catalog entry giving the excitation
  axes:
    V: {start: 140.0, stop: 270.0, points: 14}          # operating airspeed [ft/s] (equilibrium)
    theta_ref: {start: -0.35, stop: 0.2, points: 12}    # pitch set-point change [rad]
    dist_V: {start: 0.0, stop: 30.0, points: 11}        # constant V_dot disturbance [ft/s^2]
    dist_theta: {start: 0.0, stop: 0.5, points: 11}     # constant theta_dot disturbance [rad/s]
    Xcg: {start: -3.4, stop: 0.6, points: 21}           # plant centre of gravity [ft]
    rho: {start: 0.002, stop: 0.012, points: 11}        # plant air density [slug/ft^3]
  grid_points: 7                  # per axis for --grid A,B
  criteria:                       # first that applies names the point: untrimmed, unstable,
    max_saturation_s: 1.0         #   saturated: any control clipped longer than this [s]
    min_damping: 0.1              #   oscillatory: least damped closed-loop pole below this ...
    min_swings: 3                 #   ... or this many swings beyond the settle band ...
    tail_fraction: 0.4            #   ... in this last share of the run
    max_settling_s: 10.0          #   sluggish: not settled (simulation.response bands) by this [s]
  schedule:                       # --controller scheduled: designs at these airspeeds [ft/s]
    airspeeds: [150.0, 170.0, 190.66, 210.0, 230.0, 250.0]
    known: {}                     # e.g. {Xcg: [-3.0, -1.0, 0.2, 0.6]}: also scheduled on Xcg
  workers: 2                      # processes
