# Host networking: every service on the host's network, all traffic on 127.0.0.1.
#   ZENOH_PORT=... CAN_HUB_PORT=... docker compose -f docker-compose.yml \
#       -f docker-compose.host.yml up rig --exit-code-from rig
# The service names resolve to 127.0.0.1 (extra_hosts), so the endpoints stay the same;
# pick free ports when other rigs run on the host.
services:
  plant:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
  flight-computer:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
  rig:
    network_mode: host
    extra_hosts: ["plant:127.0.0.1", "rig:127.0.0.1"]
