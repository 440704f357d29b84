"""nfsim.physics.roots.brent against scipy's brentq: planted roots, brackets, refusals."""

import math

import numpy as np
import pytest
from scipy import optimize

from nfsim.physics.roots import brent


@pytest.mark.parametrize("f, a, b, root", [
    (lambda x: x * x - 2.0, 0.0, 2.0, math.sqrt(2.0)),
    (lambda x: math.cos(x) - x, 0.0, 1.0, None),
    (lambda x: (x - 0.3) ** 3, -1.0, 2.0, 0.3),  # a triple root: bisection's pace (|f| < 1e-42 near it)
    (lambda x: math.exp(x) - 1e6, 0.0, 50.0, math.log(1e6)),
    (lambda x: math.tanh(40 * (x - 0.123)), -1.0, 1.0, 0.123),  # a near step
])
def test_brent_finds_the_planted_root_as_scipy_does(f, a, b, root):
    got = brent(f, a, b, xtol=1e-14)
    ref = optimize.brentq(f, a, b, xtol=1e-14, maxiter=1000)
    assert abs(got - ref) <= 1e-13 * max(1.0, abs(ref))
    if root is not None:
        assert abs(got - root) <= 1e-13 * max(1.0, abs(root)) or abs(f(got)) <= 1e-15


def test_brent_returns_an_endpoint_root_and_refuses_a_bracket_without_a_sign_change():
    assert brent(lambda x: x, 0.0, 1.0) == 0.0 and brent(lambda x: x - 1.0, 0.0, 1.0) == 1.0
    with pytest.raises(ValueError, match="'f' must change sign"):
        brent(lambda x: x * x + 1.0, -1.0, 1.0)


def test_brent_on_many_random_brackets():
    rng = np.random.default_rng(3)
    for _ in range(200):
        r, s = rng.uniform(-5, 5), rng.uniform(0.1, 3)
        f = lambda x, r=r, s=s: math.sinh(s * (x - r))  # noqa: E731
        got = brent(f, r - rng.uniform(0.1, 4), r + rng.uniform(0.1, 4), xtol=1e-13)
        assert abs(got - r) <= 1e-12
