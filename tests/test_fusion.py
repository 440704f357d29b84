"""Fusion of position estimates from several base stations (nfsim.algorithms.fusion): planted Gaussian estimates
give a consistent fused estimate (NEES), no worse than either input; bad inputs refused in one line."""

import numpy as np
import pytest

from nfsim import NfsimValueError
from nfsim.algorithms.fusion import covariance_intersection, fuse_information, nees


def _cov(sx, sy, angle):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return rot @ np.diag([sx * sx, sy * sy]) @ rot.T


C1 = _cov(0.3, 0.05, 0.4)
C2 = _cov(0.2, 0.08, 1.7)


def test_information_fusion_of_independent_estimates_is_consistent_and_better_than_either():
    rng = np.random.default_rng(11)
    truth = np.array([3.0, 12.0])
    n = 20000
    e1 = rng.multivariate_normal([0, 0], C1, n)
    e2 = rng.multivariate_normal([0, 0], C2, n)
    fused, errs = [], []
    for a, b in zip(e1[:2000], e2[:2000]):
        mean, cov = fuse_information([truth + a, truth + b], [C1, C2])
        errs.append(mean - truth)
        fused.append(cov)
    errs, covs = np.array(errs), np.array(fused)
    # the fused covariance does not depend on the draws; NEES ~ chi2(2): mean 2, its SE sqrt(4 / 2000) = 0.045
    assert np.allclose(covs, covs[0])
    assert abs(nees(errs, covs).mean() - 2.0) < 4 * 0.045
    # the sample covariance of the fused errors is the fused covariance (within sampling)
    np.testing.assert_allclose(np.cov(errs.T), covs[0], rtol=0.15, atol=1e-5)
    assert np.trace(covs[0]) < min(np.trace(C1), np.trace(C2))
    # and the information sum, by brute force
    np.testing.assert_allclose(covs[0], np.linalg.inv(np.linalg.inv(C1) + np.linalg.inv(C2)), rtol=1e-12)


def test_one_estimate_fuses_to_itself_and_two_equal_ones_halve_the_covariance():
    m, c = fuse_information([[1.0, 2.0]], [C1])
    np.testing.assert_array_equal(m, [1.0, 2.0])
    np.testing.assert_allclose(c, C1, rtol=1e-14)
    m, c = fuse_information([[1.0, 2.0], [3.0, 4.0]], [C1, C1])
    np.testing.assert_allclose(m, [2.0, 3.0], rtol=1e-13)
    np.testing.assert_allclose(c, C1 / 2, rtol=1e-13)


def test_covariance_intersection_is_consistent_under_full_correlation_and_never_worse_than_the_better_input():
    # fully correlated errors (the same draw in both): the information filter would be overconfident, CI is not
    rng = np.random.default_rng(5)
    truth = np.array([0.0, 20.0])
    shared = rng.multivariate_normal([0, 0], _cov(0.2, 0.2, 0.0), 3000)
    c = _cov(0.2, 0.2, 0.0)
    ci, info = [], []
    for e in shared:
        mean, cov, w = covariance_intersection([truth + e, truth + e], [c, c])
        ci.append(nees([mean - truth], [cov])[0])
        m2, c2 = fuse_information([truth + e, truth + e], [c, c])
        info.append(nees([m2 - truth], [c2])[0])
    assert np.mean(ci) < 2.0 + 4 * 0.052  # consistent
    assert np.mean(info) > 3.5  # twice overconfident: NEES ~ 4
    mean, cov, w = covariance_intersection([[0, 0], [1, 1]], [C1, C2])
    assert 0.0 <= w <= 1.0 and np.trace(cov) <= min(np.trace(C1), np.trace(C2)) + 1e-15


@pytest.mark.parametrize("means, covs, match", [
    ([[0, 0]], [[[1, 0], [0, -1]]], "positive definite"),
    ([[0, 0]], [[[1, 0.5], [0, 1]]], "symmetric"),
    ([[0, 0, 0]], [C1], r"'means' must be \(n, 2\)"),
    ([[0, np.nan]], [C1], "'means'"),
])
def test_bad_estimates_are_refused_in_one_line(means, covs, match):
    with pytest.raises(NfsimValueError, match=match) as info:
        fuse_information(means, covs)
    assert "\n" not in str(info.value)
