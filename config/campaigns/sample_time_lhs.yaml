# Latin hypercube over the flight computer's implementation: sample time, computation delay and
# converter resolution (both sides).  Sample times and delays are rounded to whole plant steps
# (simulation.plant_step_s); bits to whole numbers.  The probe scenario stays out of
# saturation while the loop is stable, so the growth rate is the loop's own (rig sweep).
campaign:
  description: "probe: T in [0.02, 0.09] s, delay in [0, 0.015] s, 8-14 bit converters"
  scenario: probe
  duration_s: 15.0
  sampling: lhs
  runs: 100
  seed: 2
  dispersions:
    controller.law.sample_time_s: {distribution: uniform, low: 0.02, high: 0.09}
    controller.law.computation_delay_s: {distribution: uniform, low: 0.0, high: 0.015}
    bus.converter_bits: {distribution: uniform, low: 7.5, high: 14.5}
