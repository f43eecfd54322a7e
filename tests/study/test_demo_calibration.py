"""The calibration shipped for `make demo` (hums fly --demo) stays in step with the code: it is
found through the ament index, fits the demo's bank (the disturbance-aware one: known inputs and
gust states), sizes a feasible N-of-n_D test, and the command in calibrations/README.md
regenerates it (same baseline, noise scales, gust and Monte-Carlo figures)."""

import shlex
import subprocess
import sys

import numpy as np
import pytest

from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration, CalibrationMismatchError
from hums_mmae.nodes import ground_station_store
from hums_mmae.study.rigid import sensor_set
from hums_mmae.tools.options import DEMO
from hums_runtime import environment

README = environment.package_share("hums_mmae") / "calibrations" / "README.md"


def _shipped():
    return environment.resolve_package_uri(DEMO["calibration"])


def _regenerate_command() -> list:
    line = next(x.strip() for x in README.read_text().splitlines()
                if x.strip().startswith(".venv/bin/hums calibrate"))
    return shlex.split(line)


def test_the_shipped_calibration_fits_the_demo_bank_and_sizes_a_test():
    path = _shipped()
    cal = Calibration.load(path)
    prov = cal.provenance
    assert (prov["truth_fidelity"], prov["aircraft"]) == (DEMO["truth"], DEMO["aircraft"])
    assert list(cal.sensors) == DEMO["sensors"]
    # the demo's bank is the disturbance-aware one (E16 inputs, E18 gust states): the file is
    # made for it, with the gust learnt, and refused by the blind bank
    assert (prov["known_inputs"], prov["gust_model"]) == (DEMO["known_inputs"], DEMO["gust_model"])
    demo_bank = BankSetup(sensor_set(",".join(DEMO["sensors"]), None), level=3,
                          calibration_path=path, known_inputs=DEMO["known_inputs"],
                          gust_model=DEMO["gust_model"])
    demo_bank.gust(demo_bank.calibration())   # raises if it is another bank's or has no gust
    with pytest.raises(CalibrationMismatchError, match="known inputs"):
        BankSetup(demo_bank.sensors, level=3, calibration_path=path).calibration()
    p_fa, p_d, source = ground_station_store.read_calibration(path, DEMO["design_fault"])
    assert "Monte Carlo of the calibrated bank" in source
    d = ground_station_store.make_design(p_fa, p_d)
    from hums_truth.params import RotorParams
    run_s = 5 * 2 * np.pi / RotorParams.load(None).rotor_speed   # 5 revolutions a run
    assert d.n_required * run_s < 60   # a demo of well under a minute of flight at 1x


def test_a_package_uri_resolves_or_says_what_is_missing():
    assert environment.resolve_package_uri("/some/file.json") == "/some/file.json"
    with pytest.raises(FileNotFoundError, match="no file"):
        environment.resolve_package_uri("package://hums_mmae/calibrations/none.json")
    with pytest.raises(FileNotFoundError, match="package://<package>/<path>"):
        environment.resolve_package_uri("package://hums_mmae")


def test_the_readme_command_regenerates_the_shipped_calibration(tmp_path):
    cmd = _regenerate_command()
    out = cmd.index("--out")
    cmd[out + 1] = str(tmp_path / "cal.json")
    r = subprocess.run([sys.executable, "-m", "hums_mmae.cli", *cmd[1:]], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    # compared as calibrations: the shipped file may be of an older file version (1: one
    # baseline at the top level) than the one the command writes (2: a list of regimes)
    new, old = (Calibration.load(p) for p in (tmp_path / "cal.json", _shipped()))
    hint = f"out of step with the code: regenerate it with\n    {' '.join(_regenerate_command())}"
    for key in ("channels", "sensors", "samples_per_rev", "rotor_params_hash", "harmonics",
                "outliers", "regime"):
        assert getattr(new, key) == getattr(old, key), f"{key}: {hint}"
    for key in ("baseline", "baseline_se", "nominal_baseline"):
        np.testing.assert_allclose(getattr(new, key), getattr(old, key), rtol=1e-7,
                                   atol=1e-9 * np.abs(getattr(old, key)).max(),
                                   err_msg=f"{key}: {hint}")
    for key in ("process_noise_scale", "measurement_noise_scale"):
        assert getattr(new, key) == pytest.approx(getattr(old, key), rel=1e-7), f"{key}: {hint}"
    for key in ("sigma_w_m_s", "length_m"):   # the gust learnt (E18)
        assert new.gust[key] == pytest.approx(old.gust[key], rel=1e-9), f"gust {key}: {hint}"
    cells = lambda d: {k: (v.get("p_fa"), v.get("p_d"), v.get("p_i"))  # noqa: E731
                       for k, v in d.monte_carlo["cells"].items()}
    assert cells(new) == cells(old), hint


def test_the_shipped_verdict_design_is_the_demo_banks():
    """The demo's sequential verdict (issue 30) reads calibrations/demo_aircraft1_hub.verdict.json:
    learnt by `hums study sequential --banks demo` (the README's command) on the demo's bank, one
    Gaussian class per hypothesis (E20), for the ground station's 5-revolution runs, and it names
    a moisture run of its own classes' means at once."""
    from hums_mmae.core.sequential import SequentialTest, VerdictDesign

    d = VerdictDesign.load(environment.resolve_package_uri(DEMO["verdict_design"]))
    setup = BankSetup(sensor_set(",".join(DEMO["sensors"]), None), level=3)
    assert d.names == list(setup.names) and d.revs_per_run == 5
    assert set(d.classes) == set(setup.names) and "aircraft 1" in d.source
    assert all(c.n_runs >= 100 for c in d.classes.values())
    mean = np.concatenate([[0.0], d.classes[DEMO["fault"]].mean])
    assert SequentialTest(d, 0.01, 0.01).update(mean).outcome == DEMO["fault"]
    # the current design format: the cross-fitted log ratios of E34 for every class
    assert d.threshold_folds == 5 and set(d.cross_fitted) == set(setup.names)
    assert "E34" in d.thresholds(0.01, 0.01, 100)[2]
    cmd = next(x.strip() for x in README.read_text().splitlines()
               if x.strip().startswith(".venv/bin/hums study sequential"))
    assert "--banks demo" in cmd
