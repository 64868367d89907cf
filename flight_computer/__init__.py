"""The digital controller and its process: design, the sampled law, analysis, the node.

May import ``config``, ``bus`` and the node runtime ``bus.runtime``; never ``scripts``.  The
design modules (``lqr_design``, ``factory``, ``analysis``, ``scheduling``, ``sensitivity``:
``FC_DESIGN`` in ``tests/test_layers.py``) may import ``plant_sim`` to linearize the aircraft;
the others (the law, its signals, the node, ``continuous``) never do (the test checks both).
"""
