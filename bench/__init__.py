"""Benchmarks (not installed): ``python -m bench.<name>`` or ``rig bench``; each prints JSON."""
