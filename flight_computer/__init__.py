"""The digital controller and its process: design, the sampled law, analysis, the node.

May import ``config``, ``bus`` and the node runtime ``bus.runtime``; never ``scripts``.  The
design modules (``lqr_design``, ``factory``, ``analysis``, ``scheduling``, ``sensitivity``,
``continuous``) may import ``plant_sim`` to linearize the aircraft; the law, its signals and
the node never do (``tests/test_layers.py`` checks both).
"""
