"""`hums model mismatch`: the model error of the truth against the filters' model (issue 13)."""
import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.cli import main

CHANNEL_KEYS = {'model_error_over_sigma', 'periodic_error_over_sigma', 'varying_error_over_sigma',
                'vs_filter_over_sigma', 'signature_over_sigma', 'model_error_over_signature'}
FAULTS = {'pitch_link', 'lag_damper', 'pitch_bearing', 'moisture'}  # the case-3 bank


@pytest.fixture(scope='module')
def mismatch(tmp_path_factory):
    out = tmp_path_factory.mktemp('mismatch')
    reports = {}
    for truth in ('ideal', 'realistic'):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(['model', 'mismatch', '--sensors', 'hub', '--truth', truth, '--runs', '2',
                       '--aircraft', '1', '--out', str(out), '--json', '--healthy-runs', '8'])
        assert rc == 0
        reports[truth] = json.loads(buf.getvalue())['hub']
    return reports


def test_json_has_the_documented_keys(mismatch):
    for r in mismatch.values():
        assert {'sensors', 'truth', 'aircraft', 'runs', 'noise_sigma', 'channels', 'summary',
                'figure', 'separability'} <= set(r)
        assert r['sensors'] == 'hub' and r['aircraft'] == 1 and r['runs'] == 2
        assert list(r['channels']) == ['hub_fx', 'hub_fy', 'hub_fz', 'hub_mx', 'hub_my', 'hub_mz']
        for ch in r['channels'].values():
            assert set(ch) == CHANNEL_KEYS
            assert set(ch['signature_over_sigma']) == FAULTS
            assert set(ch['vs_filter_over_sigma']) == FAULTS | {'baseline'}


def test_ideal_truth_is_the_filters_model(mismatch):
    r = mismatch['ideal']
    for name, ch in r['channels'].items():
        assert ch['model_error_over_sigma'] < 1e-6, name
        # the truth is the baseline filter's output, so its error against a fault's filter
        # is that fault's signature
        for f in FAULTS:
            assert ch['vs_filter_over_sigma'][f] == pytest.approx(ch['signature_over_sigma'][f],
                                                                  rel=1e-6, abs=1e-9)


def test_realistic_truth_has_a_model_error(mismatch):
    ideal, real = mismatch['ideal'], mismatch['realistic']
    e_ideal = np.array([c['model_error_over_sigma'] for c in ideal['channels'].values()])
    e_real = np.array([c['model_error_over_sigma'] for c in real['channels'].values()])
    assert (e_real > 1e3 * e_ideal).all() and e_real.max() > 0.1
    assert real['summary']['model_error_over_sigma_max'] == pytest.approx(e_real.max())
    # the signatures are the filters' own: the truth does not change them
    for name in ideal['channels']:
        assert real['channels'][name]['signature_over_sigma'] == \
            ideal['channels'][name]['signature_over_sigma']


def test_png_written_per_truth(mismatch):
    for r in mismatch.values():
        with open(r['figure'], 'rb') as f:
            head = f.read(8)
        assert head == b'\x89PNG\r\n\x1a\n'
        assert r['truth'] in r['figure']


def test_unknown_effect_exits_2(capsys):
    assert main(['model', 'mismatch', '--sensors', 'hub', '--truth', 'no_such_effect']) == 2
    err = capsys.readouterr().err
    assert 'no_such_effect' in err and len(err.strip().splitlines()) == 1


def test_cached_mismatch_is_reused_and_redrawn(tmp_path, monkeypatch):
    from hums_mmae.study.mismatch import cached_model_mismatch
    monkeypatch.setenv('HUMS_CELL_CACHE_DIR', str(tmp_path / 'cells'))
    first = cached_model_mismatch('hub', 'ideal', runs=1, out=tmp_path / 'a')
    assert len(list((tmp_path / 'cells').glob('mismatch-*.json'))) == 1
    second = cached_model_mismatch('hub', 'ideal', runs=1, out=tmp_path / 'b')
    assert second['channels'] == first['channels']
    assert (tmp_path / 'b' / Path(first['figure']).name).stat().st_size > 10_000
    # another truth is another entry
    cached_model_mismatch('hub', 'ideal', runs=1, seed=1, out=tmp_path / 'a')
    assert len(list((tmp_path / 'cells').glob('mismatch-*.json'))) == 2


def test_the_error_splits_into_a_periodic_and_a_run_to_run_part(mismatch):
    """The periodic part (mean over runs and revolutions at each phase) and what varies from
    run to run are orthogonal: their squares add up to the model error's. The realistic truth's
    varying part is there (gusts, the rotor-speed oscillation, one flight condition per run);
    the ideal truth has neither."""
    for r in mismatch.values():
        for ch in r['channels'].values():
            total = ch['model_error_over_sigma']
            split = np.hypot(ch['periodic_error_over_sigma'], ch['varying_error_over_sigma'])
            assert split == pytest.approx(total, rel=1e-9, abs=1e-12)
    assert mismatch['ideal']['summary']['varying_error_over_sigma_max'] < 1e-6
    assert mismatch['realistic']['summary']['varying_error_over_sigma_max'] > 0.3


def test_separability_of_the_ideal_and_the_examined_truth(mismatch):
    """d' per fault: for the ideal truth the same number twice; the realistic truth's run-to-run
    disturbance (gusts, rotor speed, flight conditions) lowers the small faults' d' (at K = 8 a
    d' is a rough estimate: moisture's, ~50 either way, may come out on either side); moisture
    (a 1/rev imbalance of several sigma) stays far apart, the pitch bearing is lost."""
    ideal, real = mismatch['ideal']['separability'], mismatch['realistic']['separability']
    for sep in (ideal, real):
        assert sep['healthy_runs'] == 8 and sep['harmonics'] == 2
        assert set(sep['ideal']) == set(sep['truth']) == FAULTS
        assert all(np.isfinite(v) and v > 0 for v in (*sep['ideal'].values(), *sep['truth'].values()))
        assert 0.0 <= sep['shrinkage']['truth'] <= 1.0
    assert ideal['ideal'] == ideal['truth']
    assert real['ideal'] == ideal['ideal']          # the same ideal runs (seed, K) for both reports
    for fault in ('pitch_link', 'lag_damper', 'pitch_bearing'):
        assert real['truth'][fault] < 0.7 * real['ideal'][fault], fault
    assert real['truth']['moisture'] > 10.0 and real['truth']['pitch_bearing'] < 1.0
    assert mismatch['realistic']['summary']['d_prime_truth'] == real['truth']


def test_separability_is_printed_beside_the_rms_ratios(tmp_path):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(['model', 'mismatch', '--sensors', 'hub', '--truth', 'ideal', '--runs', '1',
                     '--healthy-runs', '5', '--out', str(tmp_path)]) == 0
    text = buf.getvalue()
    assert 'd_prime ideal' in text and 'error/signature' in text
    rows = [line.split() for line in text.splitlines() if line.split()[:1] and line.split()[0] in FAULTS]
    assert len(rows) == len(FAULTS) and all(len(r) == 5 and r[3] == r[4] for r in rows)
