"""A study's tasks: which (parameter point, scheme, trajectories) each one runs, and its seeds.

Seeds derive from the study seed and the identity of the trajectory alone, never from the
order, the batching or the number of workers: trajectory j of the point with parameters P gets
``SeedSequence(seed, spawn_key=(hash(P), j))``. Every scheme at that point sees the same tracks,
scatterers and noise streams (common random numbers), which sharpens scheme comparisons.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .scenario import Scenario, import_plugin

__all__ = ["Task", "plan_tasks", "run_task", "point_key", "GAIN_BINS"]

# Per-TTI gains are pooled across trajectories through fixed histograms (memory flat in the
# number of trajectories): 400 bins on [0, 1] put percentiles within 0.0025.
GAIN_BINS = 400


def point_key(point: dict) -> int:
    """A stable 32-bit identity of a parameter point (independent of sweep order)."""
    text = json.dumps({k: point[k] for k in sorted(point)}, sort_keys=True, default=repr)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


@dataclass(frozen=True)
class Task:
    """One unit of work: ``trajectories`` of one scheme at one parameter point."""

    point_index: int
    point: dict
    scheme: str
    batch: int
    trajectories: tuple[int, ...]
    stage: int = 0  # 0: runs first; 1: a benchmark whose parameters are derived from a stage-0 scheme's results

    @property
    def task_id(self) -> str:
        return f"p{self.point_index:04d}-{self.scheme}-b{self.batch:05d}"



def plan_tasks(scenario: Scenario) -> list[Task]:
    """All tasks of a study, points in sweep order, then schemes, then batches."""
    from ..algorithms.tracking import get_scheme

    tasks = []
    n, b = scenario.trajectories, scenario.batch
    for i, point in enumerate(scenario.points()):
        for scheme in scenario.schemes:
            # a cell derives a benchmark per user, alone on that user's track (nfsim.sim.cell)
            # (several BSs: each segment derives its own, on its site's track)
            stage = 1 if (get_scheme(scheme).derivation is not None and scenario.derive != "given"
                          and scenario.cell is None and scenario.multi_bs is None) else 0
            for k, start in enumerate(range(0, n, b)):
                tasks.append(Task(i, point, scheme, k, tuple(range(start, min(start + b, n))), stage))
    return tasks


# keys that do not change what a cell draws: every scheduler, K, access and design of a point sees the same cells
# (cell j's UE u has the same streams whatever the scheduler and K; common random numbers)
CELL_CRN_KEYS = ("cell.scheduler", "cell.users", "cell.access", "cell.beamformer", "cell.beamformer_options",
                 "cell.precoder_latency", "cell.groups", "cell.regroup_interval", "cell.coherence")
# nor what a UE crossing several BSs draws: every key but the corridor's and the track's (every handover
# policy, setting and cooperation of a point sees the same tracks)
MULTI_BS_TRACK_KEYS = ("multi_bs.sites", "multi_bs.spacing", "multi_bs.max_range", "multi_bs.track", "multi_bs.lane",
                       "multi_bs.margin", "multi_bs.wiggle")


def trajectory_seed(seed: int, point: dict, trajectory: int) -> np.random.SeedSequence:
    """The seed of one trajectory (module docstring)."""
    return np.random.SeedSequence(seed, spawn_key=(point_key(point), trajectory))


def cell_seed(seed: int, point: dict, cell: int) -> np.random.SeedSequence:
    """The seed of cell ``cell`` at ``point`` of a many-user study: :func:`trajectory_seed` of the point
    without its scheduler and K (:data:`CELL_CRN_KEYS`), so the schedulers and the Ks compare on the same UEs."""
    return trajectory_seed(seed, {k: v for k, v in point.items() if k not in CELL_CRN_KEYS}, cell)


def run_task(scenario: Scenario, task: Task, *, fixed: dict | None = None, record_dir: str | None = None,
             record_first: int = 0) -> pd.DataFrame:
    """Simulate a task's trajectories; one row per trajectory (summary + swept params + pooled stats).

    ``fixed`` carries the parameters derived for a benchmark scheme (e.g. T_fix / Dr_fix / Dphi_fix
    of the fixed benchmark). Runs of the first ``record_first`` trajectories are recorded to
    ``record_dir`` as Rerun files.
    """
    import os

    from ..sim import simulate

    fault = os.environ.get("NFSIM_FAULT_TASKS", "")  # fault injection for the resume tests
    if task.task_id in fault.split(","):
        raise RuntimeError(f"injected fault in task {task.task_id}")
    for module in scenario.plugins:  # a worker process registers the study's own schemes first
        import_plugin(module)
    if scenario.cell is not None:
        return _cell_rows(scenario, task, record_dir, record_first)
    if scenario.multi_bs is not None:
        return _multi_bs_rows(scenario, task)
    config = scenario.link_config(task.point, task.scheme, derived=fixed)
    rows = []
    for j in task.trajectories:
        record = _record_path(task, j, record_dir, record_first, "t")
        # the study checked the memory of its workers together before it started
        run = simulate(config, seed=trajectory_seed(scenario.seed, task.point, j), record=record,
                       keep_grids=record is not None, check_memory=False)
        rows.append(_row(scenario, task, j, run))
    return pd.DataFrame(rows)


def _record_path(task: Task, j: int, record_dir, record_first: int, kind: str):
    """Where run (kind "t") or cell ("c") j of a task is recorded, or None (only the first ``record_first``)."""
    import os

    if record_dir is None or j >= record_first:
        return None
    return os.path.join(record_dir, f"p{task.point_index:04d}-{task.scheme}-{kind}{j:06d}.rrd")


def _cell_rows(scenario: Scenario, task: Task, record_dir, record_first: int) -> pd.DataFrame:
    """A many-user task: one row per cell (the cell's summary, its UEs' counts and pooled gains)."""
    from ..sim import simulate_cell

    cell = scenario.cell_config(task.point, task.scheme)
    rows = []
    for j in task.trajectories:
        record = _record_path(task, j, record_dir, record_first, "c")
        result = simulate_cell(cell, seed=cell_seed(scenario.seed, task.point, j), record=record,
                               check_memory=False)
        s = dict(result.summary)
        wall = s.pop("wall_time_s", float("nan"))
        users = result.users
        gains = np.concatenate([np.asarray(run.tti_columns["gain"]) for run in result.runs])
        counts, _ = np.histogram(gains, bins=GAIN_BINS, range=(0.0, 1.0))
        n_ue_tti = int(gains.size)
        rows.append({
            "point": task.point_index,
            **{k: task.point[k] for k in scenario.swept},
            "scheme": task.scheme,
            "trajectory_index": j,
            "seed": scenario.seed,
            **{k: v for k, v in s.items() if k not in ("scheduler", "layout", "access", "beamformer")},
            "n_users_ok": int(users.kappa_ok.sum()),
            "n_ue_tti": n_ue_tti,
            "frac_below_kappa": float(np.mean(gains < cell.link.kappa)),
            "n_estimations": int(users.n_estimations.sum()),
            "mean_user_p05_gain": float(users.p05_gain.mean()),
            "gain_hist": counts.astype(np.int64),
            "wall_time_s": wall,
        })
    return pd.DataFrame(rows)


def _multi_bs_rows(scenario: Scenario, task: Task) -> pd.DataFrame:
    """A several-BS task: one row per UE track (its summary and pooled gains; nfsim.sim.multi_bs)."""
    from ..sim import simulate_multi_bs

    config = scenario.multi_bs_config(task.point, task.scheme)
    crn = {k: v for k, v in task.point.items() if not k.startswith("multi_bs.") or k in MULTI_BS_TRACK_KEYS}
    rows = []
    for j in task.trajectories:
        start = time.perf_counter()
        result = simulate_multi_bs(config, seed=trajectory_seed(scenario.seed, crn, j))
        s = dict(result.summary)
        s.pop("seed", None)
        counts, _ = np.histogram(result.tti["gain"], bins=GAIN_BINS, range=(0.0, 1.0))
        rows.append({"point": task.point_index, **{k: task.point[k] for k in scenario.swept}, "scheme": task.scheme,
                     "trajectory_index": j, "seed": scenario.seed, **s, "gain_hist": counts.astype(np.int64),
                     "wall_time_s": time.perf_counter() - start})
    return pd.DataFrame(rows)


def _row(scenario: Scenario, task: Task, j: int, run) -> dict:
    from ..sim import slot_sums

    s = dict(run.summary)
    s["seed"] = scenario.seed  # with (point, trajectory_index) this names the run's SeedSequence
    wall = s.pop("wall_time_s", float("nan"))
    # a scene's gain may read slightly above 1 (nfsim.sim.scene_link): the top bin holds it
    counts, _ = np.histogram(np.minimum(run.tti_columns["gain"], 1.0), bins=GAIN_BINS, range=(0.0, 1.0))
    row = {
        "point": task.point_index,
        **{k: task.point[k] for k in scenario.swept},
        "scheme": task.scheme,
        "trajectory_index": j,
        **s,
        # pooled per-slot statistics (a benchmark's derivation, mean T_c over all slots); the run's
        # numpy columns: its DataFrames are never built here
        **slot_sums(run.slot_columns),
        "gain_hist": counts.astype(np.int64),
        "wall_time_s": wall,
    }
    return row
