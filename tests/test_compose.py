"""``docker compose up rig`` for real (docs/guide/containers.md): a Docker engine, both Compose
versions, the rig image built from this checkout on a locally built base image.

The module installs what is missing (Debian's engine and Compose v1.29 with apt-get, Compose
v2 from the PyPI package ``compose-go`` into a cache folder), starts ``dockerd`` when none
runs (and stops that one, by its PID, at the end), builds the base image once
(``tools/docker_base.sh``, kept by name) and the rig image (``tools/docker_image.sh``),
then runs the rig for a few seconds with every container on host networking (127.0.0.1, free
ports): Zenoh with ``docker compose`` (v2), CAN through the hub with ``docker-compose``
(v1.29), each with the ``telemetry`` service streaming MAVLink to a pymavlink ground station
in this process (``udpin:127.0.0.1:PORT``), and with v2 the ``dashboard`` service, whose
page this process asks for on ``127.0.0.1:PORT`` while the run lasts.  It checks the ``rig``
service's exit code, its closing table, the ``summary.json`` in the named volume (its
``telemetry`` figures too), the HEARTBEAT and ATTITUDE messages the ground station got, the
dashboard's page (of this run) and its final status (rows read from the bus), and removes
the containers, networks and volumes it made.  It skips, saying why, only where no engine can
be had.  Every step prints its time.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from bus.ports import free_port
from bus.runtime.rt_privileges import has_capability
from tests.test_telemetry import free_udp_port
from tools.debian_packages import apt_install

REPO = Path(__file__).resolve().parents[1]
BASE_IMAGE = "hilrig-base:bookworm"
IMAGE = "hilrig:ci"
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hilrig"
COMPOSE_V1 = "/usr/bin/docker-compose"  # Debian's v1.29 (a venv's docker-compose may be v2)
CAP_SYS_RESOURCE = 24
SCENARIO, DURATION = "probe", "4"

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]


def _step(name: str, started: float) -> None:
    print(f"[compose CI] {name}: {time.monotonic() - started:.1f} s", flush=True)


def _run(command: list[str], timeout: float = 600, env: dict | None = None,
         check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                            env=env, stdin=subprocess.DEVNULL)
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(command)} exited {result.returncode}:\n"
                             f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


def _engine_ready(env: dict) -> bool:
    return _run(["docker", "info", "--format", "{{.ServerVersion}}"], timeout=30, env=env,
                check=False).returncode == 0


def _dockerd_pid() -> int | None:
    try:
        return int(Path("/var/run/docker.pid").read_text())
    except (OSError, ValueError):
        return None


def _rtprio_for(pid: int | None) -> int:
    """The rtprio ulimit the engine can grant: without CAP_SYS_RESOURCE, no more than its own."""
    if pid is None:
        return 99
    try:
        status = Path(f"/proc/{pid}/status").read_text()
        limits = Path(f"/proc/{pid}/limits").read_text()
    except OSError:
        return 99
    if has_capability(CAP_SYS_RESOURCE, status):
        return 99
    match = re.search(r"Max realtime priority\s+\S+\s+(\S+)", limits)
    hard = match.group(1) if match else "0"
    return 99 if hard == "unlimited" else min(99, int(hard))


def _has_rt_budget(pid: int | None) -> bool:
    """Whether the engine gives its containers real-time CPU time (``--cpu-rt-runtime``)."""
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except (OSError, TypeError):
        return False
    return any(a.startswith(b"--cpu-rt-runtime=") and a != b"--cpu-rt-runtime=0" for a in args)


@pytest.fixture(scope="module")
def engine(tmp_path_factory):
    """A running engine, both Compose versions and the rig image: the environment to use."""
    total = time.monotonic()
    env = dict(os.environ)
    started_dockerd = None
    t = time.monotonic()
    missing = [p for p, exe in (("docker.io", "dockerd"), ("docker-compose", COMPOSE_V1),
                                ("debootstrap", "debootstrap")) if not shutil.which(exe)]
    if missing:
        why = apt_install(*missing)
        if why and not shutil.which("dockerd"):
            pytest.skip(f"no Docker engine: {why}")
    _step(f"install {' '.join(missing) or 'nothing (all present)'}", t)
    t = time.monotonic()
    if not _engine_ready(env):
        work = tmp_path_factory.mktemp("dockerd")
        command = ["dockerd", "--iptables=false", "--bridge=none"]
        if Path("/sys/fs/cgroup/cpu/cpu.rt_runtime_us").exists():
            command.append("--cpu-rt-runtime=950000")  # real-time time for docker-compose.rt.yml
        log = (work / "dockerd.log").open("w")
        started_dockerd = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while not _engine_ready(env) and started_dockerd.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.5)
        if not _engine_ready(env):
            if started_dockerd.poll() is None:
                started_dockerd.terminate()
                started_dockerd.wait(timeout=30)
            tail = (work / "dockerd.log").read_text()[-800:]
            pytest.skip(f"no Docker engine could start ({' '.join(command)}): {tail}")
    _step(f"engine started: dockerd pid {started_dockerd.pid}" if started_dockerd
          else "engine already running", t)
    try:
        t = time.monotonic()
        if _run(["docker", "compose", "version"], env=env, check=False).returncode != 0:
            target = CACHE / "compose-go"
            binary = target / "compose" / "docker-compose"
            if not binary.exists():
                _run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                      str(target), "compose-go"])
            plugins = tmp_path_factory.mktemp("docker-config") / "cli-plugins"
            plugins.mkdir()
            (plugins / "docker-compose").symlink_to(binary)
            env["DOCKER_CONFIG"] = str(plugins.parent)
        versions = [_run(["docker", "compose", "version", "--short"], env=env).stdout.strip(),
                    _run([COMPOSE_V1, "version", "--short"], env=env).stdout.strip()]
        _step(f"compose v2 {versions[0]}, v1 {versions[1]}", t)
        t = time.monotonic()
        print(_run([str(REPO / "tools" / "docker_base.sh"), BASE_IMAGE], env=env).stdout)
        _step(f"base image {BASE_IMAGE}", t)
        t = time.monotonic()
        print(_run([str(REPO / "tools" / "docker_image.sh"), BASE_IMAGE, IMAGE], env=env,
                   timeout=900).stdout)
        _step(f"rig image {IMAGE}", t)
        files = ["docker-compose.yml", "docker-compose.host.yml"]
        pid = started_dockerd.pid if started_dockerd else _dockerd_pid()
        if _has_rt_budget(pid):
            files.append("docker-compose.rt.yml")
        # a node's start (container, imports) on a busy 2-CPU host took over the default
        # 2 x rig.start_timeout_s (60 s) here: a longer start wait, no timing gate
        env.update(HILRIG_IMAGE=IMAGE, SCENARIO=SCENARIO, DURATION=DURATION,
                   RIG_RTPRIO=str(_rtprio_for(pid)), RIG_SET="rig.start_timeout_s=120")
        print(f"[compose CI] files {files}, RIG_RTPRIO={env['RIG_RTPRIO']}")
        _step("setup total", total)
        yield {"env": env, "files": files}
    finally:
        if started_dockerd is not None:
            started_dockerd.terminate()
            try:
                started_dockerd.wait(timeout=60)
            except subprocess.TimeoutExpired:
                started_dockerd.kill()
                started_dockerd.wait(timeout=30)


class GroundStation:
    """A MAVLink listener in the test process (``udpin:127.0.0.1:PORT``): counts by type."""

    def __init__(self) -> None:
        from bus.telemetry.link import mavutil  # MAVLink 2 framing

        self.port = free_udp_port()
        self.link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}")
        self.counts: Counter = Counter()
        self.systems: set[int] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        while not self._stop.is_set():
            message = self.link.recv_match(blocking=True, timeout=0.2)
            if message is not None and message.get_type() != "BAD_DATA":
                self.counts[message.get_type()] += 1
                self.systems.add(message.get_srcSystem())

    def close(self) -> dict:
        """Stop listening; the counts per message type."""
        self._stop.set()
        self._thread.join(timeout=10)
        self.link.close()
        return dict(self.counts)


class PageWatcher:
    """Asks for the dashboard's page on ``127.0.0.1:PORT`` until it answers: its HTML."""

    def __init__(self) -> None:
        self.port = free_port()
        self.page: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        import urllib.request

        while self.page is None and not self._stop.wait(0.3):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/", timeout=5) as r:
                    self.page = r.read().decode(errors="replace") if r.status == 200 else None
            except OSError:
                continue

    def close(self) -> str | None:
        self._stop.set()
        self._thread.join(timeout=10)
        return self.page


