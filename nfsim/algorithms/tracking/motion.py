"""Motion models and the Kalman / IMM filter of the trajectory-aware tracker (issue 12; chapter Sec. 6, "trajectory-aware tracking").

The UE moves in the plane z = 0; the filter's state is [x, y, vx, vy] (constant velocity) or
[x, y, vx, vy, ax, ay] (Singer). Both are linear time-invariant models dx = A x dt + L dw with
white noise w, discretised exactly for a step of n TTIs (Van Loan's method: F = e^{A dt},
Q = int_0^dt e^{A s} L Qc L^T e^{A^T s} ds), cached per step:

- :class:`ConstantVelocity`: white acceleration of power spectral density ``q`` [m^2/s^3] per axis
  (the "nearly constant velocity" model);
- :class:`Singer`: acceleration as a first-order Gauss-Markov process, RMS ``sigma_a`` [m/s^2],
  time constant ``tau`` [s] (Singer 1970): a manoeuvre lasts about tau.

:class:`IMM` runs several models of one state dimension side by side (the interacting multiple
model filter of Blom and Bar-Shalom, 1988), mixing them at each measurement with a Markov chain
of mode switches at rate ``switch_rate`` [1/s]: the mode probabilities follow how hard the UE
manoeuvres, so one configuration copes with the gentle curves at 45 m and the tight ones at 5 m.
The chain is a continuous-time one, P(t) = exp(G t): ``chain="adjacent"`` (default) switches only
between neighbouring levels (rate switch_rate / 2 to each; a Bezier track's curvature changes
gradually, and a quiet mode then leaks little probability into the most agitated one),
``"uniform"`` to any other mode (rate switch_rate / (k - 1) to each).
A single model is the IMM of one.

Everything here is pure: a filter state is an immutable :class:`FilterState` and every step
returns a new one. Positions are Cartesian [m] in the UE plane; the measurement is a position
z = [x, y] with covariance R (from the sweep's decision region, see :mod:`.predictive`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np
from scipy import linalg

from ..._validate import NfsimValueError, check_choice, check_scalar

__all__ = ["ConstantVelocity", "Singer", "IMM", "FilterState", "MOTION_MODELS", "MODE_CHAINS", "discretise",
           "carried_probabilities", "mode_generator"]

MOTION_MODELS = ("cv", "singer", "imm")
MODE_CHAINS = ("adjacent", "uniform")


@dataclass(frozen=True)
class ConstantVelocity:
    """Nearly constant velocity: white acceleration of PSD ``q`` [m^2/s^3] per axis; state [x, y, vx, vy]."""

    q: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", check_scalar("q", self.q, ge=0.0))

    dim = 4

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, L Qc L^T) of dx = A x dt + L dw."""
        a = np.zeros((4, 4))
        a[0, 2] = a[1, 3] = 1.0
        w = np.zeros((4, 4))
        w[2, 2] = w[3, 3] = self.q
        return a, w


@dataclass(frozen=True)
class Singer:
    """Singer acceleration model: RMS acceleration ``sigma_a`` [m/s^2], time constant ``tau`` [s]; 6 states."""

    sigma_a: float
    tau: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma_a", check_scalar("sigma_a", self.sigma_a, ge=0.0))
        object.__setattr__(self, "tau", check_scalar("tau", self.tau, gt=0.0))

    dim = 6

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        alpha = 1.0 / self.tau
        a = np.zeros((6, 6))
        a[0, 2] = a[1, 3] = a[2, 4] = a[3, 5] = 1.0
        a[4, 4] = a[5, 5] = -alpha
        w = np.zeros((6, 6))
        w[4, 4] = w[5, 5] = 2.0 * alpha * self.sigma_a**2  # the PSD that gives a stationary variance sigma_a^2
        return a, w


