"""Fuzzing the public API (issue 7): wide legal inputs answer within bounds, illegal ones are refused by name.

Legal inputs span the brief's ranges: N_m 1..64, N_e 2..10^4, d_e and d_m from lambda/10 to
2 lambda, z0 from -5 to 5 m, r from 0.5 m to 10 r_RD (log-uniform), phi in (0, pi), kappa and
delta in (0, 1), radii from 1 mm to 100 m (log-uniform), lossless and lossy strips. Properties:

* closed forms are finite where the chapter defines them; +inf only where documented
  (Delta^+_kappa(r) for r >= r_lim,kappa; Delta_kappa(phi) for N_m = 1 or where 1/sin(phi)
  overflows float64); relative gains lie in [0, 1]; Alg. 1 grids cover their circle;
* a legal-but-extreme input may be refused, but only by a ValueError naming the field
  (e.g. a kappa so small that I^2(a) = kappa lies beyond a_kappa's bounded scan);
* every call returns within ``LIMIT_S`` of CPU time, measured with time.thread_time around the
  call (the calls run in the calling thread; wall time would count other processes' work on a
  loaded machine, and hypothesis' own deadline the example generation and shrinking).

Element-level functions get arrays of a few points; the brute-force references
(depth_limits_exact, coherence_distance_exact) get arrays of at most 500 elements, because
their cost is ~10^3 correlations over all N elements by design, not a loop that may not end.

``NFSIM_FUZZ_EXAMPLES`` scales the number of examples (default 50 per property, ~15 s in CI);
``NFSIM_FUZZ_TIMES=path`` writes the slowest measured call of each function as JSON.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import nfsim

# The brief: "every call under a second". Over 1500 examples per property on the shared 2-core
# machine (load ~3) the slowest calls took 0.35 s (coherence_distance refusing a tiny kappa: the
# bounded a_kappa scan), 0.25 s (polar_grid, 20000 points) and 0.24 s (relative_gain, 640000
# elements): the bound leaves ~3x for a busier machine.
LIMIT_S = 1.0
EXAMPLES = int(os.environ.get("NFSIM_FUZZ_EXAMPLES", "50"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
TIMES: dict[str, float] = {}


@pytest.fixture(scope="module", autouse=True)
def _warm_and_report():
    """Compile the numba kernels and import scipy's special functions before anything is timed."""
    d = nfsim.DMA(n_microstrips=2, n_elements=4)
    nfsim.BeamGain(d, 5.0, 1.0)(np.array([5.0]), np.array([1.0]))
    nfsim.focusing_vector(d, 5.0, 1.0)
    nfsim.depth_limits(nfsim.DMA(n_microstrips=2, n_elements=4, attenuation=0.5), 5.0, 0.5)
    grid = nfsim.polar_grid(d, 5.0, 1.0, 0.1, 0.9)
    for noise in (None, -94.0):
        nfsim.sweep(d, grid, nfsim.channel(d, 5.0, 1.0), noise_dbm=noise, rng=np.random.default_rng(0))
    yield
    path = os.environ.get("NFSIM_FUZZ_TIMES")
    if path:
        with open(path, "w") as fh:
            json.dump(dict(sorted(TIMES.items(), key=lambda kv: -kv[1])), fh, indent=1)


def timed(fn, *args, **kwargs):
    """Call fn and assert it returned (or raised) within LIMIT_S of this thread's CPU time."""
    t0 = time.thread_time()
    try:
        return fn(*args, **kwargs)
    finally:
        dt = time.thread_time() - t0
        name = getattr(fn, "__qualname__", None) or type(fn).__qualname__
        TIMES[name] = max(TIMES.get(name, 0.0), dt)
        assert dt < LIMIT_S, f"{name} took {dt:.2f} s (limit {LIMIT_S} s)"


def refused(exc: BaseException, *fields: str) -> bool:
    """A ValueError/TypeError whose one-line message names one of ``fields``."""
    msg = str(exc)
    return isinstance(exc, (ValueError, TypeError)) and "\n" not in msg and any(f"'{f}'" in msg for f in fields)


# -- strategies ---------------------------------------------------------------------------------------
LAM = 0.01


