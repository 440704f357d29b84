"""Recordings of simulated runs behind one small protocol: a Rerun ``.rrd`` file, in memory, or none.

A recorder has one method, ``record(run)``, called with a finished :class:`nfsim.sim.RunResult`.
Everything is logged from the run's tables in columns (``send_columns``), so a run of thousands
of TTIs costs a few calls, not one per TTI.

What a recording holds (timelines ``tti``, a sequence, and ``time``, a duration in seconds)
    world/array           static: the DMA's element positions (Points3D)
    world/track           static: the true track in the UE plane z = 0 (LineStrips3D)
    world/ue              the UE's true position, one per TTI (Points3D)
    world/beam            the DL beam focus, one per beam change (Points3D; per TTI for a moving focus)
    world/grid            the search grid of each estimation slot (Points3D, one batch per slot)
    world/search_circle   the search circle C(p_hat, c_hat) each slot's plan searched (LineStrips3D)
    world/predicted_track the track a motion-model scheme predicts after each slot, up to its next sweep,
                          and world/covariance the 3-sigma ellipse of its position estimate there
                          (LineStrips3D; only for a scheme that reports filter_* and cov_* values)
    metrics/gain          relative gain G/G_opt, one per TTI (Scalars)
    metrics/kappa         the QoS threshold kappa (Scalars, first and last TTI)
    metrics/snr_db        DL SNR [dB], one per TTI (Scalars)
    metrics/t_c_ms        T_c scheduled after each slot [ms] (Scalars)
    events                estimation slots, UE requests and blockage edges (TextLog)
plus a saved default blueprint: the 3D scene (seen from above and behind the array, the UE, beam
focus and grid points drawn in screen points so they show at any range) beside the gain / SNR /
T_c time series (each in a fixed colour), above the event log across the full width.

A cell of several UEs (``RerunRecorder.record_cell``, a :class:`nfsim.sim.CellResult`) logs each
UE's entities under ``world/ue<u>/...``, ``metrics/ue<u>/...`` and ``events/ue<u>`` (the array
once, each UE in its own colour), plus the front end's occupancy:
    frontend/holder       the UE whose burst holds the front end, -1 while it is free (Scalars, a step per burst)
    frontend/bursts       one line per burst: whose, when, its wait and its lateness (TextLog)
and a blueprint with the scene, every UE's gain, the occupancy and the events.

A UE crossing several sites (``RerunRecorder.record_multi_bs``, a :class:`nfsim.sim.MultiBSResult`) logs
in the world frame: ``world/site<i>/array`` (each site's array, a colour each), ``world/track``,
``world/ue``, ``world/link`` (a line from the serving site to the UE, every 20 TTIs and at each change;
none while interrupted), ``world/beam`` (the serving beam's focus), ``metrics/gain``, ``metrics/snr_db``,
``metrics/best_snr_db`` (the best site's with its best beam), ``metrics/serving`` (the site, -1 without
a link) and ``events`` (each handover, failure and radio link failure).

Rerun is imported only here, and only when a :class:`RerunRecorder` records: saving to a file
opens no socket. (The ``rerun`` viewer CLI sends analytics unless the environment sets ``CI``.)
This module imports nothing of nfsim: it reads a run's tables by their column names, so the
simulator can hand any finished run to any recorder.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Recorder", "NullRecorder", "MemoryRecorder", "RerunRecorder", "ENTITIES", "FILTER_ENTITIES",
           "CELL_ENTITIES", "MULTI_BS_ENTITIES", "ue_entity"]

ENTITIES = (
    "world/array", "world/track", "world/ue", "world/beam", "world/grid", "world/search_circle",
    "world/predicted_track", "world/covariance",
    "metrics/gain", "metrics/kappa", "metrics/snr_db", "metrics/t_c_ms", "events",
)
FILTER_ENTITIES = ("world/predicted_track", "world/covariance")  # only a scheme with a motion model has them
CELL_ENTITIES = ("frontend/holder", "frontend/bursts")

# a colour per UE of a cell (tab10), so tracks, positions and beams of one UE match
_PALETTE = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
            (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def ue_entity(entity: str, u: int) -> str:
    """Where UE ``u`` of a cell logs ``entity`` (world/ue3/track, metrics/ue3/gain, events/ue3)."""
    head, _, tail = entity.partition("/")
    return f"{head}/ue{u}" + (f"/{tail}" if tail else "")


class _UESink:
    """A sink that logs one UE of a cell: its entities renamed (:func:`ue_entity`), its colour, the array once."""

    _OWN_COLOUR = ("world/track", "world/ue", "world/beam")

    def __init__(self, sink, u: int) -> None:
        self.sink, self.u = sink, u
        self.colour = _PALETTE[u % len(_PALETTE)]

    def static_points(self, entity, positions, **kw):
        if entity == "world/array":
            if self.u == 0:
                self.sink.static_points(entity, positions, **kw)
            return
        self.sink.static_points(ue_entity(entity, self.u), positions, **kw)

    def static_strip(self, entity, points, **kw):
        if entity in self._OWN_COLOUR:
            kw["color"] = self.colour
        self.sink.static_strip(ue_entity(entity, self.u), points, **kw)

    def points(self, entity, ttis, tti_s, positions, lengths=None, **kw):
        if entity in self._OWN_COLOUR:
            kw["color"] = self.colour
        self.sink.points(ue_entity(entity, self.u), ttis, tti_s, positions, lengths=lengths, **kw)

    def strips(self, entity, ttis, tti_s, strips, **kw):
        self.sink.strips(ue_entity(entity, self.u), ttis, tti_s, strips, **kw)

    def scalars(self, entity, ttis, tti_s, values):
        if entity == "metrics/kappa" and self.u:
            return  # one kappa line for the cell
        self.sink.scalars(entity if entity == "metrics/kappa" else ue_entity(entity, self.u), ttis, tti_s, values)

    def texts(self, entity, ttis, tti_s, texts, levels):
        self.sink.texts(ue_entity(entity, self.u), ttis, tti_s, texts, levels)


def _log_cell(cell, sink) -> None:
    """Every UE of a cell (its own entities) and the front end's occupancy (module docstring)."""
    for u, run in enumerate(cell.runs):
        _log_run(run, _UESink(sink, u))
    b = cell.burst_columns
    tti_s = cell.config.link.tti
    if cell.ldma_columns is not None:  # LDMA: each UE's SINR under the serving multi-user design
        c = cell.ldma_columns
        for u in range(len(cell.runs)):
            mine = c["ue"] == u
            sink.scalars(f"metrics/ue{u}/sinr_db", c["tti"][mine], tti_s, c["sinr_db"][mine])
    if len(b["start"]):
        order = np.argsort(b["start"], kind="stable")
        start, ttis, ue = b["start"][order], b["ttis"][order], b["ue"][order]
        # a step: the holder from each burst's first TTI, -1 from its end unless the next burst starts there
        at = np.concatenate([start, start + ttis])
        value = np.concatenate([ue, np.full(len(ue), -1)])
        keep = np.ones(len(at), dtype=bool)
        keep[len(ue):] = ~np.isin(start + ttis, start)
        idx = np.argsort(at[keep], kind="stable")
        sink.scalars("frontend/holder", at[keep][idx], tti_s, value[keep][idx].astype(float))
        lines = [f"UE {u} burst TTIs {s}-{s + n - 1}, waited {q} TTIs, {'late by ' + str(d) + ' TTIs' if d else 'on time'}"
                 for u, s, n, q, d in zip(ue, start, ttis, b["queue_ttis"][order], b["lateness_ttis"][order])]
        levels = ["WARN" if d else "INFO" for d in b["lateness_ttis"][order]]
        sink.texts("frontend/bursts", start, tti_s, lines, levels)


