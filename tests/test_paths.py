"""Multipath from traced paths (nfsim/physics/paths.py): image sources against brute-force reflection points."""

import math

import numpy as np
import pytest

from nfsim import DMA
from nfsim._validate import NfsimTypeError, NfsimValueError
from nfsim.physics.channel import los_channel
from nfsim.physics.paths import LOS_FREE_SPACE, PathSet, image_sources, mirror, path_channel, reflection_planes


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _reflection_point(a, b, n, c):
    """Where the ray from a to b's mirror image crosses the plane n.p = c (a and b on the plane's same side)."""
    b_img = b - 2 * (b @ n - c) * n
    t = (c - a @ n) / ((b_img - a) @ n)
    return a + t * (b_img - a)


def _brute_two_bounce(e, u, planes):
    """The length e -> P1 -> P2 -> u found by unfolding one plane at a time with explicit reflection points."""
    (n1, c1), (n2, c2) = planes
    u2 = u - 2 * (u @ n2 - c2) * n2  # u seen in P2
    r1 = _reflection_point(e, u2, n1, c1)  # e -> P1 -> u2, the point on P1
    r2 = _reflection_point(r1, u, n2, c2)  # r1 -> P2 -> u
    # both points lie on their planes, and the law of reflection holds at each
    assert abs(r1 @ n1 - c1) < 1e-9 and abs(r2 @ n2 - c2) < 1e-9
    for prev, v, nxt, n in ((e, r1, r2, n1), (r1, r2, u, n2)):
        assert np.allclose(_unit(prev - v) @ n, _unit(nxt - v) @ n, atol=1e-9)
    return np.linalg.norm(r1 - e) + np.linalg.norm(r2 - r1) + np.linalg.norm(u - r2)


def test_free_space_line_of_sight_is_los_channel_bit_for_bit():
    dma = DMA(n_microstrips=4, n_elements=30)
    for r, phi in ((3.0, 0.7), (25.0, 1.9)):
        h = path_channel(dma, r, phi, LOS_FREE_SPACE)
        assert np.array_equal(h, los_channel(dma, r, phi))


def test_mirror_is_an_involution_and_keeps_the_plane():
    rng = np.random.default_rng(3)
    n = _unit(rng.normal(size=3))
    p = rng.normal(size=(20, 3)) * 5
    back = mirror(mirror(p, n, 1.3), n, 1.3)
    assert np.allclose(back, p, atol=1e-12)
    on = p - ((p @ n) - 1.3)[:, None] * n  # projections onto the plane
    assert np.allclose(mirror(on, n, 1.3), on, atol=1e-12)


def test_one_bounce_image_length_equals_brute_force_reflection_point():
    dma = DMA(n_microstrips=3, n_elements=12)
    n = _unit([0.0, -1.0, 0.05])  # a wall behind the UE, slightly tilted
    c = n @ np.array([0.0, 9.0, 0.0])
    u = np.array([1.5, 6.0, 0.0])
    img = image_sources(u, n[None, None], np.array([[c]]), np.array([1]))[0]
    for e in dma.element_positions[::7]:
        r = _reflection_point(e, u, n, c)
        brute = np.linalg.norm(r - e) + np.linalg.norm(u - r)
        assert abs(np.linalg.norm(e - img) - brute) < 1e-12 * brute


def test_two_bounce_image_reflects_the_last_plane_first():
    n1, n2 = _unit([0.0, -1.0, 0.0]), _unit([0.0, 1.0, 0.0])  # a street: walls at y = 12 and y = -4
    planes = ((n1, n1 @ [0, 12.0, 0]), (n2, n2 @ [0, -4.0, 0]))
    u = np.array([5.0, 3.0, 0.0])
    normals = np.array([[n1, n2]])
    offsets = np.array([[planes[0][1], planes[1][1]]])
    img = image_sources(u, normals, offsets, np.array([2]))[0]
    wrong = image_sources(u, normals[:, ::-1], offsets[:, ::-1], np.array([2]))[0]
    for e in DMA(n_microstrips=2, n_elements=5).element_positions:
        brute = _brute_two_bounce(e, u, planes)
        assert abs(np.linalg.norm(e - img) - brute) < 1e-11 * brute
        assert abs(np.linalg.norm(e - wrong) - brute) > 1.0  # the order matters