@st.composite
def dmas(draw, max_elements: int = 64 * 10**4, lossy: bool = True) -> nfsim.DMA:
    nm = draw(st.integers(1, 64))
    ne = draw(st.integers(2, max(2, min(10**4, max_elements // nm))))
    alpha = draw(st.sampled_from([0.0, 0.7381, 5.0]) | st.floats(0.0, 5.0)) if lossy else 0.0
    return nfsim.DMA(
        n_microstrips=nm, n_elements=ne, wavelength=LAM,
        element_spacing=draw(st.floats(LAM / 10, 2 * LAM)), microstrip_spacing=draw(st.floats(LAM / 10, 2 * LAM)),
        height=draw(st.floats(-5.0, 5.0)), attenuation=alpha,
    )


unit = st.floats(0.0, 1.0)
open_unit = st.floats(0.0, 1.0, exclude_min=True, exclude_max=True)  # kappa, delta
angle = st.floats(0.0, math.pi, exclude_min=True, exclude_max=True)  # phi in (0, pi)


def log_between(lo: float, hi: float, u: float) -> float:
    """Map u in [0, 1] log-uniformly onto [lo, hi]."""
    return float(np.clip(math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))), lo, hi))


def polar_range(dma: nfsim.DMA, u: float) -> float:
    """r from 0.5 m to 10 r_RD (at least to 1 m: a tiny array has r_RD of a fraction of a millimetre)."""
    return log_between(0.5, max(10 * dma.rayleigh_distance, 1.0), u)


def radius_of(u: float) -> float:
    return log_between(1e-3, 100.0, u)


TINY = nfsim.DMA(n_microstrips=1, n_elements=2, element_spacing=LAM / 10, microstrip_spacing=LAM / 10, height=0.0)
LOSSY_TALL = nfsim.DMA(n_microstrips=2, n_elements=2, height=0.0, attenuation=5.0)


# -- closed forms of Sec. 3 -----------------------------------------------------------------------------
@FUZZ
@given(dma=dmas(), u=unit, kappa=open_unit)
# the lossy scan of a_kappa took ~0.75 s (up to 1.4 s loaded) to refuse a tiny kappa: now ~0.2 s
@example(dma=LOSSY_TALL, u=0.5, kappa=5e-324)
# z0 = -1.2e-80 m sent scipy's Fresnel integrals into denormals: the same refusal took 2.7 s
@example(dma=nfsim.DMA(n_microstrips=6, n_elements=310, element_spacing=0.00356, height=-1.248730612503582e-80),
         u=0.73, kappa=1.486943040114366e-151)
def test_depth_limits_finite_and_infinite_only_beyond_r_lim(dma, u, kappa):
    r = polar_range(dma, u)
    try:
        minus, plus = timed(nfsim.depth_limits, dma, r, kappa)
    except ValueError as exc:
        assert refused(exc, "kappa"), exc
        return
    r_lim = float(timed(nfsim.focus_limit_range, dma, kappa))
    assert np.isfinite(r_lim) and r_lim > 0
    assert np.isfinite(minus) and 0 < minus < r
    if r < r_lim:
        assert np.isfinite(plus) and plus > 0
    else:
        assert plus == np.inf  # documented: Delta^+ is +inf for r >= r_lim,kappa
    a = float(timed(nfsim.a_kappa, dma, kappa))
    i = float(timed(nfsim.range_correlation, dma, a))
    assert i == pytest.approx(math.sqrt(kappa), abs=1e-6)  # a_kappa solves I^2(a) = kappa


@FUZZ
@given(dma=dmas(), x=st.floats(0.0, 1e4), phi=angle, discrete=st.booleans())
def test_range_correlation_in_unit_interval(dma, x, phi, discrete):
    i = float(timed(nfsim.range_correlation, dma, x, discrete=discrete))
    assert 0.0 <= i <= 1.0
    k = float(timed(nfsim.range_correlation_factor, dma, x, phi))  # I(x) times a factor <= 1 (Statement 1)
    assert np.isfinite(k) and k <= float(nfsim.range_correlation(dma, x))


@FUZZ
@given(dma=dmas(), phi=angle, kappa=open_unit)
# 1/sin(phi) overflowed with a RuntimeWarning (an error under pytest) at phi = 5e-324
@example(dma=nfsim.DMA(n_microstrips=2, n_elements=2), phi=5e-324, kappa=0.5)
# zeta_kappa's bracket failed (a nameless scipy ValueError) for kappa below L(pi)^2 ~ 1e-32
@example(dma=nfsim.DMA(n_microstrips=2, n_elements=2), phi=1.0, kappa=5e-324)
def test_angular_width_and_limits(dma, phi, kappa):
    width = float(timed(nfsim.angular_width, dma, phi, kappa))
    step = float(nfsim.zeta_kappa(dma, kappa)) * dma.wavelength / (np.pi * dma.n_microstrips * dma.microstrip_spacing)
    assert width > 0
    if dma.n_microstrips > 1 and step / math.sin(phi) < 1e300:
        assert np.isfinite(width)  # +inf only for N_m = 1 or where the quotient overflows (documented)
    minus, plus = (float(v) for v in timed(nfsim.angular_limits, dma, phi, kappa))
    assert 0.0 <= minus <= phi and 0.0 <= plus <= math.pi - phi  # finite everywhere, inside [0, pi]


@FUZZ
@given(dma=dmas(), u=unit, phi=angle, kappa=open_unit, delta=open_unit, speed=st.floats(0.01, 100.0),
       margin=st.floats(0.0, 2.0), angular=st.sampled_from(["closed", "exact"]))
# Statement 4's bound went negative (-0.97) for delta < kappa: now refused by name
@example(dma=TINY, u=0.0, phi=1.0, kappa=0.5, delta=0.25, speed=10.0, margin=0.0, angular="closed")
def test_coherence_and_sample_bound(dma, u, phi, kappa, delta, speed, margin, angular):
    r = polar_range(dma, u)
    try:
        c = float(timed(nfsim.coherence_distance, dma, r, phi, kappa, angular=angular))
        t = float(timed(nfsim.beam_coherence_time, dma, r, phi, speed, kappa, speed_margin=margin, angular=angular))
    except ValueError as exc:
        assert refused(exc, "kappa"), exc
        return
    assert np.isfinite(c) and 0 <= c < r
    # c > 0, except: closer to kappa = 1 the exact limits' arccos may round Delta to 0, and the exact
    # limit towards a side is the distance phi (or pi - phi) to it (documented), which underflows there
    if kappa < 1 - 1e-12 and (angular == "closed" or min(phi, math.pi - phi) > 1e-300):
        assert c > 0
    assert np.isfinite(t) and t == pytest.approx(c / (speed * (1 + margin)), rel=1e-12)
    try:
        bound = float(timed(nfsim.radial_samples_bound, dma, r, kappa, delta))
    except ValueError as exc:
        assert refused(exc, "delta"), exc
        assert delta < kappa or "large enough" in str(exc)
        return
    assert delta >= kappa and np.isfinite(bound) and bound >= 2.0 - 1e-9  # eta >= 1


# -- gains ----------------------------------------------------------------------------------------------
@FUZZ
@given(dma=dmas(), u=st.lists(unit, min_size=1, max_size=4), phi=st.lists(angle, min_size=1, max_size=4),
       u_hat=unit, phi_hat=angle)
def test_gains_in_unit_interval_and_one_at_the_focus(dma, u, phi, u_hat, phi_hat):
    n = min(len(u), len(phi))
    r = np.array([polar_range(dma, v) for v in u[:n]])
    phi = np.array(phi[:n])
    r_hat = polar_range(dma, u_hat)
    g = timed(nfsim.relative_gain, dma, r, phi, r_hat, phi_hat)
    assert g.shape == (n,) and np.all(np.isfinite(g)) and np.all((g >= 0) & (g <= 1))
    assert float(timed(nfsim.relative_gain, dma, r_hat, phi_hat, r_hat, phi_hat)) == pytest.approx(1.0, abs=1e-12)
    beam = timed(nfsim.BeamGain, dma, r_hat, phi_hat)
    gb = timed(beam, r, phi)
    assert np.all(np.isfinite(gb)) and np.all((gb >= 0) & (gb <= 1))
    assert np.max(np.abs(gb - g)) < 1e-6  # the fused kernel agrees with the complex128 reference
    og = float(timed(nfsim.optimal_gain, dma))
    assert np.isfinite(og) and og > 0


@pytest.mark.parametrize("backend", nfsim.physics.beam_gain.BACKENDS)
def test_gain_of_a_ue_on_an_element_is_finite(backend):
    """z0 = 0 puts element n = 0 of each strip in the UE plane; a UE there must not give NaN (it did)."""
    dma = nfsim.DMA(n_microstrips=2, n_elements=2, microstrip_spacing=LAM / 10, height=0.0)
    x = float(dma.strip_offsets[1])
    r = np.array([x, np.nextafter(x, 0.0), np.nextafter(x, 1.0), x * (1 + 1e-15)])
    g = nfsim.relative_gain(dma, r, 0.0, 1.0, 0.3)
    assert np.all(np.isfinite(g)) and np.all((g >= 0) & (g <= 1))
    assert np.all(np.isfinite(nfsim.BeamGain(dma, 1.0, 0.3, backend=backend)(r, 0.0)))
    assert np.all(np.isfinite([nfsim.BeamGain(dma, v, 0.0, backend=backend)(1.0, 0.3) for v in r]))


# -- Algorithm 1 grids ---------------------------------------------------------------------------------
def _disk(rng, r_hat, phi_hat, radius, n, floor):
    """n points uniform in the circle, kept in the half plane y > 0 and at r >= floor (what the grid searches)."""
    rad = radius * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    x = r_hat * np.cos(phi_hat) + rad * np.cos(th)
    y = r_hat * np.sin(phi_hat) + rad * np.sin(th)
    r, p = np.hypot(x, y), np.arctan2(y, x)
    ok = (y > 0) & (r >= floor)
    return r[ok], p[ok]


GRID_POINTS = 20_000  # max_points: bigger grids are refused by name (they would take > 0.1 s to build)


@FUZZ
@given(dma=dmas(), u=unit, phi=angle, v=unit, delta=open_unit, angular=st.sampled_from(["closed", "exact"]),
       seed=st.integers(0, 2**32 - 1))
# a delta too small for a_kappa's scan was refused as 'kappa' (the physics name): now 'delta'
@example(dma=TINY, u=0.0, phi=1.0, v=1.0, delta=5e-324, angular="closed", seed=0)
def test_polar_grid_covers_its_circle(dma, u, phi, v, delta, angular, seed):
    r_hat, radius = polar_range(dma, u), radius_of(v)
    try:
        grid = timed(nfsim.polar_grid, dma, r_hat, phi, radius, delta, angular=angular, max_points=GRID_POINTS)
    except ValueError as exc:
        assert refused(exc, "delta", "radius"), exc
        return
    assert grid.n_points >= 1 and np.all(np.isfinite(grid.points))
    assert np.all((grid.points[:, 1] >= 0) & (grid.points[:, 1] <= np.pi)) and np.all(grid.points[:, 0] > 0)
    r, p = _disk(np.random.default_rng(seed), r_hat, phi, radius, 400, grid.options["min_range"])
    if r.size:
        covered = timed(grid.covers, r, p)
        assert covered.all(), f"uncovered: r={r[~covered][:3]}, phi={p[~covered][:3]}"


@FUZZ
@given(dma=dmas(), u=unit, phi=angle, v=unit, dr=unit, dphi=st.floats(1e-4, 1.0), seed=st.integers(0, 2**32 - 1))
def test_uniform_grid_covers_its_circle(dma, u, phi, v, dr, dphi, seed):
    r_hat, radius = polar_range(dma, u), radius_of(v)
    try:
        grid = timed(nfsim.uniform_grid, dma, r_hat, phi, radius, log_between(1e-3, 10.0, dr), dphi,
                     max_points=GRID_POINTS)
    except ValueError as exc:
        assert refused(exc, "radius", "range_resolution", "azimuth_resolution"), exc
        return
    r, p = _disk(np.random.default_rng(seed), r_hat, phi, radius, 400, grid.options["min_range"])
    if r.size:
        assert timed(grid.covers, r, p).all()


@FUZZ
@given(dma=dmas(max_elements=4000), u=unit, phi=angle, coarse=st.floats(0.05, 0.9), seed=st.integers(0, 2**32 - 1),
       noise=st.sampled_from([None, -94.0]))
def test_sweep_estimates_a_grid_point(dma, u, phi, coarse, seed, noise):
    r = log_between(1.0, max(10 * dma.rayleigh_distance, 2.0), u)
    rng = np.random.default_rng(seed)
    try:
        grid = timed(nfsim.polar_grid, dma, r, phi, 0.05 * r, coarse, max_points=2000)
    except ValueError as exc:
        assert refused(exc, "delta", "radius"), exc
        return
    h = timed(nfsim.channel, dma, r, phi)
    est = timed(nfsim.sweep, dma, grid, h, pilots=max(200, grid.S_r), noise_dbm=noise, rng=rng)
    assert np.isfinite(est.r) and np.isfinite(est.phi)
    assert np.any(np.all(grid.points == [est.r, est.phi], axis=1))
    assert np.all(np.isfinite(est.scores)) and np.all(est.scores >= 0)


# -- brute-force references: bounded work ---------------------------------------------------------------
@FUZZ
@given(dma=dmas(max_elements=500), u=unit, phi=angle, kappa=st.floats(0.05, 0.95), f=st.floats(0.01, 0.99))
# Delta^- was NaN when the gain of a tiny array never falls to kappa towards it: now r (documented)
@example(dma=nfsim.DMA(n_microstrips=1, n_elements=2, element_spacing=LAM / 1.28, microstrip_spacing=LAM / 0.64,
                       height=0.0), u=0.0, phi=1.0, kappa=0.0625, f=0.5)
# the geometric walk of depth_limits_exact put r_hat on an element of a strip in the UE plane: the
# squared distance rounded below 0 and relative_gain returned NaN (RuntimeWarning)
@example(dma=nfsim.DMA(n_microstrips=2, n_elements=2, element_spacing=LAM * 1.5625, microstrip_spacing=LAM / 10,
                       height=0.0), u=0.0, phi=5e-324, kappa=0.5, f=0.5)
def test_exact_references_finish(dma, u, phi, kappa, f):
    r = polar_range(dma, u)
    minus, plus = (float(v) for v in timed(nfsim.depth_limits_exact, dma, r, phi, kappa))
    assert np.isfinite(minus) and 0 < minus <= r
    assert plus > 0  # +inf documented: the gain stays above kappa up to 100 r_RD
    d_min, (r_min, phi_min), m_min = timed(nfsim.fastest_deterioration, dma, r, phi, f * r)
    assert all(np.isfinite(v) for v in (d_min, r_min, phi_min, m_min)) and -f * r <= d_min <= f * r
    c = timed(nfsim.coherence_distance_exact, dma, r, phi, kappa, n_directions=12)
    assert 0 < c
    if not np.isfinite(c):  # documented: the gain stays above kappa on every ray up to 0.999 r
        theta = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        x, y = r * np.cos(phi) + 0.5 * r * np.cos(theta), r * np.sin(phi) + 0.5 * r * np.sin(theta)
        assert np.all(nfsim.relative_gain(dma, np.hypot(x, y), np.arctan2(np.abs(y), x), r, phi) > kappa)
    else:
        assert c < r


# -- illegal inputs -------------------------------------------------------------------------------------
D = nfsim.DMA(n_microstrips=4, n_elements=50)
RNG = np.random.default_rng(0)
G = nfsim.polar_grid(D, 10.0, 1.0, 0.5, 0.9)
H = nfsim.channel(D, 10.0, 1.0)

# kinds: "real" any finite real; "pos" > 0; "nonneg" >= 0; "frac" in (0, 1); "angle" in [0, pi];
# "int1" integer >= 1 (bools and floats refused); "dma"; "rng"; "vector" complex array of N entries;
# "real|None" a real where None is legal (noise_dbm=None is the noiseless sweep).
API = {
    "DMA": (lambda n_microstrips=4, n_elements=50, wavelength=0.01, element_spacing=0.005, microstrip_spacing=0.005,
            height=1.0, attenuation=0.0, relative_permittivity=2.2: nfsim.DMA(
                n_microstrips=n_microstrips, n_elements=n_elements, wavelength=wavelength,
                element_spacing=element_spacing, microstrip_spacing=microstrip_spacing, height=height,
                attenuation=attenuation, relative_permittivity=relative_permittivity),
            dict(n_microstrips="int1", n_elements="int1", wavelength="pos", element_spacing="pos|None",
                 microstrip_spacing="pos|None", height="real", attenuation="nonneg")),
    "depth_limits": (lambda dma=D, r=5.0, kappa=0.5, attenuation=0.1: nfsim.depth_limits(
        dma, r, kappa, attenuation=attenuation), dict(dma="dma", r="pos", kappa="frac", attenuation="nonneg|None")),
    "depth_limits_exact": (lambda dma=D, r=5.0, phi=1.0, kappa=0.5, r_max_factor=2.0: nfsim.depth_limits_exact(
        dma, r, phi, kappa, r_max_factor=r_max_factor),
        dict(dma="dma", r="pos", phi="real", kappa="frac", r_max_factor="pos")),
    "a_kappa": (lambda dma=D, kappa=0.5, attenuation=0.1: nfsim.a_kappa(dma, kappa, attenuation=attenuation),
                dict(dma="dma", kappa="frac", attenuation="nonneg|None")),
    "focus_limit_range": (lambda dma=D, kappa=0.5: nfsim.focus_limit_range(dma, kappa), dict(dma="dma", kappa="frac")),
    "range_correlation": (lambda dma=D, x=0.5: nfsim.range_correlation(dma, x), dict(dma="dma", x="nonneg")),
    "range_correlation_factor": (lambda dma=D, x=0.5, phi=1.0: nfsim.range_correlation_factor(dma, x, phi),
                                 dict(dma="dma", x="nonneg", phi="real")),
    "mismatch_argument": (lambda dma=D, r=5.0, delta_r=0.5: nfsim.mismatch_argument(dma, r, delta_r),
                          dict(dma="dma", r="pos", delta_r="real")),
    "angular_width": (lambda dma=D, phi=1.0, kappa=0.5: nfsim.angular_width(dma, phi, kappa),
                      dict(dma="dma", phi="angle", kappa="frac")),
    "angular_limits": (lambda dma=D, phi=1.0, kappa=0.5: nfsim.angular_limits(dma, phi, kappa),
                       dict(dma="dma", phi="angle", kappa="frac")),
    "zeta_kappa": (lambda dma=D, kappa=0.5: nfsim.zeta_kappa(dma, kappa), dict(dma="dma", kappa="frac")),
    "array_factor": (lambda x=1.0, n_microstrips=4: nfsim.array_factor(x, n_microstrips),
                     dict(x="real", n_microstrips="int1")),
    "azimuth_mismatch": (lambda dma=D, phi=1.0, delta_phi=0.1: nfsim.azimuth_mismatch(dma, phi, delta_phi),
                         dict(dma="dma", phi="real", delta_phi="real")),
    "coherence_distance": (lambda dma=D, r=5.0, phi=1.0, kappa=0.5: nfsim.coherence_distance(dma, r, phi, kappa),
                           dict(dma="dma", r="pos", phi="angle", kappa="frac")),
    "coherence_distance_exact": (lambda dma=D, r=5.0, phi=1.0, kappa=0.5, n_directions=8:
                                 nfsim.coherence_distance_exact(dma, r, phi, kappa, n_directions=n_directions),
                                 dict(dma="dma", r="pos", phi="angle", kappa="frac", n_directions="int1")),
    "fastest_deterioration": (lambda dma=D, r=5.0, phi=1.0, c=0.5: nfsim.fastest_deterioration(dma, r, phi, c),
                              dict(dma="dma", r="pos", phi="angle", c="nonneg")),
    "beam_coherence_time": (lambda dma=D, r=5.0, phi=1.0, speed=3.0, kappa=0.5, speed_margin=0.5:
                            nfsim.beam_coherence_time(dma, r, phi, speed, kappa, speed_margin=speed_margin),
                            dict(dma="dma", r="pos", phi="angle", speed="pos", kappa="frac", speed_margin="nonneg")),
    "sampling_ratio": (lambda dma=D, kappa=0.5, delta=0.9: nfsim.sampling_ratio(dma, kappa, delta),
                       dict(dma="dma", kappa="frac", delta="frac")),
    "radial_samples_bound": (lambda dma=D, r=5.0, kappa=0.5, delta=0.9: nfsim.radial_samples_bound(dma, r, kappa, delta),
                             dict(dma="dma", r="pos", kappa="frac", delta="frac")),
    "joint_correlation": (lambda dma=D, x=0.5, y=0.5: nfsim.joint_correlation(dma, x, y),
                          dict(dma="dma", x="nonneg", y="real")),
    "circle_correlation": (lambda dma=D, r=5.0, phi=1.0, c=0.5, d=0.2: nfsim.circle_correlation(dma, r, phi, c, d),
                           dict(dma="dma", r="pos", c="nonneg", d="real")),
    "relative_gain": (lambda dma=D, r=5.0, phi=1.0, r_hat=6.0, phi_hat=1.1: nfsim.relative_gain(
        dma, r, phi, r_hat, phi_hat), dict(dma="dma", r="pos", phi="real", r_hat="pos", phi_hat="real")),
    "BeamGain": (lambda dma=D, r_hat=5.0, phi_hat=1.0: nfsim.BeamGain(dma, r_hat, phi_hat),
                 dict(dma="dma", r_hat="pos", phi_hat="real")),
    "BeamGain.__call__": (lambda r=5.0, phi=1.0: nfsim.BeamGain(D, 5.0, 1.0)(r, phi), dict(r="pos", phi="real")),
    "element_distances": (lambda dma=D, r=5.0, phi=1.0: nfsim.element_distances(dma, r, phi),
                          dict(dma="dma", r="pos", phi="real")),
    "fresnel_distances": (lambda dma=D, r=5.0, phi=1.0: nfsim.fresnel_distances(dma, r, phi),
                          dict(dma="dma", r="pos", phi="real")),
    "focusing_vector": (lambda dma=D, r=5.0, phi=1.0: nfsim.focusing_vector(dma, r, phi),
                        dict(dma="dma", r="pos", phi="real")),
    "los_channel": (lambda dma=D, r=5.0, phi=1.0: nfsim.los_channel(dma, r, phi), dict(dma="dma", r="pos", phi="real")),
    "scatterer_channel": (lambda dma=D, r=5.0, phi=1.0, scatterer_r=7.0, scatterer_phi=2.0, rng=RNG:
                          nfsim.scatterer_channel(dma, r, phi, scatterer_r, scatterer_phi, rng=rng),
                          dict(dma="dma", r="pos", phi="real", scatterer_r="pos", scatterer_phi="real", rng="rng")),
    "channel": (lambda dma=D, r=5.0, phi=1.0, scatterers=((7.0, 2.0),), rng=RNG: nfsim.channel(
        dma, r, phi, scatterers, rng=rng), dict(dma="dma", r="pos", phi="real", scatterers="pairs", rng="rng")),
    "microstrip_propagation": (lambda dma=D: nfsim.microstrip_propagation(dma), dict(dma="dma")),
    "lorentzian_weight": (lambda theta=1.0, n_elements=5: nfsim.lorentzian_weight(theta, n_elements),
                          dict(theta="real", n_elements="int1|None")),
    "analog_weights": (lambda dma=D, r=5.0, phi=1.0: nfsim.analog_weights(dma, r, phi),
                       dict(dma="dma", r="pos", phi="real")),
    "hybrid_beamformer": (lambda dma=D, r=5.0, phi=1.0, power=1.0: nfsim.hybrid_beamformer(dma, r, phi, power=power),
                          dict(dma="dma", r="pos", phi="real", power="pos")),
    "beamforming_gain": (lambda dma=D, beamformer=H, r=5.0, phi=1.0: nfsim.beamforming_gain(dma, beamformer, r, phi),
                         dict(dma="dma", beamformer="vector", r="pos", phi="real")),
    "optimal_gain": (lambda dma=D, power=1.0: nfsim.optimal_gain(dma, power=power), dict(dma="dma", power="pos")),
    "dbm_to_watt": (lambda power_dbm=5.0: nfsim.dbm_to_watt(power_dbm), dict(power_dbm="real")),
    "path_loss": (lambda dma=D, r0=5.0: nfsim.path_loss(dma, r0), dict(dma="dma", r0="pos")),
    "snr_db": (lambda dma=D, r0=5.0, tx_power_dbm=5.0, noise_dbm=-94.0: nfsim.snr_db(
        dma, r0, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm), dict(dma="dma", r0="pos", tx_power_dbm="real",
                                                                      noise_dbm="real")),
    "attenuation_onset_elements": (lambda attenuation=0.7, element_spacing=0.005, w=3.1:
                                   nfsim.attenuation_onset_elements(attenuation, element_spacing, w=w),
                                   dict(attenuation="pos", element_spacing="pos", w="pos")),
    "polar_grid": (lambda dma=D, r_hat=10.0, phi_hat=1.0, radius=0.5, delta=0.9, min_range=1.0, max_points=10000:
                   nfsim.polar_grid(dma, r_hat, phi_hat, radius, delta, min_range=min_range, max_points=max_points),
                   dict(dma="dma", r_hat="pos", phi_hat="angle", radius="nonneg", delta="frac", min_range="pos|None",
                        max_points="int1")),
    "uniform_grid": (lambda dma=D, r_hat=10.0, phi_hat=1.0, radius=0.5, range_resolution=0.1,
                     azimuth_resolution=0.05: nfsim.uniform_grid(dma, r_hat, phi_hat, radius, range_resolution,
                                                                 azimuth_resolution),
                     dict(dma="dma", r_hat="pos", phi_hat="angle", radius="nonneg", range_resolution="pos",
                          azimuth_resolution="pos")),
    "local_grid": (lambda dma=D, r_bar=10.0, phi_bar=1.0, coarse_delta=0.5, delta=0.9, max_range=20.0:
                   nfsim.local_grid(dma, r_bar, phi_bar, coarse_delta, delta, max_range=max_range),
                   dict(dma="dma", r_bar="pos", phi_bar="angle", coarse_delta="frac", delta="frac")),
    "PolarGrid.covers": (lambda r=10.0, phi=1.0: G.covers(r, phi), dict(r="real", phi="real")),
    "SweepCodebook": (lambda dma=D, grid=G: nfsim.SweepCodebook(dma, grid), dict(dma="dma", grid="grid")),
    "sweep": (lambda dma=D, grid=G, channel=H, pilots=200, tx_power_dbm=5.0, noise_dbm=-94.0, rng=RNG: nfsim.sweep(
        dma, grid, channel, pilots=pilots, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm, rng=rng),
        dict(dma="dma", grid="grid", channel="vector", pilots="int1", tx_power_dbm="real", noise_dbm="real|None",
             rng="rng")),
    "refined_sweep": (lambda dma=D, r_hat=10.0, phi_hat=1.0, radius=0.5, channel=H, coarse_delta=0.5, delta=0.9,
                      pilots=200, rng=RNG: nfsim.refined_sweep(dma, r_hat, phi_hat, radius, channel,
                                                               coarse_delta=coarse_delta, delta=delta, pilots=pilots,
                                                               rng=rng),
                      dict(dma="dma", r_hat="pos", phi_hat="angle", radius="nonneg", channel="vector",
                           coarse_delta="frac", delta="frac", pilots="int1", rng="rng")),
    "analog_combiner": (lambda dma=D, r=5.0, phi_centre=1.0: nfsim.analog_combiner(dma, r, phi_centre=phi_centre),
                        dict(dma="dma", r="pos", phi_centre="angle")),
    "digital_combiner": (lambda dma=D, r=5.0, phi=1.0, phi_centre=1.0: nfsim.digital_combiner(
        dma, r, phi, phi_centre=phi_centre), dict(dma="dma", r="pos", phi="real", phi_centre="angle")),
}

WRONG_TYPES = ["x", b"1", None, 1 + 2j, [1.0, "a"], [[1.0], [1.0, 2.0]], {}, object(), "nan"]
NOT_FINITE = [math.nan, math.inf, -math.inf, np.array([1.0, math.nan]), [math.inf]]
BAD = {
    "real": st.sampled_from(WRONG_TYPES + NOT_FINITE + [True]),
    "pos": st.sampled_from(WRONG_TYPES + NOT_FINITE + [0.0, -0.0, -1e-300, -5.0, np.array([1.0, -1.0]), True])
    | st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
    "nonneg": st.sampled_from(WRONG_TYPES + NOT_FINITE + [-1e-300, -5.0, np.array([1.0, -1.0])])
    | st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False),
    "frac": st.sampled_from(WRONG_TYPES + NOT_FINITE + [0.0, 1.0, -0.5, 1.5, np.array([0.5, 1.0]), True])
    | st.floats(min_value=1.0, allow_nan=False, allow_infinity=False)
    | st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
    "angle": st.sampled_from(WRONG_TYPES + NOT_FINITE + [-1e-9, math.pi + 1e-9, 4.0, -1.0])
    | st.floats(min_value=3.2, allow_nan=False, allow_infinity=False)
    | st.floats(max_value=-1e-6, allow_nan=False, allow_infinity=False),
    "int1": st.sampled_from(WRONG_TYPES + NOT_FINITE + [0, -1, 2.0, 2.5, True, np.float64(3.0)])
    | st.integers(max_value=0),
    "dma": st.sampled_from(WRONG_TYPES + [{"n_microstrips": 4}, 5.0, nfsim.LinkConfig()]),
    "rng": st.sampled_from(WRONG_TYPES + [0, 5.0, np.random.RandomState(0)]),
    "vector": st.sampled_from(WRONG_TYPES + [np.zeros(3, complex), np.full(D.n_total, np.nan + 0j), 1.0, []]),
    "grid": st.sampled_from(WRONG_TYPES + [5.0, G.points]),
    "pairs": st.sampled_from(["x", None, 5.0, [(1.0,)], [(1.0, 2.0, 3.0)], [("a", 1.0)], [(math.nan, 1.0)],
                              [(-1.0, 1.0)], [(5.0, 1.0)]]),
}


