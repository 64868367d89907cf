"""The transport backends by name, each loaded only when chosen (python-can's ``BACKENDS``).

:data:`BACKENDS` maps every value of ``bus.transport`` to the ``module:class`` of its
:class:`~bus.transport.Transport`; :func:`open_transport` imports that module with
:mod:`importlib` when a node opens its transport, so a missing driver (``zenoh``, python-can)
fails only when its backend is chosen, with a message naming it.

``socketcan`` is not a name here: it is a CAN interface (``bus.can.interface``: remote,
socketcan, virtual), and one class, :class:`~bus.can_transport.CanTransport`, serves them all
through ``can.Bus(interface=...)``, which looks the name up in python-can's own table
(``can.interfaces.BACKENDS``).  A ``socketcan`` entry here would be a second way to say
``bus.transport: can`` with ``bus.can.interface: socketcan``.  (``rig soak --transport
socketcan`` is such a shorthand of the command line; it sets those two keys.)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from bus.errors import BusError
from bus.transport import ROLES, Transport

if TYPE_CHECKING:
    from bus.recording import BusRecorder
    from config.bus_schema import BusConfig

BACKENDS = {
    "zenoh": "bus.zenoh_transport:ZenohTransport",
    "can": "bus.can_transport:CanTransport",
}
"""``bus.transport`` -> ``module:class`` of its backend."""


def transport_class(name: str) -> type[Transport]:
    """The backend class of transport ``name``, its module imported now.

    Raises
    ------
    BusError
        ``name`` is not in :data:`BACKENDS` (the message lists them), or its module or one of
        its drivers cannot be imported.
    """
    try:
        target = BACKENDS[name]
    except KeyError:
        raise BusError(f"bus.transport: unknown transport {name!r}; choose from "
                       f"{', '.join(BACKENDS)}") from None
    module_name, _, class_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BusError(f"bus.transport {name!r}: its backend {module_name} cannot be "
                       f"imported: {exc}") from exc
    return getattr(module, class_name)


def open_transport(
    bus_config: BusConfig, role: str, recorder: BusRecorder | None = None
) -> Transport:
    """Open the transport chosen by ``bus_config.transport`` for one role.

    Parameters
    ----------
    bus_config : BusConfig
    role : {"plant", "flight_computer", "monitor", "telemetry"}
        The plant listens on ``bus.zenoh.listen``; the others connect to ``bus.zenoh.connect``.
    recorder : BusRecorder or None

    Raises
    ------
    BusError
        Unknown role or transport, or the backend cannot be opened.
    """
    if role not in ROLES:
        raise BusError(f"unknown transport role {role!r}; choose from {list(ROLES)}")
    return transport_class(bus_config.transport).from_config(bus_config, role, recorder=recorder)
