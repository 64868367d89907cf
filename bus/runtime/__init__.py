"""The node runtime: what every node process shares (a node base on :mod:`bus.clock`).

May import ``bus`` and ``config``; never ``plant_sim``, ``flight_computer`` or ``scripts``.
"""
