"""Fast positional constructors for the frozen ``slots`` dataclasses of the frame path.

A frozen dataclass's ``__init__`` sets every field through ``object.__setattr__`` (to get
past its own guard), which costs about as much as the rest of a small frame's decoding.
:func:`fast_constructor` generates (once, as :mod:`dataclasses` itself does) a function
that creates the instance with ``object.__new__`` and sets each slot through its member
descriptor.  The result is an ordinary instance of the class: equal to, hashed like and as
immutable as one built by the class itself (``tests/test_bus_fastnew.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

EMPTY: frozenset = frozenset()
"""The shared empty ``frozenset`` (no saturated signal: the common case)."""


def fast_constructor(cls: type) -> Callable:
    """``make(*fields)``: an instance of the frozen ``slots`` dataclass ``cls``.

    Raises
    ------
    TypeError
        ``cls`` is not a dataclass with ``slots=True``, or it has a ``__post_init__``.
    """
    if not dataclasses.is_dataclass(cls) or "__slots__" not in cls.__dict__:
        raise TypeError(f"{cls.__name__}: not a dataclass with slots=True")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__}: has a __post_init__, which make() would skip")
    names = [f.name for f in dataclasses.fields(cls)]
    namespace = {"_new": object.__new__, "_cls": cls,
                 **{f"_set_{n}": getattr(cls, n).__set__ for n in names}}
    lines = [f"def make({', '.join(names)}):", "    obj = _new(_cls)",
             *(f"    _set_{n}(obj, {n})" for n in names), "    return obj"]
    exec(compile("\n".join(lines) + "\n", f"<fast_constructor {cls.__name__}>", "exec"),  # noqa: S102
         namespace)
    make = namespace["make"]
    make.__doc__ = f"A {cls.__name__} from its fields, positionally (:func:`fast_constructor`)."
    return make
