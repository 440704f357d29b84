"""One simulated link: :func:`simulate` builds the UE and the base station, runs SimPy and returns a :class:`RunResult`.

Time base: the SimPy clock is the TTI index, an integer (``env.now == k`` is TTI k, starting at
``k * tti`` seconds). Every duration of :class:`LinkConfig` is converted once to whole TTIs
(rounded up where it is a delay, down where it is the coherence interval of Fig. "UL_protocol").

The processes of a run (docs/architecture.md): the BS's tracker of each UE
(:meth:`nfsim.sim.base_station.BaseStation.track`), the UE's watcher and its blockages
(:class:`nfsim.sim.ue.UE`). They talk through events: the BS serves the UE a beam (the UE's
``changed`` event), the UE's request reaches the BS (an interrupt of the tracker's wait), bursts
hold the BS's front end. A one-UE run is a cell of one UE.

Random streams (:mod:`nfsim.sim.streams`): per UE, independent generators for the trajectory, the
scatterers (position and reflection phase), the receive noise of the sweeps and the blockages,
so the same seed gives identical tables, and e.g. switching the blockage on does not change the
trajectory.

Channel of a burst (chapter Sec. 5): the exact LoS channel at the UE's true position of the
burst's first TTI (the UE stands still during the burst) plus one scatterer drawn uniformly in
the search circle of that slot; while the LoS is blocked its term is attenuated by
``blockage_loss_db``. The noise is drawn inside the sweep.
"""

from __future__ import annotations

import math
import time

import numpy as np
import simpy

from .._validate import NfsimTypeError, NfsimValueError, check_output_file, short_repr
from ..algorithms.tracking import Fix, TrackFix, get_scheme
from ..physics.draws import exponentials
from .base_station import BaseStation, Estimator
from .cell import CellConfig, CellResult, burst_columns, cell_tables
from .config import LinkConfig
from .ldma import SinrRule, ldma_downlink
from .mobility import Trajectory, bezier_control_box, bezier_trajectory, circle_trajectory, straight_trajectory
from .results import RunResult, build_result, slot_sums
from .scene_link import SceneChannel, in_the_open
from .size import check_run_size
from .streams import run_streams, ue_seed, ue_streams
from .ue import UE

__all__ = ["simulate", "simulate_cell", "make_trajectory", "make_policy", "run_streams", "CountingEnvironment",
           "check_track", "min_run_duration", "check_start", "seed_label", "write_recording"]


class CountingEnvironment(simpy.Environment):
    """A SimPy environment that counts the events it processes (``n_events``)."""

    def __init__(self) -> None:
        super().__init__(initial_time=0)
        self.n_events = 0

    def step(self) -> None:
        self.n_events += 1
        super().step()


def make_trajectory(config: LinkConfig, rng: np.random.Generator) -> Trajectory:
    """The track ``config.trajectory`` describes (the Bezier one drawn from ``rng``)."""
    if config.trajectory == "bezier":
        return bezier_trajectory(config.dma, config.r0, rng=rng, mean_speed=config.speed, spread=config.spread,
                                 min_range=config.min_range, phi_c=config.phi0, n_control=config.n_control,
                                 n_steps=config.n_steps)
    if config.trajectory == "straight":
        return straight_trajectory(config.dma, config.r0, speed=config.speed, duration=config.track_duration,
                                   heading=config.heading, phi0=config.phi0)
    return circle_trajectory(config.dma, config.r0, speed=config.speed, duration=config.track_duration,
                             phi0=config.phi0, direction=config.direction)


_OPEN_DRAWS = 100


