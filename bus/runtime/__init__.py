"""The node runtime: what every node process shares (clock, arguments, records, node base).

May import ``bus`` and ``config``; never ``plant_sim``, ``flight_computer``, ``bus.telemetry``
or ``scripts``.
"""
