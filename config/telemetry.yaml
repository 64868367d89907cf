# The MAVLink 2 telemetry bridge (rig telemetry, rig up --telemetry, python -m bus.telemetry).
# Every key is documented in config/telemetry_schema.py (TelemetrySettings).
telemetry:
  gcs: udpout:127.0.0.1:14550     # QGroundControl / MAVProxy default port
  system_id: 1
  component_id: 1
  rates:                          # messages per second (0 = off)
    heartbeat: 1
    sys_status: 1
    system_time: 1
    attitude: 10
    vfr_hud: 4
    global_position_int: 5
    hil_state_quaternion: 10
    named_value_float: 2          # each name
  home:                           # start point; the aircraft flies a fixed track from it
    lat_deg: 40.1164
    lon_deg: -88.2434
    alt_m: 222.0
    track_deg: 90.0
  signing:                        # key from a file or the environment, never the repository
    key_file: null
    key_env: HILRIG_MAVLINK_KEY
    link_id: 1
  envelope:                       # set points a ground station may command (model units)
    airspeed_ft_s: [150.0, 230.0]
    pitch_rad: [-0.1, 0.1]
  bus_rate_hz: 10                 # truth / fc_state / status frames for the bridge
  tick_hz: 50
  setpoint_repeats: 3
  receive_buffer_bytes: 4194304   # asked for the ground-station socket (capped at rmem_max)
