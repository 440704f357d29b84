"""Bad input: one ValueError/TypeError naming the parameter, the rule and the value."""

import numpy as np
import pytest

import nfsim

D = nfsim.DMA()


@pytest.mark.parametrize(
    "call, field, rule, value",
    [
        (lambda: nfsim.depth_limits(D, 10.0, 1.5), "kappa", "(0, 1)", "1.5"),
        (lambda: nfsim.depth_limits(D, 10.0, 0.0), "kappa", "(0, 1)", "0.0"),
        (lambda: nfsim.depth_limits(D, 0.0, 0.5), "r", "> 0", "0.0"),
        (lambda: nfsim.depth_limits(D, [5.0, -1.0], 0.5), "r", "> 0", "-1.0"),
        (lambda: nfsim.angular_width(D, np.nan, 0.5), "phi", "not NaN", "nan"),
        (lambda: nfsim.angular_limits(D, 4.0, 0.5), "phi", "<= 3.14159", "4.0"),
        (lambda: nfsim.relative_gain(D, 5.0, 1.0, -5.0, 1.0), "r_hat", "> 0", "-5.0"),
        (lambda: nfsim.relative_gain(D, np.inf, 1.0, 5.0, 1.0), "r", "finite", "inf"),
        (lambda: nfsim.coherence_distance(D, 5.0, 1.0, 2.0), "kappa", "(0, 1)", "2.0"),
        (lambda: nfsim.beam_coherence_time(D, 5.0, 1.0, -3.0, 0.5), "speed", "> 0", "-3.0"),
        (lambda: nfsim.radial_samples_bound(D, 5.0, 0.5, 1.0), "delta", "(0, 1)", "1.0"),
        (lambda: nfsim.range_correlation(D, -1.0), "x", ">= 0", "-1.0"),
        (lambda: D.r_from_r0(0.5), "r0", "> 1.4975", "0.5"),
        (lambda: nfsim.snr_db(D, 0.0), "r0", "> 0", "0.0"),
    ],
)
def test_messages_name_field_rule_value(call, field, rule, value):
    with pytest.raises(ValueError) as err:
        call()
    msg = str(err.value)
    assert f"'{field}'" in msg and rule in msg and value in msg, msg
    assert "\n" not in msg


@pytest.mark.parametrize("bad", ["5", None, True, 1 + 2j, [1.0, "a"]])
def test_non_numeric_input_is_a_type_error(bad):
    with pytest.raises(TypeError, match="'r'"):
        nfsim.depth_limits(D, bad, 0.5)
