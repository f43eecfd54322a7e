"""Ground-station store and N-of-n_D rule: design, early verdicts, no double counting, resume."""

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
