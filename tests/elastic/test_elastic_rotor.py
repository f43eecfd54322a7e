"""The elastic rotor: equations, hub loads, trim, periodic linear models, Floquet stability,
modal truncation and the truth simulation."""
import dataclasses

import numpy as np
import pytest

from hums_mmae.core.bank_setup import discrete_model
from hums_mmae.core.model import DiscreteModel
from hums_truth.elastic.check import linearization_error, output_scatter
from hums_truth.elastic.hypotheses import bank_hypotheses, linear_model, reference_output, trimmed_rotor
from hums_truth.elastic.rotor import ElasticRotor
from hums_truth.elastic.threads import single_blas_thread
from hums_truth.elastic.trim import solve_trim
from hums_truth.elastic.truth import simulate_truth
from hums_truth.harmonics import harmonic_amplitudes
from hums_truth.linearize import LinearRotorModel, _jacobians


def rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def hub_reference(rot, x, t, controls):
    """Brute-force blade root loads: Gauss-point sums with the exact foreshortening kinematics
    written out independently of rotor._snapshot (inertial part only: run it in vacuum)."""
    nb, n, om = x.shape[0], rot.n, rot.omega
    xdot = rot.evaluate(x, t, controls)
    eta, etad = x[:, :2 * n].reshape(nb, 2, n), x[:, 2 * n:].reshape(nb, 2, n)
    etadd = xdot[:, 2 * n:].reshape(nb, 2, n)
    c, cos, sin, theta, theta_d, theta_dd = rot._controls(t, controls, nb)
    g, a = rot.ep.gravity, c[:, 3]
    force, moment = np.zeros((nb, 2, 3)), np.zeros((nb, 2, 3))
    for b in range(2):
        bl, st = rot.blades[b], rot.blades[b].structure
        e, ed, edd = eta[:, b], etad[:, b], etadd[:, b]
        v, w, ph = (e @ bl.p[k].T for k in ('v', 'w', 'phi'))
        vd, phd = ed @ bl.p['v'].T, ed @ bl.p['phi'].T
        vdd, wdd, phdd = edd @ bl.p['v'].T, edd @ bl.p['w'].T, edd @ bl.p['phi'].T
        A = bl.fore
        u = -0.5 * np.einsum('bi,pij,bj->bp', e, A, e)
        ud = -np.einsum('bi,pij,bj->bp', e, A, ed)
        udd = -np.einsum('bi,pij,bj->bp', e, A, edd) - np.einsum('bi,pij,bj->bp', ed, A, ed)
        r, m = st.r_p, st.m_p
        px = r + u
        ax, ay, az = udd - 2 * om * vd - om ** 2 * px, vdd + 2 * om * ud - om ** 2 * v, wdd
        gv = np.stack([-g * np.sin(a) * cos[:, b], g * np.sin(a) * sin[:, b], -g * np.cos(a)], -1)
        lx, ly, lz = (m * (gv[:, i, None] - ai) for i, ai in enumerate((ax, ay, az)))
        pitch = theta[:, b, None] + st.twist_p + ph
        thd, thdd = theta_d[:, b, None] + phd, theta_dd[:, b, None] + phdd
        cp, sp = np.cos(pitch), np.sin(pitch)
        iyy, izz, ip = rot.i_yy_p, rot.i_zz_p, rot.i_p_p
        jyy, jzz, jyz = iyy * cp ** 2 + izz * sp ** 2, iyy * sp ** 2 + izz * cp ** 2, (iyy - izz) * sp * cp
        hx, hy, hz = ip * thdd - om ** 2 * jyz, om * thd * (jyy + ip - jzz), 2 * om * thd * jyz
        force[:, b] = np.stack([lx.sum(1), ly.sum(1), lz.sum(1)], -1)
        moment[:, b] = np.stack([(v * lz - w * ly - hx).sum(1), (w * lx - px * lz - hy).sum(1),
                                 (px * ly - v * lx - hz).sum(1)], -1)
    return force, moment


