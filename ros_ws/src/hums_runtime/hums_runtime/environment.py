"""The process environment of every HUMS process that starts rclpy: loopback-only DDS discovery and
transport (the Fast DDS profile of this package), the ament prefix, the domain id, one BLAS
thread; and the clean-up of the shared-memory files a killed DDS process leaves behind."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .parameters import ParameterError


def ament_prefixes(env: dict | None = None) -> list[Path]:
    """The ament prefixes searched for installed share files: $AMENT_PREFIX_PATH of env (default
    this process's; a sourced colcon overlay lists its packages' install directories, then the
    venv), else this interpreter's prefix (the project venv, where scripts/setup.sh puts the
    share files)."""
    env = os.environ if env is None else env
    listed = [Path(p) for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return listed or [Path(sys.prefix)]


def source_package_dir(pkg: str) -> Path | None:
    """ros_ws/src/<pkg> when this module runs from the workspace's source tree (the venv's
    editable install, a colcon --symlink-install overlay) and that directory is the package;
    None when it runs from an install tree (plain `colcon build`, a wheel)."""
    candidate = Path(__file__).resolve().parents[2] / pkg
    package_xml = candidate / "package.xml"
    if package_xml.is_file() and f"<name>{pkg}</name>" in package_xml.read_text():
        return candidate
    return None


def package_share(pkg: str, env: dict | None = None) -> Path:
    """The share directory of a package of this workspace: through the ament index (the marker
    share/ament_index/resource_index/packages/<pkg> of the first prefix that has it), with the
    source package directory as the fallback (its config/, launch/ and package.xml have the same
    layout). Read-only files only: outputs go to data_dir(). Raises FileNotFoundError naming
    the prefixes searched when neither exists. env: whose AMENT_PREFIX_PATH (default: this
    process's)."""
    prefixes = ament_prefixes(env)
    for prefix in prefixes:
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file():
            return prefix / "share" / pkg
    source = source_package_dir(pkg)
    if source is not None:
        return source
    raise FileNotFoundError(f"package {pkg!r} is neither in the ament index of "
                            f"{[str(p) for p in prefixes]} nor in a source tree (source the "
                            "overlay's install/setup.bash, or run scripts/setup.sh)")


def data_dir() -> Path:
    """Where flights, recordings and the ground-station store go when no path is given:
    $HUMS_DATA_DIR, else bags/ under the current directory (the repository root for
    `make demo`). Never a path derived from where the code is installed."""
    return Path(os.environ.get("HUMS_DATA_DIR") or "bags").absolute()


def fastdds_profile_path(env: dict | None = None) -> Path:
    """The loopback-only Fast DDS profile (hums_runtime/config/fastdds_localhost.xml)."""
    return package_share("hums_runtime", env) / "config" / "fastdds_localhost.xml"


_warned_no_profile = False


def _profile_or_warn(env: dict) -> Path | None:
    """The profile's path, or None with a one-line warning (once a process): a missing profile
    loses the loopback-only transport and the 50 ms heartbeat, which must not pass silently."""
    global _warned_no_profile
    try:
        path = fastdds_profile_path(env)
    except FileNotFoundError as e:
        path, why = None, str(e)
    else:
        why = f"{path} does not exist"
    if path is not None and path.is_file():
        return path
    if not _warned_no_profile:
        _warned_no_profile = True
        print(f"hums: warning: loopback Fast DDS profile not found ({why}); DDS runs on the "
              "built-in transports (set HUMS_FASTDDS_PROFILE=0 to silence)", file=sys.stderr)
    return None


def localhost_env(domain_id: int | None = None, base: dict | None = None,
                  profile: bool = True) -> dict:
    """Environment for a child process that starts rclpy: loopback-only discovery (and the
    loopback-only Fast DDS transport profile), the venv as ament prefix, the domain id."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if profile and env.get("HUMS_FASTDDS_PROFILE", "1") != "0" \
            and "FASTRTPS_DEFAULT_PROFILES_FILE" not in env:
        path = _profile_or_warn(env)  # through the child's own ament prefixes
        if path is not None:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.setdefault("PYTHONUNBUFFERED", "1")
    single_thread_blas(env)
    return env


BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def single_thread_blas(env: dict) -> dict:
    """One BLAS thread unless ``env`` says otherwise: the nodes' matrices are small, and BLAS
    threads only fight over the 2 cores (measured: the MMAE node took ~190 % CPU with threaded
    OpenBLAS for what one thread does faster). Takes effect in a process only before numpy is
    imported there (`hums bench --node` times the node's layers in process: cli.main)."""
    for var in BLAS_THREAD_VARS:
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


def resolve_package_uri(text: str) -> str:
    """``package://<pkg>/<path>`` (the ROS resource URL) -> the file in that package's share
    directory (package_share: the ament index, then the source package); any other text is
    returned as it is. A URI whose file is not there raises FileNotFoundError naming it."""
    if not text.startswith("package://"):
        return text
    pkg, _, rel = text[len("package://"):].partition("/")
    if not pkg or not rel:
        raise FileNotFoundError(f"{text!r}: a package URI is package://<package>/<path>")
    path = package_share(pkg) / rel
    if not path.is_file():
        raise FileNotFoundError(f"{text!r}: no file {path}")
    return str(path)


def params_file_path(pkg: str, name: str) -> Path:
    """A package's params file: <share>/config/<name> (package_share: ament index, then source)."""
    return package_share(pkg) / "config" / name
