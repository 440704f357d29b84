"""Motion models and the Kalman / IMM filter of the trajectory-aware tracker (chapter Sec. 6, "trajectory-aware tracking").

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

from ...physics.fmath import exp as _exp

from ..._fastinit import fast_init
from ..._validate import NfsimValueError, check_choice, check_scalar

__all__ = ["ConstantVelocity", "Singer", "IMM", "FilterState", "MOTION_MODELS", "MODE_CHAINS", "discretise",
           "carried_probabilities", "carried_into", "spectral_of", "mode_generator", "jacobi_eigh", "expm", "carry",
           "combine_modes", "cv_predict", "imm_update", "transition_matrix"]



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
        w[4, 4] = w[5, 5] = 2.0 * alpha * (self.sigma_a * self.sigma_a)  # the PSD that gives a stationary variance sigma_a^2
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
        q[0, 0] = q[1, 1] = model.q * (dt * dt * dt) / 3.0
        q[0, 2] = q[2, 0] = q[1, 3] = q[3, 1] = model.q * (dt * dt) / 2.0
        q[2, 2] = q[3, 3] = model.q * dt
        f.setflags(write=False)
        q.setflags(write=False)
        return f, q
    return _van_loan(model, dt)


def _van_loan(model, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(F, Q) by Van Loan's method, expm of [[-A, W], [0, A^T]] h, over a step h = dt / 2^m short enough that
    e^{-A h} stays small (|a_ii| h <= 1/2), then m doublings F <- F F, Q <- F Q F^T + Q: the block method alone
    cancels catastrophically once the decay rate times dt reaches ~20 (a Singer model over a long interval).
    Every product and the exponential are explicit loops in a fixed order (:func:`_van_loan_kernel`)."""
    a, w = model.continuous()
    f, q = _van_loan_kernel(np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(w, dtype=np.float64),
                            float(dt))
    f.setflags(write=False)
    q.setflags(write=False)
    return f, q


_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _matmul(a, b):  # pragma: no cover - compiled
    """a @ b for small float64 matrices, each entry summed over k in order (no BLAS: the same bits on every CPU)."""
    n, m = a.shape[0], b.shape[1]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(a.shape[1]):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


@_jit
def _transpose(a):  # pragma: no cover - compiled
    out = np.empty((a.shape[1], a.shape[0]))
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[j, i] = a[i, j]
    return out


@_jit
def expm(m):  # pragma: no cover - compiled
    """e^M of a small float64 matrix: scaling by 2^-s until the max-row-sum norm is <= 1/2, a degree-18 Taylor
    polynomial (truncation < 1e-22 there), then s squarings; explicit loops only (tests/test_predictive.py: against
    scipy.linalg.expm)."""
    n = m.shape[0]
    norm = 0.0
    for i in range(n):
        row = 0.0
        for j in range(n):
            row += abs(m[i, j])
        norm = max(norm, row)
    s = 0
    scale = 1.0
    while norm * scale > 0.5:
        scale *= 0.5
        s += 1
    a = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            a[i, j] = m[i, j] * scale
    # Horner: I + A (I + A/2 (I + A/3 (... (I + A/18))))
    out = np.eye(n)
    for k in range(18, 0, -1):
        t = _matmul(a, out)
        for i in range(n):
            for j in range(n):
                out[i, j] = (1.0 if i == j else 0.0) + t[i, j] / k
    for _ in range(s):
        out = _matmul(out, out)
    return out