@lru_cache(maxsize=4096)
def discretise(model, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) of ``model`` for a step of ``dt`` seconds, exactly, cached (read-only arrays).

    The constant-velocity model in closed form (F = [[I, dt I], [0, I]], Q = q [[dt^3/3 I, dt^2/2 I],
    [dt^2/2 I, dt I]]), any other by Van Loan's method (tests/test_predictive.py: they agree).
    """
    if isinstance(model, ConstantVelocity):
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q = np.zeros((4, 4))
        q[0, 0] = q[1, 1] = model.q * dt**3 / 3.0
        q[0, 2] = q[2, 0] = q[1, 3] = q[3, 1] = model.q * dt**2 / 2.0
        q[2, 2] = q[3, 3] = model.q * dt
        f.setflags(write=False)
        q.setflags(write=False)
        return f, q
    return _van_loan(model, dt)


def _van_loan(model, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) by Van Loan's method, expm of [[-A, W], [0, A^T]] h, over a step h = dt / 2^m short enough that
    e^{-A h} stays small (|a_ii| h <= 1/2), then m doublings F <- F F, Q <- F Q F^T + Q: the block method alone
    cancels catastrophically once the decay rate times dt reaches ~20 (a Singer model over a long interval)."""
    a, w = model.continuous()
    d = a.shape[0]
    rate = float(np.max(np.abs(np.diag(a)))) * dt
    halvings = max(0, math.ceil(math.log2(rate / 0.5))) if rate > 0.5 else 0
    h = dt / 2**halvings
    m = np.zeros((2 * d, 2 * d))
    m[:d, :d] = -a
    m[:d, d:] = w
    m[d:, d:] = a.T
    e = linalg.expm(m * h)
    f = e[d:, d:].T
    q = f @ e[:d, d:]
    for _ in range(halvings):
        q = f @ q @ f.T + q
        f = f @ f
    q = 0.5 * (q + q.T)
    f.setflags(write=False)
    q.setflags(write=False)
    return f, q


@numba.njit(cache=True, nogil=True)
def _combine(means, covs, probs):  # pragma: no cover - compiled
    """The mixture's mean and covariance: sum p m and sum p (P + (m - mean)(m - mean)^T)."""
    k, d = means.shape
    mean = np.zeros(d)
    for j in range(k):
        mean += probs[j] * means[j]
    cov = np.zeros((d, d))
    for j in range(k):
        for a in range(d):
            da = means[j, a] - mean[a]
            for b in range(d):
                cov[a, b] += probs[j] * (covs[j, a, b] + da * (means[j, b] - mean[b]))
    return mean, cov


@dataclass(frozen=True, eq=False)
class FilterState:
    """The IMM's estimate at TTI ``tti``: per mode the mean (k, d) and covariance (k, d, d), and the mode probabilities (k,)."""

    tti: int
    means: np.ndarray
    covs: np.ndarray
    probs: np.ndarray

    def _combined(self):
        got = self.__dict__.get("_mix")
        if got is None:  # the state is immutable: combine once
            got = _combine(self.means, self.covs, self.probs)
            object.__setattr__(self, "_mix", got)
        return got

    @property
    def mean(self) -> np.ndarray:
        """The combined mean (the modes' means weighted by their probabilities)."""
        return self._combined()[0]

    @property
    def cov(self) -> np.ndarray:
        """The combined covariance (the modes' covariances plus the spread of their means)."""
        return self._combined()[1]


