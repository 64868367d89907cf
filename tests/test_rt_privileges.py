"""What a refused SCHED_FIFO lacked (:mod:`bus.runtime.rt_privileges`), from the kernel's files."""

from __future__ import annotations

from bus.runtime.rt_privileges import CAP_SYS_NICE, cgroup_rt_runtime_us, has_capability

STATUS = "Name:\tpython\nCapPrm:\t000001ffffffffff\nCapEff:\t{mask}\nCapBnd:\t000001ffffffffff\n"


def test_the_effective_set_decides_cap_sys_nice():
    assert has_capability(CAP_SYS_NICE, STATUS.format(mask="0000000000800000")) is True
    # docker's default set: no CAP_SYS_NICE (bit 23)
    assert has_capability(CAP_SYS_NICE, STATUS.format(mask="00000000a80425fb")) is False
    assert has_capability(CAP_SYS_NICE, "Name:\tpython\n") is None


def test_cgroup_rt_runtime_read_at_the_process_cgroup_or_the_mount_root(tmp_path):
    """Host: the path /proc/self/cgroup names; a container: its own cgroup at the root."""
    host = tmp_path / "cpu" / "user.slice"
    host.mkdir(parents=True)
    (host / "cpu.rt_runtime_us").write_text("0\n")
    assert cgroup_rt_runtime_us("4:cpu:/user.slice\n", tmp_path) == 0
    (tmp_path / "cpu" / "cpu.rt_runtime_us").write_text("400000\n")
    assert cgroup_rt_runtime_us("4:cpu:/docker/0123abcd\n", tmp_path) == 400000
    assert cgroup_rt_runtime_us("0::/\n", tmp_path) is None  # cgroup v2: no RT groups