MULTI_BS_ENTITIES = ("world/site<i>/array", "world/track", "world/ue", "world/link", "world/beam",
                     "metrics/gain", "metrics/snr_db", "metrics/best_snr_db", "metrics/serving", "events")
_LINK_EVERY = 20  # TTIs between two drawings of the serving link (a line from the site to the UE)


def _log_multi_bs(result, sink) -> None:
    """A UE crossing several sites (module docstring): every site's array in the world frame in its colour, the
    track, the UE and the serving link in the serving site's colour (grey while it has none), the serving
    beam's focus, the gain / SNR / serving-site series and the handover events."""
    dep = result.config.deployment
    tti_s = result.config.link.tti
    t = result.tti
    k = np.asarray(t["tti"])
    x, y = np.asarray(t["x_m"], dtype=float), np.asarray(t["y_m"], dtype=float)
    serving = np.asarray(t["serving"])
    grey = (150, 150, 150)
    colours = np.array([_PALETTE[i % len(_PALETTE)] for i in range(len(dep.sites))] + [grey], dtype=np.uint8)
    for i, site in enumerate(dep.sites):
        e = np.asarray(site.dma.element_positions, dtype=float)
        wx, wy = site.to_world(e[:, 0], e[:, 1])
        sink.static_points(f"world/site{i}/array", np.column_stack([wx, wy, e[:, 2]]), radius=0.01,
                           color=tuple(int(c) for c in colours[i]))
    track = np.column_stack([x, y, np.zeros(x.size)])
    sink.static_strip("world/track", track, color=(90, 160, 255))
    sink.points("world/ue", k, tti_s, track, radius=0.08, color=(40, 200, 80))
    # the serving link every _LINK_EVERY TTIs and at each change of site: a line from the site to the UE
    change = np.flatnonzero(np.r_[True, serving[1:] != serving[:-1]])
    at = np.union1d(np.arange(0, k.size, _LINK_EVERY), change)
    strips = []
    for j in at:
        s = int(serving[j])
        if s < 0:
            strips.append(np.zeros((0, 3)))
        else:
            strips.append(np.array([[dep.sites[s].x, dep.sites[s].y, 0.0], [x[j], y[j], 0.0]]))
    sink.strips("world/link", k[at], tti_s, strips, color=(40, 200, 80))
    # the serving beam's focus in the world frame, at each change
    foci, when = [], []
    for seg, segment in enumerate(result.segments):
        rows = np.flatnonzero(np.asarray(t["segment"]) == seg)
        if rows.size == 0:
            continue
        fr, fp = np.asarray(segment["tti"]["focus_r_m"]), np.asarray(segment["tti"]["focus_phi_rad"])
        starts = np.flatnonzero(np.r_[True, (fr[1:] != fr[:-1]) | (fp[1:] != fp[:-1])])
        starts = starts[np.isfinite(fr[starts])]
        site = dep.sites[int(serving[rows[0]])]
        fx, fy = site.from_polar(fr[starts], fp[starts]) if starts.size else (np.zeros(0), np.zeros(0))
        foci.append(np.column_stack([fx, fy, np.zeros(starts.size)]))
        when.append(rows[0] + starts)
    if foci:
        sink.points("world/beam", k[np.concatenate(when)], tti_s, np.concatenate(foci), radius=0.1,
                    color=(255, 80, 60))
    sink.scalars("metrics/gain", k, tti_s, np.asarray(t["gain"], dtype=float))
    snr = np.asarray(t["snr_db"], dtype=float)
    linked = np.isfinite(snr)
    sink.scalars("metrics/snr_db", k[linked], tti_s, snr[linked])
    sink.scalars("metrics/best_snr_db", k, tti_s, np.asarray(t["best_snr_db"], dtype=float))
    # the serving site as a step: its value at each drawing of the link and on both sides of each change
    steps = np.union1d(at, np.maximum(change - 1, 0))
    sink.scalars("metrics/serving", k[steps], tti_s, serving[steps].astype(float))
    ev = result.events
    lines = [f"{kind}: site {src} -> {'site ' + str(dst)}, link again at TTI {res}"
             + (" (ping-pong)" if pp else "")
             for kind, src, dst, res, pp in zip(ev["kind"], ev["source"], ev["target"], ev["resumes_tti"], ev["ping_pong"])]
    levels = ["INFO" if kind == "handover" and not pp else "WARN" for kind, pp in zip(ev["kind"], ev["ping_pong"])]
    if lines:
        sink.texts("events", np.asarray(ev["tti"]), tti_s, lines, levels)


