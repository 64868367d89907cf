"""Run a command next to a real ``vcan0``: a throwaway Linux guest under qemu (software emulation).

For hosts whose kernel lacks SocketCAN (containers, some VMs, this CI machine).  The guest boots
Debian's own kernel (downloaded with ``apt-get download``, unpacked with ``dpkg -x``, never
installed) from a busybox initramfs that loads the virtio, 9p, overlay and CAN modules and
brings up ``vcan0``.  It sees the host's root file system read-only over 9p (a tmpfs overlay on
top takes the writes, which vanish with the guest), so the host's Python and ``.venv`` run
unchanged; one directory (``--rw``) is shared read-write at its own path for results.  The
command runs in the host's current directory, its exit code and output come back through a
third share, and qemu is killed after ``--timeout`` seconds.  The recipe (kernel, modules and
their order, the 9p shares, qemu's options) is this module's constants and init script.

Usage::

    python -m scripts.vcan_guest [--rw DIR] [--timeout S] [--json] -- CMD [ARG...]

Exit code: the command's, 124 on timeout, 125 when the guest cannot be provisioned or started
(the reason is printed).  Standard library only, so any ``python3`` on the host runs it.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

HOST_TOOLS = {
    "qemu-system-x86_64": "qemu-system-x86",
    "busybox": "busybox-static",
    "cpio": "cpio",
    "xz": "xz-utils",
    "dpkg": "dpkg",
    "apt-get": "apt",
}
"""Host program -> Debian package providing it."""
MODULES = (
    "virtio_ring", "virtio", "virtio_pci_legacy_dev", "virtio_pci_modern_dev", "virtio_pci",
    "netfs", "fscache", "9pnet", "9pnet_virtio", "9p", "overlay",
    "can", "can-raw", "can-bcm", "can-dev", "vcan", "can-gw", "can-isotp", "can-j1939", "vxcan",
)  # fmt: skip
"""Guest kernel modules, in load order."""
KERNEL_META = "linux-image-amd64"
"""The Debian package whose dependency names the current kernel package."""
XZ_MAGIC = b"\xfd7zXZ\x00"
DEFAULT_CACHE = Path(os.environ.get("HILRIG_VCAN_CACHE", Path.home() / ".cache" / "hilrig-vcan"))
GUEST_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
NUMBA_DISABLE_JIT = "1"
"""The guest runs numba's kernels as the Python they are written in: compiling them under
software emulation takes minutes per checkout (the cache is keyed by path and mtime), running
them uncompiled costs the guest's lockstep soak seconds (pass ``env`` to override)."""
EXIT_TIMEOUT = 124
EXIT_UNAVAILABLE = 125

INIT_SCRIPT = r"""#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc && mount -t sysfs sys /sys && mount -t devtmpfs dev /dev
for m in $(cat /modules.order); do
  insmod /lib/modules/$m.ko 2>/dev/null || echo "vcan-guest: insmod $m failed"
done
ip link set lo up
ip link add dev vcan0 type vcan && ip link set up vcan0 || echo "vcan-guest: no vcan0"
mkdir -p /host /ovl /newroot
opts=trans=virtio,version=9p2000.L,msize=512000
mount -t 9p -o $opts,ro,cache=loose hostroot /host
mount -t tmpfs -o size=1536m tmpfs /ovl && mkdir -p /ovl/upper /ovl/work
mount -t overlay overlay -o lowerdir=/host,upperdir=/ovl/upper,workdir=/ovl/work /newroot
for d in proc sys dev; do mkdir -p /newroot/$d; mount -o bind /$d /newroot/$d; done
mkdir -p /newroot/dev/shm /newroot/dev/pts /newroot/tmp /newroot/run/vcan-guest
mount -t tmpfs tmpfs /newroot/dev/shm
mount -t devpts devpts /newroot/dev/pts
mount -t tmpfs tmpfs /newroot/tmp
mount -t 9p -o $opts,cache=none ctl /newroot/run/vcan-guest
i=0
while read -r rw; do
  mkdir -p "/newroot$rw" && mount -t 9p -o $opts,cache=none rw$i "/newroot$rw"; i=$((i+1))
done < /newroot/run/vcan-guest/rw_paths
cut -d' ' -f1 /proc/uptime > /newroot/run/vcan-guest/boot_s
chroot /newroot /bin/sh /run/vcan-guest/run.sh > /newroot/run/vcan-guest/output 2>&1
echo $? > /newroot/run/vcan-guest/rc.tmp
cut -d' ' -f1 /proc/uptime > /newroot/run/vcan-guest/end_s
mv /newroot/run/vcan-guest/rc.tmp /newroot/run/vcan-guest/rc
sync
poweroff -f
"""


