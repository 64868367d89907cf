# The live dashboard (rig up --dashboard, rig dashboard, python -m bus.dashboard).
# Every key is documented in config/dashboard_schema.py (DashboardSettings).
dashboard:
  host: 127.0.0.1         # this host only (the compose service serves 0.0.0.0 behind 127.0.0.1)
  port: 8050
  sample_hz: 25           # chart rows per second (newest bus values at each tick)
  update_hz: 12           # pushes per second to each open page (a busy browser skips some)
  keep_s: 900             # seconds kept for the "whole run" window