@runtime_checkable
class Recorder(Protocol):
    """Anything that can record a finished run."""

    def record(self, run) -> None:  # pragma: no cover - protocol
        ...


class NullRecorder:
    """Records nothing."""

    def record(self, run) -> None:
        return None


def _xyz(r, phi) -> np.ndarray:
    r, phi = np.asarray(r, dtype=float), np.asarray(phi, dtype=float)
    return np.stack([r * np.cos(phi), r * np.sin(phi), np.zeros_like(r)], axis=-1)


def _circle(r_hat, phi_hat, radius, n=64) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n)
    xc, yc = r_hat * np.cos(phi_hat), r_hat * np.sin(phi_hat)
    return np.stack([xc + radius * np.cos(a), yc + radius * np.sin(a), np.zeros(n)], axis=1)


def _log_run(run, sink) -> None:
    """Everything a recording holds (module docstring), through a sink with a few column methods."""
    cfg = run.config
    tti = run.tti
    k = tti.tti.to_numpy()
    tti_s = cfg.tti
    sink.static_points("world/array", cfg.dma.element_positions, radius=0.002, color=(120, 120, 120))
    track = np.column_stack([tti.x_m.to_numpy(), tti.y_m.to_numpy(), np.zeros(len(tti))])
    sink.static_strip("world/track", track, color=(90, 160, 255))
    sink.points("world/ue", k, tti_s, track, radius=0.05, color=(40, 200, 80))

    seg = tti.segment.to_numpy()
    fr, fp = tti.focus_r_m.to_numpy(), tti.focus_phi_rad.to_numpy()
    # a new segment, or a focus that moves within one (the genie, a beam steered along a track)
    starts = np.flatnonzero(np.r_[True, (seg[1:] != seg[:-1]) | (fr[1:] != fr[:-1]) | (fp[1:] != fp[:-1])])
    focus = _xyz(fr[starts], fp[starts])
    sink.points("world/beam", k[starts], tti_s, focus, radius=0.07, color=(255, 80, 60))

    slots = run.slots
    est = slots[slots.trigger != "initial"] if len(slots) else slots
    if len(est):
        grids = [np.asarray(g) for g in run.grids]
        lengths = [len(g) for g in grids]
        pts = _xyz(*np.concatenate(grids).T) if sum(lengths) else np.zeros((0, 3))
        sink.points("world/grid", est.tti.to_numpy(), tti_s, pts, lengths=lengths, radius=0.01,
                    color=(250, 200, 40))
        # the circle each slot's plan searched (its centre and the radius swept)
        circles = [_circle(r, p, c) for r, p, c in zip(est.centre_r_m, est.centre_phi_rad, est.radius_m)]
        sink.strips("world/search_circle", est.tti.to_numpy(), tti_s, circles, color=(250, 200, 40))

    if len(slots) and {"filter_x_m", "cov_xx_m2"} <= set(slots.columns):
        tracks, ellipses, at = _predictions(slots, tti_s)
        if at.size:
            sink.strips("world/predicted_track", at, tti_s, tracks, color=(230, 60, 200))
            sink.strips("world/covariance", at, tti_s, ellipses, color=(230, 60, 200))

    sink.scalars("metrics/gain", k, tti_s, tti.gain.to_numpy())
    sink.scalars("metrics/kappa", np.array([k[0], k[-1]]), tti_s, np.array([cfg.kappa, cfg.kappa]))
    sink.scalars("metrics/snr_db", k, tti_s, tti.snr_db.to_numpy())
    timed = slots[np.isfinite(slots.t_c_s.to_numpy(dtype=float))] if len(slots) else slots
    if len(timed):
        sink.scalars("metrics/t_c_ms", timed.tti.to_numpy(), tti_s, 1e3 * timed.t_c_s.to_numpy(dtype=float))

    events = []
    for row in slots.itertuples(index=False):
        text = (f"slot {row.slot} [{row.trigger}] estimate r={row.r_hat_m:.3f} m phi={row.phi_hat_rad:.4f} rad, "
                f"error {row.position_error_m:.3f} m, S_r={row.S_r}, points={row.points}, pilots={row.pilots_used}")
        if np.isfinite(row.t_c_s):
            text += f", T_c={1e3 * row.t_c_s:.2f} ms, u_hat={row.u_hat_mps:.2f} m/s"
        events.append((row.tti, text, "WARN" if row.trigger == "outage" else "INFO"))
    for q in run.requests.itertuples(index=False):
        events.append((q.detect_tti, f"UE request ({q.reason}), reaches the BS at TTI {q.arrive_tti}"
                       + ("" if q.served else " (moot: dropped)"), "WARN"))
    los = tti.los.to_numpy()
    for edge in np.flatnonzero(los[1:] != los[:-1]) + 1:
        events.append((int(k[edge]), "LoS blocked" if not los[edge] else "LoS restored", "WARN"))
    events.sort(key=lambda e: e[0])
    if events:
        sink.texts("events", np.array([e[0] for e in events]), tti_s, [e[1] for e in events],
                   [e[2] for e in events])


