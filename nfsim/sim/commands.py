"""The simulator's CLI commands: ``nfsim simulate ...`` (one run, prints its summary) and ``nfsim compare``.

``nfsim compare`` (the default command of ``nfsim`` without arguments) runs the registered
schemes marked for comparison (the chapter's four and the trajectory-aware ``predictive``) on the
default DMA over the same seeded Bezier track and prints one line per scheme. ``--users K`` runs
one seeded cell of K UEs instead, with every scheduler and the adaptive and predictive schemes
side by side (:mod:`nfsim.sim.cell`). Scheme names come from the registry
(:func:`nfsim.scheme_names`), so a scheme registered before the parser is built is a choice.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import tomllib

import pandas as pd

from .._validate import NfsimTypeError, NfsimValueError, check_output_file
from ..algorithms.tracking import get_scheme, scheme_names, schemes
from ..algorithms.beamformers import beamformer_names
from .cell import CellConfig
from .config import TRAJECTORIES, LinkConfig
from .engine import simulate, simulate_cell
from .multi_bs import MultiBSConfig, get_handover, handover_names, simulate_multi_bs
from .schedulers import scheduler_names

__all__ = ["add_sim_commands", "compare_schemes", "compare_schedulers", "format_summary", "COMPARE_COLUMNS",
           "CELL_COLUMNS", "default_schemes"]

COMPARE_COLUMNS = ("mean_gain", "p05_gain", "frac_below_kappa", "n_estimations", "mean_interval_s",
                   "pilot_overhead", "spectral_efficiency", "mean_position_error_m", "wall_time_s")


def _link_args(p: argparse.ArgumentParser, *, duration: float | None) -> None:
    g = p.add_argument_group("link (defaults: the chapter's)")
    g.add_argument("--r0", type=float, default=25.0, help="scenario distance from the array centre [m]")
    g.add_argument("--kappa", type=float, default=0.5, help="QoS gain fraction in (0, 1)")
    g.add_argument("--delta", type=float, default=0.99, help="grid resolution fraction in (0, 1)")
    g.add_argument("--pilots", type=int, default=200, help="N_p pilots per burst")
    g.add_argument("--seed", type=int, default=1, help="run seed (trajectory, scatterers, noise, blockage)")
    g.add_argument("--trajectory", choices=TRAJECTORIES, default="bezier", help="track kind")
    g.add_argument("--speed", type=float, default=10.0, help="mean (bezier) or constant speed [m/s]")
    g.add_argument("--duration", type=float, default=duration, help="simulated time [s] (default: the whole track)")
    g.add_argument("--tti", type=float, default=0.5e-3, help="TTI [s]")
    g.add_argument("--scene", default=None, metavar="NAME|FILE.xml",
                   help="a ray-traced scene as the environment (the rt extra: pip install -e '.[rt]'): a Sionna RT "
                        "scene's name, e.g. simple_street_canyon, or a Mitsuba XML file")
    g.add_argument("--scene-pose", type=_triple, default=None, metavar="X,Y,YAW",
                   help="where the BS stands in the scene [m, m, rad] (default 0,0,-1.5708: the middle of "
                        "simple_street_canyon's main street, its boresight down the street)")


CELL_COLUMNS = ("share_users_ok", "worst_frac_below_kappa", "mean_gain", "p05_gain", "deadline_misses", "miss_rate",
                "mean_queue_s", "max_lateness_s", "front_end_busy", "pilot_overhead", "sum_spectral_efficiency",
                "wall_time_s")
CELL_SCHEMES = ("adaptive", "predictive")


def _scheme_option_fields(scheme: str, options: list) -> dict:
    """``--option NAME=VALUE`` pairs as LinkConfig keywords: a parameter the scheme reads from a LinkConfig field
    (``gamma``, ``t_fix``, ...) sets that field, the others go to its ``scheme_options``; a name that is no
    parameter of the scheme is refused, naming its parameters."""
    spec = get_scheme(scheme)
    link_fields = set(LinkConfig.__dataclass_fields__)
    own, fields_ = {}, {}
    for name, value in options:
        if name not in spec.param_names:
            known = ", ".join(sorted(spec.param_names)) or "none"
            hint = f"; {_OWN_OPTIONS[name]} is an option of its own" if name in _OWN_OPTIONS else ""
            raise NfsimTypeError(f"unknown '{scheme}' parameter {name!r} in --option (known: {known}){hint}")
        (fields_ if name in link_fields else own)[name] = value
    if own:
        fields_["scheme_options"] = {scheme: own}
    return fields_


# LinkConfig fields the simulate and compare commands set with options of their own
_OWN_OPTIONS = {**{n: f"--{n}" for n in ("r0", "kappa", "delta", "pilots", "trajectory", "speed", "duration", "tti")},
                "blockages": "--block"}


def _triple(text: str) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,YAW in metres and radians (got {text!r})") from None
    return x, y, yaw


def _environment(args) -> dict | None:
    if getattr(args, "scene", None) is None:
        if getattr(args, "scene_pose", None) is not None:
            raise NfsimValueError("'--scene-pose' places the BS in a scene: give '--scene' too")
        return None
    env = {"scene": args.scene}
    if args.scene_pose is not None:
        env.update(zip(("x", "y", "yaw"), args.scene_pose))
    return env


def _config(args, scheme: str) -> LinkConfig:
    extra = {}
    environment = _environment(args)
    if environment is not None:
        extra["environment"] = environment
    if getattr(args, "block", None):
        extra["blockages"] = tuple(args.block)
    if getattr(args, "option", None):
        extra.update(_scheme_option_fields(scheme, args.option))
    return LinkConfig(scheme=scheme, dma=args.make_dma(args), r0=args.r0, kappa=args.kappa, delta=args.delta,
                      pilots=args.pilots, trajectory=args.trajectory, speed=args.speed, duration=args.duration,
                      tti=args.tti, **extra)


def default_schemes() -> tuple[str, ...]:
    """The registered schemes ``nfsim compare`` shows by default (those registered with ``compare=True``)."""
    return tuple(spec.name for spec in schemes() if spec.compare)


def format_summary(summary: dict) -> str:
    """The summary of a run as aligned ``name  value`` lines."""
    width = max(len(k) for k in summary)
    lines = []
    for key, value in summary.items():
        if isinstance(value, float):
            text = "nan" if math.isnan(value) else f"{value:.6g}"
        else:
            text = str(value)
        lines.append(f"{key:<{width}}  {text}")
    return "\n".join(lines)


def _record(path, write) -> int:
    """Write the recording after the summary is printed: a failure to write keeps the summary and is one line."""
    from ..recording import RerunRecorder

    try:
        write(RerunRecorder(path))
    except OSError as exc:
        raise NfsimValueError(f"'--record' must be a file nfsim can write (got {str(path)!r}: {exc.strerror or exc}); "
                              "the summary above is the run's") from None
    print(f"recording written to {path}")
    return 0


def _late_blockages(args, duration_s: float) -> None:
    """A --block that starts after the run has ended forced nothing: say so (seconds, not milliseconds)."""
    for start, length in args.block or ():
        if start >= duration_s:
            print(f"nfsim: warning: --block {start:g},{length:g} starts after the run's end at {duration_s:g} s "
                  "(times are in seconds): it forced no blockage", file=sys.stderr)


def _simulate(args) -> int:
    get_scheme(args.scheme)  # an unknown scheme: one line naming the registered ones
    record = None
    if args.record is not None:  # before any work: not after a long run
        record = check_output_file("--record", args.record, suffix=".rrd")
    if args.sites is not None:
        if args.users != 1:
            raise NfsimValueError(f"'--users' must be 1 with '--sites' (one UE crosses the sites; got {args.users})")
        for name, value, default in (("--access", args.access, "fdma"), ("--groups", args.groups, "one"),
                                     ("--coherence", args.coherence, "gain")):
            if value != default:
                raise NfsimValueError(f"'{name}' is a cell's (with '--users'); with '--sites' one UE crosses the sites "
                                      f"(got {value!r})")
        if args.handover not in handover_names():
            raise NfsimValueError(f"'--handover' must be one of {', '.join(handover_names())} (got {args.handover!r})")
        if args.sites < 1:
            raise NfsimValueError(f"'--sites' must be >= 1 (got {args.sites})")
        if not (math.isfinite(args.spacing) and args.spacing > 0):
            raise NfsimValueError(f"'--spacing' must be a finite number of metres > 0 (got {args.spacing!r})")
        config = MultiBSConfig.from_flat(_config(args, args.scheme), dict(sites=args.sites, spacing=args.spacing,
                                                                          policy=args.handover, track=args.track))
        result = simulate_multi_bs(config, seed=args.seed)
        print(format_summary(result.summary))
        ev = result.events
        for tti, kind, src, dst, res in zip(ev["tti"], ev["kind"], ev["source"], ev["target"], ev["resumes_tti"]):
            print(f"TTI {tti}: {kind}, site {src} -> site {dst}, link again at TTI {res}")
        return 0 if record is None else _record(args.record, lambda recorder: recorder.record_multi_bs(result))
    if args.users != 1 or args.access != "fdma" or args.groups != "one" or args.coherence != "gain":
        cell = CellConfig(_config(args, args.scheme), users=args.users, scheduler=args.scheduler, access=args.access,
                          beamformer=args.beamformer, groups=args.groups, coherence=args.coherence)
        result = simulate_cell(cell, seed=args.seed, keep_grids=record is not None)
        print(format_summary(result.summary))
        with pd.option_context("display.width", 220, "display.max_columns", 30, "display.float_format", "{:.4g}".format):
            print(result.users.to_string(index=False))
        _late_blockages(args, result.summary["duration_s"])
        return 0 if record is None else _record(args.record, lambda recorder: recorder.record_cell(result))
    run = simulate(_config(args, args.scheme), seed=args.seed, keep_grids=record is not None)
    print(format_summary(run.summary))
    _late_blockages(args, run.summary["duration_s"])
    if run.derived:
        d = run.derived
        values = ", ".join(f"{k} = {v:.6g}" for k, v in d.items() if k not in ("source", "seed", "n_slots",
                                                                           "source_wall_time_s"))
        print(f"({values}: derived from the {d['source']} run on the same track and seed {d['seed']}, "
              f"{d['n_slots']} estimation slots; its {d['source_wall_time_s']:.2f} s are included in wall_time_s)")
    return 0 if record is None else _record(args.record, lambda recorder: recorder.record(run))


def compare_schemes(config: LinkConfig | None = None, seed: int = 1, schemes=None):
    """Run each scheme on the same seeded track; one summary row per scheme (a DataFrame).

    ``schemes`` defaults to :func:`default_schemes`.
    """
    config = LinkConfig(duration=0.5) if config is None else config
    rows = []
    for scheme in default_schemes() if schemes is None else schemes:
        rows.append(simulate(config.replace(scheme=scheme), seed=seed).summary)
    return pd.DataFrame(rows).set_index("scheme")


def compare_schedulers(config: LinkConfig, users: int, seed: int = 1, schemes=CELL_SCHEMES, schedulers=None):
    """One seeded cell of ``users`` UEs per scheme and scheduler; one row each (a DataFrame of cell summaries)."""
    rows = []
    for scheme in schemes:
        for name in scheduler_names() if schedulers is None else schedulers:
            result = simulate_cell(CellConfig(config.replace(scheme=scheme), users=users, scheduler=name), seed=seed)
            rows.append({"scheme": scheme, **result.summary})
    return pd.DataFrame(rows).set_index(["scheme", "scheduler"])


def _compare_cell(args, start: float, clock: CompileClock) -> int:
    config = _config(args, "adaptive")
    cell = CellConfig(config, users=args.users)  # validates K before any work
    table = compare_schedulers(config, cell.n_users, seed=args.seed)
    print(f"one seeded cell (seed {args.seed}) of {cell.n_users} UEs, boxes spread over 120 degrees at r0 = "
          f"{config.r0:g} m, {table.n_tti.iloc[0]} TTIs of {config.tti * 1e3:g} ms, one DMA front end:")
    with pd.option_context("display.width", 220, "display.max_columns", 20, "display.float_format", "{:.4g}".format):
        print(table[list(CELL_COLUMNS)].to_string())
    print("share_users_ok = UEs with >= 95 % of their TTIs above kappa; a deadline miss is a burst that starts after "
          "its coherence deadline; pilot_overhead = the cell's air time in bursts and refocuses; "
          "sum_spectral_efficiency under FDMA, 1/K of the band each.")
    print(f"({clock.closing(start)})")
    return 0


class CompileClock:
    """Seconds numba spends compiling kernels while it is installed (outermost compilations only: a
    kernel's compiled callees are inside their caller's time). Loads from numba's on-disk cache are
    not compilations, so a warm run shows ~0."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0
        self._t0 = 0.0

    def __enter__(self) -> "CompileClock":
        from numba.core import event

        clock = self

        class _Listener(event.Listener):
            def on_start(self, ev) -> None:
                if clock._depth == 0:
                    clock._t0 = time.perf_counter()
                clock._depth += 1

            def on_end(self, ev) -> None:
                clock._depth -= 1
                if clock._depth == 0:
                    clock.seconds += time.perf_counter() - clock._t0

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc) -> None:
        from numba.core import event

        event.unregister("numba:compile", self._listener)

    def closing(self, start: float) -> str:
        """``"12.3 s"`` or, when kernels were compiled, ``"12.3 s, 9.1 s of it compiling kernels (first run)"``."""
        text = f"{time.perf_counter() - start:.1f} s"
        if self.seconds >= 0.05:
            text += f", {self.seconds:.1f} s of it compiling kernels on first use (cached for the next runs)"
        return text


