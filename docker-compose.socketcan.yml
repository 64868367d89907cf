# CAN over the host's SocketCAN interface (vcan0 or a real adapter), with host networking
# (a container sees the host's CAN interfaces only in the host's network namespace):
#   docker compose -f docker-compose.yml -f docker-compose.host.yml \
#       -f docker-compose.socketcan.yml up rig --exit-code-from rig
# CAN_CHANNEL=can0 picks another interface.
services:
  rig:
    environment:
      TRANSPORT: can
      CAN_INTERFACE: socketcan
