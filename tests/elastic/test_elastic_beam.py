"""Beam elements, closed-form cantilever, Southwell, rotating-beam benchmark, mesh convergence,
crack-to-element map and the bad-input errors (no trim needed: fast)."""
import numpy as np
import pytest

from hums_truth.elastic.beam import (
    Mesh,
    cantilever_bending,
    cantilever_torsion,
    foreshortening,
    shape_rows,
    southwell_coefficient,
)
from hums_truth.elastic.blade import BladeStructure
from hums_truth.elastic.check import cantilever_check, mesh_convergence, southwell_check
from hums_truth.elastic.hypotheses import bank_hypotheses, check_hypothesis_mesh
from hums_truth.elastic.params import (
    Crack,
    CrackLocationError,
    ElasticParameterError,
    ElasticParams,
    MeshError,
    StiffnessReductionError,
)

SPEC_LOCATIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.15, 0.35, 0.55, 0.75)


def test_interpolation_reproduces_cubics_and_foreshortening(ep):
    mesh = Mesh.uniform(0.0, ep.radius, ep.elements)
    q = np.zeros(mesh.n_dof)
    nodes = mesh.nodes[1:]
    q[2::5], q[3::5] = nodes ** 3, 3 * nodes ** 2          # w = r^3 (inside the Hermite space)
    q[0::5], q[1::5] = nodes ** 2, 2 * nodes               # v = r^2
    q[4::5] = nodes                                        # phi = r (linear elements)
    r = np.array([0.0, 0.2, 1.234, 3.55, 7.1])
    rows = shape_rows(mesh, r)
    np.testing.assert_allclose(rows['w'] @ q, r ** 3, atol=1e-12)
    np.testing.assert_allclose(rows['ddw'] @ q, 6 * r, atol=1e-10)
    np.testing.assert_allclose(rows['dv'] @ q, 2 * r, atol=1e-12)
    np.testing.assert_allclose(rows['phi'] @ q, r, atol=1e-12)
    a = foreshortening(mesh, r)
    # int_0^r (v'^2 + w'^2) = 4 r^3 / 3 + 9 r^5 / 5
    np.testing.assert_allclose(np.einsum('i,pij,j->p', q, a, q), 4 * r ** 3 / 3 + 9 * r ** 5 / 5,
                               rtol=1e-12, atol=1e-12)


def test_nonrotating_cantilever_matches_closed_form(ep):
    res = cantilever_check(ep)
    for kind in ('flap', 'lag'):          # Hermite cubics: essentially exact
        assert max(abs(e) for e in res[kind]['relative_error']) < 2e-5
    tors = res['torsion']['relative_error']          # linear elements: O(h^2), from above
    assert 0 < tors[0] < 5e-4 and 0 < tors[1] < 3e-3 and 0 < tors[2] < 1e-2
    # closed forms themselves: (1.875, 4.694, 7.855)^2 sqrt(EI / m L^4), (2k-1) pi/2 sqrt(GJ / I_p L^2)
    s = np.sqrt(ep.ei_flap / (ep.mass_per_length * ep.radius ** 4))
    assert cantilever_bending(1, ep.ei_flap, ep.mass_per_length, ep.radius) == pytest.approx(1.8751 ** 2 * s, rel=1e-4)
    assert cantilever_torsion(2, ep.gj, ep.polar_inertia, ep.radius) == pytest.approx(
        1.5 * np.pi * np.sqrt(ep.gj / (ep.polar_inertia * ep.radius ** 2)))


def test_rotating_beam_against_hodges_rutkowski(ep):
    """Exact first flap frequency of a uniform rotating cantilever (Hodges & Rutkowski, AIAA J.
    19(11), 1981, Table 1): omega sqrt(m L^4 / EI) against lambda = Omega sqrt(m L^4 / EI)."""
    table = {1: 3.6816, 4: 5.5850, 8: 9.2568, 12: 13.1702}
    st = BladeStructure(ep)
    unit = np.sqrt(ep.ei_flap / (ep.mass_per_length * ep.radius ** 4))
    for lam, exact in table.items():
        modes = st.modes(lam * unit, 0.0, 4, twist=False)
        assert modes.frequency('flap 1') / unit == pytest.approx(exact, rel=2e-5)


def test_southwell(ep):
    assert southwell_coefficient(1) == pytest.approx(1.193, abs=5e-4)      # textbook K_1
    res = southwell_check(ep)
    for kind in ('flap', 'lag'):
        for fe, sw in zip(res[kind]['fe_per_rev'], res[kind]['southwell_per_rev']):
            assert fe <= sw * (1 + 1e-9)                  # Rayleigh quotient: an upper bound
            assert fe > 0.94 * sw
    # the soft blade (omega_0 = 0.13/rev) is where Southwell is worst: first flap 5.5 % high
    assert res['flap']['relative_difference'][0] == pytest.approx(-0.0547, abs=2e-3)
    assert abs(res['lag']['relative_difference'][1]) < 1e-3
    # at a low rotation speed (lambda = 3) the estimate is good to 0.2 %
    st = BladeStructure(ep)
    unit = np.sqrt(ep.ei_flap / (ep.mass_per_length * ep.radius ** 4))
    fe = st.modes(3 * unit, 0.0, 3, twist=False).frequency('flap 1')
    assert fe == pytest.approx(np.sqrt((1.8751 ** 2 * unit) ** 2 + 1.1933 * (3 * unit) ** 2), rel=2.5e-3)
    # torsion: omega^2 = omega_0^2 + (k_c^2 - k_f^2)/(k_c^2 + k_f^2) Omega^2 is exact for the
    # uniform blade; the difference is the linear elements' error
    assert all(abs(d) < 1e-2 for d in res['torsion']['relative_difference'])


