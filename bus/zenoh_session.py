"""The Zenoh session of one role: peer (or client) mode, multicast scouting off, explicit
endpoints, and authentication.

Authentication (``bus.zenoh.auth``): Zenoh's own user/password
authentication (``transport/auth/usrpwd``): the plant listens with a dictionary of allowed
users, the other roles present ``user:password`` read from a file or an environment
variable; a peer without them is never linked.  With ``access_control`` the plant's session
also denies every message of a peer outside this run's key space (Zenoh ACL rules).
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from bus.errors import BusError
from bus.transport import load_driver

if TYPE_CHECKING:
    from config.bus_schema import ZenohAuth, ZenohSettings


def zenoh_module():
    """The ``zenoh`` package, imported when a Zenoh transport is chosen."""
    return load_driver("zenoh", "zenoh", "eclipse-zenoh")


def read_credentials(auth: ZenohAuth) -> tuple[str, str]:
    """``(user, password)`` from ``auth.credentials_file`` or the ``credentials_env`` variable.

    Raises
    ------
    BusError
        Neither is set, the file cannot be read or is readable by group or others, or the
        text is not one line ``user:password``.
    """
    if auth.credentials_file:
        path = Path(auth.credentials_file).expanduser()
        source = f"bus.zenoh.auth.credentials_file {path}"
        try:
            mode = path.stat().st_mode
            text = path.read_text()
        except OSError as exc:
            raise BusError(f"{source}: cannot read it ({exc.strerror})") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise BusError(f"{source}: readable by group or others (mode {stat.filemode(mode)}"
                           f"); allow only its owner: chmod 600 {path}")
    else:
        source = f"environment variable {auth.credentials_env}"
        text = os.environ.get(auth.credentials_env)
        if text is None:
            raise BusError(f"bus.zenoh.auth.enabled: no credentials: set "
                           f"bus.zenoh.auth.credentials_file or the {source} to user:password")
    lines = text.strip().splitlines()
    user, colon, password = (lines[0] if lines else "").partition(":")
    if len(lines) != 1 or not colon or not user or not password:
        raise BusError(f"{source}: expected one line user:password")
    return user, password


def _dictionary_users(path: Path) -> list[str]:
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise BusError(f"bus.zenoh.auth.dictionary_file {path}: cannot read it "
                       f"({exc.strerror})") from None
    users = [line.partition(":")[0] for line in lines if ":" in line]
    if not users:
        raise BusError(f"bus.zenoh.auth.dictionary_file {path}: no line user:password")
    return users


def access_control(key_space: str, subscribe_space: str, users: list[str]) -> dict:
    """Zenoh ACL of the plant's session: deny all but this run's key space, for ``users``.

    Peers may declare subscribers on ``subscribe_space`` (the rig) and put, delete and
    subscribe within ``key_space`` (the run); every other message is denied.
    """
    flows = ["ingress", "egress"]
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [
            {"id": "run", "permission": "allow", "flows": flows,
             "messages": ["put", "delete", "declare_subscriber"], "key_exprs": [key_space]},
            {"id": "rig-subscribe", "permission": "allow", "flows": flows,
             "messages": ["declare_subscriber"], "key_exprs": [subscribe_space]},
        ],
        "subjects": [{"id": "rig-users", "usernames": users}],
        "policies": [{"rules": ["run", "rig-subscribe"], "subjects": ["rig-users"]}],
    }


@contextlib.contextmanager
def _dictionary(auth: ZenohAuth, user: str, password: str):
    """Path of the plant's user dictionary (a private temporary file if none is configured),
    and the users in it."""
    if auth.dictionary_file:
        path = Path(auth.dictionary_file).expanduser()
        yield path, _dictionary_users(path)
        return
    with tempfile.TemporaryDirectory(prefix="hilrig-zenoh-") as folder:  # mode 0700
        path = Path(folder) / "users"
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as handle:
            handle.write(f"{user}:{password}\n")
        yield path, [user]


@contextlib.contextmanager
def credentials(conf, auth: ZenohAuth, accepts: bool):
    """Put ``bus.zenoh.auth``'s user and password into ``conf`` (and, ``accepts``: the
    dictionary of the users a listener accepts) for a ``with`` block that opens the session;
    yields the accepted users (empty without ``accepts``)."""
    user, password = read_credentials(auth)
    conf.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
    conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    if not accepts:
        yield []
        return
    with _dictionary(auth, user, password) as (path, users):
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(path)))
        yield users


def open_session(settings: ZenohSettings, role: str, key_space: str, subscribe_space: str):
    """Open the zenoh session of one role (:func:`session_config`, plus ``bus.zenoh.auth``).

    Raises
    ------
    BusError
        Credentials missing or unreadable, or zenoh refused to open the session.
    """
    zenoh = zenoh_module()
    conf = session_config(settings, role)
    auth = settings.auth
    try:
        if not auth.enabled:
            return zenoh.open(conf)
        with credentials(conf, auth, accepts=role == "plant") as users:
            if role == "plant" and auth.access_control:
                conf.insert_json5("access_control", json.dumps(
                    access_control(key_space, subscribe_space, users)))
            return zenoh.open(conf)
    except BusError:
        raise
    except Exception as exc:
        raise BusError(f"zenoh: cannot open a {role} session (listen={list(settings.listen)}, "
                       f"connect={list(settings.connect)}): {exc}") from exc


def session_config(settings: ZenohSettings, role: str):
    """The ``zenoh.Config`` of one role: peer mode, multicast scouting off, explicit endpoints.

    The plant listens on ``settings.listen``; every other role connects to
    ``settings.connect`` (and listens nowhere).  The ``telemetry`` role is a Zenoh *client*:
    peers do not forward between other peers (gossip is off), but a peer routes for its
    clients, so the bridge hears the flight computer through the plant and reaches it.  With
    ``settings.via_router`` every role but the plant is a client of the router it connects
    to, which routes for it the same way.  Authentication is added by :func:`open_session`.
    """
    zenoh = zenoh_module()
    conf = zenoh.Config()
    client = role == "telemetry" or (role != "plant" and settings.via_router)
    conf.insert_json5("mode", json.dumps("client" if client else "peer"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")
    if role == "plant":
        conf.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
        conf.insert_json5("connect/endpoints", "[]")
    else:
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    conf.insert_json5("transport/unicast/lowlatency", json.dumps(settings.lowlatency))
    conf.insert_json5("transport/unicast/qos/enabled", json.dumps(settings.qos_enabled))
    return conf