# a bad scatterer pair is refused by the coordinate that broke
ALIASES = {"scatterers": ("scatterers", "scatterer_r", "scatterer_phi")}


@st.composite
def illegal_calls(draw):
    name = draw(st.sampled_from(sorted(API)))
    fn, kinds = API[name]
    arg = draw(st.sampled_from(sorted(kinds)))
    kind, _, none_ok = kinds[arg].partition("|")  # "pos|None": None is legal (a default, or "noiseless")
    return name, arg, draw(BAD[kind].filter(lambda v: v is not None) if none_ok else BAD[kind])


@pytest.mark.parametrize("name", sorted(API))
def test_baseline_calls_are_legal(name):
    """The reference calls the illegal-input test mutates succeed (so each refusal is the mutation's)."""
    API[name][0]()


@settings(max_examples=max(400, 8 * EXAMPLES), deadline=None)
@given(call=illegal_calls())
# each of these raised AttributeError, a nameless TypeError/ValueError or a RuntimeWarning before issue 7
@example(call=("depth_limits", "dma", None))
@example(call=("relative_gain", "dma", {}))
@example(call=("BeamGain", "dma", "x"))
@example(call=("array_factor", "n_microstrips", "x"))
@example(call=("lorentzian_weight", "n_elements", 0))
@example(call=("coherence_distance_exact", "n_directions", 2.5))
@example(call=("depth_limits_exact", "r_max_factor", None))
@example(call=("channel", "scatterers", 5.0))
@example(call=("beamforming_gain", "beamformer", [[1.0], [1.0, 2.0]]))
@example(call=("joint_correlation", "y", math.nan))
@example(call=("optimal_gain", "power", []))
@example(call=("a_kappa", "attenuation", []))
@example(call=("sweep", "tx_power_dbm", []))
@example(call=("sweep", "channel", [[1.0], [1.0, 2.0]]))
@example(call=("refined_sweep", "coarse_delta", []))
@example(call=("analog_combiner", "dma", None))
def test_illegal_inputs_are_refused_by_name(call):
    name, arg, bad = call
    fn, _ = API[name]
    with pytest.raises((ValueError, TypeError)) as info:
        timed(fn, **{arg: bad})
    fields = ALIASES.get(arg, (arg,))
    assert refused(info.value, *fields), f"{name}({arg}={bad!r}) -> {type(info.value).__name__}: {info.value}"