def _drawn_in_the_open(config: LinkConfig, trajectory: Trajectory, rng: np.random.Generator) -> Trajectory:
    """A drawn track that stays out of the scene's buildings: drawn again from the same stream until it does
    (the scene's walkable area), refused in one line after a hundred draws."""
    for _ in range(_OPEN_DRAWS):
        duration = trajectory.duration if config.duration is None else min(config.duration, trajectory.duration)
        if not math.isfinite(duration / config.tti):
            return trajectory  # refused by the run's own checks
        n = math.floor(duration / config.tti + 1e-9) + 1
        if n < config.initial_gap_ttis + 2:
            return trajectory
        r, phi = trajectory.polar(np.arange(n) * config.tti)
        if in_the_open(config, np.asarray(r, dtype=float), np.asarray(phi, dtype=float)):
            return trajectory
        trajectory = make_trajectory(config, rng)
    env = config.environment
    raise NfsimValueError(f"'environment' must leave room for the tracks: each of {_OPEN_DRAWS} drawn tracks passes "
                          f"through {env.scene}'s geometry (place the BS in the open with x, y, yaw, or draw smaller "
                          f"tracks: 'spread' = {config.spread!r} m, 'r0' = {config.r0!r} m)")


def min_run_duration(config: LinkConfig) -> float:
    """The shortest run [s]: initial_gap_ttis + 2 TTIs (the two known initial positions and one tracked TTI)."""
    return (config.initial_gap_ttis + 1) * config.tti


def _too_short(config: LinkConfig, trajectory: Trajectory, *, custom: bool, ue: int | None = None) -> NfsimValueError:
    """The refusal of a run shorter than :func:`min_run_duration`, naming the field that made it so."""
    need, tti = config.initial_gap_ttis + 2, config.tti
    shortest = min_run_duration(config)
    whose = "" if ue is None else f" (the track of UE {ue})"
    if config.duration is not None and config.duration <= trajectory.duration:
        return NfsimValueError(f"'duration' must be >= {shortest:g} s, {need} TTIs of {tti:g} s (got {config.duration!r})")
    if custom:
        return NfsimValueError(f"'trajectory' must last at least {shortest:g} s, {need} TTIs of {tti:g} s (got a track "
                               f"of {trajectory.duration:.3g} s{whose})")
    if config.trajectory == "bezier":  # its duration is its length / speed
        return NfsimValueError(
            f"'speed' must be <= {trajectory.length / shortest:.4g} m/s on this track at 'tti' = {tti:g} s (got "
            f"{config.speed!r}): its {trajectory.length:.4g} m would last {trajectory.duration:.3g} s, less than "
            f"{need} TTIs{whose}")
    return NfsimValueError(f"'track_duration' must be >= {shortest:g} s, {need} TTIs of {tti:g} s (got "
                           f"{config.track_duration!r}{whose})")


def _check_burst(config: LinkConfig, duration: float, whose: str = "") -> None:
    """Refuse a pilot burst that could not end within the run (it would hold the front end to the end, uncounted)."""
    air = config.pilots * config.pilot_symbol_time
    if air > duration:
        raise NfsimValueError(
            f"'pilots' must be <= {int(duration / config.pilot_symbol_time)} (got {config.pilots}): a burst of "
            f"{config.pilots} pilots of {config.pilot_symbol_time:g} s lasts {air:.4g} s, longer than the run's "
            f"{duration:.4g} s{whose}")


def check_track(config: LinkConfig) -> None:
    """Refuse, before any work, a track that :func:`make_trajectory` would refuse or that is too short to run.

    Straight and circular tracks are built (no randomness); a Bezier track's control box is checked
    and its duration bounded above by its control polygon's length, (n_control - 1) legs of at most
    the box's diagonal, over ``speed``: a speed at which even that is shorter than
    :func:`min_run_duration` is refused by name. (A drawn track shorter than that bound can still
    be too short; :func:`simulate` then refuses it, naming the speed and the track's length.)
    """
    shortest = min_run_duration(config)
    if config.trajectory != "bezier":
        track = make_trajectory(config, np.random.default_rng(0))  # no draw: the rng is unused
        if track.duration < shortest * (1 - 1e-9):
            raise _too_short(config, track, custom=False)
        _check_burst(config, track.duration if config.duration is None else min(config.duration, track.duration))
        return
    _, _, half = bezier_control_box(config.dma, config.r0, spread=config.spread, min_range=config.min_range,
                                    phi_c=config.phi0)
    longest = (config.n_control - 1) * 2.0 * math.sqrt(2.0) * half
    if longest / config.speed < shortest * (1 - 1e-9):  # whatever the draw (a short 'duration' is LinkConfig's refusal)
        raise NfsimValueError(
            f"'speed' must be <= {longest / shortest:.4g} m/s at 'tti' = {config.tti:g} s (got {config.speed!r}): a "
            f"Bezier track in its {2 * half:.3g} m box is at most {longest:.4g} m long and would last less than "
            f"{config.initial_gap_ttis + 2} TTIs")
    bound = longest / config.speed  # the run lasts at most this long
    _check_burst(config, bound if config.duration is None else min(config.duration, bound))


