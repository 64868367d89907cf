"""What crosses between processes: catalog, codec, transports, CAN hub, lockstep, recording.

May import ``config`` only; never ``plant_sim``, ``flight_computer`` or ``scripts``.  Its
subpackages ``bus.runtime`` (the node runtime) and ``bus.telemetry`` (the MAVLink bridge) sit
above it.
"""
