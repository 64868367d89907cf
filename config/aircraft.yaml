# The aircraft of R. L. Jackson (1977), Table 3, in the thesis's units (ft, slug, lb, s, rad).
# Signs and missing values resolved by ../shared/reference/ERRATA.md (Appendix D decides).
# Derived at run time: mass M = W / g; Cmcl = Cmcl0 + Xcg / c (ERRATA 7).
aircraft:
  # --- lift: Cl = Cl0 + Cla*alpha + Clf*flap -------------------------------------------
  Cl0: 0.0765        # [-]      lift coefficient at alpha = 0, flap = 0
  Cla: 4.62          # [1/rad]  lift-curve slope
  Clf: 0.365         # [1/rad]  lift per flap deflection
  # --- drag: Cd = Cd0 + Cdcl*Cl^2 + Cdf*flap ---------------------------------------------
  Cd0: 0.026         # [-]      zero-lift drag coefficient (Table 3 "Cdo")
  Cdcl: 0.062        # [-]      induced-drag factor
  Cdf: 0.021         # [1/rad]  drag per flap deflection
  # --- pitching moment: Cm = Cm0 + Cmcl*Cl + Cme*elev + Cmf*flap - (c/2V)(alpha_dot + q) ---
  Cm0: 0.1           # [-]      moment at zero lift (as printed; makes elevator trim ~2.23 rad, ERRATA 9)
  Cmcl0: -0.0529     # [-]      Cmcl at Xcg = 0; Cmcl = Cmcl0 + Xcg/c (ERRATA 7)
  Cme: -0.0354       # [1/rad]  moment per elevator deflection
  Cmf: -0.0368       # [1/rad]  moment per flap deflection
  # Pitch damping -(c/2V)(alpha_dot + q) is structural (ERRATA 6), no coefficient.
  # --- propeller thrust (Daly): Map, Bhp, T = Ne*Bhp*(Cto + Ctv V + Cth H + Ctvh V H) ------
  Cpo: 29.92         # [inHg]            manifold pressure at H = 0, N = 0
  Cph: -0.0009       # [inHg/ft]         manifold pressure per altitude (sign: ERRATA 4)
  Cpn: 0.00076       # [inHg/rpm]        manifold pressure per rpm
  Cpnt: -0.0165      # [inHg/rpm]        manifold pressure per rpm*throttle (sign: ERRATA 5)
  Cbo: -352.3        # [hp]              brake horsepower offset
  Cbn: 0.1155        # [hp/rpm]          brake horsepower per rpm
  Cbp: 10.8          # [hp/inHg]         brake horsepower per manifold pressure
  Cbh: 0.0025        # [hp/ft]           brake horsepower per altitude
  Cto: 3.5           # [lb/hp]           thrust per horsepower, constant term
  Ctv: -0.00642      # [lb/hp/(ft/s)]    thrust per hp per airspeed
  Cth: -4.73e-5      # [lb/hp/ft]        thrust per hp per altitude
  Ctvh: 8.7e-8       # [lb/hp/(ft^2/s)]  thrust per hp per airspeed*altitude
  # Table 3 also lists "Cbhp = 2.11"; no equation of the thesis uses it, so it is not a setting.
  N: 2500.0          # [rpm]             engine speed (constant)
  Ne: 2              # [-]               number of engines (missing from Table 3; ERRATA 3)
  # --- mass, geometry, atmosphere -------------------------------------------------------
  W: 4000.0          # [lb]              weight
  Iyy: 2050.0        # [slug ft^2]       pitch moment of inertia
  S: 180.0           # [ft^2]            wing area
  c: 5.0             # [ft]              mean chord
  Xcg: 0.2           # [ft]              centre of gravity (positive forward, see Cmcl)
  rho: 0.004842      # [slug/ft^3]       air density (constant over altitude in this model)
  g: 32.174          # [ft/s^2]          gravity (ERRATA 2)
  # --- absolute control limits used by trim (not from the thesis; our assumptions) -------
  limits:
    elevator_rad: [-3.5, 3.5]   # wide: Cm0 = 0.1 puts the elevator trim at ~2.23 rad (ERRATA 9)
    flap_rad: [-0.6, 1.0]       # the V = 170 ft/s, theta = 0.06 equilibrium needs a negative flap
    throttle: [0.0, 1.0]        # physical throttle travel

# The nominal (design) flight condition: level flight, so alpha = theta and q = 0 at trim.
flight_condition:
  V: 190.66          # [ft/s]  airspeed
  H: 2000.0          # [ft]    altitude
  theta: 0.0         # [rad]   pitch angle (= alpha in level flight)