def make_policy(config: LinkConfig):
    """The policy of the config's scheme, from the registry (:mod:`nfsim.algorithms.tracking.registry`)."""
    return get_scheme(config.scheme).policy(config, config.params)


def _blockage_intervals(config: LinkConfig, rng: np.random.Generator, n_tti: int) -> list[tuple[int, int]]:
    """Forced and random blockages as merged, sorted [start, end) TTI intervals inside the run."""
    spans = [(s, s + d) for s, d in config.blockages]
    if config.blockage_rate > 0:
        horizon = n_tti * config.tti
        t = exponentials(rng, 1.0 / config.blockage_rate)
        while t < horizon:
            spans.append((t, t + exponentials(rng, config.blockage_mean_duration)))
            t += exponentials(rng, 1.0 / config.blockage_rate)
    ticks = []
    for s, e in spans:
        start, end = s / config.tti, e / config.tti  # either may be huge (or inf: 1e308 s + 1 s) for a forced one
        if not start < n_tti:
            continue  # after the run
        a = max(1, int(round(start)))  # TTI 0 is the known initial position
        b = max(a + 1, int(round(min(end, float(n_tti)))))
        if a < n_tti:
            ticks.append([a, min(b, n_tti)])
    ticks.sort()
    merged: list[list[int]] = []
    for a, b in ticks:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def seed_label(seed):
    """The seed as the summary shows it: the int, or 'entropy:spawn,key' for a SeedSequence."""
    if isinstance(seed, np.random.SeedSequence):
        key = ",".join(str(k) for k in seed.spawn_key)
        return seed.entropy if not key else f"{seed.entropy}:{key}"
    return seed


def _derive(config: LinkConfig, spec, seed, trajectory: Trajectory, duration: float):
    """A benchmark's missing parameters from its source scheme run on the same track and seed, and the record."""
    derivation = spec.derivation
    source = simulate(config.replace(scheme=derivation.source), seed, trajectory=trajectory)
    sums = slot_sums(source.slot_columns)
    if sums["slots_n"] == 0:
        names = ", ".join(f"'{f}'" for f in derivation.fields[:-1]) + f" and '{derivation.fields[-1]}'"
        raise NfsimValueError(
            f"{names} must be given when the {derivation.source} run they are derived from makes no estimation "
            f"in {duration:g} s (got None)"
        )
    values = derivation.parameters(sums)
    missing = {f: values[f] for f in derivation.fields if getattr(config.params, f) is None}
    fields = {f: v for f, v in missing.items() if hasattr(config, f)}
    options = {f: v for f, v in missing.items() if f not in fields}
    if options:
        merged = {name: dict(opts) for name, opts in config.scheme_options}
        merged.setdefault(config.scheme, {}).update(options)
        fields["scheme_options"] = merged
    config = config.replace(**fields)
    derived = dict(source=derivation.source, seed=seed_label(seed), n_slots=sums["slots_n"],
                   source_wall_time_s=source.wall_time_s, **missing)
    return config, derived


