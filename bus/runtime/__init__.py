"""The node runtime: what every node process shares.

Deadline clock (:mod:`~bus.runtime.clock`), lateness statistics (:mod:`~bus.runtime.stats`),
OS scheduling (:mod:`~bus.runtime.os_scheduling`), stop signals (:mod:`~bus.runtime.signals`),
the records writer (:mod:`~bus.runtime.records`), the run's end
(:mod:`~bus.runtime.run_end`), the command-line arguments (:mod:`~bus.runtime.arguments`) and
the node base with the nodes' ``main`` (:mod:`~bus.runtime.node_base`).  Status files are
written with :mod:`bus.status_file` (the fault log of :mod:`bus.faults` uses it too, so it
sits in ``bus``).

May import ``bus`` and ``config``; never ``plant_sim``, ``flight_computer``, ``bus.telemetry``
or ``scripts``.
"""
