"""The resampled campaign (E35, study/campaign_pool.py): a flight's run is the pool run nearest
the law's change times the truth's spread (a healthy run at c = 0), the flight's estimate and
trend are the full path's own code, pools survive a save and load, and a pool that does not fit
is refused with one line. Synthetic pools (a quadratic likelihood profile about each run's
change) keep the truth out of the fast tests; test_pool_of_the_truth builds a small real one."""

import dataclasses

import numpy as np
import pytest

from hums_mmae.study import campaign_pool as cp
from hums_mmae.study.campaign import Campaigns, CampaignSpec


@pytest.fixture(scope='module')
def campaigns():
    return Campaigns()


def synthetic_pool(c: Campaigns, runs: int = 400, healthy: int = 300, sd_over_limit=0.05,
                   spread: float = 0.25, seed: int = 0, classical: bool = False) -> dict:
    """Each run's profile a quadratic log-likelihood about its own change (plus a Gaussian
    error of sd_over_limit x the limit): what a sub-bank gives for a signature linear in c."""
    rng = np.random.default_rng(seed)
    pool = {'aircraft': 1, 'truth': 'realistic', 'seed': seed, 'limits': dict(c.limits),
            'grids': {f: list(g) for f, g in c.estimator.grids.items()}, 'spread': spread,
            'healthy': {}, 'faults': {}}

    def profiles(name, changes):
        grid = np.asarray(c.estimator.grids[name])
        sd = sd_over_limit * c.limits[name]
        centre = changes + sd * rng.standard_normal(changes.size)
        return -0.5 * ((grid[None, :] - centre[:, None]) / sd) ** 2

    for name, lim in c.limits.items():
        pool['healthy'][name] = profiles(name, np.zeros(healthy))
        change = np.sort(rng.uniform(0.0, 1.5 * lim, runs))
        pool['faults'][name] = {'change': change, 'profile': profiles(name, change),
                                'zero': profiles(name, np.zeros(healthy // 2))}
    if classical:
        add_synthetic_features(pool, c, rng)
    return pool


def add_synthetic_features(pool: dict, c: Campaigns, rng) -> None:
    """A classical section (E43's and E46's input) of Gaussian features: a run at change x of
    fault j is mu + (x / c_j) s_j + N(0, diag(sigma^2)), s_j the bank's signature features at
    its change c_j (E43: the raw signals'; E46: E36's innovation signature); sigma 5 % of the
    pitch link's signature at its limit in each feature (plus a floor)."""
    from hums_mmae.core.classical import ClassicalDetector
    from hums_mmae.core.innovation_decision import innovation_signatures
    from hums_mmae.core.severity import bank_references
    from hums_mmae.study.classical import model_signatures
    setup = c.setup
    det = ClassicalDetector(model_signatures(setup.models()), setup.samples_per_rev,
                            baseline_name=setup.names[0])
    sig = dict(zip(det.names[1:], det.signatures))
    bank = bank_references(setup)
    pl = np.abs(sig['pitch_link']) * c.limits['pitch_link'] / bank['pitch_link']
    sigma = 0.05 * (pl + 0.1 * pl.mean())
    mu = rng.standard_normal(sigma.size)

    def runs(name, changes):
        shift = 0.0 if name is None else (np.asarray(changes)[:, None] / bank[name]) * sig[name]
        n = len(changes)
        return mu + shift + sigma * rng.standard_normal((n, sigma.size)), \
            1e-3 * rng.standard_normal((n, 1))

    # E46's innovation features alike, along the bank's innovation signatures (E36)
    inn = dict(zip(setup.names[1:], innovation_signatures(setup.bank(), setup.samples_per_rev,
                                                          cp.RUN_REVS)))
    inn_sigma = 0.05 * (np.abs(inn['pitch_link']) * c.limits['pitch_link'] / bank['pitch_link']
                        + 0.1 * np.abs(inn['pitch_link']).mean())
    inn_mu = rng.standard_normal(inn_sigma.size)

    def innovation_runs(name, changes):
        shift = 0.0 if name is None else (np.asarray(changes)[:, None] / bank[name]) * inn[name]
        return inn_mu + shift + inn_sigma * rng.standard_normal((len(changes), inn_sigma.size))

    cl = {'harmonics': det.harmonics, 'window_revs': None, 'innovation_harmonics': 2,
          'calibration': {'aircraft': pool['aircraft'], 'seed': 0, 'runs': 60,
                          'revs_per_run': cp.RUN_REVS},
          'features': {}, 'speed': {}, 'innovation': {}}
    sets = [('calibration', None, np.zeros(60)),
            ('healthy', None, np.zeros(next(iter(pool['healthy'].values())).shape[0]))]
    for name, e in pool['faults'].items():
        sets += [(f'fault.{name}', name, e['change']),
                 (f'zero.{name}', name, np.zeros(e['zero'].shape[0]))]
    for key, name, changes in sets:
        cl['features'][key], cl['speed'][key] = runs(name, changes)
        cl['innovation'][key] = innovation_runs(name, changes)
    pool['classical'] = cl


def test_draw_runs_nearest_change(campaigns):
    pool = synthetic_pool(campaigns, spread=0.0)
    # the profiles carry the run's index, so the draw can be read back
    e = pool['faults']['pitch_link']
    order = np.random.default_rng(1).permutation(e['change'].size)
    e['change'] = e['change'][order]
    e['profile'] = np.arange(e['change'].size, dtype=float)[:, None] * np.ones((1, 11))
    e['zero'] = -1.0 - np.arange(150.0)[:, None] * np.ones((1, 11))
    flyer = cp.ResampledCampaigns(pool, campaigns)
    want = np.array([0.0, 0.0, 0.01, 0.1, 0.2, 0.29])
    got = flyer.draw_runs('pitch_link', want, np.random.default_rng(2))[:, 0]
    # the truth flies an aircraft's 3 flight conditions in turn: run r (of the campaign, of the
    # pool) flies condition r mod 3, and a run is drawn among the pool runs of its condition
    n = np.arange(e['change'].size)
    assert np.all(got[:2] < 0)                         # c = 0: the fault's runs at change 0
    assert np.all((-1 - got[:2]).astype(int) % 3 == np.arange(2) % 3)
    for r, (c, i) in enumerate(zip(want[2:], got[2:].astype(int)), start=2):
        assert i >= 0 and i % 3 == r % 3
        same = e['change'][n % 3 == r % 3]
        assert np.abs(e['change'][i] - c) == pytest.approx(np.min(np.abs(same - c)))


def test_draw_runs_follow_the_spread(campaigns):
    """With the truth's spread s, the drawn runs' changes are c (1 + s U(-1, 1))."""
    pool = synthetic_pool(campaigns, runs=3000, spread=0.25)
    e = pool['faults']['moisture']
    e['profile'] = e['change'][:, None] * np.ones((1, 11))
    flyer = cp.ResampledCampaigns(pool, campaigns)
    c = 0.5 * campaigns.limits['moisture']
    got = flyer.draw_runs('moisture', np.full(4000, c), np.random.default_rng(3))[:, 0] / c
    assert got.min() > 0.74 and got.max() < 1.26
    assert np.mean(got) == pytest.approx(1.0, abs=0.01)
    assert np.std(got) == pytest.approx(0.25 / np.sqrt(3.0), rel=0.05)   # U(-1, 1) times s


def test_resampled_campaign_advises_a_growing_fault_not_a_healthy_one(campaigns):
    flyer = cp.ResampledCampaigns(synthetic_pool(campaigns), campaigns)
    r = flyer.fly(CampaignSpec(fault='pitch_link'), seed=4)
    e = r['faults']['pitch_link']
    assert len(e['estimates']) == len(r['hours'])
    assert e['advisory'] and e['in_time']
    assert 0.2 <= e['lead_fraction'] < 1.0
    # the estimates follow the law (the synthetic profiles' sd: 5 % of the limit, 2 runs)
    err = np.array([x['change'] for x in e['estimates']]) - np.asarray(e['true_change'])
    assert abs(np.mean(err[np.asarray(e['true_change']) > 0.2 * campaigns.limits['pitch_link']])) \
        < 0.03 * campaigns.limits['pitch_link']
    h = flyer.fly(CampaignSpec(fault='none'), seed=4)
    assert set(h['faults']) == set(campaigns.limits) and not h['advisory']
    x = flyer.fly(CampaignSpec(fault='moisture', law='exponential'), seed=4)
    assert x['faults']['moisture']['advisory']


def test_resampled_campaign_columns_on_the_same_runs(campaigns):
    """The classical (E43), innovation (E46) and bound (E44) columns of a resampled campaign:
    the same runs as the bank's (the bank's figures do not change with them), the same
    tracker; on Gaussian features along the signatures all three advise a growing pitch link
    in time."""
    pool = synthetic_pool(campaigns, classical=True)
    flyer = cp.ResampledCampaigns(pool, campaigns)
    bare = cp.ResampledCampaigns({k: v for k, v in pool.items() if k != 'classical'}, campaigns)
    spec = CampaignSpec(fault='pitch_link')
    r, b = flyer.fly(spec, seed=4), bare.fly(spec, seed=4)
    # no features: the bank's two sds and its two flight combinations (E21, E49)
    assert set(b['columns']) == {'bank_sd_measurement', 'bank_runs_huber'}
    assert r['faults']['pitch_link']['series'] == b['faults']['pitch_link']['series']
    for col in ('classical', 'innovation', 'bound'):
        e = r['columns'][col]['faults']['pitch_link']
        assert e['advisory'] and e['in_time'] and len(e['series']['change']) == len(r['hours'])
        err = np.array(e['series']['change']) - np.asarray(e['true_change'])
        # the estimates follow the law within a few of their sds (2 runs a flight)
        assert abs(err.mean()) < 3 * np.mean(e['series']['sd']) / np.sqrt(err.size) + \
            0.3 * campaigns.limits['pitch_link'] * 0.25 / np.sqrt(3)
    # the bound's sd: a flight of 2 runs' Cramer-Rao sd, from d' at the bank's change
    fisher = flyer.classical.fisher_per_run()['pitch_link']
    assert r['columns']['bound']['faults']['pitch_link']['series']['sd'][0] == \
        pytest.approx(1 / np.sqrt(2 * fisher))
    # E46's stated sd: a flight of 2 runs' precision-weighted mean, c_j / (d'_j sqrt(2))
    d = flyer.innovation.separability['pitch_link']
    assert r['columns']['innovation']['faults']['pitch_link']['series']['sd'][0] == \
        pytest.approx(flyer.innovation.bank_changes['pitch_link'] / (d * np.sqrt(2)))
    h = flyer.fly(CampaignSpec(fault='none'), seed=4)
    assert set(h['columns']['classical']['faults']) == set(campaigns.limits)
    assert set(h['columns']['innovation']['faults']) == set(campaigns.limits)
    assert not h['columns']['bound']['advisory'] and not h['columns']['innovation']['advisory']
    # a pool with E43's features but not E46's: no innovation column, the others unchanged
    older = dict(pool, classical={k: v for k, v in pool['classical'].items()
                                  if k not in ('innovation', 'innovation_harmonics')})
    o = cp.ResampledCampaigns(older, campaigns).fly(spec, seed=4)
    assert 'innovation' not in o['columns']
    assert o['columns']['classical'] == r['columns']['classical']


def test_the_bank_with_e45s_flight_sd_beside_the_measurements_on_the_same_flights(campaigns):
    """The paired bank column (E45, docs/method.md 4.3): the same flights' estimates (E23's
    medians, unchanged), only the sd fed to the tracker differs: E45's curvature at half the
    limit (the default, times its scale), a quadratic profile's own sd whatever its peak (the
    synthetic runs' 5 % of the limit, over the flight's 2 runs), where E23's posterior sd (flight_sd
    'measurement', today's before E45) follows the estimate; the two settings' columns swap."""
    from hums_mmae.core import severity as sv
    from hums_mmae.core.trend import TrendSettings
    assert campaigns.settings.flight_sd == 'curvature'
    pool = synthetic_pool(campaigns)
    lim = campaigns.limits['pitch_link']
    spec = CampaignSpec(fault='pitch_link')
    r = cp.ResampledCampaigns(pool, campaigns).fly(spec, seed=5)
    e45 = r['faults']['pitch_link']
    post = r['columns']['bank_sd_measurement']['faults']['pitch_link']
    assert post['series']['change'] == e45['series']['change']
    scale = campaigns.settings.flight_sd_scale('pitch_link')   # 1: the pitch link's E45 alone
    np.testing.assert_allclose(e45['series']['sd'], scale * 0.05 * lim / np.sqrt(2), rtol=1e-9)
    est = np.array(post['series']['change'])
    assert np.corrcoef(est, post['series']['sd'])[0, 1] > 0.3   # E23's sd follows its estimate
    assert e45['advisory'] and e45['in_time'] and e45['series']['flight_sd'] == 'curvature'
    other = Campaigns(setup=campaigns.setup, settings=TrendSettings(flight_sd='measurement'))
    swapped = cp.ResampledCampaigns(pool, other).fly(spec, seed=5)
    assert set(swapped['columns']) == {'bank_sd_curvature', 'bank_runs_huber'}
    assert swapped['faults']['pitch_link']['series']['sd'] == post['series']['sd']
    paired = swapped['columns']['bank_sd_curvature']['faults']['pitch_link']['series']
    assert (paired['change'], paired['sd']) == (e45['series']['change'], e45['series']['sd'])
    grid = campaigns.estimator.grids['pitch_link']
    assert sv.curvature_sd(pool['healthy']['pitch_link'][:3], grid, 0.5 * lim) == \
        pytest.approx(0.05 * lim, rel=1e-9)


def test_the_bank_with_e49s_flight_combination_beside_the_sum_on_the_same_runs(campaigns):
    """The paired bank column of E49 (docs/method.md 4.3): the same campaigns' runs, combined
    per flight by E49 instead of E21's sum, the same sd, tracker and rule. On the synthetic
    pool's runs (Gaussian about their changes, as stated) E49 tempers few runs and follows the
    sum; with flight_combination 'huber' the bank is E49 and the paired column the sum, the
    same series swapped."""
    from hums_mmae.core.trend import TrendSettings
    pool = synthetic_pool(campaigns)
    spec = CampaignSpec(fault='pitch_link', runs_per_flight=6)
    r = cp.ResampledCampaigns(pool, campaigns).fly(spec, seed=6)
    summed = r['faults']['pitch_link']['series']
    robust = r['columns']['bank_runs_huber']['faults']['pitch_link']['series']
    assert summed['flight_combination'] == 'sum' and set(summed['down_weighted']) == {0}
    down = np.array(robust['down_weighted'])
    assert down.size == len(r['hours']) and 0 < down.sum() < 0.1 * 6 * down.size
    gap = np.abs(np.subtract(robust['change'], summed['change']))
    assert np.all(gap[down == 0] == 0.0)           # no run tempered: E21's sum exactly
    assert np.median(gap) < 0.1 * np.median(summed['sd'])
    other = Campaigns(setup=campaigns.setup, settings=TrendSettings(flight_combination='huber'))
    swapped = cp.ResampledCampaigns(pool, other).fly(spec, seed=6)
    assert set(swapped['columns']) == {'bank_sd_measurement', 'bank_runs_sum'}
    back = swapped['columns']['bank_runs_sum']['faults']['pitch_link']['series']
    assert (back['change'], back['sd']) == (summed['change'], summed['sd'])
    mine = swapped['faults']['pitch_link']['series']
    assert (mine['change'], mine['down_weighted']) == (robust['change'], robust['down_weighted'])
    assert 'bank_runs_sum' in cp.column_names({'columns': swapped['columns'] | {'bank': {}}})


def test_resampled_stats_binomial():
    b = cp.binomial(0, 200)
    assert b['rate'] == 0.0 and b['ci95'][0] == 0.0
    assert b['ci95'][1] == pytest.approx(1.0 - 0.025 ** (1 / 200), rel=1e-6)
    b = cp.binomial(180, 200)
    assert b['se'] == pytest.approx(np.sqrt(0.9 * 0.1 / 200))
    assert b['ci95'][0] < 0.9 < b['ci95'][1]


def test_pool_save_load_and_refusals(campaigns, tmp_path):
    pool = synthetic_pool(campaigns, runs=20, healthy=10)
    path = cp.save_pool(pool, tmp_path / 'p.npz')
    back = cp.load_pool(path)
    assert back['grids'] == pool['grids'] and back['spread'] == pool['spread']
    for f in pool['limits']:
        np.testing.assert_array_equal(back['healthy'][f], pool['healthy'][f])
        np.testing.assert_array_equal(back['faults'][f]['change'], pool['faults'][f]['change'])
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a pool')
    with pytest.raises(cp.PoolError, match='not a readable campaign pool'):
        cp.load_pool(bad)
    flyer = cp.ResampledCampaigns(back, campaigns)
    with pytest.raises(cp.PoolError, match='aircraft 2'):
        flyer.fly(dataclasses.replace(CampaignSpec(), aircraft=2))
    np.testing.assert_array_equal(back['faults']['moisture']['zero'],
                                  pool['faults']['moisture']['zero'])
    old = dict(back, faults={f: {k: v for k, v in e.items() if k != 'zero'}
                             for f, e in back['faults'].items()})
    with pytest.raises(cp.PoolError, match='no runs of pitch_link at change 0'):
        cp.ResampledCampaigns(old, campaigns)
    other = dict(back, grids={**back['grids'], 'pitch_link': [0.0, 0.1, 0.2]})
    with pytest.raises(cp.PoolError, match='other severity grids'):
        cp.ResampledCampaigns(other, campaigns)


@pytest.fixture(scope='module')
def truth_pool(campaigns):
    """A small real pool of aircraft 1 (2 healthy runs, 4 per fault, 3 at change 0)."""
    return cp.build_pool(campaigns, 1, healthy_runs=2, runs_per_fault=4, seed=77,
                         log=lambda *a: None, zero_runs=3)


def test_pool_of_the_truth(campaigns, truth_pool):
    """A small real pool: its runs' changes are the truth's (designed change times 1 + s U,
    s = 0.25) and its profiles peak near them."""
    pool = truth_pool
    assert pool['spread'] == pytest.approx(0.25) and pool['zero_runs'] == 3
    for name, lim in campaigns.limits.items():
        e = pool['faults'][name]
        designed = np.linspace(0.0, cp.CHANGE_SPAN * lim, 5)[1:]
        ratio = e['change'] / designed
        assert np.all((ratio >= 0.75) & (ratio <= 1.25)) and np.ptp(ratio) > 0
        assert e['profile'].shape == (4, len(campaigns.estimator.grids[name]))
        assert pool['healthy'][name].shape == (2, len(campaigns.estimator.grids[name]))
        assert e['zero'].shape == (3, len(campaigns.estimator.grids[name]))
    # the pitch link's profile (the hub's clearest signature) peaks at the largest run's end
    grid = np.asarray(campaigns.estimator.grids['pitch_link'])
    e = pool['faults']['pitch_link']
    assert grid[np.argmax(e['profile'][-1])] > grid[np.argmax(e['profile'][0])]
    # every run's classical features (30: 6 hub channels x harmonics 0-2) and the bank's
    # calibration runs' (the shipped calibration's 30 simulated runs, seed 0)
    cl = pool['classical']
    assert cl['calibration']['runs'] == 30 and cl['calibration']['seed'] == 0
    assert cl['features']['calibration'].shape == (30, 30)
    assert cl['features']['healthy'].shape == (2, 30) and cl['speed']['healthy'].shape == (2, 1)
    assert cl['features']['fault.moisture'].shape == (4, 30)
    assert cl['features']['zero.lag_damper'].shape == (3, 30)
    # E43 on the pitch link's runs rises with their changes
    sev = cp.classical_severity(pool, campaigns)
    j = sev.faults.index('pitch_link')
    a = sev.run_estimates(cl['features']['fault.pitch_link'], cl['speed']['fault.pitch_link'])[0]
    assert np.corrcoef(a[:, j], e['change'])[0, 1] > 0.9
    # E36's innovation features of every run (30: 6 channels x harmonics 0-2) and E46 on the
    # pitch link's runs rising with their changes too
    assert cl['innovation']['calibration'].shape == (30, 30)
    assert cl['innovation']['healthy'].shape == (2, 30)
    assert cl['innovation']['zero.lag_damper'].shape == (3, 30)
    assert all(np.isfinite(v).all() for v in cl['innovation'].values())
    inn = cp.innovation_severity(pool, campaigns)
    a = inn.run_estimates(cl['innovation']['fault.pitch_link'])[0][:, j]
    assert np.corrcoef(a, e['change'])[0, 1] > 0.9


def test_pool_classical_round_trip_and_older_pools(campaigns, truth_pool, tmp_path):
    """The classical section survives a save and load; an older pool without it is given it
    by flying its truth runs again with its seeds (the same features, checked against its
    stored profiles); run_resampled reports the three columns on the same campaigns."""
    pool = truth_pool
    back = cp.load_pool(cp.save_pool(pool, tmp_path / 'p.npz'))
    for key, v in pool['classical']['features'].items():
        np.testing.assert_array_equal(back['classical']['features'][key], v)
        np.testing.assert_array_equal(back['classical']['speed'][key],
                                      pool['classical']['speed'][key])
    for key, v in pool['classical']['innovation'].items():
        np.testing.assert_array_equal(back['classical']['innovation'][key], v)
    old = {k: v for k, v in back.items() if k != 'classical'}
    again = cp.add_classical_features(old, campaigns, log=lambda *a: None)
    for key, v in pool['classical']['features'].items():
        np.testing.assert_allclose(again['classical']['features'][key], v, rtol=1e-12)
        np.testing.assert_allclose(again['classical']['innovation'][key],
                                   pool['classical']['innovation'][key], rtol=1e-12)
    # a pool with E43's features but not E46's (saved before E46) reads back without them,
    # and is given them with its classical features checked: other features are refused
    e43 = dict(back, classical={k: v for k, v in back['classical'].items()
                                if k not in ('innovation', 'innovation_harmonics')})
    e43_back = cp.load_pool(cp.save_pool(e43, tmp_path / 'e43.npz'))
    assert 'innovation' not in e43_back['classical']
    tampered = dict(e43_back, classical=dict(e43_back['classical'], features=dict(
        e43_back['classical']['features'], healthy=e43_back['classical']['features']['healthy']
        + 1.0)))
    with pytest.raises(cp.PoolError, match='other classical features'):
        cp.add_classical_features(tampered, campaigns, log=lambda *a: None)
    wrong = dict(old, seed=78)
    with pytest.raises(cp.PoolError, match="not the pool's runs"):
        cp.add_classical_features(wrong, campaigns, log=lambda *a: None)
    cp.save_pool(pool, cp.pool_path(tmp_path / 'pools', 1, 2, 4, 77))
    summary = cp.run_resampled(CampaignSpec(fault='pitch_link'), [1], 2, out=tmp_path / 'c',
                               log=lambda *a: None, healthy_runs=2, runs_per_fault=4,
                               pool_seed=77, pool_dir=tmp_path / 'pools', prediction=False)
    assert set(summary['columns']) == {'bank', 'bank_sd_measurement', 'bank_runs_huber',
                                       'classical', 'innovation', 'bound'}
    assert summary['columns']['bank'] == summary['stats']
    for col in ('bank_sd_measurement', 'bank_runs_huber', 'classical', 'innovation', 'bound'):
        assert summary['columns'][col]['in_time']['n'] == 2
        assert len(summary['column_series'][col]) == 2
    info = summary['classical'][1]
    assert info['fit']['training_runs'] == 30
    assert set(info['linearity']) == set(campaigns.limits)
    lin = info['linearity']['moisture']
    assert lin['expected_estimate'][0] == 0.0 and len(lin['grid']) == 11
    assert summary['columns_table'][0].startswith('pitch_link, linear')
    assert [line.split()[0] for line in summary['columns_table'][2:]] == \
        ['bank', 'bank_sd_measurement', 'bank_runs_huber', 'classical', 'innovation', 'bound']
    e46 = info['innovation']
    assert set(e46['separability']) == set(campaigns.limits)
    # the moisture signature is linear in its change through the baseline filter: E46's mean
    # at the sub-bank's grid changes is the change itself
    lin = e46['linearity']['moisture']
    assert lin['expected_estimate'][0] == 0.0
    np.testing.assert_allclose(lin['expected_estimate'], lin['grid'],
                               atol=0.05 * campaigns.limits['moisture'])


@pytest.mark.parametrize('argv, message', [
    (['--aircraft', '2.5', '--path', 'resampled'], "--aircraft = '2.5'"),
    (['--aircraft', '501'], '--path full flies the demo aircraft 1 only'),
    (['--path', 'resampled', '--pool-runs', '3'], "--pool-runs = '3'"),
    (['--growth-time-constants', '50,-1'], 'growth_time_constants_h'),
    (['--growth-time-constants', '50,x'], '--growth-time-constants'),
    (['--exponential-probability', '1.5'], 'exponential_probability'),
    (['--sensors', 'accel'], '--sensors: with --path resampled'),
    (['--path', 'resampled', '--sensors', 'rotor'], "unknown sensor 'rotor'"),
])
def test_campaign_cli_refuses_bad_options(argv, message, capsys, tmp_path):
    """hums campaign: bad options are one line and exit 2, before any run is flown."""
    from hums_mmae.cli import main
    assert main(['campaign', '--out', str(tmp_path / 'c'), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / 'c').exists()


def test_campaign_cli_trend_model_choices():
    from hums_mmae.cli import build_parser
    args = build_parser().parse_args(['campaign'])
    assert args.trend_model == 'hinge' and args.path == 'full' and args.aircraft == '1'
    assert build_parser().parse_args(['campaign', '--trend-model', 'line']).trend_model == 'line'


def test_campaign_cli_passes_the_trend_model(monkeypatch, tmp_path):
    """--trend-model reaches the campaigns' TrendSettings on either path."""
    from hums_mmae import cli
    from hums_mmae.study import campaign
    seen = {}

    def fake(spec, *a, settings=None, **k):
        seen['model'] = settings.model
        return {'advisory_lines': [], 'stats': {}}
    monkeypatch.setattr(campaign, 'run_campaigns', fake)
    monkeypatch.setattr(cp, 'run_resampled', fake)
    assert cli.main(['campaign', '--trend-model', 'line', '--out', str(tmp_path)]) == 0
    assert seen['model'] == 'line'
    assert cli.main(['campaign', '--path', 'resampled', '--out', str(tmp_path)]) == 0
    assert seen['model'] == 'hinge'


def test_campaign_cli_passes_the_measurement_and_the_exponential_laws(monkeypatch, tmp_path):
    """--trend-measurement, --growth-time-constants ('none': the straight line only) and
    --exponential-probability reach the TrendSettings; without them the trend's defaults."""
    from hums_mmae import cli
    from hums_mmae.core.trend import TrendSettings
    from hums_mmae.study import campaign
    seen = {}

    def fake(spec, *a, settings=None, **k):
        seen['settings'] = settings
        return {'advisory_lines': [], 'stats': {}}
    monkeypatch.setattr(campaign, 'run_campaigns', fake)
    monkeypatch.setattr(cp, 'run_resampled', fake)
    assert cli.main(['campaign', '--out', str(tmp_path)]) == 0
    assert seen['settings'] == TrendSettings()
    assert cli.main(['campaign', '--path', 'resampled', '--trend-measurement', 'likelihood',
                     '--growth-time-constants', '30, 90', '--exponential-probability', '0.2',
                     '--out', str(tmp_path)]) == 0
    s = seen['settings']
    assert (s.measurement, s.growth_time_constants_h, s.exponential_probability) == \
        ('likelihood', (30.0, 90.0), 0.2)
    assert cli.main(['campaign', '--growth-time-constants', 'none', '--out', str(tmp_path)]) == 0
    assert seen['settings'].growth_time_constants_h == ()
    assert cli.main(['campaign', '--flight-combination', 'huber', '--huber-threshold', '2.5',
                     '--out', str(tmp_path)]) == 0
    assert (seen['settings'].flight_combination, seen['settings'].huber_threshold) == \
        ('huber', 2.5)


def test_a_campaign_sensor_set_is_checked_and_names_its_files(tmp_path):
    """--sensors: one canonical set (the sensors' own order), the demo's hub keeps the file
    names of before; an unknown sensor is refused by name."""
    assert cp.check_sensors('accel, hub') == cp.check_sensors('hub,accel') == 'hub,accel'
    assert cp.demo_sensors() == 'hub'
    with pytest.raises(ValueError, match="unknown sensor 'rotor'"):
        cp.check_sensors('rotor')
    with pytest.raises(ValueError, match='comma separated'):
        cp.check_sensors(' , ')
    assert cp.pool_path('p', 5, 2, 4, 7).name == cp.pool_path('p', 5, 2, 4, 7, 'hub').name \
        == 'pool_aircraft5_s7_h2_m4.npz'
    assert cp.pool_path('p', 5, 2, 4, 7, 'accel,hub').name == 'pool_aircraft5_hub+accel_s7_h2_m4.npz'


def test_a_pool_of_other_sensors_is_refused(campaigns, tmp_path):
    """A pool file whose runs were flown with another sensor set is never resampled for this
    one: one line naming both."""
    pool = dict(synthetic_pool(campaigns, runs=20, healthy=10), sensors='accel')
    cp.save_pool(pool, cp.pool_path(tmp_path, 1, 10, 20, 0))
    with pytest.raises(cp.PoolError, match='a pool of the accel sensors, not hub'):
        cp.aircraft_pool(1, tmp_path, 10, 20, 0, log=lambda *a: None, classical=False)


def test_an_aircraft_is_calibrated_on_the_campaign_sensors(monkeypatch, tmp_path):
    """Another sensor set than the demo's calibrates the aircraft on it (aircraft 1 too: the
    shipped calibration is the hub's), kept beside the pools under its own name."""
    real = cp.calibrate_aircraft
    calls = []

    def few_runs(aircraft, out, sensors=None):   # 3 healthy runs: the calibration's minimum
        calls.append((aircraft, sensors))
        return real(aircraft, out, runs=3, sensors=sensors)
    monkeypatch.setattr(cp, 'calibrate_aircraft', few_runs)
    c = cp.aircraft_campaigns(1, tmp_path, log=lambda *a: None, sensors='accel')
    assert calls == [(1, 'accel')] and (tmp_path / 'cal_aircraft1_accel.json').is_file()
    assert c.setup.sensors.names == ('accel',) and c.setup.gust_model == 'dryden'
    assert c.setup.known_inputs == 'rotor_speed'
    again = cp.aircraft_campaigns(1, tmp_path, log=lambda *a: None, sensors='accel')
    assert len(calls) == 1 and again.setup.sensors.names == ('accel',)    # kept, not redone