def _ellipse(x, y, cxx, cxy, cyy, scale=3.0, n=48) -> np.ndarray:
    """The ``scale``-sigma ellipse of a 2-D covariance around (x, y), as a closed strip at z = 0."""
    vals, vecs = np.linalg.eigh(np.array([[cxx, cxy], [cxy, cyy]]))
    a = np.linspace(0.0, 2 * np.pi, n)
    unit = np.stack([np.cos(a), np.sin(a)])
    pts = (vecs * (scale * np.sqrt(np.maximum(vals, 0.0)))) @ unit
    return np.stack([x + pts[0], y + pts[1], np.zeros(n)], axis=1)


def _predictions(slots, tti_s):
    """Per slot with a filter estimate: the predicted straight track up to the next sweep and the 3-sigma ellipse."""
    cols = {c: slots[c].to_numpy(dtype=float) for c in ("filter_tti", "filter_x_m", "filter_y_m", "filter_vx_mps",
                                                         "filter_vy_mps", "cov_xx_m2", "cov_xy_m2", "cov_yy_m2",
                                                         "interval_ttis")}
    keep = np.flatnonzero(np.isfinite(cols["filter_x_m"]) & np.isfinite(cols["cov_xx_m2"]))
    tracks, ellipses = [], []
    at = slots.tti.to_numpy()[keep]
    for j in keep:
        x, y, vx, vy = (cols[c][j] for c in ("filter_x_m", "filter_y_m", "filter_vx_mps", "filter_vy_mps"))
        ahead = np.linspace(0.0, max(cols["interval_ttis"][j], 1.0) * tti_s, 16)
        tracks.append(np.stack([x + vx * ahead, y + vy * ahead, np.zeros_like(ahead)], axis=1))
        ellipses.append(_ellipse(x, y, cols["cov_xx_m2"][j], cols["cov_xy_m2"][j], cols["cov_yy_m2"][j]))
    return tracks, ellipses, at


