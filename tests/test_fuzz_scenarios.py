"""Fuzzing the scenario loader through the CLI (issue 7): no document crashes `nfsim run` with a traceback.

Documents start from the real ``scenarios/*.toml`` and the small scenario of tests/test_study.py
and are mutated: keys deleted, renamed or added, values replaced by other types (strings, huge
and tiny numbers, NaN and inf, datetimes, nested lists and tables, unicode with control
characters), tables deleted or duplicated, garbage bytes injected, the text truncated, values
nested thousands of levels deep. Each document goes through ``nfsim.cli.main(["run", ...])``
in-process (stderr captured, SystemExit caught), with ``nfsim.study.runner.run_study`` replaced
by a stub: a document the loader refuses must give exactly one line on stderr, a non-zero
status and no output folder; one it accepts must reach the stub with ``--trajectories 1``
applied (exit 0, nothing on stderr). A few accepted documents then run for real in a
subprocess, and a few refused ones go through the real ``python -m nfsim.cli``.
"""

from __future__ import annotations

import contextlib
import datetime
import io
import json
import math
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import nfsim.cli
import nfsim.study.runner
from nfsim.study import load_scenario
from nfsim.study.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SMALL = """
[study]
name = "small"
seed = 11
trajectories = 3
batch = 1
schemes = ["adaptive", "fixed"]
figure = "r0"

[link]
kappa = 0.5
duration = 0.08

[sweep]
r0 = [15.0, 35.0]
"""
SEEDS = {p.stem: p.read_text() for p in sorted((ROOT / "scenarios").glob("*.toml"))}
SEEDS["small"] = SMALL
EXAMPLES = int(os.environ.get("NFSIM_FUZZ_EXAMPLES", "1000"))


# -- a minimal TOML writer (the standard library only reads TOML) -----------------------------------
def _string(v: str) -> str:
    """A TOML basic string: JSON's escapes, and DEL too (JSON leaves U+007F as it is; TOML refuses it raw)."""
    return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _string(v)  # a TOML basic string (control characters escaped)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_string(str(k))} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dump_toml(doc: dict) -> str:
    lines = [f"{_string(k)} = {_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_string(k)}]")
            lines += [f"{_string(kk)} = {_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


def test_writer_round_trips_the_seeds():
    for text in SEEDS.values():
        doc = tomllib.loads(text)
        assert tomllib.loads(dump_toml(doc)) == doc


# -- mutations ------------------------------------------------------------------------------------------
LINK_KEYS = ["kappa", "delta", "pilots", "r0", "speed", "duration", "tti", "trajectory", "angular", "combiner",
             "blockages", "blockage_rate", "outage_gain", "phi0", "spread", "n_control", "n_steps", "t_fix"]
scalars = st.one_of(
    st.integers(-(10**30), 10**30), st.sampled_from([0, -1, 2**63, 2**63 - 1, -(2**63) - 1, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e300, -1e300]),
    st.booleans(), st.text(max_size=20), st.sampled_from(["", "\x00", "a\nb", "\u202e", "\U0001F600", "adaptive"]),
    st.datetimes(timezones=st.just(datetime.timezone.utc)), st.dates(),
)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                                             max_size=3), max_leaves=8)
key_names = st.sampled_from(["study", "dma", "link", "sweep", "fixed", "name", "seed", "trajectories", "batch",
                             "schemes", "figure", "kind", "derive", "dma.n_elements", "dma.height", *LINK_KEYS]) | \
    st.text(min_size=1, max_size=12)


def _tables(doc):
    return [k for k, v in doc.items() if isinstance(v, dict)]


