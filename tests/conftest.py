"""Shared fixtures. Reference values cite the chapter (../shared/spec/chapter.tex) or NOTES.md."""

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import nfsim  # noqa: E402


@pytest.fixture(scope="session")
def dma():
    """The chapter's default array: Nm = 10, Ne = 200, lambda = 1 cm, d = lambda/2, z0 = 1 m."""
    return nfsim.DMA()


@pytest.fixture(scope="session")
def centred(dma):
    """Same array with z0 = -(Ne-1) d_e / 2 (chapter Figs. 'Dr limits' to 'Dr and Dphi limits')."""
    return dma.centred()


def brute_gain(dma, p, q, weights=None):
    """|a^H(p) diag(w) a(q)|^2 / (sum w)^2 element by element from the element coordinates."""
    pos = dma.element_positions
    up = np.array([p[0] * np.cos(p[1]), p[0] * np.sin(p[1]), 0.0])
    uq = np.array([q[0] * np.cos(q[1]), q[0] * np.sin(q[1]), 0.0])
    dp = np.linalg.norm(pos - up, axis=1)
    dq = np.linalg.norm(pos - uq, axis=1)
    a_p = np.exp(-1j * dma.wavenumber * dp)
    a_q = np.exp(-1j * dma.wavenumber * dq)
    w = np.ones(dma.n_total) if weights is None else weights
    return abs(np.vdot(a_p, w * a_q)) ** 2 / np.sum(w) ** 2


@pytest.fixture(scope="session", autouse=True)
def _trace_cache(tmp_path_factory):
    """Ray-traced scenes' traces go to a folder of this session, not the user's cache (nfsim.scenes)."""
    import os

    old = os.environ.get("NFSIM_TRACE_CACHE")
    os.environ["NFSIM_TRACE_CACHE"] = str(tmp_path_factory.mktemp("traces"))
    yield
    if old is None:
        os.environ.pop("NFSIM_TRACE_CACHE", None)
    else:
        os.environ["NFSIM_TRACE_CACHE"] = old
