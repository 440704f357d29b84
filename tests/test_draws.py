"""The machine-independent random draws (nfsim.physics.draws): their laws, seeded statistical tests."""

import numpy as np
import pytest
from scipy import stats

from nfsim.physics.draws import exponentials, standard_normals
from nfsim.sim.streams import Prefetched


def test_standard_normals_follow_the_normal_law():
    rng = np.random.default_rng(2024)
    z = standard_normals(rng, (200_000,))
    # KS against N(0, 1); mean and variance within 5 standard errors; the pair members independent
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(z.mean()) < 5 / np.sqrt(z.size)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2.0 / z.size)
    assert abs(np.corrcoef(z[0::2], z[1::2])[0, 1]) < 5 / np.sqrt(z.size / 2)
    # the tails (|z| > 3.5, ~4.7e-4 of draws) carry their share
    tail = np.mean(np.abs(z) > 3.5)
    p = 2 * stats.norm.sf(3.5)
    assert abs(tail - p) < 5 * np.sqrt(p / z.size)


def test_standard_normals_are_box_muller_of_the_generators_uniforms():
    # the planted transform: two uniforms, one pair, in order (1 - u keeps the logarithm finite)
    u = np.random.default_rng(3).random(6)
    z = standard_normals(np.random.default_rng(3), (2, 3))
    rad = np.sqrt(-2.0 * np.log1p(-u[0::2]))
    want = np.stack([rad * np.cos(2 * np.pi * u[1::2]), rad * np.sin(2 * np.pi * u[1::2])], axis=1).ravel()
    # the angle's phasor polynomial errs by < 4e-12 (tests/test_channel.py), the radius by ~1 ulp
    assert np.all(np.abs(z.ravel() - want) <= 4e-12 * np.repeat(rad, 2) + 1e-15)
    assert z.shape == (2, 3)
    # an odd count draws a whole pair and keeps its first member
    odd = standard_normals(np.random.default_rng(3), 5)
    np.testing.assert_array_equal(odd, z.ravel()[:5])


def test_a_prefetched_stream_serves_the_same_normals_whatever_the_request_sizes():
    a = Prefetched(np.random.default_rng(9), "normal", first=8, largest=32)
    b = Prefetched(np.random.default_rng(9), "normal", first=256)
    sizes = [3, 1, 7, 20, 2, 33, 5]
    got = np.concatenate([a.standard_normal((k,)) for k in sizes])
    want = np.concatenate([b.standard_normal((k,)) for k in sizes[::-1]])
    np.testing.assert_array_equal(got, standard_normals(np.random.default_rng(9), (sum(sizes) + 1,))[:sum(sizes)])
    assert np.sort(got).tolist() == np.sort(want).tolist()


def test_exponentials_follow_the_exponential_law():
    rng = np.random.default_rng(77)
    x = exponentials(rng, 2.5, 200_000)
    assert stats.kstest(x, "expon", args=(0, 2.5)).pvalue > 1e-3
    assert abs(x.mean() - 2.5) < 5 * 2.5 / np.sqrt(x.size)
    assert x.min() >= 0.0
    one = exponentials(np.random.default_rng(5), 0.3)
    assert isinstance(one, float) and one == -0.3 * np.log1p(-np.random.default_rng(5).random())


def test_bad_draw_arguments_are_refused_by_name():
    with pytest.raises(TypeError, match="'rng'"):
        standard_normals(np.random, 3)
    with pytest.raises(ValueError, match="'scale'"):
        exponentials(np.random.default_rng(0), -1.0)