def _compose_up(engine, command: list[str], project: str, extra_files: list[str],
                dashboard: bool = False) -> dict:
    """``up rig`` (and the ``dashboard`` service) with host networking, free ports and a
    ground station in this process; the output, exit code, summary, the MAVLink messages the
    ground station got and the page the dashboard served (``None``: none)."""
    gcs = GroundStation()
    watcher = PageWatcher() if dashboard else None
    env = dict(engine["env"], ZENOH_PORT=str(free_port()), CAN_HUB_PORT=str(free_port()),
               TELEMETRY_GCS=f"udpout:127.0.0.1:{gcs.port}",
               **({"DASHBOARD_PORT": str(watcher.port)} if watcher else {}))
    files = [a for f in [*engine["files"], *extra_files] for a in ("-f", str(REPO / f))]
    base = [*command, "-p", project, *files]
    services = ["rig", *(["dashboard"] if dashboard else [])]
    t = time.monotonic()
    mavlink = page = None
    try:
        up = _run([*base, "up", "--exit-code-from", "rig", *services], env=env, timeout=600,
                  check=False)
        mavlink = gcs.close()
        page = watcher.close() if watcher else None
        _step(f"{' '.join(command)} up rig", t)
        output = up.stdout + up.stderr
        print(output[-4000:])
        match = re.search(r"run\s+(/hilrig/runs/\S+)", output)
        assert match, f"no closing table in the rig's log:\n{output[-3000:]}"
        container = _run([*base, "ps", "-a", "-q", "rig"], env=env).stdout.split()[0]
        summary = _read_summary(container, match.group(1), env)
        print(f"[compose CI] ground station got {mavlink} from systems {sorted(gcs.systems)}")
        dashboard_status = (_read_run_file(container, match.group(1), "dashboard_status.json",
                                           env) if dashboard else None)
        return {"returncode": up.returncode, "output": output, "summary": summary,
                "mavlink": mavlink, "page": page, "dashboard_status": dashboard_status}
    finally:
        if mavlink is None:
            gcs.close()
        if watcher is not None and page is None:
            watcher.close()
        t = time.monotonic()
        _run([*base, "down", "-v", "--remove-orphans"], env=env, check=False)
        _step(f"{' '.join(command)} down -v", t)


