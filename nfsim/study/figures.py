"""Figures of a finished study, drawn from its aggregate.csv (chapter Figs. 7-8 and the overhead study)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .storage import StudyError

__all__ = ["draw_figures"]

_CYCLE = ("tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:red")


def _style(scheme: str) -> tuple[str, str]:
    """(colour, line style) of a scheme: its registered style, else one from a cycle (a scheme unknown here too)."""
    from ..algorithms.tracking import scheme_names, schemes

    styles = {spec.name: spec.style for spec in schemes() if spec.style}
    if scheme in styles:
        return styles[scheme]
    names = list(scheme_names())
    j = names.index(scheme) if scheme in names else sum(map(ord, scheme))
    return _CYCLE[j % len(_CYCLE)], "-"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_MANIFEST = {"name": str, "figure": str, "schemes": list, "swept": list}  # what the figures read of study.json
_COLUMNS = ("scheme", "n_trajectories", "mean_gain", "gain_p05", "gain_p50", "frac_below_kappa")  # every aggregate's


def _load(folder: Path):
    try:
        manifest = json.loads((folder / "study.json").read_text(encoding="utf-8"))
        agg = pd.read_csv(folder / "aggregate.csv")
    except FileNotFoundError as exc:
        raise StudyError(f"{folder} holds no finished study ({Path(exc.filename).name} is missing): run `nfsim run` first") from None
    except UnicodeDecodeError:
        raise StudyError(f"{folder}/study.json is not an nfsim study manifest (not UTF-8 text): give the --out folder "
                         "of `nfsim run`") from None
    except pd.errors.EmptyDataError:
        raise StudyError(f"{folder}/aggregate.csv is empty: re-run `nfsim run` on this folder to rewrite it") from None
    except (OSError, ValueError) as exc:
        raise StudyError(f"cannot read the study in {folder}: {str(exc).splitlines()[0] if str(exc) else exc!r}") from None
    bad = [k for k, kind in _MANIFEST.items() if not isinstance(manifest, dict) or not isinstance(manifest.get(k), kind)]
    if bad:
        raise StudyError(f"{folder}/study.json is not an nfsim study manifest (no {bad[0]!r} of type "
                         f"{_MANIFEST[bad[0]].__name__}): give the --out folder of `nfsim run`")
    missing = [c for c in (*_COLUMNS, *manifest["swept"]) if c not in agg.columns]
    if missing:
        raise StudyError(f"{folder}/aggregate.csv is not this study's aggregate (no {missing[0]!r} column): re-run "
                         "`nfsim run` on this folder to rewrite it")
    return manifest, agg


def _gain_vs(ax, agg, x, band, schemes):
    lo, hi = band
    for scheme in schemes:
        sub = agg[agg.scheme == scheme].sort_values(x)
        if sub.empty:
            continue
        color, ls = _style(scheme)
        ax.plot(sub[x], sub.mean_gain, color=color, ls=ls, marker="o", ms=4, label=f"{scheme}: mean gain")
        ax.fill_between(sub[x], sub[lo], sub[hi], color=color, alpha=0.15, lw=0)
    ax.set_ylabel("relative gain G / G_opt")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)


def _kappa(agg, manifest, plt):
    fig, ax = plt.subplots(figsize=(7, 4.2))
    schemes = [s for s in manifest["schemes"] if s in set(agg.scheme)]
    _gain_vs(ax, agg, "kappa", ("gain_p025", "gain_p975"), schemes)
    ax.plot(agg.kappa, agg.kappa, color="0.5", lw=0.8, ls=":", label="kappa")
    ax.set_xlabel("kappa (QoS gain fraction)")
    ax2 = ax.twinx()
    for scheme in schemes:
        sub = agg[agg.scheme == scheme].sort_values("kappa")
        if sub.mean_t_c_s.notna().any():
            ax2.plot(sub.kappa, 1e3 * sub.mean_t_c_s, color="tab:red", ls=_style(scheme)[1], marker="s", ms=4,
                     label=f"{scheme}: mean T_c")
    ax2.set_ylabel("mean T_c over estimation slots [ms]", color="tab:red")
    ax.set_title(f"{manifest['name']}: mean gain with its 95 % band, and mean T_c")
    _legend(ax, ax2)
    return {"gain_vs_kappa.png": fig}


def _r0(agg, manifest, plt):
    fig, ax = plt.subplots(figsize=(7, 4.2))
    schemes = [s for s in manifest["schemes"] if s in set(agg.scheme)]
    _gain_vs(ax, agg, "r0", ("gain_p05", "gain_p95"), schemes)
    ax.set_xlabel("r0, distance from the array centre [m]")
    ax2 = ax.twinx()
    for scheme in schemes:
        sub = agg[agg.scheme == scheme].sort_values("r0")
        ax2.plot(sub.r0, 1e3 * sub.mean_interval_s, color="tab:red", ls=_style(scheme)[1], marker="^",
                 ms=4, label=f"{scheme}: mean interval")
    ax2.set_ylabel("mean estimation interval [ms]", color="tab:red")
    ax2.set_yscale("log")
    ax.set_title(f"{manifest['name']}: mean gain with its 90 % band, and estimation intervals")
    _legend(ax, ax2)
    return {"gain_vs_r0.png": fig}


def _overhead(agg, manifest, plt):
    swept = [k for k in manifest["swept"] if k in agg.columns]
    x = "r0" if "r0" in swept else swept[0]
    others = [k for k in swept if k != x]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    groups = agg.groupby(others) if others else [((), agg)]
    labelled = set()
    for key, grp in groups:
        for scheme in manifest["schemes"]:
            sub = grp[grp.scheme == scheme].sort_values(x)
            if sub.empty:
                continue
            color, ls = _style(scheme)
            label = None if scheme in labelled else scheme  # one legend entry per scheme
            labelled.add(scheme)
            axes[0].plot(sub[x], 100 * sub.mean_pilot_overhead, color=color, ls=ls, marker="o", ms=3, label=label)
            axes[1].plot(sub[x], sub.spectral_efficiency if "spectral_efficiency" in sub else sub.mean_spectral_efficiency,
                         color=color, ls=ls, marker="o", ms=3, label=label)
            axes[2].scatter(100 * sub.mean_pilot_overhead, sub.gain_p05, color=color, s=14, label=label)
    axes[0].set_ylabel("pilot overhead [% of air time]")
    axes[0].set_yscale("symlog", linthresh=0.1)
    axes[1].set_ylabel("spectral efficiency after overhead [bit/s/Hz]")
    axes[2].set_xlabel("pilot overhead [%]")
    axes[2].set_xscale("symlog", linthresh=0.1)
    axes[2].set_ylabel("5th percentile of the per-TTI gain")
    for ax in axes[:2]:
        ax.set_xlabel(x)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=len(labelled), fontsize=9)
    lines = f"one line / point per ({', '.join(others)})" if others else ""
    fig.suptitle(f"{manifest['name']}: protocol overhead trade-off  {lines}")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return {"overhead_tradeoff.png": fig}


def _on_base(agg, manifest, keep: str):
    """Rows at the base value of every swept key but ``keep`` (a study's main grid; all rows if unknown)."""
    base = manifest.get("base", {})
    mask = pd.Series(True, index=agg.index)
    for key in manifest["swept"]:
        if key != keep and key in agg.columns and key in base:
            mask &= agg[key] == base[key]
    return agg[mask]


_MARKERS = ("o", "s", "^", "D", "v", "P")


def _tracking(agg, manifest, plt):
    """Trajectory-aware tracking: per scheme versus r0, the 5th and 50th percentiles of the per-TTI
    gain, estimations per second and the share of tracks more than 5 % of the time below kappa; and, if another
    key (e.g. the speed) is swept at some r0, the same versus that key."""
    swept = [k for k in manifest["swept"] if k in agg.columns]
    schemes = [s for s in manifest["schemes"] if s in set(agg.scheme)]
    others = [k for k in swept if k != "r0" and agg[k].nunique() > 1]
    rows = 2 if others else 1
    fig, axes = plt.subplots(rows, 3, figsize=(15, 4.2 * rows), squeeze=False)
    base = manifest.get("base", {})

    def panel(row, data, x, group=None):
        ax_g, ax_e, ax_b = axes[row]
        groups = [((), data)] if group is None else list(data.groupby(group))
        for gi, (gkey, grp) in enumerate(groups):
            marker = _MARKERS[gi % len(_MARKERS)]
            tag = "" if group is None else f" ({group} = {gkey[0] if isinstance(gkey, tuple) else gkey:g})"
            for scheme in schemes:
                sub = grp[grp.scheme == scheme].sort_values(x)
                if sub.empty:
                    continue
                color, ls = _style(scheme)
                ax_g.plot(sub[x], sub.gain_p05, color=color, ls=ls, marker=marker, ms=4, label=f"{scheme}{tag}")
                ax_g.plot(sub[x], sub.gain_p50, color=color, ls=":", marker=marker, ms=3, alpha=0.6)
                ax_e.plot(sub[x], sub.estimations_per_s, color=color, ls=ls, marker=marker, ms=4)
                if "share_tracks_below_kappa_5pct" in sub:
                    ax_b.plot(sub[x], 100 * sub.share_tracks_below_kappa_5pct, color=color, ls=ls, marker=marker, ms=4)
        ax_g.axhline(0.9, color="0.4", lw=0.8, ls="--")
        ax_g.set_ylabel("per-TTI gain: 5th (solid) and 50th (dotted) pct")
        ax_g.set_ylim(0, 1.02)
        ax_e.set_ylabel("estimations per simulated second")
        ax_e.set_yscale("log")
        ax_b.axhline(1.0, color="0.4", lw=0.8, ls="--")
        ax_b.set_ylabel("tracks > 5 % of TTIs below kappa [%]")
        ax_b.set_yscale("symlog", linthresh=1.0)
        ax_b.set_ylim(bottom=0.0)  # a share: the symlog axis would otherwise reach below 0
        for ax in axes[row]:
            ax.set_xlabel(x if x != "r0" else "r0, distance from the array centre [m]")
            ax.grid(alpha=0.3)
        ax_g.legend(fontsize=7, loc="lower left")

    panel(0, _on_base(agg, manifest, "r0"), "r0")
    if others:
        key = others[0]
        at = agg[agg["r0"].isin(agg[agg[key] != base.get(key, agg[key].iloc[0])]["r0"].unique())] if "r0" in agg else agg
        panel(1, at, key, group="r0" if "r0" in agg else None)
    at_base = ", ".join(f"{k} = {base[k]:g}" for k in others if isinstance(base.get(k), (int, float)))
    fig.suptitle(f"{manifest['name']}: gain percentiles, estimations per second and robustness per scheme"
                 + (f"  (top: {at_base})" if at_base else ""))
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return {"tracking_vs_r0.png": fig}


_SCHEDULER_LS = {"fifo": "-", "round_robin": "--", "edf": ":"}


def _multi_user(agg, manifest, plt):
    """Many users on one DMA: versus K, the share of UEs keeping >= 95 % of their TTIs above kappa,
    the cell's pilot overhead and its sum spectral efficiency; one line per scheme (colour), scheduler (line
    style) and every other swept key, e.g. r0 (marker)."""
    if "n_users" not in agg.columns:
        raise StudyError("figure 'multi_user' needs a many-user study (a [cell] table or a swept 'cell.users')")
    group_keys = [k for k in manifest["swept"] if k in agg.columns and k not in ("cell.users", "cell.scheduler")]
    fig, (ax_s, ax_o, ax_e) = plt.subplots(1, 3, figsize=(16, 4.8))
    keys = ["scheme"] + (["cell.scheduler"] if "cell.scheduler" in agg.columns else []) + group_keys
    for gi, (values, grp) in enumerate(agg.groupby(keys, sort=False)):
        values = values if isinstance(values, tuple) else (values,)
        label = dict(zip(keys, values))
        scheme = label["scheme"]
        color, _ = _style(scheme)
        ls = _SCHEDULER_LS.get(label.get("cell.scheduler"), "-")
        others = [label[k] for k in group_keys]
        marker = _MARKERS[hash(tuple(others)) % len(_MARKERS)] if others else "o"
        if group_keys:
            marker = _MARKERS[sorted(agg[group_keys[0]].unique()).index(others[0]) % len(_MARKERS)]
        text = ", ".join(str(v) if not isinstance(v, float) else f"{v:g}" for v in values)
        grp = grp.sort_values("n_users")
        ax_s.plot(grp.n_users, 100 * grp.share_users_ok, color=color, ls=ls, marker=marker, ms=4, label=text)
        ax_o.plot(grp.n_users, 100 * grp.mean_pilot_overhead, color=color, ls=ls, marker=marker, ms=4)
        ax_e.plot(grp.n_users, grp.mean_sum_spectral_efficiency, color=color, ls=ls, marker=marker, ms=4)
    ax_s.axhline(95, color="0.4", lw=0.8, ls="--")
    ax_s.set_ylabel("UEs with >= 95 % of TTIs above kappa [%]")
    ax_o.set_ylabel("cell pilot overhead [% of air time]")
    ax_e.set_ylabel("cell sum spectral efficiency [bit/s/Hz]")
    for ax in (ax_s, ax_o, ax_e):
        ax.set_xscale("log", base=2)
        ax.set_xlabel("K, users on one DMA base station")
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=7, loc="lower left", title=" / ".join(keys), title_fontsize=7)
    fig.suptitle(f"{manifest['name']}: users that keep kappa, pilot overhead and sum spectral efficiency vs K "
                 "(line style: scheduler fifo -, round_robin --, edf :)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return {"multi_user_vs_k.png": fig}


def _nr(agg, manifest, plt):
    """5G NR against the near-field trackers: versus r0 (log), the mean (solid) and 5th-percentile
    (dashed) per-TTI gain, the overhead and the spectral efficiency per scheme, one column per speed (or one
    column if the speed is not swept). Dotted verticals: the default DMA's Fresnel distance r_FD, its
    Fresnel-approximation distance r_0,appr and its Rayleigh distance r_RD."""
    from ..physics import DMA

    schemes = [s for s in manifest["schemes"] if s in set(agg.scheme)]
    speeds = sorted(agg.speed.unique()) if "speed" in agg.columns else [None]
    fig, axes = plt.subplots(3, len(speeds), figsize=(5.2 * len(speeds), 10.5), squeeze=False, sharex=True)
    dma = DMA()
    marks = (("r_FD", dma.fresnel_distance), ("r_0,appr", dma.approx_distance), ("r_RD", dma.rayleigh_distance))
    for col, speed in enumerate(speeds):
        data = agg if speed is None else agg[agg.speed == speed]
        ax_g, ax_o, ax_e = axes[:, col]
        for scheme in schemes:
            sub = data[data.scheme == scheme].sort_values("r0")
            if sub.empty:
                continue
            color, _ = _style(scheme)
            ax_g.plot(sub.r0, sub.mean_gain, color=color, ls="-", marker="o", ms=3, label=scheme)
            ax_g.plot(sub.r0, sub.gain_p05, color=color, ls="--", marker=".", ms=3)
            ax_o.plot(sub.r0, 100 * sub.mean_pilot_overhead, color=color, marker="o", ms=3)
            ax_e.plot(sub.r0, sub.mean_spectral_efficiency, color=color, marker="o", ms=3)
        ax_g.set_title("all tracks" if speed is None else f"speed {speed:g} m/s")
        ax_g.set_ylim(0, 1.02)
        ax_g.set_ylabel("gain G / G_opt: mean (-), 5th pct (--)")
        ax_o.set_ylabel("overhead [% of air time]")
        ax_o.set_yscale("symlog", linthresh=0.1)
        ax_o.set_ylim(bottom=0.0)
        ax_e.set_ylabel("spectral efficiency [bit/s/Hz]")
        ax_e.set_xlabel("r0, distance from the array centre [m]")
        for ax in (ax_g, ax_o, ax_e):
            ax.set_xscale("log")
            ax.grid(alpha=0.3)
            for name, value in marks:
                ax.axvline(value, color="0.5", lw=0.8, ls=":")
        for name, value in marks:
            ax_g.text(value, 0.02, f" {name}", rotation=90, fontsize=7, color="0.4", va="bottom")
    axes[0, 0].legend(fontsize=8, loc="center right")
    fig.suptitle(f"{manifest['name']}: gain, overhead and spectral efficiency versus r0")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return {"nr_vs_r0.png": fig}


_POLICY_COLORS = {"genie": "0.35", "a3": "tab:orange", "sensing": "tab:green"}
_SCHEME_LS = {"adaptive": "-", "predictive": "--", "nr": ":", "nr_near": "-."}


def _multi_bs(agg, manifest, plt):
    """Several BSs with handover: versus the UE's speed, the spectral efficiency (interruptions counted),
    the share of time without a link, handovers per second and radio link failures per second; colour:
    the handover policy, line style: the tracking scheme, marker: the site spacing."""
    if "handovers_per_s" not in agg.columns:
        raise StudyError("figure 'multi_bs' needs a several-BS study (a [multi_bs] table or a swept 'multi_bs.' key)")
    x = "speed" if "speed" in agg.columns else None
    spacing = "multi_bs.spacing" if "multi_bs.spacing" in agg.columns else None
    policy = "multi_bs.policy" if "multi_bs.policy" in agg.columns else None
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.8))
    keys = ["scheme"] + [k for k in (policy, spacing) if k]
    spacings = sorted(agg[spacing].unique()) if spacing else [None]
    panels = (("mean_spectral_efficiency", 1.0, "spectral efficiency [bit/s/Hz]"),
              ("interruption_share", 100.0, "time without a link [%]"),
              ("handovers_per_s", 1.0, "handovers per second"),
              ("rlf_per_s", 1.0, "radio link failures per second"))
    for values, grp in agg.groupby(keys, sort=False):
        values = values if isinstance(values, tuple) else (values,)
        label = dict(zip(keys, values))
        color = _POLICY_COLORS.get(label.get(policy), _style(label["scheme"])[0])
        ls = _SCHEME_LS.get(label["scheme"], "-")
        marker = _MARKERS[spacings.index(label[spacing]) % len(_MARKERS)] if spacing else "o"
        grp = grp.sort_values(x) if x else grp
        xs = grp[x] if x else np.zeros(len(grp))
        for ax, (col, scale, _) in zip(axes, panels):
            ax.plot(xs, scale * grp[col], color=color, ls=ls, marker=marker, ms=4)
    for ax, (_, _, ylabel) in zip(axes, panels):
        ax.set_ylabel(ylabel)
        ax.set_xlabel("UE speed [m/s]" if x else "")
        if x:
            ax.set_xscale("log")
            speeds = sorted(agg[x].unique())
            ax.set_xticks(speeds, [f"{v:g}" for v in speeds])
            ax.minorticks_off()
        ax.grid(alpha=0.3)
    # one legend per encoding, below the panels: colour the policy, line the scheme, marker the spacing
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=_POLICY_COLORS.get(p, "k"), lw=2, label=p)
               for p in (agg[policy].unique() if policy else [])]
    handles += [Line2D([], [], color="k", ls=_SCHEME_LS.get(sc, "-"), label=sc) for sc in agg["scheme"].unique()]
    handles += [Line2D([], [], color="k", ls="none", marker=_MARKERS[i % len(_MARKERS)], label=f"{v:g} m apart")
                for i, v in enumerate(spacings) if v is not None]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(f"{manifest['name']}: spectral efficiency (interruptions counted), time without a link, handovers "
                 "and radio link failures vs the UE's speed")
    fig.tight_layout(rect=(0, 0.07, 1, 0.94))
    return {"multi_bs_vs_speed.png": fig}


