"""One simulated link: :func:`simulate` builds the processes, runs SimPy and returns a :class:`RunResult`.

Time base: the SimPy clock is the TTI index, an integer (``env.now == k`` is TTI k, starting at
``k * tti`` seconds). Every duration of :class:`LinkConfig` is converted once to whole TTIs here
(rounded up where it is a delay, down where it is the coherence interval of Fig. "UL_protocol").

Random streams: ``numpy.random.SeedSequence(seed).spawn(4)`` gives independent generators for
the trajectory, the scatterers (position and reflection phase), the receive noise of the sweeps
and the blockages, so the same seed gives identical tables, and e.g. switching the blockage on
does not change the trajectory.

Channel of a burst (chapter Sec. 5): the exact LoS channel at the UE's true position of the
burst's first TTI (the UE stands still during the burst) plus one scatterer drawn uniformly in
the search circle of that slot; while the LoS is blocked its term is attenuated by
``blockage_loss_db``. The noise is drawn inside the sweep.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_int
from ..algorithms.grid import _polar_grid, _uniform_grid
from ..algorithms.sweep import _locate, sweep
from ..algorithms.tracking import AdaptivePolicy, EveryTTIPolicy, FixedPolicy, GeniePolicy
from ..physics import dbm_to_watt
from ..physics.kernel import _burst_channel
from .config import LinkConfig
from .mobility import Trajectory, bezier_trajectory, circle_trajectory, straight_trajectory
from .processes import (CountingEnvironment, Frame, Link, SlotOutcome, blockage_process, bs_tracker,
                        frame_process, genie_tracker, ue_motion, ue_watcher)
from .results import RunResult, build_result, fixed_parameters

__all__ = ["simulate", "make_trajectory", "make_policy", "run_streams"]

# A grid with more radial levels than pilots cannot be swept (M = floor(N_p / S_r) >= 1): the
# radius is shrunk by this factor until it fits.
_SHRINK = 0.8


def run_streams(seed) -> dict[str, np.random.Generator]:
    """The run's independent random streams, spawned from ``seed`` (an int >= 0 or a SeedSequence)."""
    if isinstance(seed, np.random.SeedSequence):
        ss = seed
    else:
        ss = np.random.SeedSequence(check_int("seed", seed, ge=0))
    names = ("trajectory", "scatterer", "noise", "blockage")
    # the children SeedSequence.spawn would give, built without mutating ``ss``: the same seed
    # object passed twice gives the same streams
    children = [np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (i,), pool_size=ss.pool_size)
                for i in range(len(names))]
    return {name: np.random.default_rng(child) for name, child in zip(names, children)}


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


def make_policy(config: LinkConfig):
    """The scheme's policy object (:mod:`nfsim.algorithms.tracking`)."""
    if config.scheme == "genie":
        return GeniePolicy()
    common = dict(dma=config.dma, kappa=config.kappa, delta=config.delta, gamma=config.gamma,
                  u_th=config.speed_threshold, e_c=config.radius_margin, e_u=config.speed_margin,
                  angular=config.angular, outage_growth=config.outage_growth,
                  max_radius_fraction=config.max_radius_fraction)
    if config.scheme == "adaptive":
        return AdaptivePolicy(**common)
    if config.scheme == "every_tti":
        return EveryTTIPolicy(**common)
    if None in (config.t_fix, config.dr_fix, config.dphi_fix):
        raise NfsimValueError("'t_fix', 'dr_fix' and 'dphi_fix' must be set for the fixed policy (got None)")
    return FixedPolicy(**common, t_fix=config.t_fix, dr_fix=config.dr_fix, dphi_fix=config.dphi_fix)


