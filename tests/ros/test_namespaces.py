"""Namespaces, remaps and a fleet over real rclpy (issue 29.1, 29.2, 29.9; docs/ros.md
"Namespaces, remaps, a fleet").

- `-r __node:=X` renames a process's one user-facing node; its helper node (the MMAE node's
  input reader, the recorder's readers) is named after it, so the graph has no two nodes of one
  name and rcl prints no "Publisher already registered".
- `-r __ns:=/heli1` moves every topic of a node under /heli1 (its recorder records
  /heli1/hums/...); replay republishes a bag into another namespace.
- one ground station with a fleet parameter serves two aircraft: each one's verdict from its
  own runs, nothing crosses; two aircraft (truth + MMAE each) fly at once on one domain.
- the launcher starts the installed executables of a sourced overlay, else python -m, and
  passes the namespace and the user's --ros-args to every node.
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_gs_sequential import _design, _evidence  # the same synthetic design and runs

from hums_mmae.tools import bagio, launcher
from hums_runtime import discovery, system_topics

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]
GS = "hums_mmae.nodes.ground_station_node"


def _collect(ros, cls, topic, qos):
    got = []
    ros.node.create_subscription(cls, topic, got.append, qos)
    return got


def _graph(ros):
    return sorted((ns, n) for n, ns in ros.node.get_node_names_and_namespaces())


def test_namespace_helpers_keep_the_root_names():
    """Without a namespace every topic resolves to today's contract name (bags, tests stay
    valid); /diagnostics stays absolute in any namespace."""
    for topic in system_topics.SYSTEM_TOPIC_TYPES:
        assert system_topics.in_namespace(topic, "") == topic
        assert system_topics.split_namespace(topic) == ("/", topic)
    assert system_topics.ros_name(system_topics.TACHO_TOPIC) == "hums/tacho"
    assert system_topics.ros_name("/diagnostics") == "/diagnostics"
    assert system_topics.in_namespace("/hums/tacho", "heli1") == "/heli1/hums/tacho"
    assert system_topics.in_namespace("/diagnostics", "/heli1") == "/diagnostics"
    assert system_topics.split_namespace("/fleet/heli2/hums/mmae/decision") == \
        ("/fleet/heli2", "/hums/mmae/decision")
    assert system_topics.topic_qos("/heli1/hums/mmae/decision") == \
        system_topics.topic_qos("/hums/mmae/decision")


def test_remapped_node_names_are_unique(ros, spawn, tmp_path, warm_models):
    """`-r __node:=...` on the MMAE node and the recorder: each process's helper node is named
    after the remapped name, no name twice in the graph, no duplicate /rosout publisher."""
    mmae = spawn("hums_mmae.nodes.mmae_node", {"min_subscribers": 0},
                 name="mmae", extra_args=("--ros-args", "-r", "__node:=eco_mmae"))
    rec = spawn("hums_mmae.tools.recorder", {"bag_path": str(tmp_path / "bag")}, name="rec",
                extra_args=("--ros-args", "-r", "__node:=eco_rec"))
    rec.wait_ready(60)
    mmae.wait_ready(300)
    want = [("/", "eco_mmae"), ("/", "eco_mmae_inputs"), ("/", "eco_rec"),
            ("/", "eco_rec_readers")]
    ros.spin_until(lambda: all(w in _graph(ros) for w in want), 20, "the remapped nodes")
    names = [x for x in _graph(ros) if not x[1].startswith("test_harness")]
    assert names == want, names
    from rcl_interfaces.srv import ListParameters

    # the parameters answer under the remapped name (the helper node serves none)
    cli = ros.node.create_client(ListParameters, "/eco_mmae/list_parameters")
    assert cli.wait_for_service(timeout_sec=10)
    fut = cli.call_async(ListParameters.Request())
    ros.spin_until(fut.done, 10, "list_parameters")
    assert "sensors" in fut.result().result.names
    helper = ros.node.get_service_names_and_types_by_node("eco_mmae_inputs", "/")
    assert not [s for s, _ in helper if "parameters" in s], helper
    assert mmae.stop() == 0 and rec.stop() == 0
    for p in (mmae, rec):
        assert "already registered" not in p.output(), p.output()[-2000:]


def test_recorder_and_replay_follow_the_namespace(ros, ros_env, spawn, tmp_path):
    """A recorder in /heli2 records /heli2/hums/...; `hums replay --namespace heli2` moves a bag
    recorded in the root namespace there (and nothing to /hums/...)."""
    from hums_interfaces.msg import Tacho

    sample = REPO / "bags" / "sample_flight" / "bag"
    n_tacho = bagio.bag_info(sample).counts[system_topics.TACHO_TOPIC]
    root = _collect(ros, Tacho, system_topics.TACHO_TOPIC, system_topics.qos("sensor"))
    rec = spawn("hums_mmae.tools.recorder", {"bag_path": str(tmp_path / "bag"),
                                             "topics": ["/hums/tacho", "/hums/flight_state"]},
                name="rec", extra_args=("--ros-args", "-r", "__ns:=/heli2")).wait_ready(60)
    mon = subprocess.Popen([sys.executable, "-m", "hums_mmae.tools.monitor", "--duration", "15",
                            "--json", "--namespace", "heli2"], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "replay", str(sample), "--rate", "0",
                        "--topics", "/hums/tacho", "--namespace", "heli2", "--json",
                        "--wait-subscribers", "2", "--discovery-timeout", "30"],  # + the monitor
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out, err = mon.communicate(timeout=60)
    assert mon.returncode == 0, err
    assert json.loads(out)["totals"].get("/hums/tacho") == n_tacho  # the monitor in /heli2
    res = json.loads(r.stdout)
    assert res["published_as"] == {"/hums/tacho": "/heli2/hums/tacho"}
    assert res["published"]["/hums/tacho"] == n_tacho
    ros.spin_for(0.5)
    assert rec.stop() == 0, rec.output()
    info = bagio.bag_info(tmp_path / "bag")
    assert set(info.topics) == {"/heli2/hums/tacho", "/heli2/hums/flight_state"}
    assert info.counts["/heli2/hums/tacho"] == n_tacho
    assert root == []  # nothing under the root namespace


def test_one_ground_station_serves_a_fleet(ros, spawn, tmp_path):
    """fleet: [heli1, heli2]: heli1's runs name moisture, heli2's are healthy; each aircraft
    gets its own verdict on its own topic, its own store key and its own status, and nothing of
    one reaches the other's count."""
    from diagnostic_msgs.msg import DiagnosticArray

    from hums_interfaces.msg import GroundStationVerdict, RunEvidence

    design = _design(tmp_path / "design.json")
    db = tmp_path / "fleet.sqlite"
    verdicts = {ns: _collect(ros, GroundStationVerdict, f"/{ns}/hums/ground_station/verdict",
                             system_topics.qos("verdict")) for ns in ("heli1", "heli2")}
    root = _collect(ros, GroundStationVerdict, system_topics.VERDICT_TOPIC,
                    system_topics.qos("verdict"))
    diags = _collect(ros, DiagnosticArray, "/diagnostics", system_topics.qos("diagnostics"))
    pubs = {ns: ros.node.create_publisher(RunEvidence, f"/{ns}/hums/mmae/run_evidence",
                                          system_topics.qos("latched"))
            for ns in ("heli1", "heli2")}
    gs = spawn(GS, {"db_path": str(db), "design_file": design, "experiment": "e",
                    "fleet": ["heli1", "/heli2"], "diagnostics_period_s": 0.2,
                    "summary_path": str(tmp_path / "gs.json")}, name="gs").wait_ready(90)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(p, 1) for p in pubs.values()], 20)
    sent = {"heli1": [], "heli2": []}
    for k in range(20):  # one run each at a time, until both verdicts are complete
        for ns, run, fault in (("heli1", k, 4), ("heli2", 100 + k, 0)):
            if not (verdicts[ns] and verdicts[ns][-1].complete):
                pubs[ns].publish(_evidence(run, fault))
                sent[ns].append(run)
        ros.spin_until(lambda: all(v and v[-1].runs_counted == len(sent[ns])
                                   for ns, v in verdicts.items()), 20, f"run {k} counted")
        if all(v[-1].complete for v in verdicts.values()):
            break
    ros.spin_for(0.5)
    assert gs.stop() == 0, gs.output()
    v1, v2 = verdicts["heli1"][-1], verdicts["heli2"][-1]
    assert v1.fault_name == "moisture" and v1.verdict_text.startswith("MOISTURE after")
    assert v2.fault_name == "" and v2.verdict_text.startswith("HEALTHY after")
    assert root == []  # no verdict on the root namespace's topic
    s = json.loads((tmp_path / "gs.json").read_text())
    assert sorted(s["fleet"]) == ["/heli1", "/heli2"]
    runs = {ns: {r[1] for r in a["evidence"]} for ns, a in s["fleet"].items()}
    assert runs == {"/heli1": set(sent["heli1"]), "/heli2": set(sent["heli2"])}
    assert {a["aircraft"] for a in s["fleet"].values()} == {"heli1", "heli2"}
    assert s["published"]["/heli1/hums/ground_station/verdict"] >= 2
    names = {st.name for a in diags for st in a.status}
    assert {"hums_ground_station: verdict /heli1", "hums_ground_station: verdict /heli2"} <= names
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fleet", str(db), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = {x["aircraft"]: x for x in json.loads(r.stdout)}
    assert rows["heli1"]["last_verdict"].startswith("MOISTURE after")
    assert rows["heli2"]["last_verdict"].startswith("HEALTHY after")
    assert rows["heli1"]["evidence_runs"] == len(sent["heli1"])
    assert rows["heli2"]["evidence_runs"] == len(sent["heli2"])


