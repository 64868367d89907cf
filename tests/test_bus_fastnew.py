"""bus.fastnew: the generated constructors build ordinary, equal, frozen instances."""

from __future__ import annotations

import dataclasses

import pytest

from bus.codec import DecodedFrame, EncodedFrame, Rejection
from bus.fastnew import EMPTY, fast_constructor
from bus.transport import ReceivedFrame

CASES = [
    (EncodedFrame, (0x110, b"\x01\x02", "sensors", 3, frozenset({"pitch_rad"}))),
    (DecodedFrame, ("sensors", {"pitch_rad": 0.1}, 3, EMPTY, 12.5)),
    (Rejection, ("sensors", "corrupt", "CRC", 1.0)),
    (ReceivedFrame, (0x110, b"\x00" * 7, 2.0)),
]


@pytest.mark.parametrize(("cls", "args"), CASES, ids=[c.__name__ for c, _ in CASES])
def test_same_instance_as_the_class_builds(cls, args):
    made = fast_constructor(cls)(*args)
    built = cls(*args)
    assert type(made) is cls
    assert made == built and repr(made) == repr(built)
    if not any(isinstance(a, dict) for a in args):  # a dict field makes it unhashable
        assert hash(made) == hash(built)
    assert dataclasses.astuple(made) == args
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(made, dataclasses.fields(cls)[0].name, None)


def test_refuses_classes_it_cannot_build():
    @dataclasses.dataclass(frozen=True)
    class NoSlots:
        a: int

    @dataclasses.dataclass(frozen=True, slots=True)
    class PostInit:
        a: int

        def __post_init__(self):
            pass

    for cls in (NoSlots, PostInit, int):
        with pytest.raises(TypeError, match=cls.__name__):
            fast_constructor(cls)
