"""Node parameters over rclpy (issue 29.5): descriptors with the rule's range and read_only for
start-up values; a runtime set_parameters applied where the node honours it, refused with a
reason where not; parameter services that answer during the bank build and the wait for
subscribers; SIGTERM / SIGINT at those moments stops the node at once."""

import signal
import time

import pytest

from hums_mmae.nodes import ground_station_params, mmae_params
from hums_mmae.tools import recorder_params
from hums_runtime import parameters
from hums_truth import truth_params

SPECS = {"hums_mmae": mmae_params.PARAMS, "hums_truth": truth_params.PARAMS,
         "hums_ground_station": ground_station_params.PARAMS,
         "hums_recorder": recorder_params.PARAMS}
# no closed range describes these rules: "< 0 or > 0", "finite (< 0: none)"
NO_INTERVAL = {("hums_truth", "severity"), ("hums_truth", "onset_s")}

# "at once": the signal ends the process instead of the build (tens of seconds with a cold model
# cache), the wait for subscribers (unbounded) or the inputs (as long as the truth streams). How
# fast (the goal: within 1 s, issue 29) is a benchmark's figure, `hums bench --startup`'s
# stop_s (a node waiting for subscribers), not a test's: on a loaded machine the same stop took
# 0.3-1.8 s.
AT_ONCE_S = 5.0


def _numeric_checked(spec):
    return [p for p in spec if p.check is not None and not isinstance(p.default, bool)
            and isinstance(p.default, (int, float))]


@pytest.mark.parametrize("node", SPECS)
def test_every_checked_number_has_its_rule_as_a_range(node):
    """The range comes from the rule text; it holds the default and the check refuses what
    lies beyond it (the descriptor never allows what validation refuses at its edges)."""
    for p in _numeric_checked(SPECS[node]):
        r = parameters.ros_range(p)
        if (node, p.name) in NO_INTERVAL:
            assert r is None, p.name
            continue
        assert r is not None, f"{node}.{p.name}: rule {p.rule!r} gives no range"
        lo, hi = r
        assert lo <= p.default <= hi, (p.name, r)
        step = 1 if isinstance(p.default, int) else max(abs(lo), abs(hi), 1.0) * 1e-6
        if lo != -float("inf"):
            assert not p.check(type(p.default)(lo - step)), (p.name, r)
        if hi != float("inf"):
            assert not p.check(type(p.default)(hi + step)), (p.name, r)


def test_descriptor_fields():
    by = {p.name: p for p in mmae_params.PARAMS}
    d = parameters.descriptor(by["level"])
    assert d.read_only and d.dynamic_typing
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, 5)
    assert not d.floating_point_range and "1..5" in d.additional_constraints
    d = parameters.descriptor(by["intake_period_s"], read_only=False)
    assert not d.read_only
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.0, 0.1)
    assert not parameters.descriptor(by["sensors"]).floating_point_range


def test_intake_period_must_fit_several_times_in_the_silence_timeout():
    """With the batched intake (the default) a stream's messages arrive at the intake's ticks
    only: a period near sensor_timeout_s would read as the stream's silence (STALE, samples
    released without it), so the node refuses such a pair with one line (exit 2)."""
    defaults = {p.name: p.default for p in mmae_params.PARAMS}
    assert defaults["intake_period_s"] > 0  # the default: batched (issue 28.15)
    assert mmae_params.intake_error(defaults) is None
    assert mmae_params.intake_error({**defaults, "intake_period_s": 0.0,
                                     "sensor_timeout_s": 0.01}) is None  # per-sample wake-up
    k = mmae_params.INTAKE_PERIODS_PER_TIMEOUT
    assert mmae_params.intake_error({**defaults, "intake_period_s": 0.1,
                                     "sensor_timeout_s": 0.1 * k}) is None
    why = mmae_params.intake_error({**defaults, "intake_period_s": 0.1,
                                    "sensor_timeout_s": 0.1 * k - 0.01})
    assert why.startswith("parameter 'intake_period_s' = 0.1 s must be at most") and "\n" not in why


class ParamClient:
    """rclpy's AsyncParameterClient on the test harness, each call waited for."""

    def __init__(self, ros, node_name: str):
        from rclpy.parameter_client import AsyncParameterClient

        self.ros = ros
        self.client = AsyncParameterClient(ros.node, node_name)

    def wait(self, timeout: float) -> float:
        """Seconds until the node's parameter services are there."""
        t = time.monotonic()
        self.ros.spin_until(self.client.services_are_ready, timeout, "parameter services")
        return time.monotonic() - t

    def _result(self, future, timeout=10.0):
        self.ros.spin_until(future.done, timeout, "parameter service reply")
        return future.result()

    def get(self, *names):
        from rclpy.parameter import parameter_value_to_python

        return [parameter_value_to_python(v)
                for v in self._result(self.client.get_parameters(list(names))).values]

    def describe(self, *names):
        return self._result(self.client.describe_parameters(list(names))).descriptors

    def set(self, name, value):
        from rclpy.parameter import Parameter

        return self._result(self.client.set_parameters([Parameter(name, value=value)])).results[0]


