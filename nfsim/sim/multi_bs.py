"""Several DMA base stations along a UE's track, one serving at a time, and the handover between them
(chapter Sec. 6: "multi-BS coordination for joint near-field beam tracking ... and handover decisions
across overlapping near-field regions").

**The model.** A UE follows a :class:`~nfsim.sim.mobility.WorldTrack` through a
:class:`~nfsim.physics.Deployment`. One site serves it at a time, with the link's tracking scheme
(any registered one) in that site's own frame, where the chapter's formulas hold. A **service
segment**, from the TTI a site starts serving to the TTI it stops, is a single link
(:func:`~nfsim.sim.engine.simulate`) on the site-local track from that TTI on. The simulator is
causal, so a segment run further than its end gives, up to the end, exactly the tables an online run
would: a handover policy reads a segment's tables (its estimates, its SNR) to decide where it ends,
and the segment is cut there. Segment 0 draws from the run's seed as :func:`simulate` does (a
one-site deployment is the single link, bit for bit); segment i > 0 from its own child seed.

Between two segments the UE has no link for the handover's **interruption** (its TTIs count with
gain 0 and no rate); the next site's tracker then starts with two exactly known positions (its beam
acquisition is inside the interruption), or, after a sensing-aided handover, from the source's last
two estimates, sent over the inter-BS link and turned into its frame, with a sweep centred on its
prediction at once (:func:`simulate`'s ``start``).

**Handover policies** (a registry like the schemes: :func:`register_handover`):

- ``genie``: the site with the best SNR (its best beam, :meth:`Deployment.snr_db`) at every TTI, no
  interruption: the bound. A segment lasts at least ``initial_gap_ttis + 2`` TTIs (a run's minimum) and
  a full burst; a shorter stay at a site (the end of the track) is not tracked: no link.
- ``a3``: the 3GPP baseline. Every ``ssb_period_ms`` the UE measures each site's RSRP, the SNR of the
  best beam of that site's SSB codebook (the ``nr`` scheme's P-1, :func:`ssb_codebook`) at its true
  position plus a Gaussian error of ``rsrp_error_db``; layer-3 filtering (its coefficient adapted to
  the samples' rate from the 200 ms L1 period it assumes) and event A3
  (:mod:`nfsim.algorithms.handover`); the report and the handover preparation over the inter-BS
  link (request and acknowledgement: 2 ``latency_ms``), then the command: a handover failure if the
  serving SNR is below ``qout_db`` then, else the interruption. Radio link failure (in-sync above
  ``qin_db``, out-of-sync below ``qout_db``, every ``indication_ms``; T310, N310, N311) re-establishes
  the link at the best site after ``reestablishment_ms``; so does leaving the serving site's area.
- ``sensing``: sensing-aided. Every ``indication_ms``, where the serving tracker puts the UE (its
  beam's focus, a moving beam's prediction; its last estimate under a plane-wave beam) is taken to
  the world frame and the SNR every site would give there with its best beam is compared: a site
  better than the serving one by ``hysteresis_db`` (at every evaluation for ``sensing_ttt_ms``, 0 by
  default) gets the track over the inter-BS link (one ``latency_ms`` later) and serves after the
  interruption, starting from the track. Radio link failure as for ``a3``.

**Interruption defaults** follow the structure of TS 38.133 Sec. 6.1.1.2.2 (NR FR1 handover to a
known cell): T_interrupt = T_IU + T_processing + T_delta + T_margin, taken here as 10 ms (the next
PRACH occasion of a 10 ms PRACH period), 20 ms, 20 ms (fine timing and the target's SSB beam: one
SSB period) and 2 ms: 52 ms for ``a3``; ``sensing`` skips the target's beam acquisition (T_delta:
the beam comes with the track): 32 ms; ``genie`` 0. Re-establishment after a failure: 200 ms (the
order of TS 38.133 Sec. 6.2.1's RRC re-establishment delay). Each is a parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Callable

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_int, check_keys, check_output_file, check_scalar, short_repr
from ..algorithms.handover import (A3Params, A3Trigger, RadioLinkMonitor, RLFParams, adapted_weight, l3_filter,
                                   ms_to_ticks, ping_pongs)
from ..algorithms.fusion import fuse_information, nees
from ..algorithms.tracking import Fix, TrackFix, get_scheme
from ..algorithms.tracking.predictive import measurement_covariance
from ..algorithms.tracking.nr import NRParams, ssb_codebook
from ..physics import Deployment, PlaneWaveBank
from ..physics.draws import standard_normals
from ..physics.fmath import cos as _cos, hypot as _hypot, sin as _sin, vlog10, vlog2, vpow
from .config import LinkConfig
from .engine import make_trajectory, seed_label, simulate, write_recording
from .mobility import CORRIDOR_TRACKS, WorldTrack, corridor_track, sampled_trajectory
from .streams import run_streams

__all__ = ["HandoverParams", "MultiBSConfig", "MultiBSResult", "simulate_multi_bs", "register_handover",
           "unregister_handover", "get_handover", "handover_names", "HANDOVER_EVENTS", "MULTI_BS_KEYS",
           "flat_defaults"]

HANDOVER_EVENTS = ("handover", "failure", "rlf", "coverage")  # how a segment ends (the events table's kind)
_FLOOR_DB = -50.0  # the RSRP [dB] of a site that does not serve the UE (filtered RSRPs stay finite)
_DEFAULT_INTERRUPTION_MS = {"genie": 0.0, "a3": 52.0, "sensing": 32.0}
_A3_KEYS = ("a3_offset_db", "a3_hysteresis_db", "time_to_trigger_ms", "filter_coefficient")
# a scenario's [multi_bs] keys (MultiBSConfig.from_flat)
MULTI_BS_KEYS = ("sites", "spacing", "max_range", "track", "lane", "margin", "wiggle", "cooperative", "policy",
                 "interruption_ms",
                 "latency_ms", "hysteresis_db", "sensing_ttt_ms", "ssb_period_ms", "l1_period_ms", "rsrp_error_db", "qout_db", "qin_db", "indication_ms",
                 "reestablishment_ms", *_A3_KEYS, "t310_ms", "n310", "n311")
_GATE = 9.21  # the chi-square(2) 99 % point: cooperative estimates farther apart (Mahalanobis) are not fused
# The standard deviations of a refined (off-grid) estimate as fractions of its decision region's uniform ones,
# at the serving site and at a neighbour: the scales whose mean NEES is 2 (consistent) over the refined sweeps
# of predictive on 16 Bezier corridor tracks (4 sites 20, 40, 80 m apart, 3, 10, 30 m/s, seeds 100-101, none
# of a study's): 1248 own estimates had a mean NEES of 0.56 at predictive's own 0.21, 3637 neighbours' 21.7
# (a neighbour refines around a circle sized for the serving site, at 20-150 m). A grid point's error is
# uniform over its region (scale 1: mean NEES 2.0-2.2 own and at 20-80 m, measured on adaptive).
_REFINED_SCALES = (0.111, 0.69)
_TRACK_SPAN_MS = 50.0  # the handed-over track's two fixes lie this far apart (its velocity)
_PAD_MS = 20.0  # a segment runs this much (plus a burst, its report, a request's delay) past where it may end


@dataclass(frozen=True)
class HandoverParams:
    """How the UE is handed from site to site (module docstring), 3GPP's names where it has them.

    Parameters
    ----------
    policy : str
        A registered handover policy: ``genie``, ``a3``, ``sensing`` or one of :func:`register_handover`.
    interruption_ms : float or None
        No link from the handover to the target's first TTI; None: the policy's default (module docstring).
    latency_ms : float
        The inter-BS link's one-way latency (default 1 ms).
    hysteresis_db : float
        ``sensing``: the margin by which a site must beat the serving one (default 3 dB).
    sensing_ttt_ms : float
        ``sensing``: how long the margin must hold at every evaluation before the handover, like A3's
        timeToTrigger (default 0: at once); it damps ping-pongs of coarse estimates (nr's beam directions).
    a3 : A3Params
        Event A3 and its layer-3 filter (default: a3-Offset 3 dB, hysteresis 1 dB, timeToTrigger 160 ms, fc4).
    rlf : RLFParams
        T310 / N310 / N311 (default 1000 ms, n1, n1).
    ssb_period_ms : float
        ``a3``: the period of the SSB measurements (default 20 ms): one RSRP sample of every site each.
    l1_period_ms : float
        ``a3``: the L1 measurement period the filter coefficient assumes one sample per (TS 38.133 Sec.
        9.2.5.1: 200 ms in FR1 without DRX); the filter is adapted to the SSB samples' rate.
    rsrp_error_db : float
        ``a3``: the standard deviation of each RSRP measurement's error [dB] (default 0).
    qout_db, qin_db : float
        The SNRs [dB] below which an indication is out-of-sync and above which it is in-sync (default -8 and
        -6 dB, the hypothetical PDCCH's 10 % and 2 % BLER of TS 38.133 Sec. 8.1).
    indication_ms : float
        The period of the in-sync / out-of-sync indications (default 10 ms).
    reestablishment_ms : float
        No link after a radio link failure, a handover failure or leaving the serving site's area (200 ms).
    """

    policy: str = "sensing"
    interruption_ms: float | None = None
    latency_ms: float = 1.0
    hysteresis_db: float = 3.0
    sensing_ttt_ms: float = 0.0
    a3: A3Params = field(default_factory=A3Params)
    rlf: RLFParams = field(default_factory=RLFParams)
    ssb_period_ms: float = 20.0
    l1_period_ms: float = 200.0
    rsrp_error_db: float = 0.0
    qout_db: float = -8.0
    qin_db: float = -6.0
    indication_ms: float = 10.0
    reestablishment_ms: float = 200.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.policy, str) or self.policy not in _POLICIES:
            raise NfsimValueError(f"'policy' must be one of {', '.join(handover_names())} (got {short_repr(self.policy)})")
        if self.interruption_ms is not None:
            set_(self, "interruption_ms", check_scalar("interruption_ms", self.interruption_ms, ge=0.0, le=1e6))
        set_(self, "latency_ms", check_scalar("latency_ms", self.latency_ms, ge=0.0, le=1e4))
        set_(self, "hysteresis_db", check_scalar("hysteresis_db", self.hysteresis_db, ge=0.0, le=60.0))
        set_(self, "sensing_ttt_ms", check_scalar("sensing_ttt_ms", self.sensing_ttt_ms, ge=0.0, le=1e5))
        for name, cls in (("a3", A3Params), ("rlf", RLFParams)):
            value = getattr(self, name)
            if isinstance(value, dict):
                check_keys(f"{name} key", value, {f.name for f in fields(cls)})
                value = cls(**value)
            if not isinstance(value, cls):
                raise NfsimTypeError(f"'{name}' must be an {cls.__name__} or a dict of its fields (got {short_repr(value)})")
            set_(self, name, value)
        set_(self, "ssb_period_ms", check_scalar("ssb_period_ms", self.ssb_period_ms, gt=0.0, le=1e4))
        set_(self, "l1_period_ms", check_scalar("l1_period_ms", self.l1_period_ms, gt=0.0, le=1e5))
        set_(self, "rsrp_error_db", check_scalar("rsrp_error_db", self.rsrp_error_db, ge=0.0, le=60.0))
        set_(self, "qout_db", check_scalar("qout_db", self.qout_db, ge=-60.0, le=60.0))
        set_(self, "qin_db", check_scalar("qin_db", self.qin_db, ge=self.qout_db, le=60.0))
        set_(self, "indication_ms", check_scalar("indication_ms", self.indication_ms, gt=0.0, le=1e4))
        set_(self, "reestablishment_ms", check_scalar("reestablishment_ms", self.reestablishment_ms, ge=0.0, le=1e6))

    @property
    def interruption(self) -> float:
        """The handover's interruption [ms]: the given one or the policy's default."""
        if self.interruption_ms is not None:
            return self.interruption_ms
        return _DEFAULT_INTERRUPTION_MS.get(self.policy, _POLICIES[self.policy].interruption_ms)


@dataclass(frozen=True)
class MultiBSConfig:
    """A UE crossing the cells of a deployment (module docstring).

    Parameters
    ----------
    link : LinkConfig
        The tracking scheme and every per-link setting (each site's tracker runs it in its frame); its
        ``speed`` is the UE's along the track, ``dma`` the sites' where a layout names none. ``duration``
        caps the run.
    deployment : Deployment
        The sites (default: a corridor of 4, 20 m apart).
    handover : HandoverParams
    track : str
        ``straight`` or ``bezier`` along the corridor (:func:`corridor_track`); a one-site deployment also
        takes ``link``: the link's own track, in the site's frame (the single link itself).
    lane, margin, wiggle : float
        :func:`corridor_track`'s: metres in front of the sites, before the first and past the last, and a
        Bezier track's spread about the lane.
    cooperative : bool
        Cooperative localisation: every other site that serves the UE sweeps the serving site's UL bursts
        too (no extra air time: the same pilots) around the same circle in its own frame, and the estimates
        are fused (:func:`~nfsim.algorithms.fusion.fuse_information`, each with the covariance of its
        decision region) before the serving tracker takes them; a neighbour's estimate outside the joint
        99 % ellipse around the serving site's is left out.
    """

    link: LinkConfig = field(default_factory=lambda: LinkConfig(trajectory="straight"))
    deployment: Deployment = field(default_factory=lambda: Deployment.corridor(4, 20.0))
    handover: HandoverParams = field(default_factory=HandoverParams)
    track: str = "straight"
    lane: float = 10.0
    margin: float = 10.0
    wiggle: float = 3.0
    cooperative: bool = False

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if isinstance(self.link, dict):
            set_(self, "link", LinkConfig.from_dict(self.link))
        if not isinstance(self.link, LinkConfig):
            raise NfsimTypeError(f"'link' must be a LinkConfig (got {short_repr(self.link)})")
        if isinstance(self.deployment, dict):
            set_(self, "deployment", Deployment.from_dict(self.deployment, dma=self.link.dma))
        if not isinstance(self.deployment, Deployment):
            raise NfsimTypeError(f"'deployment' must be a Deployment (got {short_repr(self.deployment)})")
        if isinstance(self.handover, dict):
            check_keys("handover key", self.handover, {f.name for f in fields(HandoverParams)})
            set_(self, "handover", HandoverParams(**self.handover))
        if not isinstance(self.handover, HandoverParams):
            raise NfsimTypeError(f"'handover' must be a HandoverParams (got {short_repr(self.handover)})")
        kinds = CORRIDOR_TRACKS + (("link",) if len(self.deployment) == 1 else ())
        if self.track not in kinds:
            raise NfsimValueError(f"'track' must be one of {', '.join(kinds)} (got {short_repr(self.track)})")
        set_(self, "lane", check_scalar("lane", self.lane, gt=0.0))
        set_(self, "margin", check_scalar("margin", self.margin, ge=0.0))
        set_(self, "wiggle", check_scalar("wiggle", self.wiggle, ge=0.0, lt=self.lane))
        if not isinstance(self.cooperative, (bool, np.bool_)):
            raise NfsimTypeError(f"'cooperative' must be true or false (got {short_repr(self.cooperative)})")
        set_(self, "cooperative", bool(self.cooperative))

    def track_length(self) -> float:
        """The corridor track's length [m] along the street (a Bezier track's is a little longer)."""
        sites = self.deployment.sites
        span = math.hypot(sites[-1].x - sites[0].x, sites[-1].y - sites[0].y)
        return span + 2 * self.margin

    @classmethod
    def from_flat(cls, link: LinkConfig, values: dict) -> "MultiBSConfig":
        """From a scenario's ``[multi_bs]`` keys (:data:`MULTI_BS_KEYS`, one flat table): a corridor of ``sites``
        every ``spacing`` m, the track's, the handover's, A3's and RLF's fields (A3's hysteresis as
        ``a3_hysteresis_db``)."""
        check_keys("multi_bs key", values, MULTI_BS_KEYS)
        v = dict(values)
        deployment = Deployment.corridor(check_int("sites", v.pop("sites", 4), ge=1), v.pop("spacing", 20.0), dma=link.dma,
                                         max_range=v.pop("max_range", 200.0))
        track = {k: v.pop(k) for k in ("track", "lane", "margin", "wiggle", "cooperative") if k in v}
        a3 = {("hysteresis_db" if k == "a3_hysteresis_db" else k): v.pop(k) for k in _A3_KEYS if k in v}
        rlf = {k: v.pop(k) for k in ("t310_ms", "n310", "n311") if k in v}
        return cls(link=link, deployment=deployment, handover=HandoverParams(**v, a3=A3Params(**a3), rlf=RLFParams(**rlf)),
                   **track)

    @classmethod
    def from_dict(cls, spec: dict) -> "MultiBSConfig":
        """From a scenario's tables: ``link`` (LinkConfig fields), ``deployment`` (:meth:`Deployment.from_dict`),
        ``handover`` (HandoverParams fields, ``a3`` and ``rlf`` as tables) and the track's keys."""
        check_keys("multi_bs key", spec, {f.name for f in fields(cls)})
        return cls(**spec)


def flat_defaults() -> dict:
    """The default of every :data:`MULTI_BS_KEYS` key (a scenario's base point)."""
    hp, a3, rlf, cfg = HandoverParams(), A3Params(), RLFParams(), MultiBSConfig()
    out = {"sites": 4, "spacing": 20.0, "max_range": 200.0}
    out.update({k: getattr(cfg, k) for k in ("track", "lane", "margin", "wiggle", "cooperative")})
    out.update({f.name: getattr(hp, f.name) for f in fields(HandoverParams) if f.name not in ("a3", "rlf")})
    out.update({("a3_hysteresis_db" if f.name == "hysteresis_db" else f.name): getattr(a3, f.name) for f in fields(A3Params)})
    out.update({f.name: getattr(rlf, f.name) for f in fields(RLFParams)})
    return out


@dataclass(frozen=True)
class _Policy:
    name: str
    decide: Callable  # (context, site, a, b, segment) -> (end TTI, kind, target) or None
    interruption_ms: float
    transfers_track: bool
    description: str
    horizon: Callable | None  # (context, site, a, b) -> the last TTI a segment must run to first


_POLICIES: dict[str, _Policy] = {}


def register_handover(name: str, decide: Callable, *, interruption_ms: float = 0.0, transfers_track: bool = False,
                      description: str = "", horizon: Callable | None = None) -> None:
    """Register a handover policy under ``name``.

    ``decide(ctx, site, a, b, segment)``: site ``site`` serves from TTI ``a``; ``segment`` is its single-link
    run (:class:`~nfsim.sim.results.RunResult`) over TTIs ``a .. b`` (``b``: the last TTI the site can
    serve); returns ``(end, kind, target)`` (the site serves TTIs ``a .. end - 1``; ``kind`` one of
    :data:`HANDOVER_EVENTS`; ``target`` the next site, or None for the best one after a failure) or None
    (it serves up to ``b``). ``ctx``: the run's :class:`_Context`. ``interruption_ms``: the default
    interruption; ``transfers_track``: the target starts from the source's last two estimates.

    ``horizon(ctx, site, a, b)``, optional: how far to run a segment first (a TTI <= ``b``); where
    ``decide`` finds nothing up to it, the segment is run again twice as long (the same tables up to
    the old end: runs are causal), until ``b``. Without it every segment runs to ``b``.
    """
    if not isinstance(name, str) or not name.isidentifier():
        raise NfsimValueError(f"'name' must be an identifier (got {short_repr(name)})")
    if name in _POLICIES:
        raise NfsimValueError(f"'name' must not be registered already (got {name!r})")
    if not callable(decide):
        raise NfsimTypeError(f"'decide' must be callable (got {short_repr(decide)})")
    if horizon is not None and not callable(horizon):
        raise NfsimTypeError(f"'horizon' must be callable or None (got {short_repr(horizon)})")
    _POLICIES[name] = _Policy(name, decide, check_scalar("interruption_ms", interruption_ms, ge=0.0),
                              bool(transfers_track), description, horizon)


def get_handover(name: str) -> _Policy:
    if name not in _POLICIES:
        raise NfsimValueError(f"'policy' must be one of {', '.join(handover_names())} (got {short_repr(name)})")
    return _POLICIES[name]


def handover_names() -> tuple[str, ...]:
    return tuple(_POLICIES)


def unregister_handover(name: str) -> None:
    """Remove a registered policy (the built-in ones stay)."""
    if name in _DEFAULT_INTERRUPTION_MS:
        raise NfsimValueError(f"'name' must not be a built-in policy (got {name!r})")
    _POLICIES.pop(name, None)


# ---------------------------------------------------------------------------------------------
# the run's context: the track in every site's frame, per TTI


@dataclass
class _Context:
    config: MultiBSConfig
    n: int  # TTIs of the run
    tti: float
    x: np.ndarray  # world position per TTI
    y: np.ndarray
    r: np.ndarray  # (sites, n) each site's polar view
    phi: np.ndarray
    served: np.ndarray  # (sites, n) bool
    best_db: np.ndarray  # (sites, n) SNR with each site's best beam, -inf where it does not serve
    rng: np.random.Generator  # the handover's own draws (RSRP errors)
    minimum: int = 3  # a segment's fewest TTIs (a run's minimum, and a full burst must fit)
    _rsrp: np.ndarray | None = None
    _a3: dict = field(default_factory=dict)  # (site, a): (the last TTI scanned, the first A3 command or None)

    def ticks(self, ms: float) -> int:
        return ms_to_ticks(ms, self.tti)

    def best_site(self, k: int) -> int:
        return int(np.argmax(self.best_db[:, k]))

    def filtered_rsrp(self) -> tuple[np.ndarray, np.ndarray]:
        """(occasion TTIs, layer-3 filtered RSRP [dB] per site and occasion) of every site's SSB beams."""
        if self._rsrp is None:
            hp = self.config.handover
            period = max(1, self.ticks(hp.ssb_period_ms))
            ks = np.arange(0, self.n, period)
            raw = np.full((len(self.config.deployment), ks.size), _FLOOR_DB)
            nr = NRParams()
            banks = {}  # per DMA (a corridor's sites share one): its SSB codebook and plane-wave bank
            for i, site in enumerate(self.config.deployment.sites):
                seen = np.flatnonzero(self.served[i, ks])
                if seen.size == 0:
                    continue
                if id(site.dma) not in banks:
                    cb = ssb_codebook(site.dma, nr)
                    banks[id(site.dma)] = (cb, PlaneWaveBank(site.dma, cb.active))
                cb, bank = banks[id(site.dma)]
                at = ks[seen]
                g = bank.best_gains(self.r[i, at], self.phi[i, at], cb.ux, cb.uz)
                rsrp = self.best_db[i, at] + 10.0 * vlog10(np.maximum(g, 1e-30))
                raw[i, seen] = np.maximum(rsrp, _FLOOR_DB)
            if hp.rsrp_error_db > 0:  # Box-Muller normals from exact uniforms (numpy's ziggurat calls libm)
                raw = raw + hp.rsrp_error_db * standard_normals(self.rng, raw.shape)
            # k of fc<k> assumes one sample per L1 measurement period: adapted to the SSB samples' rate
            a = adapted_weight(hp.a3.filter_coefficient, period * self.tti * 1e3, hp.l1_period_ms)
            self._rsrp = (ks, l3_filter(raw, a))
        return self._rsrp


def _rlf_end(ctx: _Context, a: int, b: int, seg) -> int | None:
    """The TTI of the first radio link failure of a segment up to TTI ``b`` (indications on its SNR), or None."""
    hp = ctx.config.handover
    monitor = RadioLinkMonitor(hp.rlf, tti=ctx.tti)
    step = max(1, ctx.ticks(hp.indication_ms))
    snr = seg.tti_columns["snr_db"][:b - a + 1]
    for j in range(0, snr.size, step):
        s = float(snr[j])
        if s > hp.qout_db and s <= hp.qin_db:
            continue  # neither indication
        failed = monitor.indicate(a + j, s > hp.qin_db)
        if failed is not None:
            return failed
    expiry = monitor.expiry()
    return expiry if expiry is not None and expiry < a + snr.size else None


def _first(*ends):
    """The earliest of (end, kind, target) candidates (None skipped)."""
    ends = [e for e in ends if e is not None]
    return min(ends, key=lambda e: e[0]) if ends else None


def _decide_genie(ctx: _Context, site: int, a: int, b: int, seg=None):
    best = np.argmax(ctx.best_db[:, a:b + 2], axis=0)  # up to b + 1: the site may serve to b
    lo = a + ctx.minimum  # a segment's shortest
    away = np.flatnonzero(best[lo - a:] != site)
    if away.size == 0:
        return None
    end = lo + int(away[0])
    return end, "handover", int(best[end - a])


def _horizon_genie(ctx: _Context, site: int, a: int, b: int) -> int:
    decision = _decide_genie(ctx, site, a, b)
    return b if decision is None else decision[0] - 1


def _a3_command(ctx: _Context, site: int, a: int, b: int) -> tuple[int, int] | None:
    """(the TTI of the handover command, the target) of event A3 on the measurements from TTI ``a``, or None
    up to ``b``: the measurement report, then the preparation over the inter-BS link (request and
    acknowledgement)."""
    # the scan is causal: a segment's horizon and its decision ask for the same one up to different ends,
    # so each (site, a) is scanned once, as far as asked, and its first command kept
    scanned, hit = ctx._a3.get((site, a), (-1, None))
    if hit is None and scanned < b:
        hp = ctx.config.handover
        ks, filtered = ctx.filtered_rsrp()
        trigger = A3Trigger(hp.a3, tti=ctx.tti, n_cells=filtered.shape[0])
        prep = 2 * ctx.ticks(hp.latency_ms)
        lo = a + ctx.minimum
        sel = np.flatnonzero((ks >= a) & (ks <= b))
        found = trigger.first(ks[sel], filtered[:, sel], site)
        if found is not None:
            hit = (max(int(ks[sel[found[0]]]) + prep, lo), found[1])
        ctx._a3[(site, a)] = (b, hit)
    return hit if hit is not None and hit[0] <= b else None


def _decide_a3(ctx: _Context, site: int, a: int, b: int, seg):
    hp = ctx.config.handover
    lo = a + ctx.minimum
    ho = None
    command = _a3_command(ctx, site, a, b)
    if command is not None:
        tick, target = command
        failed = float(seg.tti_columns["snr_db"][tick - a]) < hp.qout_db  # the command does not reach the UE
        ho = (tick, "failure" if failed else "handover", None if failed else target)
    rlf = _rlf_end(ctx, a, b, seg)
    return _first(ho, None if rlf is None else (max(rlf, lo), "rlf", None))


def _horizon_a3(ctx: _Context, site: int, a: int, b: int) -> int:
    command = _a3_command(ctx, site, a, b)
    return b if command is None else command[0]


def _decide_sensing(ctx: _Context, site: int, a: int, b: int, seg):
    """Every ``indication_ms``, where the serving tracker puts the UE: its beam's focus at that TTI (a moving
    beam's is its prediction), or its last estimate for a beam with no focus (a plane wave)."""
    hp = ctx.config.handover
    dep = ctx.config.deployment
    lo = a + ctx.minimum
    ks = np.arange(0, b - a + 1, max(1, ctx.ticks(hp.indication_ms)))
    r = seg.tti_columns["focus_r_m"][ks]
    phi = seg.tti_columns["focus_phi_rad"][ks]
    loose = ~np.isfinite(r)
    if loose.any():
        slots = seg.slot_columns
        est = np.flatnonzero(slots["trigger"] != "initial")
        applied = slots["applied_tti"][est]
        j = np.searchsorted(applied, ks[loose], side="right") - 1
        known = j >= 0
        idx = np.flatnonzero(loose)
        r[idx[known]] = slots["r_hat_m"][est][j[known]]
        phi[idx[known]] = slots["phi_hat_rad"][est][j[known]]
    keep = np.isfinite(r)
    ks, r, phi = ks[keep], r[keep], phi[keep]
    ho = None
    if ks.size:
        x, y = dep.sites[site].from_polar(r, phi)
        snr = dep.snr_db(x, y, tx_power_dbm=ctx.config.link.dl_power_dbm, noise_dbm=ctx.config.link.noise_dbm)
        others = snr.copy()
        others[site] = -np.inf
        j = _held(ks, np.max(others, axis=0) > snr[site] + hp.hysteresis_db, ctx.ticks(hp.sensing_ttt_ms))
        if j is not None:
            end = max(a + int(ks[j]) + ctx.ticks(hp.latency_ms), lo)
            if end <= b:
                ho = (end, "handover", int(np.argmax(others[:, j])))
    rlf = _rlf_end(ctx, a, b, seg)
    return _first(ho, None if rlf is None else (max(rlf, lo), "rlf", None))


def _held(ks: np.ndarray, condition: np.ndarray, ticks: int) -> int | None:
    """The first index at which ``condition`` has held at every evaluation since one ``ticks`` or more before
    (0: the first at which it holds), or None."""
    since = None
    for j in range(ks.size):
        if not condition[j]:
            since = None
            continue
        if since is None:
            since = int(ks[j])
        if int(ks[j]) - since >= ticks:
            return j
    return None


def _horizon_sensing(ctx: _Context, site: int, a: int, b: int) -> int:
    """Where the true position would hand over (the estimates are near it), and a quarter of a second more."""
    hp = ctx.config.handover
    others = ctx.best_db[:, a:b + 1].copy()
    others[site] = -np.inf
    better = np.flatnonzero(np.max(others, axis=0) > ctx.best_db[site, a:b + 1] + hp.hysteresis_db)
    return b if better.size == 0 else min(b, a + int(better[0]) + ctx.ticks(250.0 + hp.sensing_ttt_ms))


register_handover("genie", _decide_genie, horizon=_horizon_genie,
                  description="the best site at every TTI, no interruption (the bound)")
register_handover("a3", _decide_a3, interruption_ms=52.0, horizon=_horizon_a3,
                  description="3GPP: L3-filtered SSB RSRP, event A3 with timeToTrigger, RLF by T310/N310/N311")
register_handover("sensing", _decide_sensing, interruption_ms=32.0, transfers_track=True, horizon=_horizon_sensing,
                  description="sensing-aided: the tracker's estimates decide, the target receives the track")


# ---------------------------------------------------------------------------------------------
# cooperative localisation: the other sites sweep the serving site's bursts


class _Cooperative:
    """The serving site's estimator, its estimates fused with those of every other site that serves the UE at the
    burst's TTI and sweeps the same burst around the same circle (:class:`MultiBSConfig` ``cooperative``).
    A DL beam sweep (NR) is the UE's report, not a UL burst: it is passed through."""

    def __init__(self, own, ctx: _Context, site: int, a: int, n: int, seed) -> None:
        from .base_station import Estimator

        self._own, self._ctx, self._site, self._a = own, ctx, site, a
        dep = ctx.config.deployment
        self._neighbours = []
        for j, other in enumerate(dep.sites):
            if j == site:
                continue
            view = _View(ctx.r[j, a:a + n], ctx.phi[j, a:a + n])
            streams = run_streams(np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (0x636F, j)))
            self._neighbours.append((j, Estimator(_segment_link(ctx.config, other, a), streams, None, view)))
        self.own_errors: list[tuple[int, float]] = []  # (TTI, the serving site's own error) per fused slot
        # (TTI, NEES against the true position): the serving site's estimates, and each neighbour's it swept
        self.own_nees: list[tuple[int, float]] = []
        self.neighbour_nees: list[tuple[int, float]] = []

    def __getattr__(self, name):
        return getattr(self._own, name)

    def __call__(self, plan, k: int, los: bool):
        out, grid = self._own(plan, k, los)
        if grid is None:
            return out, grid
        ctx, dep = self._ctx, self._ctx.config.deployment
        home = dep.sites[self._site]
        tx, ty = ctx.x[self._a + k], ctx.y[self._a + k]
        hx, hy = home.from_polar(out.r_hat, out.phi_hat)
        self.own_errors.append((k, float(_hypot(float(hx) - tx, float(hy) - ty))))  # every UL slot, fused or not
        # a grid point's error is uniform over its decision region; a refined sweep's is a fraction of it, a
        # smaller one at the serving site than at a neighbour, whose circle is the serving site's (_REFINED_SCALES)
        refine = ctx.config.link.refine if plan.refine is None else plan.refine
        own_scale, scale = _REFINED_SCALES if refine else (1.0, 1.0)
        means = [_world_point(home, out.r_hat, out.phi_hat)]
        covs = [_world_cov(home, grid, out.r_hat, out.phi_hat, own_scale)]
        truth = np.array([tx, ty])
        self.own_nees.append((k, float(nees([means[0] - truth], [covs[0]])[0])))
        cx, cy = home.from_polar(plan.r_hat, plan.phi_hat)
        for j, estimator in self._neighbours:
            if not ctx.served[j, self._a + k]:
                continue
            rj, pj = dep.sites[j].polar(cx, cy)
            if not 0.0 < float(pj) < math.pi:
                continue  # the circle's centre behind this array
            theirs, their_grid = estimator(replace(plan, r_hat=float(rj), phi_hat=float(pj)), k, los)
            m_j = _world_point(dep.sites[j], theirs.r_hat, theirs.phi_hat)
            c_j = _world_cov(dep.sites[j], their_grid, theirs.r_hat, theirs.phi_hat, scale)
            self.neighbour_nees.append((k, float(nees([m_j - truth], [c_j])[0])))
            # a gate: an estimate that disagrees with the serving site's beyond its 99 % ellipse is not fused
            if float(nees([m_j - means[0]], [c_j + covs[0]])[0]) <= _GATE:
                means.append(m_j)
                covs.append(c_j)
        if len(means) == 1:
            return out, grid
        mean, _ = fuse_information(np.array(means), np.array(covs))
        r, phi = home.polar(mean[0], mean[1])
        phi = min(max(float(phi), 1e-9), math.pi - 1e-9)
        return replace(out, r_hat=float(r), phi_hat=phi), grid


@dataclass
class _View:
    """The UE as a neighbour's estimator sees it: its polar track in that site's frame."""

    r: np.ndarray
    phi: np.ndarray


def _world_point(site, r: float, phi: float) -> np.ndarray:
    x, y = site.from_polar(r, phi)
    return np.array([float(x), float(y)])


def _world_cov(site, grid, r: float, phi: float, scale: float) -> np.ndarray:
    """An estimate's covariance from its decision region (:func:`measurement_covariance`), turned to the world."""
    c = measurement_covariance(grid, r, phi, scale)
    cs, sn = _cos(site.yaw), _sin(site.yaw)
    a, b, d = c[0, 0], c[0, 1], c[1, 1]
    # R C R^T in plain products (no BLAS: its kernels follow the CPU)
    xx = cs * cs * a - 2.0 * cs * sn * b + sn * sn * d
    yy = sn * sn * a + 2.0 * cs * sn * b + cs * cs * d
    xy = cs * sn * (a - d) + (cs * cs - sn * sn) * b
    return np.array([[xx, xy], [xy, yy]])


# ---------------------------------------------------------------------------------------------
# the run


@dataclass(frozen=True)
class MultiBSResult:
    """One UE's run across the sites: ``tti`` (per TTI), ``events`` (how each segment ended), ``segments``
    (per service segment, its single link's ``tti`` and ``slots`` columns up to its end, as dicts of arrays
    in the site's frame and the segment's TTIs, and its ``scheme``), ``summary``.

    ``tti`` columns: time_s, tti, x_m, y_m (world), serving (site, -1 while interrupted), gain (G/G_opt of
    the serving site's beam, 0 while interrupted), snr_db (-inf while interrupted), best_snr_db (the best
    site's with its best beam), pilot, segment. ``events``: tti, kind (:data:`HANDOVER_EVENTS`), source,
    target, resumes_tti (the target's first TTI), ping_pong.
    """

    config: MultiBSConfig
    seed: object
    tti: dict
    events: dict
    segments: tuple
    summary: dict


def _segment_link(config: MultiBSConfig, site, a: int) -> LinkConfig:
    link = config.link
    shift = a * link.tti
    blockages = tuple((s - shift, d) for s, d in link.blockages if s + d > shift)
    return link.replace(dma=site.dma, duration=None, blockages=tuple((max(s, 0.0), d + min(s, 0.0))
                                                                     for s, d in blockages))


def _child_seed(seed, i: int):
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (0x6D42, i))


