"""From part files to the study's tables: summary.csv, aggregate.csv and the derived benchmark."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .scenario import Scenario
from .storage import StudyError
from .tasks import GAIN_BINS

__all__ = ["summary_table", "aggregate", "aggregate_cells", "aggregate_multi_bs", "capacity", "derive", "derive_fixed", "hist_quantile"]

# a scheduler's capacity: the largest K at which this share of the UEs keep kappa
CAPACITY_SHARE = 0.95

_INTERNAL = ("point", "gain_hist", "wall_time_s", "slots_n", "slots_sum_t_c_s", "slots_n_depth", "slots_sum_depth_m",
             "slots_sum_width_rad")


def _sorted(frame: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    order = {s: i for i, s in enumerate(scenario.schemes)}
    key = frame.scheme.map(order)
    return frame.assign(_k=key).sort_values(["point", "_k", "trajectory_index"], kind="stable").drop(columns="_k")


def summary_table(frame: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """One row per trajectory and scheme: the run summary plus every swept parameter."""
    out = _sorted(frame, scenario)
    return out.drop(columns=[c for c in _INTERNAL if c in out.columns]).reset_index(drop=True)


def hist_quantile(counts: np.ndarray, q: float) -> float:
    """Quantile of per-TTI gains pooled in a [0, 1] histogram (linear inside the bin)."""
    total = counts.sum()
    if total == 0:
        return float("nan")
    cdf = np.cumsum(counts) / total
    j = int(np.searchsorted(cdf, q))
    j = min(j, len(counts) - 1)
    lo = cdf[j - 1] if j else 0.0
    frac = (q - lo) / (cdf[j] - lo) if cdf[j] > lo else 0.0
    return float((j + frac) / len(counts))


def aggregate(frame: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """One row per scheme and parameter point: means, percentile bands of the per-TTI gain, counts."""
    if scenario.cell is not None:
        return aggregate_cells(frame, scenario)
    if scenario.multi_bs is not None:
        return aggregate_multi_bs(frame, scenario)
    rows = []
    frame = _sorted(frame, scenario)
    for (point, scheme), grp in frame.groupby(["point", "scheme"], sort=False):
        hist = np.sum(np.stack(grp.gain_hist.to_numpy()), axis=0) if len(grp) else np.zeros(GAIN_BINS)
        n_slots = grp.slots_n.sum()
        row = {"scheme": scheme, **{k: grp[k].iloc[0] for k in scenario.swept}, "n_trajectories": len(grp),
               "n_tti": int(grp.n_tti.sum()), "n_estimations": int(grp.n_estimations.sum())}
        row["mean_gain"] = float(np.average(grp.mean_gain, weights=grp.n_tti))  # per-TTI mean over all TTIs
        for q, name in ((0.025, "gain_p025"), (0.05, "gain_p05"), (0.5, "gain_p50"), (0.95, "gain_p95"),
                        (0.975, "gain_p975")):
            row[name] = hist_quantile(hist, q)
        row["traj_mean_gain_p05"] = float(grp.mean_gain.quantile(0.05))
        row["traj_mean_gain_p95"] = float(grp.mean_gain.quantile(0.95))
        row["mean_p05_gain"] = float(grp.p05_gain.mean())
        row["min_gain"] = float(grp.min_gain.min())
        row["frac_below_kappa"] = float(np.average(grp.frac_below_kappa, weights=grp.n_tti))
        row["mean_t_c_s"] = float(grp.slots_sum_t_c_s.sum() / n_slots) if n_slots else float("nan")
        row["mean_interval_s"] = float(grp.mean_interval_s.mean())
        row["estimations_per_s"] = float(grp.n_estimations.sum() / grp.duration_s.sum())
        for col in ("pilot_overhead", "spectral_efficiency", "mean_radial_levels", "mean_points",
                    "mean_position_error_m", "n_outage_requests"):
            row[f"mean_{col}" if not col.startswith("mean_") else col] = float(grp[col].mean())
        # the share of tracks that spend more than 5 % of their TTIs below kappa (the trajectory-aware scheme's robustness target)
        row["share_tracks_below_kappa_5pct"] = float(np.mean(grp.frac_below_kappa > 0.05))
        if "los_fraction" in grp:  # a ray-traced scene's columns (nfsim.sim.scene_link)
            row.update(_scene_columns(grp))
        rows.append(row)
    return pd.DataFrame(rows)


def _weighted(values: pd.Series, weights: pd.Series) -> float:
    """The weighted mean over the rows with a value (NaN: the run had none to give) and a positive weight."""
    ok = values.notna() & (weights > 0)
    return float(np.average(values[ok], weights=weights[ok])) if ok.any() else float("nan")


def _scene_columns(grp: pd.DataFrame) -> dict:
    """A scene study's columns over its runs: the LoS share of all TTIs, the gain while blocked (over blocked
    TTIs), the share of estimations locked on a reflection, the share of blockages reacquired and the mean
    time that took (over the blockages reacquired), and the mean SNR."""
    blocked_ttis = (1.0 - grp.los_fraction) * grp.n_tti
    reacquired = grp.reacquired_share.fillna(0.0) * grp.n_blockages
    return {"los_fraction": float(np.average(grp.los_fraction, weights=grp.n_tti)),
            "mean_gain_blocked": _weighted(grp.mean_gain_blocked, blocked_ttis),
            "reflection_lock_share": _weighted(grp.reflection_lock_share, grp.n_estimations),
            "n_blockages": int(grp.n_blockages.sum()),
            "reacquired_share": _weighted(grp.reacquired_share, grp.n_blockages),
            "mean_reacquire_s": _weighted(grp.mean_reacquire_s, reacquired),
            "mean_snr_db": float(grp.mean_snr_db.mean())}


def derive(frame: pd.DataFrame, scheme: str, how: str) -> dict[int, dict]:
    """The parameters of benchmark ``scheme`` derived from its source scheme's rows of ``frame``.

    ``how="per_point"``: at each parameter point from the source runs of that point only;
    ``"pooled"``: one set over every source slot of the study (NOTES.md: for the fixed benchmark,
    dominated by the short ranges, where slots are dense). The formula is the scheme's own
    (``Derivation.parameters``, e.g. :func:`nfsim.algorithms.tracking.benchmark_parameters`), fed
    with the slot sums of :func:`nfsim.sim.slot_sums` added over the runs. Returns
    {point index: derived parameters}.
    """
    from ..algorithms.tracking import get_scheme

    derivation = get_scheme(scheme).derivation
    source = frame[frame.scheme == derivation.source]
    keys = ("slots_n", "slots_sum_t_c_s", "slots_n_depth", "slots_sum_depth_m", "slots_sum_width_rad")

    def one(grp):
        sums = {k: grp[k].sum() for k in keys}
        if sums["slots_n"] == 0 or sums["slots_n_depth"] == 0:
            where = "" if how == "pooled" else f" at point {int(grp.point.iloc[0])}"
            given = ", ".join(f"link.{f}" for f in derivation.fields[:-1]) + f" and link.{derivation.fields[-1]}"
            raise StudyError(
                f"the {derivation.source} runs have no estimation slot to derive the {scheme} benchmark from{where}: "
                f"lengthen 'link.duration', or set {scheme}.derive = 'given' with {given}"
            )
        return derivation.parameters(sums)

    if how == "pooled":
        values = one(source)
        return {int(p): dict(values) for p in source.point.unique()}
    return {int(p): one(grp) for p, grp in source.groupby("point")}


def derive_fixed(adaptive: pd.DataFrame, how: str) -> dict[int, dict]:
    """The fixed benchmark's T_fix, Dr_fix, Dphi_fix from adaptive rows (:func:`derive` for ``"fixed"``)."""
    return derive(adaptive, "fixed", how)