@pytest.fixture(scope='module')
def truth_trim(ep):
    return trimmed_rotor(ep, None, ep.truth, 128, ep.truth_structure)


@pytest.fixture(scope='module')
def filter_trim(ep):
    return trimmed_rotor(ep, None, ep.filter)


def test_vacuum_linearization_is_the_modal_basis(ep):
    vac = ep.replace(air_density=0.0, gravity=0.0, structural_damping=0.0)
    rot = ElasticRotor(vac, None, 6)
    controls = np.array([vac.reference_collective, 0.0, 0.0, 0.0])
    f, _ = _jacobians(lambda x, w, t: rot.evaluate(x, t, controls, w), np.zeros((1, rot.n_x)),
                      np.zeros((1, 6)), np.zeros(1), np.full(rot.n_x, 1e-6), np.ones(6))
    n = rot.n
    stiff = -f[0][2 * n:, :2 * n]
    expected = np.diag(np.tile(rot.modes[0].omega ** 2, 2))
    np.testing.assert_allclose(stiff, expected, atol=1e-5 * expected.max())


def test_second_order_form_against_the_exact_form(ep, truth_trim):
    """The fast modal form (structural terms to second order in the deflections, the filters')
    against the form exact in the total pitch (the truth's): their difference vanishes faster
    than quadratically with the deflection, and is below 1 % at the trimmed deflection."""
    rot = ElasticRotor(ep, None, ep.truth, structural='second_order')
    ref = ElasticRotor(ep, None, ep.truth, structural='exact')
    trim = truth_trim[1]
    x, t = trim.orbit[:16], np.arange(16) * 0.003
    diffs = []
    for s in (0.5, 1.0):
        xs = x.copy()
        xs[:, :2 * rot.n] *= s
        a, b = rot.evaluate(xs, t, trim.controls), ref.evaluate(xs, t, trim.controls)
        diffs.append(np.abs(a - b).max() / np.abs(b[:, 2 * rot.n:]).max())
    assert diffs[1] < 1e-2 and diffs[0] < diffs[1] / 6.0
    with pytest.raises(ValueError, match='structural'):
        ElasticRotor(ep, None, 2, structural='points')


def test_hub_loads_are_the_force_summation(ep, truth_trim):
    rot_air, trim = truth_trim
    rot = ElasticRotor(ep.replace(air_density=0.0), None, ep.truth, structural='exact')  # no aero
    x, t = trim.orbit[:6], np.arange(6) * 0.01
    for s in (1.0, 3.0):
        xs = x.copy()
        xs[:, :2 * rot.n] *= s
        force, moment = hub_reference(rot, xs, t, trim.controls)
        _, snap = rot.evaluate(xs, t, trim.controls, snapshot=True)
        np.testing.assert_allclose(snap['root_force'], force, rtol=0, atol=1e-6 * np.abs(force).max())
        np.testing.assert_allclose(snap['root_moment'], moment, rtol=0, atol=1e-7 * np.abs(moment).max())


def test_static_hub_load_is_the_blade_weight(ep):
    """Rotor at rest in vacuum, blades drooping in static equilibrium under gravity: the hub
    carries the weight of the two blades (the force summation closes whatever the modes)."""
    still = ep.replace(rotor_speed=0.0, air_density=0.0)
    rot = ElasticRotor(still, None, 6)
    weight = 2 * ep.mass_per_length * ep.blade_length * ep.gravity
    for alpha in (0.0, 0.1):
        controls = [0.1, 0.0, 0.0, alpha]
        x = np.zeros((1, rot.n_x))
        for _ in range(20):        # Newton on the static equilibrium eta'' = 0
            f, _ = _jacobians(lambda xx, w, t: rot.evaluate(xx, t, controls, w), x, np.zeros((1, 6)),
                              np.zeros(1), np.full(rot.n_x, 1e-7), np.ones(6))
            n2 = 2 * rot.n
            acc = rot.evaluate(x, np.zeros(1), controls)[0, n2:]
            x[0, :n2] -= np.linalg.solve(f[0][n2:, :n2], acc)
        xdot, snap = rot.evaluate(x, np.zeros(1), controls, snapshot=True)
        assert np.abs(xdot).max() < 1e-9
        tip = snap['tip_flap_displacement'][0]
        assert np.all(tip < -0.5)                         # a soft blade droops at rest
        expected = weight * np.array([np.sin(alpha), 0.0, -np.cos(alpha)])
        np.testing.assert_allclose(snap['hub_wrench'][0, :3], expected, atol=1e-6 * weight)
        if alpha == 0.0:   # point-symmetric droop: no moment (tilted, the radial gravity differs)
            np.testing.assert_allclose(snap['hub_wrench'][0, 3:], 0.0, atol=1e-6 * weight)


