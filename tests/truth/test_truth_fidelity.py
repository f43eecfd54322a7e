"""Truth fidelity effects (issue 13): each alone against a physical expectation; off = today's truth."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from hums_sensors import SensorSet
from hums_truth import fidelity as fid
from hums_truth.rigid import realistic
from hums_truth.rigid.faults import Fault
from hums_truth.rigid.truth import simulate_truth

HUB = SensorSet.from_names('hub')
RUNS, REVS = 3, 2


def _sim(params, spec, sensors=HUB, fault=None, aircraft=0, seed=4, path=None, **kw):
    return simulate_truth(params, fault, sensors, n_runs=RUNS, n_revs=REVS, seed=seed,
                          fidelity=fid.truth_spec(spec, path), aircraft=aircraft, **kw)


def test_every_effect_off_is_todays_truth_bit_for_bit(params):
    old = simulate_truth(params, None, HUB, n_runs=RUNS, n_revs=REVS, seed=4)
    new = _sim(params, 'ideal')
    assert np.array_equal(old.z, new.z) and np.array_equal(old.z_clean, new.z_clean)
    # the realistic engine itself with nothing to do reproduces it too, with the ideal truth's
    # RK4 (its default is the deviation from the trimmed orbit, ~1e-4 sigma from RK4)
    direct = realistic.simulate_realistic(params, None, HUB, fid.truth_spec('ideal'),
                                          n_runs=RUNS, n_revs=REVS, seed=4)
    rk4 = simulate_truth(params, None, HUB, n_runs=RUNS, n_revs=REVS, seed=4, method='kernel')
    assert np.array_equal(rk4.z, direct.z)
    assert np.array_equal(old.t_s, direct.t_s)


def test_packaged_file_is_ideal_and_realistic_turns_all_on():
    assert fid.load_fidelity().ideal
    assert fid.truth_spec('realistic').enabled == frozenset(fid.EFFECTS)
    assert fid.truth_spec('tolerances,sensors').label == 'tolerances,sensors'


def test_unknown_effect_is_named():
    with pytest.raises(fid.FidelityError, match="'gusts'"):
        fid.truth_spec('gusts')


def test_unknown_effect_in_the_parameter_file_is_named(tmp_path):
    doc = yaml.safe_load((Path(fid.__file__).parent / 'data/articulated.yaml').read_text())
    doc['truth_fidelity']['icing'] = {'enabled': True}
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(fid.FidelityError, match="unknown truth_fidelity effect.*'icing'"):
        fid.load_fidelity(path)


def _edited(tmp_path, effect, key, value):
    doc = yaml.safe_load((Path(fid.__file__).parent / 'data/articulated.yaml').read_text())
    doc['truth_fidelity'][effect][key] = value
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def test_magnitude_out_of_range_names_the_parameter(tmp_path):
    with pytest.raises(fid.FidelityError, match=r'truth_fidelity\.tolerances\.lag_damping'):
        fid.truth_spec('tolerances', _edited(tmp_path, 'tolerances', 'lag_damping', 0.9))
    with pytest.raises(fid.FidelityError, match=r'truth_fidelity\.sensors\.scale_hub = -0\.1 is outside'):
        fid.truth_spec('sensors', _edited(tmp_path, 'sensors', 'scale_hub', -0.1))
    with pytest.raises(fid.FidelityError, match=r'truth_fidelity\.sensors\.bogus'):
        fid.truth_spec('sensors', _edited(tmp_path, 'sensors', 'bogus', 1.0))


def test_magnitude_is_changeable(tmp_path, params):
    path = _edited(tmp_path, 'tolerances', 'lag_damping', 0.3)
    a = realistic.aircraft_blades(params, fid.truth_spec('tolerances', path), 5)[0]['lag_damping']
    b = realistic.aircraft_blades(params, fid.truth_spec('tolerances'), 5)[0]['lag_damping']
    assert np.allclose(a - 1.0, 3.0 * (b - 1.0))


def test_same_aircraft_same_tolerances_other_aircraft_other(params):
    f = fid.truth_spec('tolerances')
    a1, t1 = realistic.aircraft_blades(params, f, 7)
    a2, t2 = realistic.aircraft_blades(params, f, 7)
    b1, _ = realistic.aircraft_blades(params, f, 8)
    assert all(np.array_equal(a1[k], a2[k]) for k in a1) and np.array_equal(t1, t2)
    assert not np.array_equal(a1['lag_damping'], b1['lag_damping'])
    assert np.all(np.abs(a1['mass_per_length'] - 1) <= 0.0025)
    assert np.all(np.abs(a1['pitch_damping'] - 1) <= 0.20)
    # the whole truth: same aircraft and seed -> same data
    r1 = _sim(params, 'tolerances', aircraft=7)
    r2 = _sim(params, 'tolerances', aircraft=7)
    assert np.array_equal(r1.z, r2.z)


@pytest.mark.parametrize('mu, lam_t, lam_i, rel', [(0.0, 0.06, 0.06, 0.01), (0.3, 0.05, 0.006, 0.25)])
def test_dynamic_inflow_time_constant(params, mu, lam_t, lam_i, rel):
    """The uniform state's step response reaches 1 - 1/e at tau = M11 / (2 V_T Omega): exactly
    in hover (axial flow: the states decouple), within 25 % at mu = 0.3 where the wake skew
    couples lambda_0 to lambda_c (measured 19 % faster)."""
    mass, gain = realistic.pitt_peters_matrices(mu, lam_t, lam_i)
    v_t = np.hypot(mu, lam_t)
    tau = realistic.inflow_time_constant(params, mu, lam_t, lam_i)
    assert tau == pytest.approx(128 / (75 * np.pi) / (2 * v_t) / params.rotor_speed, rel=1e-12)
    d_psi = 2 * np.pi / 512
    e, g = realistic.inflow_step(mass, gain, d_psi)
    lam = np.zeros(3)
    ct = np.array([1e-3, 0.0, 0.0])
    history = []
    for _ in range(12000):
        lam = e @ lam + g @ ct
        history.append(lam[0])
    history = np.array(history)
    final = gain @ ct                               # quasi-steady: lambda = L C
    assert history[-1] == pytest.approx(final[0], rel=1e-6)
    t = np.arange(1, history.size + 1) * d_psi / params.rotor_speed
    t63 = t[np.argmax(history >= (1 - np.exp(-1)) * final[0])]
    assert t63 == pytest.approx(tau, rel=rel)
    # stable at the baseline's flight condition
    assert np.all(np.abs(np.linalg.eigvals(e)) < 1.0)


def test_tacho_intervals_follow_rotor_speed(params):
    rec = _sim(params, 'rotor_speed')
    tacho = rec.tacho_times()
    intervals = np.diff(tacho, axis=1)
    times = rec.sample_times()
    dt = np.diff(times, axis=1)
    # samples phase-locked: each revolution's interval is 2 pi / mean Omega over it
    n = rec.samples_per_rev
    for i in range(RUNS):
        omega = 2 * np.pi / (n * dt[i])
        for r in range(intervals.shape[1]):
            mean_omega = 1.0 / np.mean(1.0 / omega[r * n:(r + 1) * n])
            assert intervals[i, r] == pytest.approx(2 * np.pi / mean_omega, rel=1e-9)
    nominal = 2 * np.pi / params.rotor_speed
    assert np.any(np.abs(intervals / nominal - 1) > 1e-4)      # it does vary
    assert np.all(np.abs(intervals / nominal - 1) < 0.011)     # within droop + oscillation


def test_each_run_has_its_own_governor_phase_and_tacho_history(params):
    """Runs of one flight condition are acquisitions at different moments of the flight: their
    rotor-speed profiles differ; the tacho pulses before a run continue into the run's own."""
    rec = simulate_truth(params, None, HUB, n_runs=6, n_revs=2, seed=4,
                         fidelity=fid.truth_spec('rotor_speed'), aircraft=0)
    times = rec.sample_times()
    same_flight = realistic._flight_of_runs(fid.truth_spec('rotor_speed'), 0, 6)
    assert same_flight[0] == same_flight[3]
    assert not np.allclose(np.diff(times[0]), np.diff(times[3]), rtol=1e-6)
    pulses = rec.tacho_pulses()
    assert pulses.shape[1] == (realistic.TACHO_HISTORY_REVS + realistic.SETTLE_REVS_VARYING_SPEED
                               + rec.tacho_times().shape[1])
    periods = np.diff(pulses, axis=1)
    assert (periods > 0).all()
    # continuous speed: successive revolutions within the governor's +-0.5 % of each other
    assert np.all(np.abs(np.diff(periods, axis=1)) / periods[:, 1:] < 0.01)
    ideal = simulate_truth(params, None, HUB, n_runs=2, n_revs=2, seed=4,
                           fidelity=fid.truth_spec('ideal'))
    np.testing.assert_allclose(np.diff(ideal.tacho_pulses(), axis=1),
                               2 * np.pi / params.rotor_speed, rtol=1e-12)


