"""The ground-station store on PostgreSQL (issue 30.3, a fleet server): the test starts its own
server (the system's PostgreSQL 15 binaries, run as the `postgres` user, which it must be: the
server refuses root) on a private socket directory and port, trust authentication on that
socket only, no TCP; two ground-station processes on two aircraft (tail numbers) write one
database at once: each its own verdict, every run once, nothing lost; a restart resumes;
`hums fleet URL` lists both. Skipped where the binaries, the user or psycopg are missing."""

import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hums_runtime import discovery, system_topics

pytestmark = pytest.mark.ros
PG_BIN = Path("/usr/lib/postgresql/15/bin")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def pg_url():
    pytest.importorskip("psycopg")
    if not (PG_BIN / "initdb").exists():
        pytest.skip("no PostgreSQL 15 binaries")
    try:
        pw = pwd.getpwnam("postgres")
    except KeyError:
        pytest.skip("no postgres user")
    import tempfile
    # its own directory under /tmp: pytest's tmp tree is 0700 root, which the server cannot enter
    top = Path(tempfile.mkdtemp(prefix="hums-pg-"))
    top.chmod(0o755)
    data, sock = top / "data", top / "sock"
    for d in (data, sock):
        d.mkdir()
        os.chown(d, pw.pw_uid, pw.pw_gid)
    port = _free_port()
    as_pg = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    subprocess.run(as_pg + [str(PG_BIN / "initdb"), "-D", str(data), "-A", "trust", "-U",
                            "postgres", "--no-sync"], check=True, capture_output=True,
                   timeout=120, cwd=top)
    log = top / "server.log"
    subprocess.run(["touch", str(log)], check=True)
    os.chown(log, pw.pw_uid, pw.pw_gid)
    subprocess.run(as_pg + [str(PG_BIN / "pg_ctl"), "-D", str(data), "-l", str(log), "-w",
                            "-o", f"-k {sock} -p {port} -c listen_addresses='' -c fsync=off",
                            "start"], check=True, capture_output=True, timeout=120)
    try:
        subprocess.run(as_pg + [str(PG_BIN / "createdb"), "-h", str(sock), "-p", str(port),
                                "-U", "postgres", "hums"], check=True, capture_output=True,
                       timeout=60)
        yield f"postgresql://postgres@/hums?host={sock}&port={port}"
    finally:
        subprocess.run(as_pg + [str(PG_BIN / "pg_ctl"), "-D", str(data), "-m", "fast", "-w",
                                "stop"], capture_output=True, timeout=120)
        shutil.rmtree(top, ignore_errors=True)


def test_two_aircraft_write_one_postgres_store(ros, spawn, tmp_path, pg_url):
    from hums_interfaces.msg import RunEvidence

    sys.path.insert(0, str(Path(__file__).parent))
    from test_gs_sequential import _design, _evidence  # the same synthetic design

    design = _design(tmp_path / "design.json")
    pub = ros.node.create_publisher(RunEvidence, system_topics.EVIDENCE_TOPIC,
                                    system_topics.qos("latched"))

    def start(tail, name):
        return spawn("hums_mmae.nodes.ground_station_node", {
            "db_path": pg_url, "design_file": design, "aircraft": tail, "experiment": "e",
            "summary_path": str(tmp_path / f"{tail}.json")}, name=name)
    gs = [start("A1", "a1"), start("B2", "b2")]   # both at once: the schema under a lock
    for g in gs:
        g.wait_ready(90)
    assert discovery.wait_for_matched(ros.node, ros.executor, [(pub, 2)], 20)
    pub.publish(_evidence(0, 4))
    ros.spin_for(2.0)
    gs[0].stop(signal.SIGKILL)   # A1 crashes; B2 goes on
    for k in range(1, 6):
        pub.publish(_evidence(k, 4))
    ros.spin_for(2.0)
    gs[0] = start("A1", "a1b").wait_ready(90)   # resumes from the database
    ros.spin_for(3.0)
    for g in gs:
        assert g.stop() == 0
    for tail in ("A1", "B2"):
        s = json.loads((tmp_path / f"{tail}.json").read_text())
        assert s["aircraft"] == tail and s["verdict"]["fault"] == "moisture", s["verdict"]
        runs = [r[1] for r in s["evidence"]]
        assert runs == list(range(6)), runs   # every run once, none lost
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", "fleet", pg_url, "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [(x["aircraft"], x["evidence_runs"]) for x in rows] == [("A1", 6), ("B2", 6)]
    assert all(x["last_verdict"].startswith("MOISTURE after") for x in rows)
    time.sleep(0)


def test_severity_and_onset_rows_on_postgres(pg_url):
    """The trend's and the onset's tables (issues 31, 32) on PostgreSQL: the same rows and
    no-double-counting rule as SQLite's, keyed by aircraft."""
    from hums_mmae.nodes import ground_station_store as gs
    from hums_mmae.nodes.ground_station_pg import PostgresStore

    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    st = PostgresStore(pg_url, "trend", d, aircraft="A1")
    row = gs.SeverityRow(10, 0, "pitch_link", "f1", None, 4.5, True, 0.12, 0.02,
                         (0.0, 0.1, 0.2), (-3.0, -0.5, -1.0), 0, 640)
    assert st.add_severity(row) and not st.add_severity(row)
    assert st.add_severity(gs.SeverityRow(11, 1, "pitch_link", "f1", 7.25, 9.0, True, 0.1,
                                          0.02, (0.0, 0.1, 0.2), (-1.0, 0.0, -2.0), 128, 512))
    got = st.severity()
    assert got[0] == row and got[1].flight_hours == 7.25 and got[1].first_sample == 128
    assert st.add_onset(11, 1, "pitch_link", 1, 5, 2, [0.0, 3.5], 512)
    assert not st.add_onset(11, 1, "pitch_link", 1, 5, 2, [0.0, 3.5], 512)
    assert st.onsets()[(11, 1)].log_likelihood_ratios == (0.0, 3.5)
    st.close()
    other = PostgresStore(pg_url, "trend", d, aircraft="B2")
    assert other.severity() == [] and other.onsets() == {}
    other.close()
