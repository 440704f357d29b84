"""The user equipment (UE): its track, its LoS and blockages, the DL beam that serves it, its outage requests.

A :class:`UE` is one user's state and its two SimPy processes:

- :meth:`UE.blockages` blocks and restores the LoS at the given TTIs;
- :meth:`UE.watch` watches the DL gain and the LoS and sends an estimation request to the BS
  when the UE is in outage (:class:`Request`).

The clock is the TTI index (an integer). Processes wake only at events, never once per TTI: the
per-TTI quantities of the stretch between two events (the exact relative gain of the current
beam at the true positions) are computed in one vectorised call per stretch, and the watcher
finds the outage instant from those arrays.

The BS serves the UE with beam *segments*: from the TTI a decision is applied on until the next
one, one :class:`nfsim.algorithms.tracking.BeamSchedule` (a fixed focus, a focus moving along a
predicted track, or the true position for the genie). The UE talks to the BS's tracker that
serves it only through ``tracker.next_slot`` (the TTI the BS will estimate next, which bounds
the watcher's look-ahead) and ``tracker.receive(request)`` (the request reaching the BS).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import simpy

from .._validate import NfsimTypeError
from ..algorithms.tracking import BeamSchedule, FixedFocus, FollowTruth, LinearFocus, PlaneWave
from ..physics import BeamGain, FarFieldGain, MovingBeamGain
from ..physics.far_field import plane_wave_vector
from ..physics.fmath import log10 as _log10, pow as _pow

__all__ = ["UE", "Request"]

# TTIs whose gains the watcher evaluates per vectorised call while it looks for an outage.
_WATCH_CHUNK = 2048
# beam plans a UE keeps: at most 32 and ~64 kB of them (a plan holds 8 B an active element: a fixed focus's
# 16 kB with 2000 elements, an SSB beam's 2 kB), so a cell of many UEs stays within its size estimate
_PLANS_KEPT, _PLAN_BYTES_KEPT = 32, 1 << 16


@dataclass
class Request:
    """An estimation request from the UE: noticed at ``detect_tti``, reaches the BS at ``arrive_tti``."""

    detect_tti: int
    arrive_tti: int
    reason: str  # "gain" (below the outage threshold), "blockage" (LoS blocked) or "beam_failure" (NR's BFD)
    served: bool = False


class UE:
    """One user: true positions per TTI, LoS state, beam segments, gain cache and requests (module docstring).

    Parameters
    ----------
    env : simpy.Environment
    index : int
        The UE's number in its cell (0 for a one-UE run).
    dma : DMA
    r, phi : ndarray
        The true polar position at every TTI of the run (float64, one per TTI).
    outage_gain : float
        The UE requests an estimation when its relative gain falls below this (0 disables).
    request_delay_ttis : int
        TTIs between noticing an outage and the request reaching the BS (>= 1).
    """

    def __init__(self, env: simpy.Environment, index: int, dma, r: np.ndarray, phi: np.ndarray, *,
                 outage_gain: float, request_delay_ttis: int) -> None:
        self.env, self.index, self.dma = env, index, dma
        # C-contiguous float64 (a no-op for a track's arrays): the gain cache's slices go to the kernel as views
        self.r, self.phi = np.ascontiguousarray(r, dtype=float), np.ascontiguousarray(phi, dtype=float)
        self.n_tti = r.size
        self.outage_gain = outage_gain
        self.request_delay_ttis = request_delay_ttis
        self.seg_start: list[int] = []
        self.seg_beam: list[BeamSchedule] = []
        self.version = -1
        self.los = True
        self.blocked: list[list[int]] = []  # [start, end) TTIs of each blockage
        self.blockage_requested = -1  # index of the last blockage the UE already reported
        self.changed = env.event()
        self._gain = np.full(self.n_tti, np.nan)
        self._gain_seg = np.full(self.n_tti, -1, dtype=np.int64)
        self.requests: list[Request] = []
        self.tracker = None  # the BS's tracker serving this UE (set by the BaseStation)
        self.recovering = False  # NR: a beam failure was declared and its recovery has not completed
        self._plan = None  # (segment, its plan)
        self._plans: dict = {}  # the plans of recent fixed-focus and plane-wave beams, by value (_keep)
        self._plan_bytes = 0
        self._moving = None
        self.scene = None  # a ray-traced scene's channel (nfsim.sim.scene_link.SceneChannel), set by the engine

    # -- notifications ---------------------------------------------------------------------
    def _notify(self) -> None:
        """Wake whoever waits for a change of beam or LoS. With no one waiting (NR's UE has no watcher) the
        event stays pending and is reused: triggering it would cost a SimPy step that wakes nobody. Every
        waiter yields ``changed`` in the step it reads it, so no one holds an older, stale event."""
        event = self.changed
        if event.callbacks:
            self.changed = self.env.event()
            event.succeed()

    def serve(self, tti: int, beam: BeamSchedule) -> None:
        """The BS serves the UE with ``beam`` from TTI ``tti`` on (a new segment)."""
        if self.seg_start and tti <= self.seg_start[-1]:
            raise RuntimeError(f"beam segments must start in increasing TTIs ({tti} after {self.seg_start[-1]})")
        if not isinstance(beam, BeamSchedule):
            raise NfsimTypeError(f"'beam' must be a BeamSchedule (got {type(beam).__name__})")
        self.seg_start.append(int(tti))
        self.seg_beam.append(beam)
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

    # -- per-TTI gains of a segment ---------------------------------------------------------------
    def _evaluate(self, v: int, idx) -> np.ndarray:
        """Exact relative gains of segment v's beam at the true positions of TTIs ``idx`` (a slice or an array)."""
        beam = self.seg_beam[v]
        r, phi = self.r[idx], self.phi[idx]
        if self.scene is not None:  # the multipath channel of a scene, against its best focused beam
            ttis = np.arange(idx.start, idx.stop) if isinstance(idx, slice) else np.asarray(idx)
            if isinstance(beam, PlaneWave):  # NR's far-field beams: their steering vectors on the active elements
                return self.scene.vector_gains(ttis, plane_wave_vector(self.dma, beam.ux, beam.uz, beam.active))[:, 0]
            if isinstance(beam, FixedFocus):
                r_hat, phi_hat = np.full(ttis.size, beam.r), np.full(ttis.size, beam.phi)
            else:
                r_hat, phi_hat = beam.focus_at(ttis, r, phi)
            return self.scene.gains(ttis, np.broadcast_to(r_hat, ttis.shape), np.broadcast_to(phi_hat, ttis.shape))
        if isinstance(beam, FixedFocus):
            return self._fixed_plan(v).gains(r, phi)
        if isinstance(beam, FollowTruth):  # the focus is the true position: every phase is 0, the gain exactly 1
            return np.ones(np.shape(r))
        if isinstance(beam, PlaneWave):  # a far-field beam (5G NR's codebooks)
            return self._plane_plan(v).gains(r, phi)
        if self._moving is None:
            self._moving = MovingBeamGain(self.dma)
        ttis = np.arange(idx.start, idx.stop) if isinstance(idx, slice) else idx
        r_hat, phi_hat = beam.focus_at(ttis, r, phi)
        return self._moving.gains(r, phi, np.ascontiguousarray(r_hat, dtype=float),
                                  np.ascontiguousarray(phi_hat, dtype=float))

    def _fixed_plan(self, v: int) -> BeamGain:
        """Segment v's plan (a FixedFocus beam; FixedFocus checked its focus)."""
        if self._plan is None or self._plan[0] != v:
            beam = self.seg_beam[v]
            plan = self._plans.get(beam) if type(beam) is FixedFocus else None
            if plan is None:
                plan = self._keep(beam, BeamGain.trusted(self.dma, beam.r, beam.phi))
            self._plan = (v, plan)
        return self._plan[1]

    def _plane_plan(self, v: int) -> FarFieldGain:
        """Segment v's plan (a PlaneWave beam; PlaneWave checked its direction)."""
        if self._plan is None or self._plan[0] != v:
            beam = self.seg_beam[v]
            plan = self._plans.get(beam) if type(beam) is PlaneWave else None
            if plan is None:
                plan = self._keep(beam, FarFieldGain.trusted(self.dma, beam.ux, beam.uz, beam.active))
            self._plan = (v, plan)
        return self._plan[1]

    def _keep(self, beam, plan):
        """Remember a built-in beam's plan by its value: a codebook's beams (NR) serve again and again, and the
        watcher and the closing fill alternate between segments (the same plan, the same numbers)."""
        if type(beam) is FixedFocus or type(beam) is PlaneWave:
            active = getattr(beam, "active", None)
            size = 8 * (active[0] * active[1] if active is not None else self.dma.n_total)
            if len(self._plans) >= _PLANS_KEPT or self._plan_bytes + size > _PLAN_BYTES_KEPT:
                self._plans.clear()
                self._plan_bytes = 0
            self._plans[beam] = plan
            self._plan_bytes += size
        return plan

    def _write(self, v: int, a: int, e: int) -> None:
        """Segment v's gains over [a, e) into the cache: a fixed or a plane-wave beam's kernel writing into
        the cache's slice (no index arrays, copies or checks), the other beams through ``_evaluate``."""
        beam = self.seg_beam[v]
        if self.scene is not None:
            self._gain[a:e] = self._evaluate(v, slice(a, e))
        elif isinstance(beam, FixedFocus):
            self._fixed_plan(v).gains_into(self.r[a:e], self.phi[a:e], self._gain[a:e])
        elif isinstance(beam, PlaneWave):
            self._plane_plan(v).gains_into(self.r[a:e], self.phi[a:e], self._gain[a:e])
        elif type(beam) is LinearFocus:
            # a predicted track's foci are finite with r_hat > 0 by construction: the kernel writes into
            # the cache's slice, without the checks a user's schedule gets (~10 us a segment)
            if self._moving is None:
                self._moving = MovingBeamGain(self.dma)
            r_hat, phi_hat = beam.focus_at(np.arange(a, e))
            self._moving.gains_into(self.r[a:e], self.phi[a:e], r_hat, phi_hat, self._gain[a:e])
        else:
            self._gain[a:e] = self._evaluate(v, slice(a, e))
        self._gain_seg[a:e] = v

    def _fill(self, v: int, a: int, b: int, threshold: float = -np.inf, chunk: int = _WATCH_CHUNK) -> int:
        """Segment v's beam, ``chunk`` TTIs at a time over [a, b): the gains not yet evaluated with it,
        cached, then the first TTI whose gain is below ``threshold`` (-1 for none).

        A chunk of a built-in beam (fixed focus, plane wave, linear track) is one compiled call
        (:func:`~nfsim.physics.beam_gain.watch_kernel`); other schedules go through :meth:`_evaluate`.
        """
        gain, stamp = self._gain, self._gain_seg
        if b - a == 1:  # one TTI (a slot every TTI, NR's indications): no masks
            if stamp[a] != v:
                self._write(v, a, b)
            return a if gain[a] < threshold else -1
        beam = self.seg_beam[v]
        kind = type(beam)
        if (kind is FixedFocus or kind is PlaneWave or kind is LinearFocus) and self.scene is None:
            # the built-in beams: one compiled call a chunk evaluates what is new, stamps it and scans it
            plan = self._fixed_plan(v) if kind is FixedFocus else self._plane_plan(v) if kind is PlaneWave else None
            if plan is None and self._moving is None:
                self._moving = MovingBeamGain(self.dma)
            while a < b:
                e = min(b, a + chunk)
                if plan is None:
                    r_hat, phi_hat = beam.focus_at(np.arange(a, e))
                    k = self._moving.watch_into(self.r, self.phi, a, e, r_hat, phi_hat, gain, stamp, v, threshold)
                else:
                    k = plan.watch_into(self.r, self.phi, a, e, gain, stamp, v, threshold)
                if k >= 0:
                    return k
                a = e
            return -1
        while a < b:
            e = min(b, a + chunk)
            seen = stamp[a:e] == v
            if not seen.any():
                self._write(v, a, e)
            elif not seen.all():
                idx = np.flatnonzero(~seen) + a
                gain[idx] = self._evaluate(v, idx)
                stamp[idx] = v
            if threshold > -np.inf:
                below = gain[a:e] < threshold
                j = int(below.argmax())
                if below[j]:
                    return a + j
            a = e
        return -1

    def gains(self, a: int, b: int) -> np.ndarray:
        """Exact relative gain G/G_opt of the current beam at the true positions of TTIs [a, b), cached."""
        self._fill(self.version, a, b, chunk=max(1, b - a))  # one stretch, one call
        return self._gain[a:b]

    def gain_at(self, k: int) -> float:
        """``float(gains(k, k + 1)[0])``: the current beam's gain in one TTI (NR's beam-failure indications)."""
        self._fill(self.version, k, k + 1)
        return float(self._gain[k])

    def first_outage(self, now: int) -> tuple[int | None, str]:
        """The first TTI >= now, before the BS's next scheduled slot, at which the UE is in outage.

        An outage is a LoS blockage not yet reported (reported once per blockage, at its start) or,
        while the LoS is clear, a relative gain below ``outage_gain``.
        """
        if not self.los:
            if self.blockage_requested != len(self.blocked) - 1:
                return now, "blockage"
            return None, ""
        if self.outage_gain <= 0 or isinstance(self.seg_beam[self.version], FollowTruth):
            return None, ""
        k = self._fill(self.version, now, min(self.tracker.next_slot, self.n_tti), self.outage_gain)
        return (k, "gain") if k >= 0 else (None, "")

    def finalise(self) -> dict[str, np.ndarray]:
        """Per-TTI arrays of the whole run: beam focus, gain, LoS, segment (fills what no watcher evaluated)."""
        n = self.n_tti
        k = np.arange(n)
        seg = np.searchsorted(np.asarray(self.seg_start), k, side="right") - 1
        fixed = [isinstance(b, FixedFocus) for b in self.seg_beam]
        focus_r = np.asarray([b.r if f else np.nan for b, f in zip(self.seg_beam, fixed)])[seg]
        focus_phi = np.asarray([b.phi if f else np.nan for b, f in zip(self.seg_beam, fixed)])[seg]
        bounds = list(self.seg_start) + [n]
        for v, is_fixed in enumerate(fixed):
            if not is_fixed and bounds[v] < bounds[v + 1]:
                sl = slice(bounds[v], bounds[v + 1])
                focus_r[sl], focus_phi[sl] = self.seg_beam[v].focus_at(k[sl], self.r[sl], self.phi[sl])
        for v, is_fixed in enumerate(fixed):
            if is_fixed and bounds[v] < bounds[v + 1]:  # what no watcher saw, on the cache's slices
                self._fill(v, bounds[v], bounds[v + 1])
        stale = self._gain_seg != seg
        if stale.any():
            # every TTI no watcher saw, one kernel call per beam segment
            idx = np.flatnonzero(stale)
            cuts = np.flatnonzero(np.diff(seg[idx])) + 1
            for part in np.split(idx, cuts):
                self._gain[part] = self._evaluate(int(seg[part[0]]), part)
        los = np.ones(n, dtype=bool)
        for start, end in self.blocked:
            los[start:end] = False
        # TTIs in which a moving beam is refocused within its segment (one analog reconfiguration each)
        refocus = np.zeros(n, dtype=bool)
        for v, is_fixed in enumerate(fixed):
            if not is_fixed:
                refocus[self.seg_beam[v].refocus_ttis(bounds[v], bounds[v + 1])] = True
        out = {"focus_r": focus_r, "focus_phi": focus_phi, "gain": self._gain.copy(), "los": los, "segment": seg,
               "refocus": refocus}
        if self.scene is not None:
            out["channel_power"] = self.scene.channel_power()
        return out

    # -- processes ----------------------------------------------------------------------------------
    def blockages(self, intervals: list[tuple[int, int]]):
        """Process: blocks and restores the LoS at the given [start, end) TTIs (non-overlapping, sorted)."""
        env = self.env
        for start, end in intervals:
            yield env.timeout(start - env.now)
            self.set_los(False)
            yield env.timeout(end - env.now)
            self.set_los(True)

    def detect_beam_failure(self, spec, snr_base_db: np.ndarray, blockage_loss_db: float):
        """Process: NR beam-failure detection (TS 38.213 Sec. 6, TS 38.321 Sec. 5.17) instead of :meth:`watch`.

        At TTIs P/2, 3P/2, ... (P = ``spec.period_ttis``: the Q_out,LR indications) the serving beam's DL
        SNR (``snr_base_db`` plus the beam's exact relative gain and, LoS blocked, the blockage loss)
        is compared with ``spec.q_out_snr_db``: below is a beam-failure instance, BFI_COUNTER + 1 and
        the detection timer restarts. An indication more than ``spec.timer_periods`` periods after
        the last instance finds the timer expired: BFI_COUNTER = 0 first. At ``spec.max_count`` the
        UE declares beam failure: a request (reason "beam_failure") reaches the BS in the same TTI,
        and no instance counts until the recovery's beam serves (``recovering``), when the counter
        restarts from 0. A failure declared while the BS sweeps or awaits a report is recovered as
        soon as that sweep's beam serves (:meth:`Tracker.receive`).
        """
        env = self.env
        period = spec.period_ttis
        timer = spec.timer_periods * period
        blocked = _pow(10.0, -blockage_loss_db / 10.0)
        counter, last = 0, None
        # half a period after the periodic RS occasions (the BS's sweeps at multiples of P): the
        # indication follows the UE's measurement of its BFD-RS
        k = max(1, period // 2)
        while k < self.n_tti:
            yield env.timeout(k - env.now)
            if self.recovering:  # a recovery is under way: no instance counts until it completes
                k += period
                continue
            if last is not None and k - last > timer:
                counter = 0
            if self.scene is None:
                g = self.gain_at(k) * (1.0 if self.los else blocked)
            else:  # a scene: the channel's own power, no blockage loss
                g = self.gain_at(k) * self.scene.power_at(k)
            if snr_base_db[k] + 10.0 * _log10(max(g, 1e-30)) < spec.q_out_snr_db:
                counter, last = counter + 1, k
                if counter >= spec.max_count:  # counting resumes from 0 once the recovery completes
                    counter, last = 0, None
                    self.recovering = True
                    request = Request(k, k, "beam_failure")
                    self.requests.append(request)
                    self.tracker.receive(request)
            k += period

    def watch(self):
        """Process: the UE watches its DL gain and LoS and requests an estimation when it is in outage.

        Each time the beam or the LoS changes it looks ahead over the current segment (one vectorised
        gain evaluation) for the first outage TTI, sleeps until then, sends the request, and after
        ``request_delay_ttis`` the request reaches the BS, unless a new beam arrived meanwhile (then
        the request is moot and dropped). The BS decides whether it cuts its wait short.
        """
        env = self.env
        while True:
            changed = self.changed
            k_o, reason = self.first_outage(int(env.now))
            if k_o is None:
                yield changed
                continue
            if k_o > env.now:
                yield env.timeout(k_o - env.now) | changed
                if changed.triggered:
                    continue  # the beam or the LoS changed first: look again
            version = self.version
            if reason == "blockage":
                self.blockage_requested = len(self.blocked) - 1
            request = Request(int(env.now), int(env.now) + self.request_delay_ttis, reason)
            self.requests.append(request)
            while env.now < request.arrive_tti and self.version == version:
                yield env.timeout(request.arrive_tti - env.now) | self.changed
            if self.version != version:
                continue
            self.tracker.receive(request)
            while self.version == version:
                yield self.changed
