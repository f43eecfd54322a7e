"""The physical crack (issue 15 item 4): an open edge crack of depth ratio a/h as local flap,
chord and torsion compliances (elastic/fracture.py), exact in its element and independent of
the mesh."""
import numpy as np
import pytest

from hums_truth.elastic import fracture
from hums_truth.elastic.beam import DOF_PER_NODE, PHI, W
from hums_truth.elastic.blade import BladeStructure
from hums_truth.elastic.hypotheses import check_hypothesis_mesh, reference_output
from hums_truth.elastic.params import Crack, CrackDepthError, ElasticParams


def test_ostachowicz_krawczuk_polynomial_is_the_bending_energy_integral():
    """f(a/h) of O&K (1991) equals int_0^alpha s F_bending(s)^2 ds with Tada's bending factor
    (the same Paris/Castigliano integral the chord and torsion compliances use) to 1 %."""
    for alpha in (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6):
        f = float(fracture.flap_function(alpha))
        assert f == pytest.approx(fracture.bending_integral(alpha), rel=0.01)
    # shallow-crack limit: F(0) = 1.12 (free surface), so f -> 1.12^2 alpha^2 / 2
    assert float(fracture.flap_function(1e-3)) == pytest.approx(1.12 ** 2 / 2 * 1e-6, rel=0.01)
    # mode III has no free-surface factor: F_III(0) = 1
    assert fracture.torsion_function(1e-3) == pytest.approx(1e-6 / 2, rel=0.01)


def test_compliances_grow_monotonically_with_depth():
    alphas = np.linspace(0.02, 0.6, 30)
    for kind in ('flap', 'chord', 'torsion'):
        lengths = [fracture.compliance_lengths(a, 0.0912, 0.3)[kind] for a in alphas]
        assert np.all(np.diff(lengths) > 0), kind


def _static_tip(ep, crack, dof):
    """Tip response of the non-rotating untwisted cantilever to a unit tip load at `dof`."""
    st = BladeStructure(ep, crack)
    k = st.stiffness_matrix(0.0, 0.0, twist=False)
    f = np.zeros(st.n_dof)
    f[st.n_dof - DOF_PER_NODE + dof] = 1.0
    return np.linalg.solve(k, f)[st.n_dof - DOF_PER_NODE + dof]


@pytest.mark.parametrize('location', [0.2, 0.47, 0.5, 0.83])
def test_cracked_element_is_exact_for_a_static_cantilever(ep, location):
    """A unit tip force deflects the tip by L^3/(3 EI) + c (L - l_c)^2 (the spring's rotation
    c M(l_c) carried to the tip), a unit tip torque twists it by L/GJ + c_T: the cracked element
    reproduces both to 1e-6 on any mesh and at any crack position (0.5 is a node of 42)."""
    alpha = 0.3
    lengths = fracture.compliance_lengths(alpha, ep.section_thickness, ep.poisson_ratio)
    span = ep.radius - ep.root_offset
    arm = ep.radius - location * ep.radius
    for elements in (21, 42):
        e2 = ep.replace(elements=elements)
        crack = Crack(location, depth_ratio=alpha)
        bend = span ** 3 / (3 * ep.ei_flap) + lengths['flap'] / ep.ei_flap * arm ** 2
        assert _static_tip(e2, crack, W) == pytest.approx(bend, rel=1e-6)
        twist = span / ep.gj + lengths['torsion'] / ep.gj
        assert _static_tip(e2, crack, PHI) == pytest.approx(twist, rel=1e-6)
        assert _static_tip(e2, None, W) == pytest.approx(span ** 3 / (3 * ep.ei_flap), rel=1e-9)


def test_source_crack_equivalent_depth(ep):
    """The source's crack (5 % of one element) has the compliance length of a physical crack of
    a/h ~0.14 (flap) .. 0.21 (chord) on 21 elements; on 42 elements it is half as large."""
    eq = {}
    for elements in (21, 42):
        length = fracture.element_fraction_compliance(ep.reduction, ep.blade_length / elements)
        eq[elements] = {k: fracture.equivalent_depth_ratio(k, length, ep.section_thickness,
                                                           ep.poisson_ratio)
                        for k in ('flap', 'chord', 'torsion')}
        back = fracture.compliance_lengths(eq[elements]['flap'], ep.section_thickness, ep.poisson_ratio)
        assert back['flap'] == pytest.approx(length, rel=1e-6)
    assert 0.12 < eq[21]['flap'] < 0.16 and 0.18 < eq[21]['chord'] < 0.23
    assert all(eq[42][k] < eq[21][k] for k in eq[21])


def test_bad_depth_ratio_and_physical_bank(ep):
    for bad in (0.0, -0.1, 0.7, float('nan'), 'deep'):
        with pytest.raises(CrackDepthError, match='depth ratio'):
            Crack(0.3, depth_ratio=bad)
    # a physical crack needs no mesh boundary margin: 0.5 is a node of the 42-element mesh
    physical = ep.replace(elements=42, crack_definition='depth')
    assert check_hypothesis_mesh(physical) == {}
    assert physical.default_crack(0.5).depth_ratio == ep.depth_ratio
    with pytest.raises(Exception, match='elements = 42'):
        check_hypothesis_mesh(ep.replace(elements=42))
    assert isinstance(ep, ElasticParams) and ep.crack_definition == 'element_fraction'


def test_physical_crack_hub_signature_converges_with_the_mesh_and_grows_with_depth(ep, hub):
    """The trimmed hub-load signature of a physical crack (6 modes, 64 samples/rev) on 21 and 42
    elements agrees to 5 % rms; it grows monotonically with a/h (measured 29 N at a/h 0.2)."""
    n, modes = 64, ep.filter
    signatures = {}
    for elements in (21, 42):
        e2 = ep.replace(elements=elements)
        base = reference_output(e2, None, hub, n, modes)
        signatures[elements] = reference_output(e2, Crack(0.2, depth_ratio=0.2), hub, n, modes) - base
    rms = {k: float(np.sqrt(np.mean(s ** 2))) for k, s in signatures.items()}
    diff = float(np.sqrt(np.mean((signatures[42] - signatures[21]) ** 2)))
    assert diff < 0.05 * rms[42]
    base = reference_output(ep, None, hub, n, modes)
    growth = [rms[21]] + [float(np.sqrt(np.mean((reference_output(ep, Crack(0.2, depth_ratio=a), hub, n, modes)
                                                 - base) ** 2))) for a in (0.3, 0.4)]
    small = float(np.sqrt(np.mean((reference_output(ep, Crack(0.2, depth_ratio=0.1), hub, n, modes)
                                   - base) ** 2)))
    assert np.all(np.diff([small] + growth) > 0)
    assert 10.0 < rms[21] < 100.0
