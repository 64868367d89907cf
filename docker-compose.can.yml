# The CAN variant: the nodes talk CAN through the python-can-remote hub that the rig serves
# (the same as TRANSPORT=can):
#   docker compose -f docker-compose.yml -f docker-compose.can.yml up rig --exit-code-from rig
services:
  rig:
    environment:
      TRANSPORT: can
      CAN_INTERFACE: remote
