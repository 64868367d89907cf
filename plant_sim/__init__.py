"""The aircraft and its real-time process: model, trim, linearization, integrator, plant node.

May import ``config``, ``bus`` and the node runtime ``bus.runtime``; never ``flight_computer``
or ``scripts``.  The model itself knows nothing of buses or clocks.
"""