@st.composite
def mutated_documents(draw) -> bytes:
    doc = tomllib.loads(SEEDS[draw(st.sampled_from(sorted(SEEDS)))])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "rename", "set", "add", "drop_table", "add_table", "retype_table",
                                   "numeric", "list_shape"]))
        tables = _tables(doc)
        table = draw(st.sampled_from(tables)) if tables else None
        keys = sorted(doc[table]) if table else []
        key = draw(st.sampled_from(keys)) if keys else None
        if op == "delete" and key:
            del doc[table][key]
        elif op == "rename" and key:
            doc[table][key + draw(st.sampled_from(["s", "_", "\u0301", " "]))] = doc[table].pop(key)
        elif op == "set" and key:
            doc[table][key] = draw(values)
        elif op == "add" and table:
            doc[table][draw(key_names)] = draw(values)
        elif op == "drop_table" and table:
            del doc[table]
        elif op == "add_table":
            doc[draw(key_names)] = draw(st.dictionaries(key_names, values, max_size=3))
        elif op == "retype_table" and table:
            doc[table] = draw(values)
        elif op == "numeric" and key and isinstance(doc[table][key], (int, float)) and not isinstance(
                doc[table][key], bool):
            x = doc[table][key]
            doc[table][key] = draw(st.sampled_from([-x, 0, x * 1e300, x * 1e-300, float(x), int(x) if math.isfinite(
                x) else 0, x + 0.5, math.nan, math.inf, 10**30]))
        elif op == "list_shape" and key:
            x = doc[table][key]
            doc[table][key] = draw(st.sampled_from([[x], [], [[x]], [x, x], x[0] if isinstance(x, list) and x else x,
                                                    list(range(1000))]))
    text = dump_toml(doc).encode("utf-8")
    tail = draw(st.sampled_from(["none", "none", "garbage", "truncate", "deep_list", "deep_table", "bom", "nul",
                                 "dup_header"]))
    at = draw(st.integers(0, len(text)))
    if tail == "garbage":
        text = text[:at] + draw(st.binary(min_size=1, max_size=16)) + text[at:]
    elif tail == "truncate":
        text = text[:at]
    elif tail in ("deep_list", "deep_table"):
        n = draw(st.sampled_from([50, 500, 3000, 20000]))
        deep = "[" * n + "1" + "]" * n if tail == "deep_list" else "{a=" * n + "1" + "}" * n
        text = b"[link]\nkappa = " + deep.encode() + b"\n" + text
    elif tail == "bom":
        text = "\ufeff".encode() + text
    elif tail == "nul":
        text = text[:at] + b"\x00" + text[at:]
    elif tail == "dup_header":
        text = text + b"\n[study]\nname = 'again'\n"
    return text


# -- running the CLI in-process ---------------------------------------------------------------------------
class _Stub:
    """Stands in for run_study: records the validated scenario, writes nothing."""

    def __init__(self):
        self.calls = []

    def __call__(self, scenario, out, **kwargs):
        self.calls.append((scenario, out, kwargs))
        return dict(tasks=1, ran=1, reused=0)


def run_cli(args, monkeypatch) -> tuple[object, str, str, _Stub]:
    stub = _Stub()
    monkeypatch.setattr(nfsim.study.runner, "run_study", stub)
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            rc = nfsim.cli.main(args)
        except SystemExit as exc:  # argparse; anything else escaping is a traceback for the user
            rc = exc.code
    return rc, out.getvalue(), err.getvalue(), stub


def check_document(text: bytes, monkeypatch) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        path, out = Path(tmp) / "scenario.toml", Path(tmp) / "out"
        path.write_bytes(text)
        rc, stdout, stderr, stub = run_cli(["run", str(path), "--out", str(out), "--trajectories", "1",
                                            "--workers", "0"], monkeypatch)
        lines = stderr.splitlines()
        try:
            load_scenario(path)
            accepted = True
        except ScenarioError:
            accepted = False
        if stub.calls:  # accepted: the study would start, with the override applied
            assert accepted and rc == 0 and stderr == "", (rc, stderr)
            (scenario, _, _), = stub.calls
            assert scenario.trajectories == 1
            return "accepted"
        assert not accepted
        assert rc not in (0, None) and len(lines) == 1 and lines[0].startswith("nfsim: error: "), (rc, stderr)
        assert "Traceback" not in stderr and str(path) in lines[0]
        assert not out.exists()
        return "refused"


