"""A frozen dataclass's ``__init__`` that writes the instance's ``__dict__`` directly.

The ``__init__`` that :func:`dataclasses.dataclass` generates for ``frozen=True`` assigns each
field through ``object.__setattr__`` (a global lookup, an attribute lookup and a call per field:
~0.2 us a field). A tracker's slot builds about seven small frozen objects (the plan, the
estimate, the decision, its beam, the filter's state), so that cost is a sizeable share of the
Python a slot runs. :func:`fast_init` replaces the generated ``__init__`` by one with the same
signature, defaults and ``__post_init__`` call that stores the fields into ``self.__dict__``
(the instance stays frozen: ``setattr`` still raises, ``dataclasses.replace`` still works).
"""

from __future__ import annotations

import dataclasses

__all__ = ["fast_init"]


def fast_init(cls):
    """Class decorator for a frozen dataclass without ``__slots__`` or ``InitVar`` fields (module docstring)."""
    if not (dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen) or "__slots__" in cls.__dict__:
        raise TypeError(f"fast_init needs a frozen dataclass without __slots__ (got {cls.__name__})")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    names = {f.name for f in fields}
    if len(names) != len(fields) or any(isinstance(f.type, dataclasses.InitVar) or f.kw_only for f in fields):
        raise TypeError(f"fast_init cannot rebuild the __init__ of {cls.__name__}")
    scope: dict = {"_MISSING": dataclasses.MISSING}
    params, body = [], []
    for f in fields:
        if f.default is not dataclasses.MISSING:
            scope[f"_default_{f.name}"] = f.default
            params.append(f"{f.name}=_default_{f.name}")
            body.append(f"    d[{f.name!r}] = {f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            scope[f"_factory_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_MISSING")
            body.append(f"    d[{f.name!r}] = _factory_{f.name}() if {f.name} is _MISSING else {f.name}")
        else:
            params.append(f.name)
            body.append(f"    d[{f.name!r}] = {f.name}")
    # fields with init=False and a default are set as the generated __init__ sets them
    for f in dataclasses.fields(cls):
        if not f.init and f.default is not dataclasses.MISSING:
            scope[f"_default_{f.name}"] = f.default
            body.append(f"    d[{f.name!r}] = _default_{f.name}")
    if hasattr(cls, "__post_init__"):
        body.append("    self.__post_init__()")
    source = f"def __init__(self, {', '.join(params)}):\n    d = self.__dict__\n" + "\n".join(body) + "\n"
    exec(source, scope)  # noqa: S102 - source built from the class's own field names
    init = scope["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__module__ = cls.__module__
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init
    return cls
