"""SimPy processes of the TDD link (chapter Fig. "UL_protocol"): frame, UE motion, BS tracker, UE watcher, blockage.

The clock is the TTI index (an integer; ``env.now`` never holds seconds). Processes wake only at
events (an estimation slot, an outage request, a blockage edge, a polyline vertex of the track),
never once per TTI: the per-TTI quantities of the stretch between two events (the exact relative
gain of the current beam at the true positions) are computed by :class:`Link` in one vectorised
call per stretch, and the UE watcher finds the outage instant from those arrays.

Shared state lives in :class:`Link` (the beam segments, the LoS state, the gain cache, the BS's
schedule), created per run and passed to every process.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import simpy

from ..physics import BeamGain, relative_gain

__all__ = ["CountingEnvironment", "Link", "Request", "Frame", "SlotOutcome", "frame_process", "ue_motion",
           "blockage_process", "ue_watcher", "bs_tracker", "genie_tracker"]

# TTIs whose gains the watcher evaluates per vectorised call while it looks for an outage.
_WATCH_CHUNK = 2048


class CountingEnvironment(simpy.Environment):
    """A SimPy environment that counts the events it processes (``n_events``)."""

    def __init__(self) -> None:
        super().__init__(initial_time=0)
        self.n_events = 0

    def step(self) -> None:
        self.n_events += 1
        super().step()


@dataclass
class Request:
    """An estimation request from the UE: noticed at ``detect_tti``, reaches the BS at ``arrive_tti``."""

    detect_tti: int
    arrive_tti: int
    reason: str  # "gain" (below the outage threshold) or "blockage" (LoS blocked)
    served: bool = False


class Link:
    """The state the processes share: true track per TTI, beam segments, LoS, the BS's schedule.

    A *segment* is a stretch of TTIs served by one beam focus, from the TTI the beam is applied
    until the next one. ``gains(a, b)`` evaluates the exact relative gain of the current segment's
    focus at the true positions of TTIs [a, b) in one call and caches it, tagged with the segment,
    so TTIs cut off by a later beam change are recomputed with the right focus at the end.
    """

    def __init__(self, env: simpy.Environment, dma, r: np.ndarray, phi: np.ndarray, *, outage_gain: float) -> None:
        self.env = env
        self.dma = dma
        self.r, self.phi = r, phi
        self.n_tti = r.size
        self.outage_gain = outage_gain
        self.seg_start: list[int] = []
        self.seg_r: list[float] = []
        self.seg_phi: list[float] = []
        self.follow = False  # genie: the focus is the true position in every TTI
        self._beam_plan = None
        self.version = -1
        self.los = True
        self.blocked: list[list[int]] = []  # [start, end) TTIs of each blockage
        self.blockage_requested = -1  # index of the last blockage the UE already reported
        self.changed = env.event()
        self._gain = np.full(self.n_tti, np.nan)
        self._gain_seg = np.full(self.n_tti, -1, dtype=np.int64)
        self.next_slot = 0
        self.bs_waiting = False
        self.bs: simpy.Process | None = None
        self.requests: list[Request] = []
        self.gain_calls = 0

    # -- notifications ---------------------------------------------------------------------
    def _notify(self) -> None:
        event, self.changed = self.changed, self.env.event()
        event.succeed()

    def apply_beam(self, tti: int, r_hat: float, phi_hat: float) -> None:
        """Focus the DL beam on (r_hat, phi_hat) from TTI ``tti`` on (a new segment)."""
        if self.seg_start and tti <= self.seg_start[-1]:
            raise RuntimeError(f"beam segments must start in increasing TTIs ({tti} after {self.seg_start[-1]})")
        self.seg_start.append(int(tti))
        self.seg_r.append(float(r_hat))
        self.seg_phi.append(float(phi_hat))
        self.version += 1
        self._notify()

    def set_los(self, los: bool) -> None:
        """LoS blocked (False) or restored (True) from now on."""
        self.los = bool(los)
        now = int(self.env.now)
        if not los:
            self.blocked.append([now, self.n_tti])
        else:
            self.blocked[-1][1] = now
        self._notify()

    # -- per-TTI quantities of the current segment ---------------------------------------------
    def _beam(self, v: int) -> BeamGain:
        """The fast gain plan of beam segment v (built once per segment)."""
        if self._beam_plan is None or self._beam_plan[0] != v:
            # the focus is an estimate or a true position, already checked: the plan without re-validation
            self._beam_plan = (v, BeamGain._trusted(self.dma, self.seg_r[v], self.seg_phi[v]))
        return self._beam_plan[1]

    def gains(self, a: int, b: int) -> np.ndarray:
        """Exact relative gain G/G_opt of the current beam at the true positions of TTIs [a, b)."""
        v = self.version
        sl = slice(a, b)
        seen = self._gain_seg[sl] == v
        if not seen.any():  # the usual case, a stretch not evaluated with this beam yet: slices only
            self._gain[sl] = self._beam(v)._gains(self.r[sl], self.phi[sl])
            self._gain_seg[sl] = v
            self.gain_calls += 1
        elif not seen.all():
            idx = np.arange(a, b)[~seen]
            self._gain[idx] = self._beam(v)._gains(self.r[idx], self.phi[idx])
            self._gain_seg[idx] = v
            self.gain_calls += 1
        return self._gain[sl]

    def first_outage(self, now: int) -> tuple[int | None, str]:
        """The first TTI >= now, before the BS's next scheduled slot, at which the UE is in outage.

        An outage is a LoS blockage not yet reported (reported once per blockage, at its start) or,
        while the LoS is clear, a relative gain below ``outage_gain``.
        """
        if not self.los:
            if self.blockage_requested != len(self.blocked) - 1:
                return now, "blockage"
            return None, ""
        if self.outage_gain <= 0 or self.follow:
            return None, ""
        horizon = min(self.next_slot, self.n_tti)
        a = now
        while a < horizon:
            b = min(horizon, a + _WATCH_CHUNK)
            below = np.flatnonzero(self.gains(a, b) < self.outage_gain)
            if below.size:
                return a + int(below[0]), "gain"
            a = b
        return None, ""

    def finalise(self) -> dict[str, np.ndarray]:
        """Per-TTI arrays of the whole run: beam focus, gain, LoS (fills what no watcher evaluated)."""
        n = self.n_tti
        k = np.arange(n)
        if self.follow:
            seg = np.zeros(n, dtype=np.int64)
            focus_r, focus_phi = self.r.copy(), self.phi.copy()
        else:
            seg = np.searchsorted(np.asarray(self.seg_start), k, side="right") - 1
            focus_r = np.asarray(self.seg_r)[seg]
            focus_phi = np.asarray(self.seg_phi)[seg]
        stale = self._gain_seg != seg
        if stale.any():
            # every TTI no watcher saw, one fused kernel call per beam segment
            idx = np.flatnonzero(stale)
            if self.follow:  # the genie's focus moves every TTI: the exact reference, point by point
                self._gain[idx] = relative_gain(self.dma, self.r[idx], self.phi[idx], focus_r[idx], focus_phi[idx])
            else:
                cuts = np.flatnonzero(np.diff(seg[idx])) + 1
                for part in np.split(idx, cuts):
                    beam = BeamGain._trusted(self.dma, focus_r[part[0]], focus_phi[part[0]])
                    self._gain[part] = beam._gains(self.r[part], self.phi[part])
            self.gain_calls += 1
        los = np.ones(n, dtype=bool)
        for start, end in self.blocked:
            los[start:end] = False
        return {"focus_r": focus_r, "focus_phi": focus_phi, "gain": self._gain.copy(), "los": los, "segment": seg}


class Frame:
    """TDD frame bookkeeping: which TTIs carry the UL pilot burst (the rest carry DL data)."""

    def __init__(self, env: simpy.Environment, n_tti: int) -> None:
        self.queue = simpy.Store(env)
        self.n_tti = n_tti
        self.bursts: list[tuple[int, int, float]] = []  # (first TTI, TTIs, air time [s])

    def announce(self, tti: int, n_ttis: int, air_time: float):
        """The BS schedules an UL burst of ``n_ttis`` TTIs from ``tti`` (returns the Store put event)."""
        return self.queue.put((int(tti), int(n_ttis), float(air_time)))

    def pilot_mask(self) -> np.ndarray:
        mask = np.zeros(self.n_tti, dtype=bool)
        for start, length, _ in self.bursts:
            mask[start:start + length] = True
        return mask


def frame_process(env: simpy.Environment, frame: Frame):
    """Wakes once per burst announcement and marks those TTIs as UL pilot TTIs."""
    while True:
        burst = yield frame.queue.get()
        frame.bursts.append(burst)


def ue_motion(env: simpy.Environment, ue: dict, leg_ttis: np.ndarray):
    """The UE moves along its track; the process wakes only at the TTIs where a new leg begins.

    Positions at every TTI are a pure function of the track (interpolated in time), so nothing
    needs updating between vertices; ``ue["leg"]`` tells which leg the UE is on.
    """
    for k in leg_ttis:
        yield env.timeout(int(k) - env.now)
        ue["leg"] += 1


def blockage_process(env: simpy.Environment, link: Link, intervals: list[tuple[int, int]]):
    """Blocks and restores the LoS at the given [start, end) TTIs (non-overlapping, sorted)."""
    for start, end in intervals:
        yield env.timeout(start - env.now)
        link.set_los(False)
        yield env.timeout(end - env.now)
        link.set_los(True)


def ue_watcher(env: simpy.Environment, link: Link, delay_ttis: int):
    """The UE watches its DL gain and LoS and requests an estimation when it is in outage.

    Each time the beam or the LoS changes it looks ahead over the current segment (one vectorised
    gain evaluation) for the first outage TTI, sleeps until then, sends the request, and after
    ``delay_ttis`` the request reaches the BS and interrupts its wait, unless a new beam arrived
    meanwhile (then the request is moot and dropped) or the scheduled slot is due anyway.
    """
    while True:
        changed = link.changed
        k_o, reason = link.first_outage(int(env.now))
        if k_o is None:
            yield changed
            continue
        if k_o > env.now:
            yield env.timeout(k_o - env.now) | changed
            if changed.triggered:
                continue  # the beam or the LoS changed first: look again
        version = link.version
        if reason == "blockage":
            link.blockage_requested = len(link.blocked) - 1
        request = Request(int(env.now), int(env.now) + delay_ttis, reason)
        link.requests.append(request)
        while env.now < request.arrive_tti and link.version == version:
            yield env.timeout(request.arrive_tti - env.now) | link.changed
        if link.version != version:
            continue
        if link.bs_waiting and env.now < link.next_slot:
            request.served = True
            link.bs.interrupt("outage")
        while link.version == version:
            yield link.changed


@dataclass
class SlotOutcome:
    """What the engine's estimator returns for one burst."""

    r_hat: float
    phi_hat: float
    n_levels: int
    n_points: int
    pilots_used: int
    air_time: float
    radius: float
    grid_points: np.ndarray
    scatterer: tuple[float, float]