class _Estimator:
    """Alg. 2 steps 3-11 for one slot: grid, burst channel, hybrid sweep."""

    def __init__(self, config: LinkConfig, link: Link, streams: dict, grids: list):
        self.config, self.link, self.grids = config, link, grids
        self.rng_scatterer = streams["scatterer"]
        self.rng_noise = streams["noise"]
        self.blocked_amplitude = 10.0 ** (-config.blockage_loss_db / 20.0)
        self.sweep_kwargs = dict(pilots=config.pilots, tx_power_dbm=config.tx_power_dbm, noise_dbm=config.noise_dbm)
        if config.combiner is not None:
            self.sweep_kwargs["combiner"] = config.combiner
        # The slot's inputs are checked once here (the config) or come from the tracker's own
        # estimates, so each slot calls the unvalidated internals of polar_grid, channel and
        # sweep: the same arithmetic, without ~50 re-validations per slot (tests/test_fast_paths.py).
        self.fast_sweep = config.combiner in (None, "centred")
        self.x_u = float(np.sqrt(float(dbm_to_watt(config.tx_power_dbm))))
        self.sigma2 = float(dbm_to_watt(config.noise_dbm))
        self.aperture = config.dma.aperture

    def _grid(self, plan, radius):
        cfg = self.config
        # min_range left at its default, the aperture D (as polar_grid / uniform_grid)
        r_floor = min(self.aperture, plan.r_hat)
        if plan.grid == "uniform":
            return _uniform_grid(float(plan.r_hat), float(plan.phi_hat), float(radius), float(plan.dr),
                                 float(plan.dphi), float(plan.delta), cfg.grid_rule, r_floor)
        return _polar_grid(cfg.dma, float(plan.r_hat), float(plan.phi_hat), float(radius), float(plan.delta),
                           cfg.angular, cfg.grid_rule, r_floor)

    def _scatterer(self, plan, radius) -> tuple[float, float]:
        """A point uniform in the disc C(p_hat, radius), redrawn until it lies in front of the array (y > 0)."""
        xc, yc = plan.r_hat * math.cos(plan.phi_hat), plan.r_hat * math.sin(plan.phi_hat)
        rng = self.rng_scatterer
        while True:
            rho = radius * math.sqrt(rng.uniform())
            ang = rng.uniform(0.0, 2 * math.pi)
            x, y = xc + rho * math.cos(ang), yc + rho * math.sin(ang)
            if y > 0:
                return math.hypot(x, y), math.atan2(y, x)

    def __call__(self, plan, k: int, los: bool) -> SlotOutcome:
        cfg = self.config
        radius = plan.radius
        grid = self._grid(plan, radius)
        while grid.S_r > cfg.pilots:  # keep M = floor(N_p / S_r) >= 1
            radius *= _SHRINK
            grid = self._grid(plan, radius)
        r_t, phi_t = float(self.link.r[k]), float(self.link.phi[k])
        scat = self._scatterer(plan, max(radius, 1e-9))
        # channel(dma, r, phi, [scat]) or, LoS blocked, a h_LoS + scatterer_channel(...)
        h = _burst_channel(cfg.dma, r_t, phi_t, scat, self.rng_scatterer, None if los else self.blocked_amplitude)
        if self.fast_sweep:
            r_hat, phi_hat, pilots_used = _locate(cfg.dma, grid, h, cfg.pilots, self.x_u, self.sigma2, self.rng_noise)
        else:
            est = sweep(cfg.dma, grid, h, rng=self.rng_noise, **self.sweep_kwargs)
            r_hat, phi_hat, pilots_used = float(est.r), float(est.phi), int(est.pilots_used)
        self.grids.append(grid.points)
        air = grid.S_r * cfg.reconfiguration_time + pilots_used * cfg.pilot_symbol_time
        return SlotOutcome(r_hat, phi_hat, grid.S_r, grid.n_points, pilots_used, air, radius, grid.points, scat)


def _blockage_intervals(config: LinkConfig, rng: np.random.Generator, n_tti: int) -> list[tuple[int, int]]:
    """Forced and random blockages as merged, sorted [start, end) TTI intervals inside the run."""
    spans = [(s, s + d) for s, d in config.blockages]
    if config.blockage_rate > 0:
        horizon = n_tti * config.tti
        t = rng.exponential(1.0 / config.blockage_rate)
        while t < horizon:
            spans.append((t, t + rng.exponential(config.blockage_mean_duration)))
            t += rng.exponential(1.0 / config.blockage_rate)
    ticks = []
    for s, e in spans:
        a = max(1, int(round(s / config.tti)))  # TTI 0 is the known initial position
        b = max(a + 1, int(round(e / config.tti)))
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


