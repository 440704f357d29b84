"""A cell's downlink as location-division multiple access (LDMA): every UE on the whole band at once.

With ``CellConfig(access="ldma")`` the K UEs of a cell share one time-frequency resource instead
of splitting the band (FDMA, :mod:`nfsim.sim.cell`). The DMA holds ONE set of Lorentzian element
weights and its N_m RF chains a digital precoder (:mod:`nfsim.physics.multiuser`); a registered
beamformer (:mod:`nfsim.algorithms.beamformers`) designs both from the BS's estimates of the users,
the foci of their current beams. The model:

- **Designs follow the estimates.** A new design is due whenever any UE's beam focus changes (a
  new estimate, a moving beam's refocus) or a UE leaves the cell; it is made from every present
  UE's focus at that TTI and serves from ``precoder_latency`` later (rounded up to whole TTIs; the
  previous design serves meanwhile, its streams for every UE it was made for).
- **SINR exactly, every TTI.** Each present UE's SINR at its true position under the serving
  design (:func:`~nfsim.physics.multiuser.effective_rows_into`, :func:`~nfsim.physics.multiuser.row_sinr_into`): its own stream's power over the other streams'
  plus the noise, the blockage loss on its channel while its LoS is blocked. The total RF power and
  the noise are the single link's (``dl_power_dbm``, ``noise_dbm`` over the whole band), so a cell
  of one UE has the single link's SNR (to rounding).
- **The air time is FDMA's.** The UL bursts share the one front end as in FDMA (the trackers
  run as they do there, on their beams' gains), so the cell's overhead is the same and UE u's
  spectral efficiency is (1 - overhead) mean_t log2(1 + SINR_u,t) over its TTIs, on the whole band.

The trackers run unchanged; what LDMA changes is what their beams deliver. The beams must have a
focus: schemes whose beams are plane waves (5G NR's codebooks) are refused for LDMA cells.

**Estimations timed by the SINR** (``CellConfig(coherence="sinr")``, :class:`SinrRule`). With the
default ``"gain"`` each UE's next estimation is due when its scheme says (Algorithm 2: its beam's
gain coherence over its predicted speed). Under ``"sinr"`` it is also due when the UE's SINR
coherence expires: after each decision the BS designs the beamformer of every present UE's current
beam (the decided one for this UE) and takes the distance :func:`~nfsim.physics.sinr_coherence`
gives for this UE at its focus (the SINR may fall to kappa of its value, the link's kappa): along
its predicted velocity where the scheme reports one (``predictive``: less ``k_sigma`` times the
position's standard deviation), else in the fastest-degradation direction (Algorithm 2). Over the
reported speed it is the SINR coherence time; the decision's interval is the shorter of the two
(at least one TTI). The slot table gains ``sinr_t_c_s`` and ``sinr_distance_m``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._validate import NfsimValueError
from ..algorithms.beamformers import choose_access, design_beamformer
from ..algorithms.tracking import NEVER, Decision
from ..physics.fmath import cos as _cos, hypot as _hypot, pow as _pow, sin as _sin, vlog10
from ..physics.link import dbm_to_watt
from ..physics.multiuser import designs_sinr_into, element_coefficients
from ..physics.sinr_coherence import sinr_coherence

__all__ = ["ldma_downlink", "group_counts", "LDMA_UNFOCUSED_SCHEMES", "SinrRule"]

# schemes whose served beams are plane waves (no focus to design a multi-user beam from)
LDMA_UNFOCUSED_SCHEMES = ("nr", "nr_near")
# designs evaluated per compiled call (their coefficients: ~32 kB each)
_DESIGNS = 256


def _changes(focus_r: list, focus_phi: list, lengths: list, n_tti: int, every: int = 0) -> np.ndarray:
    """The TTIs at which a design is due: 0, each TTI where a present UE's focus differs from the TTI
    before, each TTI where a UE has left (its track ended) and, with ``every`` > 0, each grouping decision."""
    due = np.zeros(n_tti, dtype=bool)
    due[0] = True
    if every > 0:
        due[::every] = True
    for fr, fp, n in zip(focus_r, focus_phi, lengths):
        if n > 1:
            due[1:n] |= (fr[1:n] != fr[:n - 1]) | (fp[1:n] != fp[:n - 1])
        if n < n_tti:
            due[n] = True
    return np.flatnonzero(due)


def ldma_downlink(cell, runs, n_tti: int) -> tuple[dict, dict]:
    """Every present UE's SINR every TTI under designs made at the BS's estimates (module docstring).

    Parameters
    ----------
    cell : CellConfig
        ``access = "ldma"``; its ``beamformer``, ``beamformer_options`` and ``precoder_latency``.
    runs : sequence of RunResult
        The UEs' runs (their true tracks, beam foci and LoS per TTI).
    n_tti : int
        The cell's TTIs (the longest UE's).

    Returns
    -------
    columns : dict
        One row per (UE, TTI) the UE is present: ``ue``, ``tti``, ``sinr_db``, ``design`` (the index
        of the serving design).
    info : dict
        ``n_designs``, ``design_time_s`` (the wall time of the designs) and ``sinr`` (per UE, its
        linear SINRs, an array over its TTIs).
    """
    base = cell.link
    dma = base.dma
    power, noise = float(dbm_to_watt(base.dl_power_dbm)), float(dbm_to_watt(base.noise_dbm))
    blocked = _pow(10.0, -base.blockage_loss_db / 20.0)
    lengths = [int(run.summary["n_tti"]) for run in runs]
    cols = [run.tti_columns for run in runs]
    focus_r = [np.asarray(c["focus_r_m"], dtype=float) for c in cols]
    focus_phi = [np.asarray(c["focus_phi_rad"], dtype=float) for c in cols]
    for u, (fr, fp) in enumerate(zip(focus_r, focus_phi)):
        bad = ~(np.isfinite(fr) & np.isfinite(fp) & (fr > 0.0))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise NfsimValueError(f"access 'ldma' needs focused beams: UE {u}'s beam at TTI {k} has no focus "
                                  f"(scheme {cell.configs[u].scheme!r}; got ({fr[k]!r}, {fp[k]!r}))")
    latency = 0 if base.tti <= 0 else math.ceil(cell.precoder_latency / base.tti - 1e-9)
    every = max(1, math.ceil(cell.regroup_interval / base.tti - 1e-9)) if cell.groups == "auto" else 0
    changes = _changes(focus_r, focus_phi, lengths, n_tti, every)
    # design j, made at TTI changes[j], serves [changes[j] + latency, changes[j+1] + latency); the first from TTI 0
    starts = np.minimum(changes + latency, n_tti)
    starts[0] = 0
    ends = np.append(starts[1:], n_tti)
    strips = np.ascontiguousarray(dma.strip_offsets, dtype=float)
    h2 = np.ascontiguousarray(dma.element_heights * dma.element_heights, dtype=float)
    inv_lam = 1.0 / dma.wavelength
    nm, ne = dma.n_microstrips, dma.n_elements
    r_all = [np.ascontiguousarray(c["r_m"], dtype=float) for c in cols]
    phi_all = [np.ascontiguousarray(c["phi_rad"], dtype=float) for c in cols]
    scale_all = [np.where(np.asarray(c["los"], dtype=bool), 1.0, blocked) for c in cols]
    sinr = [np.empty(n) for n in lengths]
    share = [np.empty(n) for n in lengths]
    design_of = [np.empty(n, dtype=np.int64) for n in lengths]
    design_time = 0.0
    n_designs = 0
    k_max = len(lengths)
    serving = [(made, a, b) for made, a, b in zip(changes, starts, ends) if a < b]  # the rest were superseded
    # one design per group of each serving event: (made, a, b, its UEs, their band share 1 / G)
    jobs = []
    groupings: dict = {}
    for made, a, b in serving:
        present = tuple(u for u, n in enumerate(lengths) if made < n)
        if every == 0:
            jobs.append((made, a, b, present, 1.0, None))
            continue
        groups = _groups_at(cell, dma, focus_r, focus_phi, lengths, power, noise, every, int(made), groupings)
        t0 = time.perf_counter()
        designed = []
        for members in groups:
            try:
                designed.append((members, _design(cell, dma, focus_r, focus_phi, members, made, power, noise)))
            except NfsimValueError:  # zero forcing on UEs whose estimates met since the grouping: each alone
                designed += [((u,), _design(cell, dma, focus_r, focus_phi, (u,), made, power, noise)) for u in members]
        design_time += time.perf_counter() - t0
        jobs += [(made, a, b, members, 1.0 / len(designed), bf) for members, bf in designed]
    for first in range(0, len(jobs), _DESIGNS):
        group = jobs[first:first + _DESIGNS]
        c_re, c_im = np.empty((len(group), nm, ne)), np.empty((len(group), nm, ne))
        v_re, v_im = np.zeros((len(group), nm, k_max)), np.zeros((len(group), nm, k_max))
        rows = []  # (user, a, stop, stream) of every design of the group, in design order
        offsets = np.zeros(len(group) + 1, dtype=np.int64)
        for g, (made, a, b, users, part, bf) in enumerate(group):
            users = list(users)
            if bf is None:
                t0 = time.perf_counter()
                try:
                    bf = _design(cell, dma, focus_r, focus_phi, users, made, power, noise)
                except NfsimValueError as exc:  # e.g. zero forcing on two UEs whose beams focus at one point
                    raise NfsimValueError(f"access 'ldma': the {cell.beamformer!r} design of TTI {int(made)} cannot "
                                          f"serve UEs {users} at their estimates: {exc}") from None
                design_time += time.perf_counter() - t0
            c_re[g], c_im[g] = element_coefficients(dma, bf)
            v_re[g, :, :len(users)] = bf.precoder.real
            v_im[g, :, :len(users)] = bf.precoder.imag
            count = 0
            for c, u in enumerate(users):
                stop = min(b, lengths[u])
                if a < stop:
                    rows.append((u, a, stop, c))
                    design_of[u][a:stop] = n_designs + g
                    share[u][a:stop] = part
                    count += stop - a
            offsets[g + 1] = offsets[g] + count
        n_designs += len(group)
        r_rows = np.concatenate([r_all[u][a:stop] for u, a, stop, _ in rows])
        phi_rows = np.concatenate([phi_all[u][a:stop] for u, a, stop, _ in rows])
        scale_rows = np.concatenate([scale_all[u][a:stop] for u, a, stop, _ in rows])
        streams = np.concatenate([np.full(stop - a, c, dtype=np.int64) for _, a, stop, c in rows])
        out = np.empty(r_rows.size)
        designs_sinr_into(r_rows, phi_rows, offsets, strips, h2, inv_lam, dma.wavelength, dma.centre_offset,
                          c_re, c_im, v_re, v_im, streams, scale_rows, noise, out)
        at = 0
        for u, a, stop, _ in rows:
            sinr[u][a:stop] = out[at:at + stop - a]
            at += stop - a
    columns = dict(
        ue=np.concatenate([np.full(n, u, dtype=np.int64) for u, n in enumerate(lengths)]),
        tti=np.concatenate([np.arange(n, dtype=np.int64) for n in lengths]),
        sinr_db=np.concatenate([10.0 * vlog10(np.maximum(s, 1e-300)) for s in sinr]),
        design=np.concatenate(design_of),
        share=np.concatenate(share),
    )
    return columns, dict(n_designs=n_designs, design_time_s=design_time, sinr=sinr, share=share)


def _design(cell, dma, focus_r, focus_phi, users, made, power: float, noise: float):
    """The cell's design for ``users`` from their foci at TTI ``made``."""
    return design_beamformer(cell.beamformer, dma, [float(focus_r[u][made]) for u in users],
                             [float(focus_phi[u][made]) for u in users], power=power, noise=noise,
                             options=cell.beamformer_options)


