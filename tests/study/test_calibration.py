"""Calibrated baseline on the rotor (issue 14): the ideal truth needs no calibration and the
calibrated bank decides like the nominal one; damaged runs among the healthy ones are flagged;
a calibration for another bank is rejected; `hums calibrate` bad input writes nothing."""
import dataclasses
import json

import numpy as np
import pytest

from hums_mmae import cli
from hums_mmae.core.bank_setup import BankSetup
from hums_mmae.core.calibration import Calibration, CalibrationMismatchError
from hums_mmae.core.decisions import single_run_decision
from hums_mmae.core.errors import ParameterError
from hums_mmae.study.rigid import sensor_set
from hums_mmae.tools.calibrate import calibrate_runs, simulated_runs
from hums_truth.fidelity import truth_spec
from hums_truth.rigid.faults import CASE3_SEVERITY, Fault
from hums_truth.rigid.truth import simulate_truth

N = 128


@pytest.fixture(scope='module')
def hub_setup():
    return BankSetup(sensor_set('hub', None), level=None, severities=CASE3_SEVERITY)


@pytest.fixture(scope='module')
def ideal_calibration(hub_setup, tmp_path_factory):
    z, prov = simulated_runs(hub_setup, truth_spec('ideal'), 0, 10, seed=321)
    cal = calibrate_runs(hub_setup, z, prov, harmonics=8)
    return cal, cal.save(tmp_path_factory.mktemp('cal') / 'hub_ideal.json')


def test_ideal_truth_calibration_keeps_the_model(ideal_calibration):
    cal, _ = ideal_calibration
    # the ideal truth is the filters' model: its innovations are already white, unit variance
    assert (cal.process_noise_scale, cal.measurement_noise_scale) == (1.0, 1.0)
    assert cal.outliers == []
    w = cal.whiteness['calibrated']
    assert abs(w['nis_mean'] - 1.0) < 0.05 and w['lag1_max_abs'] < 0.05
    # the correction is noise only: of the order of its standard error, far below sigma
    s = cal.summary()
    assert s['correction_rms_over_sigma'] < 3 * s['baseline_se_rms_over_sigma'] < 0.3


def test_ideal_truth_calibrated_bank_decides_like_the_nominal(hub_setup, ideal_calibration):
    _, path = ideal_calibration
    calibrated = dataclasses.replace(hub_setup, calibration_path=str(path))
    params = hub_setup.params()
    z = np.concatenate([
        simulate_truth(params, f, hub_setup.sensors, n_runs=20, n_revs=5, samples_per_rev=N,
                       seed=654).z
        for f in (None, Fault('lag_damper', severity=CASE3_SEVERITY['lag_damper']))])
    d0 = single_run_decision(hub_setup.bank().run(z).prob, N).identified
    d1 = single_run_decision(calibrated.bank().run(z).prob, N).identified
    assert np.mean(d0 == d1) >= 0.9
    truth = np.repeat([0, hub_setup.names.index('lag_damper')], 20)
    assert abs(np.mean(d0 == truth) - np.mean(d1 == truth)) <= 0.1


def test_damaged_runs_among_the_healthy_ones_are_flagged(hub_setup):
    params = hub_setup.params()
    healthy = simulate_truth(params, None, hub_setup.sensors, n_runs=12, n_revs=5,
                             samples_per_rev=N, seed=11).z
    damaged = simulate_truth(params, Fault('moisture', level=3), hub_setup.sensors, n_runs=2,
                             n_revs=5, samples_per_rev=N, seed=12).z
    z = np.concatenate([healthy[:5], damaged, healthy[5:]])
    cal = calibrate_runs(hub_setup, z, {'source': 'test'}, harmonics=8, fit_noise=False)
    assert cal.outliers == [5, 6]
    assert cal.provenance['runs_used'] == 12


def test_a_calibration_for_another_bank_is_rejected(hub_setup, ideal_calibration, tmp_path):
    _, path = ideal_calibration
    for other, what in ((BankSetup(sensor_set('accel', None), level=None,
                                   severities=CASE3_SEVERITY), 'channels'),
                        (dataclasses.replace(hub_setup, sensors=sensor_set('hub', 2000.0)),
                         'other sensors'),
                        (dataclasses.replace(hub_setup, samples_per_rev=64), 'samples per rev')):
        with pytest.raises(CalibrationMismatchError, match=what):
            dataclasses.replace(other, calibration_path=str(path)).calibration()
    # another rotor: the rotor parameters' hash differs
    doc = json.loads(path.read_text())
    doc['rotor_params_hash'] = '0' * 16
    other_rotor = tmp_path / 'other_rotor.json'
    other_rotor.write_text(json.dumps(doc))
    with pytest.raises(CalibrationMismatchError, match='different rotor'):
        dataclasses.replace(hub_setup, calibration_path=str(other_rotor)).calibration()