def check_start(start) -> tuple[Fix, Fix]:
    """A handed-over start (:func:`simulate`'s ``start``), refused in one line where it is not two fixes
    in front of the array (r > 0, 0 < phi < pi) at whole TTIs first < second <= 0; a second fix that is a
    :class:`TrackFix` keeps its track where its velocity is finite and its covariance a symmetric 4 x 4 one."""
    if not (isinstance(start, (tuple, list)) and len(start) == 2 and all(isinstance(f, Fix) for f in start)):
        raise NfsimTypeError(f"'start' must be two Fix (got {short_repr(start)})")
    for name, f in zip(("start[0]", "start[1]"), start):
        if not (math.isfinite(f.r) and f.r > 0 and 0.0 < f.phi < math.pi and float(f.tti).is_integer()):
            raise NfsimValueError(f"'{name}' must have a finite r > 0, 0 < phi < pi and a whole TTI (got {f})")
    first, second = start
    if not first.tti < second.tti <= 0:
        raise NfsimValueError(f"'start' must be at TTIs first < second <= 0 (got {first.tti} and {second.tti})")
    fixes = [Fix(float(first.r), float(first.phi), int(first.tti)), Fix(float(second.r), float(second.phi), int(second.tti))]
    if isinstance(second, TrackFix):  # the track the last fix ends: its velocity and covariance, checked
        cov = second.cov
        if not (isinstance(cov, tuple) and len(cov) == 16 and all(isinstance(v, (int, float)) and math.isfinite(v)
                                                                  for v in cov)
                and all(cov[4 * i + i] >= 0.0 for i in range(4))
                and all(cov[4 * i + j] == cov[4 * j + i] for i in range(4) for j in range(i))):
            raise NfsimValueError("'start[1].cov' must be 16 finite floats of a symmetric 4 x 4 covariance with a "
                                  f"non-negative diagonal (got {short_repr(cov)})")
        if not (math.isfinite(second.vx) and math.isfinite(second.vy)):
            raise NfsimValueError(f"'start[1]' must have a finite velocity (got vx = {second.vx}, vy = {second.vy})")
        last = fixes[1]
        fixes[1] = TrackFix(last.r, last.phi, last.tti, float(second.vx), float(second.vy), tuple(float(v) for v in cov))
    return fixes[0], fixes[1]


def _run_cell(members, n_tti: int, *, scheduler: str = "fifo", keep_grids: bool = True, starts=None, wrap=None,
              policies=None):
    """Run one cell for ``n_tti`` TTIs: one base station serving each (config, trajectory, streams) member's UE.

    ``n_tti``: one number for every UE, or one per UE (a UE leaves when its track ends; the cell runs
    until the last one does). ``starts``: per member, None or the two fixes of a track handed over
    (:meth:`BaseStation.track`); ``wrap``: :func:`simulate`'s ``estimator``; ``policies``: None or
    ``policies(index, policy, ue, config)``, the policy UE ``index``'s tracker runs (an LDMA cell's
    :class:`~nfsim.sim.ldma.SinrRule`). Returns (env, base station,
    [(ue, tracker, grids) per member]). A one-UE link is a cell of one.
    """
    env = CountingEnvironment()
    bs = BaseStation(env, scheduler=scheduler)
    served = []
    lengths = [int(n_tti)] * len(members) if np.ndim(n_tti) == 0 else [int(n) for n in n_tti]
    for index, ((config, trajectory, streams), n_ue) in enumerate(zip(members, lengths)):
        policy = make_policy(config)
        r, phi = trajectory.polar(np.arange(n_ue) * config.tti)
        ue = UE(env, index, config.dma, np.asarray(r, dtype=float), np.asarray(phi, dtype=float),
                outage_gain=config.outage_gain, request_delay_ttis=config.request_delay_ttis)
        if policies is not None:
            policy = policies(index, policy, ue, config)
        grids: list[np.ndarray] | None = [] if keep_grids else None
        if config.environment is not None:  # a ray-traced scene: its channel, its LoS (nfsim.sim.scene_link)
            ue.scene = SceneChannel(config, ue.r, ue.phi)
            blockages = ue.scene.blockage_intervals()
        else:
            blockages = _blockage_intervals(config, streams["blockage"], n_ue)
        estimator = Estimator(config, streams, grids, ue) if policy.estimates else None
        if wrap is not None and estimator is not None:
            estimator = wrap(estimator)
        tracker = bs.add(ue, policy, estimator, config, None if starts is None else starts[index])
        detection = getattr(policy, "failure_detection", None)
        if detection is not None:  # NR: beam-failure detection on the UE's SNR instead of the gain watcher
            env.process(ue.detect_beam_failure(detection, estimator.snr_base_db, config.blockage_loss_db))
        elif policy.estimates:  # a UE served by a tracker that never estimates has nothing to request
            env.process(ue.watch())
        if blockages:
            env.process(ue.blockages(blockages))
        served.append((ue, tracker, grids))
    env.run(until=max(lengths))
    return env, bs, served


