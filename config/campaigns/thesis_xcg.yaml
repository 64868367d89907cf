# The link to the thesis's local sensitivity (chapter 4): a small dispersion of the plant's
# Xcg (+-2 %) on the probe scenario (nothing saturates), flown by the continuous controller,
# the loop that eqs. 4.1/4.2 linearize.  The least-squares slope of theta(1.2 s) against Xcg,
# times the nominal 0.2 ft, is p dtheta/dp: compare it with
# `rig sensitivity --param Xcg --scenario probe` (README "Campaigns").
# `--loop sampled` flies the rig's sampled law instead (quantize: false = ideal converters).
campaign:
  description: "probe: Xcg +-2 %, continuous controller, theta(1.2 s) slope vs rig sensitivity"
  scenario: probe
  loop: continuous
  quantize: false
  duration_s: 1.5
  sampling: lhs
  runs: 16
  seed: 4
  dispersions:
    aircraft.Xcg: {distribution: uniform, low: 0.196, high: 0.204}
  figures: [theta_dev_at_1.2_s]