def simulate_multi_bs(config: MultiBSConfig | dict | None = None, seed=0, *, track: WorldTrack | None = None,
                      record=None) -> MultiBSResult:
    """Simulate one UE crossing a deployment's cells, with handover (the model: module docstring).

    Parameters
    ----------
    config : MultiBSConfig or dict, optional
    seed : int or numpy.random.SeedSequence
    track : WorldTrack, optional
        The UE's track instead of the one ``config`` describes (refused where no site serves a point).
    record : str or path, optional
        Write a Rerun recording of the run (every site, the serving link, the handovers) to this ``.rrd``
        file; checked before the run.

    Returns
    -------
    MultiBSResult
    """
    if config is None:
        config = MultiBSConfig()
    elif isinstance(config, dict):
        config = MultiBSConfig.from_dict(config)
    elif not isinstance(config, MultiBSConfig):
        raise NfsimTypeError(f"'config' must be a MultiBSConfig or a dict (got {type(config).__name__})")
    if record is not None:  # before any work
        record = check_output_file("record", record, suffix=".rrd")
    dep, link, hp = config.deployment, config.link, config.handover
    streams = run_streams(seed)
    if track is None and config.track == "link":
        # one site: the link's own track in its frame, drawn as simulate draws it
        own = make_trajectory(link, streams["trajectory"])
        ts = np.arange(math.floor(own.duration / link.tti + 1e-9) + 1) * link.tti
        track = WorldTrack(ts, *dep.sites[0].to_world(*own.position(ts)), name=own.name)
    elif track is None:
        track = corridor_track(dep, speed=link.speed, lane=config.lane, margin=config.margin, kind=config.track,
                               rng=streams["trajectory"], wiggle=config.wiggle)
    elif not isinstance(track, WorldTrack):
        raise NfsimTypeError(f"'track' must be a WorldTrack (got {short_repr(track)})")
    duration = track.duration if link.duration is None else min(link.duration, track.duration)
    n = math.floor(duration / link.tti + 1e-9) + 1
    t = np.arange(n) * link.tti
    x, y = track.position(t)
    dep.check_track(x, y, name="track")
    r, phi, served, best_db = dep.link_budget(x, y, tx_power_dbm=link.dl_power_dbm, noise_dbm=link.noise_dbm)
    ctx = _Context(config, n, link.tti, x, y, r, phi, served, best_db, np.random.default_rng(_child_seed(seed, 0)))
    policy = get_handover(hp.policy)
    interruption = ctx.ticks(hp.interruption)
    reestablish = ctx.ticks(hp.reestablishment_ms)
    # a segment is a run: at least initial_gap_ttis + 2 TTIs, and long enough for a full burst (simulate's rule)
    minimum = max(link.initial_gap_ttis + 2, ctx.ticks(1e3 * link.pilots * (link.pilot_symbol_time
                                                                           + link.reconfiguration_time)) + 2)
    ctx.minimum = minimum
    derived = get_scheme(link.scheme).derivation is not None
    # longer than any burst (every pilot and a reconfiguration each), its report and a request's way to the BS
    burst_ms = 1e3 * link.pilots * (link.pilot_symbol_time + link.reconfiguration_time)
    report_ms = sum(float(getattr(link.params, name, 0.0) or 0.0) for name in ("report_delay_ms", "recovery_time_ms"))
    pad = ctx.ticks(_PAD_MS + burst_ms + report_ms + 1e3 * link.request_delay)

    serving = np.full(n, -1, dtype=np.int64)
    gain = np.zeros(n)
    snr = np.full(n, -np.inf)
    pilot = np.zeros(n, dtype=bool)
    segment_of = np.full(n, -1, dtype=np.int64)
    events = {"tti": [], "kind": [], "source": [], "target": [], "resumes_tti": []}
    segments = []
    overhead_ttis = 0.0
    # the fusing estimator of the segment run last; its own estimates' errors and the NEES of its own and of the
    # neighbours' estimates, over the slots each segment kept
    cooperation, own_errors, own_nees, neighbour_nees = None, [], [], []
    a, site, start = 0, ctx.best_site(0), None
    while a < n:
        stretch = np.flatnonzero(~ctx.served[site, a:])
        b = a + (int(stretch[0]) - 1 if stretch.size else n - 1 - a)
        if b - a + 1 < minimum:  # too short a stay to track: no link until the best site can serve
            nxt = a + max(1, b - a + 1)
            a, site, start = nxt, (ctx.best_site(nxt) if nxt < n else site), None
            continue
        seg_link = _segment_link(config, dep.sites[site], a)
        seg_seed = seed if not segments else _child_seed(seed, len(segments) + 1)
        # how far to run first: a derived benchmark (fixed) takes its parameters from its whole run, so it runs to b
        horizon = b if policy.horizon is None or derived else max(a + minimum - 1, min(b, policy.horizon(ctx, site, a, b)))
        while True:
            if a == 0 and config.track == "link":
                run = simulate(seg_link.replace(duration=link.duration), seed)  # the single link itself
            else:  # past the horizon by a pad: a slot under way there is in the tables (its report comes later)
                sl = slice(a, min(b, horizon + pad) + 1)
                local = sampled_trajectory(t[sl] - t[a], *dep.sites[site].to_local(x[sl], y[sl]), name=track.name)
                wrap = None
                if config.cooperative and len(dep) > 1:
                    coop_seed = _child_seed(seed, 1000 + len(segments))

                    def wrap(own, _site=site, _a=a, _n=sl.stop - sl.start, _seed=coop_seed):
                        nonlocal cooperation
                        cooperation = _Cooperative(own, ctx, _site, _a, _n, _seed)
                        return cooperation
                run = simulate(seg_link, seg_seed, trajectory=local, start=start, keep_grids=False, estimator=wrap)
            decision = policy.decide(ctx, site, a, horizon, run)
            if decision is not None:
                _check_decision(policy.name, decision, a, horizon, len(dep))
            if decision is not None or horizon >= b:
                break
            horizon = min(b, a + 2 * (horizon - a + 1))
        if decision is None and b < n - 1:
            decision = (b + 1, "coverage", None)  # the UE leaves the site's area
        end = n if decision is None else int(decision[0])
        m = end - a
        columns = run.tti_columns  # numpy columns: the DataFrames cost ~10 ms a segment
        seg_gain = columns["gain"][:m]
        serving[a:end] = site
        gain[a:end] = seg_gain
        snr[a:end] = columns["snr_db"][:m]
        pilot[a:end] = columns["pilot"][:m]
        segment_of[a:end] = len(segments)
        overhead_ttis += _segment_overhead(run, m) * m
        segments.append(_cut(run, m))
        if cooperation is not None:
            kept = set(np.asarray(segments[-1]["slots"]["tti"]).tolist())
            own_errors += [e for k, e in cooperation.own_errors if k in kept]
            own_nees += [e for k, e in cooperation.own_nees if k in kept]
            neighbour_nees += [e for k, e in cooperation.neighbour_nees if k in kept]
            cooperation = None
        if decision is None:
            break
        _, kind, target = decision
        if kind == "handover":
            resumes = end + interruption
            nxt = int(target)
        else:  # a failure: re-establishment at the best site
            resumes = end + reestablish
            nxt = ctx.best_site(min(resumes, n - 1))
        start = None
        if kind == "handover" and policy.transfers_track:
            start = _transfer(ctx, site, nxt, run, m, a, resumes)
        events["tti"].append(end)
        events["kind"].append(kind)
        events["source"].append(site)
        events["target"].append(nxt)
        events["resumes_tti"].append(resumes)
        a, site = resumes, nxt

    result = _result(config, seed, ctx, serving, gain, snr, pilot, segment_of, events, segments, overhead_ttis,
                     own_errors, (own_nees, neighbour_nees))
    if record is not None:
        write_recording(record, lambda recorder: recorder.record_multi_bs(result))
    return result