FOUND = {"accepted": 0, "refused": 0}


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow, HealthCheck.data_too_large])
@given(text=mutated_documents())
# each of these crashed `nfsim run` with a traceback before issue 7
@example(text=b"[study]\nname='x'\n[link]\nkappa = " + b"[" * 5000 + b"]" * 5000 + b"\n")  # RecursionError
@example(text=b"[study]\nname='x'\n[link]\nspeed = " + b"9" * 400 + b"\n")  # OverflowError: int to float
@example(text=b"[study]\nname='x'\n[link]\nspeed = " + b"9" * 5000 + b"\n")  # ValueError: > 4300 digits
@example(text=b"[study]\nname='x'\n[link]\npilots = 123456789012345678901234567890\n")  # numba: int64 overflow
@example(text=SMALL.replace("r0 = [15.0, 35.0]", "'dma.n_elements' = [1" + "0" * 400 + "]").encode())
@example(text=SMALL.replace('name = "small"', 'name = "small"\n"\\r" = 1').encode())  # a key that breaks the line
@example(text=SMALL.replace("kappa = 0.5", "kappa = [0.5]").encode())  # a nameless TypeError
def test_mutated_documents_never_crash_the_cli(text, monkeypatch):
    FOUND[check_document(text, monkeypatch)] += 1


# accepted before issue 7, then every task failed, ran for ever or exhausted the memory
ONCE_ACCEPTED = {
    "speed": ("duration = 0.08", "speed = 1e-300"),  # a Bezier track of 10^300 TTIs
    "tti": ("duration = 0.08", "duration = 0.08\ntti = 1e-300"),
    "r0": ("r0 = [15.0, 35.0]", "r0 = [1e300]"),  # a NaN track
    "blockage_rate": ("duration = 0.08", "duration = 0.08\nblockage_rate = 1e100"),  # an endless draw loop
    "n_steps": ("duration = 0.08", "duration = 0.08\nn_steps = 1000000000"),  # 75 GB of track
    "noise_dbm": ("duration = 0.08", "duration = 0.08\nnoise_dbm = 1e300"),  # 10^(dBm/10) overflows
    "sweep.r0": ("r0 = [15.0, 35.0]", "r0 = [15, 15.0]"),  # the same point twice, with different seeds
    "study.name": ('name = "small"', 'name = "a\\nb"'),  # a name that breaks the summary line
    "elements": ("[link]", "[dma]\nn_microstrips = 64\nn_elements = 100000\nelement_spacing = 1e-4\nheight = -5.0\n"
                 "[link]"),  # 6.4e6 elements, every TTI ~3000 times the chapter's cost
}


@pytest.mark.parametrize("case", sorted(ONCE_ACCEPTED))
def test_documents_that_used_to_start_a_doomed_study_are_refused(case, monkeypatch):
    old, new = ONCE_ACCEPTED[case]
    assert old in SMALL
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_text(SMALL.replace(old, new))
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
    word = {"elements": "elements", "tti": "tti", "speed": "speed"}.get(case, f"'{case}'")
    assert word in str(info.value), str(info.value)
    assert check_document(SMALL.replace(old, new).encode(), monkeypatch) == "refused"