def _compare(args) -> int:
    start = time.perf_counter()
    with CompileClock() as clock:
        if args.users != 1:
            return _compare_cell(args, start, clock)
        return _compare_link(args, start, clock)


def _compare_link(args, start: float, clock: CompileClock) -> int:
    config = _config(args, "adaptive")
    table = compare_schemes(config, seed=args.seed)
    print(f"{len(table)} schemes, one seeded {config.trajectory} track (seed {args.seed}) at r0 = {config.r0:g} m, "
          f"kappa = {config.kappa:g}, delta = {config.delta:g}, {table.n_tti.iloc[0]} TTIs of {config.tti * 1e3:g} ms "
          f"on the default DMA ({config.dma.n_microstrips} x {config.dma.n_elements} elements):")
    with pd.option_context("display.width", 200, "display.max_columns", 20, "display.float_format", "{:.4g}".format):
        print(table[list(COMPARE_COLUMNS)].to_string())
    print("gain = G/G_opt per TTI; pilot_overhead = share of air time spent on UL pilot bursts (nr, nr_near: DL SSB and CSI-RS sweeps and recoveries); "
          "spectral_efficiency = (1 - overhead) E[log2(1 + SNR_DL)] [bit/s/Hz].")
    print(f"({clock.closing(start)}; `nfsim simulate --help` for one run, `nfsim report` for the beam analysis)")
    return 0