def test_gust_spectrum_matches_dryden():
    from scipy.signal import welch
    sigma, length, speed, dt = 0.8, 30.0, 72.0, 1.0e-2
    rng = np.random.default_rng(3)
    w = fid.dryden_vertical_gust(rng.standard_normal((8, 2 ** 15 + 1, 2)), dt, sigma, length, speed)
    assert w.std() == pytest.approx(sigma, rel=0.05)
    f, s = welch(w, fs=1 / dt, nperseg=2048, axis=1)
    s = s.mean(axis=0)
    model = fid.dryden_vertical_psd(2 * np.pi * f, sigma, length, speed) * 2 * np.pi
    band = (f > 0.05) & (f < 10.0)
    ratio = s[band] / model[band]
    assert np.median(np.abs(np.log(ratio))) < 0.1
    # the low-altitude scales of MIL-F-8785C at 100 ft, W20 = 15 kt
    sw, lw, su, lu = fid.dryden_low_altitude(15.0, 100.0)
    assert sw == pytest.approx(0.1 * 15 * 0.514444) and lw == pytest.approx(30.48)
    assert su > sw and lu > lw



def test_disk_fit_of_a_gust_field():
    """E17: the disk's linear fit returns a uniform field's mean and a linear field's slope, and
    its slope's variance does not grow with the sampling rate (the local gradient's did)."""
    radius, speed = 7.1, 72.4
    dt = 2 * np.pi / (34.0 * 128)
    offsets, w_mean, w_slope = fid.disk_inflow_weights(radius, speed, dt)
    assert offsets[-1] == np.ceil(radius / (speed * dt))
    assert w_mean.sum() == pytest.approx(1.0) and abs(w_slope.sum()) < 1e-12
    # a field rising g per metre ahead of the hub: slope g R (per unit inflow), mean 0
    g = 0.01
    field = g * offsets * speed * dt
    assert w_slope @ field == pytest.approx(g * radius, rel=1e-9)
    assert abs(w_mean @ field) < 1e-12
    sigma, length = 0.77, 30.48
    spread = []
    for n in (64, 256):
        dt_n = 2 * np.pi / (34.0 * n)
        w = fid.dryden_vertical_gust(np.random.default_rng(5).standard_normal((4, 40 * n + 1, 2)),
                                     dt_n, sigma, length, speed)
        _, _, slope = fid.disk_inflow_weights(radius, speed, dt_n)
        spread.append(np.std([np.correlate(x, slope, 'valid') for x in w]))
    assert spread[1] == pytest.approx(spread[0], rel=0.15)