@numba.njit(cache=True, nogil=True)
def _imm_update(means, covs, probs, pi, z, r_cov):  # pragma: no cover - compiled
    """Mixing, one Kalman update per mode (Joseph form), mode probabilities; and the NIS of the combined prediction.

    The measurement is the position (the first two states).
    """
    k, d = means.shape
    # the combined prediction's normalised innovation squared
    mean = np.zeros(d)
    for j in range(k):
        mean += probs[j] * means[j]
    comb = np.zeros((2, 2))
    for j in range(k):
        for a in range(2):
            for b in range(2):
                comb[a, b] += probs[j] * (covs[j, a, b] + (means[j, a] - mean[a]) * (means[j, b] - mean[b]))
    s = comb + r_cov
    det = s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]
    e0, e1 = z[0] - mean[0], z[1] - mean[1]
    nis = (s[1, 1] * e0 * e0 - (s[0, 1] + s[1, 0]) * e0 * e1 + s[0, 0] * e1 * e1) / det
    # interaction
    c = pi.T @ probs
    mixed_m = np.zeros((k, d))
    mixed_c = np.zeros((k, d, d))
    for j in range(k):
        cj = c[j] if c[j] > 0 else 1.0
        for i in range(k):
            w = pi[i, j] * probs[i] / cj
            mixed_m[j] += w * means[i]
        for i in range(k):
            w = pi[i, j] * probs[i] / cj
            dm = means[i] - mixed_m[j]
            for a in range(d):
                for b in range(d):
                    mixed_c[j, a, b] += w * (covs[i, a, b] + dm[a] * dm[b])
    out_m = np.empty((k, d))
    out_c = np.empty((k, d, d))
    like = np.empty(k)
    for j in range(k):
        p = mixed_c[j]
        s00 = p[0, 0] + r_cov[0, 0]
        s01 = p[0, 1] + r_cov[0, 1]
        s10 = p[1, 0] + r_cov[1, 0]
        s11 = p[1, 1] + r_cov[1, 1]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        e0, e1 = z[0] - mixed_m[j, 0], z[1] - mixed_m[j, 1]
        gain = np.empty((d, 2))
        for a in range(d):
            gain[a, 0] = p[a, 0] * i00 + p[a, 1] * i10
            gain[a, 1] = p[a, 0] * i01 + p[a, 1] * i11
        for a in range(d):
            out_m[j, a] = mixed_m[j, a] + gain[a, 0] * e0 + gain[a, 1] * e1
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T
        ikh = np.eye(d)
        for a in range(d):
            ikh[a, 0] -= gain[a, 0]
            ikh[a, 1] -= gain[a, 1]
        out_c[j] = ikh @ p @ ikh.T + gain @ r_cov @ gain.T
        q = (i00 * e0 * e0 + (i01 + i10) * e0 * e1 + i11 * e1 * e1)
        like[j] = np.exp(-0.5 * q) / (2.0 * np.pi * np.sqrt(max(det, 1e-300)))
    post = c * like
    total = post.sum()
    if total > 0 and np.isfinite(total):
        post = post / total
    else:
        post = np.full(k, 1.0 / k)
    return out_m, out_c, post, nis


@numba.njit(cache=True, nogil=True)
def _cv_predict(means, covs, q, dt):  # pragma: no cover - compiled
    """Constant-velocity modes dt seconds ahead: F m and F P F^T + Q per mode (the closed form of :func:`discretise`)."""
    k = means.shape[0]
    out_m = np.empty_like(means)
    out_c = np.empty_like(covs)
    t2, t3 = dt * dt / 2.0, dt * dt * dt / 3.0
    for j in range(k):
        m = means[j]
        out_m[j, 0] = m[0] + dt * m[2]
        out_m[j, 1] = m[1] + dt * m[3]
        out_m[j, 2] = m[2]
        out_m[j, 3] = m[3]
        c = covs[j]
        # G = F P (rows 0, 1 gain dt times rows 2, 3), then G F^T (columns alike)
        g = c.copy()
        for b in range(4):
            g[0, b] += dt * c[2, b]
            g[1, b] += dt * c[3, b]
        h = g.copy()
        for a in range(4):
            h[a, 0] += dt * g[a, 2]
            h[a, 1] += dt * g[a, 3]
        h[0, 0] += q[j] * t3
        h[1, 1] += q[j] * t3
        h[0, 2] += q[j] * t2
        h[2, 0] += q[j] * t2
        h[1, 3] += q[j] * t2
        h[3, 1] += q[j] * t2
        h[2, 2] += q[j] * dt
        h[3, 3] += q[j] * dt
        out_c[j] = h
    return out_m, out_c


def mode_generator(k: int, switch_rate: float, chain: str = "adjacent") -> np.ndarray:
    """The generator G (k, k) of the IMM's continuous-time mode chain (module docstring): symmetric, rows sum to 0."""
    chain = check_choice("chain", chain, MODE_CHAINS)
    g = np.zeros((k, k))
    if k > 1:
        if chain == "uniform":
            g[:] = switch_rate / (k - 1)
        else:
            i = np.arange(k - 1)
            g[i, i + 1] = g[i + 1, i] = 0.5 * switch_rate
        np.fill_diagonal(g, 0.0)
        np.fill_diagonal(g, -g.sum(axis=1))
    return g


@numba.njit(cache=True, nogil=True)
def carried_probabilities(evals, evecs, probs, t):  # pragma: no cover - compiled
    """The mode probabilities ``probs`` carried t seconds ahead by the IMM's chain: P(t)^T probs for
    P(t) = V e^{Lambda t} V^T (G symmetric), clipped at 0 and renormalised."""
    out = np.empty(probs.shape[0])
    if probs.shape[0] == 1:
        out[0] = 1.0
        return out
    carried_into(evals, evecs, evecs.T @ probs, t, np.empty(probs.shape[0]), out)
    return out


