"""nfsim._fastinit: a frozen dataclass's faster __init__ must be the generated one in every observable way."""

import dataclasses

import pytest

from nfsim._fastinit import fast_init


def _pair():
    def make():
        @dataclasses.dataclass(frozen=True)
        class Point:
            x: float
            y: float = 2.0
            tags: dict = dataclasses.field(default_factory=dict)
            derived: float = dataclasses.field(init=False, default=0.0)

            def __post_init__(self):
                object.__setattr__(self, "derived", self.x + self.y)
        return Point
    return make(), fast_init(make())


@pytest.mark.parametrize("args, kwargs", [((1.0,), {}), ((1.0, 3.0), {}), ((1.0,), {"tags": {"a": 1}}),
                                          ((), {"x": 4.0, "y": 5.0})])
def test_the_fast_init_builds_what_the_generated_one_builds(args, kwargs):
    plain, fast = _pair()
    a, b = plain(*args, **kwargs), fast(*args, **kwargs)
    assert vars(a) == vars(b) and repr(a).replace("Point", "") == repr(b).replace("Point", "")
    assert b.derived == b.x + b.y  # __post_init__ ran
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.x = 9.0  # still frozen
    assert dataclasses.replace(b, y=7.0).derived == b.x + 7.0
    assert fast(1.0) == fast(1.0) and fast(1.0) != fast(2.0)  # the generated __eq__ is kept


def test_the_default_factory_gives_each_instance_its_own_value_and_missing_arguments_are_refused():
    _, fast = _pair()
    a, b = fast(1.0), fast(1.0)
    assert a.tags == {} and a.tags is not b.tags
    with pytest.raises(TypeError):
        fast()  # x is required, as in the generated __init__
    with pytest.raises(TypeError):
        fast(1.0, 2.0, {}, 4.0)


def test_only_frozen_dataclasses_without_slots_are_accepted():
    @dataclasses.dataclass
    class Mutable:
        x: float

    with pytest.raises(TypeError, match="frozen dataclass"):
        fast_init(Mutable)

    @dataclasses.dataclass(frozen=True, slots=True)
    class Slotted:
        x: float

    with pytest.raises(TypeError, match="frozen dataclass"):
        fast_init(Slotted)


def test_the_protocol_objects_keep_their_checks():
    from nfsim._validate import NfsimValueError
    from nfsim.algorithms.tracking import Decision, FixedFocus, LinearFocus

    with pytest.raises(NfsimValueError, match="'r'"):
        FixedFocus(-1.0, 0.5)
    with pytest.raises(NfsimValueError, match="'every'"):
        LinearFocus(0, 1.0, 2.0, 0.0, 0.0, 1e-3, 0)
    with pytest.raises(NfsimValueError, match="interval_ttis"):
        Decision(None, 0, FixedFocus(1.0, 0.5))
    d = Decision(None, 3, FixedFocus(1.0, 0.5))
    assert d.report == {} and d.delay_ttis == 0 and d.report is not Decision(None, 3, FixedFocus(1.0, 0.5)).report