def _option(text: str) -> tuple[str, object]:
    """NAME=VALUE, the value read as a TOML value (3, 0.5, true, "text", [1, 2]) or else as text."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE (got {text!r})")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return name.strip(), parsed


def _pair(text: str) -> tuple[float, float]:
    try:
        start, length = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START,DURATION in seconds (got {text!r})") from None
    return start, length


def add_sim_commands(sub, add_dma_args, make_dma) -> None:
    """Register ``simulate`` and ``compare`` on an argparse sub-parser collection.

    ``add_dma_args(parser)`` adds the DMA options and ``make_dma(args)`` builds the DMA from them
    (both from :mod:`nfsim.cli`, so every command spells the array the same way).
    """
    sim = sub.add_parser("simulate", help="simulate one TDD link with beam tracking and print its summary")
    add_dma_args(sim)
    _link_args(sim, duration=None)
    names = scheme_names()
    sim.add_argument("--scheme", choices=names, default="adaptive", metavar="SCHEME",
                     help="tracking scheme: " + "; ".join(f"{n}: {get_scheme(n).description}" for n in names))
    sim.add_argument("--option", type=_option, action="append", metavar="NAME=VALUE",
                     help="a parameter of the scheme beyond the options above (repeatable), e.g. --option gamma=3, "
                          "--option t_fix=0.02 (fixed), --option filter_coefficient=fc4 (nr)")
    sim.add_argument("--record", default=None, metavar="FILE.rrd",
                     help="write a Rerun recording of the run (in an existing folder; the name ends in .rrd)")
    sim.add_argument("--block", type=_pair, action="append", metavar="START,DURATION",
                     help="force a LoS blockage [s] (repeatable)")
    sim.add_argument("--users", type=int, default=1, metavar="K",
                     help="simulate a cell of K UEs on one DMA base station (boxes spread in azimuth)")
    sim.add_argument("--scheduler", default="fifo", metavar="NAME",
                     help="the front end's scheduler of a cell: " + ", ".join(scheduler_names()))
    sim.add_argument("--access", default="fdma", metavar="MODE",
                     help="a cell's downlink: fdma (each UE its own subband) or ldma (every UE on the whole band "
                          "through one multi-user design of the DMA)")
    sim.add_argument("--beamformer", default="focused_zf", metavar="NAME",
                     help="an ldma cell's design: " + ", ".join(beamformer_names()))
    sim.add_argument("--groups", default="one", metavar="MODE",
                     help="an ldma cell's users: one (every UE in one design) or auto (every 10 ms, the time-shared "
                          "groups with the largest sum SE at the estimates; K groups is FDMA)")
    sim.add_argument("--coherence", default="gain", metavar="RULE",
                     help="when an ldma cell's UE is estimated again: gain (its scheme's rule) or sinr (also when "
                          "its SINR coherence under the others' beams expires)")
    several = sim.add_argument_group("several base stations (a corridor of sites, the UE walks past them)")
    several.add_argument("--sites", type=int, default=None, metavar="N",
                         help="simulate N sites along a street, one serving at a time, with handover")
    several.add_argument("--spacing", type=float, default=20.0, metavar="M", help="metres between sites (default 20)")
    several.add_argument("--handover", default="sensing", metavar="POLICY",
                         help="handover policy: " + "; ".join(f"{n}: {get_handover(n).description}"
                                                               for n in handover_names()))
    several.add_argument("--track", default="straight", choices=("straight", "bezier"),
                         help="the UE's track along the sites, 10 m in front of them (default straight)")
    sim.set_defaults(func=_simulate, make_dma=make_dma)
    cmp_ = sub.add_parser("compare", help="the schemes on one track, as a table (the default command)")
    add_dma_args(cmp_)
    _link_args(cmp_, duration=0.5)
    cmp_.add_argument("--users", type=int, default=1, metavar="K",
                      help="compare the schedulers on one cell of K UEs (adaptive and predictive) instead")
    cmp_.set_defaults(func=_compare, make_dma=make_dma)