def test_calibrate_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys):
    out = tmp_path / 'cal.json'
    # too few complete runs
    code = cli.main(['calibrate', '--simulate', '--runs', '2', '--min-runs', '3',
                     '--sensors', 'hub', '--out', str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and 'at least 3 needed' in err and len(err.splitlines()) == 1
    assert not out.exists()
    # a bag without a tacho (an empty directory is no bag: also one line)
    bag = tmp_path / 'bag'
    bag.mkdir()
    code = cli.main(['calibrate', str(bag), '--sensors', 'hub', '--out', str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(bag) in err
    assert not out.exists()
    # neither bags nor --simulate
    assert cli.main(['calibrate', '--out', str(out)]) == 2
    assert 'no healthy flights' in capsys.readouterr().err
    assert not out.exists()


def test_run_with_a_mismatched_calibration_is_one_line(ideal_calibration, capsys):
    _, path = ideal_calibration
    code = cli.main(['run', '--sensors', 'accel', '--hypotheses', 'case3', '--fault', 'none',
                     '--calibration', str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and 'channels' in err


def test_calibration_file_records_its_provenance(ideal_calibration):
    cal, path = ideal_calibration
    back = Calibration.load(path)
    p = back.provenance
    assert (p['source'], p['truth_fidelity'], p['aircraft'], p['seed'], p['runs']) == \
        ('simulated', 'ideal', 0, 321, 10)
    assert back.channels == tuple(sensor_set('hub', None).channels)
    assert back.samples_per_rev == N and back.harmonics == 8 and back.version == 2


def test_fly_calibration_feeds_the_bank_and_the_ground_station(ideal_calibration, tmp_path):
    """`hums fly --calibration`: a hums-calibration file goes to the MMAE node, and its
    Monte-Carlo cells (if any) design the ground station; any other JSON only the latter."""
    from hums_mmae.nodes import ground_station_store as gs
    from hums_mmae.tools import fly
    split = fly.load_launch_script().calibration_files
    cal, path = ideal_calibration
    assert split(str(path)) == (str(path), '')          # no Monte-Carlo figures in it
    with pytest.raises(ValueError, match='without Monte-Carlo'):
        gs.read_calibration(path)
    cells = {'none': {'names': ['baseline', 'lag_damper'], 'true_index': 0, 'p_fa': 0.1},
             'lag_damper': {'names': ['baseline', 'lag_damper'], 'true_index': 1, 'p_d': 0.8}}
    with_mc = dataclasses.replace(cal, monte_carlo={'description': 'test', 'cells': cells})
    mc_path = with_mc.save(tmp_path / 'with_mc.json')
    assert split(str(mc_path)) == (str(mc_path), str(mc_path))
    p_fa, p_d, source = gs.read_calibration(mc_path)
    assert (p_fa, p_d) == (0.1, 0.8) and 'calibrated bank' in source
    plain = tmp_path / 'mc.json'
    plain.write_text(json.dumps({'p_fa': 0.02, 'p_d': 0.9}))
    assert split(str(plain)) == ('', str(plain))
    assert split('') == ('', '')


def test_calibrate_refuses_a_damaged_recorded_flight(tmp_path, capsys):
    """bags/sample_flight flew the lag-damper fault: not a healthy flight, nothing written."""
    from pathlib import Path
    sample = Path(__file__).resolve().parents[2] / 'bags' / 'sample_flight'
    out = tmp_path / 'cal.json'
    code = cli.main(['calibrate', str(sample), '--sensors', 'tip', '--out', str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert 'healthy flights' in err and 'lag' in err
    assert not out.exists()


def test_fly_rejects_a_calibration_for_another_bank_before_launch(ideal_calibration):
    from hums_mmae.tools import fly
    from hums_mmae.tools.launcher import NodeSpec
    script = fly.load_launch_script()
    _, path = ideal_calibration
    tip = NodeSpec('mmae', 'hums_mmae.nodes.mmae_node', {'sensors': ['tip'],
                                                          'calibration_path': str(path)})
    with pytest.raises(script.LaunchError, match='--calibration: .*channels'):
        script.check_calibration(tip)
    hub = NodeSpec('mmae', 'hums_mmae.nodes.mmae_node', {'sensors': ['hub'], 'hypotheses': 'case3',
                                                          'calibration_path': str(path)})
    script.check_calibration(hub)       # the bank it was made for: no error


def test_a_calibration_is_for_the_known_inputs_it_was_made_with(hub_setup, tmp_path):
    """A bank taking the measured rotor speed (E16) is calibrated with its inputs, and a bank
    with other inputs refuses that calibration (its noise scales whiten another filter)."""
    with_speed = dataclasses.replace(hub_setup, known_inputs='rotor_speed')
    z, u, prov = simulated_runs(with_speed, truth_spec('rotor_speed'), 3, 6, seed=11,
                                with_inputs=True)
    assert u.shape == z.shape[:2] + (2,) and np.isfinite(u).all()
    cal = calibrate_runs(with_speed, z, prov, harmonics=8, fit_noise=False, u=u)
    assert cal.provenance['known_inputs'] == 'rotor_speed'
    path = cal.save(tmp_path / 'speed.json')
    assert dataclasses.replace(with_speed, calibration_path=str(path)).calibration() is not None
    with pytest.raises(CalibrationMismatchError, match='known inputs'):
        dataclasses.replace(hub_setup, calibration_path=str(path)).calibration()
    with pytest.raises(ParameterError, match='known inputs'):    # the bank needs its inputs
        calibrate_runs(with_speed, z, prov, harmonics=8, fit_noise=False)
