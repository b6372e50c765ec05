"""The learning results (README "Results", docs/learning/), regenerated from finished
``training.train`` runs: the analytic front (every applicable law over k × position gain), the
tuned expert (tuned on training seeds, validated on validation seeds), baselines and learned
rows on the same test seeds (mean ± std over training seeds), the 20 % target test, the front
figure and the learning curves.

``python -m training.report --config training/configs/default.yaml --group wide-sigma
runs/fixed-wide-s0 runs/fixed-wide-s1 --episodes 50 --out docs/results/fixed-wide-sigma``

Policies in ``--baselines`` take the spec of ``baselines.evaluate`` (``expert``,
``expert:law=control2,k=2,position_gain=4``, ``zero``, ``random``, a model folder).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate import (
    COLUMNS,
    GAIN_GRID,
    K_GRID,
    analytic_front,
    beats_front,
    make_core,
    make_policy,
    pareto,
    run_episodes,
    run_many,
    split_seeds,
    tune_expert,
)
from setagg_env.formatting import fmt, json_clean
from setagg_env.options import merge_env, parse_options
from training.config import code_commit

from .config import DEFAULT, cli_env, validation_env

METRICS = [k for k, _ in COLUMNS] + ["clipped_frac"]


def _read_curve(run: Path) -> dict[str, np.ndarray]:
    with open(run / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def _run_config(run: Path) -> dict[str, Any]:
    """A run's config: ``config.yaml`` (written when the run ends), else ``config.json`` (written
    when it starts: a run stopped early has only that)."""
    from setagg_env.options import load_yaml_file

    p = run / "config.yaml"
    if p.is_file():
        return load_yaml_file(p)
    p = run / "config.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def run_model(run: Path, which: str = "best") -> Path:
    """The model folder of a run: ``run/best`` (selected on validation), or ``run`` itself when it
    is a model folder (``docs/results/models/NAME``)."""
    p = run / which if which else run
    if (
        not (p / "model.zip").is_file()
        and (run / "model.zip").is_file()
        and not (run / "eval.csv").is_file()
    ):
        p = run
    if not (p / "model.zip").is_file():
        raise ValueError(f"{str(p)!r} holds no model.zip (a training.train run folder?)")
    return p


def _save_figure(
    fig: Any, path: Path, rect: tuple[float, float, float, float] | None = None, tight: bool = True
) -> None:
    """Lay out (inside ``rect`` of the figure, if given; not with ``tight=False``, for a figure
    laid out by hand), write ``path`` (120 dpi), close ``fig``."""
    import matplotlib.pyplot as plt

    if tight:
        fig.tight_layout(rect=rect)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def learning_curves(
    groups: dict[str, list[Path]], expert: dict[str, float], title: str, path: Path
) -> None:
    """Validation success and time to ε (deterministic: solid; stochastic: dashed) against
    agent-steps, mean ± std over seeds, with the paper's expert."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    keys = ("success_rate", "time_to_eps_mean", "energy_mean")
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.3))

    # groups that differ only in checkpoint selection train identically (same seeds, same
    # config): identical validation curves are drawn once, labelled with every group's name
    def drawn(runs: list[Path]) -> list[np.ndarray]:
        cs = [_read_curve(Path(r)) for r in runs]
        return [np.asarray(c.get(p + k, []), dtype=np.float64) for c in cs
                for k in keys for p in ("", "stoch_")]  # fmt: skip

    def same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
        return len(a) == len(b) and all(
            x.shape == y.shape and np.allclose(x, y, rtol=1e-9, equal_nan=True)
            for x, y in zip(a, b)
        )

    merged: list[tuple[list[str], list[np.ndarray]]] = []
    for name, runs in groups.items():
        d = drawn(runs)
        for names, d0 in merged:
            if same(d, d0):
                names.append(name)
                break
        else:
            merged.append(([name], d))
    groups = {" = ".join(names): groups[names[0]] for names, _ in merged}
    drawn_vals: dict[str, list[float]] = {k: [float(expert[k])] for k in keys}
    for gi, (name, runs) in enumerate(groups.items()):
        curves = [_read_curve(r) for r in runs]
        L = min(len(c["timesteps"]) for c in curves)
        x = curves[0]["timesteps"][:L] / 1e6
        for ax, key in zip(axes, keys):
            for pre, ls, lab in (("", "o-", "deterministic"), ("stoch_", "--", "stochastic")):
                if pre + key not in curves[0]:
                    continue
                ys = np.array([c[pre + key][:L] for c in curves])
                with np.errstate(all="ignore"):
                    mu, sd = np.nanmean(ys, 0), np.nanstd(ys, 0)
                nseed = f"{len(runs)} seed{'s' * (len(runs) > 1)}"
                ax.plot(x, mu, ls, ms=3, color=f"C{gi}", label=f"{name}, {lab} ({nseed})", zorder=3)
                drawn_vals[key].extend(mu[np.isfinite(mu)].tolist())
                if ls == "o-":  # a rate's band stays inside [0, 1]
                    lo, hi = mu - sd, mu + sd
                    if key == "success_rate":
                        lo, hi = np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)
                    ax.fill_between(x, lo, hi, color=f"C{gi}", alpha=0.2)
    labels = ("success rate", "time to ε [s]", "energy Σ‖τ‖²dt [N²·m²·s]")
    for ax, key, lab in zip(axes, keys, labels):
        ax.axhline(expert[key], color="k", ls=":", lw=1.2, label="paper's expert", zorder=2)
        ax.set_xlabel("agent-steps [millions]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    for ax, key in zip(axes[1:], keys[1:]):  # a far expert line would flatten the curves
        v = np.asarray(drawn_vals[key])
        v = v[np.isfinite(v) & (v > 0)]
        if v.size and v.max() > 4 * v.min():
            ax.set_yscale("log")
            dense = v.max() < 10 * v.min()  # under a decade: label 1.5, 3 and 7 too
            subs = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0) if dense else (1.0, 2.0, 5.0)
            ax.yaxis.set_major_locator(LogLocator(subs=subs))
            ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))
            ax.yaxis.set_minor_formatter(NullFormatter())
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].set_title("validation success")
    axes[1].set_title("validation time to ε (successful episodes)")
    axes[2].set_title("validation energy of the applied torque")
    # the legend below the panels: with many groups it would hide the curves
    handles, labels = axes[1].get_legend_handles_labels()
    ncol = 3
    rows = -(-len(labels) // ncol)
    extra = 0.22 * rows + 0.2  # inches for the legend
    fig.set_figheight(fig.get_figheight() + extra)
    frac = extra / fig.get_figheight()
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle("\n".join(textwrap.wrap(title, 150)))  # a long title stays inside the figure
    _save_figure(fig, path, rect=(0, frac, 1, 1))


def _law_param_names(rows: list[dict[str, Any]]) -> list[str]:
    """The law-grid parameters (``--law-grid``) the rows run over, sorted."""
    return sorted({key for r in rows for key in r.get("law_params", {})})


def front_staircase(grid: list[dict[str, Any]], min_success: float) -> list[dict[str, Any]]:
    """The front's rows (success ≥ ``min_success``) by energy whose time falls: the staircase a
    front figure draws."""
    front, best = [], np.inf
    for r in pareto(grid, min_success=min_success):  # sorted by energy
        if r["time_to_eps_mean"] < best:
            front.append(r)
            best = r["time_to_eps_mean"]
    return front


def _draw_grid(ax: Any, grid: list[dict[str, Any]], min_success: float) -> Any:
    """Every grid point that reached ε (marker by law, colour by success) and the time-energy
    front of the points with success ≥ ``min_success`` (a staircase: time falls as energy
    rises); returns the last scatter (for the colour bar)."""
    markers = {"control1": "o", "control2": "s", "control3": "^"}
    ok = [r for r in grid if np.isfinite(r["time_to_eps_mean"])]
    sc = None
    # a second front (report's front_options): the same markers, smaller, with a red edge
    tag = {id(r): opt_str(r.get("front_options") or {}) for r in ok}
    fronts = sorted(set(tag.values()))
    for law in sorted({r["law"] for r in ok}):
        for fo in fronts:
            rs = [r for r in ok if r["law"] == law and tag[id(r)] == fo]
            if not rs:
                continue
            dims = " × ".join(["k", "position gain", *_law_param_names(rs)])
            sc = ax.scatter(
                [r["energy_mean"] for r in rs],
                [r["time_to_eps_mean"] for r in rs],
                c=[r["success_rate"] for r in rs],
                cmap="viridis",
                vmin=0,
                vmax=1,
                marker=markers.get(law, "o"),
                s=24 if fo else 36,
                edgecolors="tab:red" if fo else "k",
                linewidths=1.0 if fo else 0.4,
                label=f"{law} grid ({dims})" + (f" under {fo}" if fo else ""),
                zorder=2,
            )
    # the time-energy staircase of the points with success ≥ min_success: a point that stays
    # on the three-way front (success, time, energy) by its higher success alone would make
    # the line climb in time, so it is left to its marker
    front = front_staircase(grid, min_success)
    if front:
        ax.step(
            [r["energy_mean"] for r in front],
            [r["time_to_eps_mean"] for r in front],
            where="post",
            color="0.3",
            lw=1.2,
            zorder=1,
            label=f"front (success ≥ {min_success:.2f})"
            + (" of both grids" if len(fronts) > 1 else ""),
        )
    return sc


def _draw_experts(ax: Any, expert: dict[str, float], tuned: dict[str, Any]) -> None:
    """The paper's expert (star) and the tuned expert (plus)."""
    ax.plot(
        expert["energy_mean"],
        expert["time_to_eps_mean"],
        "*",
        ms=16,
        color="tab:red",
        mec="k",
        zorder=4,
        label="paper's expert",
    )
    ax.plot(
        tuned["test"]["energy_mean"],
        tuned["test"]["time_to_eps_mean"],
        "P",
        ms=12,
        color="tab:orange",
        mec="k",
        zorder=4,
        label=f"tuned expert ({tuned['law']}, k={tuned['k']:g}, gain {tuned['position_gain']:g}"
        + "".join(f", {p} {v:g}" for p, v in tuned.get("law_params", {}).items())
        + ")",
    )


#: one (colour, marker) per learned group: none is the expert's red, the tuned expert's orange
#: or a grid marker (circle, square, triangle up), and no two groups share either
LEARNED_STYLES = [
    ("tab:blue", "D"),
    ("tab:cyan", "v"),
    ("tab:brown", "h"),
    ("tab:pink", "p"),
    ("tab:purple", "<"),
    ("tab:gray", ">"),
]


def _draw_learned(ax: Any, learned: dict[str, list[dict[str, float]]]) -> None:
    """Each learned group: every seed that reached ε, and their mean ± std (a one-run group:
    its point alone). The mean's marker is hollow and under the seeds', so no seed hides
    behind it."""
    for gi, (name, rows) in enumerate(learned.items()):
        e = np.array([r["energy_mean"] for r in rows])
        t = np.array([r["time_to_eps_mean"] for r in rows])
        good = np.isfinite(t)
        ng = int(good.sum())
        if not good.any():
            continue
        col, mk = LEARNED_STYLES[gi % len(LEARNED_STYLES)]  # distinct colour and marker
        if ng == 1:  # one run: its point, once
            ax.plot(e[good], t[good], mk, ms=11, color=col, mec="k", zorder=5,
                    label=f"learned: {name} (1 seed)")  # fmt: skip
            continue
        ax.plot(e[good], t[good], mk, ms=5, color=col, mec="k", mew=0.5, zorder=6, alpha=0.9,
                label=f"learned: {name}, each seed")  # fmt: skip
        ax.errorbar(
            e[good].mean(),
            t[good].mean(),
            xerr=e[good].std(),
            yerr=t[good].std(),
            fmt=mk,
            ms=11,
            mfc="none",
            mew=1.8,
            color=col,
            capsize=4,
            zorder=5,
            label=f"learned: {name} (mean ± std, {ng} seeds)",
        )


def zoom_window(
    learned: dict[str, list[dict[str, float]]],
    xlim: tuple[float, float],
    ylim: tuple[float, float],
    pad: float = 0.35,
    min_decades: float = 0.3,
    max_share: float = 0.35,
    min_spread: float = 0.05,
) -> tuple[float, float, float, float] | None:
    """The log-axes window ``(x0, x1, y0, y1)`` around the learned seeds' points (padded by
    ``pad`` of their span, at least ``min_decades`` wide and high, cut to the axes) for a zoom
    panel, or ``None`` where it would not show more: fewer than two points, points within
    ``min_spread`` decades of each other in both energy and time (one blob at any zoom), or a
    window taking more than ``max_share`` of the axes' width or height."""
    pts = [
        (r["energy_mean"], r["time_to_eps_mean"])
        for rows in learned.values()
        for r in rows
        if np.isfinite(r["time_to_eps_mean"]) and r["energy_mean"] > 0
    ]
    if len(pts) < 2:
        return None
    lx, ly = np.log10(np.array(pts)).T
    if max(np.ptp(lx), np.ptp(ly)) < min_spread:
        return None
    win = []
    for lo, hi in ((lx.min(), lx.max()), (ly.min(), ly.max())):
        half = max((hi - lo) * (0.5 + pad), min_decades / 2)
        mid = (lo + hi) / 2
        win += [mid - half, mid + half]
    full = np.log10(np.array([*xlim, *ylim]))
    share = ((win[1] - win[0]) / (full[1] - full[0]), (win[3] - win[2]) / (full[3] - full[2]))
    if max(share) > max_share:
        return None
    win = [max(win[0], full[0]), min(win[1], full[1]), max(win[2], full[2]), min(win[3], full[3])]
    return tuple(float(v) for v in 10.0 ** np.array(win))  # type: ignore[return-value]


def _log_ticks(ax: Any, plt: Any) -> None:
    """Plain-number labels on log axes: majors on both, minors (2, 3, 5, 7) on time, and on
    energy too where no power of ten lies inside the axis."""
    from matplotlib.ticker import FuncFormatter, LogLocator, ScalarFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(ScalarFormatter() if axis is ax.yaxis else plt.NullFormatter())
    ax.yaxis.set_minor_locator(LogLocator(subs=(2, 3, 5, 7)))
    lo, hi = ax.get_xlim()
    if np.floor(np.log10(lo)) == np.floor(np.log10(hi)):  # no power of ten inside: label 2, 3, 5
        ax.xaxis.set_minor_locator(LogLocator(subs=(1.5, 2, 3, 5, 7)))
        ax.xaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:.2g}".replace("e+0", "e")))