def _check_decision(name: str, decision, a: int, b: int, n_sites: int) -> None:
    """A policy's (end, kind, target), refused in one line where it cannot be carried out."""
    ok = isinstance(decision, tuple) and len(decision) == 3
    if ok:
        end, kind, target = decision
        ok = (isinstance(end, (int, np.integer)) and a < end <= b + 1 and kind in HANDOVER_EVENTS
              and (target is None if kind != "handover" else isinstance(target, (int, np.integer))
                   and 0 <= target < n_sites))
    if not ok:
        raise NfsimValueError(f"handover policy {name!r} must return None or (end, kind, target) with {a} < end <= "
                              f"{b + 1}, kind one of {', '.join(HANDOVER_EVENTS)} and, for a handover, a target site "
                              f"0..{n_sites - 1} (got {short_repr(decision)})")


def _segment_overhead(run, m: int) -> float:
    """The pilot overhead of a segment's first ``m`` TTIs (its estimation slots' air time in them, and its refocuses)."""
    slots = run.slot_columns
    inside = (slots["trigger"] != "initial") & (slots["applied_tti"] < m)  # the slots whose estimate came in time
    air = float(slots["air_time_s"][inside].sum())
    refocus = int(run.tti_columns["refocus"][:m].sum()) * run.config.reconfiguration_time
    return (air + refocus) / (m * run.config.tti)


