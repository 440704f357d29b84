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
    schemes = ["adaptive", "fixed"]  # registered scheme names (nfsim.scheme_names())
    plugins = ["mypackage.schemes"]  # modules that register schemes, imported here and by every worker
    figure = "r0"                # which figure `nfsim figures` draws: "kappa", "r0", "overhead", "tracking",
                                 # "multi_user", "nr", "multi_bs", "none"

    [dma]                        # nfsim.DMA fields
    [link]                       # nfsim.LinkConfig fields (the base point)
    [schemes.<name>]             # a scheme's own parameters (beyond the [link] fields), by scheme
    [sweep]                      # LinkConfig (or "dma.<field>", or "<scheme>.<parameter>") -> list of
    r0 = [5.0, 15.0, 25.0]       # values; cartesian product
    [[sweep.also]]               # more grids (optional, repeatable): the study is the union of the
    r0 = [5.0, 25.0]             # grids; a key a grid leaves out takes the base point's value, and a
    speed = [5.0, 20.0]          # point that two grids share runs once

    [fixed]                      # how a derived benchmark (the fixed one) gets T_fix, Dr_fix, Dphi_fix
    derive = "per_point"         # "per_point" | "pooled" | "given" (use link.t_fix etc.)

    [cell]                       # a many-user study (nfsim.sim.cell.CellConfig): each "trajectory" is a
    users = 8                    # cell of K UEs, every one on the task's scheme; sweep "cell.users",
    scheduler = "edf"            # "cell.scheduler", "cell.layout", "cell.azimuth_span" like any key

    [multi_bs]                   # several base stations (nfsim.sim.multi_bs): each "trajectory" is one UE
    sites = 4                    # crossing a corridor of sites with handover; sweep "multi_bs.spacing",
    policy = "sensing"           # "multi_bs.policy" (genie, a3, sensing) or any [multi_bs] key

    [environment]                # a ray-traced scene (nfsim.scenes.Environment; the ``rt`` extra): the
    scene = "simple_street_canyon"  # tracks' multipath channel and LoS; x, y, yaw place the BS in it,
    yaw = -1.5707963             # ue_height the UE plane; max_depth, spacing, samples_per_src the trace

Schemes come from the registry (:mod:`nfsim.algorithms.tracking.registry`): a scheme registered
in the process (or through the ``nfsim.schemes`` entry point) is a valid name. A scheme whose
parameters are derived from another's slots takes its derivation from a table named after it
(``[fixed]``). Every point is checked for its size (:func:`nfsim.sim.check_run_size`) before
any work.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .._validate import NfsimTypeError, NfsimValueError, short_repr

__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_from_dict"]

FIGURES = ("kappa", "r0", "overhead", "tracking", "multi_user", "nr", "multi_bs", "none")
CELL_KEYS = ("users", "scheduler", "layout", "azimuth_span", "access", "beamformer", "beamformer_options", "precoder_latency",
             "groups", "regroup_interval", "coherence")

DERIVE = ("per_point", "pooled", "given")
_STUDY_KEYS = {"name", "description", "kind", "seed", "trajectories", "batch", "schemes", "figure", "plugins"}
_TABLES = {"study", "dma", "link", "sweep", "schemes", "cell", "multi_bs", "environment"}


def _multi_bs_keys() -> tuple[str, ...]:
    from ..sim.multi_bs import MULTI_BS_KEYS

    return MULTI_BS_KEYS