@_jit
def _van_loan_kernel(a, w, dt):  # pragma: no cover - compiled
    d = a.shape[0]
    rate = 0.0
    for i in range(d):
        rate = max(rate, abs(a[i, i]))
    rate *= dt
    h = dt
    halvings = 0
    while rate > 0.5:  # h = dt / 2^m with |a_ii| h <= 1/2
        rate *= 0.5
        h *= 0.5
        halvings += 1
    m = np.zeros((2 * d, 2 * d))
    for i in range(d):
        for j in range(d):
            m[i, j] = -a[i, j] * h
            m[i, d + j] = w[i, j] * h
            m[d + i, d + j] = a[j, i] * h
    e = expm(m)
    f = np.empty((d, d))
    e12 = np.empty((d, d))
    for i in range(d):
        for j in range(d):
            f[i, j] = e[d + j, d + i]
            e12[i, j] = e[i, d + j]
    q = _matmul(f, e12)
    for _ in range(halvings):
        q2 = _matmul(_matmul(f, q), _transpose(f))
        for i in range(d):
            for j in range(d):
                q2[i, j] += q[i, j]
        q = q2
        f = _matmul(f, f)
    out = np.empty((d, d))
    for i in range(d):
        for j in range(d):
            out[i, j] = 0.5 * (q[i, j] + q[j, i])
    return f, out