def simulate(config: LinkConfig | dict | None = None, seed=0, *, trajectory: Trajectory | None = None,
             record=None, recorder=None, keep_grids: bool = True, check_memory: bool = True,
             start=None, estimator=None) -> RunResult:
    """Simulate one TDD link with beam tracking, TTI by TTI, event-driven (chapter Secs. 4.3-5).

    Parameters
    ----------
    config : LinkConfig, CellConfig or dict, optional
        The link (default ``LinkConfig()``: adaptive scheme, r0 = 25 m, kappa = 0.5, a Bezier track).
        A dict is passed to :meth:`LinkConfig.from_dict`. A :class:`~nfsim.sim.cell.CellConfig`
        simulates several UEs on one base station and returns a
        :class:`~nfsim.sim.cell.CellResult` (:func:`~nfsim.sim.cell.simulate_cell`).
    seed : int or numpy.random.SeedSequence
        Seeds the run's independent streams (trajectory, scatterers, noise, blockage).
    trajectory : Trajectory, optional
        Use this track instead of the one ``config`` describes (e.g. :func:`sampled_trajectory`).
    record : str or path, optional
        Write a Rerun recording of the run to this ``.rrd`` file (headless; see :mod:`nfsim.recording`).
        Checked before the run: a name ending in ``.rrd``, not a folder, in an existing writable folder.
    recorder : Recorder, optional
        Any object with ``record(run)`` (e.g. :class:`nfsim.recording.MemoryRecorder`).
    keep_grids : bool
        Keep every slot's grid points in ``RunResult.grids`` (the recordings draw them). A long run
        that does not record needs ~16 B per grid point and slot less with False.
    check_memory : bool
        Refuse the run if its estimated memory exceeds what is free now (the TTI, element and user
        limits are always checked). A study checks its workers together before it starts, and its
        tasks pass False.
    start : (Fix, Fix), optional
        A track handed over by another base station (:mod:`nfsim.sim.multi_bs`): the tracker starts
        from these two fixes (this run's frame; TTIs ``first.tti < second.tti <= 0``, i.e. before or
        at this run's first TTI) instead of the exact positions of TTIs 0 and ``initial_gap_ttis``,
        their decision's beam serves from TTI 0 and the first estimation slot comes at once. A second
        fix that is a :class:`TrackFix` also carries the sender's velocity and covariance (a scheme
        with a motion filter, ``predictive``, starts from them).
    estimator : callable, optional
        ``estimator(own)`` returns the estimator the BS uses instead of its own (``own(plan, k, los)``
        -> ``(SlotOutcome, grid)``), e.g. one that fuses the sweeps of several base stations
        (:mod:`nfsim.sim.multi_bs`).

    Returns
    -------
    RunResult
        ``.tti`` (per-TTI DataFrame), ``.slots`` (per-estimation-slot DataFrame), ``.summary``
        (dict), ``.requests``, ``.grids``, ``.n_events``, ``.derived``. See :mod:`nfsim.sim.results`
        for the columns and the definitions of overhead and spectral efficiency.

    Notes
    -----
    A run's size is estimated before it starts (:mod:`nfsim.sim.size`): a run beyond the limits or
    the machine's free memory is refused in one line, and so is a run shorter than
    initial_gap_ttis + 2 TTIs (naming ``speed`` when a Bezier track is too fast for its length,
    ``track_duration``, ``duration`` or ``trajectory``) or whose full pilot burst would outlast it
    (``pilots``). The ``fixed`` scheme without
    ``t_fix``/``dr_fix``/``dphi_fix`` first runs ``adaptive`` with the same configuration, seed and
    track and takes the missing values from its slots (NOTES.md "Benchmark", the per-run average);
    ``RunResult.derived`` records them, the source scheme and its slot count, and ``wall_time_s``
    includes that run.
    """
    start_wall = time.perf_counter()
    if config is None:
        config = LinkConfig()
    elif isinstance(config, CellConfig):  # several UEs on one base station (nfsim.sim.cell)
        if trajectory is not None or recorder is not None or start is not None or estimator is not None:
            raise NfsimTypeError("'trajectory', 'recorder', 'start' and 'estimator' apply to one link, not to a "
                                 "CellConfig (got one)")
        return simulate_cell(config, seed, record=record, keep_grids=keep_grids, check_memory=check_memory)
    elif isinstance(config, dict):
        config = LinkConfig.from_dict(config)
    elif not isinstance(config, LinkConfig):
        raise NfsimTypeError(f"'config' must be a LinkConfig or a dict (got {type(config).__name__})")
    if record is not None:  # before any work: a recording that cannot be written is refused now, not after the run
        record = check_output_file("record", record, suffix=".rrd")
    if start is not None:
        start = check_start(start)
    if estimator is not None and not callable(estimator):
        raise NfsimTypeError(f"'estimator' must be callable (got {short_repr(estimator)})")
    streams = run_streams(seed)
    seed_value = seed_label(seed)
    custom = trajectory is not None
    if trajectory is None:
        trajectory = make_trajectory(config, streams["trajectory"])  # cheap whatever its length
        if config.environment is not None:
            trajectory = _drawn_in_the_open(config, trajectory, streams["trajectory"])
    elif not isinstance(trajectory, Trajectory):
        raise NfsimTypeError(f"'trajectory' must be an nfsim Trajectory (got {type(trajectory).__name__})")

    # duration caps the run: a shorter track (e.g. a fast UE on a small Bezier box) ends earlier,
    # so one study setting can apply to every track of a sweep.
    duration = trajectory.duration if config.duration is None else min(config.duration, trajectory.duration)
    n_float = math.floor(duration / config.tti + 1e-9) + 1.0 if math.isfinite(duration / config.tti) else math.inf
    keep_grids = keep_grids or record is not None or recorder is not None
    check_run_size(config, n_tti=n_float, estimates=get_scheme(config.scheme).estimates, keep_grids=keep_grids,
                   memory=check_memory)
    n_tti = int(n_float)
    if n_tti < config.initial_gap_ttis + 2:
        raise _too_short(config, trajectory, custom=custom)
    _check_burst(config, duration)
    spec = get_scheme(config.scheme)
    derived = None
    if spec.derivation is not None and spec.derivation.needed(config.params):
        config, derived = _derive(config, spec, seed, trajectory, duration)
    env, bs, served = _run_cell([(config, trajectory, streams)], n_tti, keep_grids=keep_grids,
                                starts=None if start is None else [start], wrap=estimator)
    ue, tracker, grids = served[0]
    run = build_result(config, seed_value, trajectory, ue, tracker, bs.front_end, grids, n_events=env.n_events,
                       start_wall=start_wall, derived=derived)
    if record is not None:
        write_recording(record, lambda recorder: recorder.record(run))
    if recorder is not None:
        recorder.record(run)
    return run