@numba.njit(cache=True, nogil=True)
def carried_into(evals, evecs, spectral, t, w, out):  # pragma: no cover - compiled
    """:func:`carried_probabilities` into ``out`` (k >= 2) from ``spectral`` = V^T probs, which does not
    depend on t: a caller that carries one ``probs`` to many t computes it once (``w``: scratch, k)."""
    k = out.shape[0]
    for j in range(k):
        w[j] = spectral[j] * math.exp(evals[j] * t)
    mixed = evecs @ w
    total = 0.0
    for j in range(k):
        out[j] = max(mixed[j], 0.0)
        total += out[j]
    for j in range(k):  # the same IEEE division per element as ``out / total``
        out[j] /= total


class IMM:
    """An interacting multiple model filter over models of one state dimension (module docstring).

    Parameters
    ----------
    models : sequence of ConstantVelocity or Singer
    tti : float
        The TTI [s]: steps are whole TTIs.
    switch_rate : float
        Rate [1/s] at which the UE leaves its current mode (a middle one, for ``chain="adjacent"``).
    chain : {"adjacent", "uniform"}
        Which modes a switch may reach (:func:`mode_generator`).
    """

    def __init__(self, models, *, tti: float, switch_rate: float = 2.0, chain: str = "adjacent") -> None:
        models = tuple(models)
        if not models or len({m.dim for m in models}) != 1:
            raise NfsimValueError(f"'models' must be one or more models of one state dimension (got {models!r})")
        self.models = models
        self.dim = models[0].dim
        self.tti = check_scalar("tti", tti, gt=0.0)
        self.switch_rate = check_scalar("switch_rate", switch_rate, ge=0.0)
        self._cv = all(isinstance(m, ConstantVelocity) for m in models)
        self._q = np.array([getattr(m, "q", 0.0) for m in models])
        self.chain = check_choice("chain", chain, MODE_CHAINS)
        self._evals, self._evecs = np.linalg.eigh(mode_generator(len(models), self.switch_rate, self.chain))
        self._steps: dict = {}
        self._transitions: dict = {}

    # -- time ---------------------------------------------------------------------------------------
    def _matrices(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(F (d, d), Q (k, d, d)) for a step of n TTIs (all models share F when they are all CV)."""
        got = self._steps.get(n)
        if got is None:
            dt = n * self.tti
            pairs = [discretise(m, dt) for m in self.models]
            got = (np.stack([f for f, _ in pairs]), np.stack([q for _, q in pairs]))
            if len(self._steps) > 4096:
                self._steps.clear()
            self._steps[n] = got
        return got

    def transition(self, n: int) -> np.ndarray:
        """The Markov matrix of mode switches over n TTIs (row: from, column: to), cached (read-only)."""
        got = self._transitions.get(n)
        if got is None:
            k = len(self.models)
            if k == 1:
                got = np.ones((1, 1))
            else:
                got = (self._evecs * np.exp(self._evals * (n * self.tti))) @ self._evecs.T  # exp(G t), symmetric
                got = np.maximum(got, 0.0)
                got /= got.sum(axis=1, keepdims=True)
            got.setflags(write=False)
            if len(self._transitions) > 4096:
                self._transitions.clear()
            self._transitions[n] = got
        return got

    def start(self, tti: int, position, velocity, *, position_var: float, velocity_var: float,
              probs=None) -> FilterState:
        """A state at TTI ``tti`` from a known position and velocity with these variances [m^2, m^2/s^2];
        the modes' probabilities ``probs`` (default: equal)."""
        k = len(self.models)
        mean = np.zeros(self.dim)
        mean[:2], mean[2:4] = position, velocity
        cov = np.zeros((self.dim, self.dim))
        cov[0, 0] = cov[1, 1] = position_var
        cov[2, 2] = cov[3, 3] = velocity_var
        covs = np.tile(cov, (k, 1, 1))
        for j, m in enumerate(self.models):
            if isinstance(m, Singer):  # the acceleration is unknown: its stationary variance
                covs[j, 4, 4] = covs[j, 5, 5] = m.sigma_a**2
        if probs is None:
            probs = np.full(k, 1.0 / k)
        else:
            probs = np.asarray(probs, dtype=float)
            if probs.shape != (k,) or not np.all(probs >= 0) or not math.isclose(probs.sum(), 1.0, rel_tol=1e-9):
                raise NfsimValueError(f"'probs' must be {k} non-negative mode probabilities summing to 1 (got {probs!r})")
        return FilterState(int(tti), np.tile(mean, (k, 1)), covs, probs)

    def predict(self, state: FilterState, tti: int) -> FilterState:
        """The state predicted to TTI ``tti`` (>= state.tti), the modes' probabilities carried by the Markov chain."""
        n = int(tti) - state.tti
        if n < 0:
            raise NfsimValueError(f"'tti' must not precede the filter's TTI {state.tti} (got {tti})")
        if n == 0:
            return state
        if self._cv:
            means, covs = _cv_predict(state.means, state.covs, self._q, n * self.tti)
        else:
            f, q = self._matrices(n)
            means = np.einsum("jab,jb->ja", f, state.means)
            covs = f @ state.covs @ np.transpose(f, (0, 2, 1)) + q
        return FilterState(int(tti), means, covs, self.transition(n).T @ state.probs)

    def positions(self, state: FilterState, ttis: np.ndarray):
        """The predicted mean positions (x, y) and position covariances (n, 2, 2) at future TTIs, vectorised.

        Constant-velocity modes in closed form (p + v t; P_pp + t (P_pv + P_vp) + t^2 P_vv + q t^3 / 3 I),
        combined with the mode probabilities the Markov chain carries to each TTI (as :meth:`predict`);
        other models step by step.
        """
        ttis = np.asarray(ttis, dtype=np.int64)
        t = (ttis - state.tti) * self.tti
        k = len(self.models)
        if self._cv:
            m, c = state.means, state.covs
            pos = m[:, None, :2] + t[None, :, None] * m[:, None, 2:4]  # (k, n, 2)
            cross = c[:, :2, 2:4] + c[:, 2:4, :2]
            covs_j = (c[:, None, :2, :2] + t[None, :, None, None] * cross[:, None]
                      + (t * t)[None, :, None, None] * c[:, None, 2:4, 2:4]
                      + (self._q[:, None] * (t**3 / 3.0)[None, :])[:, :, None, None] * np.eye(2)[None, None])
            if k == 1:
                return pos[0, :, 0], pos[0, :, 1], covs_j[0]
            probs = np.stack([carried_probabilities(self._evals, self._evecs, state.probs, float(tn)) for tn in t], axis=1)
            mean = np.einsum("jn,jnd->nd", probs, pos)
            d = pos - mean[None]
            covs = np.einsum("jn,jnab->nab", probs, covs_j + d[..., :, None] * d[..., None, :])
            return mean[:, 0], mean[:, 1], covs
        xs = np.zeros(ttis.size)
        ys = np.zeros(ttis.size)
        covs = np.zeros((ttis.size, 2, 2))
        for j, kk in enumerate(ttis):
            p = self.predict(state, int(kk))
            mm, cc = p.mean, p.cov
            xs[j], ys[j] = mm[0], mm[1]
            covs[j] = cc[:2, :2]
        return xs, ys, covs

    def update(self, state: FilterState, z, r_cov) -> tuple[FilterState, float]:
        """Mixing, per-mode Kalman update with the position measurement z (2,), R (2, 2), mode probabilities.

        Returns the new state and the normalised innovation squared of the combined prediction.
        """
        z = np.asarray(z, dtype=float)
        r_cov = np.ascontiguousarray(r_cov, dtype=float)
        means, covs, probs, nis = _imm_update(state.means, state.covs, state.probs, self.transition(1), z, r_cov)
        return FilterState(state.tti, means, covs, probs), float(nis)


def make_imm(kind: str, levels, *, tti: float, switch_rate: float, tau: float = 1.0, chain: str = "adjacent") -> IMM:
    """The filter of a motion-model name: "cv" (one CV model, the first level), "singer" (one Singer model,
    RMS acceleration the first level), "imm" (CV models at every level of white-acceleration PSD)."""
    kind = check_choice("motion_model", kind, MOTION_MODELS)
    levels = tuple(float(v) for v in levels)
    if kind == "cv":
        return IMM([ConstantVelocity(levels[0])], tti=tti, switch_rate=switch_rate)
    if kind == "singer":
        return IMM([Singer(levels[0], tau)], tti=tti, switch_rate=switch_rate)
    return IMM([ConstantVelocity(q) for q in levels], tti=tti, switch_rate=switch_rate, chain=chain)
