"""Node parameters: declared with a default and a description, validated once (ParameterError
names the parameter, its value and the rule), read from and written to commented params YAML.

Each is declared with a ROS ParameterDescriptor that tools can read (`ros2 param describe`, a
parameter client's describe_parameters): the description, the rule as additional_constraints,
the numeric range as integer_range / floating_point_range (``ros_range``: the range of the rule
text, so it is written once), and read_only for every parameter the node reads at start-up only.
A runtime set_parameters is then refused by rclpy for those ("Trying to set a read-only
parameter"), and for the few a node can honour while running (``declare_params(dynamic=...)``)
it is validated with the same rules and applied to the node's parameter dict, or refused with
the rule it breaks."""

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


INT64_MAX = 2**63 - 1
_NUM = r"([-+]?\d+(?:\.\d*)?(?:e[-+]?\d+)?)\s*(KiB|MiB)?"
_UNITS = {None: 1, "KiB": 2**10, "MiB": 2**20}


def ros_range(p: Param) -> tuple[float, float] | None:
    """The closed range [lo, hi] of a numeric parameter's rule text, for its descriptor (ROS
    ranges are closed intervals: "0 < sigma < 1" gives [0, 1], the check keeps the bounds
    open; "0 or 0.0005..0.1" gives [0, 0.1]; "> 0" gives [0, inf]); None where the rule is no
    interval ("< 0 or > 0") or the parameter is not a number."""
    import math
    import re

    if isinstance(p.default, bool) or not isinstance(p.default, (int, float)) or not p.rule:
        return None

    def num(m, i):
        return float(m.group(i)) * _UNITS[m.group(i + 1)]

    rule = p.rule.strip()
    top = math.inf
    forms = (
        (rf"^(0 or )?{_NUM}\s*\.\.\s*{_NUM}(?:\s*s)?$",
         lambda m: (0.0 if m.group(1) else num(m, 2), num(m, 4))),
        (rf"^{_NUM}\s*<=?\s*\w+\s*<=?\s*{_NUM}$", lambda m: (num(m, 1), num(m, 3))),
        (rf"^{_NUM}\s*<=?\s*\w+\s*<.*$", lambda m: (num(m, 1), top)),
        (rf"^>=?\s*{_NUM}$", lambda m: (num(m, 1), top)),
        (rf"^{_NUM} or {_NUM}$", lambda m: (min(num(m, 1), num(m, 3)), max(num(m, 1), num(m, 3)))),
        # "< 0 or 0..1e6": a negative value as "not given", else the interval
        (rf"^<\s*{_NUM}\s+or\s+{_NUM}\s*\.\.\s*{_NUM}$", lambda m: (-top, num(m, 5))),
    )
    for pattern, bounds in forms:
        m = re.match(pattern, rule)
        if m:
            return bounds(m)
    return None


def descriptor(p: Param, read_only: bool = True):
    """rcl_interfaces/ParameterDescriptor of a parameter (see the module docstring)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    desc = p.description + (f" ({p.rule})" if p.rule else "")
    if p.choices:
        desc += f" one of {list(p.choices)}"
    constraints = "; ".join(x for x in (p.rule, f"one of {list(p.choices)}" if p.choices
                                        else "") if x)
    if read_only:
        constraints = "; ".join(x for x in (constraints, "read at start-up only: restart the "
                                            "node to change it") if x)
    # dynamic typing: an integer given for a float parameter (hub_sigma:=1000) is converted
    # by validate_params below instead of being refused by rclpy with a type exception
    d = ParameterDescriptor(description=desc, additional_constraints=constraints,
                            dynamic_typing=True, read_only=read_only)
    bounds = ros_range(p)
    if bounds is not None and isinstance(p.default, int):
        lo, hi = (int(b) if abs(b) < INT64_MAX else (INT64_MAX if b > 0 else -INT64_MAX)
                  for b in bounds)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    elif bounds is not None:
        d.floating_point_range = [FloatingPointRange(from_value=bounds[0], to_value=bounds[1],
                                                     step=0.0)]
    return d


def declare_params(node, spec: Sequence[Param], dynamic: Sequence[str] = ()) -> dict:
    """Declare every parameter of ``spec`` with its default and descriptor, read the values
    (from --params-file / -p overrides), validate them once, return name -> value.

    ``dynamic``: the parameters the node reads at every use from the returned dict, so that a
    runtime set_parameters can be honoured: it is validated with the spec's rules and written
    into that dict, or refused with the rule's message. Every other parameter is read-only.
    Raises ParameterError naming the parameter, its value and the rule.
    """
    from rclpy.exceptions import InvalidParameterValueException

    unknown = sorted(set(dynamic) - {p.name for p in spec})
    if unknown:
        raise ParameterError(f"dynamic parameter(s) {unknown} not declared")
    values = {}
    for p in spec:
        d = descriptor(p, read_only=p.name not in dynamic)
        try:
            node.declare_parameter(p.name, p.default, d)
        except InvalidParameterValueException:
            # out of the descriptor's range: declared without it, so that validate_params
            # below names the parameter, its value and the rule in our one-line form
            d.integer_range, d.floating_point_range = [], []
            node.declare_parameter(p.name, p.default, d)
        values[p.name] = node.get_parameter(p.name).value
    out = validate_params(spec, values)
    if dynamic:
        by_name = {p.name: p for p in spec}
        node.add_on_set_parameters_callback(
            lambda params: _apply_runtime(params, by_name, set(dynamic), out))
    return out


def _apply_runtime(params, by_name: dict, dynamic: set, out: dict):
    """on-set-parameters callback: every parameter of the request valid -> all applied to
    ``out`` (the node's dict), else none, with the reason."""
    from rcl_interfaces.msg import SetParametersResult

    new = {}
    for prm in params:
        if prm.name not in dynamic:  # read-only ones are refused by rclpy before this
            return SetParametersResult(successful=False, reason=f"parameter {prm.name!r} is "
                                       "read at start-up only: restart the node to change it")
        try:
            new.update(validate_params([by_name[prm.name]], {prm.name: prm.value}))
        except ParameterError as e:
            return SetParametersResult(successful=False, reason=str(e))
    out.update(new)
    return SetParametersResult(successful=True)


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