def simulate_cell(cell: CellConfig, seed=0, *, record=None, keep_grids: bool = False,
                  check_memory: bool = True) -> CellResult:
    """Simulate one cell of K UEs on one DMA base station, TTI by TTI (the model: :mod:`nfsim.sim.cell`).

    Parameters
    ----------
    cell : CellConfig
    seed : int or numpy.random.SeedSequence
        UE u draws from :func:`nfsim.sim.streams.ue_streams` ``(seed, u)``.
    record : str or path, optional
        A Rerun recording of the cell (every UE, the front end's occupancy; :mod:`nfsim.recording`),
        checked before the run as :func:`simulate` checks its own.
    keep_grids : bool
        Keep every slot's grid points (recording keeps them).
    check_memory : bool
        As :func:`nfsim.simulate`.

    Returns
    -------
    CellResult
        Alone, a cell of one UE gives that UE's ``RunResult`` exactly (``runs[0]``).
    """
    start_wall = time.perf_counter()
    if not isinstance(cell, CellConfig):
        raise NfsimTypeError(f"'cell' must be a CellConfig (got {type(cell).__name__})")
    if record is not None:  # before any work
        record = check_output_file("record", record, suffix=".rrd")
    configs = cell.configs
    base = cell.link
    streams = [ue_streams(seed, u) for u in range(len(configs))]
    tracks = [make_trajectory(cfg, s["trajectory"]) for cfg, s in zip(configs, streams)]
    # each UE until its own track ends (or the link's duration); the cell until the last one does
    durations = [t.duration if base.duration is None else min(t.duration, base.duration) for t in tracks]
    n_floats = [math.floor(d / base.tti + 1e-9) + 1.0 if math.isfinite(d / base.tti) else math.inf for d in durations]
    keep_grids = keep_grids or record is not None
    estimates = any(get_scheme(c.scheme).estimates for c in configs)
    check_run_size(base, n_tti=max(n_floats), n_users=len(configs), estimates=estimates, keep_grids=keep_grids,
                   memory=check_memory)
    lengths = [int(n) for n in n_floats]
    for u, (n, track) in enumerate(zip(lengths, tracks)):
        if n < base.initial_gap_ttis + 2:
            raise _too_short(configs[u], track, custom=False, ue=u)
        _check_burst(configs[u], durations[u], f" (UE {u})")
    n_tti = max(lengths)
    members, derived = [], []
    for u, (cfg, s, track) in enumerate(zip(configs, streams, tracks)):
        spec = get_scheme(cfg.scheme)
        d = None
        if spec.derivation is not None and spec.derivation.needed(cfg.params):
            # derived from its source scheme run alone on the same UE's track and streams
            cfg, d = _derive(cfg, spec, ue_seed(seed, u), track, durations[u])
        members.append((cfg, track, s))
        derived.append(d)
    rule = SinrRule(cell) if cell.coherence == "sinr" else None
    env, bs, served = _run_cell(members, lengths, scheduler=cell.scheduler, keep_grids=keep_grids,
                                policies=None if rule is None else rule.wrap)
    seed_value = seed_label(seed)
    runs = tuple(build_result(cfg, seed_value, track, ue, tracker, bs.front_end, grids, n_events=env.n_events,
                              start_wall=start_wall, derived=d)
                 for (cfg, track, _), (ue, tracker, grids), d in zip(members, served, derived))
    bursts = burst_columns(bs.front_end, base.tti)
    ldma_columns = ldma = None
    if cell.access == "ldma":  # the downlink of the trackers' beams through one multi-user design
        ldma_columns, ldma = ldma_downlink(cell, runs, n_tti)
    users, summary = cell_tables(cell, runs, bursts, n_tti, env.n_events, ldma)
    if rule is not None:  # the SINR rule's work: its designs and coherence models during the run
        summary["sinr_rule_s"], summary["sinr_rule_evaluations"] = rule.seconds, rule.evaluations
    summary["wall_time_s"] = time.perf_counter() - start_wall
    result = CellResult(cell, seed_value, runs, users, summary, bursts, int(env.n_events), summary["wall_time_s"],
                        ldma_columns)
    if record is not None:
        write_recording(record, lambda recorder: recorder.record_cell(result))
    return result


def write_recording(path, write) -> None:
    """``write(RerunRecorder(path))``, a failure to write (a full disk, a folder gone since the check) in one line."""
    from ..recording import RerunRecorder

    try:
        write(RerunRecorder(path))
    except OSError as exc:
        raise NfsimValueError(f"'record' must be a file nfsim can write (got {str(path)!r}: {exc.strerror or exc})") from None
