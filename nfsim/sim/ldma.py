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
  design (:func:`nfsim.physics.row_sinr_into`): its own stream's power over the other streams'
  plus the noise, the blockage loss on its channel while its LoS is blocked. The total RF power and
  the noise are the single link's (``dl_power_dbm``, ``noise_dbm`` over the whole band), so a cell
  of one UE has the single link's SNR (to rounding).
- **The air time is FDMA's.** The UL bursts share the one front end as in FDMA (the trackers
  run as they do there, on their beams' gains), so the cell's overhead is the same and UE u's
  spectral efficiency is (1 - overhead) mean_t log2(1 + SINR_u,t) over its TTIs, on the whole band.

The trackers run unchanged; what LDMA changes is what their beams deliver. The beams must have a
focus: schemes whose beams are plane waves (5G NR's codebooks) are refused for LDMA cells.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._validate import NfsimValueError
from ..algorithms.beamformers import design_beamformer
from ..physics.fmath import vlog10
from ..physics.link import dbm_to_watt
from ..physics.multiuser import UserChannels, row_sinr_into

__all__ = ["ldma_downlink", "LDMA_UNFOCUSED_SCHEMES"]

# schemes whose served beams are plane waves (no focus to design a multi-user beam from)
LDMA_UNFOCUSED_SCHEMES = ("nr", "nr_near")
# (TTI, user) rows evaluated per call: ~32 kB of phasors a row
_ROWS = 256


def _changes(focus_r: list, focus_phi: list, lengths: list, n_tti: int) -> np.ndarray:
    """The TTIs at which a design is due: 0, each TTI where a present UE's focus differs from the TTI
    before, and each TTI where a UE has left (its track ended)."""
    due = np.zeros(n_tti, dtype=bool)
    due[0] = True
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
    blocked = math.pow(10.0, -base.blockage_loss_db / 20.0)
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
    changes = _changes(focus_r, focus_phi, lengths, n_tti)
    # design j, made at TTI changes[j], serves [changes[j] + latency, changes[j+1] + latency); the first from TTI 0
    starts = np.minimum(changes + latency, n_tti)
    starts[0] = 0
    ends = np.append(starts[1:], n_tti)
    sinr = [np.empty(n) for n in lengths]
    design_of = [np.empty(n, dtype=np.int64) for n in lengths]
    design_time = 0.0
    n_designs = 0
    for made, a, b in zip(changes, starts, ends):
        if a >= b:  # superseded before it could serve (a change within the latency)
            continue
        users = [u for u, n in enumerate(lengths) if made < n]
        t0 = time.perf_counter()
        bf = design_beamformer(cell.beamformer, dma, [float(focus_r[u][made]) for u in users],
                               [float(focus_phi[u][made]) for u in users], power=power, noise=noise,
                               options=cell.beamformer_options)
        design_time += time.perf_counter() - t0
        n_designs += 1
        x_re = np.ascontiguousarray(bf.element_phasors.real)
        x_im = np.ascontiguousarray(bf.element_phasors.imag)
        v_re = np.ascontiguousarray(bf.precoder.real)
        v_im = np.ascontiguousarray(bf.precoder.imag)
        # the rows: every (TTI, user) of [a, b) with the user still present, user by user
        parts = []
        for c, u in enumerate(users):
            stop = min(b, lengths[u])
            if a < stop:
                col = cols[u]
                los = np.asarray(col["los"][a:stop], dtype=bool)
                parts.append((u, a, stop, np.full(stop - a, c, dtype=np.int64), np.asarray(col["r_m"][a:stop], float),
                              np.asarray(col["phi_rad"][a:stop], float), np.where(los, 1.0, blocked)))
        if not parts:
            continue
        cc = np.concatenate([p[3] for p in parts])
        r_true = np.concatenate([p[4] for p in parts])
        phi_true = np.concatenate([p[5] for p in parts])
        scale = np.concatenate([p[6] for p in parts])
        out = np.empty(cc.size)
        for s in range(0, cc.size, _ROWS):
            e = min(cc.size, s + _ROWS)
            h_re, h_im = UserChannels(dma, r_true[s:e], phi_true[s:e], lorentzian=bf.lorentzian).effective_parts(
                x_re, x_im)
            row_sinr_into(h_re, h_im, scale[s:e], v_re, v_im, cc[s:e], noise, out[s:e])
        at = 0
        for u, start, stop, *_ in parts:
            sinr[u][start:stop] = out[at:at + stop - start]
            design_of[u][start:stop] = n_designs - 1
            at += stop - start
    columns = dict(
        ue=np.concatenate([np.full(n, u, dtype=np.int64) for u, n in enumerate(lengths)]),
        tti=np.concatenate([np.arange(n, dtype=np.int64) for n in lengths]),
        sinr_db=np.concatenate([10.0 * vlog10(np.maximum(s, 1e-300)) for s in sinr]),
        design=np.concatenate(design_of),
    )
    return columns, dict(n_designs=n_designs, design_time_s=design_time, sinr=sinr)
