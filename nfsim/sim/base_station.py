"""The base station: one DMA front end shared by its UEs' pilot bursts, and one tracker process per UE.

The DMA holds one set of Lorentzian weights at a time, so UL pilot bursts (their S_r analog
reconfigurations and their pilots) are serialised by the :class:`FrontEnd`, a SimPy-style
resource: a burst requests it, holds it for the burst's TTIs and releases it; a request that
finds it busy waits in a queue and is granted, by an event, in the order a scheduler
(:mod:`nfsim.sim.schedulers`) picks when it frees. A free front end is granted within the same
instant (no event), so a one-UE cell runs exactly the event sequence of a single link.

Per UE, :meth:`BaseStation.track` is the chapter's BS (Fig. "UL_protocol"): two exactly known
initial positions, then scheduled or requested estimation slots. Each slot: the policy's plan
(Alg. 2 step 2), the grid, the burst channel and the hybrid sweep (steps 3-11, :class:`Estimator`;
the UE stands still at its position of the burst's first TTI), the burst occupies ``burst_ttis``
TTIs, the policy's update (steps 12-15) gives the next decision, whose beam serves from the TTI in
which the burst ends. The wait for the next slot is cut short by an ``Interrupt`` when a UE
request reaches the BS (:meth:`Tracker.receive`).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import simpy

from ..algorithms import GridPlan, SweepPlan, sweep
from ..algorithms.tracking import BeamSweep, Estimate, Fix, FixedFocus
from ..physics import BurstChannel, MovingBeamGain, PlaneWaveBank, optimal_gain, plane_point, snr_db
from ..physics.channel import focusing_vector
from ..physics.far_field import plane_wave_vector
from ..physics.beam_gain import rsrp_kernel
from ..physics.draws import standard_normals
from ..physics.fmath import atan2 as _atan2, hypot as _hypot, pow as _pow, sincos as _sincos, vlog10
from .schedulers import get_scheduler
from .slot_log import SlotLog
from .streams import Prefetched

__all__ = ["BaseStation", "FrontEnd", "Tracker", "Estimator", "SlotOutcome", "Burst"]

# BeamSweep -> (its array, its UE-plane points): kept while the sweep lives (Estimator._plane_points)
_PLANE_POINTS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()

# A grid with more radial levels than pilots cannot be swept (M = floor(N_p / S_r) >= 1): the
# radius is shrunk by this factor until it fits.
_SHRINK = 0.8


@dataclass
class SlotOutcome:
    """What the estimator returns for one burst."""

    r_hat: float
    phi_hat: float
    n_levels: int
    n_points: int
    pilots_used: int
    air_time: float
    radius: float
    grid_points: np.ndarray
    scatterer: tuple[float, float]
    beam: int = -1  # a beam sweep's reported beam (BeamSweep), -1 for a UL search
    rsrp: object = None  # its measured RSRPs (linear, relative to the noise per RE)


class Burst(NamedTuple):
    """One UL pilot burst on the front end: whose, from which TTI, for how many TTIs, its air time [s].

    ``due``: the TTI the burst was requested for (its scheme's next slot, or an outage request's
    arrival); ``deadline``: the TTI its scheme's coherence interval expires (the previous burst's
    first TTI plus the decision's interval), or the request's arrival for an outage. A burst that
    starts after its deadline is a deadline miss; ``start - deadline`` its lateness, ``start - due``
    its wait for the shared front end.
    """

    ue: int
    start: int
    ttis: int
    air_time: float
    due: int = -1
    deadline: int = -1


class Estimator:
    """Alg. 2 steps 3-11 for one UE's slot: grid, burst channel, hybrid sweep (with that UE's random streams)."""

    def __init__(self, config, streams: dict, grids: list, ue) -> None:
        self.config, self.ue, self.grids = config, ue, grids
        # the slot's draws served from blocks drawn ahead (the same numbers; streams.Prefetched): the
        # scatterer stream draws only uniforms, the noise stream only normals unless sweep() draws it
        self.rng_scatterer = Prefetched(streams["scatterer"], "uniform")
        self.blocked_amplitude = _pow(10.0, -config.blockage_loss_db / 20.0)
        self.sweep_kwargs = dict(pilots=config.pilots, tx_power_dbm=config.tx_power_dbm, noise_dbm=config.noise_dbm)
        if config.combiner is not None:
            self.sweep_kwargs["combiner"] = config.combiner
        # the slot's fast paths, checked once here: each slot calls them on the tracker's own estimates
        self.fast_sweep = SweepPlan(config.dma, pilots=config.pilots, tx_power_dbm=config.tx_power_dbm,
                                    noise_dbm=config.noise_dbm) if config.combiner in (None, "centred") else None
        self.rng_noise = streams["noise"] if self.fast_sweep is None else Prefetched(streams["noise"], "normal")
        self.burst = BurstChannel(config.dma)
        self._plans: dict = {}
        self._snr_base = None
        self._banks: dict = {}  # sub-aperture -> PlaneWaveBank (NR's sweeps)
        self._focused = None
        self._points: dict = {}  # BeamSweep -> its UE-plane points

    @property
    def snr_base_db(self) -> np.ndarray:
        """Per TTI, the UE's DL SNR with the optimal beam: snr_db(r0_k) + 10 log10 G_opt (as in the run's tables)."""
        if self._snr_base is None:
            cfg = self.config
            r0 = cfg.dma.r0_from_r(self.ue.r)
            self._snr_base = (snr_db(cfg.dma, r0, tx_power_dbm=cfg.dl_power_dbm, noise_dbm=cfg.noise_dbm)
                              + 10 * float(vlog10(optimal_gain(cfg.dma))))
        return self._snr_base

    def beam_sweep(self, plan: BeamSweep, k: int, los: bool) -> SlotOutcome:
        """A DL beam sweep (5G NR's SSB or CSI-RS, :class:`BeamSweep`) measured by the UE standing at its TTI-k position.

        Each beam's RSRP is |sqrt(SNR_b) + n|^2 with n ~ CN(0, 1 / REs): the beam's DL SNR (the exact
        gain of the beam at the UE, the blockage loss while the LoS is blocked, the link budget of
        the run's tables) coherently averaged over its resource elements; the LoS path only (the
        chapter's scatterer belongs to its UL burst). The outcome's position is the UE-plane point
        of the best beam's direction.
        """
        cfg, dma = self.config, self.config.dma
        r_t, phi_t = float(self.ue.r[k]), float(self.ue.phi[k])
        n = plan.n_beams
        if n == 0:  # a recovery: no measurement, beam 0 of the plan, the recovery's air time
            best, rsrp, air = 0, None, plan.extra_time
        else:
            loss = None if los else _pow(10.0, -cfg.blockage_loss_db / 10.0)
            snr = _pow(10.0, float(self.snr_base_db[k]) / 10.0)
            normals, scale = self._normals((2, n)), math.sqrt(0.5 / plan.resource_elements)
            scene = getattr(self.ue, "scene", None)  # a stand-in UE (tests) has none
            if scene is not None:  # a ray-traced scene: each beam on its channel, times the channel's power
                g = self._scene_gains(scene, plan, k) * scene.power_at(k)
                rsrp = np.empty(n)
                best = int(rsrp_kernel(g, snr, 1.0, False, normals, scale, rsrp))
            elif plan.focused:  # one compiled call: the UE's position against every focus
                rp, pp, _, foci_ok = self._plane_points(plan)
                if self._focused is None:
                    self._focused = MovingBeamGain(dma)
                r_ue, phi_ue = np.full(n, r_t), np.full(n, phi_t)
                if foci_ok:  # the foci were checked once, with the plan's points
                    g = np.empty(n)
                    self._focused.gains_into(r_ue, phi_ue, rp, pp, g)
                else:  # refuses the bad focus by name
                    g = self._focused.gains(r_ue, phi_ue, rp, pp)
                rsrp = np.empty(n)
                best = int(rsrp_kernel(g, snr, 1.0 if loss is None else loss, loss is not None, normals, scale, rsrp))
            else:  # the gains and the RSRPs in one compiled call
                bank = self._banks.get(plan.active)
                if bank is None:
                    bank = self._banks[plan.active] = PlaneWaveBank(dma, plan.active)
                best, rsrp = bank.rsrp(r_t, phi_t, plan.ux, plan.uz, snr, loss, normals, scale)
            air = n * plan.beam_time + plan.extra_time
        r_all, phi_all, points, _ = self._plane_points(plan)
        if self.grids is not None:
            self.grids.append(points)
        return SlotOutcome(float(r_all[best]), float(phi_all[best]), n, n, 0, float(air), float("nan"), points,
                           (float("nan"), float("nan")), best, rsrp)

    def _scene_gains(self, scene, plan: BeamSweep, k: int) -> np.ndarray:
        """A sweep's beams' relative gains on a scene's channel of TTI k: focused beams at their UE-plane points,
        plane waves by their steering vectors on the plan's active elements."""
        dma = self.config.dma
        if plan.focused:  # the focusing vectors of the beams' UE-plane points
            rp, pp, _, _ = self._plane_points(plan)
            beams = focusing_vector(dma, rp, pp)
        else:
            beams = plane_wave_vector(dma, np.asarray(plan.ux), np.asarray(plan.uz), plan.active)
        return scene.vector_gains(np.array([k]), beams)[0]  # one channel, every beam

    def _normals(self, shape) -> np.ndarray:
        """Standard normals from the noise stream (prefetched, or the Generator itself beside the public sweep)."""
        rng = self.rng_noise
        return standard_normals(rng, shape) if isinstance(rng, np.random.Generator) else rng.standard_normal(shape)

    def _plane_points(self, plan: BeamSweep) -> tuple:
        """The UE-plane points of a sweep's directions (r, phi, stacked, whether all are valid foci: finite,
        r > 0), once per plan object (an NR policy reuses its SSB sweep and one CSI-RS sweep per SSB beam).
        The stacked array, which leaves the BS in an outcome, is read-only; r and phi stay private and
        writable, so the gain kernel sees the track's array type and compiles one signature, not two."""
        memo = self._points.get(plan)
        if memo is None:
            dma = self.config.dma
            shared = _PLANE_POINTS.get(plan)  # a policy's sweeps outlive a run (NR's are shared): so do their points
            if shared is not None and shared[0] is dma:
                memo = shared[1]
            else:
                r_all, phi_all = plane_point(dma, plan.ux, plan.uz)
                ok = bool(np.all(r_all > 0.0) and np.isfinite(r_all).all() and np.isfinite(phi_all).all())
                memo = (r_all, phi_all, np.stack([r_all, phi_all], axis=1), ok)
                memo[2].setflags(write=False)
                _PLANE_POINTS[plan] = (dma, memo)
            if len(self._points) > 256:
                self._points.clear()
            self._points[plan] = memo
        return memo

    def _grid(self, plan, radius):
        key = (plan.grid, plan.delta, plan.dr, plan.dphi)
        builder = self._plans.get(key)
        if builder is None:
            cfg = self.config
            if plan.grid == "uniform":
                builder = GridPlan.uniform(cfg.dma, plan.dr, plan.dphi, rule=cfg.grid_rule, delta=plan.delta)
            else:
                builder = GridPlan.dynamic(cfg.dma, plan.delta, angular=cfg.angular, rule=cfg.grid_rule)
            self._plans[key] = builder
        r_hat, phi_hat = plan.r_hat, plan.phi_hat
        # a built-in policy's circle is floats within the bounds: the plan's checks are skipped
        if (type(r_hat) is float and type(phi_hat) is float and type(radius) is float and 0.0 < r_hat < math.inf
                and 0.0 <= phi_hat <= math.pi and 0.0 <= radius < math.inf):
            return builder.trusted(r_hat, phi_hat, radius)
        return builder(r_hat, phi_hat, radius)  # refuses a bad circle by name

    def _scatterer(self, plan, radius) -> tuple[float, float]:
        """A point uniform in the disc C(p_hat, radius), redrawn until it lies in front of the array (y > 0)."""
        sp, cp = _sincos(plan.phi_hat)
        xc, yc = plan.r_hat * cp, plan.r_hat * sp
        rng = self.rng_scatterer
        while True:
            rho = radius * math.sqrt(rng.uniform())
            sa, ca = _sincos(rng.uniform(0.0, 2 * math.pi))
            x, y = xc + rho * ca, yc + rho * sa
            if y > 0:
                return _hypot(x, y), _atan2(y, x)

    def __call__(self, plan, k: int, los: bool) -> tuple[SlotOutcome, object]:
        """The slot's outcome and the grid it swept (None for a :class:`BeamSweep`)."""
        if isinstance(plan, BeamSweep):
            return self.beam_sweep(plan, k, los), None
        cfg = self.config
        radius = plan.radius
        grid = self._grid(plan, radius)
        while grid.S_r > cfg.pilots:  # keep M = floor(N_p / S_r) >= 1
            radius *= _SHRINK
            grid = self._grid(plan, radius)
        r_t, phi_t = float(self.ue.r[k]), float(self.ue.phi[k])
        scat = self._scatterer(plan, max(radius, 1e-9))
        # channel(dma, r, phi, [scat]) or, LoS blocked, a h_LoS + scatterer_channel(...)
        # the UE's track is validated and the scatterer in front of the array: the burst's checks are skipped
        if getattr(self.ue, "scene", None) is not None:
            h = self.ue.scene.channel(k)  # a ray-traced scene's multipath (the scatterer was drawn all the same)
        else:
            h = self.burst.trusted(r_t, phi_t, scat[0], scat[1], self.rng_scatterer, 1.0 if los else self.blocked_amplitude)
        refine = cfg.refine if plan.refine is None else plan.refine
        if self.fast_sweep is not None:
            r_hat, phi_hat, pilots_used = self.fast_sweep.trusted(grid, h, self.rng_noise, refine)
        else:
            est = sweep(cfg.dma, grid, h, rng=self.rng_noise, refine=refine, **self.sweep_kwargs)
            r_hat, phi_hat, pilots_used = float(est.r), float(est.phi), int(est.pilots_used)
        if self.grids is not None:
            self.grids.append(grid.points)
        air = grid.S_r * cfg.reconfiguration_time + pilots_used * cfg.pilot_symbol_time
        return SlotOutcome(r_hat, phi_hat, grid.S_r, grid.n_points, pilots_used, air, radius, grid.points, scat), grid


class FrontEnd:
    """The DMA's one analog front end, shared by the UEs' UL bursts (module docstring).

    ``request(tracker, now)`` returns None when the front end is free now (taken at once) or an
    event that succeeds when it is granted; ``hold(tracker, start, ttis, air_time)`` is the burst
    (a process fragment: ``yield from``); ``release(tracker, free_from)`` frees it from a TTI on.
    A waiting request is granted at the first TTI the front end is free (``free_from``), to the
    request the scheduler picks. ``bursts`` logs every burst; ``busy_ttis`` the TTIs in which
    the front end sweeps.
    """

    def __init__(self, env: simpy.Environment, scheduler: str = "fifo") -> None:
        self.env = env
        self.scheduler = get_scheduler(scheduler)
        self.holder = None
        self.last_ue = -1  # the UE of the latest granted burst (round robin)
        self.free_from = 0
        self.queue: list[tuple[object, int, int, simpy.Event]] = []  # (tracker, since, order, event)
        self._order = 0
        self._armed = False  # a grant is scheduled
        self.bursts: list[Burst] = []

    def request(self, tracker, now: int):
        if self.holder is None and now >= self.free_from and not self.queue:
            self.holder = tracker
            self.last_ue = tracker.ue.index
            return None
        event = self.env.event()
        self.queue.append((tracker, now, self._order, event))
        self._order += 1
        self._arm()
        return event

    def hold(self, tracker, start: int, ttis: int, air_time: float):
        """The burst on air for ``ttis`` TTIs from ``start``.

        Its first step ends the instant (a zero timeout): the other processes woken in this TTI
        run before the burst's outcome is applied, as in the chapter's frame, where the burst's
        estimate serves DL only from the TTI the burst ends. When no other event is due in this
        TTI the zero timeout would order nothing, and is left out (one SimPy event less a slot).
        """
        self.bursts.append(Burst(tracker.ue.index, int(start), int(ttis), float(air_time),
                                 int(getattr(tracker, "due", start)), int(getattr(tracker, "deadline", start))))
        env = self.env
        if env.peek() == env.now:  # others woken in this TTI: they run first (with none, the zero wait is moot)
            yield env.timeout(0)
        if ttis > 1:
            yield env.timeout(ttis - 1)

    def release(self, tracker, free_from: int) -> None:
        """The holder's burst is over; the front end takes the next burst from TTI ``free_from`` on."""
        if self.holder is not tracker:
            raise RuntimeError("the front end is released by a tracker that does not hold it")
        self.holder = None
        self.free_from = int(free_from)
        self._arm()

    def _arm(self) -> None:
        """Schedule a grant at the first free TTI, if someone waits and none is scheduled."""
        if self.queue and self.holder is None and not self._armed:
            self._armed = True
            wait = max(0, self.free_from - int(self.env.now))
            self.env.timeout(wait).callbacks.append(self._grant)

    def _grant(self, _event) -> None:
        self._armed = False
        if self.holder is not None or not self.queue:
            return
        j = self.scheduler(self.queue, int(self.env.now), self.last_ue)
        tracker, _, _, event = self.queue.pop(j)
        self.holder = tracker
        self.last_ue = tracker.ue.index
        event.succeed()

    def busy_ttis(self, n_tti: int) -> np.ndarray:
        """The TTIs that carry a UL pilot burst (of any UE), as a bool mask of length n_tti."""
        mask = np.zeros(n_tti, dtype=bool)
        for b in self.bursts:
            mask[b.start:b.start + b.ttis] = True
        return mask


class Tracker:
    """The BS's tracker of one UE: the UE's policy, its next scheduled slot and the slot log."""

    def __init__(self, ue, policy, estimator, config, start=None) -> None:
        self.ue, self.policy, self.estimator, self.config = ue, policy, estimator, config
        self.start = start  # None, or the two fixes of a track handed over by another BS (BaseStation.track)
        self.next_slot = 0
        self.due = 0  # the TTI the pending burst is requested for
        self.placed = 0  # the TTI its request was placed: the decision that scheduled it, or an outage's arrival
        self.deadline = 0  # the TTI the current beam's coherence interval expires (Burst)
        self.waiting = False
        self.pending = None  # a beam-failure recovery waiting for the current sweep to finish
        self.process: simpy.Process | None = None
        self.slot_log = SlotLog()
        ue.tracker = self

    def receive(self, request) -> None:
        """A UE request reaches the BS: it cuts the wait for the next slot short, unless that slot is due anyway.

        A beam-failure recovery (NR) is never dropped: one that finds the BS mid-sweep, awaiting a
        report or about to sweep is taken as soon as that sweep's beam serves.
        """
        if self.waiting and self.ue.env.now < self.next_slot:
            request.served = True
            self.process.interrupt("outage")
        elif request.reason == "beam_failure":
            request.served = True
            self.pending = request

    def log(self, k, trigger, out, decision, plan, due=None, fix=None) -> None:
        """One slot-table row: the outcome, the plan, and the decision's report and interval.

        Not the decision's state: a tracker's state may grow with its history (Algorithm 2 keeps
        every measured speed), and the log would keep one copy per slot. ``fix``: the position of an
        initial row that is not the UE's true one (a track handed over by another BS).
        """
        ue = self.ue
        if out is None:  # an initial position: exactly known, or handed over
            estimate = ((float(ue.r[k]), float(ue.phi[k])) if fix is None else (fix.r, fix.phi)) + (0.0, 0.0, np.nan, np.nan)
            grid = (0, 0, 0)
        else:
            estimate = (out.r_hat, out.phi_hat, out.radius, out.air_time, out.scatterer[0], out.scatterer[1])
            grid = (out.n_levels, out.n_points, out.pilots_used)
        report, interval = (None, 0) if decision is None else (decision.report, decision.interval_ttis)
        self.slot_log.append(tti=int(k), trigger=trigger, applied=int(ue.env.now), due=int(k) if due is None else int(due),
                             los=bool(ue.los), estimate=estimate, grid=grid, report=report, interval=interval, plan=plan)


class BaseStation:
    """The BS of a cell: the front end and one tracker process per UE (module docstring)."""

    def __init__(self, env: simpy.Environment, *, scheduler: str = "fifo") -> None:
        self.env = env
        self.front_end = FrontEnd(env, scheduler)
        self.trackers: list[Tracker] = []

    def add(self, ue, policy, estimator, config, start=None) -> Tracker:
        """Serve ``ue`` with ``policy``; starts its tracker process. ``start``: the two fixes of a track
        handed over by another BS instead of the two exactly known positions (:meth:`track`)."""
        tracker = Tracker(ue, policy, estimator, config, start)
        self.trackers.append(tracker)
        tracker.process = self.env.process(self.track(tracker))
        return tracker

    def track(self, t: Tracker):
        """Process: the BS's tracking of one UE (module docstring)."""
        env, ue, policy, cfg = self.env, t.ue, t.policy, t.config
        if not policy.estimates:  # the genie: one decision, a beam that follows the UE
            ue.serve(0, policy.start(None, None).beam)
            t.next_slot = ue.n_tti
            yield env.timeout(0)
            return
        if t.start is not None:
            # a track handed over by another BS (nfsim.sim.multi_bs): the policy starts from its last two fixes,
            # in this BS's frame and at TTIs up to 0; their decision's beam serves TTI 0, and the first sweep,
            # centred on the policy's prediction, comes at TTI 1 (a burst's beam serves from the TTI it ends in)
            first, second = t.start
            decision = policy.start(first, second)
            ue.serve(0, decision.beam)
            t.log(0, "initial", None, decision, None, fix=second)
            state, busy, last, interval = decision.state, 1, 0, 1  # due at TTI 1: on time
            t.placed = 0
        else:
            k0, k1 = 0, cfg.initial_gap_ttis
            ue.serve(k0, FixedFocus(float(ue.r[k0]), float(ue.phi[k0])))
            t.log(k0, "initial", None, None, None)
            t.next_slot = k1
            yield env.timeout(k1)
            decision = policy.start(Fix(float(ue.r[k0]), float(ue.phi[k0]), k0),
                                    Fix(float(ue.r[k1]), float(ue.phi[k1]), k1))
            ue.serve(k1, decision.beam)  # Algorithm 2: the second known position
            t.log(k1, "initial", None, decision, None)
            state, busy, last = decision.state, 1, k1
            interval = decision.interval_ttis
            t.placed = k1
        while True:
            # never in the past: a decision applied after a report delay may have an interval shorter than it
            t.next_slot = max(last + max(interval, busy), int(env.now))
            t.deadline = last + interval
            t.waiting = True
            try:
                if t.pending is not None:  # a recovery declared during the last sweep: now
                    t.pending = None
                    raise simpy.Interrupt("outage")
                yield env.timeout(t.next_slot - env.now)
                trigger = "scheduled"
            except simpy.Interrupt:
                trigger = "outage"
                t.deadline = t.placed = int(env.now)  # an outage request wants its burst now
            t.waiting = False
            if env.now >= ue.n_tti:  # this UE's track ended (a cell runs until its longest one ends)
                return
            due = t.due = t.next_slot = int(env.now)
            grant = self.front_end.request(t, due)
            if grant is not None:  # another UE's burst holds the front end: wait for it
                yield grant
                if env.now >= ue.n_tti:
                    self.front_end.release(t, int(env.now))
                    return
            k = int(env.now)
            t.next_slot = k
            plan = policy.plan(state, k, trigger)
            out, grid = t.estimator(plan, k, ue.los)
            busy = cfg.air_ttis(out.air_time)
            yield from self.front_end.hold(t, k, busy, out.air_time)
            decision = policy.update(state, Estimate(out.r_hat, out.phi_hat, k, trigger, grid, out.beam, out.rsrp),
                                     int(env.now))
            state, interval, last = decision.state, decision.interval_ttis, k
            t.next_slot = k + max(interval, busy)
            t.placed = int(env.now)  # the next burst's request is known from now on (fifo's arrival)
            self.front_end.release(t, k + busy)
            if decision.delay_ttis:  # a report delay (NR): the old beam serves until the new one is known
                yield env.timeout(decision.delay_ttis)
                if env.now >= ue.n_tti:
                    t.log(k, trigger, out, decision, plan, due)
                    return
            ue.serve(int(env.now), decision.beam)
            if trigger == "outage":
                ue.recovering = False  # an NR beam-failure recovery (if one was under way) has completed
            t.log(k, trigger, out, decision, plan, due)