def _legend(ax, ax2):
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower right")
    ax.figure.tight_layout()


def draw_figures(folder) -> list[Path]:
    """Draw the figure(s) the study's scenario names into ``folder``; returns the PNG paths."""
    folder = Path(folder)
    manifest, agg = _load(folder)
    kind = manifest.get("figure", "none")
    plt = _plt()
    makers = {"kappa": _kappa, "r0": _r0, "overhead": _overhead, "tracking": _tracking, "multi_user": _multi_user,
              "nr": _nr, "multi_bs": _multi_bs}
    if kind not in makers:
        raise StudyError(f"the study in {folder} names no figure (study.figure = {kind!r})")
    need = {"kappa": "kappa", "r0": "r0", "tracking": "r0", "nr": "r0"}.get(kind)
    if need and need not in agg.columns:
        raise StudyError(f"figure {kind!r} needs '{need}' in the study's sweep (swept: {manifest['swept']})")
    try:
        figures = makers[kind](agg, manifest, plt)
    except KeyError as exc:  # a column the study's aggregate always has
        raise StudyError(f"{folder}/aggregate.csv lacks the column {exc.args[0]!r} figure {kind!r} draws: re-run "
                         "`nfsim run` on this folder to rewrite it") from None
    paths = []
    for name, fig in figures.items():
        path = folder / name
        tmp = path.with_name(f".tmp-{name}")
        try:
            fig.savefig(tmp, dpi=110, format="png")
            tmp.replace(path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise StudyError(f"cannot write {path}: {exc.strerror or exc}") from None
        finally:
            plt.close(fig)
        paths.append(path)
    return paths