def front_figure(
    grid: list[dict[str, Any]],
    expert: dict[str, float],
    tuned: dict[str, Any],
    learned: dict[str, list[dict[str, float]]],
    title: str,
    path: Path,
    analytic: dict[str, dict[str, float]] | None = None,
) -> None:
    """Time to ε against energy: every grid point (marker by law, colour by success), the
    front of the points with success ≥ the paper's expert's, the paper's and the tuned expert,
    each learned group (mean ± std over seeds) and the ``analytic`` baselines given by spec
    (e.g. a gain schedule; black crosses). Where the learned seeds sit in a small part of the
    axes (:func:`zoom_window`), a second panel shows that window, boxed on the first."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    analytic = analytic or {}

    def draw(ax: Any) -> Any:
        sc = _draw_grid(ax, grid, expert["success_rate"])
        _draw_experts(ax, expert, tuned)
        _draw_learned(ax, learned)
        for i, (name, r) in enumerate(analytic.items()):
            # above the learned markers and smaller than a one-seed point's (ms 11): a learned
            # policy sitting on its base law shows both
            ax.plot(r["energy_mean"], r["time_to_eps_mean"], "X", ms=7, color="k", mec="w",
                    mew=0.8, zorder=7, alpha=1.0 - 0.25 * (i % 3), label=f"analytic: {name}")  # fmt: skip
        return sc

    times = [r["time_to_eps_mean"] for r in grid] + [expert["time_to_eps_mean"]]
    times += [r["time_to_eps_mean"] for r in analytic.values()]
    times += [s["time_to_eps_mean"] for per in learned.values() for s in per]
    drawn = bool(np.isfinite(np.asarray(times, dtype=float)).any())
    win = None
    if drawn:  # the drawn points' extent, to see whether a zoom magnifies
        pts = [*grid, expert, tuned["test"], *analytic.values()]
        pts += [r for rows in learned.values() for r in rows]
        e = np.array([r["energy_mean"] for r in pts], dtype=float)
        t = np.array([r["time_to_eps_mean"] for r in pts], dtype=float)
        on = np.isfinite(t) & (e > 0)

        def lim(v: np.ndarray) -> tuple[float, float]:  # the extent with matplotlib's 5 % margin
            lo, hi = np.log10(v.min()), np.log10(v.max())
            return 10 ** (lo - 0.05 * (hi - lo)), 10 ** (hi + 0.05 * (hi - lo))

        win = zoom_window(learned, lim(e[on]), lim(t[on]))
    if win is None:
        fig, ax = plt.subplots(figsize=(8.5, 7))
        axes = [ax]
    else:
        fig, axes = plt.subplots(1, 2, figsize=(15, 7.2))
        ax = axes[0]
    for a in axes:
        sc = draw(a)
    n_fail = sum(1 for r in grid if not np.isfinite(r["time_to_eps_mean"]))
    for a in axes:
        if drawn:
            a.set_xscale("log")
            a.set_yscale("log")
        a.set_xlabel("control energy Σ‖τ‖² dt of the applied torque [N²·m²·s]")
        a.grid(alpha=0.3, which="both")
    if not drawn:  # nothing reached ε (e.g. episodes too short): nothing to place on log axes
        ax.text(0.5, 0.5, "no policy reached ε", ha="center", transform=ax.transAxes)
    ax.set_ylabel("time to ε [s] (successful episodes)")
    ttl = title.replace(", τ_max", "\nτ_max")
    if n_fail:
        ttl += f"; {n_fail} grid point{'s' * (n_fail > 1)} never reached ε (not drawn)"
    if win is not None:
        az = axes[1]
        az.set_xlim(win[:2])
        az.set_ylim(win[2:])
        az.set_title("zoom: the learned policies' region (the box on the left)", fontsize=10)
        ax.indicate_inset((win[0], win[2], win[1] - win[0], win[3] - win[2]), edgecolor="0.2")
        fig.suptitle(ttl, fontsize=11)
    else:
        ax.set_title(ttl, fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    if win is not None:  # fixed margins (tight_layout does not place a bar beside two panels)
        bottom = 0.1 + 0.032 * -(-len(labels) // 4)
        fig.subplots_adjust(left=0.05, right=0.9, top=0.88, bottom=bottom, wspace=0.15)
        if sc is not None:
            cax = fig.add_axes((0.915, bottom, 0.012, 0.88 - bottom))
            fig.colorbar(sc, cax=cax, label="success rate")
    elif sc is not None:
        fig.colorbar(sc, ax=ax, label="success rate")
    if win is None:
        ax.legend(handles, labels, fontsize=7.5, loc="upper center",
                  bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)  # fmt: skip
    else:
        fig.legend(handles, labels, fontsize=7.5, loc="lower center", ncol=4, frameon=False)
    if drawn:
        for a in axes:
            _log_ticks(a, plt)
    _save_figure(fig, path, tight=win is None)


def _row_md(name: str, vals: list[dict[str, float]]) -> str:
    cells = []
    for k in METRICS:
        xs = np.array([v[k] for v in vals], dtype=float)
        fin = xs[np.isfinite(xs)]
        if not fin.size:
            cells.append("-")
        elif len(vals) > 1:
            cells.append(f"{fmt(fin.mean())} ± {fmt(fin.std())}")
        else:
            cells.append(fmt(fin.mean()))
    return f"| {name} | " + " | ".join(cells) + " |"


def _tune_expert(
    env_opts: dict[str, Any],
    train_seeds: list[int],
    val: list[int],
    k_grid,
    gain_grid,
    t0: float,
    law_grid: dict[str, Any] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """:func:`baselines.evaluate.tune_expert` with progress: ``(grid_train, tuned)``, the
    analytic front on the training seeds and its best point (its validation summary, its
    training metrics); ``t0``: the report's start, for the elapsed time printed."""
    print(f"analytic front on {len(train_seeds)} training seeds (tuning) ...", flush=True)
    _, tuned = tune_expert(
        env_opts, train_seeds, val, k_grid=k_grid, gain_grid=gain_grid, law_grid=law_grid
    )
    grid_train = tuned.pop("grid")
    tuned["train"] = {k: tuned["train"][k] for k in METRICS}
    print(f"tuned expert: {tuned['spec']} ({time.time() - t0:.0f} s)", flush=True)
    return grid_train, tuned


