"""The configuration of one simulated link: a frozen, validated :class:`LinkConfig`.

Every choice the chapter leaves open is a field here, with its default and the place it is
documented. Times are given in seconds at this boundary and converted once to whole TTIs by
the engine (the SimPy clock counts TTIs; see :mod:`nfsim.sim.engine`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, fields

import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_choice, check_int, check_keys, check_scalar, short_repr
from ..algorithms.codebook import COMBINERS
from ..algorithms.grid import ANGULAR, RULES
from ..algorithms.tracking import FixedParams, get_scheme
from ..physics import DMA
from ..physics.dma import check_dma

__all__ = ["LinkConfig", "TRAJECTORIES"]

TRAJECTORIES = ("bezier", "straight", "circle")
# the chapter's schemes read their parameters from these top-level fields (kept there for compatibility)
_CHAPTER_PARAMS = tuple(f.name for f in fields(FixedParams))


@dataclass(frozen=True)
class LinkConfig:
    """One TDD link: the array, the scheme, the UE's track, the frame timing, outages and blockage.

    Scheme and Algorithm 2 (defaults: the chapter's Sec. 5)
    -------------------------------------------------------
    scheme : str
        A registered scheme (:func:`nfsim.scheme_names`): the chapter's "adaptive", "fixed",
        "every_tti", "genie" (:mod:`nfsim.algorithms.tracking`) or one registered by the user.
    scheme_options : mapping of scheme name -> mapping
        Parameters of schemes beyond the top-level fields below, by scheme name, e.g.
        ``{"myscheme": {"step": 3}}`` (each validated by that scheme's own parameter class; only
        the entry of ``scheme`` is used, the others are kept so that ``replace(scheme=...)`` works).
    dma : DMA
        The BS array (default: the chapter's Nm = 10, Ne = 200, lambda = 1 cm, z0 = 1 m).
    r0 : float
        Scenario distance from the array centre [m]: where the track starts (straight, circle) or
        where the Bezier control box is centred.
    kappa, delta : float
        QoS gain fraction (0.5) and grid resolution (0.99), in (0, 1).
    pilots : int
        N_p, UL pilots per estimation burst (200); each of the S_r analog configurations gets
        M = floor(N_p / S_r) of them. A burst of N_p pilots must end within the run
        (N_p pilot_symbol_time <= its duration): a longer one is refused when the run starts.
    gamma, speed_threshold, radius_margin, speed_margin : float
        gamma (2), u_th (2.5 m/s), e_c (1.5), e_u (0.5) of Alg. 2 (:class:`nfsim.algorithms.tracking.Alg2Params`).
    angular : {"closed", "exact"}
        Azimuth limit used for c_kappa and the grid: eq. (Dphi) as published, or the exact one.
    combiner : {"centred", "exact", "fresnel"} or None
        Analog combiner of the sweep (None: the sweep's default, "centred", chosen by the planted-answer
        test in tests/test_sweep.py; "exact" is NOTES.md's vertical-path law, "fresnel" eq. (Q_r)).
    grid_rule : {"covering", "published"}
        Algorithm 1 variant (:func:`nfsim.polar_grid`): "covering" (default of the grid module,
        fixes the gaps the published steps 1, 5-6, 14-15 can leave) or "published" (literal).
    refine : bool
        Off-grid refinement of every sweep's estimate (False: the chapter's on-grid estimate): a
        quadratic fit of the matched filter around the best grid point
        (:func:`nfsim.algorithms.codebook.refine_offgrid`). A scheme's plan may ask for it itself.

    Link budget
    -----------
    tx_power_dbm, noise_dbm : float
        UE pilot power P_u (5 dBm) and noise power sigma^2 (-94 dBm) of the UL sweep.
    dl_power_dbm : float
        BS transmit power P_b for the DL SNR model (5 dBm): SNR_DL = P_b PL(r0) (G_opt/P_b) g / sigma^2,
        with PL = (lambda / (4 pi r0))^2 at the true distance and g the relative gain (and the
        blockage loss when the LoS is blocked). G_opt / P_b = N/4 for a lossless DMA.

    Frame timing
    ------------
    tti : float
        One TTI [s] (0.5 ms, the chapter's time step). The SimPy clock counts TTIs.
    pilot_symbol_time, reconfiguration_time : float
        Air time of one pilot and of one analog reconfiguration [s] (1 us each: a full burst of
        200 pilots and a few reconfigurations fits the UL part of one 0.5 ms TTI). A burst lasts
        S_r reconfigurations + pilots_used pilots, rounded up to whole TTIs.
    initial_gap_ttis : int
        TTIs between the two exactly known initial positions (1).

    Trajectory (:mod:`nfsim.sim.mobility`)
    --------------------------------------
    trajectory : {"bezier", "straight", "circle"}
        The track kind (``simulate(..., trajectory=...)`` accepts any sampled track instead).
    speed : float
        Mean speed of a Bezier track, constant speed of a straight or circular one (10 m/s).
    spread, min_range, phi0 : float
        Bezier control box half-width (10 m) and minimum distance from the array axis (2 m);
        phi0 the scenario azimuth (pi/2, broadside).
    n_control, n_steps : int
        Bezier control points (6) and parameter steps (100).
    heading, direction, track_duration : float
        Straight-track direction [rad from the x axis], circle direction (+1: phi grows), and the
        length of straight and circular tracks [s].
    duration : float or None
        Simulated time [s], at most the track's: a run ends at min(duration, track duration).
        None: the whole track. A run spans at least initial_gap_ttis + 2 TTIs (the two known
        initial positions and one tracked TTI): a shorter duration is refused, and so is a track
        that ends sooner (a Bezier track too fast for its length, a short track_duration).

    Outages and blockage
    --------------------
    outage_gain : float
        The UE requests an estimation when its relative gain falls below this (0.1; 0 disables).
    request_delay : float
        UL request delay [s] between the UE noticing the outage and the request reaching the BS
        (1 ms), rounded up to whole TTIs, at least one.
    outage_growth, max_radius_fraction : float
        The search radius of the k-th consecutive outage-triggered slot is multiplied by
        outage_growth**k (2), capped at max_radius_fraction * r_hat (0.5).
    blockage_rate, blockage_mean_duration : float
        Random LoS blockages: Poisson starts at this rate [1/s] (0: off) with exponential durations
        of this mean [s] (50 ms).
    blockages : tuple of (start_s, duration_s)
        Forced blockages at known times (in addition to the random ones).
    blockage_loss_db : float
        LoS attenuation while blocked (30 dB), in the DL SNR and in the UL channel of a burst.
    environment : nfsim.scenes.Environment or mapping, optional
        A ray-traced scene (Sionna RT, the ``rt`` extra) as the propagation environment: the track's
        multipath channel, its LoS occluded by the scene's geometry, and the gains against the best
        focused beam on that channel (:mod:`nfsim.sim.scene_link`). None (default): the chapter's LoS
        plus one drawn scatterer.

    Fixed benchmark
    ---------------
    t_fix, dr_fix, dphi_fix : float or None
        T_fix [s], Dr_fix [m], Dphi_fix [rad] of the ``fixed`` scheme. None: derived from an
        ``adaptive`` run with the same configuration and seed (NOTES.md "Benchmark": the mean of
        T_c, of (Delta^- + Delta^+)/2 at delta and of Delta_delta(phi) over its estimation slots),
        recorded in ``RunResult.derived``.

    The parameters of the run's scheme, validated, are ``config.params`` (an instance of the
    scheme's parameter class).
    """

    scheme: str = "adaptive"
    dma: DMA = field(default_factory=DMA)
    r0: float = 25.0
    kappa: float = 0.5
    delta: float = 0.99
    pilots: int = 200
    gamma: float = 2.0
    speed_threshold: float = 2.5
    radius_margin: float = 1.5
    speed_margin: float = 0.5
    angular: str = "closed"
    combiner: str | None = None
    grid_rule: str = "covering"
    refine: bool = False
    tx_power_dbm: float = 5.0
    noise_dbm: float = -94.0
    dl_power_dbm: float = 5.0
    tti: float = 0.5e-3
    pilot_symbol_time: float = 1e-6
    reconfiguration_time: float = 1e-6
    initial_gap_ttis: int = 1
    trajectory: str = "bezier"
    speed: float = 10.0
    spread: float = 10.0
    min_range: float = 2.0
    phi0: float = float(np.pi / 2)
    n_control: int = 6
    n_steps: int = 100
    heading: float = 0.0
    direction: float = 1.0
    track_duration: float = 2.0
    duration: float | None = None
    outage_gain: float = 0.1
    request_delay: float = 1e-3
    outage_growth: float = 2.0
    max_radius_fraction: float = 0.5
    blockage_rate: float = 0.0
    blockage_mean_duration: float = 0.05
    blockages: tuple = ()
    blockage_loss_db: float = 30.0
    t_fix: float | None = None
    dr_fix: float | None = None
    dphi_fix: float | None = None
    scheme_options: tuple = ()
    environment: object = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        spec = get_scheme(self.scheme)
        check_choice("trajectory", self.trajectory, TRAJECTORIES)
        check_choice("angular", self.angular, ANGULAR)
        if isinstance(self.dma, dict):
            set_(self, "dma", DMA.from_dict(self.dma))
        check_dma(self.dma)
        check_choice("combiner", self.combiner, COMBINERS, none=True)
        check_choice("grid_rule", self.grid_rule, tuple(RULES))
        if not isinstance(self.refine, (bool, np.bool_)):
            raise NfsimTypeError(f"'refine' must be True or False (got {short_repr(self.refine)})")
        set_(self, "refine", bool(self.refine))
        checks = {
            "r0": dict(gt=abs(self.dma.centre_offset)),
            # upper bounds (here and below): far beyond any use, below where float64 distances
            # or 10^(dBm/10) powers overflow, a draw loop never ends or a track exhausts the memory
            "tx_power_dbm": dict(ge=-500.0, le=500.0),
            "noise_dbm": dict(ge=-500.0, le=500.0),
            "dl_power_dbm": dict(ge=-500.0, le=500.0),
            "tti": dict(gt=0.0),
            "pilot_symbol_time": dict(ge=0.0),
            "reconfiguration_time": dict(ge=0.0),
            "speed": dict(gt=0.0),
            "spread": dict(gt=0.0),
            "min_range": dict(gt=0.0),
            "phi0": dict(gt=0.0, lt=float(np.pi)),
            "heading": {},
            "direction": {},
            "track_duration": dict(gt=0.0),
            "outage_gain": dict(ge=0.0, lt=1.0),
            "request_delay": dict(ge=0.0),
            "blockage_rate": dict(ge=0.0),
            "blockage_mean_duration": dict(gt=0.0),
            "blockage_loss_db": dict(ge=0.0),
        }
        for name, bounds in checks.items():
            if name == "r0" and not isinstance(self.r0, bool) and isinstance(self.r0, numbers.Real) \
                    and self.r0 == self.r0 and not self.r0 > abs(self.dma.centre_offset):
                offset = abs(self.dma.centre_offset)
                raise NfsimValueError(
                    f"'r0' must be > {offset:g} (got {self.r0!r}): no UE is nearer the array centre than the UE plane is, "
                    f"{offset:g} m away (|z0 + (N_e - 1) d_e / 2| with z0 = {self.dma.height:g} m, "
                    f"N_e = {self.dma.n_elements}, d_e = {self.dma.element_spacing:g} m)")
            set_(self, name, check_scalar(name, getattr(self, name), **bounds))
        for name in ("kappa", "delta"):
            set_(self, name, check_scalar(name, getattr(self, name), gt=0.0, lt=1.0))  # a fraction, one number
        if self.r0 > 1e9:
            raise NfsimValueError(f"'r0' must be <= 1e+09 m (got {self.r0!r})")
        set_(self, "pilots", check_int("pilots", self.pilots, ge=1))
        set_(self, "initial_gap_ttis", check_int("initial_gap_ttis", self.initial_gap_ttis, ge=1))
        set_(self, "n_control", check_int("n_control", self.n_control, ge=2, le=100))
        set_(self, "n_steps", check_int("n_steps", self.n_steps, ge=2, le=10**5))
        if self.blockage_rate > 1.0 / self.tti:  # faster than one blockage per TTI: an endless draw loop
            raise NfsimValueError(f"'blockage_rate' must be <= 1 / tti = {1.0 / self.tti:g} per s (got {self.blockage_rate!r})")
        if self.direction == 0:
            raise NfsimValueError("'direction' must be +1 or -1 (got 0.0)")
        if self.duration is not None:
            set_(self, "duration", check_scalar("duration", self.duration, gt=0.0))
            shortest = (self.initial_gap_ttis + 1) * self.tti  # the two known positions and one tracked TTI
            if self.duration < shortest * (1 - 1e-9):
                raise NfsimValueError(f"'duration' must be >= {shortest:g} s, {self.initial_gap_ttis + 2} TTIs of "
                                      f"{self.tti:g} s (got {self.duration!r})")
        # the chapter's scheme parameters, whatever the scheme: validated by their own class
        chapter = FixedParams(**{name: getattr(self, name) for name in _CHAPTER_PARAMS})
        for name in _CHAPTER_PARAMS:
            set_(self, name, getattr(chapter, name))
        set_(self, "blockages", _blockages(self.blockages))
        options = _scheme_options(self.scheme_options)
        set_(self, "scheme_options", options)
        set_(self, "params", _params(self, spec, dict(options).get(self.scheme, ())))
        set_(self, "environment", _environment(self))

    # -- construction helpers -------------------------------------------------------------------
    @classmethod
    def from_dict(cls, values: dict) -> "LinkConfig":
        """Build from a mapping (e.g. a TOML table), refusing unknown keys by name; ``dma`` may be a mapping."""
        if not isinstance(values, dict):
            raise NfsimTypeError(f"'values' must be a dict (got {type(values).__name__})")
        check_keys("LinkConfig field", values, {f.name for f in fields(cls)})
        return cls(**values)

    def to_dict(self) -> dict:
        """The fields as plain Python values (``dma`` as a mapping); ``from_dict(to_dict())`` round-trips."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["dma"] = {f.name: getattr(self.dma, f.name) for f in fields(self.dma)}
        out["blockages"] = [list(b) for b in self.blockages]
        out["scheme_options"] = {name: dict(opts) for name, opts in self.scheme_options}
        if self.environment is None:  # a link in free space: the mapping it always had
            del out["environment"]
        else:
            out["environment"] = self.environment.to_dict()
        return out

    def replace(self, **changes) -> "LinkConfig":
        """A copy with some fields changed (validated again; unknown names refused)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        check_keys("LinkConfig field", changes, values)
        values.update(changes)
        return LinkConfig(**values)

    def options_for(self, scheme: str) -> dict:
        """The ``scheme_options`` entry of one scheme, as a dict (empty if none)."""
        return dict(dict(self.scheme_options).get(scheme, ()))

    # -- derived integer timing ---------------------------------------------------------------
    @property
    def request_delay_ttis(self) -> int:
        """The UL request delay in whole TTIs: ceil(request_delay / tti), at least one.

        At least one TTI, so a request can never land in the TTI whose beam it complains about.
        """
        return max(1, math.ceil(self.request_delay / self.tti - 1e-9))

    def burst_ttis(self, n_levels: int, pilots_used: int) -> int:
        """TTIs occupied by a burst: ceil((S_r reconfigurations + pilots) air time / tti), at least one."""
        return self.air_ttis(n_levels * self.reconfiguration_time + pilots_used * self.pilot_symbol_time)

    def air_ttis(self, air_time: float) -> int:
        """TTIs a burst of ``air_time`` seconds occupies: ceil(air_time / tti), at least one."""
        return max(1, math.ceil(air_time / self.tti - 1e-9))


_LINK_FIELDS = frozenset(f.name for f in fields(LinkConfig))


def _frozen_value(name: str, value):
    """TOML arrays become tuples so that a config stays hashable; a table (a mapping) is refused."""
    if isinstance(value, (list, tuple)):
        return tuple(_frozen_value(name, v) for v in value)
    if not isinstance(value, (numbers.Number, str)) or isinstance(value, complex):
        raise NfsimTypeError(f"'{name}' must be a number, a string, a boolean or an array of them (got {short_repr(value)})")
    return value


def _scheme_options(value) -> tuple:
    """``scheme_options`` as sorted (scheme, ((name, value), ...)) pairs: hashable, order-independent."""
    if isinstance(value, tuple) and all(isinstance(v, tuple) and len(v) == 2 for v in value):
        value = {name: dict(opts) for name, opts in value}
    if not isinstance(value, dict):
        raise NfsimTypeError(f"'scheme_options' must be a mapping of scheme name -> mapping (got {short_repr(value)})")
    out = []
    for name, opts in value.items():
        spec = get_scheme(name)
        if not isinstance(opts, dict):
            raise NfsimTypeError(f"'scheme_options.{name}' must be a mapping of parameters (got {short_repr(opts)})")
        for key in opts:
            if key in _LINK_FIELDS:
                raise NfsimValueError(f"'scheme_options.{name}.{key}' is a LinkConfig field: set LinkConfig.{key} instead")
        check_keys(f"'{name}' parameter", opts, [n for n in spec.param_names if n not in _LINK_FIELDS])
        out.append((name, tuple(sorted((k, _frozen_value(f"scheme_options.{name}.{k}", v)) for k, v in opts.items()))))
    return tuple(sorted(out))


def _params(config: "LinkConfig", spec, options: tuple):
    """The scheme's parameters: the chapter's (gamma, speed_threshold, ...) from the LinkConfig fields, the others
    from its options. Another parameter named like a LinkConfig field would be ambiguous and is refused."""
    values = dict(options)
    for name in spec.param_names:
        if name in _CHAPTER_PARAMS:
            values[name] = getattr(config, name)
        elif name in _LINK_FIELDS:
            raise NfsimValueError(f"the '{spec.name}' parameter '{name}' has the name of a LinkConfig field: "
                                  "a scheme's own parameter needs another name")
    return spec.make_params(values)


def _environment(config: "LinkConfig"):
    """``environment``: None (the chapter's channel) or a ray-traced scene (:class:`nfsim.scenes.Environment`, or
    a mapping of its fields). A scene blocks the LoS by its geometry and is the only scatterer, so the drawn
    blockages are refused with it."""
    value = config.environment
    if value is None:
        return None
    from ..scenes import Environment

    env = Environment.from_dict(value) if isinstance(value, dict) else value
    if not isinstance(env, Environment):
        raise NfsimTypeError("'environment' must be an nfsim.scenes.Environment or a mapping "
                             f"(got {short_repr(value)})")
    if config.blockage_rate > 0 or config.blockages:
        raise NfsimValueError("'blockage_rate' must be 0 and 'blockages' empty with an environment: its geometry "
                              f"blocks the LoS (got blockage_rate={config.blockage_rate!r}, blockages={list(config.blockages)!r})")
    return env


def _blockages(value) -> tuple:
    try:
        items = [tuple(b) for b in value]
    except TypeError as exc:
        raise NfsimTypeError(f"'blockages' must be a sequence of (start_s, duration_s) pairs (got {value!r})") from exc
    out = []
    for item in items:
        if len(item) != 2:
            raise NfsimValueError(f"'blockages' must hold (start_s, duration_s) pairs (got {item!r})")
        start = check_scalar("blockages start", item[0], ge=0.0)
        length = check_scalar("blockages duration", item[1], gt=0.0)
        out.append((start, length))
    return tuple(out)