# accepted, then every task (or every task of one point) failed at run time with a message naming another field
DOOMED_AT_RUN_TIME = {
    "speed": ("duration = 0.08", "speed = 1e9", "'speed' must be <= 1.414e+05 m/s at 'tti' = 0.0005 s (got 1000000000.0)"),
    "swept_speed": ("r0 = [15.0, 35.0]", "speed = [10.0, 1e9]", "[sweep] at speed=1000000000.0: 'speed' must be <= "),
    "tti": ("duration = 0.08", "tti = 10.0", "'speed' must be <= 7.071 m/s at 'tti' = 10 s (got 10.0)"),
    "duration": ("duration = 0.08", "duration = 1e-4", "[link] 'duration' must be >= 0.001 s, 3 TTIs of 0.0005 s"),
    "min_range": ("duration = 0.08", "duration = 0.08\nmin_range = 1000.0",
                  "'min_range' must be below the scenario point's distance from the array axis"),
    "circle": ("duration = 0.08", "duration = 0.08\ntrajectory = 'circle'\nspeed = 1000.0",
               "'speed' x 'track_duration' must be < "),
    "straight": ("duration = 0.08", "duration = 0.08\ntrajectory = 'straight'\nheading = -1.5\nspeed = 100.0",
                 "'speed' x 'track_duration' must be < 14.96 m on this heading"),
    "pilots": ("duration = 0.08", "duration = 0.08\npilots = 1000000",
               "'pilots' must be <= 80000 (got 1000000): a burst of 1000000 pilots of 1e-06 s lasts 1 s"),
    "cell": ("duration = 0.08", "speed = 1e6\n[cell]\nusers = 3", "'speed' must be <= 1.334e+05 m/s"),
    "unused_scheme_table": ("duration = 0.08", "duration = 0.08\n[schemes.nr]\nfilter_coefficient = 10",
                            "[schemes.nr] 'filter_coefficient' must be one of fc0, fc1,"),
    "plugin_path": ('name = "small"', 'name = "small"\nplugins = ["/tmp/myschemes.py"]',
                    "'study.plugins' must be a list of importable module names, e.g. 'mypackage.schemes', not file paths"),
}


@pytest.mark.parametrize("case", sorted(DOOMED_AT_RUN_TIME))
def test_documents_whose_tasks_all_failed_are_refused_naming_the_field(case, monkeypatch):
    old, new, message = DOOMED_AT_RUN_TIME[case]
    assert old in SMALL
    text = SMALL.replace(old, new)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_text(text)
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
    assert message in str(info.value), str(info.value)
    assert check_document(text.encode(), monkeypatch) == "refused"


# accepted, then ran something else than the file says: a table dropped unseen, one point run twice
SILENTLY_MISREAD = {
    "link_scheme_options": ("duration = 0.08", "duration = 0.08\nscheme_options = {nr = {filter_coefficient = 10}}",
                            "'link.scheme_options' is not allowed here (use a [schemes.<name>] table per scheme)"),
    "two_spellings": ('"adaptive", "fixed"', '"nr"', "'sweep.nr.filter_coefficient' must be a list without repeats "
                                                      "(got ['fc3', 3])"),
}


@pytest.mark.parametrize("case", sorted(SILENTLY_MISREAD))
def test_documents_that_ran_something_else_are_refused(case, monkeypatch):
    old, new, message = SILENTLY_MISREAD[case]
    text = SMALL.replace(old, new)
    if case == "two_spellings":
        text = text.replace("r0 = [15.0, 35.0]", '"nr.filter_coefficient" = ["fc3", 3]')
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_text(text)
        with pytest.raises(ScenarioError) as info:
            load_scenario(path)
    assert message in str(info.value), str(info.value)
    assert check_document(text.encode(), monkeypatch) == "refused"


def test_the_3gpp_name_of_an_nr_field_and_a_byte_order_mark_are_accepted(monkeypatch):
    text = SMALL.replace('"adaptive", "fixed"', '"nr"').replace("duration = 0.08", "duration = 0.08\n[schemes.nr]\n"
                                                                                      "filter_coefficient = 'fc3'")
    assert check_document(text.encode(), monkeypatch) == "accepted"
    assert check_document("\ufeff".encode() + SMALL.encode(), monkeypatch) == "accepted"  # as some editors save it


def test_the_fuzzer_reaches_both_outcomes():
    """Guard against a generator that only ever produces refused (or accepted) documents."""
    if FOUND["accepted"] + FOUND["refused"] < 50:
        pytest.skip("run together with test_mutated_documents_never_crash_the_cli")
    assert FOUND["accepted"] >= 3 and FOUND["refused"] >= 50, FOUND


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_unmutated_seeds_are_accepted(name, monkeypatch, tmp_path):
    path = tmp_path / f"{name}.toml"
    path.write_text(SEEDS[name])
    assert check_document(path.read_bytes(), monkeypatch) == "accepted"