class MemoryRecorder:
    """Keeps what a recording would hold, in memory: ``entities[name]`` is a dict of arrays.

    Each entry has ``kind`` and, for time-varying entities, ``tti`` (one index per row) and the
    row payload (``positions`` with ``lengths``, ``values`` or ``texts``). ``runs`` lists the runs.
    """

    def __init__(self) -> None:
        self.entities: dict[str, dict] = {}
        self.runs: list = []

    def record(self, run) -> None:
        self.runs.append(run)
        self.entities = {}
        _log_run(run, self)

    def record_cell(self, cell) -> None:
        self.runs.append(cell)
        self.entities = {}
        _log_cell(cell, self)

    # the sink interface -------------------------------------------------------------------
    def static_points(self, entity, positions, **_):
        self.entities[entity] = dict(kind="points", static=True, positions=np.asarray(positions))

    def static_strip(self, entity, points, **_):
        self.entities[entity] = dict(kind="strip", static=True, positions=np.asarray(points))

    def points(self, entity, ttis, tti_s, positions, lengths=None, **_):
        ttis = np.asarray(ttis)
        lengths = np.ones(ttis.size, dtype=int) if lengths is None else np.asarray(lengths)
        self.entities[entity] = dict(kind="points", static=False, tti=ttis, positions=np.asarray(positions),
                                     lengths=lengths)

    def strips(self, entity, ttis, tti_s, strips, **_):
        self.entities[entity] = dict(kind="strips", static=False, tti=np.asarray(ttis), strips=list(strips))

    def scalars(self, entity, ttis, tti_s, values):
        self.entities[entity] = dict(kind="scalars", static=False, tti=np.asarray(ttis), values=np.asarray(values))

    def texts(self, entity, ttis, tti_s, texts, levels):
        self.entities[entity] = dict(kind="texts", static=False, tti=np.asarray(ttis), texts=list(texts),
                                     levels=list(levels))


