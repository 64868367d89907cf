# The sample-time sweep's probe (rig sweep): a perturbation small enough (V +0.5 ft/s,
# theta -0.001 rad) that the controls stay inside their limits while the loop is stable, so
# the growth of the response is the loop's own, not the saturation's.
scenario:
  description: "small probe perturbation V +0.5 ft/s, theta -0.001 rad (sample-time sweep)"
  figures: "3.3.4a (sampling-rate effects)"
  duration_s: 30.0
  initial_offset: {V: 0.5, theta: -0.001}
  expected_verdict: {observer: stable, full_state: stable}