class GuestUnavailable(RuntimeError):
    """The guest cannot be provisioned or started here (the message says why)."""


@dataclass(frozen=True)
class GuestImage:
    """A bootable guest: uncompressed kernel and initramfs, both in the cache."""

    kernel: Path
    initramfs: Path
    version: str


@dataclass(frozen=True)
class GuestResult:
    """What a guest run gave back.

    Attributes
    ----------
    returncode : int
        The command's exit code (124: timeout).
    output : str
        Its combined stdout and stderr.
    boot_s : float or None
        Guest uptime when the command started (boot time).
    command_s : float or None
        Guest time the command took.
    wall_s : float
        Host time from qemu's start to its exit.
    timed_out : bool
    serial : str
        The tail of the guest console (kernel and init messages).
    """

    returncode: int
    output: str
    boot_s: float | None
    command_s: float | None
    wall_s: float
    timed_out: bool
    serial: str


def _log(message: str) -> None:
    print(f"vcan-guest: {message}", file=sys.stderr, flush=True)


def _run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, check=False, capture_output=True, text=True, **kwargs)


def ensure_host_tools(install: bool = True) -> None:
    """Install (with apt-get, as root) the host programs the guest needs, if missing.

    Raises
    ------
    GuestUnavailable
        A program is missing and cannot be installed here.
    """
    missing = sorted({pkg for prog, pkg in HOST_TOOLS.items() if shutil.which(prog) is None})
    if not missing:
        return
    if not install or shutil.which("apt-get") is None or os.geteuid() != 0:
        raise GuestUnavailable(
            f"missing host packages {missing} (install them: apt-get install {' '.join(missing)})"
        )
    _log(f"installing {' '.join(missing)} with apt-get")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    cmd = ["apt-get", "install", "-y", "-q", "--no-install-recommends",
           "-o", "DPkg::Lock::Timeout=300", *missing]  # fmt: skip
    done = _run(cmd, env=env)
    if done.returncode != 0:
        update = _run(["apt-get", "update", "-q", "-o", "DPkg::Lock::Timeout=300"], env=env)
        done = _run(cmd, env=env) if update.returncode == 0 else update
    if done.returncode != 0:
        raise GuestUnavailable(f"apt-get install {' '.join(missing)} failed: "
                               f"{done.stderr.strip()[-500:]}")
    still = [p for p in HOST_TOOLS if shutil.which(p) is None]
    if still:
        raise GuestUnavailable(f"still missing after apt-get: {still}")


def kernel_package() -> str:
    """The kernel package ``linux-image-amd64`` depends on (``linux-image-6.1.0-N-amd64``)."""
    done = _run(["apt-cache", "depends", KERNEL_META])
    for line in done.stdout.splitlines():
        name = line.split(":", 1)[-1].strip()
        if line.strip().startswith("Depends:") and name.startswith("linux-image-"):
            return name
    raise GuestUnavailable(f"apt-cache depends {KERNEL_META} names no kernel package "
                           f"({done.stderr.strip() or 'no package lists? run apt-get update'})")


def extract_vmlinux(vmlinuz: Path, out: Path) -> None:
    """Write the uncompressed ELF kernel: the xz stream inside ``vmlinuz``, via ``xz -dc``."""
    blob = vmlinuz.read_bytes()
    start = blob.find(XZ_MAGIC)
    if start < 0:
        raise GuestUnavailable(f"{vmlinuz}: no xz payload found")
    done = subprocess.run(["xz", "-dc"], input=blob[start:], capture_output=True, check=False)
    # trailing data after the xz stream makes xz complain; the stream itself is complete
    if not done.stdout.startswith(b"\x7fELF"):
        raise GuestUnavailable(f"{vmlinuz}: xz payload is not an ELF kernel "
                               f"({done.stderr.decode(errors='replace').strip()})")
    out.write_bytes(done.stdout)