def _derived_tables() -> set[str]:
    """The tables of benchmark schemes whose parameters are derived (``[fixed]``)."""
    from ..algorithms.tracking import schemes

    return {spec.name for spec in schemes() if spec.derivation is not None}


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
    scheme_options: dict = None
    plugins: tuple[str, ...] = ()
    max_run_bytes: float = 0.0  # the largest memory estimate of one run over the sweep (nfsim.sim.size)
    also: tuple = ()  # more grids ([[sweep.also]]), each like ``sweep``
    cell: dict | None = None  # a many-user study's [cell] table (None: one UE per run)
    multi_bs: dict | None = None  # a several-BS study's [multi_bs] table (None: one BS)
    environment: dict | None = None  # a ray-traced scene's [environment] table (None: the chapter's channel)

    @property
    def swept(self) -> tuple[str, ...]:
        """The swept keys, in file order (``dma.<field>`` for array fields), over every grid."""
        keys: list[str] = []
        for grid in (self.sweep, *self.also):
            keys += [k for k, _ in grid if k not in keys]
        return tuple(keys)

    def points(self) -> list[dict]:
        """Every parameter point of the sweep: each grid's cartesian product (last key fastest), the grids in file
        order, a key a grid leaves out at the base point's value, a point two grids share once."""
        keys = self.swept
        if not self.also:
            return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in self.sweep))]
        base = {k: self.base_value(k) for k in keys}
        out, seen = [], set()
        for grid in ((self.sweep,) if self.sweep else ()) + tuple(self.also):  # an empty [sweep]: the also grids only
            names = [k for k, _ in grid]
            for combo in itertools.product(*(v for _, v in grid)):
                point = {**base, **dict(zip(names, combo))}
                point = {k: point[k] for k in keys}
                ident = tuple(_same(point.values()))
                if ident not in seen:
                    seen.add(ident)
                    out.append(point)
        return out

    def base_value(self, key: str):
        """The value of a swept key at the base point ([link], [dma], [schemes.<name>] or their defaults)."""
        if key.startswith("cell."):
            return getattr(self.cell_config({}, self.schemes[0]), key[5:])
        if key.startswith("multi_bs."):
            if key[9:] in (self.multi_bs or {}):
                return self.multi_bs[key[9:]]
            from ..sim.multi_bs import flat_defaults

            return flat_defaults()[key[9:]]
        if key.startswith("dma."):
            return getattr(self.link_config({}, self.schemes[0]).dma, key[4:])
        if "." in key:
            name, _, param = key.partition(".")
            return getattr(self.link_config({}, name).params, param)
        return getattr(self.link_config({}, self.schemes[0]), key)

    def link_config(self, point: dict, scheme: str, *, derived: dict | None = None):
        """The LinkConfig of one point and scheme (validated); ``derived``: a benchmark's derived parameters."""
        from ..sim import LinkConfig

        link = dict(self.link)
        dma = dict(self.dma)
        options = {name: dict(opts) for name, opts in (self.scheme_options or {}).items()}
        for key, value in point.items():
            if key.startswith(("cell.", "multi_bs.")):
                continue  # the cell's own (cell_config), the several BSs' (multi_bs_config)
            if key.startswith("dma."):
                dma[key[4:]] = value
            elif "." in key:  # <scheme>.<parameter>
                name, _, param = key.partition(".")
                options.setdefault(name, {})[param] = value
            else:
                link[key] = value
        for key, value in (derived or {}).items():
            if key in LinkConfig.__dataclass_fields__:
                link[key] = value
            else:
                options.setdefault(scheme, {})[key] = value
        link["scheme"] = scheme
        link["dma"] = dma
        if self.environment is not None:
            link["environment"] = dict(self.environment)
        if options:
            link["scheme_options"] = options
        return LinkConfig.from_dict(link)

    def cell_config(self, point: dict, scheme: str, *, derived: dict | None = None):
        """The CellConfig of one point and scheme of a many-user study (every user on ``scheme``)."""
        from ..sim import CellConfig

        values = dict(self.cell or {})
        values.update({k[5:]: v for k, v in point.items() if k.startswith("cell.")})
        return CellConfig(self.link_config(point, scheme, derived=derived), **values)

    def multi_bs_config(self, point: dict, scheme: str):
        """The MultiBSConfig of one point and scheme of a several-BS study."""
        from ..sim import MultiBSConfig

        values = dict(self.multi_bs or {})
        values.update({k[9:]: v for k, v in point.items() if k.startswith("multi_bs.")})
        return MultiBSConfig.from_flat(self.link_config(point, scheme), values)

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
        if self.scheme_options:  # absent from the files of earlier versions: their hashes stay
            body["scheme_options"] = self.scheme_options
        if self.plugins:
            body["plugins"] = list(self.plugins)
        if self.also:
            body["also"] = [[[k, list(v)] for k, v in grid] for grid in self.also]
        if self.cell is not None:
            body["cell"] = self.cell
        if self.multi_bs is not None:
            body["multi_bs"] = self.multi_bs
        if self.environment is not None:
            body["environment"] = self.environment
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
                **({"plugins": list(self.plugins)} if self.plugins else {}),
            },
            "dma": dict(self.dma),
            "link": dict(self.link),
            "sweep": {**{k: list(v) for k, v in self.sweep},
                      **({"also": [{k: list(v) for k, v in grid} for grid in self.also]} if self.also else {})},
            **{name: {"derive": self.derive} for name in self.schemes if name in _derived_tables()},
            **({"schemes": {k: dict(v) for k, v in self.scheme_options.items()}} if self.scheme_options else {}),
            **({"cell": dict(self.cell)} if self.cell is not None else {}),
            **({"multi_bs": dict(self.multi_bs)} if self.multi_bs is not None else {}),
            **({"environment": dict(self.environment)} if self.environment is not None else {}),
        }