class RerunRecorder:
    """Writes a run to a Rerun ``.rrd`` file (headless), with a default blueprint saved in it.

    Parameters
    ----------
    path : str or Path
        The ``.rrd`` file to write (overwritten once the recording is complete: it is written to a
        temporary file in the same folder first, so the path never holds a half-written recording).
    application_id : str
        Rerun application id (the viewer groups recordings by it).
    """

    def __init__(self, path, *, application_id: str = "nfsim") -> None:
        self.path = Path(path)
        self.application_id = application_id

    def record_cell(self, cell) -> None:
        """Write a cell of several UEs (a :class:`nfsim.sim.CellResult`; module docstring)."""
        import rerun as rr

        s = cell.summary
        rec = rr.RecordingStream(self.application_id,
                                 recording_id=f"cell-{s['n_users']}-{s['scheduler']}-seed_{cell.seed}")
        self._write(rr, rec, _cell_blueprint(s["n_users"], cell.ldma_columns is not None), lambda: _log_cell(cell, self))

    def record_multi_bs(self, result) -> None:
        """Write a UE's run across several sites (a :class:`nfsim.sim.MultiBSResult`; module docstring)."""
        import rerun as rr

        s = result.summary
        rec = rr.RecordingStream(self.application_id,
                                 recording_id=f"multi_bs-{s['n_sites']}-{s['scheme']}-{s['handover']}-seed_{s['seed']}")
        self._write(rr, rec, _multi_bs_blueprint(len(result.config.deployment), result),
                    lambda: _log_multi_bs(result, self))

    def record(self, run) -> None:
        import rerun as rr

        s = run.summary
        rec = rr.RecordingStream(self.application_id,
                                 recording_id=f"{s['scheme']}-r0_{s['r0_m']:g}-seed_{s['seed']}")
        self._write(rr, rec, _blueprint(run), lambda: _log_run(run, self))

    def _write(self, rr, rec, blueprint, log) -> None:
        """Log into a temporary file beside the target and rename it there once complete: the path never holds
        a half-written recording (an error or Ctrl-C leaves it as it was). Raises OSError if it cannot write."""
        tmp = self.path.with_name(f".tmp-{self.path.name}-{os.getpid()}")
        try:
            try:
                rec.save(tmp, default_blueprint=blueprint)
            except RuntimeError as exc:  # rerun's "Failed to create file: ..."
                raise OSError(f"cannot write the recording {self.path}: {exc}") from None
            self._rec, self._rr = rec, rr
            try:
                log()
                rec.flush()
            finally:
                rec.disconnect()
                self._rec = self._rr = None
            os.replace(tmp, self.path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    # the sink interface -------------------------------------------------------------------
    def _index(self, ttis, tti_s):
        rr = self._rr
        ttis = np.asarray(ttis, dtype=np.int64)
        return [rr.TimeColumn("tti", sequence=ttis), rr.TimeColumn("time", duration=ttis * tti_s)]

    def static_points(self, entity, positions, *, radius, color):
        self._rec.log(entity, self._rr.Points3D(positions, radii=radius, colors=color), static=True)

    def static_strip(self, entity, points, *, color):
        self._rec.log(entity, self._rr.LineStrips3D([points], colors=color), static=True)

    def points(self, entity, ttis, tti_s, positions, lengths=None, *, radius, color):
        rr = self._rr
        positions = np.asarray(positions, dtype=np.float32)
        n = len(positions)
        cols = rr.Points3D.columns(positions=positions, radii=np.full(n, radius, dtype=np.float32),
                                   colors=np.tile(np.asarray(color, dtype=np.uint8), (n, 1)))
        if lengths is not None:
            cols = cols.partition(lengths)
        self._rec.send_columns(entity, indexes=self._index(ttis, tti_s), columns=cols)

    def strips(self, entity, ttis, tti_s, strips, *, color):
        rr = self._rr
        strips = [np.asarray(s, dtype=np.float32) for s in strips]
        cols = rr.LineStrips3D.columns(strips=strips, colors=np.tile(np.asarray(color, dtype=np.uint8), (len(strips), 1)))
        self._rec.send_columns(entity, indexes=self._index(ttis, tti_s), columns=cols)

    def scalars(self, entity, ttis, tti_s, values):
        self._rec.send_columns(entity, indexes=self._index(ttis, tti_s),
                               columns=self._rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))

    def texts(self, entity, ttis, tti_s, texts, levels):
        self._rec.send_columns(entity, indexes=self._index(ttis, tti_s),
                               columns=self._rr.TextLog.columns(text=list(texts), level=list(levels)))


def _eye(run):
    """A camera above and behind the array, looking over it at the track (the default orbit frames the bounding
    box from a low corner, where the array, 1 m tall, and a track tens of metres away both end up tiny)."""
    import rerun.blueprint as rrb

    x, y = run.tti.x_m.to_numpy(dtype=float), run.tti.y_m.to_numpy(dtype=float)
    if not (x.size and np.isfinite(x).all() and np.isfinite(y).all()):
        return None
    # the midpoint between the array (at the origin) and the track's centre; the camera backs off by the distance
    cx, cy = 0.5 * (x.min() + x.max()), 0.5 * (y.min() + y.max())
    reach = max(float(np.hypot(cx, cy)), float(np.ptp(x)), float(np.ptp(y)), 1.0)
    target = (0.5 * cx, 0.5 * cy, 0.0)
    return rrb.EyeControls3D(position=(0.5 * cx, 0.5 * cy - 0.75 * reach, 0.9 * reach), look_target=target,
                             eye_up=(0.0, 0.0, 1.0))


