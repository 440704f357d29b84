"""Results of one run: the per-TTI table, the per-slot table and the summary (pandas).

Per-TTI table (``RunResult.tti``), one row per TTI k
    time_s, tti; r_m, phi_rad, x_m, y_m (true UE position); focus_r_m, focus_phi_rad (the DL beam
    focus serving that TTI); gain (exact relative gain G/G_opt of that beam at the true position,
    ``nfsim.relative_gain``); snr_db (DL SNR, below); pilot (the TTI carries UL pilots); los
    (LoS not blocked); segment (index of the beam serving it).

Per-slot table (``RunResult.slots``), one row per estimation slot
    slot, tti (the burst's first TTI), time_s, trigger ("initial": one of the two exactly known
    positions, "scheduled": T_c elapsed, "outage": an UE request cut the wait short), applied_tti
    (first TTI served by the new beam), r_m/phi_rad (true position), r_hat_m/phi_hat_rad (the
    estimate), position_error_m (distance in the UE plane), radius_m (search circle c_hat),
    S_r (radial levels = analog reconfigurations), points (grid points searched), pilots_used
    (M S_r), air_time_s (S_r reconfigurations + pilots), t_c_s (T_c(t) of Alg. 2 from this slot's
    estimate; ``fixed`` computes it too but schedules T_fix, see interval_ttis), u_measured_mps (u_t of Alg. 2 step 12), u_hat_mps (the prediction
    u_hat_{t+1}), c_kappa_m, interval_ttis (TTIs to the next scheduled slot), depth_minus_m /
    depth_plus_m / width_rad (Delta^-_delta, Delta^+_delta at r_hat and Delta_delta at phi_hat: the
    decision region a grid point there would have; used to derive the fixed benchmark), los,
    scatterer_r_m / scatterer_phi_rad.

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
    n_tti * tti. The rest carries DL data (the TDD split between UL data and DL is not modelled).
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

import numpy as np
import pandas as pd

from ..physics import angular_limits, angular_width, depth_limits, optimal_gain, snr_db

__all__ = ["RunResult", "build_result", "fixed_parameters", "summaries", "SUMMARY_FIELDS"]

SUMMARY_FIELDS = (
    "scheme", "trajectory", "seed", "r0_m", "kappa", "delta", "duration_s", "n_tti", "mean_gain", "p05_gain",
    "min_gain", "frac_below_kappa", "n_estimations", "n_outage_slots", "n_outage_requests", "mean_interval_s",
    "pilot_symbols", "pilot_overhead", "mean_radial_levels", "mean_points", "mean_position_error_m", "mean_snr_db",
    "spectral_efficiency", "n_events", "wall_time_s",
)

_SLOT_COLUMNS = (
    "slot", "tti", "time_s", "trigger", "applied_tti", "r_m", "phi_rad", "r_hat_m", "phi_hat_rad",
    "position_error_m", "radius_m", "S_r", "points", "pilots_used", "air_time_s", "t_c_s", "u_measured_mps",
    "u_hat_mps", "c_kappa_m", "interval_ttis", "depth_minus_m", "depth_plus_m", "width_rad", "los",
    "scatterer_r_m", "scatterer_phi_rad",
)


@dataclass(frozen=True, eq=False)
class RunResult:
    """One simulated run: ``tti`` and ``slots`` DataFrames, ``summary`` dict (module docstring)."""

    config: object
    seed: object
    trajectory: object
    tti: pd.DataFrame
    slots: pd.DataFrame
    requests: pd.DataFrame
    summary: dict
    grids: tuple
    n_events: int
    wall_time_s: float

    def __repr__(self) -> str:
        s = self.summary
        return (f"RunResult(scheme={s['scheme']!r}, seed={s['seed']!r}, n_tti={s['n_tti']}, "
                f"n_estimations={s['n_estimations']}, mean_gain={s['mean_gain']:.4f})")


def _slots_frame(config, link, slot_log) -> pd.DataFrame:
    rows = []
    tti_s = config.tti
    for i, entry in enumerate(slot_log):
        k = entry["tti"]
        r_t, phi_t = float(link.r[k]), float(link.phi[k])
        out, dec, plan = entry["out"], entry["decision"], entry["plan"]
        row = dict(slot=i, tti=k, time_s=k * tti_s, trigger=entry["trigger"], applied_tti=entry["applied"],
                   r_m=r_t, phi_rad=phi_t, los=entry["los"])
        if out is None:  # an exactly known initial position
            row.update(r_hat_m=r_t, phi_hat_rad=phi_t, radius_m=0.0, S_r=0, points=0, pilots_used=0,
                       air_time_s=0.0, scatterer_r_m=np.nan, scatterer_phi_rad=np.nan)
        else:
            row.update(r_hat_m=out.r_hat, phi_hat_rad=out.phi_hat, radius_m=out.radius, S_r=out.n_levels,
                       points=out.n_points, pilots_used=out.pilots_used, air_time_s=out.air_time,
                       scatterer_r_m=out.scatterer[0], scatterer_phi_rad=out.scatterer[1])
        if dec is None:
            row.update(t_c_s=np.nan, u_measured_mps=np.nan, u_hat_mps=np.nan, c_kappa_m=np.nan, interval_ttis=0)
        else:
            st = dec.state
            row.update(t_c_s=st.t_c, u_measured_mps=dec.u_measured, u_hat_mps=st.u_pred,
                       c_kappa_m=st.c_kappa, interval_ttis=dec.interval_ttis)
        rows.append(row)
    frame = pd.DataFrame(rows, columns=[c for c in _SLOT_COLUMNS if c not in ("position_error_m", "depth_minus_m",
                                                                            "depth_plus_m", "width_rad")])
    if frame.empty:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in _SLOT_COLUMNS})
    dx = frame.r_hat_m * np.cos(frame.phi_hat_rad) - frame.r_m * np.cos(frame.phi_rad)
    dy = frame.r_hat_m * np.sin(frame.phi_hat_rad) - frame.r_m * np.sin(frame.phi_rad)
    frame["position_error_m"] = np.hypot(dx, dy)
    minus, plus = depth_limits(config.dma, frame.r_hat_m.to_numpy(), config.delta)
    phi_hat = np.clip(frame.phi_hat_rad.to_numpy(), 0.0, np.pi)
    if config.angular == "closed":
        width = angular_width(config.dma, phi_hat, config.delta)
    else:
        width = np.minimum(*angular_limits(config.dma, phi_hat, config.delta))
    frame["depth_minus_m"], frame["depth_plus_m"], frame["width_rad"] = minus, plus, width
    return frame[list(_SLOT_COLUMNS)]


def build_result(config, seed, trajectory, link, frame, slot_log, grids, policy, *, n_events: int,
                 start_wall: float) -> RunResult:
    """Assemble the tables and the summary after ``env.run`` (module docstring)."""
    arrays = link.finalise()
    n = link.n_tti
    k = np.arange(n)
    tti_s = config.tti
    dma = config.dma
    gain = arrays["gain"]
    los = arrays["los"]
    effective = np.where(los, gain, gain * 10.0 ** (-config.blockage_loss_db / 10.0))
    r0_true = dma.r0_from_r(link.r)
    base_db = snr_db(dma, r0_true, tx_power_dbm=config.dl_power_dbm, noise_dbm=config.noise_dbm)
    snr = base_db + 10 * np.log10(optimal_gain(dma)) + 10 * np.log10(np.maximum(effective, 1e-30))
    tti = pd.DataFrame(dict(
        time_s=k * tti_s, tti=k, r_m=link.r, phi_rad=link.phi, x_m=link.r * np.cos(link.phi),
        y_m=link.r * np.sin(link.phi), focus_r_m=arrays["focus_r"], focus_phi_rad=arrays["focus_phi"], gain=gain,
        snr_db=snr, pilot=frame.pilot_mask(), los=los, segment=arrays["segment"],
    ))

    slots = _slots_frame(config, link, slot_log)
    requests = pd.DataFrame([dict(detect_tti=q.detect_tti, arrive_tti=q.arrive_tti, reason=q.reason,
                                  served=q.served) for q in link.requests],
                            columns=["detect_tti", "arrive_tti", "reason", "served"])

    est = slots[slots.trigger != "initial"] if not slots.empty else slots
    duration_s = n * tti_s
    overhead = float(est.air_time_s.sum()) / duration_s if len(est) else 0.0
    from_last_initial = slots[slots.slot >= slots[slots.trigger == "initial"].slot.max()] if len(est) else est
    intervals = np.diff(from_last_initial.tti.to_numpy()) * tti_s if len(from_last_initial) > 1 else np.array([])
    rate = np.log2(1.0 + 10.0 ** (snr / 10.0))

    def mean_or_nan(series):
        return float(series.mean()) if len(series) else float("nan")

    summary = dict(
        scheme=config.scheme, trajectory=getattr(trajectory, "name", "sampled"), seed=seed, r0_m=config.r0,
        kappa=config.kappa, delta=config.delta, duration_s=duration_s, n_tti=n,
        mean_gain=float(gain.mean()), p05_gain=float(np.percentile(gain, 5)), min_gain=float(gain.min()),
        frac_below_kappa=float(np.mean(gain < config.kappa)),
        n_estimations=int(len(est)), n_outage_slots=int((slots.trigger == "outage").sum()) if len(slots) else 0,
        n_outage_requests=int(len(requests)),
        mean_interval_s=float(intervals.mean()) if intervals.size else float("nan"),
        pilot_symbols=int(est.pilots_used.sum()) if len(est) else 0, pilot_overhead=overhead,
        mean_radial_levels=mean_or_nan(est.S_r) if len(est) else float("nan"),
        mean_points=mean_or_nan(est.points) if len(est) else float("nan"),
        mean_position_error_m=mean_or_nan(est.position_error_m) if len(est) else float("nan"),
        mean_snr_db=float(snr.mean()), spectral_efficiency=float((1.0 - overhead) * rate.mean()),
        n_events=int(n_events), wall_time_s=time.perf_counter() - start_wall,
    )
    return RunResult(config, seed, trajectory, tti, slots, requests, summary, tuple(grids), int(n_events),
                     summary["wall_time_s"])


def fixed_parameters(slots: pd.DataFrame) -> dict[str, float]:
    """T_fix, Dr_fix, Dphi_fix from the estimation slots of adaptive runs (NOTES.md "Benchmark").

    T_fix = E[T_c,kappa], Dr_fix = E[(Delta^-_delta(r_hat) + Delta^+_delta(r_hat)) / 2] and
    Dphi_fix = E[Delta_delta(phi_hat)], the means over every non-initial slot of ``slots`` (one run's
    table, or several concatenated: then it is the average over all their slots, which NOTES.md
    warns is dominated by the short ranges where slots are dense).
    """
    est = slots[slots.trigger != "initial"]
    if est.empty:
        from .._validate import NfsimValueError

        raise NfsimValueError("'slots' must hold at least one estimation slot (got only initial ones)")
    half = 0.5 * (est.depth_minus_m + est.depth_plus_m)
    half = half[np.isfinite(half)]
    return dict(t_fix=float(est.t_c_s.mean()), dr_fix=float(half.mean()), dphi_fix=float(est.width_rad.mean()))


def summaries(runs) -> pd.DataFrame:
    """The summaries of several runs as a DataFrame (one row per run)."""
    return pd.DataFrame([run.summary for run in runs], columns=list(SUMMARY_FIELDS))
