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


# -- paths: the checks the commands and simulate(record=...) make before any work ---------------------------
from nfsim._validate import check_input_file, check_input_folder, check_output_file, check_output_folder  # noqa: E402


def test_path_checks_name_the_field_the_rule_and_the_path(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    cases = [
        (lambda: check_output_file("record", tmp_path / "no" / "x.rrd", suffix=".rrd"),
         f"'record' must be a file in an existing folder (got {str(tmp_path / 'no' / 'x.rrd')!r}: there is no folder "
         f"{tmp_path / 'no'})"),
        (lambda: check_output_file("record", tmp_path, suffix=".rrd"),
         f"'record' must be a file to write (got {str(tmp_path)!r}: a folder)"),
        (lambda: check_output_file("record", plain / "x.rrd"),
         f"'record' must be a file in a writable folder (got {str(plain / 'x.rrd')!r}: {plain} is a file, not a folder)"),
        (lambda: check_output_file("record", tmp_path / "x.txt", suffix=".rrd"),
         f"'record' must be a file name ending in .rrd (got {str(tmp_path / 'x.txt')!r}: it does not end in .rrd)"),
        (lambda: check_output_folder("out", plain), f"'out' must be a folder (got {str(plain)!r}: a file)"),
        (lambda: check_output_folder("out", plain / "a" / "b"),
         f"'out' must be a folder nfsim can create (got {str(plain / 'a' / 'b')!r}: {plain} is a file, not a folder)"),
        (lambda: check_input_file("scenario", tmp_path / "none.toml"),
         f"'scenario' must be a readable file (got {str(tmp_path / 'none.toml')!r}: no such file)"),
        (lambda: check_input_file("scenario", tmp_path), f"'scenario' must be a readable file (got {str(tmp_path)!r}: a folder)"),
        (lambda: check_input_folder("folder", plain), f"'folder' must be a folder (got {str(plain)!r}: a file)"),
        (lambda: check_output_folder("out", ""), "'out' must be a path (got '')"),
        (lambda: check_output_file("record", "a\0b.rrd"), "'record' must be a path without NUL characters (got 'a\\x00b.rrd')"),
        (lambda: check_output_file("record", "x" * 5000 + ".rrd"), "'record' must be a path the file system accepts (got 'xxx"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError) as err:
            call()
        assert str(err.value).startswith(message), str(err.value)
        assert "\n" not in str(err.value)
    with pytest.raises(TypeError, match="'record' must be a path"):
        check_output_file("record", 3)
    assert check_output_file("record", tmp_path / "ok.rrd", suffix=".rrd") == tmp_path / "ok.rrd"
    assert check_output_folder("out", tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # checked, not created
    assert check_input_file("scenario", plain) == plain and check_input_folder("folder", tmp_path) == tmp_path
