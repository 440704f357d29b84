"""Results of one run: the per-TTI table, the per-slot table and the summary (pandas).

Per-TTI table (``RunResult.tti``), one row per TTI k (and UE)
    ue (the UE's index in its cell, 0 for a one-UE run); time_s, tti; r_m, phi_rad, x_m, y_m (true UE position); focus_r_m, focus_phi_rad (the DL beam
    focus serving that TTI); gain (exact relative gain G/G_opt of that beam at the true position,
    ``nfsim.relative_gain``); snr_db (DL SNR, below); pilot (the TTI carries UL pilots); los
    (LoS not blocked); segment (index of the decision whose beam serves it); refocus (a beam that
    moves between estimations is reconfigured in this TTI).

Per-slot table (``RunResult.slots``), one row per estimation slot
    ue; slot, tti (the burst's first TTI), time_s, trigger ("initial": one of the two exactly known
    positions, "scheduled": T_c elapsed, "outage": an UE request cut the wait short), applied_tti
    (first TTI served by the new beam), r_m/phi_rad (true position), r_hat_m/phi_hat_rad (the
    estimate), position_error_m (distance in the UE plane), centre_r_m / centre_phi_rad,
    plan_radius_m and grid_kind (the policy's plan: the search circle's centre and radius, and
    "nonuniform" / "uniform"; NaN / empty for the initial positions), radius_m (the radius as
    swept: the plan's, shrunk by 0.8 until the grid's S_r fits the pilots), due_tti (the TTI the
    slot came due; later than tti only when the burst waited for the shared front end),
    S_r (radial levels = analog reconfigurations), points (grid points searched), pilots_used
    (M S_r), air_time_s (S_r reconfigurations + pilots), t_c_s (T_c(t) of Alg. 2 from this slot's
    estimate; ``fixed`` computes it too but schedules T_fix, see interval_ttis), u_measured_mps (u_t of Alg. 2 step 12), u_hat_mps (the prediction
    u_hat_{t+1}), c_kappa_m, interval_ttis (TTIs to the next scheduled slot), depth_minus_m /
    depth_plus_m / width_rad (Delta^-_delta, Delta^+_delta at r_hat and Delta_delta at phi_hat: the
    decision region a grid point there would have; used to derive the fixed benchmark), los,
    scatterer_r_m / scatterer_phi_rad. t_c_s, u_measured_mps, u_hat_mps and c_kappa_m are what the
    scheme reports (``Decision.report``; NaN for a scheme that reports none); a scheme's other
    reported values become further columns.

Summary (``RunResult.summary``, a dict)
    scheme, trajectory, seed, r0_m, kappa, delta, duration_s (n_tti * tti), n_tti; mean_gain,
    p05_gain, min_gain, frac_below_kappa (share of TTIs with gain < kappa); n_estimations (pilot
    slots: scheduled + outage; the two initial positions are not counted), n_outage_slots,
    n_outage_requests (requests the UE sent, served or not); mean_interval_s (mean time between
    consecutive slots from the last initial one); pilot_symbols (sum of pilots_used);
    pilot_overhead; mean_radial_levels, mean_points, mean_position_error_m (over estimation
    slots); mean_snr_db; spectral_efficiency; n_events (SimPy events); wall_time_s.

Definitions
-----------
pilot_overhead
    The share of the link's air time spent on UL pilot bursts: sum over slots of
    (S_r reconfiguration_time + pilots_used pilot_symbol_time) divided by the run's duration
    n_tti * tti, plus one reconfiguration_time for each refocus of a beam that moves between
    estimations (none for the chapter's schemes). The rest carries DL data (the TDD split between
    UL data and DL is not modelled). For a DL beam sweep (5G NR's SSB and CSI-RS, a
    :class:`nfsim.algorithms.tracking.BeamSweep`) it is the sweep's air time (its beams'
    symbols and reconfigurations) and a beam-failure recovery's whole duration (no DL data
    meanwhile); its slots count no UL pilots (pilots_used 0; S_r and points are the beams measured).
DL SNR
    SNR_DL,k = P_b PL(r0_k) (G_opt / P_b) g_k / sigma^2, i.e.
    ``snr_db(dma, r0_k, tx_power_dbm=dl_power_dbm, noise_dbm) + 10 log10(G_opt(1 W)) + 10 log10(g_k)``,
    with PL = (lambda / (4 pi r0))^2 at the true distance r0_k from the array centre, G_opt / P_b =
    N/4 for a lossless DMA (the hybrid beamformer's array gain, Sec. 3.1) and g_k the relative gain
    times the blockage loss while the LoS is blocked.
spectral_efficiency
    (1 - pilot_overhead) * mean_k log2(1 + SNR_DL,k) [bit/s/Hz]: the Shannon rate of the DL TTIs,
    discounted by the air time the pilots take.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd

from ..algorithms.tracking import benchmark_parameters
from ..physics import angular_limits, angular_width, depth_limits, optimal_gain, snr_db
from ..physics.fmath import pow as _pow, vcos, vhypot, vlog10, vlog2, vpow, vsin

__all__ = ["RunResult", "build_result", "fixed_parameters", "slot_sums", "summaries", "SUMMARY_FIELDS",
           "SLOT_COLUMNS", "TTI_COLUMNS"]

SUMMARY_FIELDS = (
    "scheme", "trajectory", "seed", "r0_m", "kappa", "delta", "duration_s", "n_tti", "mean_gain", "p05_gain",
    "min_gain", "frac_below_kappa", "n_estimations", "n_outage_slots", "n_outage_requests", "mean_interval_s",
    "pilot_symbols", "pilot_overhead", "mean_radial_levels", "mean_points", "mean_position_error_m", "mean_snr_db",
    "spectral_efficiency", "n_events", "wall_time_s",
)

SLOT_COLUMNS = (
    "slot", "tti", "time_s", "trigger", "applied_tti", "r_m", "phi_rad", "r_hat_m", "phi_hat_rad",
    "position_error_m", "radius_m", "S_r", "points", "pilots_used", "air_time_s", "t_c_s", "u_measured_mps",
    "u_hat_mps", "c_kappa_m", "interval_ttis", "depth_minus_m", "depth_plus_m", "width_rad", "los",
    "scatterer_r_m", "scatterer_phi_rad", "ue", "centre_r_m", "centre_phi_rad", "plan_radius_m", "grid_kind",
    "due_tti",
)
TTI_COLUMNS = ("time_s", "tti", "r_m", "phi_rad", "x_m", "y_m", "focus_r_m", "focus_phi_rad", "gain", "snr_db",
               "pilot", "los", "segment", "ue", "refocus")



@dataclass(frozen=True, eq=False)
class RunResult:
    """One simulated run: ``tti`` and ``slots`` DataFrames, ``summary`` dict (module docstring).

    The tables are kept as numpy columns (``tti_columns``, ``slot_columns``, ``request_columns``)
    and become DataFrames on first access: a study that needs only the summary, the slot sums and
    the gains never pays for pandas (~10 ms a run).
    """

    config: object
    seed: object
    trajectory: object
    tti_columns: dict
    slot_columns: dict
    request_columns: dict
    summary: dict
    grids: tuple
    n_events: int
    wall_time_s: float
    derived: dict | None = None

    @cached_property
    def tti(self) -> pd.DataFrame:
        """The per-TTI table (module docstring)."""
        return pd.DataFrame(self.tti_columns, columns=list(self.tti_columns))

    @cached_property
    def slots(self) -> pd.DataFrame:
        """The per-slot table (module docstring)."""
        frame = pd.DataFrame(self.slot_columns, columns=list(self.slot_columns))
        if frame.empty:
            return pd.DataFrame({c: pd.Series(dtype=float) for c in self.slot_columns})
        return frame

    @cached_property
    def requests(self) -> pd.DataFrame:
        """The UE's estimation requests: detect_tti, arrive_tti, reason, served."""
        return pd.DataFrame(self.request_columns, columns=["detect_tti", "arrive_tti", "reason", "served", "ue"])

    def __repr__(self) -> str:
        s = self.summary
        return (f"RunResult(scheme={s['scheme']!r}, seed={s['seed']!r}, n_tti={s['n_tti']}, "
                f"n_estimations={s['n_estimations']}, mean_gain={s['mean_gain']:.4f})")