def _blueprint(run=None):
    """The default layout: the scene and the three time series side by side above a full-width event log."""
    import rerun as rr
    import rerun.blueprint as rrb

    # markers in screen points: at the scale of a track (tens of metres) radii of centimetres are sub-pixel
    marks = {"/world/array": rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.5)),
             "/world/ue": rr.Points3D.from_fields(radii=rr.Radius.ui_points(6.0)),
             "/world/beam": rr.Points3D.from_fields(radii=rr.Radius.ui_points(4.5)),
             "/world/grid": rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.5))}
    series = {"/metrics/gain": rr.SeriesLines.from_fields(colors=[(31, 119, 180)], names=["gain G/G_opt"]),
              "/metrics/kappa": rr.SeriesLines.from_fields(colors=[(214, 39, 40)], names=["kappa"]),
              "/metrics/snr_db": rr.SeriesLines.from_fields(colors=[(44, 160, 44)], names=["SNR [dB]"]),
              "/metrics/t_c_ms": rr.SeriesLines.from_fields(colors=[(255, 127, 14)], names=["T_c [ms]"])}
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="scene: array, track, UE (green), beam focus (red), "
                                  "search grid and circle (yellow)", eye_controls=None if run is None else _eye(run),
                                  overrides=marks),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="metrics", contents=["metrics/gain", "metrics/kappa"],
                                       name="gain G/G_opt and kappa",
                                       overrides={k: series[k] for k in ("/metrics/gain", "/metrics/kappa")}),
                    rrb.TimeSeriesView(origin="metrics/snr_db", name="DL SNR [dB]",
                                       overrides={"/metrics/snr_db": series["/metrics/snr_db"]}),
                    rrb.TimeSeriesView(origin="metrics/t_c_ms", name="T_c scheduled after each slot [ms]",
                                       overrides={"/metrics/t_c_ms": series["/metrics/t_c_ms"]}),
                ),
                column_shares=[1, 1],
            ),
            # full width, without the entity-path column: the messages are long and all come from /events
            rrb.TextLogView(origin="events", name="events: estimation slots, UE requests, blockages",
                            columns=rrb.TextLogColumns(text_log_columns=[
                                rrb.encodings.TextLogColumn("entitypath", visible=False), "loglevel", "body"])),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def _street_eye(result):
    """A camera above the street, behind the sites, looking across it (the whole corridor in view)."""
    import rerun.blueprint as rrb

    x = np.asarray(result.tti["x_m"], dtype=float)
    y = np.asarray(result.tti["y_m"], dtype=float)
    sites = result.config.deployment.sites
    xs = np.r_[x, [s.x for s in sites]]
    ys = np.r_[y, [s.y for s in sites]]
    if not (xs.size and np.isfinite(xs).all() and np.isfinite(ys).all()):
        return None
    cx, cy = 0.5 * (xs.min() + xs.max()), 0.5 * (ys.min() + ys.max())
    reach = max(float(np.ptp(xs)), float(np.ptp(ys)), 1.0)
    return rrb.EyeControls3D(position=(cx, cy - 0.6 * reach, 0.7 * reach), look_target=(cx, cy, 0.0),
                             eye_up=(0.0, 0.0, 1.0))