def _baseline_rows(
    env_opts: dict[str, Any], test: list[int], baselines: list[str] | None, tuned: dict[str, Any]
) -> tuple[dict[str, list[dict[str, float]]], dict[str, float]]:
    """Table rows of the paper's expert, the tuned expert and the baselines on the test seeds;
    returns ``(rows, expert summary)``."""
    rows: dict[str, list[dict[str, float]]] = {}
    specs = list(baselines or ["expert", "zero", "random"])
    if "expert" not in specs:
        specs.append("expert")  # the paper's expert's row is always in the table
    pols = [make_policy(spec, env_opts) for spec in specs]
    for spec, pol, eb in zip(specs, pols, run_many(pols, test, env_opts), strict=True):
        # an expert with gains (or a schedule) is its own row, named by the spec that rebuilds it
        name = pol.label() if pol.name == "expert" and spec != "expert" else pol.name
        rows[name] = [eb.summary()]
    expert = rows["expert"][0]
    rows = {"expert": [expert], f"tuned expert ({tuned['spec']})": [tuned["test"]], **rows}
    return rows, expert


def _learned_groups(
    env_opts: dict[str, Any],
    groups: dict[str, list[Path]],
    test: list[int],
    grid: list[dict[str, Any]],
    which: str,
) -> dict[str, list[dict[str, Any]]]:
    """Each group's model of each run on the test seeds, with its margin against ``grid``
    (``summary["target"]``) and, for ``best/``, the agent-steps it was selected at
    (``summary["selected_steps"]``)."""
    learned: dict[str, list[dict[str, Any]]] = {}
    for name, runs in groups.items():
        per = []
        pols = [make_policy(str(run_model(r, which)), env_opts) for r in runs]
        ebs = run_many(pols, test, env_opts)  # a group's runs side by side
        for r, label, eb in zip(runs, run_names(runs), ebs, strict=True):
            s = eb.summary()
            s["target"] = beats_front(s, grid)
            if which == "best":
                s["selected_steps"] = selected_steps(Path(r))
            per.append(s)
            f = s["target"]
            w = f["worst"]
            print(
                f"{name} {label}: success {s['success_rate']:.2f}, time to eps "
                f"{fmt(s['time_to_eps_mean'])} s, energy {fmt(s['energy_mean'])}; margin against "
                f"the front {fmt(f['factor'])} (limited by {w['spec'] if w else '-'})",
                flush=True,
            )
        learned[name] = per
    return learned


