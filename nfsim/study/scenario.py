"""Scenario files (TOML): one study = a base link, the schemes, and the parameter grid to sweep.

A scenario is validated completely when it is loaded, before any work and before anything is
written: an unknown key, a wrong type or an out-of-range value raises :class:`ScenarioError`
whose one-line message names the file, the key, the rule and the value.

Layout (every table but [study] optional)::

    [study]
    name = "paper_r0"            # used in figure titles
    description = "..."
    kind = "simulation"          # or "sampling_table" / "analysis" (scripts, not Monte Carlo)
    seed = 2026                  # root of every random stream
    trajectories = 1000          # per parameter point (override: --trajectories)
    batch = 20                   # trajectories per task (>= ~1 s of work each)
    schemes = ["adaptive", "fixed"]
    figure = "r0"                # which figure `nfsim figures` draws: "kappa", "r0", "overhead", "none"

    [dma]                        # nfsim.DMA fields
    [link]                       # nfsim.LinkConfig fields (the base point)
    [sweep]                      # LinkConfig (or "dma.<field>") -> list of values; cartesian product
    r0 = [5.0, 15.0, 25.0]

    [fixed]                      # how the fixed benchmark gets T_fix, Dr_fix, Dphi_fix
    derive = "per_point"         # "per_point" | "pooled" | "given" (use link.t_fix etc.)
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .._validate import NfsimTypeError, NfsimValueError, short_repr

__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_from_dict"]

FIGURES = ("kappa", "r0", "overhead", "none")
DERIVE = ("per_point", "pooled", "given")
_STUDY_KEYS = {"name", "description", "kind", "seed", "trajectories", "batch", "schemes", "figure"}
_TABLES = {"study", "dma", "link", "sweep", "fixed"}


class ScenarioError(NfsimValueError):
    """A scenario file broke a rule; the message names the file, the key, the rule and the value."""


@dataclass(frozen=True)
class Scenario:
    """A validated study: see the module docstring for the file layout."""

    name: str
    description: str
    seed: int
    trajectories: int
    batch: int
    schemes: tuple[str, ...]
    figure: str
    dma: dict
    link: dict
    sweep: tuple[tuple[str, tuple], ...]
    derive: str
    source: str = "<dict>"

    @property
    def swept(self) -> tuple[str, ...]:
        """The swept keys, in file order (``dma.<field>`` for array fields)."""
        return tuple(k for k, _ in self.sweep)

    def points(self) -> list[dict]:
        """Every parameter point of the sweep (cartesian product, last key fastest)."""
        keys = self.swept
        return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in self.sweep))]

    def link_config(self, point: dict, scheme: str):
        """The LinkConfig of one point and scheme (validated)."""
        from ..sim import LinkConfig

        link = dict(self.link)
        dma = dict(self.dma)
        for key, value in point.items():
            if key.startswith("dma."):
                dma[key[4:]] = value
            else:
                link[key] = value
        link["scheme"] = scheme
        link["dma"] = dma
        return LinkConfig.from_dict(link)

    def fingerprint(self) -> str:
        """A hash of everything that changes results (not the description), for safe resumption."""
        body = {
            "seed": self.seed,
            "schemes": self.schemes,
            "dma": self.dma,
            "link": self.link,
            "sweep": [[k, list(v)] for k, v in self.sweep],
            "derive": self.derive,
            "batch": self.batch,
        }
        return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def with_overrides(self, *, trajectories: int | None = None, seed: int | None = None) -> "Scenario":
        """The same study with the command line's --trajectories / --seed applied (validated)."""
        raw = self._raw()
        if trajectories is not None:
            raw["study"]["trajectories"] = trajectories
        if seed is not None:
            raw["study"]["seed"] = seed
        return scenario_from_dict(raw, source=self.source)

    def _raw(self) -> dict:
        return {
            "study": {
                "name": self.name,
                "description": self.description,
                "seed": self.seed,
                "trajectories": self.trajectories,
                "batch": self.batch,
                "schemes": list(self.schemes),
                "figure": self.figure,
            },
            "dma": dict(self.dma),
            "link": dict(self.link),
            "sweep": {k: list(v) for k, v in self.sweep},
            "fixed": {"derive": self.derive},
        }


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file; every problem is one :class:`ScenarioError` line."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: TOML syntax error: arrays or tables nested too deeply") from None
    except ValueError as exc:  # tomllib lets int() refuse a number of more than 4300 digits
        raise ScenarioError(f"{path}: TOML syntax error: {str(exc).splitlines()[0]}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario file: {exc.strerror or exc}") from None
    try:
        return scenario_from_dict(raw, source=str(path))
    except RecursionError:  # e.g. a value nested a few hundred levels deep, shown in a message
        raise ScenarioError(f"{path}: a value is nested too deeply") from None