def _status(ros, name: str, timeout: float) -> tuple[str, set]:
    """(message, value keys) of the next /diagnostics status ``name`` within ``timeout``."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hums_runtime import system_topics

    got: dict = {}

    def cb(m):
        for s in m.status:
            if s.name == name:
                got["s"] = (s.message, {kv.key for kv in s.values})

    sub = ros.node.create_subscription(DiagnosticArray, system_topics.DIAG_TOPIC, cb,
                                       system_topics.qos("diagnostics"))
    try:
        ros.spin_until(lambda: "s" in got, timeout, f"status {name}")
    finally:
        ros.node.destroy_subscription(sub)
    return got["s"]


def _status_keys(ros, name: str, timeout: float) -> set:
    return _status(ros, name, timeout)[1]


@pytest.mark.ros
def test_mmae_runtime_set_parameters(ros, spawn, warm_models):
    node = spawn("hums_mmae.nodes.mmae_node", {"level": 2}).wait_ready(120)
    pc = ParamClient(ros, "hums_mmae")
    pc.wait(30)
    assert pc.get("level", "tip_sigma") == [2, 1e-3]
    tip, level, every = pc.describe("tip_sigma", "level", "probabilities_every")
    assert tip.read_only and "read at start-up only" in tip.additional_constraints
    assert (tip.floating_point_range[0].from_value, tip.floating_point_range[0].to_value) == (0, 1)
    assert (level.integer_range[0].from_value, level.integer_range[0].to_value) == (1, 5)
    assert not every.read_only
    # the bank is built with tip_sigma: a change is refused, with a reason, and not taken
    r = pc.set("tip_sigma", 0.005)
    assert not r.successful and "read-only" in r.reason
    assert pc.get("tip_sigma") == [1e-3]
    # out of the range / the rule: refused naming it
    r = pc.set("probabilities_every", 0)
    assert not r.successful and "out of range" in r.reason
    r = pc.set("diagnostics_window_s", "long")
    assert not r.successful and "'diagnostics_window_s' must be a number" in r.reason
    # honoured: the statuses' window follows the new value
    assert "extrapolated in the last 10 s [count]" in _status_keys(ros, "hums_mmae: input tacho", 10)
    r = pc.set("diagnostics_window_s", 20)
    assert r.successful, r.reason
    assert pc.get("diagnostics_window_s") == [20]
    end = time.monotonic() + 10
    while "extrapolated in the last 20 s [count]" not in _status_keys(ros, "hums_mmae: input tacho", 5):
        assert time.monotonic() < end, "the new window never reached the statuses"
    assert node.stop(signal.SIGINT) == 0


def _stop_timed(node, sig) -> float:
    t = time.monotonic()
    node.proc.send_signal(sig)
    node.proc.wait(30)
    return time.monotonic() - t


@pytest.mark.ros
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_mmae_node_stops_at_once_during_a_slow_bank_build(ros, spawn, ros_env, tmp_path, sig):
    """A cold model cache: the bank's trims, linearizations and Riccati solutions are computed
    (tens of seconds). The parameters are served meanwhile, and the signal ends the process
    at once (AT_ONCE_S; the time is printed with -s)."""
    env = dict(ros_env, HUMS_CACHE_DIR=str(tmp_path / "cold_cache"))
    node = spawn("hums_mmae.nodes.mmae_node", {"level": 2}, env=env)
    pc = ParamClient(ros, "hums_mmae")
    pc.wait(60)
    assert pc.get("level") == [2]  # answered during the build
    assert node.proc.poll() is None and not node.ready.is_set(), node.output()[-2000:]
    took = _stop_timed(node, sig)
    print(f"{signal.Signals(sig).name} during the build: exit {took:.3f} s after the signal")
    assert node.proc.returncode == 0, node.output()[-2000:]
    assert not node.ready.is_set()  # it was stopped in the build, not after it
    assert took < AT_ONCE_S, f"{took:.2f} s from the signal to the exit"


@pytest.mark.ros
def test_mmae_node_stops_at_once_while_waiting_for_subscribers(ros, spawn, warm_models):
    node = spawn("hums_mmae.nodes.mmae_node", {"min_subscribers": 3})
    pc = ParamClient(ros, "hums_mmae")
    pc.wait(60)
    end = time.monotonic() + 60  # the bank built (warm cache), then the wait
    while "waiting for 3 subscribers of each output" not in node.output():
        assert time.monotonic() < end, "the bank was never built"
        ros.spin_for(0.1)
    assert pc.get("min_subscribers") == [3]  # answered during the wait
    took = _stop_timed(node, signal.SIGTERM)
    print(f"SIGTERM waiting for subscribers: exit {took:.3f} s after the signal")
    assert node.proc.returncode == 0 and not node.ready.is_set(), node.output()[-2000:]
    assert took < AT_ONCE_S, f"{took:.2f} s from the signal to the exit"