def _find_modules(root: Path) -> list[Path]:
    files = {p.name.removesuffix(".ko"): p for p in root.rglob("*.ko")}
    builtin = "\n".join(p.read_text() for p in root.rglob("modules.builtin"))
    found = []
    for name in MODULES:
        if name in files:
            found.append(files[name])
        elif f"/{name}.ko" not in builtin:
            raise GuestUnavailable(f"kernel module {name}.ko is neither shipped nor built in")
    return found


def build_initramfs(kernel_root: Path, out: Path) -> None:
    """A gzip cpio of static busybox, the modules and ``/init`` (:data:`INIT_SCRIPT`)."""
    with tempfile.TemporaryDirectory(prefix="vcan-initramfs-") as tmp:
        tree = Path(tmp)
        for d in ("bin", "proc", "sys", "dev", "lib/modules"):
            (tree / d).mkdir(parents=True)
        shutil.copy2(shutil.which("busybox"), tree / "bin" / "busybox")
        modules = _find_modules(kernel_root)
        for path in modules:
            shutil.copy2(path, tree / "lib" / "modules" / path.name)
        (tree / "modules.order").write_text("\n".join(p.stem for p in modules) + "\n")
        init = tree / "init"
        init.write_text(INIT_SCRIPT)
        init.chmod(0o755)
        names = sorted(str(p.relative_to(tree)) for p in tree.rglob("*"))
        cpio = subprocess.run(["cpio", "-o", "-H", "newc", "--quiet"], cwd=tree,
                              input="\n".join(names).encode(), capture_output=True, check=True)
        gz = subprocess.run(["gzip", "-1"], input=cpio.stdout, capture_output=True, check=True)
        out.write_bytes(gz.stdout)


def provision(cache_dir: Path = DEFAULT_CACHE, install: bool = True) -> GuestImage:
    """Host tools, kernel and initramfs, downloaded and built once into ``cache_dir``.

    Raises
    ------
    GuestUnavailable
    """
    ensure_host_tools(install)
    cache_dir.mkdir(parents=True, exist_ok=True)
    cached = sorted(cache_dir.glob("linux-image-*/vmlinux"))
    if cached:
        kdir = cached[-1].parent
    else:
        package = kernel_package()
        kdir = cache_dir / package
        with tempfile.TemporaryDirectory(dir=cache_dir) as tmp:
            _log(f"downloading {package} (about 70 MB, unpacked here, never installed)")
            done = _run(["apt-get", "download", package], cwd=tmp)
            debs = list(Path(tmp).glob("*.deb"))
            if not debs:
                raise GuestUnavailable(f"apt-get download {package} failed: "
                                       f"{done.stderr.strip()[-500:]}")
            root = Path(tmp) / "root"
            subprocess.run(["dpkg", "-x", str(debs[0]), str(root)], check=True)
            staging = Path(tmp) / "kernel"
            staging.mkdir()
            vmlinuz = next((root / "boot").glob("vmlinuz-*"))
            (staging / "modules").mkdir()
            for path in [*_find_modules(root / "lib" / "modules"),
                         *(root / "lib" / "modules").rglob("modules.builtin")]:
                shutil.copy2(path, staging / "modules" / path.name)
            extract_vmlinux(vmlinuz, staging / "vmlinux")
            staging.rename(kdir)
    initramfs = kdir / f"initramfs-{_init_digest()}.cpio.gz"
    if not initramfs.exists():
        build_initramfs(kdir / "modules", initramfs.with_suffix(".tmp"))
        initramfs.with_suffix(".tmp").rename(initramfs)
    return GuestImage(kdir / "vmlinux", initramfs, kdir.name)