def selected_steps(run: Path) -> int | None:
    """The agent-steps of the checkpoint ``run/best/`` is a copy of (``None``: no such folder);
    0 means validation never preferred a trained checkpoint to the run's start."""
    import filecmp

    from .train import checkpoint_folders

    best = Path(run) / "best" / "model.zip"
    if not best.is_file():
        return None
    for steps, f in checkpoint_folders(Path(run)):
        if filecmp.cmp(f / "model.zip", best, shallow=False):
            return steps
    return None


def checkpoint_margins(
    env_opts: dict[str, Any],
    groups: dict[str, list[Path]],
    test: list[int],
    grid: list[dict[str, Any]],
) -> list[dict[str, Any]]:
    """Every validated checkpoint (``run/checkpoints/model_<steps>_steps/``) of every run on the
    test seeds: its validation margin (``eval.csv``), its test margin against ``grid``, and
    whether it is the run's selected ``best/`` — how well validation picks on the test seeds."""
    from .train import checkpoint_folders

    out: list[dict[str, Any]] = []
    for name, runs in groups.items():
        for r, label in zip(runs, run_names(runs)):
            curve = _read_curve(Path(r))
            val = dict(zip(curve["timesteps"].astype(int), curve.get("margin", [])))
            chosen = selected_steps(Path(r))
            folders = checkpoint_folders(Path(r))
            ebs = run_many([make_policy(str(f), env_opts) for _, f in folders], test, env_opts)
            for (steps, _), eb in zip(folders, ebs, strict=True):
                s = eb.summary()
                row = {"group": name, "run": label, "steps": steps,
                       "validation_margin": float(val.get(steps, np.nan)),
                       "test_margin": beats_front(s, grid)["factor"],
                       "selected": steps == chosen,
                       **{k: s[k] for k in ("success_rate", "time_to_eps_mean", "energy_mean")}}  # fmt: skip
                out.append(row)
                print(f"{name} {row['run']} {steps}: validation margin "
                      f"{fmt(row['validation_margin'])}, test {fmt(row['test_margin'])}", flush=True)  # fmt: skip
    return out


