"""Regime-aware baselines on the rotor (issue 27 item 3): `hums calibrate --simulate --regimes
flight_state` learns one baseline per flight regime of an aircraft's healthy runs, grouped by
their measured flight state; a study cell filters each run with its regime's bank, and flags
(never decides) a run whose measured flight state lies in no calibrated regime."""
import dataclasses
import json

import numpy as np
import pytest

from hums_mmae import cli
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration, CalibrationMismatchError, CalibrationSet
from hums_mmae.core.regimes import NO_BASELINE, FlightState
from hums_mmae.study.rigid import sensor_set, study_cell
from hums_mmae.tools.calibrate import calibrate_by_flight_state
from hums_truth.rigid.faults import CASE3_SEVERITY

# the flight conditions and the installed sensors' errors only: three trims of the aircraft,
# each run's flight state measured with its errors (cheap: each flight one batch)
TRUTH = 'flight_condition,sensors'
AIRCRAFT = 0   # conditions (143.7 kt, 4152 kg), (136.6, 4233), (137.4, 4169): two regimes a HUMS can tell apart


@pytest.fixture(scope='module')
def hub_setup():
    return BankSetup(sensor_set('hub', None), level=None, severities=CASE3_SEVERITY)


@pytest.fixture(scope='module')
def regime_calibration(hub_setup, tmp_path_factory):
    cal_set = calibrate_by_flight_state(hub_setup, truth=TRUTH, aircraft=AIRCRAFT, runs=12,
                                        seed=77, harmonics=8, min_runs=2, fit_noise=False)
    return cal_set, cal_set.save(tmp_path_factory.mktemp('regimes') / 'hub_regimes.json')


def test_one_baseline_per_measured_flight_condition(regime_calibration, hub_setup):
    cal_set, path = regime_calibration
    back = CalibrationSet.load(path)
    assert len(back.calibrations) >= 2               # the aircraft's conditions told apart
    seen = []
    for cal in back.calibrations:
        p = cal.provenance
        seen += p['truth_flight_conditions']
        assert cal.regime.contains(FlightState(p['measured_airspeed_kt_mean'],
                                               p['measured_gross_weight_kg_mean']))
        assert p['runs_used'] == len(p['regime_runs'])
    assert sorted(seen) == [0, 1, 2]                 # every flight condition has its baseline
    # the baselines differ by the flight condition's own periodic output
    b = [c.baseline for c in back.calibrations]
    assert np.max(np.abs(b[0] - b[-1]) / hub_setup.sensors.sigma) > 0.1
    # one baseline per bank: the regime is named, or the file is refused
    with pytest.raises(CalibrationMismatchError, match='flight regimes'):
        dataclasses.replace(hub_setup, calibration_path=str(path)).bank()
    with pytest.raises(CalibrationMismatchError, match='flight regimes'):
        Calibration.load(path)
    named = dataclasses.replace(hub_setup, calibration_path=str(path), regime=back.regime_names[0])
    np.testing.assert_array_equal(named.calibration().baseline, b[0])
    chosen, sel = dataclasses.replace(hub_setup, calibration_path=str(path)).select_regime(
        FlightState(back.calibrations[-1].provenance['measured_airspeed_kt_mean'],
                    back.calibrations[-1].provenance['measured_gross_weight_kg_mean']))
    assert sel.found and chosen.regime == back.regime_names[-1]


def test_cell_decides_each_run_in_its_regime_and_flags_the_rest(regime_calibration, hub_setup,
                                                                tmp_path):
    cal_set, path = regime_calibration
    calibrated = dataclasses.replace(hub_setup, calibration_path=str(path))
    cell = study_cell(calibrated, 'none', runs=9, batch=9, min_runs=9, seed=5, truth=TRUTH,
                      aircraft=AIRCRAFT)
    assert cell['flagged_runs'] == 0 and cell['n_runs'] == 9 and cell['p_fa'] is not None
    assert sum(cell['runs_per_regime']) == 9
    # a calibration that never flew the aircraft's last regime: its runs are flagged, with the
    # reason, and count neither as false alarms nor as healthy decisions
    partial = CalibrationSet(cal_set.calibrations[:-1]).save(tmp_path / 'partial.json')
    cell = study_cell(dataclasses.replace(hub_setup, calibration_path=str(partial)), 'none',
                      runs=9, batch=9, min_runs=9, seed=5, truth=TRUTH, aircraft=AIRCRAFT)
    assert cell['flagged_runs'] >= 1 and cell['flags'] == [NO_BASELINE]
    assert cell['n_runs'] + cell['flagged_runs'] == 9
    assert 'outside every calibrated regime' in cell['flag_reasons'][0]
    assert sum(cell['identified_counts']) == cell['n_runs']


def test_cli_writes_a_file_of_regimes(tmp_path, capsys):
    out = tmp_path / 'cal.json'
    code = cli.main(['calibrate', '--simulate', '--truth', TRUTH, '--aircraft', str(AIRCRAFT),
                     '--runs', '9', '--sensors', 'hub', '--hypotheses', 'case3', '--min-runs', '2',
                     '--no-noise-fit', '--regimes', 'flight_state', '--out', str(out), '--json'])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    doc = json.loads(out.read_text())
    assert doc['version'] == 2 and len(doc['regimes']) == len(summary['regimes']) >= 2
    # recorded flights cannot be grouped yet: one line, exit 2, nothing written
    code = cli.main(['calibrate', 'bags/sample_flight', '--sensors', 'hub', '--regimes',
                     'flight_state', '--out', str(tmp_path / 'rec.json')])
    assert code == 2 and not (tmp_path / 'rec.json').exists()
    assert 'only with --simulate' in capsys.readouterr().err


def test_a_warm_start_bank_is_calibrated_per_regime_with_its_runs_histories(hub_setup):
    """A bank with the warm start (E30, the rotor speed a known input) gets each regime's runs'
    pre-run histories (tools/calibrate.calibrate_record_by_flight_state): its regime calibration
    is made (without them it was a CalibrationError) and records the start it was learnt with."""
    setup = dataclasses.replace(hub_setup, known_inputs='rotor_speed', warm_start_revs=2)
    cal_set = calibrate_by_flight_state(setup, truth='flight_condition,sensors,rotor_speed',
                                        aircraft=AIRCRAFT, runs=12, seed=78, harmonics=8,
                                        min_runs=2, fit_noise=False)
    assert len(cal_set.calibrations) >= 2
    for cal in cal_set.calibrations:
        assert cal.provenance['warm_start_revs'] == 2
        assert cal.provenance['runs_used'] == len(cal.provenance['regime_runs'])
