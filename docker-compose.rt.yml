# Real-time CPU time for the nodes on cgroup v1 hosts with real-time group scheduling
# (/sys/fs/cgroup/cpu/cpu.rt_runtime_us exists): there a container gets none by default and
# SCHED_FIFO is refused ("lacks real-time CPU time in its cgroup").  The engine needs a budget
# for its containers: dockerd --cpu-rt-runtime=950000 (or "cpu-rt-runtime" in daemon.json).
#   docker compose -f docker-compose.yml -f docker-compose.rt.yml up rig --exit-code-from rig
# [us per 1 s period and CPU; the two nodes together must stay within the engine's budget]
services:
  plant:
    cpu_rt_runtime: 450000
  flight-computer:
    cpu_rt_runtime: 450000
