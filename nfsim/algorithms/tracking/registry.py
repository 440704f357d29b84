"""The scheme registry: one place that maps a scheme's name to its policy, its parameters and its description.

In the style of Gymnasium's ``register(id, entry_point, kwargs)`` / ``make(id)``: every consumer
(``LinkConfig``, the CLI's ``--scheme`` choices, scenario files, study tasks, figures) reads the
registry instead of a list of names. Adding a scheme is one module that calls
:func:`register_scheme` (plus its tests); nothing else changes. A scheme is:

- ``policy``: a factory ``policy(link, params) -> Policy`` (:mod:`.protocol`); ``link`` is the
  run's :class:`nfsim.LinkConfig` (dma, kappa, delta, angular, tti, ...), ``params`` the scheme's
  own parameters;
- ``params``: a frozen dataclass of the scheme's own parameters (its own field names, defaults and
  validation messages). Fields that are also :class:`nfsim.LinkConfig` fields (the chapter's
  ``gamma``, ``speed_threshold``... kept at the top level for compatibility) are read from there;
  the others from ``LinkConfig.scheme_options[name]`` (scenario files: a ``[schemes.<name>]`` table);
- ``description``: one line (CLI help, ``nfsim compare``);
- optional: ``derivation`` (a benchmark whose parameters are derived from another scheme's slots,
  like the chapter's fixed-interval benchmark), ``compare`` (shown by ``nfsim compare`` by
  default), ``style`` (colour and line style in the figures), ``estimates`` (False for a scheme
  whose policy never sweeps, like the genie: run-size estimates count no slots for it).

Schemes in other packages register themselves on import; a package may also name a module in the
``nfsim.schemes`` entry-point group, imported the first time the registry is read (so Dask
workers, which import nfsim afresh, find it too).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from typing import Callable

from ..._validate import NfsimTypeError, NfsimValueError, check_choice, check_keys, short_repr

__all__ = ["SchemeSpec", "Derivation", "NoParams", "register_scheme", "unregister_scheme", "get_scheme",
           "scheme_names", "schemes"]


@dataclass(frozen=True)
class NoParams:
    """The parameters of a scheme that has none."""


@dataclass(frozen=True)
class Derivation:
    """A benchmark whose parameters come from another scheme's estimation slots.

    source : the scheme whose slots they are derived from; fields : the parameters derived (each
    None until derived); parameters : ``parameters(sums) -> {field: value}`` from the slot sums of
    :func:`nfsim.sim.results.slot_sums` added over the runs it is derived from (one run, or all the
    source's runs at a study point, or in the whole study).
    """

    source: str
    fields: tuple[str, ...]
    parameters: Callable[[dict], dict]

    def needed(self, params) -> bool:
        """True if any derived field is still unset (None) in ``params``."""
        return any(getattr(params, f) is None for f in self.fields)


@dataclass(frozen=True)
class SchemeSpec:
    """One registered scheme (module docstring)."""

    name: str
    policy: Callable
    params: type = NoParams
    description: str = ""
    derivation: Derivation | None = None
    compare: bool = True
    style: tuple[str, str] | None = None
    estimates: bool = True
    param_names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise NfsimValueError(f"'name' must be a scheme name made of letters, digits and _ (got {short_repr(self.name)})")
        if not callable(self.policy):
            raise NfsimTypeError(f"'policy' must be a callable policy(link, params) (got {short_repr(self.policy)})")
        if not (isinstance(self.params, type) and dataclasses.is_dataclass(self.params)):
            raise NfsimTypeError(f"'params' must be a dataclass type (got {short_repr(self.params)})")
        object.__setattr__(self, "param_names", tuple(f.name for f in dataclasses.fields(self.params)))

    def make_params(self, values: dict):
        """The scheme's parameters from a mapping (unknown names refused, each value validated by the class).

        An error of a parameter class that is not nfsim's own (a plain ``ValueError`` or
        ``TypeError``) is re-raised as one, naming the scheme.
        """
        check_keys(f"'{self.name}' parameter", values, self.param_names)
        try:
            return self.params(**values)
        except (NfsimValueError, NfsimTypeError):
            raise
        except (ValueError, TypeError) as exc:
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise NfsimValueError(f"'{self.name}' parameters: {text}") from None


_REGISTRY: dict[str, SchemeSpec] = {}
_PLUGINS_LOADED = False
_PLUGIN_ERRORS: dict[str, str] = {}  # entry-point name -> why it could not be loaded


def register_scheme(name: str, policy: Callable, *, params: type = NoParams, description: str = "",
                    derivation: Derivation | None = None, compare: bool = True, style=None, estimates: bool = True,
                    replace: bool = False) -> SchemeSpec:
    """Register a scheme under ``name`` (module docstring); refuses a name already taken unless ``replace``."""
    spec = SchemeSpec(name, policy, params, description, derivation, compare, style, bool(estimates))
    if name in _REGISTRY and not replace:
        raise NfsimValueError(f"'name' must be a scheme name not yet registered (got {name!r})")
    _REGISTRY[name] = spec
    return spec


def unregister_scheme(name: str) -> None:
    """Remove a registered scheme (e.g. a test's toy scheme)."""
    _REGISTRY.pop(name, None)


def _load_plugins() -> None:
    global _PLUGINS_LOADED
    if _PLUGINS_LOADED:
        return
    _PLUGINS_LOADED = True
    from importlib.metadata import entry_points

    for ep in entry_points(group="nfsim.schemes"):
        try:
            ep.load()  # the module registers its schemes on import
        except Exception as exc:  # a broken plugin must not break nfsim: it is named when asked for
            text = str(exc).splitlines()[0] if str(exc) else ""
            _PLUGIN_ERRORS[ep.name] = f"{ep.value}: {type(exc).__name__}: {text}"
            warnings.warn(f"nfsim: the scheme plugin {ep.name!r} ({ep.value}) could not be loaded: "
                          f"{type(exc).__name__}: {text}", stacklevel=2)


def get_scheme(name) -> SchemeSpec:
    """The registered scheme ``name``; an unknown name is refused naming the registered ones."""
    spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None:
        _load_plugins()
        spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None:
        if name in _PLUGIN_ERRORS:
            raise NfsimValueError(f"'scheme' {name!r} is a plugin that could not be loaded ({_PLUGIN_ERRORS[name]})")
        check_choice("scheme", name, scheme_names())  # refuses, naming the registered schemes
    return spec


def scheme_names() -> tuple[str, ...]:
    """The registered scheme names, in registration order (the chapter's four first)."""
    _load_plugins()
    return tuple(_REGISTRY)


def schemes() -> tuple[SchemeSpec, ...]:
    """Every registered scheme."""
    _load_plugins()
    return tuple(_REGISTRY.values())
