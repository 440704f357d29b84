"""A scheme is one place: a toy scheme defined here runs through every entry point without touching nfsim.

The toy registers itself (nfsim.register_scheme) with its own frozen parameters and messages,
then runs through ``simulate``, ``nfsim simulate --scheme``, a scenario file (serially and on a
Dask worker, through ``study.plugins``) and ``nfsim figures``. Nothing else in the package names it.
"""

from __future__ import annotations

import json
import math
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

import nfsim
from nfsim.algorithms.tracking import Decision, FixedFocus, SearchPlan
from nfsim.cli import main

TOY_MODULE = textwrap.dedent('''
    """A toy scheme: Algorithm 1's grid on a circle of fixed radius, re-estimated every ``step`` TTIs."""
    from dataclasses import dataclass

    from nfsim import register_scheme
    from nfsim.validation import check_int, check_scalar
    from nfsim.algorithms.tracking import Decision, FixedFocus, SearchPlan


    @dataclass(frozen=True)
    class ToyParams:
        step: int = 5
        radius: float = 0.3

        def __post_init__(self):
            object.__setattr__(self, "step", check_int("step", self.step, ge=1))
            object.__setattr__(self, "radius", check_scalar("radius", self.radius, gt=0.0))


    class ToyPolicy:
        estimates = True

        def __init__(self, link, params):
            self.params, self.delta, self.tti = params, link.delta, link.tti

        def _decision(self, r, phi, count):
            return Decision((r, phi, count), self.params.step, FixedFocus(r, phi),
                            {"t_c_s": self.params.step * self.tti, "toy_count": count})

        def start(self, first, second):
            return self._decision(second.r, second.phi, 0)

        def plan(self, state, now, trigger):
            return SearchPlan(state[0], state[1], self.params.radius, "nonuniform", self.delta)

        def update(self, state, estimate, now):
            return self._decision(estimate.r, estimate.phi, state[2] + 1)


    register_scheme("toy", ToyPolicy, params=ToyParams, description="a toy: every `step` TTIs, fixed radius",
                    replace=True)
''')


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """The toy scheme, registered from a module file (importable by Dask workers too)."""
    (tmp_path / "nfsim_toy_scheme.py").write_text(TOY_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))
    sys.modules.pop("nfsim_toy_scheme", None)
    import nfsim_toy_scheme  # noqa: F401  (registers "toy")

    yield "toy"
    nfsim.unregister_scheme("toy")
    sys.modules.pop("nfsim_toy_scheme", None)


def test_simulate_runs_the_toy_with_its_own_parameters(toy):
    cfg = nfsim.LinkConfig(scheme="toy", r0=15.0, duration=0.1, scheme_options={"toy": {"step": 7}})
    assert cfg.params.step == 7 and cfg.params.radius == 0.3
    run = nfsim.simulate(cfg, seed=3)
    est = run.slots[run.slots.trigger != "initial"]
    assert len(est) > 5
    # every slot 7 TTIs after the previous one, on the toy's circle, its report in the slot table
    assert (np.diff(run.slots.tti.to_numpy()[1:]) == 7).all()
    np.testing.assert_array_equal(est.radius_m, 0.3)
    np.testing.assert_array_equal(est.toy_count, np.arange(1, len(est) + 1))
    np.testing.assert_allclose(est.t_c_s, 7 * 0.5e-3)
    np.testing.assert_array_equal(est.centre_r_m.to_numpy()[1:], est.r_hat_m.to_numpy()[:-1])
    assert run.summary["scheme"] == "toy" and 0 < run.summary["mean_gain"] <= 1


def test_the_toy_refuses_its_bad_parameters_by_name(toy):
    with pytest.raises(ValueError, match=r"'step' must be >= 1 \(got 0\)"):
        nfsim.LinkConfig(scheme="toy", scheme_options={"toy": {"step": 0}})
    with pytest.raises(TypeError, match="unknown 'toy' parameter 'stpe' \\(known: radius, step\\)"):
        nfsim.LinkConfig(scheme="toy", scheme_options={"toy": {"stpe": 3}})
    with pytest.raises(ValueError, match="'scheme_options.toy.kappa' is a LinkConfig field"):
        nfsim.LinkConfig(scheme="toy", scheme_options={"toy": {"kappa": 0.3}})
    with pytest.raises(ValueError, match="'scheme' must be one of adaptive, fixed, every_tti, genie, predictive, nr, nr_near, toy"):
        nfsim.LinkConfig(scheme="toi")


def test_cli_simulate_runs_the_toy(toy, capsys):
    assert main(["simulate", "--scheme", "toy", "--option", "step=9", "--duration", "0.05", "--r0", "10"]) == 0
    out = capsys.readouterr().out
    assert "scheme" in out and "toy" in out
    assert main(["simulate", "--scheme", "toy", "--option", "step=0", "--duration", "0.05"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["nfsim: error: 'step' must be >= 1 (got 0)"]


SCENARIO = """
[study]
name = "toy_study"
seed = 5
trajectories = 2
batch = 2
schemes = ["adaptive", "toy"]
plugins = ["nfsim_toy_scheme"]
figure = "r0"

[link]
duration = 0.05

[schemes.toy]
radius = 0.25

[sweep]
r0 = [10.0, 20.0]
"toy.step" = [3, 6]
"""


@pytest.mark.parametrize("workers", [0, 1])
def test_a_scenario_file_and_figures_run_the_toy(toy, tmp_path, workers, capsys):
    path = tmp_path / "toy.toml"
    path.write_text(SCENARIO)
    out = tmp_path / f"out{workers}"
    assert main(["run", str(path), "--out", str(out), "--workers", str(workers)]) == 0
    import pandas as pd

    summary = pd.read_csv(out / "summary.csv")
    toy_rows = summary[summary.scheme == "toy"]
    assert len(toy_rows) == 2 * 2 * 2 and set(toy_rows["toy.step"]) == {3, 6}
    # the toy's step shows in its estimation count (0.05 s = 101 TTIs)
    by_step = toy_rows.groupby("toy.step").n_estimations.mean()
    assert by_step[3] > 1.8 * by_step[6]
    assert main(["figures", str(out)]) == 0
    assert (out / "gain_vs_r0.png").stat().st_size > 10_000
    manifest = json.loads((out / "study.json").read_text())
    assert manifest["schemes"] == ["adaptive", "toy"]


def test_a_plugin_that_cannot_be_imported_is_one_line(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[study]\nname = "x"\nplugins = ["no_such_module_anywhere"]\n')
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'study.plugins' names a module that cannot be imported" in err[0]
    assert not (tmp_path / "o").exists()


def test_registry_refuses_bad_registrations():
    with pytest.raises(ValueError, match="not yet registered"):
        nfsim.register_scheme("adaptive", lambda link, params: None)
    with pytest.raises(ValueError, match="letters, digits and _"):
        nfsim.register_scheme("my scheme", lambda link, params: None)
    with pytest.raises(TypeError, match="'params' must be a dataclass type"):
        nfsim.register_scheme("x1", lambda link, params: None, params=dict)
    assert nfsim.scheme_names()[:4] == ("adaptive", "fixed", "every_tti", "genie")
