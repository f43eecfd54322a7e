"""Every third-party import of a package is declared in its package.xml (issue 29.6): a rosdep
key (``<depend>`` / ``<exec_depend>``) where one exists, else the pip name on a ``pip:`` line of
a comment, pinned in requirements.txt or requirements-build.txt. And nothing is declared that the
package does not import. Fast (ast only, no build): the imports of every module, the launch
script and the bin wrappers of each ament_python package."""

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "ros_ws" / "src"
PACKAGES = ("hums_runtime", "hums_sensors", "hums_truth", "hums_mmae")
ROS_PACKAGES = {p.parent.name for p in SRC.glob("*/package.xml")}

# import name -> rosdep key of a Python package that has one (rosdistro's rosdep/python.yaml)
ROSDEP_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib"}
# import name -> pip distribution of a pip-only package (no rosdep key)
PIP_NAMES = {"numba": "numba", "rosbags": "rosbags", "zstandard": "zstandard",
             "distributed": "distributed", "dask": "dask", "filterpy": "filterpy",
             "foxglove": "foxglove-sdk", "psycopg": "psycopg", "mcap": "mcap",
             "mcap_ros2": "mcap-ros2-support"}
# ROS packages the installed wheels provide (import name = package name = rosdep key)
ROS_PYTHON = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
              "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs", "tf2_msgs",
              "ament_index_python", "launch", "launch_ros"}
# declared although no import statement names them, and why
DECLARED_WITHOUT_IMPORT = {
    # system_topics.msg_class imports each topic's message package by name (importlib)
    "hums_runtime": {"hums_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs"},
}


def _files(pkg: str) -> list[Path]:
    root = SRC / pkg
    files = list((root / pkg).rglob("*.py"))
    for extra in ("launch", "bin"):
        d = root / extra
        if d.is_dir():
            files += [f for f in d.rglob("*") if f.is_file() and _is_python(f)]
    return files


def _is_python(path: Path) -> bool:
    if path.suffix == ".py":
        return True
    first = path.read_text(errors="replace").split("\n", 1)[0]
    return first.startswith("#!") and "python" in first


def imports(pkg: str) -> dict[str, set]:
    """Top-level module names of every absolute import (module-level or in a function, guarded
    or not) of the package -> the files that make it; the standard library left out."""
    out: dict[str, set] = {}
    for f in _files(pkg):
        tree = ast.parse(f.read_text(), str(f))
        for n in ast.walk(tree):
            names = []
            if isinstance(n, ast.Import):
                names = [a.name for a in n.names]
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                names = [n.module]
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != pkg:
                    out.setdefault(top, set()).add(str(f.relative_to(SRC)))
    return out


def declared(pkg: str) -> tuple[set, set]:
    """(rosdep keys of the run-time dependencies, pip names of the "pip:" comment lines)."""
    xml = (SRC / pkg / "package.xml").read_text()
    root = ET.fromstring(xml)
    keys = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}
    comments = "\n".join(re.findall(r"<!--(.*?)-->", xml, flags=re.S))
    pip = set(re.findall(r"^\s*pip:\s*([A-Za-z0-9_.\-]+)", comments, flags=re.M))
    return keys, pip


def key_of(module: str) -> tuple[str, str]:
    """("rosdep", key) or ("pip", name) for an imported top-level module."""
    if module in ROS_PACKAGES or module in ROS_PYTHON:
        return "rosdep", module
    if module in ROSDEP_KEYS:
        return "rosdep", ROSDEP_KEYS[module]
    if module in PIP_NAMES:
        return "pip", PIP_NAMES[module]
    raise AssertionError(f"import {module!r}: not in this test's table of keys; add its rosdep "
                         "key (or pip name) here and to the package.xml")


def pinned() -> set:
    names = set()
    for req in ("requirements.txt", "requirements-build.txt"):
        for line in (REPO / req).read_text().splitlines():
            m = re.match(r"^([A-Za-z0-9_.\-]+)(\[[^\]]*\])?==", line.strip())
            if m:
                names.add(m.group(1).lower())
    return names


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_import_is_declared(pkg):
    keys, pip = declared(pkg)
    missing = []
    for module, where in sorted(imports(pkg).items()):
        kind, name = key_of(module)
        if name not in (keys if kind == "rosdep" else pip):
            missing.append(f"{module} ({kind} {name}; {sorted(where)[0]})")
    assert not missing, f"{pkg}/package.xml lacks: {missing}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_nothing_declared_that_is_not_imported(pkg):
    keys, pip = declared(pkg)
    used = {key_of(m) for m in imports(pkg)}
    extra_keys = keys - {n for k, n in used if k == "rosdep"} - DECLARED_WITHOUT_IMPORT.get(pkg, set())
    extra_pip = pip - {n for k, n in used if k == "pip"}
    assert not extra_keys and not extra_pip, (pkg, sorted(extra_keys), sorted(extra_pip))


def test_pip_names_are_pinned():
    have = pinned()
    for pkg in PACKAGES:
        _, pip = declared(pkg)
        assert {n.lower() for n in pip} <= have, (pkg, sorted({n.lower() for n in pip} - have))


def test_the_scan_sees_the_known_imports():
    """The ast scan finds what the issue named (so a scan that finds nothing cannot pass)."""
    assert {"numba", "rosbags", "zstandard", "distributed", "filterpy", "foxglove",
            "yaml"} <= set(imports("hums_mmae"))
    assert "numba" in imports("hums_truth")
    assert key_of("foxglove") == ("pip", "foxglove-sdk")