def _slot_columns(config, ue, slot_log) -> dict[str, np.ndarray]:
    """The per-slot table of one UE as numpy columns, in the order of ``SLOT_COLUMNS`` (then any extra reports)."""
    arrays, extra = slot_log.columns()
    n = len(slot_log)
    k = arrays["tti"]
    arrays["time_s"] = k * config.tti
    r_t, phi_t = ue.r[k], ue.phi[k]
    arrays["r_m"], arrays["phi_rad"] = r_t, phi_t
    r_hat, phi_hat = arrays["r_hat_m"], arrays["phi_hat_rad"]
    arrays["position_error_m"] = vhypot(r_hat * vcos(phi_hat) - r_t * vcos(phi_t),
                                        r_hat * vsin(phi_hat) - r_t * vsin(phi_t))
    if n:
        minus, plus = depth_limits(config.dma, r_hat, config.delta)
        phi_c = np.clip(phi_hat, 0.0, np.pi)
        if config.angular == "closed":
            width = angular_width(config.dma, phi_c, config.delta)
        else:
            width = np.minimum(*angular_limits(config.dma, phi_c, config.delta))
        minus, plus, width = (np.asarray(a, dtype=float).reshape(n) for a in (minus, plus, width))
    else:
        minus = plus = width = np.empty(0)
    arrays["depth_minus_m"], arrays["depth_plus_m"], arrays["width_rad"] = minus, plus, width
    arrays["ue"] = np.full(n, ue.index, dtype=np.int64)
    out = {c: arrays[c] for c in SLOT_COLUMNS}
    out.update(extra)
    return out