def test_sensor_scale_and_bias_as_configured(params, tmp_path):
    f = fid.truth_spec('sensors')
    scale, bias = fid.sensor_errors(HUB, f, 2)
    assert np.all(np.abs(scale - 1) <= f['sensors']['scale_hub'])
    assert np.all(np.abs(bias) <= f['sensors']['bias_sigmas'] * HUB.sigma)
    assert np.ptp(scale) > 0 and np.ptp(bias) > 0
    # the realistic engine's RK4, with the noise draws of aircraft 2's runs
    ideal = _sim(params, 'ideal', method='kernel', seed=fid.aircraft_run_seed(4, 2))
    # without jitter the clean output is exactly scale * z + bias
    no_jitter = _edited(tmp_path, 'sensors', 'jitter_s', 0.0)
    rec = _sim(params, 'sensors', aircraft=2, path=no_jitter)
    assert np.allclose(rec.z_clean, ideal.z_clean * scale + bias, rtol=1e-12, atol=1e-9)
    # heavy tail: a few samples with the noise 10x wider, the rest the same draws
    v_new, v_old = rec.z - rec.z_clean, ideal.z - ideal.z_clean
    same = np.isclose(v_new, v_old, rtol=1e-9, atol=1e-6)
    assert same.mean() > 0.99 and not same.all()
    assert np.allclose(v_new[~same], 10 * v_old[~same])
    # jitter: z(t + delta) - z(t) = delta dz/dt, rms ~ jitter * rms(dz/dt)
    jit = _sim(params, 'sensors', aircraft=2)
    diff = (jit.z_clean - rec.z_clean) / scale
    rate = np.gradient(ideal.z_clean, ideal.t_s, axis=1)
    ratio = np.sqrt((diff ** 2).mean()) / np.sqrt((rate ** 2).mean())
    assert ratio == pytest.approx(f['sensors']['jitter_s'], rel=0.3)