def _multi_bs_blueprint(n_sites: int, result=None):
    """A several-site run's layout: the street from above beside the gain, the SNRs and the serving site, the
    handover events below."""
    import rerun as rr
    import rerun.blueprint as rrb

    # the beam's focus drawn larger than the UE: a tracker that keeps it on the UE shows a red ring round the green
    marks = {"/world/ue": rr.Points3D.from_fields(radii=rr.Radius.ui_points(4.0)),
             "/world/beam": rr.Points3D.from_fields(radii=rr.Radius.ui_points(7.0))}
    for i in range(n_sites):
        marks[f"/world/site{i}/array"] = rr.Points3D.from_fields(radii=rr.Radius.ui_points(2.0))
    series = {"/metrics/gain": rr.SeriesLines.from_fields(colors=[(31, 119, 180)], names=["gain G/G_opt (0: no link)"]),
              "/metrics/snr_db": rr.SeriesLines.from_fields(colors=[(44, 160, 44)], names=["SNR [dB]"]),
              "/metrics/best_snr_db": rr.SeriesLines.from_fields(colors=[(150, 150, 150)], names=["best site's SNR [dB]"]),
              "/metrics/serving": rr.SeriesLines.from_fields(colors=[(214, 39, 40)], names=["serving site (-1: none)"],
                                                             widths=[2.5],
                                                             interpolation_mode=rr.components.InterpolationMode.StepAfter)}
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name=f"street: {n_sites} sites (a colour each), track, UE (green), "
                                  "serving link, beam focus (red)", overrides=marks,
                                  eye_controls=None if result is None else _street_eye(result)),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="metrics/gain", name="gain G/G_opt",
                                       overrides={"/metrics/gain": series["/metrics/gain"]}),
                    rrb.TimeSeriesView(origin="metrics", contents=["metrics/snr_db", "metrics/best_snr_db"],
                                       name="DL SNR and the best site's [dB]",
                                       overrides={k: series[k] for k in ("/metrics/snr_db", "/metrics/best_snr_db")}),
                    rrb.TimeSeriesView(origin="metrics/serving", name="serving site",
                                       overrides={"/metrics/serving": series["/metrics/serving"]}),
                ),
                column_shares=[1, 1],
            ),
            rrb.TextLogView(origin="events", name="handovers, failures, radio link failures"),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def _cell_blueprint(n_users: int, ldma: bool = False):
    """A cell's layout: the scene with every UE beside their gains and the front end's occupancy, the logs below."""
    import rerun as rr
    import rerun.blueprint as rrb

    # as the single run's: markers in screen points, each UE's series in its own colour and named
    marks = {"/world/array": rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.5))}
    series = {"/metrics/kappa": rr.SeriesLines.from_fields(colors=[(0, 0, 0)], names=["kappa"]),
              "/frontend/holder": rr.SeriesLines.from_fields(colors=[(90, 90, 90)], names=["UE on the front end"])}
    for u in range(n_users):
        marks[f"/world/ue{u}/ue"] = rr.Points3D.from_fields(radii=rr.Radius.ui_points(6.0))
        marks[f"/world/ue{u}/beam"] = rr.Points3D.from_fields(radii=rr.Radius.ui_points(4.0))
        marks[f"/world/ue{u}/grid"] = rr.Points3D.from_fields(radii=rr.Radius.ui_points(1.2))
        series[f"/metrics/ue{u}/gain"] = rr.SeriesLines.from_fields(colors=[_PALETTE[u % len(_PALETTE)]],
                                                                    names=[f"UE {u}"])
        series[f"/metrics/ue{u}/sinr_db"] = rr.SeriesLines.from_fields(colors=[_PALETTE[u % len(_PALETTE)]],
                                                                       names=[f"UE {u} SINR [dB]"])
    gains = [f"metrics/ue{u}/gain" for u in range(n_users)] + ["metrics/kappa"]
    sinrs = [f"metrics/ue{u}/sinr_db" for u in range(n_users)]
    metrics = [rrb.TimeSeriesView(origin="metrics", contents=gains, name="gain G/G_opt per UE and kappa",
                                  overrides={k: v for k, v in series.items() if k.endswith("/gain") or k == "/metrics/kappa"})]
    if ldma:
        metrics.append(rrb.TimeSeriesView(origin="metrics", contents=sinrs, name="SINR per UE [dB] (LDMA)",
                                          overrides={k: v for k, v in series.items() if k.endswith("/sinr_db")}))
    hide_path = rrb.TextLogColumns(text_log_columns=[rrb.encodings.TextLogColumn("entitypath", visible=False),
                                                     "loglevel", "body"])
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name=f"scene: the array and {n_users} UEs (a colour each): "
                                  "tracks, positions, beam foci, search grids", overrides=marks),
                rrb.Vertical(
                    *metrics,
                    rrb.TimeSeriesView(origin="frontend/holder", name="front end: the UE whose burst holds it (-1: free)",
                                       overrides={"/frontend/holder": series["/frontend/holder"]}),
                    row_shares=[3] * len(metrics) + [2],
                ),
                column_shares=[1, 1],
            ),
            rrb.Horizontal(
                rrb.TextLogView(origin="frontend", name="bursts: whose, when, wait, lateness", columns=hide_path),
                rrb.TextLogView(origin="events", name="events per UE (entity events/ue<u>)"),
            ),
            row_shares=[3, 1],
        ),
        collapse_panels=True,
    )