def checkpoint_figure(rows: list[dict[str, Any]], title: str, path: Path) -> None:
    """Validation (dashed) and test (solid) margin of every checkpoint against agent-steps, one
    colour per run, the selected checkpoint ringed, the 1.2 target dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    runs = list(dict.fromkeys((r["group"], r["run"]) for r in rows))
    for i, (g, run) in enumerate(runs):
        rs = [r for r in rows if (r["group"], r["run"]) == (g, run)]
        x = np.array([r["steps"] for r in rs]) / 1e6
        ax.plot(x, [r["validation_margin"] for r in rs], "--", color=f"C{i}", lw=1)
        ax.plot(x, [r["test_margin"] for r in rs], "o-", ms=3, color=f"C{i}",
                label=f"{g}: {run} (test; dashed: validation)")  # fmt: skip
        for r in rs:
            if r["selected"]:
                ax.plot(r["steps"] / 1e6, r["test_margin"], "o", ms=11, mfc="none", color=f"C{i}")
    ax.axhline(1.2, color="k", ls=":", lw=1.2, label="target 1.2")
    ax.plot([], [], "o", ms=11, mfc="none", color="k", label="selected (best/)")
    ax.set_xlabel("agent-steps [millions]")
    ax.set_ylabel("margin against the front")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title.replace(", τ_max", "\nτ_max"), fontsize=9)
    _save_figure(fig, path)


def _write_figures(
    out: Path,
    env_opts: dict[str, Any],
    groups: dict[str, list[Path]],
    sc: Any,
    title: str,
    grid: list[dict[str, Any]],
    expert: dict[str, float],
    tuned: dict[str, Any],
    learned: dict[str, list[dict[str, Any]]],
    analytic: dict[str, dict[str, Any]] | None = None,
) -> None:
    """``front.png`` and :func:`_curve_figure`."""
    front_figure(grid, expert, tuned, learned, title, out / "front.png", analytic)
    _curve_figure(out, env_opts, groups, sc.scenario.name)


def _curve_figure(
    out: Path, env_opts: dict[str, Any], groups: dict[str, list[Path]], scenario: str
) -> None:
    """``learning_curve.png`` for the groups whose runs all have ``eval.csv`` (with the expert on
    the validation seeds and episodes those runs used)."""
    curve_groups = {
        n: rs for n, rs in groups.items() if all((r / "eval.csv").is_file() for r in rs)
    }
    if curve_groups:
        # the expert line is the runs' own validation: their env (episode length, dt) and seeds
        cfgs = {n: _run_config(rs[0]) for n, rs in curve_groups.items()}
        cfg0 = next(iter(cfgs.values()))

        def run_env(c: dict[str, Any]) -> dict[str, Any]:  # a run's validation env
            return validation_env(c) if c.get("env") else env_opts

        v_env = run_env(cfg0)
        v_seeds = split_seeds("validation", int(cfg0.get("eval_episodes", 16)))
        v_exp = run_episodes(make_policy("expert", v_env), v_seeds, v_env).summary()
        counts = {n: int(c.get("eval_episodes", 16)) for n, c in cfgs.items()}
        per = f"{len(v_seeds)} validation episodes per point"
        if len(set(counts.values())) > 1:
            per = "validation episodes per point: " + ", ".join(
                f"{n} {c}" for n, c in counts.items()
            )

        def episodes(c: dict[str, Any]) -> dict[str, Any]:  # what the expert's metrics read
            return {k: v for k, v in run_env(c).items() if k not in ("action", "reward")}

        if len(set(counts.values())) > 1 or any(
            episodes(c) != episodes(cfg0) for c in cfgs.values()
        ):
            per += f"; expert line on {next(iter(cfgs))}'s validation episodes"
        learning_curves(
            curve_groups,
            v_exp,
            f"{scenario}: validation during training ({per})",
            out / "learning_curve.png",
        )


def mean_target(per: list[dict[str, Any]], grid: list[dict[str, Any]]) -> dict[str, Any]:
    """The target test of a group's row: its mean success, time to ε and energy over the
    training seeds against ``grid`` (the README's "learned row")."""
    keys = ("success_rate", "time_to_eps_mean", "energy_mean")
    m = {k: float(np.mean([s[k] for s in per])) for k in keys}
    return {**m, "target": beats_front(m, grid)}


def _target_lines(
    learned: dict[str, list[dict[str, Any]]],
    groups: dict[str, list[Path]],
    means: dict[str, dict[str, Any]],
    analytic: dict[str, dict[str, Any]] | None = None,
) -> list[str]:
    """The 20 % target table: one line per learned run, and the group's mean row (``means``,
    groups of more than one run); then the ``analytic`` baselines given by a spec (``expert:...``,
    e.g. a gain schedule) against the same grid."""
    lines = [
        "",
        "Target (every grid point with success ≥ the policy's is ≥ 1.2× slower to ε "
        "or uses ≥ 1.2× its energy): margin = min over those points of "
        "max(time ratio, energy ratio); ≥ 1.2 meets it.",
        "",
        "| policy | seed run | success | time to ε [s] | energy | margin | limiting grid point | meets |",
        "|---|---|---|---|---|---|---|---|",
    ]
    entries = []
    for name, per in learned.items():
        entries += [(name, _run_label(n, s), s) for n, s in zip(run_names(groups[name]), per)]
        if name in means:
            entries.append((name, f"mean of {len(per)} seeds", means[name]))
    entries += [(f"analytic: {n}", "- (not learned)", s) for n, s in (analytic or {}).items()]
    for name, run_name, s in entries:
        f = s["target"]
        w = f["worst"]
        lim = "-"
        if w:
            lim = f"{w['spec']} ({fmt(w['time_to_eps_mean'])} s, {fmt(w['energy_mean'])})"
        lines.append(
            f"| {name} | {run_name} | {fmt(s['success_rate'])} | {fmt(s['time_to_eps_mean'])} | "
            f"{fmt(s['energy_mean'])} | {fmt(f['factor'], '.3f')} | {lim} | "
            f"{'yes' if f['beats'] else 'no'} |"
        )
    return lines


def run_names(runs: list[Path]) -> list[str]:
    """Each run's name in tables: its folder name, or as many trailing path parts as make the
    names of ``runs`` distinct (``swtries-s11/tries/try-0``)."""
    parts = [Path(r).parts for r in runs]
    for k in range(1, max((len(p) for p in parts), default=1) + 1):
        names = ["/".join(p[-k:]) for p in parts]
        if len(set(names)) == len(names):
            return names
    return ["/".join(p) for p in parts]


def _run_label(name: str, s: dict[str, Any]) -> str:
    """A run's name in the target table, flagged where its ``best/`` is its 0-step network (the
    start: the base law in the gains space, the clone after imitation)."""
    if s.get("selected_steps") == 0:
        return f"{name} (best/ is its 0-step network: training never beat its start)"
    return name


def _grid_lines(grid: list[dict[str, Any]]) -> list[str]:
    """The analytic grid on the test seeds, marking the points on the front."""
    extra = _law_param_names(grid)
    cols = "".join(f" {key} |" for key in extra)
    lines = [
        "",
        "Analytic grid on the test seeds (front = not beaten in both time and energy by a "
        "point of success ≥ its own):",
        "",
        f"| law | k | position gain |{cols} success | time to ε [s] | energy | on front |",
        "|---" * (7 + len(extra)) + "|",
    ]
    fr = {id(r) for r in pareto(grid, min_success=0.0)}
    for r in grid:
        vals = "".join(f" {r.get('law_params', {}).get(key, float('nan')):g} |" for key in extra)
        lines.append(
            f"| {r['law']} | {r['k']:g} | {r['position_gain']:g} |{vals} {fmt(r['success_rate'])} | "
            f"{fmt(r['time_to_eps_mean'])} | {fmt(r['energy_mean'])} | {'yes' if id(r) in fr else ''} |"
        )
    return lines


def _tuned_line(tuned: dict[str, Any], n_grid: int, n_train: int, n_val: int) -> str:
    """How the tuned expert was picked and how it did on the validation seeds."""
    v = tuned["validation"]
    return (
        f"Tuned expert: {tuned['spec']} (best of {n_grid} grid points on "
        f"{n_train} training seeds by success, then time to ε); validation "
        f"({n_val} seeds): success {fmt(v['success_rate'])}, time to ε "
        f"{fmt(v['time_to_eps_mean'])} s, energy "
        f"{fmt(v['energy_mean'])}."
    )


def _analytic_rows(rows: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """The baseline rows given by an expert spec with gains (``expert:law=...``), by their spec."""
    return {n[len("expert:") :]: v[0] for n, v in rows.items() if n.startswith("expert:")}


def _table_md(
    title: str,
    config_name: str,
    rows: dict[str, list[dict[str, float]]],
    learned: dict[str, list[dict[str, Any]]],
    groups: dict[str, list[Path]],
    tuned_line: str,
    grid: list[dict[str, Any]],
    means: dict[str, dict[str, Any]],
) -> str:
    """``table.md``: the policy table, the target table, ``tuned_line`` and the analytic grid."""
    head = "| policy | " + " | ".join([c for _, c in COLUMNS] + ["clipped frac"]) + " |"
    sep = "|---" * (len(METRICS) + 1) + "|"
    lines = [f"{title}; commit {code_commit()}; config {config_name or '-'}", "", head, sep]
    lines += [_row_md(n, v) for n, v in rows.items()]
    lines += _target_lines(learned, groups, means, _analytic_rows(rows))
    lines += ["", tuned_line]
    lines += _grid_lines(grid)
    return "\n".join(lines) + "\n"


def report(
    env_opts: dict[str, Any],
    groups: dict[str, list[Path]],
    out: Path,
    episodes: int = 50,
    tune_episodes: int = 20,
    baselines: list[str] | None = None,
    which: str = "best",
    k_grid=K_GRID,
    gain_grid=GAIN_GRID,
    config_name: str = "",
    seed: int = 0,
    checkpoints: bool = False,
    law_grid: dict[str, Any] | None = None,
    front_options: dict[str, Any] | None = None,
    command: str | None = None,
) -> dict[str, Any]:
    """Every table and figure of one scenario into ``out``; returns the results dict.
    ``seed``: offset into the test split (the same for every policy and grid point);
    ``checkpoints``: also every checkpoint of every run on the test seeds (``checkpoints.csv``,
    ``checkpoints.png``); ``law_grid``: more law parameters for the front (``{"R": (0.5, 2)}``);
    ``front_options``: env options (over ``env_opts``) of a second run of the grid on the same
    seeds, e.g. ``{"saturation": "clip"}``: every target is then against the union of both;
    ``command``: the command line that wrote the report (kept in ``table.md`` and
    ``table.json``)."""
    t0 = time.time()
    from .train import checkpoint_folders

    if checkpoints and not any(checkpoint_folders(Path(r)) for rs in groups.values() for r in rs):
        raise ValueError(
            "--checkpoints: no run has checkpoints/model_<steps>_steps/ folders (runs trained "
            "before checkpoints kept their statistics have only bare .zip files)"
        )
    test = split_seeds("test", episodes, offset=seed)
    train_seeds = split_seeds("train", tune_episodes, offset=900_000)
    val = split_seeds("validation", tune_episodes, offset=900_000)
    sc = make_core({**env_opts, "action": "torque"}, 1)
    if front_options:  # refused before any work
        make_core({**merge_env(env_opts, front_options), "action": "torque"}, 1)
    grid_train, tuned = _tune_expert(env_opts, train_seeds, val, k_grid, gain_grid, t0, law_grid)
    print(f"analytic front on {episodes} test seeds ...", flush=True)
    grid = analytic_front(env_opts, test, k_grid=k_grid, gain_grid=gain_grid, law_grid=law_grid)
    tuned["test"] = next(r for r in grid if r["spec"] == tuned["spec"])
    if front_options:
        grid += second_front(env_opts, front_options, test, k_grid, gain_grid, law_grid)
    rows, expert = _baseline_rows(env_opts, test, baselines, tuned)
    analytic = _analytic_rows(rows)  # baselines given by an expert spec: their margin too
    for summary in analytic.values():
        summary["target"] = beats_front(summary, grid)
    learned = _learned_groups(env_opts, groups, test, grid, which)
    rows.update({f"learned: {name}": per for name, per in learned.items()})
    means = {n: mean_target(per, grid) for n, per in learned.items() if len(per) > 1}
    targets: dict[str, Any] = {name: [p["target"] for p in per] for name, per in learned.items()}
    targets.update({f"{n} (mean)": m for n, m in means.items()})
    targets.update({f"expert:{n}": v["target"] for n, v in analytic.items()})
    title = (
        f"{sc.scenario.name} (randomized), {episodes} test episodes (seeds {test[0]}–{test[-1]}), "
        f"τ_max = {sc.tau_max:g} N·m, "
        f"dt = {sc.dt:g} s, ε = {sc.eps:g}"
    )
    out.mkdir(parents=True, exist_ok=True)
    _write_figures(out, env_opts, groups, sc, title, grid, expert, tuned, learned, analytic)
    tuned_line = _tuned_line(tuned, len(grid_train), len(train_seeds), len(val))
    md = _table_md(title, config_name, rows, learned, groups, tuned_line, grid, means)
    if front_options:
        union = f"the union of the grid in this env and under {opt_str(front_options)}"
        md += f"\nEvery target is against {union}.\n"
    if command:
        md += f"\nWritten by `{command}` (commit `{code_commit()}`).\n"
    (out / "table.md").write_text(md)
    res = {
        "title": title,
        "commit": code_commit(),
        "config": config_name,
        "command": command,
        "rows": rows,
        "tuned": tuned,
        "grid": grid,
        "grid_train": grid_train,
        "targets": targets,
        "runs": {n: [str(r) for r in rs] for n, rs in groups.items()},
        "wall_s": time.time() - t0,
    }
    if checkpoints:
        ck = checkpoint_margins(env_opts, groups, test, grid)
        with open(out / "checkpoints.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(ck[0]))
            w.writeheader()
            w.writerows(ck)
        checkpoint_figure(ck, f"every checkpoint — {title}", out / "checkpoints.png")
        res["checkpoints"] = ck
    (out / "table.json").write_text(json.dumps(json_clean(res), indent=2))
    print(md)
    print(f"report written to {out} in {time.time() - t0:.0f} s")
    return res


def opt_str(options: dict[str, Any]) -> str:
    """``{"saturation": "clip"}`` → ``"saturation=clip"``."""
    return ",".join(f"{k}={v}" for k, v in options.items())


def second_front(
    env_opts: dict[str, Any],
    front_options: dict[str, Any],
    seeds: list[int],
    k_grid=K_GRID,
    gain_grid=GAIN_GRID,
    law_grid: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """The grid of :func:`analytic_front` in the env ``env_opts`` with ``front_options`` over it,
    its specs tagged ``[key=value]`` and the options kept in each row (``front_options``)."""
    opts = merge_env(env_opts, front_options)
    print(f"analytic front under {opt_str(front_options)} ...", flush=True)
    rows = analytic_front(opts, seeds, k_grid=k_grid, gain_grid=gain_grid, law_grid=law_grid)
    return [
        {**r, "spec": f"{r['spec']} [{opt_str(front_options)}]", "front_options": front_options}
        for r in rows
    ]


def replot(folder: Path) -> None:
    """Redraw ``front.png`` from a report's ``table.json`` (no test episodes are run) and, where
    its runs are still there, ``learning_curve.png`` from their ``eval.csv``."""
    import json as _json

    d = _json.loads((folder / "table.json").read_text())

    def num(r: dict[str, Any]) -> dict[str, Any]:
        return {k: (float("nan") if v is None else v) for k, v in r.items()}

    grid = [num(r) for r in d["grid"]]
    rows = {k: [num(r) for r in v] for k, v in d["rows"].items()}
    tuned = {**d["tuned"], "test": num(d["tuned"]["test"])}
    learned = {k[len("learned: ") :]: v for k, v in rows.items() if k.startswith("learned: ")}
    front_figure(
        grid, rows["expert"][0], tuned, learned, d["title"], folder / "front.png",
        _analytic_rows(rows),
    )  # fmt: skip
    groups = {n: [Path(r) for r in rs] for n, rs in d.get("runs", {}).items()}
    if groups and all((r / "eval.csv").is_file() for rs in groups.values() for r in rs):
        _curve_figure(folder, config_env(d["config"]), groups, d["title"].split(" ")[0])


def config_env(name: str) -> dict[str, Any]:
    """The env options a report's ``config`` string names: ``"CFG --option k=v ..."`` (as
    :func:`main` writes it; ``--front-option`` entries are the second front's, not the env's)."""
    words = name.split()
    path = words[0] if words and not words[0].startswith("--") else DEFAULT
    return cli_env(path, [v for f, v in zip(words, words[1:], strict=False) if f == "--option"])


def command_line(module: str, argv: list[str]) -> str:
    """``python -m MODULE ARGS`` as a shell would take it back (``shlex.join``)."""
    import shlex

    return shlex.join(["python", "-m", module, *argv])


def _grid_str(values: Any) -> str:
    return ",".join(f"{v:g}" for v in values)


def _law_grid(text: str) -> tuple[str, tuple[float, ...]]:
    """``"R=0.5,1,2"`` → ``("R", (0.5, 1.0, 2.0))``."""
    name, eq, vals = text.partition("=")
    if not eq or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=V1,V2,..., e.g. R=0.5,1,2; got {text!r}")
    return name.strip(), _grid(vals)


def _named_grid(pairs: list[tuple[str, tuple[float, ...]]], flag: str) -> dict[str, Any]:
    """``--law-grid`` pairs as a dict; a name given twice is refused (not silently replaced)."""
    names = [n for n, _ in pairs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{flag}: {twice} given more than once; list every value in one flag")
    return dict(pairs)


def _grid(text: str) -> tuple[float, ...]:
    """``"0.5,1,2"`` → ``(0.5, 1.0, 2.0)``: positive, finite, distinct values."""
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not all(np.isfinite(v) and v > 0 for v in vals) or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(
            f"grid values must be positive, finite, distinct: {text!r}"
        )
    return vals


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m training.report", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument(
        "--config",
        default=None,
        help="training config whose env options to use (default: the first run's config.yaml)",
    )
    ap.add_argument(
        "--group",
        nargs="+",
        action="append",
        default=[],
        metavar=("NAME", "RUN"),
        help="a label and its run folders (repeatable)",
    )
    ap.add_argument(
        "--baselines",
        nargs="*",
        default=["expert", "zero", "random"],
        help="baseline policy specs (default: expert zero random)",
    )
    ap.add_argument("--episodes", type=int, default=50, help="test episodes (default: 50)")
    ap.add_argument("--seed", type=int, default=0, help="offset into the test seeds (default: 0)")
    ap.add_argument(
        "--tune-episodes",
        type=int,
        default=20,
        help="training and validation episodes for the tuned expert (default: 20)",
    )
    for flag, default in (("--k-grid", K_GRID), ("--gain-grid", GAIN_GRID)):
        ap.add_argument(
            flag,
            type=_grid,
            default=tuple(default),
            help=f"comma-separated values of the front's grid (default: {_grid_str(default)})",
        )
    ap.add_argument(
        "--law-grid",
        action="append",
        type=_law_grid,
        default=[],
        metavar="NAME=V1,V2",
        help="a law parameter the front also runs over, e.g. R=0.5,0.75,1,2 (control3's barrier "
        "radius; repeatable; default: the scenario's)",
    )
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        help="env option key=value (YAML value) over the config's, repeatable "
        "(e.g. saturation=scale)",
    )
    ap.add_argument(
        "--front-option",
        action="append",
        default=[],
        help="env option key=value of a second run of the front on the same test seeds, "
        "repeatable (e.g. saturation=clip): targets against the union of both",
    )
    ap.add_argument("--model", default="best", help="model folder inside each run (default: best)")
    ap.add_argument(
        "--checkpoints",
        action="store_true",
        help="also every checkpoint of every run on the test seeds (checkpoints.csv, .png)",
    )
    ap.add_argument("--out", default="docs/results", help="output folder (default: docs/results)")
    ap.add_argument(
        "--replot",
        metavar="DIR",
        help="only redraw DIR/front.png from DIR/table.json (and learning_curve.png from its runs)",
    )
    args = ap.parse_args(argv)
    if args.replot:
        replot(Path(args.replot))
        return 0
    from baselines.evaluate import one_thread

    one_thread()
    try:
        groups = {g[0]: [Path(p) for p in g[1:]] for g in args.group}
        base = None
        if groups and not args.config:  # the first run's own env
            from baselines.policies import model_config

            base = model_config(run_model(next(iter(groups.values()))[0], args.model))["env"]
        env_opts = cli_env(args.config or (None if groups else DEFAULT), args.option, base=base)
        front_options = parse_options(args.front_option)
        config_name = " ".join(
            [args.config or ""]
            + [f"--option {o}" for o in args.option]
            + [f"--front-option {o}" for o in args.front_option]
        )
        report(
            env_opts,
            groups,
            Path(args.out),
            args.episodes,
            args.tune_episodes,
            args.baselines,
            args.model,
            k_grid=args.k_grid,
            gain_grid=args.gain_grid,
            config_name=config_name.strip(),
            seed=args.seed,
            checkpoints=args.checkpoints,
            law_grid=_named_grid(args.law_grid, "--law-grid") or None,
            front_options=front_options or None,
            command=command_line("training.report", sys.argv[1:] if argv is None else argv),
        )
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