def slot_sums(slots) -> dict:
    """The estimation slots' sums a benchmark is derived from, additive over runs (NOTES.md "Benchmark").

    ``slots``: a run's slot columns (or table). slots_n (estimation slots), slots_sum_t_c_s (sum of
    T_c), slots_n_depth / slots_sum_depth_m (count and sum of the finite (Delta^- + Delta^+)/2 at
    delta), slots_sum_width_rad (sum of Delta_delta(phi_hat)). Study tasks store them per run.
    """
    trigger = np.asarray(slots["trigger"])
    est = trigger != "initial"
    half = 0.5 * (np.asarray(slots["depth_minus_m"])[est] + np.asarray(slots["depth_plus_m"])[est])
    finite = np.isfinite(half)
    return {"slots_n": int(est.sum()), "slots_sum_t_c_s": float(np.asarray(slots["t_c_s"])[est].sum()),
            "slots_n_depth": int(finite.sum()), "slots_sum_depth_m": float(half[finite].sum()),
            "slots_sum_width_rad": float(np.asarray(slots["width_rad"])[est].sum())}


def build_result(config, seed, trajectory, ue, tracker, front_end, grids, *, n_events: int, start_wall: float,
                 derived: dict | None = None) -> RunResult:
    """Assemble one UE's columns and summary after ``env.run`` (module docstring)."""
    arrays = ue.finalise()
    n = ue.n_tti
    k = np.arange(n)
    tti_s = config.tti
    dma = config.dma
    gain = arrays["gain"]
    los = arrays["los"]
    if "channel_power" in arrays:  # a scene: the multipath channel's own power, no blockage loss
        effective = gain * arrays["channel_power"]
    else:
        effective = np.where(los, gain, gain * _pow(10.0, -config.blockage_loss_db / 10.0))
    r0_true = dma.r0_from_r(ue.r)
    base_db = snr_db(dma, r0_true, tx_power_dbm=config.dl_power_dbm, noise_dbm=config.noise_dbm)
    snr = base_db + 10 * float(vlog10(optimal_gain(dma))) + 10 * vlog10(np.maximum(effective, 1e-30))
    tti = dict(
        time_s=k * tti_s, tti=k, r_m=ue.r, phi_rad=ue.phi, x_m=ue.r * vcos(ue.phi),
        y_m=ue.r * vsin(ue.phi), focus_r_m=arrays["focus_r"], focus_phi_rad=arrays["focus_phi"], gain=gain,
        snr_db=snr, pilot=front_end.busy_ttis(n), los=los, segment=arrays["segment"],
        ue=np.full(n, ue.index, dtype=np.int64), refocus=arrays["refocus"],
    )
    slots = _slot_columns(config, ue, tracker.slot_log)
    requests = dict(detect_tti=[q.detect_tti for q in ue.requests], arrive_tti=[q.arrive_tti for q in ue.requests],
                    reason=[q.reason for q in ue.requests], served=[q.served for q in ue.requests],
                    ue=np.full(len(ue.requests), ue.index, dtype=np.int64))

    trigger = slots["trigger"]
    est = trigger != "initial"
    n_est = int(est.sum())
    duration_s = n * tti_s
    overhead = float(slots["air_time_s"][est].sum()) / duration_s if n_est else 0.0
    n_refocus = int(arrays["refocus"].sum())
    if n_refocus:  # a beam moved between estimations: each refocus is one analog reconfiguration
        overhead += n_refocus * config.reconfiguration_time / duration_s
    initial = np.flatnonzero(~est)
    # time between consecutive slots from the last exactly known position on
    intervals = np.diff(slots["tti"][initial[-1]:]) * tti_s if n_est and initial.size else np.array([])
    rate = vlog2(1.0 + vpow(10.0, snr / 10.0))

    def mean_est(name):
        return float(slots[name][est].mean()) if n_est else float("nan")

    summary = dict(
        scheme=config.scheme, trajectory=getattr(trajectory, "name", "sampled"), seed=seed, r0_m=config.r0,
        kappa=config.kappa, delta=config.delta, duration_s=duration_s, n_tti=n,
        mean_gain=float(gain.mean()), p05_gain=float(np.percentile(gain, 5)), min_gain=float(gain.min()),
        frac_below_kappa=float(np.mean(gain < config.kappa)),
        n_estimations=n_est, n_outage_slots=int((trigger == "outage").sum()),
        n_outage_requests=len(ue.requests),
        mean_interval_s=float(intervals.mean()) if intervals.size else float("nan"),
        pilot_symbols=int(slots["pilots_used"][est].sum()), pilot_overhead=overhead,
        mean_radial_levels=mean_est("S_r"), mean_points=mean_est("points"),
        mean_position_error_m=mean_est("position_error_m"),
        mean_snr_db=float(snr.mean()), spectral_efficiency=float((1.0 - overhead) * rate.mean()),
        n_events=int(n_events), wall_time_s=time.perf_counter() - start_wall,
    )
    scene = getattr(ue, "scene", None)
    if scene is not None:  # a ray-traced scene: what its multipath did (nfsim.sim.scene_link)
        wall = summary.pop("wall_time_s")
        summary.update(scene.summary(slots, gain, config.kappa, tti_s))
        summary["wall_time_s"] = wall
    return RunResult(config, seed, trajectory, tti, slots, requests, summary, tuple(grids or ()), int(n_events),
                     summary["wall_time_s"], derived)


def fixed_parameters(slots) -> dict[str, float]:
    """T_fix, Dr_fix, Dphi_fix from the estimation slots of adaptive runs (NOTES.md "Benchmark").

    T_fix = E[T_c,kappa], Dr_fix = E[(Delta^-_delta(r_hat) + Delta^+_delta(r_hat)) / 2] and
    Dphi_fix = E[Delta_delta(phi_hat)], the means over every non-initial slot of ``slots`` (one run's
    table or columns, or several concatenated: then it is the average over all their slots, which
    NOTES.md warns is dominated by the short ranges where slots are dense). The formula is the
    fixed scheme's :func:`nfsim.algorithms.tracking.benchmark_parameters`.
    """
    return benchmark_parameters(slot_sums(slots))


def summaries(runs) -> pd.DataFrame:
    """The summaries of several runs as a DataFrame (one row per run)."""
    return pd.DataFrame([run.summary for run in runs], columns=list(SUMMARY_FIELDS))