# -- real processes --------------------------------------------------------------------------------------
def _nfsim(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "nfsim.cli", *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONWARNINGS": "default"})


@pytest.mark.parametrize("text", [
    b"[study]\nname='x'\n[link]\nkappa = " + b"[" * 5000 + b"]" * 5000 + b"\n",
    SMALL.encode()[:60] + bytes(range(256)) + SMALL.encode()[60:],
    SMALL.replace("kappa = 0.5", "kappa = 'half'").encode(),
], ids=["deep", "garbage", "wrong_type"])
def test_refused_documents_in_a_real_process(tmp_path, text):
    path, out = tmp_path / "bad.toml", tmp_path / "out"
    path.write_bytes(text)
    proc = _nfsim("run", str(path), "--out", str(out), "--trajectories", "1")
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("nfsim: error: "), proc.stderr
    assert not out.exists()


LEGAL = {  # unusual but legal values: each document below must load and run to the end
    "study": {"name": st.text(min_size=1, max_size=30).filter(str.isprintable), "seed": st.integers(0, 2**63 - 1),
              "description": st.text(max_size=50)},
    # pilots: a burst of N_p pilots of 1 us must end within the 80 ms run (a longer one is refused)
    "link": {"kappa": st.floats(0.05, 0.95), "delta": st.floats(0.9, 0.999), "pilots": st.integers(1, 50_000),
             "speed": st.floats(2.0, 50.0), "outage_gain": st.floats(0.0, 0.9), "phi0": st.floats(0.5, 2.6),
             "tx_power_dbm": st.floats(-30.0, 40.0), "blockage_rate": st.floats(0.0, 100.0),
             "angular": st.sampled_from(["closed", "exact"]), "grid_rule": st.sampled_from(["covering", "published"]),
             "combiner": st.sampled_from(["centred", "exact", "fresnel"]), "r0": st.floats(6.0, 500.0)},
    # N_e <= 400 and |z0| <= 1 m keep the array centre within 2 m of the UE plane: any r0 >= 6 m is legal
    "dma": {"n_elements": st.integers(2, 400), "n_microstrips": st.integers(1, 16), "height": st.floats(-1.0, 1.0),
            "attenuation": st.floats(0.0, 2.0)},
}


@st.composite
def legal_documents(draw) -> str:
    doc = tomllib.loads(SMALL)
    doc["link"]["duration"] = 0.08  # 160 TTIs a run: the real runs stay short
    for table in draw(st.lists(st.sampled_from(sorted(LEGAL)), min_size=1, max_size=3)):
        key = draw(st.sampled_from(sorted(LEGAL[table])))
        doc.setdefault(table, {})[key] = draw(LEGAL[table][key])
    if draw(st.booleans()):
        doc["sweep"] = {"r0": sorted(set(draw(st.lists(st.floats(6.0, 100.0), min_size=1, max_size=2))))}
    return dump_toml(doc)


@settings(max_examples=int(os.environ.get("NFSIM_LEGAL_EXAMPLES", "4")), deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=legal_documents())
def test_legal_mutations_run_to_the_end(text, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("legal")
    path, out = tmp / "legal.toml", tmp / "out"
    path.write_text(text)
    proc = _nfsim("run", str(path), "--out", str(out), "--trajectories", "1", "--workers", "0")
    assert "Traceback" not in proc.stderr
    if proc.returncode != 0:  # the one refusal only a run can find (docs/reliability.md), on one line
        last = proc.stderr.splitlines()[-1]
        assert proc.returncode == 2 and last.startswith("nfsim: error: "), proc.stderr
        assert "no estimation slot" in last, (text, last)
        return
    assert (out / "summary.csv").exists() and (out / "aggregate.csv").exists()