def test_trim(ep, truth_trim, filter_trim):
    for rot, trim in (truth_trim, filter_trim):
        assert trim.residual < 1e-8 and trim.periodicity < 1e-8
        assert trim.thrust == pytest.approx(rot.target_lift, rel=1e-8)
        assert abs(trim.mean_wrench[3]) < 1e-3 and abs(trim.mean_wrench[4]) < 1e-3
        deg = np.degrees(trim.controls)
        assert 9.0 < deg[0] < 10.5 and -1.5 < deg[1] < 0.0 and -6.0 < deg[2] < -4.0 and 8 < deg[3] < 10
    # crack hypotheses retrim from the undamaged orbit in a few Newton steps
    rot, trim = trimmed_rotor(ep, ep.default_crack(0.35), ep.filter)
    assert trim.iterations <= 3 and trim.residual < 1e-8


def test_identical_blades_give_even_harmonics_only(ep, hub):
    y0 = reference_output(ep, None, hub)
    h0 = harmonic_amplitudes(y0, 8)
    even, odd = h0[0::2].max(), h0[1::2].max()
    assert odd < 1e-7 * even
    y1 = reference_output(ep, ep.default_crack(0.15), hub)
    h1 = harmonic_amplitudes(y1 - y0, 4)
    assert h1[1, 2] > 20.0                  # the cracked blade adds a 1/rev vertical force


def test_filter_models_are_stable_periodic_linear_models(ep, hub):
    fields = {f.name for f in dataclasses.fields(LinearRotorModel)}
    for crack in bank_hypotheses(ep):
        lin = linear_model(ep, crack, hub)
        assert isinstance(lin, LinearRotorModel) and fields <= set(vars(lin))
        n = 4 * ep.filter
        assert lin.phi.shape == (128, n, n) and lin.h.shape == (128, 6, n)
        assert lin.gamma.shape == (128, n, 6) and lin.d.shape == (128, 6, 6)
        assert lin.channels == hub.channels
        mult = np.abs(lin.floquet_multipliers())
        assert mult.max() < 0.9                # the lag mode, aerodynamically and structurally damped
        model = discrete_model(lin)
        assert isinstance(model, DiscreteModel) and model.name == lin.name


def test_periodic_output_of_the_filters(ep, hub):
    """y_trim of a filter is its own hypothesis's trimmed hub loads with the truth's modes;
    the reduced model's own would carry the modal-truncation bias (~100 N at 2/rev)."""
    for crack in (None, ep.default_crack(0.55)):
        lin = linear_model(ep, crack, hub)
        np.testing.assert_allclose(lin.y_trim, reference_output(ep, crack, hub), rtol=0, atol=1e-9)
    reduced = linear_model(ep, None, hub, periodic='reduced')
    bias = harmonic_amplitudes(reduced.y_trim - linear_model(ep, None, hub).y_trim, 4)
    assert 100.0 < bias.max() < 600.0


def test_linearization_is_first_order(filter_trim, ep, hub):
    rot, trim = filter_trim
    lin = linear_model(ep, None, hub)
    with single_blas_thread():
        e2, e3 = linearization_error(rot, trim, lin, 1e-2), linearization_error(rot, trim, lin, 1e-3)
    assert e3 < 1e-3 and e3 < 0.3 * e2


