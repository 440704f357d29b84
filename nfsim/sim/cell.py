"""Many users on one DMA base station (the chapter's first future direction): :class:`CellConfig`, its results.

:func:`nfsim.sim.engine.simulate_cell` runs a cell (``nfsim.simulate`` does, given a CellConfig).

The model (README "Many users on one base station"):

- **K UEs**, each with its own track (its own Bezier draw in its own box), its own tracking state
  and scheme (any registered scheme; mixed schemes allowed), its own random streams
  (:func:`nfsim.sim.streams.ue_streams`: UE u's streams depend on (seed, u) only, so UE 0 of a
  cell of one is today's single link, bit for bit, and a UE present in two cells of different K
  draws from the same streams: the same track with ``layout = "same"``, the same draws placed in a
  box that moves with K with ``"azimuth"``).
- **One analog front end.** The DMA holds one set of Lorentzian weights at a time, so the UL pilot
  bursts (S_r reconfigurations and their pilots) are serialised by the base station's front end
  (:class:`~nfsim.sim.base_station.FrontEnd`); a due burst that finds it busy waits, chosen by a
  scheduler (:mod:`nfsim.sim.schedulers`: ``fifo``, ``round_robin``, ``edf``), while the UE's beam
  goes stale and its exact per-TTI gain keeps falling.
- **Downlink: FDMA with frequency-selective beamforming** (the chapter's suggestion). Each UE
  keeps its own beam on its own subband, a share w_u of the band (``shares``; default 1 / K each);
  beams of different subbands do not interfere, and the BS's DL power is split like the band, so
  each UE's SNR is the single link's (power and noise both scale with w_u). *This is the model's
  assumption*: a DMA's frequency response lets it realise a different beam per subband.
- **TDD air time is shared**: while the front end sweeps for one UE it serves no DL for any of
  them, and a moving beam's refocus (one analog reconfiguration) interrupts every subband. The
  cell's pilot overhead is the air time of all bursts and refocuses together over the run;
  UE u's spectral efficiency is w_u (1 - cell overhead) mean_k log2(1 + SNR_u,k), the cell's the
  sum over its UEs.
- **Layout.** ``layout = "azimuth"`` (default) spreads the users' boxes evenly in azimuth over
  ``azimuth_span`` (120 degrees: +-60 degrees about the link's ``phi0``, the array's useful field
  of view) at the link's r0: UE u at phi0 + (u + 1/2 - K/2) span / K (a cell of one stays at
  phi0). ``"same"``: every box at phi0. A user's own ``phi0`` (or any field) in ``users`` wins.
  A Bezier box keeps every point ``min_range`` from the array axis, so boxes near the edge of the
  field of view are smaller at short range.
- **Duration**: each UE until its own track ends (or the link's ``duration``): it then leaves the
  cell; the cell runs until the last one leaves, and its overhead is over that time.

Results (:class:`CellResult`): ``runs[u]`` is UE u's :class:`~nfsim.sim.results.RunResult` (its
``pilot`` column marks every UE's bursts, the TTIs without DL for anyone; its own summary's
``pilot_overhead`` and ``spectral_efficiency`` count only its own bursts, as if alone); ``users``
has one row per UE (:data:`UE_FIELDS`: ``kappa_ok`` is at most 5 % of its TTIs below kappa,
lateness and queueing in TTIs over its bursts, ``spectral_efficiency`` the cell's
w_u (1 - cell overhead) E[log2(1 + SNR)]); ``summary`` the cell (:data:`CELL_FIELDS`: gains pooled
over every UE's TTIs, ``share_users_ok`` the share of UEs with ``kappa_ok``, ``miss_rate`` the
deadline misses over all bursts, ``mean_lateness_s`` / ``mean_queue_s`` means over all bursts
(on-time ones count 0), ``front_end_busy`` the share of TTIs with a burst on air).

Deadlines (:class:`~nfsim.sim.base_station.Burst`): a scheduled burst's deadline is the TTI its
scheme's coherence interval expires, an outage request's its arrival; a burst that starts after
its deadline is a **deadline miss** (lateness = start - deadline), its queueing delay start - due.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd

from .._validate import NfsimTypeError, NfsimValueError, check_choice, check_int, check_scalar, short_repr
from ..algorithms.beamformers import beamformer_names, get_beamformer
from ..physics.fmath import vlog10, vlog2, vpow
from .config import LinkConfig
from .ldma import LDMA_UNFOCUSED_SCHEMES
from .schedulers import scheduler_names
from .size import MAX_USERS

__all__ = ["CellConfig", "CellResult", "cell_tables", "burst_columns", "ACCESS_MODES", "COHERENCE_RULES", "LAYOUTS", "UE_FIELDS",
           "CELL_FIELDS", "LDMA_UE_FIELDS", "LDMA_CELL_FIELDS"]

LAYOUTS = ("azimuth", "same")
ACCESS_MODES = ("fdma", "ldma")
GROUPINGS = ("one", "auto")  # LDMA: every UE in one design, or the time-shared groups of the safeguard
COHERENCE_RULES = ("gain", "sinr")  # LDMA: when a UE's next estimation is due (its scheme's rule, or also its SINR's)

# a user may not change what the one base station fixes for all of them (its array, its frame, its
# front end's switching time, how long the cell runs)
_SHARED = ("dma", "tti", "duration", "reconfiguration_time")

UE_FIELDS = (
    "ue", "scheme", "r0_m", "phi0_rad", "share", "mean_gain", "p05_gain", "min_gain", "frac_below_kappa", "kappa_ok",
    "n_estimations", "n_outage_requests", "n_bursts", "deadline_misses", "mean_lateness_ttis", "max_lateness_ttis",
    "mean_queue_ttis", "max_queue_ttis", "own_pilot_overhead", "n_refocus", "spectral_efficiency",
)
CELL_FIELDS = (
    "n_users", "scheduler", "layout", "duration_s", "n_tti", "mean_gain", "p05_gain", "worst_frac_below_kappa",
    "share_users_ok", "n_bursts", "deadline_misses", "miss_rate", "mean_lateness_s", "max_lateness_s",
    "mean_queue_s", "max_queue_s", "front_end_busy", "pilot_overhead", "sum_spectral_efficiency", "n_events",
    "wall_time_s",
)

# the downlink's columns (both access modes): per UE its SINR (dB) over its TTIs (FDMA: its SNR, no
# interference); per cell the access, the designs and their cost (FDMA: none), the worst UE's SE
LDMA_UE_FIELDS = ("mean_sinr_db", "p05_sinr_db")
LDMA_CELL_FIELDS = ("access", "beamformer", "n_designs", "design_time_s", "mean_sinr_db", "worst_spectral_efficiency")

# a UE "keeps kappa" if at most this share of its TTIs is below kappa (the 95 % criterion)
KAPPA_OK_SHARE = 0.05


@dataclass(frozen=True)
class CellConfig:
    """A cell: one base station (its DMA, frame and front-end scheduler) and its K users (module docstring).

    Parameters
    ----------
    link : LinkConfig or dict
        What every user shares and the defaults of each user's own fields (scheme, r0, speed, ...).
    users : int or sequence of dict
        K users on the link's defaults, or one mapping per user of :class:`LinkConfig` fields that
        user changes (e.g. ``{"scheme": "predictive", "r0": 15}``); ``dma``, ``tti``, ``duration``
        and ``reconfiguration_time`` belong to the base station and cannot differ per user.
    scheduler : str
        The front end's queue discipline (:func:`nfsim.sim.scheduler_names`).
    layout : {"azimuth", "same"}
        Where the users' boxes are (module docstring).
    azimuth_span : float
        The azimuth range [rad] the ``"azimuth"`` layout spreads the boxes over (2 pi / 3).
    shares : sequence of float, optional
        Each user's DL bandwidth share (normalised to sum 1); default 1 / K each (FDMA only).
    access : {"fdma", "ldma"}
        The downlink: each UE on its own subband (``"fdma"``, the module docstring) or every UE on
        the whole band at once through one multi-user design (``"ldma"``: :mod:`nfsim.sim.ldma`;
        K <= N_m, schemes with focused beams).
    beamformer : str
        LDMA's design (:func:`nfsim.algorithms.beamformer_names`), made from the BS's estimates.
    beamformer_options : dict, optional
        The design's options (e.g. ``{"max_iterations": 200}`` for ``sum_rate``).
    precoder_latency : float
        Seconds from a new estimate to its design serving (LDMA; rounded up to whole TTIs).
    groups : {"one", "auto"}
        LDMA's users at once (``"one"``: every UE in one design) or the "fewer users" safeguard
        (``"auto"``: every ``regroup_interval`` the BS splits the UEs into the G time-shared groups,
        G in 1, 2, 4, ... and K, with the largest sum SE at its estimates, each group one design on
        1/G of the band; G = K is FDMA: :func:`nfsim.algorithms.choose_access`).
    regroup_interval : float
        Seconds between two grouping decisions (``groups = "auto"``).
    coherence : {"gain", "sinr"}
        When a UE's next estimation is due in an LDMA cell: its scheme's own rule on its beam's gain
        (``"gain"``), or also when its SINR coherence expires under the design of every UE's current
        beam (``"sinr"``: :class:`nfsim.sim.ldma.SinrRule`, Algorithm 2's rule on the SINR).
    """

    link: LinkConfig = field(default_factory=LinkConfig)
    users: int | tuple = 1
    scheduler: str = "fifo"
    layout: str = "azimuth"
    azimuth_span: float = 2.0 * math.pi / 3.0
    shares: tuple | None = None
    access: str = "fdma"
    beamformer: str = "focused_zf"
    beamformer_options: dict | None = None
    precoder_latency: float = 0.0
    groups: str = "one"
    regroup_interval: float = 0.01
    coherence: str = "gain"
    configs: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        link = self.link
        if isinstance(link, dict):
            link = LinkConfig.from_dict(link)
        elif not isinstance(link, LinkConfig):
            raise NfsimTypeError(f"'link' must be a LinkConfig or a dict (got {type(link).__name__})")
        set_(self, "link", link)
        users = self.users
        if isinstance(users, (list, tuple)):
            if not users:
                raise NfsimValueError("'users' must hold at least one user (got an empty list)")
            for u, spec in enumerate(users):
                if not isinstance(spec, dict):
                    raise NfsimTypeError(f"'users[{u}]' must be a mapping of LinkConfig fields (got {short_repr(spec)})")
            overrides = tuple(dict(spec) for spec in users)
        else:
            overrides = tuple({} for _ in range(check_int("users", users, ge=1, le=MAX_USERS)))
        if len(overrides) > MAX_USERS:
            raise NfsimValueError(f"'users' must hold at most {MAX_USERS} users (got {len(overrides)})")
        set_(self, "users", overrides if isinstance(users, (list, tuple)) else len(overrides))
        check_choice("scheduler", self.scheduler, scheduler_names())
        check_choice("layout", self.layout, LAYOUTS)
        set_(self, "azimuth_span", check_scalar("azimuth_span", self.azimuth_span, gt=0.0, lt=math.pi))
        k = len(overrides)
        if self.shares is not None and self.access == "ldma":
            raise NfsimValueError("'shares' splits the band (access 'fdma'); access 'ldma' serves every user on "
                                  f"the whole band (got shares {short_repr(self.shares)})")
        if self.shares is not None:
            shares = self.shares if isinstance(self.shares, (list, tuple)) else (self.shares,)
            if len(shares) != k:
                raise NfsimValueError(f"'shares' must hold one share per user ({k}) (got {len(shares)})")
            shares = tuple(check_scalar(f"shares[{u}]", w, gt=0.0) for u, w in enumerate(shares))
            total = sum(shares)
            set_(self, "shares", tuple(w / total for w in shares))
        configs = []
        for u, spec in enumerate(overrides):
            for name in _SHARED:
                if name in spec:
                    raise NfsimValueError(f"'users[{u}].{name}' cannot differ per user: the base station's "
                                          f"'link.{name}' holds for every user (got {short_repr(spec[name])})")
            changes = dict(spec)
            if self.layout == "azimuth" and "phi0" not in changes:
                changes["phi0"] = link.phi0 + (u + 0.5 - 0.5 * k) * self.azimuth_span / k
            try:
                configs.append(link.replace(**changes) if changes else link)
            except (NfsimValueError, NfsimTypeError) as exc:
                raise type(exc)(f"users[{u}]: {exc}") from None
        set_(self, "configs", tuple(configs))
        self._check_access(k)

    def _check_access(self, k: int) -> None:
        set_ = object.__setattr__
        check_choice("access", self.access, ACCESS_MODES)
        check_choice("beamformer", self.beamformer, beamformer_names())
        set_(self, "precoder_latency", check_scalar("precoder_latency", self.precoder_latency, ge=0.0, le=1e3))
        check_choice("groups", self.groups, GROUPINGS)
        check_choice("coherence", self.coherence, COHERENCE_RULES)
        set_(self, "regroup_interval", check_scalar("regroup_interval", self.regroup_interval, gt=0.0, le=1e3))
        options = self.beamformer_options
        if options is not None and not isinstance(options, dict) and not hasattr(options, "__dataclass_fields__"):
            raise NfsimTypeError(f"'beamformer_options' must be a mapping of the design's options "
                                 f"(got {short_repr(options)})")
        # refuses an unknown or bad option by name; kept as the design's frozen options (hashable)
        set_(self, "beamformer_options", get_beamformer(self.beamformer).make_options(options))
        if self.access != "ldma":
            if self.groups != "one":
                raise NfsimValueError(f"'groups' time-shares LDMA designs (access 'ldma'); access 'fdma' already "
                                      f"gives each UE its own subband (got groups {self.groups!r})")
            if self.coherence != "gain":
                raise NfsimValueError(f"'coherence' 'sinr' times the estimations by the SINR under an LDMA design "
                                      f"(access 'ldma'); with access 'fdma' nothing interferes (got {self.coherence!r})")
            return
        if self.coherence == "sinr" and self.groups != "one":
            raise NfsimValueError("'coherence' 'sinr' takes the design of every UE at once (groups 'one'); the "
                                  f"time-shared groups change at each grouping decision (got groups {self.groups!r})")
        nm = self.link.dma.n_microstrips
        if k > nm:
            raise NfsimValueError(f"'users' must be at most the DMA's {nm} RF chains (n_microstrips) for access "
                                  f"'ldma' (got {k})")
        for u, cfg in enumerate(self.configs):
            if cfg.scheme in LDMA_UNFOCUSED_SCHEMES:
                raise NfsimValueError(f"'users[{u}].scheme' must serve focused beams for access 'ldma' (got "
                                      f"{cfg.scheme!r}: its beams are plane waves)")

    @property
    def n_users(self) -> int:
        return len(self.configs)

    def share(self, u: int) -> float:
        """UE u's DL bandwidth share."""
        return self.shares[u] if self.shares is not None else 1.0 / self.n_users

    def replace(self, **changes) -> "CellConfig":
        """A copy with some fields changed (validated again)."""
        values = dict(link=self.link, users=self.users, scheduler=self.scheduler, layout=self.layout,
                      azimuth_span=self.azimuth_span, shares=self.shares, access=self.access,
                      beamformer=self.beamformer, beamformer_options=self.beamformer_options,
                      precoder_latency=self.precoder_latency, groups=self.groups,
                      regroup_interval=self.regroup_interval)
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise NfsimTypeError(f"unknown CellConfig field {unknown[0]!r} (known: {', '.join(sorted(values))})")
        values.update(changes)
        return CellConfig(**values)


@dataclass(frozen=True, eq=False)
class CellResult:
    """One simulated cell: each UE's :class:`RunResult` (``runs``), the per-UE rows and the cell summary.

    ``tti`` and ``slots`` are the UEs' tables stacked (their ``ue`` column tells them apart),
    ``bursts`` the front end's log (one row per burst: ue, start, ttis, air_time_s, due, deadline,
    lateness_ttis, queue_ttis), ``users`` one row per UE (:data:`UE_FIELDS`, :data:`LDMA_UE_FIELDS`),
    ``summary`` the cell's values (:data:`CELL_FIELDS`, :data:`LDMA_CELL_FIELDS`), ``sinr`` an LDMA
    cell's per-TTI SINRs.
    """

    config: CellConfig
    seed: object
    runs: tuple
    users: pd.DataFrame
    summary: dict
    burst_columns: dict
    n_events: int
    wall_time_s: float
    ldma_columns: dict | None = None

    @cached_property
    def tti(self) -> pd.DataFrame:
        return pd.concat([run.tti for run in self.runs], ignore_index=True)

    @cached_property
    def slots(self) -> pd.DataFrame:
        return pd.concat([run.slots for run in self.runs], ignore_index=True)

    @cached_property
    def bursts(self) -> pd.DataFrame:
        return pd.DataFrame(self.burst_columns)

    @cached_property
    def sinr(self) -> pd.DataFrame | None:
        """An LDMA cell's downlink, one row per (UE, TTI) present: ue, tti, sinr_db, design (None for FDMA)."""
        return None if self.ldma_columns is None else pd.DataFrame(self.ldma_columns)

    def __repr__(self) -> str:
        s = self.summary
        return (f"CellResult(n_users={s['n_users']}, scheduler={s['scheduler']!r}, n_tti={s['n_tti']}, "
                f"share_users_ok={s['share_users_ok']:.3f}, pilot_overhead={s['pilot_overhead']:.4f})")


def burst_columns(front_end, tti_s: float) -> dict:
    b = front_end.bursts
    start = np.array([x.start for x in b], dtype=np.int64)
    due = np.array([x.due for x in b], dtype=np.int64)
    deadline = np.array([x.deadline for x in b], dtype=np.int64)
    return dict(ue=np.array([x.ue for x in b], dtype=np.int64), start=start,
                ttis=np.array([x.ttis for x in b], dtype=np.int64),
                air_time_s=np.array([x.air_time for x in b], dtype=float), due=due, deadline=deadline,
                lateness_ttis=np.maximum(start - deadline, 0), queue_ttis=start - due)


def cell_tables(cell: CellConfig, runs, bursts: dict, n_tti: int, n_events: int,
                ldma: dict | None = None) -> tuple[pd.DataFrame, dict]:
    """The per-UE rows and the cell's summary (module docstring: overhead and spectral efficiency).

    ``ldma``: an LDMA cell's downlink (:func:`nfsim.sim.ldma.ldma_downlink`'s info): each UE's rate is
    then log2(1 + SINR) on the whole band, and the tables gain :data:`LDMA_UE_FIELDS` and
    :data:`LDMA_CELL_FIELDS`.
    """
    base = cell.link
    tti_s = base.tti
    duration_s = n_tti * tti_s
    refocus = [int(np.asarray(run.tti_columns["refocus"]).sum()) for run in runs]
    air = float(bursts["air_time_s"].sum()) + sum(refocus) * base.reconfiguration_time
    overhead = air / duration_s
    rows, all_db = [], []
    for u, (run, cfg) in enumerate(zip(runs, cell.configs)):
        s = run.summary
        mine = bursts["ue"] == u
        late, queue = bursts["lateness_ttis"][mine], bursts["queue_ttis"][mine]
        if ldma is None:  # its subband: no interference, the single link's SNR
            sinr_db = np.asarray(run.tti_columns["snr_db"])
            rate = vlog2(1.0 + vpow(10.0, sinr_db / 10.0))
            share = cell.share(u)
        else:  # every UE on the whole band, or its group's 1/G of it (the safeguard): its share each TTI
            sinr = ldma["sinr"][u]
            part = ldma["share"][u]
            rate, share = part * vlog2(1.0 + sinr), float(part.mean()) if part.size else 1.0
            sinr_db = 10.0 * vlog10(np.maximum(sinr, 1e-300))
        all_db.append(sinr_db)
        extra = dict(mean_sinr_db=float(sinr_db.mean()), p05_sinr_db=float(np.percentile(sinr_db, 5)))
        rows.append(dict(
            ue=u, scheme=cfg.scheme, r0_m=cfg.r0, phi0_rad=cfg.phi0, share=share, mean_gain=s["mean_gain"],
            p05_gain=s["p05_gain"], min_gain=s["min_gain"], frac_below_kappa=s["frac_below_kappa"],
            kappa_ok=bool(s["frac_below_kappa"] <= KAPPA_OK_SHARE), n_estimations=s["n_estimations"],
            n_outage_requests=s["n_outage_requests"], n_bursts=int(mine.sum()),
            deadline_misses=int((late > 0).sum()), mean_lateness_ttis=float(late.mean()) if late.size else 0.0,
            max_lateness_ttis=int(late.max()) if late.size else 0,
            mean_queue_ttis=float(queue.mean()) if queue.size else 0.0,
            max_queue_ttis=int(queue.max()) if queue.size else 0, own_pilot_overhead=s["pilot_overhead"],
            n_refocus=refocus[u], spectral_efficiency=float((share if ldma is None else 1.0) * (1.0 - overhead)
                                                            * rate.mean()), **extra,
        ))
    users = pd.DataFrame(rows, columns=list(UE_FIELDS) + list(LDMA_UE_FIELDS))
    gains = np.concatenate([np.asarray(run.tti_columns["gain"]) for run in runs])
    late, queue = bursts["lateness_ttis"], bursts["queue_ttis"]
    n_b = int(late.size)
    busy = float(bursts["ttis"].sum()) / n_tti
    summary = dict(
        n_users=len(runs), scheduler=cell.scheduler, layout=cell.layout, duration_s=duration_s, n_tti=n_tti,
        mean_gain=float(gains.mean()), p05_gain=float(np.percentile(gains, 5)),
        worst_frac_below_kappa=float(users["frac_below_kappa"].max()),
        share_users_ok=float(users["kappa_ok"].mean()), n_bursts=n_b, deadline_misses=int((late > 0).sum()),
        miss_rate=float((late > 0).mean()) if n_b else 0.0,
        mean_lateness_s=float(late.mean()) * tti_s if n_b else 0.0,
        max_lateness_s=float(late.max()) * tti_s if n_b else 0.0,
        mean_queue_s=float(queue.mean()) * tti_s if n_b else 0.0,
        max_queue_s=float(queue.max()) * tti_s if n_b else 0.0,
        front_end_busy=busy, pilot_overhead=overhead,
        sum_spectral_efficiency=float(users["spectral_efficiency"].sum()), n_events=int(n_events),
        wall_time_s=float("nan"),
    )
    summary.update(access=cell.access, beamformer=cell.beamformer if ldma is not None else "",
                   n_designs=int(ldma["n_designs"]) if ldma is not None else 0,
                   design_time_s=float(ldma["design_time_s"]) if ldma is not None else 0.0,
                   mean_sinr_db=float(np.concatenate(all_db).mean()),
                   worst_spectral_efficiency=float(users["spectral_efficiency"].min()))
    return users, summary