def aggregate_cells(frame: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """A many-user study: one row per scheme and point, over its cells (``n_trajectories`` cells).

    share_users_ok: the UEs of all cells that keep >= 95 % of their TTIs above kappa, over all UEs;
    gain percentiles pooled over every UE's TTIs; miss_rate: deadline misses over bursts; the means
    over cells of the lateness, queueing delay, front-end occupancy, cell pilot overhead and sum
    spectral efficiency (nfsim.sim.cell); and of the worst UE's spectral efficiency, the SINR
    (pooled over UE-TTIs; FDMA's is its SNR), the designs per simulated second and the share of
    the wall time spent designing (LDMA, nfsim.sim.ldma).
    """
    rows = []
    frame = _sorted(frame, scenario)
    for (point, scheme), grp in frame.groupby(["point", "scheme"], sort=False):
        hist = np.sum(np.stack(grp.gain_hist.to_numpy()), axis=0)
        n_bursts = int(grp.n_bursts.sum())
        row = {"scheme": scheme, **{k: grp[k].iloc[0] for k in scenario.swept}, "n_trajectories": len(grp),
               "n_users": int(grp.n_users.iloc[0]), "n_ue_tti": int(grp.n_ue_tti.sum())}
        row["share_users_ok"] = float(grp.n_users_ok.sum() / grp.n_users.sum())
        row["mean_gain"] = float(np.average(grp.mean_gain, weights=grp.n_ue_tti))
        for q, name in ((0.05, "gain_p05"), (0.5, "gain_p50")):
            row[name] = hist_quantile(hist, q)
        row["frac_below_kappa"] = float(np.average(grp.frac_below_kappa, weights=grp.n_ue_tti))
        row["mean_worst_frac_below_kappa"] = float(grp.worst_frac_below_kappa.mean())
        row["estimations_per_ue_s"] = float(grp.n_estimations.sum() / (grp.n_users * grp.duration_s).sum())
        row["miss_rate"] = float(grp.deadline_misses.sum() / n_bursts) if n_bursts else 0.0
        for col in ("mean_lateness_s", "max_lateness_s", "mean_queue_s", "max_queue_s", "front_end_busy",
                    "pilot_overhead", "sum_spectral_efficiency"):
            row[col if col.startswith(("mean_", "max_")) else f"mean_{col}"] = float(grp[col].mean())
        if "worst_spectral_efficiency" in grp:  # the downlink's columns (cells simulated with them)
            row["mean_worst_spectral_efficiency"] = float(grp.worst_spectral_efficiency.mean())
            row["mean_sinr_db"] = float(np.average(grp.mean_sinr_db, weights=grp.n_ue_tti))
            row["designs_per_s"] = float(grp.n_designs.sum() / grp.duration_s.sum())
            row["design_time_share"] = float(grp.design_time_s.sum() / grp.wall_time_s.sum())
        rows.append(row)
    return pd.DataFrame(rows)


def aggregate_multi_bs(frame: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """A several-BS study: one row per scheme and point, over its UE tracks (nfsim.sim.multi_bs).

    Rates per second over the pooled duration (handovers, failures, RLFs); ping_pong_rate: ping-pongs over
    handovers; interruption_share: TTIs without a link over all TTIs; gain percentiles pooled over every
    TTI (0 while interrupted); spectral_efficiency: the mean over tracks; cell_edge_spectral_efficiency:
    the 5th percentile of the tracks' spectral efficiencies (the worst 5 % of UEs); with cooperation, the mean
    NEES of the serving site's and of the neighbours' estimates over all of them (2 where consistent).
    """
    rows = []
    frame = _sorted(frame, scenario)
    for (point, scheme), grp in frame.groupby(["point", "scheme"], sort=False):
        hist = np.sum(np.stack(grp.gain_hist.to_numpy()), axis=0)
        seconds = float(grp.duration_s.sum())
        n_ho = int(grp.n_handovers.sum())
        row = {"scheme": scheme, **{k: grp[k].iloc[0] for k in scenario.swept}, "n_trajectories": len(grp),
               "n_tti": int(grp.n_tti.sum()), "n_handovers": n_ho}
        row["handovers_per_s"] = n_ho / seconds
        row["ping_pong_rate"] = float(grp.n_ping_pongs.sum() / n_ho) if n_ho else 0.0
        row["failures_per_s"] = float(grp.n_handover_failures.sum() / seconds)
        row["rlf_per_s"] = float(grp.n_rlf.sum() / seconds)
        row["coverage_losses_per_s"] = float(grp.n_coverage_losses.sum() / seconds)
        row["interruption_share"] = float(np.average(grp.interruption_share, weights=grp.n_tti))
        row["mean_gain"] = float(np.average(grp.mean_gain, weights=grp.n_tti))
        for q, name in ((0.05, "gain_p05"), (0.5, "gain_p50")):
            row[name] = hist_quantile(hist, q)
        row["frac_below_kappa"] = float(np.average(grp.frac_below_kappa, weights=grp.n_tti))
        row["mean_pilot_overhead"] = float(grp.pilot_overhead.mean())
        row["mean_spectral_efficiency"] = float(grp.spectral_efficiency.mean())
        row["cell_edge_spectral_efficiency"] = float(grp.spectral_efficiency.quantile(0.05))
        row["mean_genie_spectral_efficiency"] = float(grp.genie_spectral_efficiency.mean())
        row["mean_position_error_m"] = float(grp.mean_position_error_m.mean())
        if "mean_own_position_error_m" in grp:
            row["mean_own_position_error_m"] = float(grp.mean_own_position_error_m.mean())
        if "mean_nees_own" in grp and grp.mean_nees_own.notna().all():  # cooperative runs: the fusion's NEES
            for who in ("own", "neighbour"):
                counts = grp[f"n_{who}_estimates"]
                row[f"mean_nees_{who}"] = (float(np.average(grp[f"mean_nees_{who}"], weights=counts))
                                           if counts.sum() > 0 else 0.0)
        rows.append(row)
    return pd.DataFrame(rows)


def capacity(agg: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """Per scheme and every swept key but ``cell.users``: the largest K whose share_users_ok >= 95 %.

    0 when even the smallest K studied misses it; ``k_max_studied`` says how far the sweep went (a
    capacity equal to it is a lower bound).
    """
    keys = [k for k in scenario.swept if k != "cell.users"]
    rows = []
    for values, grp in agg.groupby(["scheme", *keys], sort=False):
        values = values if isinstance(values, tuple) else (values,)
        grp = grp.sort_values("n_users")
        ok = grp[grp.share_users_ok >= CAPACITY_SHARE]
        # the largest K such that it and every smaller K studied keep the share
        cap = 0
        for k, share in zip(grp.n_users, grp.share_users_ok):
            if share < CAPACITY_SHARE:
                break
            cap = int(k)
        rows.append({**dict(zip(["scheme", *keys], values)), "capacity": cap,
                     "k_max_studied": int(grp.n_users.max()), "k_max_ok_any": int(ok.n_users.max()) if len(ok) else 0})
    return pd.DataFrame(rows)