def _init_digest() -> str:
    import hashlib

    text = INIT_SCRIPT + "\n".join(MODULES) + (shutil.which("busybox") or "")
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def qemu_command(image: GuestImage, ctl: Path, rw: list[Path], serial: Path,
                 cpus: int = 2, memory: str = "2G") -> list[str]:
    """The qemu command line (TCG, no devices but the 9p shares; the console to ``serial``)."""
    share = "local,security_model=none,multidevs=remap"
    cmd = [
        "qemu-system-x86_64", "-accel", "tcg,thread=multi,tb-size=256", "-cpu", "max",
        "-m", memory, "-smp", str(cpus), "-nodefaults", "-no-user-config", "-display", "none",
        "-vga", "none", "-no-reboot", "-serial", f"file:{serial}", "-monitor", "none",
        "-kernel", str(image.kernel), "-initrd", str(image.initramfs),
        "-append", "console=ttyS0 quiet loglevel=4 panic=-1",
        "-virtfs", f"{share},path=/,mount_tag=hostroot,readonly=on",
        "-virtfs", f"{share},path={ctl},mount_tag=ctl",
    ]  # fmt: skip
    for index, path in enumerate(rw):
        cmd += ["-virtfs", f"{share},path={path},mount_tag=rw{index}"]
    return cmd


def _run_script(command: list[str], cwd: Path, env: dict[str, str]) -> str:
    exports = "".join(f"export {k}={shlex.quote(v)}\n" for k, v in env.items())
    return (f"{exports}cd {shlex.quote(str(cwd))} || exit 126\n"
            f"exec {shlex.join(command)}\n")


def run_in_guest(
    command: list[str],
    *,
    cwd: Path | None = None,
    rw: list[Path] | Path | None = None,
    timeout: float = 600.0,
    env: dict[str, str] | None = None,
    cpus: int = 2,
    memory: str = "2G",
    image: GuestImage | None = None,
    cache_dir: Path = DEFAULT_CACHE,
    stream=None,
) -> GuestResult:
    """Boot the guest, run ``command`` in ``cwd`` (default: the current directory) with
    ``vcan0`` up, and return its exit code and output.

    Parameters
    ----------
    command : list of str
    cwd : path, optional
        Working directory inside the guest (same path as on the host; read-only plus overlay
        unless inside ``rw``; under ``/tmp``, which is the guest's own tmpfs, it is shared
        read-write).
    rw : path or list of paths, optional
        Host directories shared read-write at their own paths (results go there).  The
        cache's ``guest`` folder is always shared too, as ``NUMBA_CACHE_DIR`` (used only when
        ``env`` turns numba's compiler back on: :data:`NUMBA_DISABLE_JIT`).
    timeout : float
        Seconds before qemu is killed (the result then has ``timed_out`` and code 124).
    env : dict, optional
        Extra environment of the command (on top of PATH, HOME, LANG).
    cpus, memory : int, str
        Guest vCPUs and RAM.
    image : GuestImage, optional
        From :func:`provision` (called if not given).
    cache_dir : path
    stream : file, optional
        Where to copy the command's output while it runs (e.g. ``sys.stderr``).

    Raises
    ------
    GuestUnavailable
        Provisioning failed or qemu did not start.
    """
    image = image or provision(cache_dir)
    cwd = Path(cwd or os.getcwd()).resolve()
    numba = Path(cache_dir).resolve() / "guest" / "numba"
    shares = [Path(p).resolve() for p in ([] if rw is None else [rw] if isinstance(rw, str | Path)
                                          else rw)]
    shares.append(numba)
    if cwd.is_relative_to("/tmp") and not any(cwd.is_relative_to(p) for p in shares):
        shares.append(cwd)  # the guest's /tmp is its own tmpfs: share a checkout there
    for path in shares:
        path.mkdir(parents=True, exist_ok=True)
    full_env = {"PATH": GUEST_PATH, "HOME": "/root", "LANG": "C.UTF-8", "TERM": "dumb",
                "VCAN_GUEST": "1", "NUMBA_CACHE_DIR": str(numba),
                "NUMBA_DISABLE_JIT": NUMBA_DISABLE_JIT, **(env or {})}
    with tempfile.TemporaryDirectory(prefix="vcan-guest-") as tmp:
        ctl = Path(tmp)
        (ctl / "rw_paths").write_text("".join(f"{p}\n" for p in shares))
        (ctl / "run.sh").write_text(_run_script(command, cwd, full_env))
        serial = ctl / "serial.log"
        qemu = qemu_command(image, ctl, shares, serial, cpus, memory)
        start = time.monotonic()
        try:
            proc = subprocess.Popen(qemu, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT)
        except OSError as exc:
            raise GuestUnavailable(f"qemu cannot start: {exc}") from exc
        timed_out = _wait(proc, start + timeout, ctl / "output", stream)
        qemu_out, _ = proc.communicate()
        wall = time.monotonic() - start
        console = serial.read_text(errors="replace") if serial.exists() else ""
        rc_file = ctl / "rc"
        output = (ctl / "output").read_text(errors="replace") if (ctl / "output").exists() else ""
        if not rc_file.exists() and not timed_out:
            if not (ctl / "boot_s").exists():
                raise GuestUnavailable(
                    f"qemu exited with code {proc.returncode} before the guest booted: "
                    f"{qemu_out.decode(errors='replace').strip()[-500:]}\n{console[-1500:]}"
                )
            return GuestResult(EXIT_UNAVAILABLE, output + "\nvcan-guest: the guest died before "
                               "reporting an exit code", _float(ctl / "boot_s"), None, wall,
                               False, console[-3000:])
        boot = _float(ctl / "boot_s")
        end = _float(ctl / "end_s")
        code = EXIT_TIMEOUT if timed_out else int(rc_file.read_text().strip())
        return GuestResult(code, output, boot, None if end is None or boot is None else end - boot,
                           wall, timed_out, console[-3000:])