def _err(source: str, key: str, rule: str, value) -> ScenarioError:
    return ScenarioError(f"{source}: '{key}' must be {rule} (got {short_repr(value)})")


def _same(values) -> list:
    """Keys that decide whether two swept values repeat: 15 and 15.0 are the same point."""
    return [v if isinstance(v, (int, float)) and not isinstance(v, bool) else repr(v) for v in values]  # 15 == 15.0


# One run of the simulator must stay bounded: a slip such as speed = 1e-6 or tti = 1e-12 would
# otherwise make every task run for days (5000 s of simulated time at the chapter's 0.5 ms TTI).
MAX_RUN_TTIS = 10**7
MAX_ELEMENTS = 10**6  # N = N_m N_e: every TTI costs ~N operations (the chapter's array has 2000)


def _run_ttis(config) -> float:
    """An upper bound on the TTIs of one run: min(duration, the track's duration) / tti."""
    if config.trajectory == "bezier":
        # a Bezier curve is no longer than its control polygon: n_control - 1 legs across the box
        track = (config.n_control - 1) * 2 * math.sqrt(2) * config.spread / config.speed
    else:
        track = config.track_duration
    return (track if config.duration is None else min(config.duration, track)) / config.tti


def _int(source, key, value, lo, hi=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _err(source, key, "an integer", value)
    if value < lo or (hi is not None and value > hi):
        rule = f">= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
        raise _err(source, key, rule, value)
    return value


def scenario_from_dict(raw: dict, *, source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario mapping (see :func:`load_scenario`)."""
    from ..algorithms.tracking import SCHEMES
    from ..physics import DMA
    from ..sim import LinkConfig

    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: the scenario must be a TOML table (got {type(raw).__name__})")
    for table in raw:
        if table not in _TABLES:
            raise ScenarioError(f"{source}: unknown table '[{table}]' (known: {', '.join(sorted(_TABLES))})")
        if not isinstance(raw[table], dict):
            raise _err(source, table, "a table", raw[table])
    study = raw.get("study")
    if study is None:
        raise ScenarioError(f"{source}: missing table '[study]'")
    for key in study:
        if key not in _STUDY_KEYS:
            raise ScenarioError(f"{source}: unknown key 'study.{key}' (known: {', '.join(sorted(_STUDY_KEYS))})")
    name = study.get("name", Path(source).stem)
    if not isinstance(name, str) or not name or not name.isprintable():
        raise _err(source, "study.name", "a non-empty string without control characters", name)
    description = study.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "study.description", "a string", description)
    kind = study.get("kind", "simulation")
    if kind != "simulation":
        raise _err(source, "study.kind", "'simulation' (scripts in scenarios/ produce the tables and analysis figures)", kind)
    seed = _int(source, "study.seed", study.get("seed", 0), 0, 2**63 - 1)
    trajectories = _int(source, "study.trajectories", study.get("trajectories", 100), 1, 10**7)
    batch = _int(source, "study.batch", study.get("batch", 10), 1, 10**6)
    schemes = study.get("schemes", ["adaptive"])
    if not isinstance(schemes, list) or not schemes or not all(isinstance(s, str) for s in schemes):
        raise _err(source, "study.schemes", "a non-empty list of scheme names", schemes)
    for s in schemes:
        if s not in SCHEMES:
            raise _err(source, "study.schemes", f"a list of {', '.join(SCHEMES)}", s)
    if len(set(schemes)) != len(schemes):
        raise _err(source, "study.schemes", "a list without repeats", schemes)
    figure = study.get("figure", "none")
    if figure not in FIGURES:
        raise _err(source, "study.figure", f"one of {', '.join(FIGURES)}", figure)

    dma = raw.get("dma", {})
    link = raw.get("link", {})
    for key in ("scheme", "dma"):
        if key in link:
            raise ScenarioError(f"{source}: 'link.{key}' is not allowed here (use study.schemes / the [dma] table)")
    fixed = raw.get("fixed", {})
    for key in fixed:
        if key != "derive":
            raise ScenarioError(f"{source}: unknown key 'fixed.{key}' (known: derive)")
    derive = fixed.get("derive", "per_point")
    if derive not in DERIVE:
        raise _err(source, "fixed.derive", f"one of {', '.join(DERIVE)}", derive)

    sweep_raw = raw.get("sweep", {})
    sweep = []
    link_fields = set(LinkConfig.__dataclass_fields__) - {"scheme", "dma"}
    dma_fields = set(DMA.__dataclass_fields__)
    for key, values in sweep_raw.items():
        if key.startswith("dma."):
            if key[4:] not in dma_fields:
                raise ScenarioError(f"{source}: unknown key 'sweep.{key}' (DMA fields: {', '.join(sorted(dma_fields))})")
        elif key not in link_fields:
            raise ScenarioError(f"{source}: unknown key 'sweep.{key}' (not a LinkConfig field; DMA fields take 'dma.')")
        if not isinstance(values, list):
            raise _err(source, f"sweep.{key}", "a list of values", values)
        if not values:
            raise _err(source, f"sweep.{key}", "a non-empty list", values)
        if len(set(_same(values))) != len(values):
            raise _err(source, f"sweep.{key}", "a list without repeats", values)
        sweep.append((key, tuple(values)))

    scenario = Scenario(name=name, description=description, seed=seed, trajectories=trajectories, batch=batch,
                        schemes=tuple(schemes), figure=figure, dma=dict(dma), link=dict(link), sweep=tuple(sweep),
                        derive=derive, source=source)
    # Validate the base point, then every point, before any work: fail with the key that broke.
    try:
        DMA.from_dict(dict(dma))
    except (NfsimValueError, NfsimTypeError) as exc:
        raise ScenarioError(f"{source}: [dma] {exc}") from None
    try:
        LinkConfig.from_dict({**link, "dma": dict(dma)})
    except (NfsimValueError, NfsimTypeError) as exc:
        raise ScenarioError(f"{source}: [link] {exc}") from None
    n_points = math.prod(len(v) for _, v in sweep)
    if n_points > 100_000:
        raise _err(source, "sweep", "at most 100000 points", n_points)
    for point in scenario.points():
        for scheme in scenario.schemes:
            where = ", ".join(f"{k}={short_repr(v)}" for k, v in point.items())
            try:
                config = scenario.link_config(point, scheme)
            except (NfsimValueError, NfsimTypeError) as exc:
                raise ScenarioError(f"{source}: [sweep] at {where}: {exc}") from None
            n_tti = _run_ttis(config)
            at = f"[sweep] at {where}" if where else "[link]"
            if config.dma.n_total > MAX_ELEMENTS:
                raise ScenarioError(
                    f"{source}: {at}: the DMA must have at most {MAX_ELEMENTS:.0e} elements N_m N_e "
                    f"(got {config.dma.n_microstrips} x {config.dma.n_elements})"
                )
            if not n_tti <= MAX_RUN_TTIS:
                raise ScenarioError(
                    f"{source}: {at}: one run must span at most {MAX_RUN_TTIS:.0e} TTIs (got {n_tti:.3g}): shorten "
                    "'duration' or 'track_duration', or raise 'speed' or 'tti'"
                )
    if "fixed" in schemes and derive != "given" and "adaptive" not in schemes:
        raise ScenarioError(f"{source}: 'fixed.derive' = {derive!r} needs 'adaptive' in study.schemes (or derive = 'given')")
    return scenario