def _cut(run, m: int) -> dict:
    """A segment's tables up to its end (TTIs 0 .. m - 1 of its run): the slots whose estimate applied before it."""
    tti = {k: v[:m].copy() for k, v in run.tti_columns.items()}
    keep = run.slot_columns["applied_tti"] < m
    slots = {k: v[keep] for k, v in run.slot_columns.items()}
    return {"tti": tti, "slots": slots, "scheme": run.config.scheme}


def _transfer(ctx: _Context, source: int, target: int, run, m: int, a: int, resumes: int):
    """The track the source sends: two fixes in the target's frame, at TTIs relative to the target's first
    one (``resumes``), from the source's slots before its end (TTI ``a + m``).

    The second is the last estimate (a motion filter's mean there, where the scheme reports one); the first
    lies :data:`_TRACK_SPAN_MS` before it: on the filter's velocity, or the last estimate at least that
    much older (two estimates a TTI apart would make a velocity of their noise). None if the source has
    no estimate to send."""
    slots = run.slot_columns
    dep = ctx.config.deployment
    ks = slots["tti"]
    before = np.flatnonzero(slots["applied_tti"] < m)  # estimates the source had before its end
    if before.size == 0:
        return None
    j2 = int(before[-1])
    span = ctx.ticks(_TRACK_SPAN_MS)
    site = dep.sites[source]
    if "filter_x_m" in slots and np.isfinite(slots["filter_x_m"][j2]):
        x2, y2 = float(slots["filter_x_m"][j2]), float(slots["filter_y_m"][j2])
        dt = span * ctx.tti
        x1, y1 = x2 - float(slots["filter_vx_mps"][j2]) * dt, y2 - float(slots["filter_vy_mps"][j2]) * dt
        t2 = int(slots["filter_tti"][j2])
        points = ((x1, y1, t2 - span), (x2, y2, t2))
    else:
        older = before[ks[before] <= ks[j2] - span]
        j1 = int(older[-1]) if older.size else 0
        if j1 == j2:
            return None
        points = tuple((float(slots["r_hat_m"][j]) * _cos(float(slots["phi_hat_rad"][j])),
                        float(slots["r_hat_m"][j]) * _sin(float(slots["phi_hat_rad"][j])), int(ks[j])) for j in (j1, j2))
    fixes = []
    for lx, ly, k in points:
        rr, pp = dep.sites[target].polar(*site.to_world(lx, ly))
        pp = min(max(float(pp), 1e-6), math.pi - 1e-6)  # a point just behind the target's array: its edge
        fixes.append(Fix(float(rr), pp, int(a + k - resumes)))
    if "cov_vxvx_m2ps2" in slots and np.isfinite(slots["cov_vxvx_m2ps2"][j2]):
        # a motion filter's whole track: its velocity and covariance turned into the target's axes
        turn = _turn(site, dep.sites[target])
        vx, vy = _apply(turn, float(slots["filter_vx_mps"][j2]), float(slots["filter_vy_mps"][j2]))
        last = fixes[1]
        fixes[1] = TrackFix(last.r, last.phi, last.tti, vx, vy, _turned_cov(turn, _track_cov(slots, j2)))
    return fixes[0], fixes[1]


