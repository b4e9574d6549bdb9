"""Tests of marl_vaa.physics against closed forms, independent quadrature and brute force.

Each test is built so that it fails if the physics is wrong (not merely if the code changes):
analytic array factors, the sinc-coupling identity checked by quadrature, the N bound, the
hemisphere artefact, a linear array whose sidelobe level is known, and the fixed-phase amplitude
oracle against its S ~ I closed form and random search. Whole file: well under a minute on 2 cores.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_vaa.physics import (
    SAMPLER_NAMES,
    FibonacciSampler,
    GridSampler,
    RefinedSampler,
    amplitude_oracle,
    array_factor,
    coupling_matrix,
    directivity,
    directivity_quadrature,
    fibonacci_directions,
    grid_directions,
    inside_mainlobe,
    mainlobe_radius,
    make_sampler,
    max_sidelobe_level,
    phase_errors,
    phase_rule_weights,
    steering_phases,
    to_db,
    wavenumber,
)

LAM = 0.1
K = 2 * math.pi / LAM
BS = np.array([325.0, 25.0, 0.0])


def paper_swarm(n, seed, d_min=0.5):
    """Paper geometry: x, y uniform in [0, 50] m, z in [30, 50] m, pairwise >= d_min; BS direction from
    the centroid; phases calibrated with the centroid as reference. -> (r, phases, u0, centroid)."""
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:
        p = np.r_[rng.uniform(0, 50, 2), rng.uniform(30, 50)]
        if all(np.linalg.norm(p - q) >= d_min for q in pts):
            pts.append(p)
    r = np.array(pts)
    c = r.mean(0)
    u0 = (BS - c) / np.linalg.norm(BS - c)
    return r, steering_phases(r, u0, LAM, reference=c), u0, c


def db(x):
    return 10 * np.log10(x)


def ula(n, spacing, axis=0):
    r = np.zeros((n, 3))
    r[:, axis] = np.arange(n) * spacing
    return r


# ----------------------------------------------------------------------------------------------
# array factor
# ----------------------------------------------------------------------------------------------

def test_wavenumber():
    assert wavenumber(0.1) == pytest.approx(2 * math.pi / 0.1)
    with pytest.raises(ValueError):
        wavenumber(0.0)


def test_array_factor_single_element():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(1, 3)) * 10
    a = np.array([0.7 * np.exp(1j * 0.3)])
    u = fibonacci_directions(50, dtype=torch.float64).numpy()
    af = array_factor(r, a, u, LAM)
    np.testing.assert_allclose(af, a[0] * np.exp(1j * K * u @ r[0]), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.abs(af), 0.7, rtol=1e-12)


def test_array_factor_two_elements_analytic():
    d, dphi = 0.137, 0.9
    r = np.array([[0.0, 0, 0], [d, 0, 0]])
    a = np.array([1.0, np.exp(1j * dphi)])
    u = fibonacci_directions(200, dtype=torch.float64).numpy()
    p = np.abs(array_factor(r, a, u, LAM)) ** 2
    np.testing.assert_allclose(p, 2 + 2 * np.cos(K * d * u[:, 0] + dphi), atol=1e-10)


def test_array_factor_numpy_and_torch_parity():
    r, ph, u0, _ = paper_swarm(8, 1)
    a = 0.5 * np.exp(1j * ph)
    u = fibonacci_directions(64, dtype=torch.float64).numpy()
    af_np = array_factor(r, a, u, LAM)
    assert isinstance(af_np, np.ndarray) and af_np.dtype == np.complex128 and af_np.shape == (64,)
    af_t = array_factor(torch.from_numpy(r), torch.from_numpy(a), torch.from_numpy(u), LAM)
    assert isinstance(af_t, torch.Tensor) and af_t.dtype == torch.complex128
    np.testing.assert_allclose(af_t.numpy(), af_np, rtol=0, atol=1e-12)
    # float32 tensors compute in complex64; relative phase error ~ k |r| eps32 ~ 1e-3
    af_32 = array_factor(torch.from_numpy(r).float(), torch.from_numpy(a).to(torch.complex64),
                         torch.from_numpy(u).float(), LAM)
    assert af_32.dtype == torch.complex64
    np.testing.assert_allclose(af_32.numpy(), af_np, atol=0.02)
    # scalar results come back as Python floats for numpy inputs
    assert isinstance(directivity(r, a, u0, LAM), float)


def test_batched_leading_dims():
    rng = np.random.default_rng(2)
    n = 5
    r = np.stack([np.stack([paper_swarm(n, 10 * i + j)[0] for j in range(3)]) for i in range(2)])  # (2,3,N,3)
    ph = rng.uniform(-np.pi, np.pi, (2, 3, n))
    a = rng.uniform(0.2, 1, (2, 3, n)) * np.exp(1j * ph)
    u = fibonacci_directions(7, dtype=torch.float64).numpy()
    u0 = np.array([0.9, 0.1, -0.2]) / np.linalg.norm([0.9, 0.1, -0.2])
    af = array_factor(r, a, u, LAM)
    assert af.shape == (2, 3, 7)
    d = directivity(r, a, u0, LAM)
    assert d.shape == (2, 3)
    sp = steering_phases(r, u0, LAM, reference=r.mean(-2))
    assert sp.shape == (2, 3, n)
    assert coupling_matrix(r, LAM).shape == (2, 3, n, n)
    rad = mainlobe_radius(r, a, u0, LAM)
    assert rad.shape == (2, 3, 16)
    m = max_sidelobe_level(r, a, u0, LAM, sampler=FibonacciSampler(512))
    assert m.shape == (2, 3)
    w, dor = amplitude_oracle(r, ph, u0, LAM)
    assert w.shape == (2, 3, n) and dor.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(af[i, j], array_factor(r[i, j], a[i, j], u, LAM), atol=1e-12)
            assert d[i, j] == pytest.approx(directivity(r[i, j], a[i, j], u0, LAM), rel=1e-12)
            np.testing.assert_allclose(sp[i, j], steering_phases(r[i, j], u0, LAM, reference=r[i, j].mean(0)),
                                       atol=1e-9)
            assert m[i, j] == pytest.approx(max_sidelobe_level(r[i, j], a[i, j], u0, LAM,
                                                               sampler=FibonacciSampler(512)), abs=1e-9)
            assert dor[i, j] == pytest.approx(amplitude_oracle(r[i, j], ph[i, j], u0, LAM)[1], rel=1e-9)


# ----------------------------------------------------------------------------------------------
# directivity
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("n", [8, 16])
def test_directivity_closed_form_matches_sphere_quadrature(n):
    # The 1-deg quadrature cannot resolve the lobes; its error on the ~N^2 oscillating cross terms is
    # swarm-dependent: 0.01-0.035 dB seen on this geometry (a quoted 0.03 dB is typical, not a
    # bound), so 0.05 dB at 1 deg, and the quadrature must converge onto the closed form at 0.25 deg.
    r, ph, u0, _ = paper_swarm(n, 100 + n)
    for a in (np.exp(1j * ph), np.random.default_rng(n).uniform(0, 1, n) * np.exp(1j * ph)):
        d = db(directivity(r, a, u0, LAM))
        dq = db(directivity_quadrature(r, a, u0, LAM, step_deg=1.0))
        assert abs(d - dq) < 0.05, (d, dq)
    if n == 16:  # (the swarm where 1 deg was worst)
        d = db(directivity(r, np.exp(1j * ph), u0, LAM))
        assert abs(d - db(directivity_quadrature(r, np.exp(1j * ph), u0, LAM, step_deg=0.25))) < 0.01


@pytest.mark.parametrize("n", [8, 16])
def test_uniform_calibrated_directivity_is_n(n):
    r, ph, u0, _ = paper_swarm(n, 200 + n)
    a = np.exp(1j * ph)
    d = directivity(r, a, u0, LAM)
    # exact bound for co-phased unit weights: D = N^2 / (N + sum_{i != j} S_ij cos(.)) <= N^2 / (N - sum |S_ij|)
    s = coupling_matrix(r, LAM)
    off = np.abs(s - np.eye(n)).sum()
    assert d <= n ** 2 / (n - off) + 1e-12
    assert abs(db(d) - db(n)) < 0.05  # 9.03 dB / 12.04 dB
    assert db(d) <= db(n) + 0.05


def test_upper_hemisphere_is_plus_3db_for_16():
    # the paper's 15 dB for 16 UAVs: 12.04 dB (sphere) + 3.01 dB (normalising by the upper hemisphere)
    n = 16
    r, ph, u0, _ = paper_swarm(n, 200 + n)
    a = np.exp(1j * ph)
    d = directivity(r, a, u0, LAM)
    dh = directivity(r, a, u0, LAM, domain="upper_hemisphere")
    assert db(dh) - db(d) == pytest.approx(10 * math.log10(2), abs=0.05)  # the paper's +3.01 dB
    dhq = directivity_quadrature(r, a, u0, LAM, step_deg=0.5, domain="upper_hemisphere")
    assert abs(db(dh) - db(dhq)) < 0.05


@pytest.mark.parametrize("d", [0.01, 0.025, 0.05, 0.0731, 0.1, 0.37, 3.3])
def test_two_element_directivity_exact(d):
    r = np.array([[0.0, 0, 0], [d, 0, 0]])
    u0 = np.array([0.0, 0, 1])  # broadside
    a = np.ones(2, complex)
    expected = 2 / (1 + math.sin(K * d) / (K * d))
    assert directivity(r, a, u0, LAM) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("d", [0.02, 0.05, 0.08])
def test_two_element_directivity_by_independent_quadrature(d):
    # strong coupling (d < lambda): the sinc term matters and quadrature resolves the pattern
    r = np.array([[0.0, 0, 0], [d, 0, 0]])
    a = np.ones(2, complex)
    u0 = np.array([0.0, 0, 1])
    expected = 2 / (1 + math.sin(K * d) / (K * d))
    assert directivity_quadrature(r, a, u0, LAM, step_deg=1.0) == pytest.approx(expected, rel=1e-3)
    # upper hemisphere of a pair lying in the z = 0 plane: exactly half the power -> exactly 2 D
    # (rel 1e-6: torch.special.bessel_j0 is accurate to ~1e-8 only)
    assert directivity(r, a, u0, LAM, domain="upper_hemisphere") == pytest.approx(2 * expected, rel=1e-6)


def test_directivity_domain_errors():
    r, ph, u0, _ = paper_swarm(3, 0)
    with pytest.raises(ValueError):
        directivity(r, np.exp(1j * ph), u0, LAM, domain="hemisphere")
    with pytest.raises(ValueError):
        directivity_quadrature(r, np.exp(1j * ph), u0, LAM, domain="lower")


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


_coords = st.floats(-30, 30, allow_nan=False, allow_infinity=False)
_swarm = st.lists(st.tuples(_coords, _coords, _coords), min_size=2, max_size=6, unique=True).map(np.array)
_direction = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 0.1).map(_unit)
_prop = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _d(r, w, ph, u0):
    return directivity(r, w * np.exp(1j * ph), u0, LAM)


@_prop
@given(_swarm, _direction, st.tuples(_coords, _coords, _coords), st.integers(0, 2 ** 31))
def test_directivity_translation_invariant(r, u0, shift, seed):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.1, 1, len(r))
    jitter = rng.normal(0, 0.01, r.shape)  # phases calibrated, then elements moved by ~1 cm
    ph = steering_phases(r, u0, LAM, reference=r.mean(0))
    d0 = _d(r + jitter, w, ph, u0)
    t = np.array(shift)
    # re-steered from the translated positions
    ph_t = steering_phases(r + t, u0, LAM, reference=(r + t).mean(0))
    assert _d(r + t + jitter, w, ph_t, u0) == pytest.approx(d0, rel=1e-6, abs=1e-9)
    # and even with the phases kept: a common shift multiplies AF by a common phase
    assert _d(r + t + jitter, w, ph, u0) == pytest.approx(d0, rel=1e-6, abs=1e-9)


@_prop
@given(_swarm, _direction, st.floats(-10, 10), st.floats(1e-3, 1e3), st.integers(0, 2 ** 31))
def test_directivity_global_phase_and_scale_invariant(r, u0, phi0, scale, seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.1, 1, len(r)) * np.exp(1j * rng.uniform(-np.pi, np.pi, len(r)))
    d0 = directivity(r, a, u0, LAM)
    assert directivity(r, a * np.exp(1j * phi0), u0, LAM) == pytest.approx(d0, rel=1e-9, abs=1e-12)
    assert directivity(r, a * scale, u0, LAM) == pytest.approx(d0, rel=1e-9, abs=1e-12)


@_prop
@given(_swarm, _direction)
def test_zero_excitation_gives_zero_directivity(r, u0):
    assert directivity(r, np.zeros(len(r), complex), u0, LAM) == 0.0
    t = directivity(torch.from_numpy(r), torch.zeros(len(r), dtype=torch.complex128), torch.from_numpy(u0), LAM)
    assert t.item() == 0.0 and not torch.isnan(t)


# ----------------------------------------------------------------------------------------------
# sidelobes
# ----------------------------------------------------------------------------------------------

def _ula_peak_sidelobe_db(n, d, u_null, u_steer):
    """Dense 1-D scan of |sum_n exp(j k x_n (u_x - u_steer))|^2 / N^2 beyond the first null."""
    ux = np.linspace(-1, 1, 400_001)
    ux = ux[np.abs(ux - u_steer) >= u_null - 1e-12]
    af = np.abs(np.exp(1j * K * d * np.outer(np.arange(n), ux - u_steer)).sum(0)) ** 2
    return db(af.max() / n ** 2)


def test_ula_broadside_mainlobe_radius_and_back_fan():
    n, d = 10, LAM / 2
    r = ula(n, d)
    a = np.ones(n, complex)
    u0 = np.array([0.0, 0, 1])
    rad = mainlobe_radius(r, a, u0, LAM)
    # the tangent basis of +z is e1 = +y, e2 = -x: cuts 4 and 12 run along the array axis
    sigma = np.std(r[:, 0], ddof=1)
    step = 3 * LAM / sigma / 256
    for c in (4, 12):
        assert abs(rad[c] - math.asin(LAM / (n * d))) <= step
    # along the array's symmetry axis (cuts 0, 8) there is no null: the cut runs to its end
    assert rad[0] == pytest.approx(3.0) and rad[8] == pytest.approx(3.0)
    # a linear array's beam is a fan (u_x = 0) that comes back around at -z, outside the local
    # first-null region: with mainlobe=None, M of a broadside ULA is 0 dB by definition
    assert max_sidelobe_level(r, a, u0, LAM, sampler=GridSampler(1.0)) == pytest.approx(0.0, abs=1e-9)


@pytest.fixture(scope="module")
def endfire_ula():
    # endfire at spacing lambda/4: no grating lobe, a single main lobe around +x of first-null
    # half-angle acos(1 - lambda / (N d)); sidelobes are cones about x whose peaks are the 1-D ones
    n, d = 10, LAM / 4
    r = ula(n, d)
    u0 = np.array([1.0, 0, 0])
    a = np.exp(1j * steering_phases(r, u0, LAM))
    u_null = LAM / (n * d)
    truth = _ula_peak_sidelobe_db(n, d, u_null, 1.0)
    return r, a, u0, truth


def test_ula_analytic_sidelobe_level(endfire_ula):
    r, a, u0, truth = endfire_ula
    assert truth == pytest.approx(-12.97, abs=0.01)  # N = 10 uniform (-13.26 dB as N -> inf)
    rad = mainlobe_radius(r, a, u0, LAM)
    step = 3 * LAM / np.std(r[:, 0], ddof=1) / 256  # any cut: the tangent basis of +x is y-z
    step = max(step, 3 * LAM / LAM / 256)  # sigma across the axis is clamped to lambda
    np.testing.assert_allclose(rad, math.acos(1 - 0.4), atol=step)
    m_ref = max_sidelobe_level(r, a, u0, LAM, sampler=RefinedSampler(coarse_points=1 << 14, top_k=32))
    assert abs(m_ref - truth) < 0.05
    for s in (FibonacciSampler(4096), GridSampler(1.0), FibonacciSampler(1000, seed=3)):
        m = max_sidelobe_level(r, a, u0, LAM, sampler=s)
        assert m <= truth + 1e-9 and m <= m_ref + 1e-9  # fixed direction sets are lower bounds
        assert m > truth - 1.0  # ... and the lobes are wide enough for them here


def test_samplers_are_lower_bounds_of_refined_on_paper_swarm():
    r, ph, u0, _ = paper_swarm(8, 7)
    a = np.exp(1j * ph)
    refined = RefinedSampler(coarse_points=1 << 20, top_k=256)  # cheaper than the default; same claim
    m_ref, where = max_sidelobe_level(r, a, u0, LAM, sampler=refined, return_direction=True)
    p = np.abs(array_factor(r, a, np.stack([where, u0]), LAM)) ** 2
    assert db(p[0] / p[1]) == pytest.approx(m_ref, abs=1e-9)  # the reported direction has that level
    assert m_ref <= 1e-9  # nothing outside the main lobe exceeds the steered peak of unit weights
    for s in ("fibonacci", FibonacciSampler(4096, seed=1), GridSampler(1.0)):
        assert max_sidelobe_level(r, a, u0, LAM, sampler=s) <= m_ref + 1e-9


@pytest.mark.parametrize("sampler", [FibonacciSampler(2000), GridSampler(3.0)])
def test_float_mainlobe_excludes_exactly_that_cone(sampler):
    r, ph, u0, _ = paper_swarm(6, 3)
    r = r[:, :] * 0.02  # a ~1 m swarm: wide lobes, so the cone matters
    a = np.exp(1j * steering_phases(r, u0, LAM, reference=r.mean(0)))
    u = sampler.directions(dtype=torch.float64).numpy()
    p = np.abs(array_factor(r, a, u, LAM)) ** 2 / np.abs(array_factor(r, a, u0[None], LAM))[0] ** 2
    ang = np.arccos(np.clip(u @ u0, -1, 1))
    for cone in (0.05, 0.2, 0.6):
        m, where = max_sidelobe_level(r, a, u0, LAM, sampler=sampler, mainlobe=cone, return_direction=True)
        assert m == pytest.approx(db(p[ang > cone].max()), abs=1e-9)
        assert math.acos(np.clip(where @ u0, -1, 1)) > cone
    m, where = max_sidelobe_level(r, a, u0, LAM, sampler=RefinedSampler(1 << 12, 16), mainlobe=0.3,
                                  return_direction=True)
    assert math.acos(np.clip(where @ u0, -1, 1)) > 0.3


def test_sampler_by_name_and_object_and_errors():
    r, ph, u0, _ = paper_swarm(5, 4)
    a = np.exp(1j * ph)
    assert max_sidelobe_level(r, a, u0, LAM, sampler="fibonacci") == max_sidelobe_level(
        r, a, u0, LAM, sampler=FibonacciSampler())
    assert max_sidelobe_level(r, a, u0, LAM, sampler="grid") == max_sidelobe_level(
        r, a, u0, LAM, sampler=GridSampler(1.0))
    assert isinstance(make_sampler("grid", step_deg=2.0), GridSampler)
    assert make_sampler("refined", coarse_points=64, top_k=2).top_k == 2
    obj = FibonacciSampler(100)
    assert make_sampler(obj) is obj
    assert set(SAMPLER_NAMES) == {"fibonacci", "grid", "refined"}
    with pytest.raises(ValueError) as e:
        max_sidelobe_level(r, a, u0, LAM, sampler="sobol")
    assert all(name in str(e.value) for name in SAMPLER_NAMES)
    bad = [lambda: FibonacciSampler(3), lambda: GridSampler(0.0), lambda: GridSampler(-1.0),
           lambda: RefinedSampler(top_k=0), lambda: RefinedSampler(coarse_points=4), lambda: RefinedSampler(rounds=0),
           lambda: make_sampler(obj, n_points=5), lambda: make_sampler("grid", step_deg=-2),
           lambda: grid_directions(0.0),
           lambda: max_sidelobe_level(r, a, u0, LAM, mainlobe=-0.1)]
    for f in bad:
        with pytest.raises(ValueError):
            f()


def _small_swarm(n, seed, extent=(5.0, 5.0, 2.0), weights=False):
    """A random ~5 m swarm (lobes ~10x wider than the paper's, so brute force is cheap), steered at a
    random direction; ``weights``: random amplitudes in [0.3, 1] and centimetre position errors."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0, 1, (n, 3)) * np.array(extent)
    u0 = rng.normal(size=3)
    u0 /= np.linalg.norm(u0)
    a = np.exp(1j * steering_phases(r, u0, LAM, reference=r.mean(0)))
    if weights:
        a = a * rng.uniform(0.3, 1.0, n)
        r = r + rng.normal(0, 0.01, r.shape)
    return r, a, u0


@pytest.mark.parametrize("n,seed,weights,mainlobe", [(5, 1, False, None), (8, 2, True, None), (8, 3, False, 0.05),
                                                     (12, 4, True, None)])
def test_refined_agrees_with_dense_brute_force(n, seed, weights, mainlobe):
    from marl_vaa.physics.sidelobes import DenseSampler

    r, a, u0 = _small_swarm(n, seed, weights=weights)
    ref = max_sidelobe_level(r, a, u0, LAM, sampler=DenseSampler(coarse_points=1 << 18, top_k=256), mainlobe=mainlobe)
    m, where = max_sidelobe_level(r, a, u0, LAM, sampler=RefinedSampler(), mainlobe=mainlobe, return_direction=True)
    assert abs(m - ref) <= 0.1
    # the reported direction has that level and lies outside the main lobe
    p = np.abs(array_factor(r, a, np.stack([where, u0]), LAM)) ** 2
    assert db(p[0] / p[1]) == pytest.approx(m, abs=1e-9)
    rad = mainlobe_radius(r, a, u0, LAM) if mainlobe is None else np.array([mainlobe])
    assert not bool(inside_mainlobe(torch.from_numpy(where[None]), torch.from_numpy(u0), torch.from_numpy(rad))[0])
    # fixed direction sets are lower bounds of it
    for s in (FibonacciSampler(4096), GridSampler(1.0)):
        assert max_sidelobe_level(r, a, u0, LAM, sampler=s, mainlobe=mainlobe) <= m + 1e-9


def test_refined_patch_model_and_coverage():
    from marl_vaa.physics import sidelobes as sl

    r, a, u0 = _small_swarm(7, 5)
    pos = torch.from_numpy(r - r.mean(0))
    cov = (pos.T @ pos / len(r))[None]
    k = 2 * math.pi / LAM
    half_extent = k * float(torch.linalg.norm(pos, dim=-1).max())
    groups = sl._sphere_patches(half_extent, cov, k, 1.0, 0.1, LAM)
    dirs = fibonacci_directions(20000, dtype=torch.float64)
    covered = torch.zeros(len(dirs), dtype=torch.bool)
    for uc, e1, e2, s, t, hs, ht in groups:
        # the lattice step is spacing / (k sigma_e) along each tangent direction
        for e, h in ((e1, hs), (e2, ht)):
            sig = torch.einsum("pc,cd,pd->p", e, cov[0], e).sqrt().max()
            assert h == pytest.approx(min(0.1, 1.0 / (k * max(float(sig), LAM))))
        # the separable patch model errs by at most sum |a_i| * tolerance on every lattice direction
        j = len(uc) // 2
        p = sl._patch_power(pos[None], torch.from_numpy(a)[None], k, uc[j:j + 1], e1[j:j + 1], e2[j:j + 1],
                            s[j:j + 1], t[j:j + 1])[0, 0]
        u = sl.RefinedSampler._lattice_directions(uc[j], e1[j], e2[j], s[j], t[j])
        exact = torch.from_numpy(np.abs(array_factor(r, a, u.numpy(), LAM)) ** 2).reshape(p.shape)
        bound = np.abs(a).sum() * sl._PATCH_PHASE_TOL
        assert float((p.double().sqrt() - exact.sqrt()).abs().max()) <= bound + 1e-3
        # every direction lies in some patch's (s, t) box, on the patch's side of the sphere
        ds, dt_ = dirs @ e1.T, dirs @ e2.T
        inside = ((dirs @ uc.T) > 0) & (ds >= s[:, 0] - hs / 2) & (ds <= s[:, -1] + hs / 2) \
            & (dt_ >= t[:, 0] - ht / 2) & (dt_ <= t[:, -1] + ht / 2)
        covered |= inside.any(1)
    assert bool(covered.all())


def test_refined_sampler_parameters_old_and_new():
    # configs written for the dense default name these; they still build and describe themselves
    old = make_sampler("refined", coarse_points=4194304, top_k=1024, rounds=40)
    assert isinstance(old, RefinedSampler) and "coarse_points=4194304" in old.describe()
    assert RefinedSampler().describe() == "refined(spacing=1.0, top_k=1024, rounds=40)"
    # the density floor: coarse_points caps the lattice step, so a larger floor never reads lower here
    r, a, u0 = _small_swarm(6, 7)
    m_floor = max_sidelobe_level(r, a, u0, LAM, sampler=RefinedSampler(coarse_points=1 << 20))
    m = max_sidelobe_level(r, a, u0, LAM, sampler=RefinedSampler())
    assert abs(m_floor - m) <= 0.1
    # a batch gives each swarm's own value
    rs, As, us = zip(*[_small_swarm(6, 10 + i, weights=True) for i in range(3)])
    mb = max_sidelobe_level(np.stack(rs), np.stack(As), np.stack(us), LAM, sampler=RefinedSampler())
    for i in range(3):
        assert mb[i] == pytest.approx(max_sidelobe_level(rs[i], As[i], us[i], LAM, sampler=RefinedSampler()), abs=0.01)
    for bad in (dict(spacing=0.0), dict(chunk=0), dict(coarse_points=4), dict(top_k=0), dict(rounds=0)):
        with pytest.raises(ValueError):
            RefinedSampler(**bad)


def test_fibonacci_and_grid_directions_are_unit_and_cover_sphere():
    for u in (fibonacci_directions(5000, dtype=torch.float64), fibonacci_directions(500, seed=2, dtype=torch.float64),
              grid_directions(5.0, dtype=torch.float64)):
        np.testing.assert_allclose(torch.linalg.norm(u, dim=-1).numpy(), 1.0, atol=1e-12)
    u = fibonacci_directions(5000, dtype=torch.float64)
    np.testing.assert_allclose(u.mean(0).numpy(), 0.0, atol=1e-3)
    # chunked generation equals the whole lattice
    torch.testing.assert_close(fibonacci_directions(5000, start=100, stop=300, dtype=torch.float64), u[100:300])


# ----------------------------------------------------------------------------------------------
# amplitude oracle, phase rule, phase errors
# ----------------------------------------------------------------------------------------------

def _displaced(n, seed, sigma):
    r, ph, u0, c = paper_swarm(n, seed)
    r2 = r + np.random.default_rng(seed + 1).normal(0, sigma, r.shape)
    return r2, ph, u0, c


@pytest.mark.parametrize("n,sigma", [(8, 0.02), (16, 0.03), (16, 0.2)])
def test_oracle_matches_s_identity_closed_form(n, sigma):
    r, ph, u0, c = _displaced(n, 300 + n, sigma)
    delta = phase_errors(r, ph, u0, LAM, reference=c)
    psi = np.linspace(-np.pi, np.pi, 20001)
    closed = (np.maximum(0, np.cos(delta[None] - psi[:, None])) ** 2).sum(-1).max()
    w, d = amplitude_oracle(r, ph, u0, LAM)
    assert abs(db(d) - db(closed)) < 0.05


@pytest.mark.parametrize("n,sigma,spread", [(8, 0.03, 1.0), (16, 0.1, 1.0), (6, 0.0, 0.004)])
def test_oracle_beats_uniform_rule_and_random(n, sigma, spread):
    # spread 0.004: a ~0.2 m cluster, where the sinc coupling is strong and the QP matters
    r, ph, u0, c = paper_swarm(n, 400 + n, d_min=0.5 * spread)
    r = c + (r - c) * spread
    ph = steering_phases(r, u0, LAM, reference=c)
    r = r + np.random.default_rng(n).normal(0, sigma, r.shape)
    w, d = amplitude_oracle(r, ph, u0, LAM)
    assert w.shape == (n,) and np.all(w >= 0) and np.all(w <= 1) and w.max() == pytest.approx(1.0)
    assert d == pytest.approx(directivity(r, w * np.exp(1j * ph), u0, LAM), rel=1e-12)
    tol = 1e-6
    assert d >= _d(r, np.ones(n), ph, u0) * (1 - tol)
    rule = phase_rule_weights(phase_errors(r, ph, u0, LAM))
    assert d >= _d(r, rule, ph, u0) * (1 - tol)
    wr = np.random.default_rng(n + 1).uniform(0, 1, (500, n))
    dr = directivity(np.broadcast_to(r, (500, n, 3)), wr * np.exp(1j * ph), u0, LAM)
    assert d >= dr.max() * (1 - tol)


def test_phase_rule_torch_and_numpy():
    x = np.array([0.0, 1.0, 2.0, -3.0])
    np.testing.assert_allclose(phase_rule_weights(x), np.maximum(0, np.cos(x)))
    torch.testing.assert_close(phase_rule_weights(torch.from_numpy(x)), torch.from_numpy(np.maximum(0, np.cos(x))))


def test_phase_errors_zero_at_calibration_and_track_displacement():
    r, ph, u0, c = paper_swarm(16, 5)
    np.testing.assert_allclose(phase_errors(r, ph, u0, LAM, reference=c), 0.0, atol=1e-9)
    ph0 = steering_phases(r, u0, LAM)
    np.testing.assert_allclose(phase_errors(r, ph0, u0, LAM), 0.0, atol=1e-9)
    dr = np.random.default_rng(0).normal(0, 0.004, r.shape)  # small: no wrapping
    np.testing.assert_allclose(phase_errors(r + dr, ph, u0, LAM, reference=c), K * dr @ u0, atol=1e-9)
    big = phase_errors(r + 0.5 * dr * 100, ph, u0, LAM, reference=c)
    assert np.all(big > -np.pi - 1e-12) and np.all(big <= np.pi + 1e-12)


def test_steering_reference_is_a_common_phase():
    r, _, u0, c = paper_swarm(8, 6)
    ref = np.array([3.0, -7.0, 41.0])
    diff = steering_phases(r, u0, LAM, reference=ref) - steering_phases(r, u0, LAM)
    np.testing.assert_allclose(diff, K * ref @ u0, atol=1e-9)
    u = fibonacci_directions(300, dtype=torch.float64).numpy()
    p1 = np.abs(array_factor(r, np.exp(1j * steering_phases(r, u0, LAM, reference=c)), u, LAM))
    p2 = np.abs(array_factor(r, np.exp(1j * steering_phases(r, u0, LAM)), u, LAM))
    np.testing.assert_allclose(p1, p2, atol=1e-9)
    # co-phased toward u0: |AF(u0)| = sum of amplitudes
    w = np.linspace(0.2, 1, 8)
    af0 = array_factor(r, w * np.exp(1j * steering_phases(r, u0, LAM, reference=c)), u0[None], LAM)
    assert abs(af0[0]) == pytest.approx(w.sum(), rel=1e-12)


@pytest.mark.parametrize("preset", ["paper-8", "paper-16"])
def test_sync_free_mainlobe_mask_equals_the_cpu_one(preset):
    """The accelerator's fixed-shape main-lobe mask is the CPU's near-direction one, also when the BS
    direction falls among the sampler's directions (where the near test finds candidates)."""
    from marl_vaa import SwarmCore, load_env_config

    for mainlobe in (None, 0.2):
        core = SwarmCore(load_env_config(preset, mainlobe=mainlobe), n_envs=16, seed=3)
        core.reset()
        meter = core.meter
        _, u0, _ = meter.geometry(core.positions)
        u0 = u0.clone()
        u0[:8] = meter.directions[torch.arange(8) * 97]  # these envs' BS direction on a sampler direction
        assert not meter.sync_free  # a CPU meter takes the synchronising path by default
        cpu = meter.mainlobe_mask(u0, core.mainlobe)
        meter.sync_free = True
        free = meter.mainlobe_mask(u0, core.mainlobe)
        assert cpu[:8].any(-1).all() and torch.equal(cpu, free)


def test_off_fraction_counts_weights_under_a_hundredth():
    from marl_vaa.physics.beam import OFF_WEIGHT, off_fraction

    w = torch.tensor([[0.0, 0.5 * OFF_WEIGHT, OFF_WEIGHT, 1.0], [0.3, 0.2, 0.1, 0.9]])
    assert off_fraction(w).tolist() == [0.5, 0.0]
