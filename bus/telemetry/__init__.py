"""The MAVLink 2 telemetry bridge: a node that reads the bus and speaks to a ground station.

``python -m bus.telemetry``, ``rig telemetry``, ``rig up --telemetry``.  May import ``bus``,
``config`` and pymavlink; never ``plant_sim``, ``flight_computer`` or ``scripts``.  SI
conversion of the model's units (ft, ft/s, rad) happens here only.
"""
