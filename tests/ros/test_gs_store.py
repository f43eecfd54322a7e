"""Ground-station store and N-of-n_D rule: design, early verdicts, no double counting, resume."""

import dataclasses
import json

import pytest

from hums_mmae.nodes import ground_station_store as gs


def test_design_from_single_run_and_direct():
    d = gs.make_design(0.05, 0.9, 0.05, 0.95)
    assert (d.n_required, d.n_threshold) == (3, 2)
    assert d.design_p_fa <= 0.05 and d.design_p_d >= 0.95
    direct = gs.make_design(0.05, 0.9, n_required=5, n_threshold=3)
    assert (direct.n_required, direct.n_threshold) == (5, 3)
    assert direct.design_p_fa == pytest.approx(gs.p_tail(5, 3, 0.05))
    with pytest.raises(ValueError):
        gs.make_design(1.5, 0.9)
    with pytest.raises(ValueError):
        gs.make_design(0.5, 0.4)  # p_d <= p_fa: no design


def test_evaluate_early_and_final():
    d = gs.make_design(0.05, 0.9, n_required=5, n_threshold=3)
    assert gs.evaluate(d, 2, 2) == (gs.PENDING, False)
    assert gs.evaluate(d, 3, 3) == (gs.DAMAGE, True)  # early: cannot change any more
    assert gs.evaluate(d, 4, 0) == (gs.NO_DAMAGE, True)  # 0 + 1 remaining < 3
    late = gs.make_design(0.05, 0.9, n_required=5, n_threshold=3, stop_early=False)
    assert gs.evaluate(late, 3, 3) == (gs.DAMAGE, False)
    assert gs.evaluate(late, 5, 3) == (gs.DAMAGE, True)


def test_store_dedup_resume_and_mismatch(tmp_path):
    db = tmp_path / "gs.sqlite"
    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    st = gs.GroundStationStore(db, "exp", d)
    assert st.add_run(100, 0, 2, "lag_damper", True, [0, 0, 1]) == (True, True)
    assert st.add_run(100, 0, 2, "lag_damper", True, [0, 0, 1]) == (False, False)  # duplicate
    assert st.add_run(200, 1, 0, "baseline", False, [1, 0, 0]) == (True, True)
    v = st.verdict()
    assert (v.runs_counted, v.detections, v.decision_name, v.complete) == (2, 1, "pending", False)
    st.close()
    st2 = gs.GroundStationStore(db, "exp", d)  # restart: resumes
    assert st2.resumed and st2.verdict().runs_counted == 2
    assert st2.add_run(200, 1, 0, "baseline", False, [1, 0, 0]) == (False, False)
    assert st2.add_run(300, 2, 2, "lag_damper", True, [0, 0, 1]) == (True, True)
    v = st2.verdict()
    assert (v.runs_counted, v.detections, v.decision_name, v.complete) == (3, 2, "damage", True)
    assert st2.add_run(400, 3, 2, "lag_damper", True, [0, 0, 1]) == (True, False)  # after
    assert st2.verdict().runs_counted == 3 and len(st2.runs()) == 4
    st2.close()
    with pytest.raises(gs.StoreError, match="N=3"):
        gs.GroundStationStore(db, "exp", gs.make_design(0.05, 0.9, n_required=4, n_threshold=2))
    other = gs.GroundStationStore(db, "exp2", d)
    assert other.verdict().runs_counted == 0


