# Host networking: every service on the host's network, all traffic on 127.0.0.1.
#   ZENOH_PORT=... CAN_HUB_PORT=... TELEMETRY_GCS=udpout:127.0.0.1:PORT \
#       docker compose -f docker-compose.yml -f docker-compose.host.yml up rig --exit-code-from rig
# The service names resolve to 127.0.0.1 (extra_hosts), so the endpoints stay the same;
# pick free ports when other rigs run on the host.
services:
  plant:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
  flight-computer:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
  telemetry:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
    environment:   # the ground station on this host's loopback
      TELEMETRY_GCS: ${TELEMETRY_GCS:-udpout:127.0.0.1:14550}
  dashboard:   # the page on this host's loopback, port DASHBOARD_PORT (the base file's
    network_mode: host   # published port is discarded, with Compose v2's warning)
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
    environment:
      DASHBOARD_PORT: ${DASHBOARD_PORT:-8050}
    command:
      - sh
      - -c
      - exec rig up --node dashboard --set dashboard.host=127.0.0.1 --set "dashboard.port=$$DASHBOARD_PORT"
  rig:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
