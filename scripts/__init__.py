"""The run engines that couple plant and flight computer, and the ``rig`` command (``scripts.cli``).

Engines (harness, rig runner and its judge, sweeps, envelope, soak, campaigns, supervision)
may import ``plant_sim``, ``flight_computer``, ``bus`` and ``config``; they never import
``scripts.cli``, which sits above them.
"""