def test_mesh_convergence(ep):
    res = mesh_convergence(ep, elements=(7, 14, 21, 42))
    change = res['max_relative_change_to_finest']
    assert change['7'] > change['14'] > change['21']
    assert change['21'] < 5e-4
    f21 = res['frequencies_per_rev']['21']
    # the rotating blade at the reference collective: soft in-plane, 1.05/rev flap
    assert f21['lag 1'] == pytest.approx(0.615, abs=5e-3)
    assert f21['flap 1'] == pytest.approx(1.053, abs=5e-3)
    assert 2.9 < f21['torsion 1'] < 3.1


def test_every_spec_location_in_its_own_element(ep):
    mesh = Mesh.uniform(ep.root_offset, ep.radius, ep.elements)
    hosting = mesh.host(SPEC_LOCATIONS)
    assert len(set(hosting.values())) == len(SPEC_LOCATIONS)
    for x, e in hosting.items():
        r = x * ep.radius
        assert mesh.nodes[e] < r < mesh.nodes[e + 1]
        h = mesh.lengths[e]
        assert min(r - mesh.nodes[e], mesh.nodes[e + 1] - r) > 0.09 * h   # well inside
    assert check_hypothesis_mesh(ep) == hosting
    assert [c.location if c else None for c in bank_hypotheses(ep)] == [None, 0.15, 0.35, 0.55, 0.75]


def test_crack_softens_only_its_element(ep):
    crack = ep.default_crack(0.35)
    st0, st1 = BladeStructure(ep), BladeStructure(ep, crack)
    e = st1.crack_element
    inside = st1.e_p == e
    np.testing.assert_allclose(st1.gj[inside], 0.95 * st0.gj[inside])
    np.testing.assert_allclose(st1.ei_flap[inside], 0.95 * st0.ei_flap[inside])
    np.testing.assert_allclose(st1.ei_chord[inside], 0.95 * st0.ei_chord[inside])
    np.testing.assert_array_equal(st1.gj[~inside], st0.gj[~inside])
    np.testing.assert_array_equal(st1.mass_matrix(), st0.mass_matrix())
    f0 = st0.modes(ep.rotor_speed, ep.reference_collective, 6).omega
    f1 = st1.modes(ep.rotor_speed, ep.reference_collective, 6).omega
    assert np.all(f1 < f0) and np.all(f1 > 0.995 * f0)


def test_mesh_errors():
    with pytest.raises(MeshError, match='boundary'):             # 20 elements: 0.1 R is a node
        Mesh.uniform(0.0, 7.1, 20).crack_element(0.1)
    with pytest.raises(MeshError, match='too coarse'):
        Mesh.uniform(0.0, 7.1, 5).host([0.25, 0.3])
    with pytest.raises(MeshError):
        Mesh.uniform(0.5, 7.1, 21).crack_element(0.05)          # inboard of the clamp
    assert issubclass(MeshError, ValueError)
    coarse = ElasticParams.load().replace(elements=10)
    with pytest.raises(MeshError, match='crack locations'):
        check_hypothesis_mesh(coarse)
    with pytest.raises(MeshError):
        BladeStructure(ElasticParams.load().replace(elements=20), Crack(0.5))


@pytest.mark.parametrize('bad', [0.0, 1.0, -0.1, 1.2, float('nan'), 'tip', None])
def test_bad_crack_location(bad):
    with pytest.raises(CrackLocationError, match='crack location'):
        Crack(bad)
    assert issubclass(CrackLocationError, ValueError)


@pytest.mark.parametrize('bad', [0.0, 1.0, 1.5, -0.05, float('inf')])
def test_bad_stiffness_reduction(bad):
    with pytest.raises(StiffnessReductionError, match='stiffness reduction'):
        Crack(0.3, reduction=bad)
    assert issubclass(StiffnessReductionError, ValueError)


def test_parameter_file_validation(tmp_path, ep):
    text = (__import__('importlib').resources.files('hums_truth') / 'data/elastic.yaml').read_text()
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text.replace('gj: 8.6e+4', 'gj: -3.0'))
    with pytest.raises(ElasticParameterError, match='structure.gj'):
        ElasticParams.load(bad)
    bad.write_text(text.replace('  truth_locations: [0.1,', '  truth_locations: [1.1,'))
    with pytest.raises(CrackLocationError, match='truth_locations'):
        ElasticParams.load(bad)
    bad.write_text(text.replace('  reduction: 0.05 ', '  reduction: 0.0 '))
    with pytest.raises(StiffnessReductionError, match='crack.reduction'):
        ElasticParams.load(bad)
    assert ep.ei_flap == 7.6e4 and ep.ei_chord == 1.2e6 and ep.gj == 8.6e4   # the spec's
    assert ep.radius == 7.1 and ep.chord == 0.76 and ep.mass_per_length == 20.0
    assert ep.rotor_speed == 34.0 and ep.advance_ratio == 0.3 and ep.reduction == 0.05
