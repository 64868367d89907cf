"""A run kept apart from every other: its run id, free ports if asked, its ports claimed."""

from __future__ import annotations

from bus.ports import PortClaim, claim_ports, free_port_overrides, new_run_id
from bus.zenoh_session import read_credentials
from config import load_config
from config.full_config import RigConfig


def isolate_run(config_dir: str | None, overrides: list[str], listens: bool = True
                ) -> tuple[RigConfig, list[str], PortClaim]:
    """The run's config with its run id (and free ports with ``bus.free_ports``), and the
    claim of its ports (:mod:`bus.ports`; none without ``listens``).

    Returns the config, the overrides the nodes get (``bus.run_id=...`` and any port moves
    appended) and the claim, to release when the run is over.

    Raises
    ------
    bus.ports.PortInUse
        A port is held by another run (named with its run id).
    BusError
        Zenoh authentication is enabled without readable credentials.
    """
    cfg = load_config(config_dir, overrides)
    overrides = list(overrides)
    if cfg.bus.free_ports:
        overrides += free_port_overrides(cfg.bus)
    if not any(text.startswith("bus.run_id=") for text in overrides):
        overrides.append(f"bus.run_id={new_run_id()}")
    cfg = load_config(config_dir, overrides)
    if cfg.bus.transport == "zenoh" and cfg.bus.zenoh.auth.enabled:
        read_credentials(cfg.bus.zenoh.auth)  # refuse now, not in both node processes
    claim = claim_ports(cfg.bus, cfg.bus.run_id) if listens else PortClaim(cfg.bus.run_id, [])
    return cfg, overrides, claim
