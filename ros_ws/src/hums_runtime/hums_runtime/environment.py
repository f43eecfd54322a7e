"""The process environment of every HUMS process that starts rclpy: loopback-only DDS discovery and
transport (the Fast DDS profile of this package), the ament prefix, the domain id, one BLAS
thread; and the clean-up of the shared-memory files a killed DDS process leaves behind."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .parameters import ParameterError


def package_root(pkg: str = "hums_mmae") -> Path:
    """Source directory of an ament_python package of this workspace (ros_ws/src/<pkg>)."""
    here = Path(__file__).resolve().parent.parent.parent  # ros_ws/src
    return here / pkg


def workspace_root() -> Path:
    return Path(__file__).resolve().parents[4]


def fastdds_profile_path() -> Path:
    return package_root("hums_runtime") / "config" / "fastdds_localhost.xml"


def localhost_env(domain_id: int | None = None, base: dict | None = None,
                  profile: bool = True) -> dict:
    """Environment for a child process that starts rclpy: loopback-only discovery (and the
    loopback-only Fast DDS transport profile), the venv as ament prefix, the domain id."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if profile and env.get("HUMS_FASTDDS_PROFILE", "1") != "0" and fastdds_profile_path().exists():
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(fastdds_profile_path()))
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.setdefault("PYTHONUNBUFFERED", "1")
    # the nodes' matrices are small: BLAS threads only fight over the 2 cores (measured: the
    # MMAE node took ~190 % CPU with threaded OpenBLAS for what one thread does faster)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return env


def ensure_ros_env() -> None:
    """Call before ``rclpy.init`` in this process: forces loopback-only discovery."""
    os.environ.update({k: v for k, v in localhost_env().items()
                       if k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "AMENT_PREFIX_PATH",
                                "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE")})
    os.environ.pop("ROS_STATIC_PEERS", None)
    dom = os.environ.get("ROS_DOMAIN_ID", "0")
    if not dom.isdigit() or not 0 <= int(dom) <= 232:
        raise ParameterError(f"ROS_DOMAIN_ID must be an integer 0..232, got {dom!r}")


def clean_stale_shm(shm_dir: str = "/dev/shm") -> dict:
    """Remove the Fast DDS shared-memory files of processes that are gone (what Fast DDS's own
    ``fastdds shm clean`` does; that tool is not in the PyPI wheels).

    A node killed with SIGKILL (or a crash) leaves its SHM segments (``fastrtps_<16 hex>``, about
    0.5 MiB each, never reused: the names are random) and port files behind in /dev/shm, which is
    RAM. Each segment and port has a lock file (``_el`` / ``_sl``) that its live owner holds with
    flock, so a lock we can take belongs to nobody: those files go, locked ones stay. Returns the
    counts {"segments": removed, "ports": removed, "in_use": kept}.
    """
    import fcntl
    import re

    seg = re.compile(r"^fastrtps_[0-9a-f]{16}_el$")
    port = re.compile(r"^fastrtps_port\d{1,5}_(el|sl)$")
    out = {"segments": 0, "ports": 0, "in_use": 0}
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return out

    def unowned(path) -> bool:
        try:
            with open(path, "ab") as f:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)  # released when closed
            return True
        except OSError:
            return False

    def remove(*paths):
        for q in paths:
            try:
                os.remove(q)
            except OSError:
                pass

    for name in names:
        lock = os.path.join(shm_dir, name)
        if seg.match(name) or port.match(name):
            if not unowned(lock):
                out["in_use"] += 1
                continue
            base = lock[:-3]
            if seg.match(name):
                remove(base, lock)
                out["segments"] += 1
            else:
                remove(base, lock, os.path.join(shm_dir, f"sem.{name[:-3]}_mutex"))
                out["ports"] += 1
    return out


def params_file_path(pkg: str, name: str) -> Path:
    """Installed (share) params file, or the source one."""
    try:
        from ament_index_python.packages import get_package_share_directory

        p = Path(get_package_share_directory(pkg)) / "config" / name
        if p.exists():
            return p
    except Exception:  # noqa: BLE001 - not installed: use the source tree
        pass
    return package_root(pkg) / "config" / name