def _wait(proc: subprocess.Popen, deadline: float, output: Path, stream) -> bool:
    """Wait for qemu (killing it at ``deadline``), copying new output to ``stream``;
    whether it timed out."""
    offset = 0
    while True:
        try:
            proc.wait(timeout=1.0)
            done = True
        except subprocess.TimeoutExpired:
            done = False
        if stream is not None and output.exists():
            with output.open("rb") as handle:
                handle.seek(offset)
                chunk = handle.read()
            offset += len(chunk)
            stream.write(chunk.decode(errors="replace"))
            stream.flush()
        if done:
            return False
        if time.monotonic() >= deadline:
            proc.kill()
            return True


def _float(path: Path) -> float | None:
    try:
        return float(path.read_text().strip())
    except (OSError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    """``python -m scripts.vcan_guest [options] -- CMD...``; returns the command's exit code."""
    parser = argparse.ArgumentParser(prog="python -m scripts.vcan_guest", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rw", metavar="DIR", type=Path, action="append", default=[],
                        help="host directory shared read-write at its own path (results; "
                             "repeatable)")
    parser.add_argument("--cwd", metavar="DIR", type=Path, default=None,
                        help="working directory of the command (default: the current one)")
    parser.add_argument("--timeout", type=float, default=600.0,
                        help="seconds before the guest is killed (default 600)")
    parser.add_argument("--env", metavar="KEY=VALUE", action="append", default=[],
                        help="environment variable for the command (repeatable)")
    parser.add_argument("--cpus", type=int, default=2, help="guest vCPUs (default 2)")
    parser.add_argument("--memory", default="2G", help="guest RAM (default 2G)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE,
                        help=f"kernel and initramfs cache (default {DEFAULT_CACHE})")
    parser.add_argument("--no-install", action="store_true",
                        help="never apt-get install missing host packages")
    parser.add_argument("--json", action="store_true",
                        help="print the result as JSON on stdout instead of the output")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- CMD [ARG...]")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command after --, e.g. -- ip link show vcan0")
    env = dict(item.split("=", 1) for item in args.env if "=" in item)
    try:
        image = provision(args.cache, install=not args.no_install)
        result = run_in_guest(command, cwd=args.cwd, rw=args.rw, timeout=args.timeout, env=env,
                              cpus=args.cpus, memory=args.memory, image=image,
                              cache_dir=args.cache, stream=None if args.json else sys.stdout)
    except GuestUnavailable as exc:
        if args.json:
            print(json.dumps({"available": False, "reason": str(exc)}))
        else:
            _log(f"unavailable: {exc}")
        return EXIT_UNAVAILABLE
    if args.json:
        print(json.dumps({"available": True, **asdict(result)}, indent=2))
    else:
        _log(f"exit {result.returncode}; boot {result.boot_s} s, command {result.command_s} s, "
             f"wall {result.wall_s:.1f} s" + ("; TIMED OUT" if result.timed_out else ""))
    return result.returncode


if __name__ == "__main__":
    sys.exit(main())