def test_fleet_parameter_errors(ros_env, tmp_path):
    """A fleet with the aircraft parameter, or a bad namespace: exit 2 naming the parameter."""
    for params, what in ((["fleet:=['heli1']", "aircraft:=A1"], "'fleet' and 'aircraft'"),
                         (["fleet:=['heli1','/heli1']"], "'fleet'"),
                         (["fleet:=['1bad']"], "'fleet'")):
        args = [sys.executable, "-m", GS, "--ros-args", "-p", "verdict_mode:=n_of_nd",
                "-p", f"db_path:={tmp_path / 'x.sqlite'}"]
        for p in params:
            args += ["-p", p]
        r = subprocess.run(args, env=ros_env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and what in r.stderr, (params, r.stderr)


def test_two_aircraft_fly_at_once_with_one_ground_station(ros, spawn, tmp_path, warm_models):
    """End to end on one domain: truth + MMAE node in /heli1 (lag_damper level 3) and in
    /heli2 (healthy), one ground station for both (n_of_nd, N=2, n_D=1). Each aircraft's
    verdict is its own: heli1 DAMAGE from its own runs, heli2 NO_DAMAGE, and each count holds
    exactly that aircraft's runs."""
    from hums_interfaces.msg import GroundStationVerdict, RevolutionDecision

    runs = 2
    fleet = {"heli1": "lag_damper", "heli2": "none"}
    decisions = {ns: _collect(ros, RevolutionDecision, f"/{ns}/hums/mmae/decision",
                              system_topics.qos("latched")) for ns in fleet}
    verdicts = {ns: _collect(ros, GroundStationVerdict, f"/{ns}/hums/ground_station/verdict",
                             system_topics.qos("verdict")) for ns in fleet}
    gs = spawn(GS, {"db_path": str(tmp_path / "gs.sqlite"), "verdict_mode": "n_of_nd",
                    "n_runs": runs, "n_detect": 1, "fleet": list(fleet),
                    "summary_path": str(tmp_path / "gs.json")}, name="gs")
    mmae, truth = {}, {}
    for ns in fleet:
        mmae[ns] = spawn("hums_mmae.nodes.mmae_node", {
            "min_subscribers": 0, "level": 3, "summary_path": str(tmp_path / f"mmae_{ns}.json")},
            name=f"mmae_{ns}", extra_args=("--ros-args", "-r", f"__ns:=/{ns}"))
    gs.wait_ready(90)
    for ns in fleet:
        mmae[ns].wait_ready(600)
    for k, (ns, fault) in enumerate(fleet.items()):
        # each truth waits for its own MMAE node (min_subscribers 1: the other aircraft's
        # MMAE node is not on its topics)
        truth[ns] = spawn("hums_truth.truth_node", {
            "n_runs": runs, "fault": fault, "level": 3, "real_time_factor": 2.0,
            "min_subscribers": 1, "seed": k, "summary_path": str(tmp_path / f"truth_{ns}.json")},
            name=f"truth_{ns}", extra_args=("--ros-args", "-r", f"__ns:=/{ns}"))
    # heli1's n_of_nd verdict completes at its first detected run (stop-early): wait for every
    # run's final decision too, or a truth stopped after the verdict leaves a run unflown
    ros.spin_until(lambda: all(v and v[-1].complete for v in verdicts.values())
                   and all(sum(d.final for d in decisions[ns]) >= runs for ns in fleet), 300,
                   "both aircraft's verdicts and every run's final decision")
    for ns in fleet:
        assert truth[ns].stop() == 0, truth[ns].output()[-2000:]
    ros.spin_for(0.5)
    for p in (*mmae.values(), gs):
        assert p.stop() == 0, p.output()[-2000:]
    finals = {ns: [d for d in decisions[ns] if d.final] for ns in fleet}
    assert [d.identified_name for d in finals["heli1"]] == ["lag_damper"] * runs, \
        [d.identified_name for d in finals["heli1"]]
    assert [d.identified_name for d in finals["heli2"]] == ["baseline"] * runs
    assert verdicts["heli1"][-1].decision_name == "damage"
    assert verdicts["heli2"][-1].decision_name == "no_damage"
    s = json.loads((tmp_path / "gs.json").read_text())
    for ns in fleet:
        a = s["fleet"][f"/{ns}"]
        # every final decision of its own runs, none of the other's (after a complete verdict
        # a run is stored, not counted: stop_early)
        assert a["counts"]["final decisions [count]"] == runs
        assert [r["identified_name"] for r in a["runs"]] == [d.identified_name
                                                             for d in finals[ns]]
    for ns in fleet:  # each truth's topics under its own namespace
        t = json.loads((tmp_path / f"truth_{ns}.json").read_text())
        assert t["runs"] == runs


def _fake_overlay(root: Path) -> Path:
    """A prefix with lib/hums_mmae/mmae_node, as colcon installs it."""
    exe = root / "lib" / "hums_mmae" / "mmae_node"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    return exe


def test_launcher_starts_installed_executables_and_passes_ros_args(tmp_path):
    """With an overlay on AMENT_PREFIX_PATH the launcher starts lib/<package>/<name>, else
    python -m in this interpreter; the namespace and the user's --ros-args come last."""
    exe = _fake_overlay(tmp_path / "install" / "hums_mmae")
    spec = launcher.NodeSpec("mmae", "hums_mmae.nodes.mmae_node", namespace="/heli1",
                             ros_args=("-r", "hums_mmae:__node:=eco", "-p", "level:=2"))
    env = {"AMENT_PREFIX_PATH": os.pathsep.join([str(tmp_path / "none"),
                                                 str(tmp_path / "install" / "hums_mmae")])}
    cmd, how = launcher.node_command(spec, env)
    assert cmd == [str(exe)] and how == f"installed executable {exe}"
    cmd, how = launcher.node_command(spec, {"AMENT_PREFIX_PATH": sys.prefix})
    assert cmd == [sys.executable, "-P", "-m", "hums_mmae.nodes.mmae_node"]
    assert how.startswith("python -m hums_mmae.nodes.mmae_node")
    # a module that does not exist: the process exits at once, its command line is the point
    p = launcher.Proc(dataclasses_replace(spec, module="hums_mmae.tools.not_a_node"),
                      dict(os.environ), _mkdir(tmp_path / "logs"))
    p.wait(30)
    p.close()
    assert p.cmd[p.cmd.index("--ros-args"):] == [
        "--ros-args", "-r", "__ns:=/heli1", "--ros-args", "-r", "hums_mmae:__node:=eco", "-p",
        "level:=2"]


def dataclasses_replace(spec, **kw):
    import dataclasses

    return dataclasses.replace(spec, **kw)


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_fly_in_a_namespace(tmp_path, domain_id, warm_models):
    """`hums fly --namespace heli1 --ros-args ...`: every node in /heli1, the bag records
    /heli1/hums/..., the launcher's own subscriptions follow (verdict, decisions), no message
    lost; the log says how the nodes were started."""
    from hums_runtime import environment

    out = tmp_path / "flight"
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fly", "--runs", "1", "--rtf", "5",
                        "--out", str(out), "--domain-id", str(domain_id), "--json",
                        "--namespace", "heli1", "--ros-args", "--log-level", "warn"],
                       env=environment.localhost_env(domain_id), capture_output=True, text=True,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    print(f"hums fly --namespace heli1 --runs 1 --rtf 5: {time.monotonic() - t0:.1f} s")
    assert res["namespace"] == "/heli1"
    assert res["verdict"]["runs_counted"] == 1 and len(res["decisions"]) == 5
    assert "[fly] nodes started as python -m modules of" in r.stderr
    assert set(res["started_as"]) == {"recorder", "ground_station", "mmae", "truth"}
    info = bagio.bag_info(out / "bag")
    hums = sorted(t for t in info.topics if t != "/diagnostics")
    assert hums and all(t.startswith("/heli1/hums/") for t in hums), hums
    # every /heli1/hums/ topic recorded as published (under its contract name; /diagnostics,
    # shared by the domain, is test_e2e's)
    lost = {t: n for t, n in res["lost_messages"].items() if t.startswith("/hums/")}
    assert lost == {} and res["topics"]["/hums/mmae/decision"]["recorded"] == 5
    assert res["topics"]["/hums/sensors/tip"]["recorded"] == 5 * 128
    truth_cmd = (out / "logs" / "truth.log").read_text().splitlines()[0]
    assert truth_cmd.endswith("-r __ns:=/heli1 --ros-args --log-level warn")