def simulate(config: LinkConfig | dict | None = None, seed=0, *, trajectory: Trajectory | None = None,
             record=None, recorder=None) -> RunResult:
    """Simulate one TDD link with beam tracking, TTI by TTI, event-driven (chapter Secs. 4.3-5).

    Parameters
    ----------
    config : LinkConfig or dict, optional
        The link (default ``LinkConfig()``: adaptive scheme, r0 = 25 m, kappa = 0.5, a Bezier track).
        A dict is passed to :meth:`LinkConfig.from_dict`.
    seed : int or numpy.random.SeedSequence
        Seeds the run's independent streams (trajectory, scatterers, noise, blockage).
    trajectory : Trajectory, optional
        Use this track instead of the one ``config`` describes (e.g. :func:`sampled_trajectory`).
    record : str or path, optional
        Write a Rerun recording of the run to this ``.rrd`` file (headless; see :mod:`nfsim.recording`).
    recorder : Recorder, optional
        Any object with ``record(run)`` (e.g. :class:`nfsim.recording.MemoryRecorder`).

    Returns
    -------
    RunResult
        ``.tti`` (per-TTI DataFrame), ``.slots`` (per-estimation-slot DataFrame), ``.summary``
        (dict), ``.requests``, ``.grids``, ``.n_events``. See :mod:`nfsim.sim.results` for the
        columns and the definitions of overhead and spectral efficiency.

    Notes
    -----
    The ``fixed`` scheme without ``t_fix``/``dr_fix``/``dphi_fix`` first runs ``adaptive`` with the
    same configuration, seed and track and takes the missing values from its slots
    (:func:`nfsim.sim.results.fixed_parameters`, the per-run average); its ``wall_time_s`` includes
    that run.
    """
    start_wall = time.perf_counter()
    if config is None:
        config = LinkConfig()
    elif isinstance(config, dict):
        config = LinkConfig.from_dict(config)
    elif not isinstance(config, LinkConfig):
        raise NfsimTypeError(f"'config' must be a LinkConfig or a dict (got {type(config).__name__})")
    streams = run_streams(seed)
    if isinstance(seed, np.random.SeedSequence):
        key = ",".join(str(k) for k in seed.spawn_key)
        seed_value = seed.entropy if not key else f"{seed.entropy}:{key}"
    else:
        seed_value = seed
    if trajectory is None:
        trajectory = make_trajectory(config, streams["trajectory"])
    elif not isinstance(trajectory, Trajectory):
        raise NfsimTypeError(f"'trajectory' must be an nfsim Trajectory (got {type(trajectory).__name__})")

    # duration caps the run: a shorter track (e.g. a fast UE on a small Bezier box) ends earlier,
    # so one study setting can apply to every track of a sweep.
    duration = trajectory.duration if config.duration is None else min(config.duration, trajectory.duration)
    n_tti = int(math.floor(duration / config.tti + 1e-9)) + 1
    if n_tti < config.initial_gap_ttis + 2:
        raise NfsimValueError(
            f"'duration' must span at least {config.initial_gap_ttis + 2} TTIs of {config.tti:g} s (got {duration!r})"
        )

    if config.scheme == "fixed" and None in (config.t_fix, config.dr_fix, config.dphi_fix):
        pilot_run = simulate(config.replace(scheme="adaptive"), seed, trajectory=trajectory)
        if not (pilot_run.slots.trigger != "initial").any():
            raise NfsimValueError(
                "'t_fix', 'dr_fix' and 'dphi_fix' must be given when the adaptive run they are derived from "
                f"makes no estimation in {duration:g} s (got None)"
            )
        derived = fixed_parameters(pilot_run.slots)
        config = config.replace(**{k: (v if getattr(config, k) is None else getattr(config, k))
                                   for k, v in derived.items()})

    policy = make_policy(config)
    k = np.arange(n_tti)
    r, phi = trajectory.polar(k * config.tti)
    r, phi = np.asarray(r, dtype=float), np.asarray(phi, dtype=float)

    env = CountingEnvironment()
    link = Link(env, config.dma, r, phi, outage_gain=config.outage_gain)
    frame = Frame(env, n_tti)
    grids: list[np.ndarray] = []
    slot_log: list[dict] = []

    def log_slot(kk, trigger, out, decision, plan):
        slot_log.append(dict(tti=int(kk), trigger=trigger, out=out, decision=decision, plan=plan,
                             los=bool(link.los), applied=int(env.now)))

    blockages = _blockage_intervals(config, streams["blockage"], n_tti)
    if policy.estimates:
        estimator = _Estimator(config, link, streams, grids)
        link.bs = env.process(bs_tracker(env, link, frame, policy, estimator, tti_s=config.tti,
                                         initial_gap=config.initial_gap_ttis, burst_ttis=config.burst_ttis,
                                         log_slot=log_slot))
        env.process(frame_process(env, frame))
        env.process(ue_watcher(env, link, config.request_delay_ttis))
    else:
        link.bs = env.process(genie_tracker(env, link))
    legs = np.unique(np.ceil(np.asarray(trajectory.leg_times)[1:-1] / config.tti - 1e-9).astype(np.int64))
    legs = legs[(legs > 0) & (legs < n_tti)]
    ue_state = {"leg": 0}
    env.process(ue_motion(env, ue_state, legs))
    if blockages:
        env.process(blockage_process(env, link, blockages))
    env.run(until=n_tti)

    run = build_result(config, seed_value, trajectory, link, frame, slot_log, grids, policy,
                       n_events=env.n_events, start_wall=start_wall)
    if record is not None:
        from ..recording import RerunRecorder

        RerunRecorder(record).record(run)
    if recorder is not None:
        recorder.record(run)
    return run
