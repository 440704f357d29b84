"""The validation helpers of nfsim, for code that extends it (a scheme's parameter class, a policy).

One message shape everywhere: ``'field' must be <rule> (got <value>)``, raised as
:class:`NfsimValueError` / :class:`NfsimTypeError` (subclasses of ValueError / TypeError), which
the CLI prints as one line. Example: a scheme's parameters::

    @dataclass(frozen=True)
    class HoldParams:
        every: int = 10

        def __post_init__(self):
            object.__setattr__(self, "every", check_int("every", self.every, ge=1))
"""

from ._validate import (NfsimTypeError, NfsimValueError, check_choice, check_fraction, check_int, check_keys,
                        check_real, check_rng, check_scalar, short_repr)

__all__ = ["NfsimValueError", "NfsimTypeError", "check_real", "check_scalar", "check_int", "check_fraction",
           "check_rng", "check_choice", "check_keys", "short_repr"]