_COV_COLUMNS = (("cov_xx_m2", "cov_xy_m2", "cov_xvx_m2ps", "cov_xvy_m2ps"),
                ("cov_xy_m2", "cov_yy_m2", "cov_yvx_m2ps", "cov_yvy_m2ps"),
                ("cov_xvx_m2ps", "cov_yvx_m2ps", "cov_vxvx_m2ps2", "cov_vxvy_m2ps2"),
                ("cov_xvy_m2ps", "cov_yvy_m2ps", "cov_vxvy_m2ps2", "cov_vyvy_m2ps2"))


def _track_cov(slots, j: int) -> list[list[float]]:
    """The 4 x 4 covariance of (x, y, vx, vy) a motion filter reported in slot j (its source site's frame)."""
    return [[float(slots[c][j]) for c in row] for row in _COV_COLUMNS]


def _turn(source, target) -> tuple[tuple[float, float], tuple[float, float]]:
    """The 2 x 2 rotation from the source site's axes to the target's (rows), through the world's."""
    cols = [target.turn_to_local(*source.turn_to_world(*e)) for e in ((1.0, 0.0), (0.0, 1.0))]
    return (cols[0][0], cols[1][0]), (cols[0][1], cols[1][1])


def _apply(turn, vx: float, vy: float) -> tuple[float, float]:
    (a, b), (c, d) = turn
    return a * vx + b * vy, c * vx + d * vy