def test_read_calibration_formats(tmp_path):
    a = tmp_path / "a.json"
    a.write_text(json.dumps({"p_fa": 0.02, "p_d": 0.85}))
    assert gs.read_calibration(a)[:2] == (0.02, 0.85)
    names = ["baseline", "pitch_link", "lag_damper"]
    cells = {"cells": [
        {"names": names, "true_index": 0, "p_fa": 0.04, "p_d": None},
        {"names": names, "true_index": 1, "p_fa": None, "p_d": 0.7},
        {"names": names, "true_index": 2, "p_fa": None, "p_d": 0.95}]}
    b = tmp_path / "b.json"
    b.write_text(json.dumps(cells))
    assert gs.read_calibration(b)[:2] == (0.04, 0.7)  # conservative: smallest p_d
    assert gs.read_calibration(b, "lag_damper")[:2] == (0.04, 0.95)
    c = tmp_path / "c.json"
    c.write_text(json.dumps({"cells": cells["cells"][:1]}))
    with pytest.raises(ValueError):
        gs.read_calibration(c)


def test_empty_or_foreign_store_file_is_an_error_naming_it(tmp_path):
    """Issue 16: a store truncated to 0 bytes silently started a new experiment."""
    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    db = tmp_path / "gs.sqlite"
    st = gs.GroundStationStore(db, "exp", d)
    st.add_run(100, 0, 2, "lag_damper", True, [0, 0, 1])
    st.close()
    db.write_bytes(b"")  # truncated
    with pytest.raises(gs.StoreError, match=f"{db}.*empty"):
        gs.GroundStationStore(db, "exp", d)
    assert db.stat().st_size == 0  # not touched
    fresh = gs.GroundStationStore(db, "exp", d, new_store=True)  # asked for: a new store
    assert not fresh.resumed and fresh.verdict().runs_counted == 0
    fresh.close()
    text = tmp_path / "notes.txt"
    text.write_text("not a database")
    for new_store in (False, True):
        with pytest.raises(gs.StoreError, match=f"{text}.*not a SQLite"):
            gs.GroundStationStore(text, "exp", d, new_store=new_store)
    assert text.read_text() == "not a database"
    import sqlite3

    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE songs (title TEXT)")
    con.commit()
    con.close()
    with pytest.raises(gs.StoreError, match=f"{other}.*another program"):
        gs.GroundStationStore(other, "exp", d)


def test_store_carries_schema_version_and_identity(tmp_path):
    import sqlite3

    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    db = tmp_path / "gs.sqlite"
    st = gs.GroundStationStore(db, "exp", d)
    exp_id, store_id = st.experiment_id, st.store_id
    other = gs.GroundStationStore(tmp_path / "b.sqlite", "exp", d)
    assert exp_id != other.experiment_id and store_id != other.store_id
    st.close()
    meta = dict(sqlite3.connect(db).execute("SELECT key, value FROM store_meta"))
    assert meta["schema_version"] == str(gs.SCHEMA_VERSION) and meta["store_id"] == store_id
    again = gs.GroundStationStore(db, "exp", d)
    assert again.resumed and (again.experiment_id, again.store_id) == (exp_id, store_id)
    again.close()
    con = sqlite3.connect(db)
    con.execute("UPDATE store_meta SET value = '99' WHERE key = 'schema_version'")
    con.commit()
    con.close()
    with pytest.raises(gs.StoreError, match="schema version 99"):
        gs.GroundStationStore(db, "exp", d)


def test_schema_1_store_is_upgraded_in_place(tmp_path):
    import sqlite3

    db = tmp_path / "old.sqlite"
    con = sqlite3.connect(db)
    con.executescript("""
    CREATE TABLE experiments (name TEXT PRIMARY KEY, created_ns INTEGER NOT NULL,
        n_required INTEGER NOT NULL, n_threshold INTEGER NOT NULL, p_fa REAL NOT NULL,
        p_d REAL NOT NULL, design_p_fa REAL NOT NULL, design_p_d REAL NOT NULL, target_p_fa REAL,
        target_p_d REAL, source TEXT NOT NULL, stop_early INTEGER NOT NULL);
    CREATE TABLE runs (experiment TEXT NOT NULL, stamp_ns INTEGER NOT NULL, run INTEGER NOT NULL,
        identified_index INTEGER NOT NULL, identified_name TEXT NOT NULL,
        detected INTEGER NOT NULL, fitness TEXT NOT NULL, counted INTEGER NOT NULL,
        received_ns INTEGER NOT NULL, PRIMARY KEY (experiment, stamp_ns, run));
    INSERT INTO experiments VALUES ('exp', 1, 3, 2, 0.05, 0.9, 0.01, 0.97, 0.05, 0.95, 'p', 1);
    INSERT INTO runs VALUES ('exp', 100, 0, 2, 'lag_damper', 1, '[0,0,1]', 1, 5);
    """)
    con.close()
    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    st = gs.GroundStationStore(db, "exp", d)
    assert st.resumed and st.verdict().runs_counted == 1 and st.experiment_id


