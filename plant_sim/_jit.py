"""numba's ``njit`` when numba is installed, else a no-op decorator with the same shape.

The decorated function keeps a ``py_func`` attribute either way, so callers can always reach the
pure-Python original (used for complex-step derivatives).
"""

from __future__ import annotations

try:
    from numba import njit as _numba_njit
except ImportError:  # pragma: no cover - numba is a declared dependency
    _numba_njit = None


def njit(function):
    """Compile ``function`` with numba (cached on disk) or return it unchanged."""
    if _numba_njit is None:
        function.py_func = function
        return function
    compiled = _numba_njit(cache=True)(function)
    if not hasattr(compiled, "py_func"):  # NUMBA_DISABLE_JIT=1: numba returns the function
        compiled.py_func = function
    return compiled
