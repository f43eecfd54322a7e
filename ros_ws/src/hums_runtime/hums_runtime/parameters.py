"""Node parameters: declared with a default and a description, validated once (ParameterError
names the parameter, its value and the rule), read from and written to commented params YAML."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any


class ParameterError(ValueError):
    """A node parameter is missing, of the wrong type or out of its range."""


@dataclasses.dataclass(frozen=True)
class Param:
    name: str
    default: Any
    description: str
    check: Callable[[Any], bool] | None = None
    rule: str = ""  # human-readable form of check, used in the error
    choices: tuple = ()


def declare_params(node, spec: Sequence[Param]) -> dict:
    """Declare every parameter of ``spec`` with its default and description, read the values
    (from --params-file / -p overrides), validate them once, return name -> value.

    Raises ParameterError naming the parameter, its value and the rule.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for p in spec:
        desc = p.description + (f" ({p.rule})" if p.rule else "")
        if p.choices:
            desc += f" one of {list(p.choices)}"
        # dynamic typing: an integer given for a float parameter (hub_sigma:=1000) is converted
        # by validate_params below instead of being refused by rclpy with a type exception
        node.declare_parameter(p.name, p.default,
                               ParameterDescriptor(description=desc, dynamic_typing=True))
        values[p.name] = node.get_parameter(p.name).value
    return validate_params(spec, values)


def validate_params(spec: Sequence[Param], values: dict) -> dict:
    known = {p.name for p in spec}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ParameterError(f"unknown parameter(s) {unknown}; known: {sorted(known)}")
    out = {}
    for p in spec:
        v = values.get(p.name, p.default)
        if isinstance(p.default, bool) and not isinstance(v, bool):
            raise ParameterError(f"parameter {p.name!r} must be a bool, got {v!r}")
        if isinstance(p.default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(p.default, int) and not isinstance(p.default, bool) and (
                isinstance(v, bool) or not isinstance(v, int)):
            raise ParameterError(f"parameter {p.name!r} must be an integer, got {v!r}")
        if isinstance(p.default, float) and not isinstance(v, float):
            raise ParameterError(f"parameter {p.name!r} must be a number, got {v!r}")
        if isinstance(p.default, str) and not isinstance(v, str):
            raise ParameterError(f"parameter {p.name!r} must be a string, got {v!r}")
        if isinstance(p.default, (list, tuple)):
            v = list(v)
        if p.choices and (v not in p.choices if not isinstance(v, list)
                          else any(x not in p.choices for x in v)):
            raise ParameterError(f"parameter {p.name!r} = {v!r} not in {list(p.choices)}")
        if p.check is not None and not p.check(v):
            raise ParameterError(f"parameter {p.name!r} = {v!r} out of range: {p.rule or 'invalid'}")
        out[p.name] = v
    return out


def load_params_yaml(path, node_name: str) -> dict:
    """ros__parameters of ``node_name`` (or '/**') from a ROS 2 params YAML file."""
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    out = {}
    for key in ("/**", node_name, "/" + node_name):
        sect = data.get(key)
        if isinstance(sect, dict):
            out.update(sect.get("ros__parameters", {}) or {})
    return out


def params_yaml(node_name: str, spec: Sequence[Param], header: str = "") -> str:
    """A commented params file of the spec's defaults (the shipped config files are checked
    against it by the tests)."""
    lines = [f"# {line}".rstrip() for line in header.strip().splitlines()] if header else []
    lines += [f"{node_name}:", "  ros__parameters:"]
    for p in spec:
        rule = f" [{p.rule}]" if p.rule else ""
        if p.choices:
            rule += f" one of {list(p.choices)}"
        lines.append(f"    # {p.description}{rule}")
        lines.append(f"    {p.name}: {json.dumps(p.default)}")
    return "\n".join(lines) + "\n"