def jacobi_eigh(a) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and eigenvectors (columns) of a small symmetric matrix by the cyclic Jacobi method
    (Golub and Van Loan, Alg. 8.5.3): rotations in a fixed order until the off-diagonal part's square is below
    1e-40 of the matrix's (or 100 sweeps). Plain Python floats: IEEE operations and sqrt, one rounding each, the
    same bits on every machine (LAPACK's eigh differs from CPU to CPU in the last bits); run once per filter."""
    b = [[float(v) for v in row] for row in np.asarray(a, dtype=np.float64)]
    n = len(b)
    v = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    total = 0.0
    for p in range(n):
        for q in range(n):
            total += b[p][q] * b[p][q]
    for _ in range(100):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += b[p][q] * b[p][q]
        if not off > 1e-40 * total:  # converged (or all zero)
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if b[p][q] == 0.0:
                    continue
                theta = (b[q][q] - b[p][p]) / (2.0 * b[p][q])
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(n):  # B <- B J (columns p, q)
                    bkp, bkq = b[k][p], b[k][q]
                    b[k][p] = c * bkp - sn * bkq
                    b[k][q] = sn * bkp + c * bkq
                for k in range(n):  # B <- J^T B (rows p, q)
                    bpk, bqk = b[p][k], b[q][k]
                    b[p][k] = c * bpk - sn * bqk
                    b[q][k] = sn * bpk + c * bqk
                for k in range(n):  # V <- V J
                    vkp, vkq = v[k][p], v[k][q]
                    v[k][p] = c * vkp - sn * vkq
                    v[k][q] = sn * vkp + c * vkq
    order = sorted(range(n), key=lambda i: b[i][i])  # ascending; sorted is stable: ties keep their index order
    return (np.array([b[i][i] for i in order]), np.array([[v[k][i] for i in order] for k in range(n)]).reshape(n, n))


@_jit
def combine_modes(means, covs, probs):  # pragma: no cover - compiled
    """The mixture's mean and covariance: sum p m and sum p (P + (m - mean)(m - mean)^T), each sum over the modes in order."""
    k, d = means.shape
    mean = np.zeros(d)
    for j in range(k):
        for a in range(d):
            mean[a] += probs[j] * means[j, a]
    cov = np.zeros((d, d))
    for j in range(k):
        for a in range(d):
            da = means[j, a] - mean[a]
            for b in range(d):
                cov[a, b] += probs[j] * (covs[j, a, b] + da * (means[j, b] - mean[b]))
    return mean, cov


@fast_init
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
            got = combine_modes(self.means, self.covs, self.probs)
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


@_jit
def imm_update(means, covs, probs, pi, z, r_cov):  # pragma: no cover - compiled
    """Mixing, one Kalman update per mode (Joseph form), mode probabilities; and the NIS of the combined prediction.

    The measurement is the position (the first two states). Explicit loops, every sum in index order.
    """
    k, d = means.shape
    # the combined prediction's normalised innovation squared
    mean = np.zeros(d)
    for j in range(k):
        for a in range(d):
            mean[a] += probs[j] * means[j, a]
    c00 = c01 = c10 = c11 = 0.0
    for j in range(k):
        e0, e1 = means[j, 0] - mean[0], means[j, 1] - mean[1]
        c00 += probs[j] * (covs[j, 0, 0] + e0 * e0)
        c01 += probs[j] * (covs[j, 0, 1] + e0 * e1)
        c10 += probs[j] * (covs[j, 1, 0] + e1 * e0)
        c11 += probs[j] * (covs[j, 1, 1] + e1 * e1)
    s00, s01, s10, s11 = c00 + r_cov[0, 0], c01 + r_cov[0, 1], c10 + r_cov[1, 0], c11 + r_cov[1, 1]
    det = s00 * s11 - s01 * s10
    e0, e1 = z[0] - mean[0], z[1] - mean[1]
    nis = (s11 * e0 * e0 - (s01 + s10) * e0 * e1 + s00 * e1 * e1) / det
    # interaction: c_j = sum_i pi_ij p_i
    c = np.zeros(k)
    for j in range(k):
        for i in range(k):
            c[j] += pi[i, j] * probs[i]
    mixed_m = np.zeros((k, d))
    mixed_c = np.zeros((k, d, d))
    for j in range(k):
        cj = c[j] if c[j] > 0 else 1.0
        for i in range(k):
            w = pi[i, j] * probs[i] / cj
            for a in range(d):
                mixed_m[j, a] += w * means[i, a]
        for i in range(k):
            w = pi[i, j] * probs[i] / cj
            for a in range(d):
                da = means[i, a] - mixed_m[j, a]
                for b in range(d):
                    mixed_c[j, a, b] += w * (covs[i, a, b] + da * (means[i, b] - mixed_m[j, b]))
    out_m = np.empty((k, d))
    out_c = np.empty((k, d, d))
    like = np.empty(k)
    gain = np.empty((d, 2))
    ikh = np.empty((d, d))
    tmp = np.empty((d, d))
    for j in range(k):
        p = mixed_c[j]
        s00 = p[0, 0] + r_cov[0, 0]
        s01 = p[0, 1] + r_cov[0, 1]
        s10 = p[1, 0] + r_cov[1, 0]
        s11 = p[1, 1] + r_cov[1, 1]
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        e0, e1 = z[0] - mixed_m[j, 0], z[1] - mixed_m[j, 1]
        for a in range(d):
            gain[a, 0] = p[a, 0] * i00 + p[a, 1] * i10
            gain[a, 1] = p[a, 0] * i01 + p[a, 1] * i11
        for a in range(d):
            out_m[j, a] = mixed_m[j, a] + gain[a, 0] * e0 + gain[a, 1] * e1
        # Joseph form: (I - K H) P (I - K H)^T + K R K^T
        for a in range(d):
            for b in range(d):
                ikh[a, b] = (1.0 if a == b else 0.0) - (gain[a, b] if b < 2 else 0.0)
        for a in range(d):  # tmp = (I - K H) P
            for b in range(d):
                acc = 0.0
                for t in range(d):
                    acc += ikh[a, t] * p[t, b]
                tmp[a, b] = acc
        for a in range(d):  # tmp (I - K H)^T + K R K^T
            for b in range(d):
                acc = 0.0
                for t in range(d):
                    acc += tmp[a, t] * ikh[b, t]
                kr0 = gain[a, 0] * r_cov[0, 0] + gain[a, 1] * r_cov[1, 0]
                kr1 = gain[a, 0] * r_cov[0, 1] + gain[a, 1] * r_cov[1, 1]
                out_c[j, a, b] = acc + (kr0 * gain[b, 0] + kr1 * gain[b, 1])
        q = (i00 * e0 * e0 + (i01 + i10) * e0 * e1 + i11 * e1 * e1)
        like[j] = _exp(-0.5 * q) / (2.0 * np.pi * math.sqrt(max(det, 1e-300)))
    total = 0.0
    post = np.empty(k)
    for j in range(k):
        post[j] = c[j] * like[j]
        total += post[j]
    if total > 0 and total < np.inf:
        for j in range(k):
            post[j] = post[j] / total
    else:
        for j in range(k):
            post[j] = 1.0 / k
    return out_m, out_c, post, nis


@_jit
def cv_predict(means, covs, q, dt):  # pragma: no cover - compiled
    """Constant-velocity modes dt seconds ahead: F m and F P F^T + Q per mode (the closed form of :func:`discretise`)."""
    k = means.shape[0]
    out_m = np.empty_like(means)
    out_c = np.empty_like(covs)
    t2, t3 = dt * dt / 2.0, dt * dt * dt / 3.0
    g = np.empty((4, 4))
    for j in range(k):
        out_m[j, 0] = means[j, 0] + dt * means[j, 2]
        out_m[j, 1] = means[j, 1] + dt * means[j, 3]
        out_m[j, 2] = means[j, 2]
        out_m[j, 3] = means[j, 3]
        # G = F P (rows 0, 1 gain dt times rows 2, 3), then G F^T (columns alike)
        for a in range(4):
            for b in range(4):
                g[a, b] = covs[j, a, b]
        for b in range(4):
            g[0, b] += dt * covs[j, 2, b]
            g[1, b] += dt * covs[j, 3, b]
        for a in range(4):
            for b in range(4):
                out_c[j, a, b] = g[a, b]
        for a in range(4):
            out_c[j, a, 0] += dt * g[a, 2]
            out_c[j, a, 1] += dt * g[a, 3]
        out_c[j, 0, 0] += q[j] * t3
        out_c[j, 1, 1] += q[j] * t3
        out_c[j, 0, 2] += q[j] * t2
        out_c[j, 2, 0] += q[j] * t2
        out_c[j, 1, 3] += q[j] * t2
        out_c[j, 3, 1] += q[j] * t2
        out_c[j, 2, 2] += q[j] * dt
        out_c[j, 3, 3] += q[j] * dt
    return out_m, out_c


@_jit
def _linear_predict(f, q, means, covs):  # pragma: no cover - compiled
    """Per mode j: F_j m_j and F_j P_j F_j^T + Q_j (the general models), every sum in index order."""
    k, d = means.shape
    out_m = np.empty((k, d))
    out_c = np.empty((k, d, d))
    tmp = np.empty((d, d))
    for j in range(k):
        for a in range(d):
            acc = 0.0
            for b in range(d):
                acc += f[j, a, b] * means[j, b]
            out_m[j, a] = acc
        for a in range(d):
            for b in range(d):
                acc = 0.0
                for t in range(d):
                    acc += f[j, a, t] * covs[j, t, b]
                tmp[a, b] = acc
        for a in range(d):
            for b in range(d):
                acc = 0.0
                for t in range(d):
                    acc += tmp[a, t] * f[j, b, t]
                out_c[j, a, b] = acc + q[j, a, b]
    return out_m, out_c


@_jit
def transition_matrix(evals, evecs, t):  # pragma: no cover - compiled
    """exp(G t) = V e^{Lambda t} V^T, clipped at 0, each row renormalised: the Markov matrix of mode switches."""
    k = evals.shape[0]
    e = np.empty(k)
    for j in range(k):
        e[j] = _exp(evals[j] * t)
    out = np.empty((k, k))
    for a in range(k):
        total = 0.0
        for b in range(k):
            acc = 0.0
            for j in range(k):
                acc += evecs[a, j] * e[j] * evecs[b, j]
            out[a, b] = max(acc, 0.0)
            total += out[a, b]
        for b in range(k):
            out[a, b] = out[a, b] / total
    return out


@_jit
def carry(pi, probs):  # pragma: no cover - compiled
    """pi^T probs (the mode probabilities one step of the chain later), each sum in index order."""
    k = probs.shape[0]
    out = np.zeros(k)
    for j in range(k):
        for i in range(k):
            out[j] += pi[i, j] * probs[i]
    return out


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


@_jit
def spectral_of(evecs, probs):  # pragma: no cover - compiled
    """V^T probs, each sum in index order: the input of :func:`carried_into`."""
    k = probs.shape[0]
    out = np.zeros(k)
    for j in range(k):
        for i in range(k):
            out[j] += evecs[i, j] * probs[i]
    return out


@_jit
def carried_probabilities(evals, evecs, probs, t):  # pragma: no cover - compiled
    """The mode probabilities ``probs`` carried t seconds ahead by the IMM's chain: P(t)^T probs for
    P(t) = V e^{Lambda t} V^T (G symmetric), clipped at 0 and renormalised."""
    out = np.empty(probs.shape[0])
    if probs.shape[0] == 1:
        out[0] = 1.0
        return out
    carried_into(evals, evecs, spectral_of(evecs, probs), t, np.empty(probs.shape[0]), out)
    return out


@_jit
def carried_into(evals, evecs, spectral, t, w, out):  # pragma: no cover - compiled
    """:func:`carried_probabilities` into ``out`` (k >= 2) from ``spectral`` = V^T probs, which does not
    depend on t: a caller that carries one ``probs`` to many t computes it once (``w``: scratch, k)."""
    k = out.shape[0]
    for j in range(k):
        w[j] = spectral[j] * _exp(evals[j] * t)
    total = 0.0
    for a in range(k):
        acc = 0.0
        for j in range(k):
            acc += evecs[a, j] * w[j]
        out[a] = max(acc, 0.0)
        total += out[a]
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
        self._evals, self._evecs = jacobi_eigh(mode_generator(len(models), self.switch_rate, self.chain))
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
                got = transition_matrix(self._evals, self._evecs, n * self.tti)  # exp(G t), clipped, rows renormalised
            got.setflags(write=False)
            if len(self._transitions) > 4096:
                self._transitions.clear()
            self._transitions[n] = got
        return got

    def start(self, tti: int, position, velocity, *, position_var: float, velocity_var: float,
              probs=None, cov=None) -> FilterState:
        """A state at TTI ``tti`` from a known position and velocity with these variances [m^2, m^2/s^2];
        the modes' probabilities ``probs`` (default: equal). ``cov``: instead of the variances, the full
        4 x 4 covariance of (x, y, vx, vy) (a track handed over by another BS), for every mode."""
        k = len(self.models)
        mean = np.zeros(self.dim)
        mean[:2], mean[2:4] = position, velocity
        cov4 = cov
        cov = np.zeros((self.dim, self.dim))
        if cov4 is None:
            cov[0, 0] = cov[1, 1] = position_var
            cov[2, 2] = cov[3, 3] = velocity_var
        else:
            cov[:4, :4] = np.asarray(cov4, dtype=float).reshape(4, 4)
        covs = np.tile(cov, (k, 1, 1))
        for j, m in enumerate(self.models):
            if isinstance(m, Singer):  # the acceleration is unknown: its stationary variance
                covs[j, 4, 4] = covs[j, 5, 5] = m.sigma_a * m.sigma_a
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
        memo = state.__dict__.get("_predicted")
        if memo is not None and memo[0] is self and memo[1] == n:  # a tracker's plan and update predict to the same TTI
            return memo[2]
        if self._cv:
            means, covs = cv_predict(state.means, state.covs, self._q, n * self.tti)
        else:
            f, q = self._matrices(n)
            means, covs = _linear_predict(f, q, state.means, state.covs)
        out = FilterState(int(tti), means, covs, carry(self.transition(n), state.probs))
        object.__setattr__(state, "_predicted", (self, n, out))  # the state is immutable: the last prediction holds
        return out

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
                      + (self._q[:, None] * (t * t * t / 3.0)[None, :])[:, :, None, None] * np.eye(2)[None, None])
            if k == 1:
                return pos[0, :, 0], pos[0, :, 1], covs_j[0]
            probs = np.stack([carried_probabilities(self._evals, self._evecs, state.probs, float(tn)) for tn in t], axis=1)
            # sums over the modes (axis 0) in order: numpy adds the slices one after the other
            mean = (probs[:, :, None] * pos).sum(axis=0)
            d = pos - mean[None]
            covs = (probs[:, :, None, None] * (covs_j + d[..., :, None] * d[..., None, :])).sum(axis=0)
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
        means, covs, probs, nis = imm_update(state.means, state.covs, state.probs, self.transition(1), z, r_cov)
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