def load_scenario(path) -> Scenario:
    """Read and validate a scenario file; every problem is one :class:`ScenarioError` line."""
    path = Path(path)
    if path.is_dir():
        raise ScenarioError(f"{path}: a folder, not a scenario file (give a .toml file, e.g. scenarios/paper_r0.toml)")
    if path.exists() and not path.is_file():  # a FIFO, a device: reading it could block or never end
        raise ScenarioError(f"{path}: not a regular file (give a .toml file, e.g. scenarios/paper_r0.toml)")
    if not path.is_file():
        raise ScenarioError(f"{path}: scenario file not found")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8-sig"))  # a byte-order mark (some editors write one) is skipped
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


def _int(source, key, value, lo, hi=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _err(source, key, "an integer", value)
    if value < lo or (hi is not None and value > hi):
        rule = f">= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
        raise _err(source, key, rule, value)
    return value


def _as_params(key: str, values: list, schemes) -> list:
    """The values of a swept ``<scheme>.<parameter>`` key as its parameter class holds them (NR's "fc3" is 3), so
    that two spellings of one value are one point; a value the class refuses is kept as it is (refused later)."""
    from ..algorithms.tracking import get_scheme

    name, dot, param = key.partition(".")
    if not dot or key.startswith(("dma.", "cell.")) or name not in schemes:
        return values
    out = []
    for value in values:
        try:
            out.append(getattr(get_scheme(name).make_params({param: value}), param))
        except Exception:  # noqa: BLE001 - any refusal (a plugin's class may raise anything): the value as given
            out.append(value)
    return out


def _grid(source: str, where: str, table: dict, schemes) -> tuple:
    """One grid of swept keys -> values, validated: ((key, values), ...)."""
    from ..algorithms.tracking import get_scheme
    from ..physics import DMA
    from ..sim import LinkConfig

    grid = []
    link_fields = set(LinkConfig.__dataclass_fields__) - {"scheme", "dma", "scheme_options"}
    dma_fields = set(DMA.__dataclass_fields__)
    for key, values in table.items():
        if key.startswith("cell."):
            if key[5:] not in CELL_KEYS:
                raise ScenarioError(f"{source}: unknown key '{where}.{key}' (cell keys: {', '.join(CELL_KEYS)})")
        elif key.startswith("multi_bs."):
            if key[9:] not in _multi_bs_keys():
                raise ScenarioError(f"{source}: unknown key '{where}.{key}' (multi_bs keys: {', '.join(_multi_bs_keys())})")
        elif key.startswith("dma."):
            if key[4:] not in dma_fields:
                raise ScenarioError(f"{source}: unknown key '{where}.{key}' (DMA fields: {', '.join(sorted(dma_fields))})")
        elif "." in key:
            name, _, param = key.partition(".")
            if name not in schemes:
                raise ScenarioError(f"{source}: unknown key '{where}.{key}' ('{name}' is not in study.schemes)")
            own = [p for p in get_scheme(name).param_names if p not in link_fields]
            if param not in own:
                raise ScenarioError(f"{source}: unknown key '{where}.{key}' (parameters of {name}: {', '.join(own) or 'none'})")
        elif key == "scheme_options":
            raise ScenarioError(f"{source}: '{where}.scheme_options' is not swept as a whole: sweep "
                                "'<scheme>.<parameter>' keys instead")
        elif key not in link_fields:
            raise ScenarioError(f"{source}: unknown key '{where}.{key}' (not a LinkConfig field; DMA fields take 'dma.')")
        if not isinstance(values, list):
            raise _err(source, f"{where}.{key}", "a list of values", values)
        if not values:
            raise _err(source, f"{where}.{key}", "a non-empty list", values)
        if len(set(_same(values))) != len(values) or len(set(_same(_as_params(key, values, schemes)))) != len(values):
            raise _err(source, f"{where}.{key}", "a list without repeats", values)
        grid.append((key, tuple(values)))
    return tuple(grid)


def scenario_from_dict(raw: dict, *, source: str = "<dict>") -> Scenario:
    """Validate a parsed scenario mapping (see :func:`load_scenario`)."""
    from ..algorithms.tracking import get_scheme, scheme_names
    from ..physics import DMA
    from ..sim import LinkConfig, check_run_size, check_track

    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: the scenario must be a TOML table (got {type(raw).__name__})")
    # the study's own schemes first: they may add scheme names and tables
    plugins = raw.get("study", {}).get("plugins", []) if isinstance(raw.get("study"), dict) else []
    if not isinstance(plugins, list) or not all(isinstance(p, str) and p for p in plugins):
        raise _err(source, "study.plugins", "a list of module names", plugins)
    for module in plugins:
        if module.endswith(".py") or "/" in module or "\\" in module:
            raise _err(source, "study.plugins", "a list of importable module names, e.g. 'mypackage.schemes', not "
                       "file paths (put its folder on PYTHONPATH)", module)
        try:
            import_plugin(module)
        except Exception as exc:  # any failure of the user's module: one line
            text = str(exc).splitlines()[0] if str(exc) else ""
            raise ScenarioError(f"{source}: 'study.plugins' names a module that cannot be imported ({module!r}: "
                                f"{type(exc).__name__}: {text})") from None
    tables = _TABLES | _derived_tables()
    for table in raw:
        if table not in tables:
            raise ScenarioError(f"{source}: unknown table '[{table}]' (known: {', '.join(sorted(tables))})")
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
    known = scheme_names()
    for s in schemes:
        if s not in known:
            raise _err(source, "study.schemes", f"a list of {', '.join(known)}", s)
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
    if "scheme_options" in link:  # the [schemes.<name>] tables would replace it unseen
        raise ScenarioError(f"{source}: 'link.scheme_options' is not allowed here (use a [schemes.<name>] table per scheme)")
    derive = "per_point"
    for table in sorted(_derived_tables() & set(raw)):
        for key in raw[table]:
            if key != "derive":
                raise ScenarioError(f"{source}: unknown key '{table}.{key}' (known: derive)")
        derive = raw[table].get("derive", "per_point")
        if derive not in DERIVE:
            raise _err(source, f"{table}.derive", f"one of {', '.join(DERIVE)}", derive)
    scheme_options = {}
    for scheme, opts in raw.get("schemes", {}).items():
        if scheme not in known:
            raise _err(source, f"schemes.{scheme}", f"a table named after a scheme ({', '.join(known)})", scheme)
        if not isinstance(opts, dict):
            raise _err(source, f"schemes.{scheme}", "a table of the scheme's parameters", opts)
        scheme_options[scheme] = dict(opts)

    sweep_raw = dict(raw.get("sweep", {}))
    also_raw = sweep_raw.pop("also", [])
    if not isinstance(also_raw, list) or not all(isinstance(g, dict) and g for g in also_raw):
        raise _err(source, "sweep.also", "a list of non-empty tables ([[sweep.also]]) of swept keys", also_raw)
    sweep = _grid(source, "sweep", sweep_raw, schemes)
    also = tuple(_grid(source, f"sweep.also[{i}]", g, schemes) for i, g in enumerate(also_raw))
    cell = raw.get("cell")
    if cell is not None:
        for key in cell:
            if key not in CELL_KEYS:
                raise ScenarioError(f"{source}: unknown key 'cell.{key}' (known: {', '.join(CELL_KEYS)})")
        cell = dict(cell)
    elif any(k.startswith("cell.") for grid in (sweep, *also) for k, _ in grid):
        cell = {}  # a swept cell key makes it a many-user study
    multi_bs = raw.get("multi_bs")
    if multi_bs is not None:
        for key in multi_bs:
            if key not in _multi_bs_keys():
                raise ScenarioError(f"{source}: unknown key 'multi_bs.{key}' (known: {', '.join(_multi_bs_keys())})")
        multi_bs = dict(multi_bs)
    elif any(k.startswith("multi_bs.") for grid in (sweep, *also) for k, _ in grid):
        multi_bs = {}  # a swept multi_bs key makes it a several-BS study
    if multi_bs is not None and cell is not None:
        raise ScenarioError(f"{source}: [cell] and [multi_bs] cannot be combined (one UE crosses the sites)")
    environment = raw.get("environment")
    if environment is not None:
        if cell is not None or multi_bs is not None:
            raise ScenarioError(f"{source}: [environment] is for one UE and one BS: it cannot be combined with "
                                f"[{'cell' if cell is not None else 'multi_bs'}]")
        if "environment" in link:
            raise ScenarioError(f"{source}: 'link.environment' is not allowed here (use the [environment] table)")
        environment = dict(environment)

    scenario = Scenario(name=name, description=description, seed=seed, trajectories=trajectories, batch=batch,
                        schemes=tuple(schemes), figure=figure, dma=dict(dma), link=dict(link), sweep=tuple(sweep),
                        derive=derive, source=source, scheme_options=scheme_options, plugins=tuple(plugins), also=also,
                        cell=cell, multi_bs=multi_bs, environment=environment)
    # Validate the base point, then every point, before any work: fail with the key that broke.
    try:
        DMA.from_dict(dict(dma))
    except (NfsimValueError, NfsimTypeError) as exc:
        raise ScenarioError(f"{source}: [dma] {exc}") from None
    try:
        LinkConfig.from_dict({**link, "dma": dict(dma), **({"scheme_options": scheme_options} if scheme_options else {})})
    except (NfsimValueError, NfsimTypeError) as exc:
        raise ScenarioError(f"{source}: [link] {exc}") from None
    if environment is not None:
        try:
            scenario.link_config({}, schemes[0])
        except (NfsimValueError, NfsimTypeError) as exc:
            raise ScenarioError(f"{source}: [environment] {exc}") from None
    if cell is not None:
        try:
            scenario.cell_config({}, schemes[0])
        except (NfsimValueError, NfsimTypeError) as exc:
            raise ScenarioError(f"{source}: [cell] {exc}") from None
    if multi_bs is not None:
        try:
            scenario.multi_bs_config({}, schemes[0])
        except (NfsimValueError, NfsimTypeError) as exc:
            raise ScenarioError(f"{source}: [multi_bs] {exc}") from None
    n_points = sum(math.prod(len(v) for _, v in grid) for grid in (sweep, *also))
    if n_points > 100_000:
        raise _err(source, "sweep", "at most 100000 points", n_points)
    for name in scheme_options:  # a table of a scheme the study does not run is validated all the same
        if name not in schemes:
            try:
                scenario.link_config({}, name)
            except (NfsimValueError, NfsimTypeError) as exc:
                raise ScenarioError(f"{source}: [schemes.{name}] {exc}") from None
    largest = 0.0
    for point in scenario.points():
        for scheme in scenario.schemes:
            where = ", ".join(f"{k}={short_repr(v)}" for k, v in point.items())
            at = f"[sweep] at {where}" if where else ("[link]" if scheme not in scheme_options else
                                                        f"[link] or [schemes.{scheme}]")
            try:
                config = scenario.link_config(point, scheme)
                users = scenario.cell_config(point, scheme).configs if cell is not None else (config,)
                if multi_bs is not None:  # the corridor's track: its length at the UE's speed (no draw needed)
                    several = scenario.multi_bs_config(point, scheme)
                    config = config.replace(duration=None, track_duration=several.track_length() / config.speed)
                else:
                    for user in users:  # the track of each UE: its box, its length (no draw needed)
                        check_track(user)
            except (NfsimValueError, NfsimTypeError) as exc:
                raise ScenarioError(f"{source}: {at}: {exc}") from None
            n_users = len(users)
            spec = get_scheme(scheme)
            try:  # the size of one run, before any work (its memory checked against one run at a time)
                size = check_run_size(config, n_users=n_users, estimates=spec.estimates, keep_grids=False)
                largest = max(largest, size.bytes)
                if spec.derivation is None or not spec.derivation.needed(config.params):
                    spec.policy(config, config.params)  # the policy's own checks (e.g. a kappa it cannot solve)
            except (NfsimValueError, NfsimTypeError) as exc:
                raise ScenarioError(f"{source}: {at}: {exc}") from None
            except (ValueError, TypeError) as exc:  # a user scheme's own refusal
                text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ScenarioError(f"{source}: {at}: the {scheme} policy refuses it: {text}") from None
    for name in schemes:
        derivation = get_scheme(name).derivation
        if derivation is not None and derive != "given" and derivation.source not in schemes:
            raise ScenarioError(f"{source}: '{name}.derive' = {derive!r} needs '{derivation.source}' in study.schemes "
                                "(or derive = 'given')")
    return dataclasses.replace(scenario, max_run_bytes=largest)


def import_plugin(module: str) -> None:
    """Import a module that registers schemes (a scenario's ``study.plugins``); a worker does it before its tasks."""
    import importlib

    importlib.import_module(module)