def _open_at_once(path, tail, barrier, out):
    d = gs.make_design(0.05, 0.9, n_required=10, n_threshold=3)
    barrier.wait()
    try:
        s = gs.GroundStationStore(path, "exp", d, aircraft=tail)
        out.put(("ok", tail, s.store_id, s.resumed))
        s.close()
    except Exception as e:  # noqa: BLE001 - what the race gave, reported by the test
        out.put(("error", tail, f"{type(e).__name__}: {e}", None))


def test_ground_stations_opening_a_new_store_file_at_once(tmp_path):
    """Three ground stations (three aircraft, or the same one twice) start together on one store
    file that does not exist yet: each opens the one store (one store_id), none sees the file
    half-made (before the fix one of them failed with "empty (0 bytes)" in 30 of 30 tries)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    for i in range(12):
        path = tmp_path / f"s{i}.sqlite"
        tails = ("A1", "B2", "C3") if i % 2 else ("A1", "A1", "B2")
        barrier, out = ctx.Barrier(len(tails)), ctx.Queue()
        procs = [ctx.Process(target=_open_at_once, args=(path, t, barrier, out)) for t in tails]
        for p in procs:
            p.start()
        for p in procs:
            p.join(60)
        got = [out.get(timeout=10) for _ in procs]
        assert all(g[0] == "ok" for g in got), got
        assert len({g[2] for g in got}) == 1, got            # one store
        if i % 2 == 0:                                       # A1 twice: one made it
            assert sorted(g[3] for g in got if g[1] == "A1") == [False, True], got
        left = sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(f".s{i}."))
        assert not left, left                                # no temporary file left behind
        d = gs.make_design(0.05, 0.9, n_required=10, n_threshold=3)
        st = gs.GroundStationStore(path, "exp", d, aircraft="B2")
        assert st.resumed
        st.close()


def test_severity_and_onset_rows_are_kept_once(tmp_path):
    d = gs.make_design(0.05, 0.9, n_required=3, n_threshold=2)
    st = gs.GroundStationStore(tmp_path / "s.sqlite", "exp", d, aircraft="A1")
    row = gs.SeverityRow(10, 0, "pitch_link", "f1", None, 4.5, True, 0.12, 0.02,
                         (0.0, 0.1, 0.2), (-3.0, -0.5, -1.0), 0, 640)
    assert st.add_severity(row) and not st.add_severity(row)
    assert st.add_severity(dataclasses.replace(row, fault="moisture", flight_hours=12.5))
    got = {r.fault: r for r in st.severity()}
    assert got["pitch_link"] == row and got["moisture"].flight_hours == 12.5 and len(got) == 2
    assert st.add_onset(10, 0, "pitch_link", 2, 9, 3, [0.0, 4.0], 384)
    assert not st.add_onset(10, 0, "pitch_link", 2, 9, 3, [0.0, 4.0], 384)
    on = st.onsets()[(10, 0)]
    assert (on.hypothesis, on.onset_revolution, on.log_likelihood_ratios) == \
        ("pitch_link", 2, (0.0, 4.0))
    st.close()
    other = gs.GroundStationStore(tmp_path / "s.sqlite", "exp", d, aircraft="B2")
    assert other.severity() == [] and other.onsets() == {}     # keyed by aircraft
    other.close()