def test_reflection_planes_recover_a_planted_plane():
    n = _unit([0.3, -1.0, 0.1])
    c = n @ np.array([0.0, 10.0, 0.0])
    start, end = np.array([0.0, 0.0, 1.5]), np.array([4.0, 3.0, 0.0])
    v = _reflection_point(start, end, n, c)
    got_n, got_c = reflection_planes(start, v[None], end)
    assert np.allclose(got_n[0], n, atol=1e-12) and abs(got_c[0] - c) < 1e-11
    with pytest.raises(NfsimValueError, match="not a reflection"):  # a vertex on the straight line: no mirror
        reflection_planes(start, (0.5 * (start + end))[None], end)


def test_path_channel_equals_element_by_element_sum():
    dma = DMA(n_microstrips=3, n_elements=20)
    n = _unit([0.0, -1.0, 0.0])
    c = n @ np.array([0.0, 8.0, 0.0])
    g = 0.4 * np.exp(1j * 2.2)
    paths = PathSet(gain=np.array([0.9 + 0.1j, g]), depth=np.array([0, 1]),
                    normals=np.array([[[0.0, 0.0, 0.0]], [n]]), offsets=np.array([[0.0], [c]]))
    r, phi = 5.0, 1.2
    u = np.array([r * math.cos(phi), r * math.sin(phi), 0.0])
    want = np.empty(dma.n_total, complex)
    lam, k = dma.wavelength, 2 * math.pi / dma.wavelength
    for i, e in enumerate(dma.element_positions):
        d0 = np.linalg.norm(e - u)
        rp = _reflection_point(e, u, n, c)
        d1 = np.linalg.norm(rp - e) + np.linalg.norm(u - rp)
        want[i] = (0.9 + 0.1j) * lam / (4 * math.pi * d0) * np.exp(-1j * k * d0) + \
            g * lam / (4 * math.pi * d1) * np.exp(-1j * k * d1)
    got = path_channel(dma, r, phi, paths)
    assert np.allclose(got, want, rtol=1e-9, atol=0)
    assert PathSet(gain=paths.gain[1:], depth=paths.depth[1:], normals=paths.normals[1:],
                   offsets=paths.offsets[1:]).has_los is False and paths.has_los


def test_no_paths_is_a_zero_channel():
    dma = DMA(n_microstrips=2, n_elements=4)
    empty = PathSet(gain=np.zeros(0, complex), depth=np.zeros(0, np.int64), normals=np.zeros((0, 1, 3)),
                    offsets=np.zeros((0, 1)))
    assert not path_channel(dma, 4.0, 1.0, empty).any() and empty.n_paths == 0


@pytest.mark.parametrize("kwargs, match", [
    ({"gain": "x"}, "'gain' must be a 1-D complex array"),
    ({"gain": np.array([np.nan + 0j])}, "'gain' must be finite"),
    ({"depth": np.array([-1])}, "'depth' must hold 1 non-negative"),
    ({"depth": np.array([2])}, "'normals' and 'offsets' must have shapes"),
    ({"normals": np.full((1, 1, 3), np.inf)}, "'normals'"),
])
def test_bad_path_sets_are_refused_by_name(kwargs, match):
    base = {"gain": np.array([1.0 + 0j]), "depth": np.array([1]), "normals": np.array([[[0.0, 1.0, 0.0]]]),
            "offsets": np.array([[3.0]])}
    base.update(kwargs)
    with pytest.raises((NfsimValueError, NfsimTypeError), match=match):
        PathSet(**base)
    with pytest.raises(NfsimTypeError, match="'paths' must be a PathSet"):
        path_channel(DMA(n_microstrips=2, n_elements=4), 3.0, 1.0, "los")