def _turned_cov(turn, cov) -> tuple:
    """J C J^T for J = diag(turn, turn): a track's covariance in the target's axes (16 floats, row by row),
    each entry summed in index order and symmetrised (the rounding of the two halves may differ)."""
    (a, b), (c, d) = turn
    j = [[a, b, 0.0, 0.0], [c, d, 0.0, 0.0], [0.0, 0.0, a, b], [0.0, 0.0, c, d]]
    jc = [[sum(j[r][t] * cov[t][q] for t in range(4)) for q in range(4)] for r in range(4)]
    out = [[sum(jc[r][t] * j[q][t] for t in range(4)) for q in range(4)] for r in range(4)]
    return tuple(0.5 * (out[r][q] + out[q][r]) for r in range(4) for q in range(4))


def _result(config, seed, ctx, serving, gain, snr, pilot, segment_of, events, segments, overhead_ttis, own_errors,
            nees_lists=((), ())):
    n, tti = ctx.n, ctx.tti
    ev = {k: np.asarray(v, dtype=np.int64 if k != "kind" else object) for k, v in events.items()}
    handover = ev["kind"] == "handover"
    pp = np.zeros(ev["tti"].size, dtype=bool)
    if handover.any():
        idx = np.flatnonzero(handover)
        pp[idx] = ping_pongs(ev["tti"][idx], ev["source"][idx], ev["target"][idx], tti=tti,
                             arrivals=ev["resumes_tti"][idx])  # the stay starts when the UE arrives
    ev["ping_pong"] = pp
    linked = serving >= 0
    rate = np.where(linked, vlog2(1.0 + vpow(10.0, np.where(linked, snr, 0.0) / 10.0)), 0.0)
    overhead = overhead_ttis / n
    duration = n * tti
    n_ho = int(handover.sum())
    best = np.max(ctx.best_db, axis=0)
    summary = dict(
        scheme=config.link.scheme, handover=config.handover.policy, seed=seed_label(seed), n_sites=len(config.deployment),
        duration_s=duration, n_tti=n, n_handovers=n_ho, handovers_per_s=n_ho / duration,
        n_ping_pongs=int(pp.sum()), ping_pong_rate=float(pp.sum() / n_ho) if n_ho else 0.0,
        n_handover_failures=int((ev["kind"] == "failure").sum()), n_rlf=int((ev["kind"] == "rlf").sum()),
        n_coverage_losses=int((ev["kind"] == "coverage").sum()),
        interruption_s=float((~linked).sum() * tti), interruption_share=float((~linked).mean()),
        mean_gain=float(gain.mean()), p05_gain=float(np.percentile(gain, 5)),
        frac_below_kappa=float(np.mean(gain < config.link.kappa)),
        pilot_overhead=overhead, spectral_efficiency=float((1.0 - overhead) * rate.mean()) if n else 0.0,
        genie_spectral_efficiency=float(vlog2(1.0 + vpow(10.0, best / 10.0)).mean()),
        mean_position_error_m=_position_error(segments),
        # with cooperation: the serving site's own estimates' error, before the fusion (else the same as above)
        mean_own_position_error_m=(float(np.mean(own_errors)) if own_errors else _position_error(segments))
        if config.cooperative else _position_error(segments),
    )
    if config.cooperative:  # the fusion's consistency: a mean NEES of 2 where the covariances fit the errors
        for who, values in zip(("own", "neighbour"), nees_lists):
            summary[f"n_{who}_estimates"] = len(values)  # none for a DL beam sweep (nr): its mean is then 0
            summary[f"mean_nees_{who}"] = float(np.mean(values)) if len(values) else 0.0
    table = dict(time_s=np.arange(n) * tti, tti=np.arange(n), x_m=ctx.x, y_m=ctx.y, serving=serving, gain=gain,
                 snr_db=snr, best_snr_db=best, pilot=pilot, segment=segment_of)
    return MultiBSResult(config, summary["seed"], table, ev, tuple(segments), summary)


def _position_error(segments) -> float:
    errs = [np.asarray(s["slots"]["position_error_m"])[np.asarray(s["slots"]["trigger"]) != "initial"] for s in segments]
    errs = np.concatenate(errs) if errs else np.array([])
    return float(errs.mean()) if errs.size else float("nan")