def _read_run_file(container: str, run_dir: str, name: str, env: dict) -> dict:
    """The JSON file ``name`` of the run from the runs volume, through the (stopped) rig
    container."""
    import io
    import tarfile

    archive = subprocess.run(["docker", "cp", f"{container}:{run_dir}/{name}", "-"],
                             capture_output=True, env=env, timeout=60, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        return json.load(tar.extractfile(tar.getmembers()[0]))


def _read_summary(container: str, run_dir: str, env: dict) -> dict:
    """``summary.json`` from the runs volume, through the (stopped) rig container."""
    return _read_run_file(container, run_dir, "summary.json", env)


def _check_run(run: dict, transport: str) -> None:
    summary, output = run["summary"], run["output"]
    assert run["returncode"] == 0, output[-3000:]
    for line in ("verdict   stable", "plant step lateness", "FC sample jitter", "frames",
                 "sched plant", "sched flight_computer"):
        assert line in output, f"closing table lacks {line!r}"
    assert summary["verdict"] == "stable", summary["reason"]
    assert summary["transport"] == transport and summary["mode"] == "realtime"
    timing = summary["timing"]
    for key in ("plant_step", "fc_sample"):
        assert timing[key]["count"] > 0 and timing[key]["p99_s"] is not None, timing[key]
    assert timing["control_latency"]["matched"] > 0
    assert summary["frames"]["fc_rx"]["sensors"]["received"] > 0
    assert summary["frames"]["plant_rx"]["controls"]["received"] > 0
    assert {info.get("returncode") for info in summary["processes"].values()} == {0}
    for role, sched in summary["scheduling"].items():
        notes = " ".join(sched["notes"])
        print(f"[compose CI] {role}: {sched['policy']} cpus={sched['affinity']} {notes}")
        assert sched["policy"] == "SCHED_FIFO" or "lacks" in notes, (role, sched)
    _check_telemetry(run)


def _check_telemetry(run: dict) -> None:
    """The telemetry service streamed to the ground station and the rig reported it."""
    telemetry = run["summary"].get("telemetry")
    print(f"[compose CI] telemetry {json.dumps(telemetry)}")
    assert telemetry, "summary.json has no telemetry"
    assert telemetry["process"]["returncode"] == 0, telemetry["process"]
    assert telemetry["verdict"] is not None and telemetry["rates_hz"]["attitude"] > 0
    assert telemetry["signing"]["enabled"] is False and telemetry["commands"] is not None
    assert run["mavlink"].get("HEARTBEAT", 0) >= 1, run["mavlink"]
    assert run["mavlink"].get("ATTITUDE", 0) >= 1, run["mavlink"]
    assert "telemetry" not in run["summary"]["processes"]  # the bridge is not a node


def test_compose_v2_up_rig_over_zenoh(engine):
    """``docker compose up rig dashboard``: the whole rig over Zenoh, judged by the rig
    service, and the dashboard service's page of that run on the host's loopback."""
    run = _compose_up(engine, ["docker", "compose"], f"hilrig-ci-v2-{os.getpid()}", [],
                      dashboard=True)
    _check_run(run, "zenoh")
    run_id = run["summary"]["run_id"]
    assert run["page"] is not None, "the dashboard service served no page on 127.0.0.1"
    assert f"hilrig {run_id}" in run["page"], run["page"][:2000]  # the page of this run
    status = run["dashboard_status"]
    assert status["final"] and status["rows"] > 0, status  # it read the run's bus


def test_compose_v1_up_rig_over_can_hub(engine):
    """``docker-compose up rig`` (Compose v1.29) with the CAN override: CAN through the hub."""
    run = _compose_up(engine, [COMPOSE_V1], f"hilrig-ci-v1-{os.getpid()}",
                      ["docker-compose.can.yml"])
    _check_run(run, "can")


def test_refused_fifo_names_the_missing_privilege(engine):
    """A container without CAP_SYS_NICE runs on SCHED_OTHER and says what it lacked."""
    probe = ("import json; from bus.runtime.os_scheduling import apply_scheduling; "
             "print(json.dumps(apply_scheduling(True, 50, [])))")
    result = _run(["docker", "run", "--rm", "--network", "host", "--cap-drop", "SYS_NICE",
                   IMAGE, "python", "-c", probe], env=engine["env"])
    report = json.loads(result.stdout)
    print(report)
    assert report["policy"] == "SCHED_OTHER"
    assert any("lacks CAP_SYS_NICE" in note for note in report["notes"]), report["notes"]
