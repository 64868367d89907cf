# The whole rig in containers:  docker compose up rig --exit-code-from rig
# (Compose v2 `docker compose` and Compose v1.29 `docker-compose` both read this file.)
#
#   rig              the run supervisor: prepares the run (config.json, design.json), starts the
#                    CAN hub when TRANSPORT=can, announces the run in the runs volume, waits for
#                    the nodes, judges the run, writes summary.json and prints the closing
#                    table; its exit code is the run's (rig up's)
#   plant            python -m plant_sim of the announced run (the AD-5)
#   flight-computer  python -m flight_computer of the announced run, with its design.json
#   telemetry        python -m bus.telemetry of the announced run: the MAVLink 2 bridge,
#                    streaming to TELEMETRY_GCS (the host's UDP 14550 by default); the rig
#                    stops it after the nodes and reports it in summary.json (telemetry)
#   dashboard        python -m bus.dashboard of the announced run: the live page on the
#                    host's http://127.0.0.1:${DASHBOARD_PORT:-8050}/ (not started by
#                    `up rig`: docker compose up rig dashboard --exit-code-from rig; with
#                    docker-compose.host.yml on 127.0.0.1:${DASHBOARD_PORT:-8050} of the
#                    host's network, Compose v2 only: v1.29 refuses the published port there)
#
# Environment (with defaults): SCENARIO=perturbation DURATION=30 TRANSPORT=zenoh
#   RIG_SET="key=value ..." (more --set for the run), ZENOH_PORT=7447, CAN_HUB_PORT=54701,
#   TELEMETRY=1 (0: the run has no bridge), TELEMETRY_GCS=udpout:gcs:14550 (gcs: the host),
#   CAN_INTERFACE=remote, CAN_CHANNEL=vcan0, PLANT_CPUS=1, FC_CPUS=0, RIG_RTPRIO=99,
#   DASHBOARD_PORT=8050, HILRIG_IMAGE=hilrig:latest, BASE_IMAGE=python:3.11-slim (build only).
# Variants (README "Containers"): -f docker-compose.host.yml (host networking, 127.0.0.1),
#   -f docker-compose.can.yml (CAN over the hub), -f docker-compose.socketcan.yml (vcan0),
#   -f docker-compose.rt.yml (real-time CPU time on cgroup v1 hosts with RT group scheduling).

x-node: &node
  image: ${HILRIG_IMAGE:-hilrig:latest}
  volumes:
    - runs:/hilrig/runs
  # real time: SCHED_FIFO needs CAP_SYS_NICE (root here) or an RLIMIT_RTPRIO; each node runs
  # on its own CPU.  Refused privileges are named in the summary's scheduling notes.
  cap_add:
    - SYS_NICE
  ulimits:
    rtprio:
      soft: ${RIG_RTPRIO:-99}
      hard: ${RIG_RTPRIO:-99}
  stop_grace_period: 20s

services:
  plant:
    <<: *node
    command: ["rig", "up", "--node", "plant"]
    cpuset: "${PLANT_CPUS:-1}"

  flight-computer:
    <<: *node
    command: ["rig", "up", "--node", "flight_computer"]
    cpuset: "${FC_CPUS:-0}"

  telemetry:
    image: ${HILRIG_IMAGE:-hilrig:latest}
    volumes:
      - runs:/hilrig/runs
    stop_grace_period: 20s
    # "gcs" is the host (its address on the engine's bridge), where a ground station listens
    extra_hosts: ["gcs:host-gateway"]
    environment:
      TELEMETRY_GCS: ${TELEMETRY_GCS:-udpout:gcs:14550}
    command: ["sh", "-c", "exec rig up --node telemetry --set \"telemetry.gcs=$$TELEMETRY_GCS\""]

  dashboard:
    image: ${HILRIG_IMAGE:-hilrig:latest}
    volumes:
      - runs:/hilrig/runs
    stop_grace_period: 20s
    # the page on the host's loopback only (it takes set points): http://127.0.0.1:8050/
    ports:
      - "127.0.0.1:${DASHBOARD_PORT:-8050}:8050"
    command: ["rig", "up", "--node", "dashboard", "--set", "dashboard.host=0.0.0.0"]

  rig:
    image: ${HILRIG_IMAGE:-hilrig:latest}
    build:
      context: .
      network: host   # RUN steps without a bridge network (engines started with --bridge=none)
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
    volumes:
      - runs:/hilrig/runs
    depends_on:
      - plant
      - flight-computer
      - telemetry
    stop_grace_period: 30s
    environment:
      SCENARIO: ${SCENARIO:-perturbation}
      DURATION: ${DURATION:-30}
      TRANSPORT: ${TRANSPORT:-zenoh}
      RIG_SET: ${RIG_SET:-}
      ZENOH_PORT: ${ZENOH_PORT:-7447}
      CAN_HUB_PORT: ${CAN_HUB_PORT:-54701}
      CAN_INTERFACE: ${CAN_INTERFACE:-remote}
      CAN_CHANNEL: ${CAN_CHANNEL:-vcan0}
      TELEMETRY: ${TELEMETRY:-1}
    # the nodes find each other by service name: the plant listens on its own address, the
    # flight computer connects to it; the rig serves the CAN hub (multicast scouting is off)
    command:
      - sh
      - -c
      - >-
        set --;
        for s in $$RIG_SET; do set -- "$$@" --set "$$s"; done;
        case "$$TELEMETRY" in 1|true|yes) set -- "$$@" --telemetry;; esac;
        exec rig up --external-nodes --scenario "$$SCENARIO" --duration "$$DURATION"
        --transport "$$TRANSPORT"
        --set "bus.zenoh.listen=[\"tcp/plant:$$ZENOH_PORT\"]"
        --set "bus.zenoh.connect=[\"tcp/plant:$$ZENOH_PORT\"]"
        --set "bus.can.interface=$$CAN_INTERFACE" --set "bus.can.channel=$$CAN_CHANNEL"
        --set bus.can.hub_host=rig --set "bus.can.hub_port=$$CAN_HUB_PORT"
        "$$@"

volumes:
  runs:
