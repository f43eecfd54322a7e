"""Issue 28: code from a bag or the current directory, paths a bag names, malformed bags.

Each test crafts what an attacker (or a damaged recording) would hand an operator and checks that
nothing outside the project is imported or opened, and that the answer is one line (exit 2)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hums_runtime import environment

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "bags" / "sample_flight"
HUMS = REPO / ".venv" / "bin" / "hums"


def _copy_bag(src, out, retype=None, extra=None, config=None):
    """The bag ``src`` rewritten at ``out``: ``retype`` {topic: type name} recorded under other
    schemas, ``extra`` [(topic, type, msg-def, raw)] added, ``config`` a function that rewrites the
    recorded MMAE configuration (a dict)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg

    from hums_mmae.tools import bagio
    from hums_runtime import system_topics

    retype = retype or {}
    info = bagio.bag_info(src)
    store = bagio.bag_typestore(src)  # the definitions the source was recorded with
    d = bagio.interface_msg_dir()
    for topic, typ in retype.items():
        base = info.topics[topic].rsplit("/", 1)[1]
        store.register(get_types_from_msg((d / f"{base}.msg").read_text(), typ))
    for _, typ, msgdef, _ in extra or ():
        store.register(get_types_from_msg(msgdef, typ))
    w = Writer(Path(out), version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {t: w.add_connection(t, retype.get(t, ty), typestore=store)
             for t, ty in info.topics.items()}
    last = 0
    for m in bagio.read_bag(src):
        raw = m.raw
        if config is not None and m.topic == system_topics.MMAE_CONFIG_TOPIC:
            msg = bagio.deserialize(raw, m.type_name, store)
            cfg = config(json.loads(msg.data))
            raw = bytes(store.serialize_cdr(type(msg)(data=json.dumps(cfg)), m.type_name))
        w.write(conns[m.topic], m.log_time_ns, raw)
        last = m.log_time_ns
    for topic, typ, _, raw in extra or ():
        w.write(w.add_connection(topic, typ, typestore=store), last, raw)
    w.close()
    return Path(out)


def _evil_package(where: Path, name: str, marker: Path) -> None:
    """A package ``name`` (with a ``msg`` subpackage) whose import writes ``marker``."""
    (where / name / "msg").mkdir(parents=True)
    (where / name / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\n")
    (where / name / "msg" / "__init__.py").write_text(
        f"open({str(marker)!r}, 'w').write('imported')\n")


def _hums(argv, cwd, domain_id, timeout=300):
    env = environment.localhost_env(domain_id)
    return subprocess.run([str(HUMS), *argv], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def _one_line_exit_2(r):
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr and len(lines) == 1, r.stderr[-3000:]
    return lines[0]


# ------------------------------------------------------------------------- 28.1: schema imports
def test_msg_class_resolves_only_known_packages(tmp_path, monkeypatch):
    from hums_runtime import system_topics

    marker = tmp_path / "IMPORTED"
    _evil_package(tmp_path, "evilpkg", marker)
    monkeypatch.syspath_prepend(str(tmp_path))
    for bad in ("evilpkg/msg/Tacho", "this/msg/Tacho", "os/msg/path", "std_msgs/msg/__class__",
                "std_msgs/msg/NoSuchMessage", "std_msgs/Tacho", "a/b/c/d"):
        with pytest.raises(system_topics.UnknownMessageType):
            system_topics.msg_class(bad)
    assert not marker.exists()
    assert "evilpkg" not in sys.modules
    for typ in ("hums_interfaces/msg/Tacho", "std_msgs/msg/String", "sensor_msgs/msg/Imu",
                "geometry_msgs/msg/WrenchStamped", "diagnostic_msgs/msg/DiagnosticArray"):
        assert system_topics.msg_class(typ).__name__ == typ.rsplit("/", 1)[1]


def test_replay_and_analyze_of_a_bag_naming_a_module_import_nothing(tmp_path, domain_id):
    marker = tmp_path / "IMPORTED"
    _evil_package(tmp_path, "evilpkg", marker)  # next to the bag, in the current directory
    _copy_bag(SAMPLE / "bag", tmp_path / "evil",
              retype={"/hums/tacho": "evilpkg/msg/Tacho"})
    r = _hums(["replay", "evil", "--wait-subscribers", "0"], tmp_path, domain_id)
    assert "evilpkg/msg/Tacho" in _one_line_exit_2(r)
    r = _hums(["replay", "evil", "--topics", "/hums/tacho", "--wait-subscribers", "0"],
              tmp_path, domain_id)
    assert "evilpkg/msg/Tacho" in _one_line_exit_2(r)
    r = _hums(["analyze", "evil", "--out", "o", "--no-plots"], tmp_path, domain_id)
    assert "evilpkg/msg/Tacho" in _one_line_exit_2(r)
    assert not marker.exists()


def test_replay_of_a_foreign_topic_in_an_unknown_package_is_refused(tmp_path, domain_id):
    marker = tmp_path / "IMPORTED"
    _evil_package(tmp_path, "foo_msgs", marker)
    _copy_bag(SAMPLE / "bag", tmp_path / "foreign",
              extra=[("/foo", "foo_msgs/msg/Bar", "int32 x\n", bytes([0, 1, 0, 0, 5, 0, 0, 0]))])
    r = _hums(["replay", "foreign", "--topics", "/foo", "--wait-subscribers", "0"], tmp_path,
              domain_id)
    assert "foo_msgs/msg/Bar" in _one_line_exit_2(r)
    assert not marker.exists()


# ------------------------------------------------------------------- 28.4: unknown message type
def test_analyze_reads_a_foreign_type_by_the_bags_own_definition(tmp_path, domain_id):
    """A type outside the project's, its definition embedded in the bag (rosbags' typestore of
    the bag: data, nothing imported): analyze reads it and goes on (it was a KeyError
    traceback). A type the bag does not define is one line (test_deserialize_unknown_type)."""
    _copy_bag(SAMPLE / "bag", tmp_path / "unknown",
              extra=[("/foo", "foo_msgs/msg/Bar", "int32 x\n", bytes([0, 1, 0, 0, 5, 0, 0, 0]))])
    r = _hums(["analyze", "unknown", "--out", "o", "--no-plots", "--compare-bank", "none"],
              tmp_path, domain_id)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr[-2000:]


def test_a_bag_recorded_with_older_message_definitions_reads_with_them(tmp_path):
    """hums_interfaces changed (a field added to a message): a bag recorded before reads by its
    own embedded definitions, not today's (bags/sample_flight after GroundStationVerdict grew)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from hums_mmae.tools import bagio

    old = get_typestore(Stores.ROS2_JAZZY)
    old.register(get_types_from_msg("std_msgs/Header header\nuint32 run\n",
                                    "hums_interfaces/msg/FlightState"))
    msg = old.types["hums_interfaces/msg/FlightState"](
        header=old.types["std_msgs/msg/Header"](
            stamp=old.types["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="x"),
        run=7)
    w = Writer(tmp_path / "old", version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    c = w.add_connection("/old", "hums_interfaces/msg/FlightState", typestore=old)
    w.write(c, 5, bytes(old.serialize_cdr(msg, "hums_interfaces/msg/FlightState")))
    w.close()
    ((t, back),) = bagio.load_messages(tmp_path / "old")["/old"]
    assert t == 5 and back.run == 7 and not hasattr(back, "indicated_airspeed_kt")
    with pytest.raises(bagio.BagError, match="does not deserialize"):  # today's definition
        bagio.deserialize(bytes(old.serialize_cdr(msg, "hums_interfaces/msg/FlightState")),
                          "hums_interfaces/msg/FlightState")


def test_deserialize_unknown_type_is_a_bag_error():
    from hums_mmae.tools import bagio

    with pytest.raises(bagio.BagError, match="unknown message type"):
        bagio.deserialize(b"\x00\x01\x00\x00", "nopkg_msgs/msg/Nothing")
    with pytest.raises(bagio.BagError, match="does not deserialize"):
        bagio.deserialize(b"\x00\x01", "hums_interfaces/msg/Tacho")


# ------------------------------------------------------------- 28.2: the current directory
def test_hums_entry_points_do_not_import_from_the_current_directory(tmp_path):
    from hums_mmae.tools import launcher

    marker = tmp_path / "NUMPY_IMPORTED"
    (tmp_path / "numpy.py").write_text(
        f"open({str(marker)!r}, 'w').write('x')\nraise SystemExit('the cwd numpy.py ran')\n")
    env = environment.localhost_env(0)
    r = subprocess.run([str(HUMS), "experiment", "--pfa", "0.1", "--pd", "0.8", "--json"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert not marker.exists()
    # the node processes a flight starts (launcher) and the wrapper setup.sh writes
    r = subprocess.run([*launcher.python_module_cmd("hums_mmae.cli"), "experiment", "--pfa",
                        "0.1", "--pd", "0.8"], cwd=tmp_path, env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert not marker.exists()
    setup = (REPO / "scripts" / "setup.sh").read_text()
    wrapper = re.search(r"<<'HUMS'\n(.*?)\nHUMS\n", setup, re.S).group(1)
    assert " -P -c " in wrapper
    assert HUMS.read_text().strip() == wrapper.strip(), "re-run scripts/setup.sh"


# ------------------------------------------------------------- 28.3: paths a bag's config names
def _config_paths(calibration=None, rotor=None):
    def edit(cfg):
        if calibration is not None:
            cfg["params"]["calibration_path"] = calibration
        if rotor is not None:
            cfg["params"]["rotor_params_path"] = rotor
            cfg["rotor_params_path"] = rotor
        return cfg
    return edit


@pytest.mark.parametrize("recorded", ["../../../../etc/passwd", "/etc/passwd",
                                      "package://hums_mmae/../../../../../etc/passwd",
                                      "secret.yaml"])
def test_analyze_never_opens_a_path_the_bag_names(tmp_path, domain_id, recorded):
    """A crafted bag naming a file relative to the current directory, an absolute system file,
    a package URI that climbs out, or a file in the current directory: one line naming the
    recorded path and the option, the file never read (strace-free: a file of that name in the
    current directory that would parse is left untouched and the analysis does not use it)."""
    work = tmp_path / "work" / "a" / "b" / "c"
    work.mkdir(parents=True)
    (work / "secret.yaml").write_text("not: a rotor\n")
    _copy_bag(SAMPLE / "bag", tmp_path / "crafted", config=_config_paths(rotor=recorded))
    r = _hums(["analyze", str(tmp_path / "crafted"), "--out", "o", "--no-plots"], work,
              domain_id)
    line = _one_line_exit_2(r)
    assert "--rotor-params" in line and recorded[:40] in line
    _copy_bag(SAMPLE / "bag", tmp_path / "crafted_cal", config=_config_paths(calibration=recorded))
    r = _hums(["analyze", str(tmp_path / "crafted_cal"), "--out", "o", "--no-plots"], work,
              domain_id)
    line = _one_line_exit_2(r)
    assert "--flown-calibration" in line and recorded[:40] in line


def test_recorded_paths_resolve_only_packaged_or_in_the_flight_directory(tmp_path):
    from hums_mmae.tools import recorded_paths as rp
    from hums_runtime import environment

    flight = tmp_path / "flight"
    (flight / "bag").mkdir(parents=True)
    (flight / "cal.json").write_text("{}")
    outside = tmp_path / "outside.json"
    outside.write_text("{}")
    (flight / "link.json").symlink_to(outside)
    demo = "package://hums_mmae/calibrations/demo_aircraft1_hub.json"
    assert rp.resolve(demo, flight, "calibration", "--x") == environment.resolve_package_uri(demo)
    shipped = environment.resolve_package_uri(demo)
    assert rp.resolve(shipped, flight, "calibration", "--x") == shipped   # absolute, packaged
    # recorded elsewhere (the machine it was flown on): the copy in the flight directory
    assert rp.resolve("/home/op/cals/cal.json", flight, "c", "--x") == str(flight / "cal.json")
    with pytest.raises(rp.RecordedPathError):  # nothing above the directory the operator gave
        rp.resolve("cal.json", flight / "bag", "c", "--x")
    for bad in (str(outside), "link.json", "/etc/passwd", "../outside.json",
                "package://hums_mmae/../../../../../../etc/passwd", "package://os/x"):
        with pytest.raises(rp.RecordedPathError, match="--x"):
            rp.resolve(bad, flight, "c", "--x")
    assert rp.resolve(str(outside), flight, "c", "--x", override=str(outside)) == str(outside)
    assert rp.resolve("", flight, "c", "--x") == ""


def test_analyze_of_the_sample_flight_with_its_packaged_paths_still_works(tmp_path):
    """The shipped sample flight (no calibration, no rotor file) analyses as before."""
    from hums_mmae.tools import analyze

    r = analyze.analyze(SAMPLE, tmp_path / "o", plots=False)
    assert r["final_decisions_agree"]


# ------------------------------------------------------------- 28.5c: overload is reported
def _launch_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "hums_flight_for_hardening", REPO / "ros_ws" / "launch" / "hums_flight.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_an_overloaded_flight_is_reported_degraded(tmp_path):
    """The overload of issue 28.5c (19507 of 25600 samples incomplete) printed "lost messages:
    none" and exited 0: the flight's summary now counts the incomplete and missing samples, the
    printed result says DEGRADED and the status is "degraded" (exit 3); --mute is on purpose."""
    import io

    mod = _launch_module()
    (tmp_path / "summaries").mkdir()
    (tmp_path / "summaries" / "mmae.json").write_text(json.dumps(
        {"samples_processed": 25600, "rejected": {"incomplete_sample": 19507,
                                                  "missing_sample": 12}}))
    d = mod.degraded_samples(tmp_path)
    assert (d["processed"], d["incomplete"], d["missing"]) == (25600, 19507, 12)
    why = mod.degraded_error(d)
    assert "19507 of 25600 samples incomplete" in why and "12 missing" in why
    assert mod.degraded_error(d, mute=["tip"]) is None
    assert mod.degraded_error({**d, "incomplete": 100, "missing": 0,
                               "fraction": 100 / 25600}) is None      # 0.4 %: not degraded
    out = io.StringIO()
    mod.print_result({"status": "degraded", "degraded_samples": d, "lost_messages": {},
                      "verdict": None, "decisions": [], "exit_code": 3, "error": why}, out=out)
    assert "degraded samples: 19507 of 25600 incomplete, 12 missing" in out.getvalue()
    assert "FLIGHT DEGRADED: the bank was degraded" in out.getvalue()
    assert mod.degraded_samples(tmp_path / "nothing") is None


# ------------------------------------------------------------- 28.5d: the soak's domain
def test_soak_flies_on_ros_domain_id(monkeypatch):
    from hums_mmae.bench import soak

    monkeypatch.setenv("ROS_DOMAIN_ID", "77")
    assert soak.soak_domain_id() == 77
    assert soak.soak_domain_id(12) == 12
    monkeypatch.delenv("ROS_DOMAIN_ID")
    assert soak.soak_domain_id() == 57
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    from hums_runtime.parameters import ParameterError

    with pytest.raises(ParameterError):
        soak.soak_domain_id()


# ------------------------------------------- 28.5 / 28.7: the flight's calibration, before launch
DEMO_CAL = "package://hums_mmae/calibrations/demo_aircraft1_hub.json"


def test_a_file_that_is_neither_calibration_nor_design_is_refused(tmp_path):
    from hums_mmae.tools import flight_checks as fc
    from hums_runtime import environment as env

    demo = json.loads(Path(env.resolve_package_uri(DEMO_CAL)).read_text())
    misspelt = tmp_path / "misspelt.json"
    misspelt.write_text(json.dumps({**demo, "format": "hums-calibraton", "p_fa": 0.05,
                                    "p_d": 0.9}))
    with pytest.raises(fc.CheckError, match="hums-calibraton"):
        fc.classify(str(misspelt))
    assert fc.classify(env.resolve_package_uri(DEMO_CAL)) == "baseline"
    plain = tmp_path / "mc.json"
    plain.write_text(json.dumps({"p_fa": 0.02, "p_d": 0.9}))
    assert fc.classify(str(plain)) == "design"
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(fc.CheckError, match="not JSON"):
        fc.classify(str(tmp_path / "bad.json"))
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(fc.CheckError, match="neither"):
        fc.classify(str(tmp_path / "list.json"))


def test_the_design_is_checked_before_launch(tmp_path):
    from hums_mmae.tools import flight_checks as fc

    nan = tmp_path / "nan.json"
    nan.write_text('{"p_fa": NaN, "p_d": 0.9}')
    with pytest.raises(fc.CheckError, match="not a probability"):
        fc.check_design(str(nan), "", 0.05, 0.95)
    hopeless = tmp_path / "hopeless.json"
    hopeless.write_text(json.dumps({"p_fa": 0.6, "p_d": 0.62}))
    with pytest.raises(fc.CheckError, match="no N-of-n_D design"):
        fc.check_design(str(hopeless), "", 0.05, 0.95)
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps({"p_fa": 0.05, "p_d": 0.9}))
    assert fc.check_design(str(ok), "", 0.05, 0.95)[3:] == (3, 2)


def test_calibration_provenance_against_the_flight():
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.tools import flight_checks as fc
    from hums_runtime import environment as env

    path = env.resolve_package_uri(DEMO_CAL)   # aircraft 1, realistic truth, level bank
    names = BankSetup(("hub",), level=3).names
    assert fc.mismatches(path, names, "realistic", 1) == []
    (m,) = fc.mismatches(path, names, "realistic", 7)
    assert "made for aircraft 1, flown on aircraft 7" in m
    (m,) = fc.mismatches(path, names, "ideal", 0)
    assert "ideal truth" in m
    (m,) = fc.mismatches(path, names[:3], "realistic", 1)
    assert "Monte-Carlo figures are of a bank of the hypotheses" in m


@pytest.mark.parametrize("extra,named", [
    (["--demo", "--aircraft", "7"], "made for aircraft 1, flown on aircraft 7"),
    (["--sensors", "hub", "--calibration", DEMO_CAL, "--known-inputs", "rotor_speed",
      "--gust-model", "dryden"], "flown on the ideal truth"),
    (["--demo", "--calibration", "{tmp}/misspelt.json"], "hums-calibraton"),
    (["--calibration", "{tmp}/nan.json"], "not a probability"),
])
def test_hums_fly_refuses_before_any_node_starts(tmp_path, domain_id, extra, named):
    from hums_runtime import environment as env

    demo = json.loads(Path(env.resolve_package_uri(DEMO_CAL)).read_text())
    (tmp_path / "misspelt.json").write_text(json.dumps({**demo, "format": "hums-calibraton"}))
    (tmp_path / "nan.json").write_text('{"p_fa": NaN, "p_d": 0.9}')
    argv = ["fly", "--runs", "1", "--out", str(tmp_path / "flight"),
            "--domain-id", str(domain_id), *[a.format(tmp=tmp_path) for a in extra]]
    r = _hums(argv, tmp_path, domain_id, timeout=120)
    assert named in _one_line_exit_2(r)
    assert not (tmp_path / "flight").exists()        # nothing launched


# ------------------------------------------------------------- 28.10: a Foxglove port taken
def test_monitor_on_a_taken_port_is_one_line(tmp_path, domain_id):
    import socket

    pytest.importorskip("foxglove")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    try:
        port = s.getsockname()[1]
        r = _hums(["monitor", "--foxglove", "--port", str(port), "--duration", "1"], tmp_path,
                  domain_id, timeout=120)
        line = _one_line_exit_2(r)
        assert f"--port {port}" in line and "--port 0" in line
    finally:
        s.close()


# ------------------------------------------------------------- 28.11: one --sensors syntax
@pytest.mark.parametrize("argv,want", [
    (["fly", "--sensors", "tip", "hub"], ["tip", "hub"]),
    (["fly", "--sensors", "tip,hub"], ["tip", "hub"]),
    (["fly", "--sensors", "tip,hub", "accel"], ["tip", "hub", "accel"]),
    (["run", "--sensors", "tip", "hub"], "tip,hub"),
    (["run", "--sensors", "tip,hub"], "tip,hub"),
    (["study", "cell", "--sensors", "tip", "accel"], "tip,accel"),
    (["calibrate", "--simulate", "--sensors", "tip", "hub", "--out", "c.json"], "tip,hub"),
    (["calibrate", "b1", "--sensors", "hub", "accel", "--out", "c.json"], "hub,accel"),
    (["signatures", "--sensors", "tip", "hub", "--out", "d"], "tip,hub"),
])
def test_sensors_are_accepted_both_ways_everywhere(argv, want):
    from hums_mmae import cli

    a = cli.build_parser().parse_args(argv)
    assert a.sensors == want
    if argv[0] == "calibrate":
        assert a.bags == ([] if "--simulate" in argv else ["b1"])


def test_a_bag_after_sensors_is_named(capsys):
    from hums_mmae import cli

    with pytest.raises(SystemExit) as e:
        cli.build_parser().parse_args(["calibrate", "--sensors", "hub", "bags/x", "--out", "c"])
    assert e.value.code == 2 and "give the bags before --sensors" in capsys.readouterr().err


# ------------------------------------------------------------- 28.12: messages
def test_a_nan_baseline_says_so(tmp_path):
    from hums_mmae.core.calibration import CalibrationSet
    from hums_runtime import environment as env

    demo = json.loads(Path(env.resolve_package_uri(DEMO_CAL)).read_text())
    demo["regimes"][0]["baseline"][3][2] = float("nan")
    bad = tmp_path / "nan_baseline.json"
    bad.write_text(json.dumps(demo))
    with pytest.raises(ValueError) as e:
        CalibrationSet.load(bad)
    msg = str(e.value)
    assert "not finite" in msg and "phase 3" in msg and "expected" not in msg


@pytest.mark.parametrize("argv,named", [
    (["study", "cell", "--runs", "-2"], "argument --runs: must be >= 1, got -2"),
    (["calibrate", "--simulate", "--runs", "0", "--out", "c.json"], "argument --runs"),
    (["calibrate", "--simulate", "--runs", "5", "--out", "/proc/hums_test/c.json"],
     "does not exist"),
    (["calibrate", "--simulate", "--runs", "5", "--out", "/sys/hums_test.json"],
     "cannot write in /sys"),
    (["analyze", str(SAMPLE), "--out", "/sys/hums_test_out"], "cannot write there"),
])
def test_bad_input_and_unwritable_outputs_fail_before_the_work(tmp_path, domain_id, argv, named):
    import time

    t0 = time.monotonic()
    r = _hums(argv, tmp_path, domain_id, timeout=120)
    assert named in _one_line_exit_2(r)
    assert time.monotonic() - t0 < 30          # before the work, not after it


# ------------------------------------------------------------- 28.13: rough edges
def test_monitor_wraps_diagnostics_at_words():
    from hums_mmae.tools import monitor
    from hums_runtime import diagnostics

    st = monitor.MonitorState()
    now = 1000.0
    st.t_start = now - 5
    msg = ("receiving sensor data but no sample processed for 12.5 s (rejected: "
           "incomplete_sample 19507, out_of_order 5000, tacho_extrapolated 12288)")
    st.diagnostics = {"hums_mmae: filter bank": (diagnostics.ERROR, msg, {})}
    st.diag_seen = {"hums_mmae: filter bank": now}
    text = monitor.render(st, now, color=False, width=60)
    diag = text.split("diagnostics\n", 1)[1].splitlines()
    assert len(diag) > 1 and all(len(x) <= 60 for x in diag)
    words = " ".join(x.strip() for x in diag).split()
    assert words[1:] == f"hums_mmae: filter bank: {msg}".split()   # every word whole


def test_flight_json_after_sigint_records_the_design(tmp_path, domain_id):
    """Issue 28.13: a flight interrupted by SIGINT wrote N and n_D as null in flight.json,
    though the ground station flew (and the console printed) them."""
    import signal
    import time

    out = tmp_path / "flight"
    p = subprocess.Popen([str(HUMS), "fly", "--runs", "30", "--no-recorder", "--out", str(out),
                          "--domain-id", str(domain_id)], cwd=tmp_path,
                         env=environment.localhost_env(domain_id), stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    try:
        t0 = time.monotonic()
        for line in p.stdout:
            if line.startswith("ground station:") or time.monotonic() - t0 > 240:
                break
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130
    res = json.loads((out / "flight.json").read_text())
    assert res["status"] == "interrupted"
    assert res["design"]["N"] == 3 and res["design"]["n_D"] == 2


def test_a_calibration_records_its_hypotheses_and_another_bank_is_named(tmp_path):
    """A calibration made with the case-3 bank, flown by a level bank: its provenance names
    the hypotheses it was made with (issue 28.7), and the flight's check names the difference."""
    from hums_mmae import cli
    from hums_mmae.core.bank_setup import BankSetup
    from hums_mmae.core.calibration import CalibrationSet
    from hums_mmae.tools import flight_checks as fc
    from hums_truth.rigid.faults import CASE3_SEVERITY

    out = tmp_path / "case3.json"
    assert cli.main(["calibrate", "--simulate", "--sensors", "hub", "--hypotheses", "case3",
                     "--runs", "6", "--min-runs", "5", "--no-noise-fit", "--out",
                     str(out)]) == 0
    (cal,) = CalibrationSet.load(out).calibrations
    case3 = BankSetup(("hub",), level=None, severities=CASE3_SEVERITY)
    assert cal.provenance["hypotheses"] == fc.hypothesis_labels(case3)
    assert "lag_damper severity 0.68" in cal.provenance["hypotheses"]
    assert fc.mismatches(str(out), case3.names, "ideal", 0, fc.hypothesis_labels(case3)) == []
    level = BankSetup(("hub",), level=3)
    (m,) = fc.mismatches(str(out), level.names, "ideal", 0, fc.hypothesis_labels(level))
    assert "made for the hypotheses" in m and "lag_damper level 3" in m


# ---------------------------------------- 28.5a end to end: hums analyze re-runs the node's path
def _inject_ahead(src, out, ahead_samples, after=700, nan=False):
    """The sample flight with one extra copy of its tip message ``after`` (stamped
    ``ahead_samples`` later; NaN values with ``nan``), recorded right after the original."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from hums_mmae.tools import bagio

    info = bagio.bag_info(src)
    store = bagio.bag_typestore(src)
    w = Writer(Path(out), version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conns = {t: w.add_connection(t, ty, typestore=store) for t, ty in info.topics.items()}
    msgs = [m for m in bagio.read_bag(src)]
    tip = [m for m in msgs if m.topic == "/hums/sensors/tip"]
    dt = (int(bagio.deserialize(tip[1].raw, tip[1].type_name, store).header.stamp.nanosec)
          - int(bagio.deserialize(tip[0].raw, tip[0].type_name, store).header.stamp.nanosec)
          ) % 10**9
    target = tip[after]
    for m in msgs:
        w.write(conns[m.topic], m.log_time_ns, m.raw)
        if m is target:
            import dataclasses

            import numpy as np

            msg = bagio.deserialize(m.raw, m.type_name, store)
            ns = int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)
            ns += ahead_samples * dt
            stamp = dataclasses.replace(msg.header.stamp, sec=ns // 10**9, nanosec=ns % 10**9)
            msg = dataclasses.replace(msg, header=dataclasses.replace(msg.header, stamp=stamp))
            if nan:
                msg = dataclasses.replace(msg, position=np.full_like(msg.position, np.nan))
            w.write(conns[m.topic], m.log_time_ns,
                    bytes(store.serialize_cdr(msg, m.type_name)))
    w.close()
    return Path(out)


@pytest.mark.parametrize("ahead,nan", [(1000, False), (300, False), (20, True)])
def test_analyze_of_a_flight_with_one_message_ahead_loses_no_sample(tmp_path, ahead, nan):
    from hums_mmae.tools import analyze

    bag = _inject_ahead(SAMPLE / "bag", tmp_path / "ahead", ahead, nan=nan)
    r = analyze.analyze(bag, tmp_path / "o", plots=False, compare_bank="none")
    assert r["final_decisions_agree"]
    assert r["max_abs_prob_diff_stream"] <= analyze.REPLAY_TOLERANCE  # every real sample
    assert r["rejected_inputs"].get("implausible_stamp") == 1   # the copy, counted
    assert not {"out_of_order", "missing_sample"} & set(r["rejected_inputs"])