def group_counts(k: int) -> tuple[int, ...]:
    """The group counts the ``"auto"`` grouping tries for k users: 1, 2, 4, ... below k, and k (FDMA)."""
    counts, g = [], 1
    while g < k:
        counts.append(g)
        g *= 2
    return (*counts, k)


def _groups_at(cell, dma, focus_r, focus_phi, lengths, power, noise, every: int, made: int, memo: dict) -> tuple:
    """The groups serving the design made at TTI ``made``: those chosen at the latest grouping decision
    (every ``every`` TTIs, from the UEs present then, at their foci then: :func:`choose_access` over
    :func:`group_counts`), without the UEs that have left since."""
    epoch = made // every
    if epoch not in memo:
        t = epoch * every
        present = [u for u, n in enumerate(lengths) if t < n]
        choice = choose_access(dma, [float(focus_r[u][t]) for u in present], [float(focus_phi[u][t]) for u in present],
                               power, noise, beamformer=cell.beamformer, options=cell.beamformer_options,
                               counts=group_counts(len(present)))
        memo[epoch] = tuple(tuple(present[i] for i in g) for g in choice.groups)
    kept = (tuple(u for u in g if made < lengths[u]) for g in memo[epoch])
    return tuple(g for g in kept if g)


class SinrRule:
    """The ``"sinr"`` coherence rule of an LDMA cell (module docstring): caps each decision's interval by the
    UE's SINR coherence time under the design of every present UE's current beam.

    ``wrap(index, policy, ue, config)`` gives the policy the cell's tracker of UE ``index`` runs;
    ``seconds`` and ``evaluations`` count the rule's work (its designs and coherence models).
    """

    def __init__(self, cell) -> None:
        base = cell.link
        self.cell, self.dma, self.tti = cell, base.dma, base.tti
        self.power, self.noise = float(dbm_to_watt(base.dl_power_dbm)), float(dbm_to_watt(base.noise_dbm))
        self.ues: dict = {}
        self.fraction: dict = {}
        self.k_sigma: dict = {}
        self.seconds = 0.0
        self.evaluations = 0

    def wrap(self, index: int, policy, ue, config):
        self.ues[index] = ue
        self.fraction[index] = 1.0 - config.kappa  # the SINR may fall to kappa of its value
        # the predictive scheme's k sigma: its due rule's margin on the predicted position (0: none, Algorithm 2)
        self.k_sigma[index] = float(getattr(getattr(policy, "params", None), "k_sigma", 0.0))
        return _SinrTimed(policy, index, self) if policy.estimates else policy

    def cap(self, index: int, decision: Decision, now: int) -> Decision:
        """``decision`` with its interval cut to the UE's SINR coherence time, and that time in its report."""
        t0 = time.perf_counter()
        now = int(now)
        users, rs, phis = [], [], []
        at = np.array([now], dtype=np.int64)
        for w, ue in sorted(self.ues.items()):
            if now >= ue.n_tti or (w != index and not ue.seg_beam):
                continue
            beam = decision.beam if w == index else ue.seg_beam[ue.version]
            fr, fp = beam.focus_at(at, ue.r[now:now + 1], ue.phi[now:now + 1])
            r, phi = float(fr[0]), float(fp[0])
            if 0.0 < r < math.inf and math.isfinite(phi):
                users.append(w)
                rs.append(r)
                phis.append(phi)
        report = dict(decision.report)
        distance = t = math.nan
        if index in users:
            me = users.index(index)
            try:
                bf = design_beamformer(self.cell.beamformer, self.dma, rs, phis, power=self.power, noise=self.noise,
                                       options=self.cell.beamformer_options)
                model = sinr_coherence(self.dma, bf, me, rs[me] * _cos(phis[me]), rs[me] * _sin(phis[me]), self.noise,
                                       fraction=self.fraction[index])
            except NfsimValueError:  # e.g. zero forcing on two foci at one point: the scheme's own rule holds
                model = None
            if model is not None:
                self.evaluations += 1
                vx, vy = report.get("filter_vx_mps", math.nan), report.get("filter_vy_mps", math.nan)
                along = math.isfinite(vx) and math.isfinite(vy) and _hypot(vx, vy) > 0.0
                distance = model.distance(vx, vy) if along else model.min_distance
                margin = self.k_sigma[index] * report.get("sigma_m", 0.0)  # a predicted position's uncertainty
                speed = report.get("u_hat_mps", math.nan)
                t = max(distance - margin, 0.0) / speed if speed > 0.0 else math.inf
        interval = decision.interval_ttis
        if t < math.inf:  # NaN (no model) and inf leave the scheme's interval
            interval = min(interval, max(1, int(t / self.tti)))
        report["sinr_t_c_s"] = t
        report["sinr_distance_m"] = distance
        self.seconds += time.perf_counter() - t0
        return Decision(decision.state, min(interval, NEVER), decision.beam, report, decision.delay_ttis)


class _SinrTimed:
    """A tracker's policy under :class:`SinrRule`: the scheme's own plan and decisions, each decision capped."""

    def __init__(self, inner, index: int, rule: SinrRule) -> None:
        self.inner, self.index, self.rule = inner, index, rule

    def __getattr__(self, name):  # estimates, params, name, ...: the scheme's own
        return getattr(self.inner, name)

    def start(self, first, second) -> Decision:
        return self.rule.cap(self.index, self.inner.start(first, second), second.tti)

    def plan(self, state, now: int, trigger: str):
        return self.inner.plan(state, now, trigger)

    def update(self, state, estimate, now: int) -> Decision:
        return self.rule.cap(self.index, self.inner.update(state, estimate, now), now)