def test_retained_modes_capture_the_hub_loads(ep, hub):
    """Modal truncation: (1) the filters' modes reproduce the crack signature and (2) the hub-load
    scatter under process noise of the truth's modes; (3) the truth's modes reproduce the trimmed
    hub loads of a 24-mode blade."""
    crack, so = ep.default_crack(0.15), 'second_order'
    sig_t = (reference_output(ep, crack, hub, n_modes=ep.truth, structural=so)
             - reference_output(ep, None, hub, n_modes=ep.truth, structural=so))
    sig_f = (reference_output(ep, crack, hub, n_modes=ep.filter, structural=so)
             - reference_output(ep, None, hub, n_modes=ep.filter, structural=so))
    assert rms(sig_f - sig_t) < 0.1 * rms(sig_t)
    std_f = output_scatter(linear_model(ep, None, hub, periodic='reduced'))
    std_t = output_scatter(linear_model(ep, None, hub, n_modes=ep.truth, periodic='reduced'))
    np.testing.assert_allclose(std_f, std_t, rtol=0.1)
    rot = ElasticRotor(ep, None, 24)
    with single_blas_thread():
        trim = solve_trim(rot, 128, substeps=2)
    _, snap = rot.evaluate(trim.orbit[:128], np.arange(128) * 2 * np.pi / (ep.rotor_speed * 128),
                           trim.controls, snapshot=True)
    y24 = hub.measure(snap)
    y16 = reference_output(ep, None, hub, n_modes=ep.truth, structural=so)
    assert rms(y16 - y24) < 15.0                       # of a 38.7 kN thrust, 9.2 kN 2/rev
    assert harmonic_amplitudes(y16 - y24, 4).max() < 40.0


def test_truth_simulation(ep, hub):
    """Runs are seeded per run (independent of the batch), the noise-free truth stays on its
    trimmed orbit, and process noise makes the hub loads scatter as the linear model predicts."""
    crack = ep.default_crack(0.35)
    one = simulate_truth(ep, crack, hub, n_runs=1, n_revs=1, seed=3)
    three = simulate_truth(ep, crack, hub, n_runs=3, n_revs=1, seed=3)
    np.testing.assert_allclose(one.z[0], three.z[0], rtol=1e-10, atol=1e-8)
    assert not np.allclose(three.z[0], three.z[1])
    quiet = simulate_truth(ep, crack, hub, n_runs=1, n_revs=2, process_noise=False)
    y = reference_output(ep, crack, hub)
    np.testing.assert_allclose(quiet.z_clean[0], np.tile(y, (2, 1)), atol=1e-5 * np.abs(y).max())
    assert quiet.phase[0] == 0 and quiet.z.shape == (1, 256, 6)
    noisy = simulate_truth(ep, None, hub, n_runs=40, n_revs=3, seed=1)
    scatter = noisy.z_clean - np.tile(reference_output(ep, None, hub), (3, 1))[None]
    # the runs start on the trimmed orbit: the linear model's covariance from zero, same window
    # (the lag mode, Floquet multiplier 0.84/rev, takes a few revolutions to settle)
    lin = linear_model(ep, None, hub, n_modes=ep.truth, periodic='reduced')
    q = np.diag(lin.noise_sigma ** 2)
    p = np.zeros(lin.phi.shape[1:])
    var = np.zeros(6)
    for k in range(3 * 128):
        ph = k % 128
        if k >= 128:
            var += np.diag(lin.h[ph] @ p @ lin.h[ph].T + lin.d[ph] @ q @ lin.d[ph].T)
        p = lin.phi[ph] @ p @ lin.phi[ph].T + lin.gamma[ph] @ q @ lin.gamma[ph].T
    predicted = np.sqrt(var / 256)
    np.testing.assert_allclose(scatter[:, 128:].std(axis=(0, 1)), predicted, rtol=0.2)