def test_severity_spread_draws_around_the_level(params):
    fault = Fault('pitch_link', level=3)
    f = fid.truth_spec('severity_spread')
    rec1 = _sim(params, 'severity_spread', fault=fault)
    rec0 = _sim(params, 'ideal', fault=fault)
    assert not np.allclose(rec1.z_clean, rec0.z_clean)
    gens = fid.run_effect_generators(fid.aircraft_run_seed(4, 0), RUNS, 0, 2)
    u = np.array([g.uniform(-1, 1) for g in gens])
    drawn = 0.20 * (1 + f['severity_spread']['spread'] * u)
    assert np.all((drawn >= 0.15) & (drawn <= 0.25)) and np.ptp(drawn) > 0


@pytest.mark.parametrize('name, effects, w20, altitude', [
    ('calm', frozenset(fid.EFFECTS) - {'turbulence'}, 15.0, 100.0),
    ('light_1000ft', frozenset(fid.EFFECTS), 15.0, 1000.0),
    ('light_100ft', frozenset(fid.EFFECTS), 15.0, 100.0),
    ('moderate', frozenset(fid.EFFECTS), 30.0, 100.0)])
def test_acquisition_environments(name, effects, w20, altitude):
    """The named environments (MIL-F-8785C fig. 10: light 15 kt, moderate 30 kt at 20 ft):
    their effects, their turbulence magnitudes, their label; every other magnitude the file's."""
    f = fid.truth_spec(name)
    assert f.enabled == effects and f.label == name and f.as_dict()['preset'] == name
    assert fid.truth_effects(name) == tuple(e for e in fid.EFFECTS if e in effects)
    assert (f['turbulence']['w20_knots'], f['turbulence']['altitude_ft']) == (w20, altitude)
    base = fid.load_fidelity()
    assert all(f[e] == base[e] for e in fid.EFFECTS if e != 'turbulence')
    assert fid.is_truth_spec(name)
    # the file's own magnitudes are untouched (the overrides are the preset's copy)
    assert (base['turbulence']['w20_knots'], base['turbulence']['altitude_ft']) == (15.0, 100.0)


def test_realistic_keeps_its_meaning_and_light_100ft_is_its_atmosphere():
    realistic, light = fid.truth_spec('realistic'), fid.truth_spec('light_100ft')
    assert realistic.label == 'realistic' and 'preset' not in realistic.as_dict()
    assert realistic.enabled == light.enabled and realistic.magnitudes == light.magnitudes
    # a preset changed by hand is no longer the preset
    assert light.with_effects(['turbulence']).label == 'turbulence'


def test_bad_preset_name_lists_the_known_ones():
    with pytest.raises(fid.FidelityError, match="'light_50ft'.*calm, light_1000ft, light_100ft, moderate"):
        fid.truth_spec('light_50ft')
    with pytest.raises(fid.FidelityError, match="'calm': a preset stands alone"):
        fid.truth_effects('calm,sensors')


def test_runs_are_the_aircrafts_own(params):
    """Two aircraft flown with the same seed do not share their runs' noise, gusts or damper
    temperatures; the same (seed, aircraft) reproduces; the ideal truth ignores the aircraft."""
    spec = 'turbulence,damper_temperature'          # no per-aircraft effect: only the runs differ
    a, b = _sim(params, spec, aircraft=1), _sim(params, spec, aircraft=2)
    noise_a, noise_b = a.z - a.z_clean, b.z - b.z_clean
    assert not np.allclose(noise_a, noise_b)
    assert not np.allclose(a.z_clean, b.z_clean)     # gusts, temperatures and held loads
    again = _sim(params, spec, aircraft=1)
    assert np.array_equal(a.z, again.z) and np.array_equal(a.z_clean, again.z_clean)
    # the per-run draws themselves: the gusts' and damper temperatures' streams
    for item in (1, 3):
        ga = fid.run_effect_generators(fid.aircraft_run_seed(4, 1), RUNS, 0, item)
        gb = fid.run_effect_generators(fid.aircraft_run_seed(4, 2), RUNS, 0, item)
        assert not np.allclose([g.standard_normal(4) for g in ga], [g.standard_normal(4) for g in gb])
    assert fid.aircraft_run_seed(4, 1) == fid.aircraft_run_seed(4, 1) != fid.aircraft_run_seed(5, 1)
    # the ideal truth: aircraft irrelevant, its seed's draws unchanged
    ideal_1, ideal_2 = _sim(params, 'ideal', aircraft=1), _sim(params, 'ideal', aircraft=2)
    plain = simulate_truth(params, None, HUB, n_runs=RUNS, n_revs=REVS, seed=4)
    assert np.array_equal(ideal_1.z, ideal_2.z) and np.array_equal(ideal_1.z, plain.z)
