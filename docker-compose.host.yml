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
  rig:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
