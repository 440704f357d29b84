"""The three analysis figures of the chapter's Sec. 3 (scenarios/fig_dr_limits*.py, fig_dr_dphi_limits.py).

Each script's compute function runs on a reduced grid; the checks are the chapter's statements
about those figures, measured on the exact correlation (numbers measured on the full grids are
quoted in the comments).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import nfsim

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _load(name: str):
    """Import scenarios/<name>.py (a script directory, not a package) under a private module name."""
    spec = importlib.util.spec_from_file_location(f"_nfsim_scenario_{name}", SCENARIOS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # so that pickling by reference works
    spec.loader.exec_module(module)
    return module


dr = _load("fig_dr_limits")
att = _load("fig_dr_limits_attenuation")
dphi = _load("fig_dr_dphi_limits")


def _check_written(df: pd.DataFrame, csv: Path, png: Path) -> None:
    assert csv.is_file() and png.is_file()
    assert png.read_bytes()[:8] == PNG_MAGIC
    back = pd.read_csv(csv)
    assert list(back.columns) == list(df.columns)
    numeric = df.select_dtypes("number").columns
    np.testing.assert_allclose(back[numeric].to_numpy(float), df[numeric].to_numpy(float), rtol=1e-9, equal_nan=True)


# -- Fig. "Dr limits" -------------------------------------------------------------------------------
class TestDrLimits:
    dma = nfsim.DMA().centred()
    r_lim = float(nfsim.focus_limit_range(dma, 0.5))

    @pytest.fixture(scope="class")
    def table(self):
        r0 = np.r_[3.0, 4.0, self.dma.fresnel_distance, 10.0, 20.0, 27.0, 0.9 * self.r_lim, 1.1 * self.r_lim, 50.0]
        phi = np.linspace(np.pi / 6, 5 * np.pi / 6, 9)
        return dr.compute(r0=r0, phi=phi)

    def test_gain_at_both_limits_is_half_for_every_azimuth(self, table):
        # Full grid (phi over [0, pi], r0 in 3..60 m): minus 0.4929..0.5063, plus 0.4928..0.5038.
        assert np.all(np.abs(table[["gain_minus_min", "gain_minus_max"]].to_numpy() - 0.5) <= 0.02)
        finite = np.isfinite(table["depth_plus_m"])
        assert finite.sum() >= 6
        assert np.all(np.abs(table.loc[finite, ["gain_plus_min", "gain_plus_max"]].to_numpy() - 0.5) <= 0.02)

    def test_limits_do_not_depend_on_azimuth(self, table):
        # Statement 1's claim for N_e >> N_m; the widest band over phi in [0, pi] measured 1.2e-4.
        for side in ("minus", "plus"):
            spread = (table[f"gain_{side}_max"] - table[f"gain_{side}_min"]).dropna()
            assert spread.max() < 1e-3

    def test_delta_plus_is_infinite_exactly_past_r_lim(self, table):
        past = table["r_m"] >= self.r_lim
        assert past.any() and (~past).any()
        assert np.all(np.isinf(table.loc[past, "depth_plus_m"]))
        assert np.all(np.isfinite(table.loc[~past, "depth_plus_m"]))
        assert table.loc[past, "gain_plus_mean"].isna().all()
        minus, plus = nfsim.depth_limits(self.dma, table["r_m"].to_numpy(), 0.5)
        np.testing.assert_array_equal(table["depth_minus_m"], minus)
        np.testing.assert_array_equal(table["depth_plus_m"], plus)

    def test_planar_beam_reaches_kappa_at_r_lim(self, table):
        # No finite Delta^+ past r_lim means the beam focused at infinity keeps kappa: measured 0.414 at
        # 0.9 r_lim and 0.560 at 1.1 r_lim.
        r0 = table["r0_m"].to_numpy()
        below = table["gain_far_max"][np.isclose(r0, 0.9 * self.r_lim)].item()
        above = table["gain_far_min"][np.isclose(r0, 1.1 * self.r_lim)].item()
        assert below < 0.5 < above

    def test_run_writes_csv_and_png(self, tmp_path):
        df, csv, png = dr.run(tmp_path / "figs", r0=[3.0, 5.0, 10.0, 30.0, 50.0], phi=[0.0, np.pi / 2, np.pi])
        _check_written(df, csv, png)
        assert {"r0_m", "depth_minus_m", "depth_plus_m", "gain_minus_mean", "gain_plus_max"} <= set(df.columns)
        assert np.isinf(pd.read_csv(csv)["depth_plus_m"].iloc[-1])


# -- Fig. "Dr limits with attenuation" -------------------------------------------------------------------
class TestDrLimitsAttenuation:
    n_elements = [200, 400, 1000, 2000]

    @pytest.fixture(scope="class")
    def table(self):
        return att.compute(n_elements=self.n_elements, workers=1)

    def test_alpha_zero_is_the_lossless_array_exactly(self, table):
        lossless = table[table["alpha_per_m"] == 0.0].set_index("n_elements")
        for n in self.n_elements:
            dma = nfsim.DMA(n_elements=n).centred()
            minus, plus = nfsim.depth_limits(dma, 28.0, 0.5)
            assert lossless.loc[n, "depth_minus_m"] == minus and lossless.loc[n, "depth_plus_m"] == plus
            assert lossless.loc[n, "height_m"] == -0.5 * (n - 1) * dma.element_spacing
        minus, plus = nfsim.depth_limits_exact(nfsim.DMA(n_elements=200).centred(), 28.0, np.pi / 4, 0.5)
        assert lossless.loc[200, "depth_minus_exact_m"] == minus and lossless.loc[200, "depth_plus_exact_m"] == plus
        assert np.all(lossless[["minus_rel_diff_lossless", "plus_rel_diff_lossless"]].to_numpy() == 0.0)

    def test_lossy_brute_force_matches_closed_form_within_3_percent(self, table):
        # Measured over 26 N_e values <= 2000 on the full grid: |Delta^-| error up to 2.5 % (Duroid
        # 5880), 2.6 % (RO 3003), 1.8 % (lossless), growing with N_e as r = 28 m nears the strip length.
        lossy = table[table["alpha_per_m"] > 0]
        assert np.all(np.abs(lossy["minus_closed_rel_err"]) < 0.03)
        tight = lossy[lossy["r_m"] <= 0.5 * lossy["r_lim_m"]]
        assert len(tight) >= 6  # N_e = 200 (r_lim ~ 28.7 m) is left out, the rest stay in
        assert np.all(np.abs(tight["plus_closed_rel_err"]) < 0.03)

    def test_columns_w_and_differences(self, table):
        np.testing.assert_allclose(table["w"], 0.5 * table["n_elements"] * 0.005 * table["alpha_per_m"], rtol=1e-12)
        ref = table[table["alpha_per_m"] == 0.0].set_index("n_elements")["depth_minus_m"]
        expect = table["depth_minus_m"] / ref.reindex(table["n_elements"]).to_numpy() - 1
        np.testing.assert_allclose(table["minus_rel_diff_lossless"], expect, rtol=1e-12)
        summ = att.summary(table)
        duroid = summ.set_index("alpha_per_m").loc[0.7381]
        assert duroid["closed_minus_max_rel_diff"] == pytest.approx(
            np.abs(table.loc[table["alpha_per_m"] == 0.7381, "minus_rel_diff_lossless"]).max())

    def test_plus_and_minus_converge_as_the_strip_grows(self, table):
        # Caption of the chapter's figure: Delta^+ -> Delta^- for large N_e (ratio 1.02 at N_e = 2000).
        for _, g in table.groupby("alpha_per_m"):
            ratio = (g["depth_plus_m"] / g["depth_minus_m"]).to_numpy()
            assert np.all(np.diff(ratio) < 0) and ratio[-1] < 1.05

    @pytest.mark.xfail(
        strict=True,
        raises=AssertionError,
        reason="measured: over N_e <= 2000 the lossy closed-form Delta^- differs from the lossless one by up to "
        "6.8 % (Duroid 5880, at N_e ~ 1000) and 11.2 % (RO 3003, at N_e = 2000); Delta^+ by up to 7.2 % / "
        "11.4 % where r <= r_lim / 2 (the brute force agrees). Not 'identical'.",
    )
    def test_chapter_claim_lossy_identical_to_lossless_up_to_2000(self, table):
        lossy = table[table["alpha_per_m"] > 0]
        assert np.all(np.abs(lossy["minus_rel_diff_lossless"]) < 0.01)

    @pytest.mark.parametrize(
        "kwargs, message",
        [
            ({"attenuations": (0.7381,)}, "'attenuations' must include 0"),
            ({"n_elements": [200.5]}, "'n_elements' must be integers"),
            ({"workers": 0}, "'workers' must be >= 1"),
        ],
    )
    def test_bad_input_is_refused_by_name(self, kwargs, message):
        with pytest.raises(nfsim.NfsimValueError, match=message):
            att.compute(**{"n_elements": [200], **kwargs})

    def test_run_writes_csv_and_png(self, tmp_path):
        df, csv, png = att.run(tmp_path, n_elements=[200, 300], attenuations=(0.0, 0.7381))
        _check_written(df, csv, png)
        assert (tmp_path / "fig_dr_limits_attenuation_summary.csv").is_file()
        assert df[["depth_minus_exact_m", "depth_plus_exact_m"]].notna().all().all()  # brute force on every row


# -- Fig. "Dr and Dphi limits" ------------------------------------------------------------------------------
class TestDrDphiLimits:
    @pytest.fixture(scope="class")
    def table(self):
        return dphi.compute(r0=[3.0, 6.0, 10.0, 20.0, 27.0, 40.0, 100.0, 250.0])

    def test_exact_azimuth_limit_halves_the_gain(self, table):
        # Full grid 3..250 m: 0.5000..0.5034 on both sides.
        for col in ("gain_angle_exact", "gain_angle_exact_minus"):
            assert np.all(np.abs(table[col] - 0.5) <= 0.02)

    def test_both_limits_quarter_the_gain(self, table):
        # Full grid: (r + Delta^+, phi + Delta^+_phi) 0.2465..0.2549, (r - Delta^-, ...) 0.2463..0.2525.
        plus = table["gain_both_plus_exact"].dropna()
        assert len(plus) == 5
        assert np.all(np.abs(plus - 0.25) <= 0.02)
        assert np.all(np.abs(table["gain_both_minus_exact"] - 0.25) <= 0.02)

    def test_closed_form_width_is_what_statement_2_predicts(self, table):
        # Eq. (Dphi) is about 5.7 % wider than the exact limit at pi/4: the gain there is 0.455..0.459,
        # L^2(zeta(Delta)) = 0.4552. Statement 2 holds; the small-angle step of eq. (Dphi) costs the 0.045.
        assert np.all(np.abs(table["gain_angle_closed"] - table["statement2_angle_closed"]) < 0.01)
        assert np.all(table["gain_angle_closed"] < 0.5 - 0.03)

    def test_past_r_rd_only_the_azimuth_mismatch_remains(self, table):
        # Measured at 250 m: 0.4956 (planar beam + azimuth limit) vs 0.5000 (azimuth limit only).
        last = table.iloc[-1]
        assert last["r0_m"] > last["r0_rd_m"]
        assert abs(last["gain_both_far_exact"] - last["gain_angle_exact"]) < 0.01
        past = table[table["r_m"] >= float(nfsim.focus_limit_range(dphi.default_dma(), 0.5))]
        assert np.all(np.diff(past["gain_both_far_exact"]) > 0)

    def test_run_writes_csv_and_png(self, tmp_path):
        df, csv, png = dphi.run(tmp_path, r0=[3.0, 30.0, 250.0])
        _check_written(df, csv, png)