def bs_tracker(env: simpy.Environment, link: Link, frame: Frame, policy, estimate, *, tti_s: float,
               initial_gap: int, burst_ttis, log_slot):
    """The BS: two exactly known initial positions, then scheduled or requested estimation slots.

    Each slot: Alg. 2 steps 2-11 (``estimate`` runs the grid and the hybrid sweep on the UL burst,
    the UE standing still at its position of the burst's first TTI), the burst occupies
    ``burst_ttis`` TTIs, the new DL beam serves from the TTI in which the burst ends, and steps 12-15
    (``policy.update``) schedule the next slot. The wait for it is cut short by an ``Interrupt``
    from the UE's request.
    """
    k0, k1 = 0, initial_gap
    link.apply_beam(k0, link.r[k0], link.phi[k0])
    log_slot(k0, "initial", None, None, None)
    link.next_slot = k1
    yield env.timeout(k1)
    link.apply_beam(k1, link.r[k1], link.phi[k1])
    decision = policy.start((link.r[k0], link.phi[k0], k0), (link.r[k1], link.phi[k1], k1), tti_s)
    log_slot(k1, "initial", None, decision, None)
    state, busy = decision.state, 1
    interval = decision.interval_ttis
    while True:
        link.next_slot = state.tti + max(interval, busy)
        link.bs_waiting = True
        try:
            yield env.timeout(link.next_slot - env.now)
            trigger = "scheduled"
        except simpy.Interrupt:
            trigger = "outage"
        link.bs_waiting = False
        k = int(env.now)
        link.next_slot = k
        outage = trigger == "outage"
        plan = policy.plan(state, outage=outage)
        out = estimate(plan, k, link.los)
        busy = burst_ttis(out.n_levels, out.pilots_used)
        yield frame.announce(k, busy, out.air_time)
        if busy > 1:
            yield env.timeout(busy - 1)
        decision = policy.update(state, out.r_hat, out.phi_hat, k, tti_s, outage=outage)
        state, interval = decision.state, decision.interval_ttis
        link.next_slot = k + max(interval, busy)
        link.apply_beam(int(env.now), out.r_hat, out.phi_hat)
        log_slot(k, trigger, out, decision, plan)


def genie_tracker(env: simpy.Environment, link: Link):
    """The genie BS: its beam follows the true position in every TTI (one event, no pilots)."""
    link.follow = True
    link.apply_beam(0, link.r[0], link.phi[0])
    link.next_slot = link.n_tti
    yield env.timeout(0)
