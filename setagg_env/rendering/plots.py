"""The paper's figures from a :class:`~setagg_env.simulation.sim.Rollout`, written as PNGs (matplotlib, Agg).

Every function builds a :class:`matplotlib.figure.Figure` directly (no pyplot state, safe in
threads and headless) and draws with collections, so 16 agents × 10^4 samples plot in well under
a second; time series are downsampled to at most ``max_points`` samples (the minimum pair
distance is block-minimised first, so the closest approach is never lost).

``snapshots`` (the paper's trajectory figures), ``zoom_final`` (its zoom-ins), ``velocities``
(q̇ over time), ``pair_distances`` (relative positions, with the safety distance r for
control3), ``lyapunov`` (V(t) where a theorem makes it non-increasing), ``all_figures``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .. import sets as st
from ..model import metrics as mt

__all__ = [
    "PAPER_FIGURES",
    "all_figures",
    "lyapunov",
    "pair_distances",
    "snapshots",
    "velocities",
    "zoom_final",
]

MAX_POINTS = 2000
_DPI = 110
_X0_COLOR = "#28aa3c"

# figure numbers of the paper (LaTeX source order) per scenario and plot kind
PAPER_FIGURES: dict[str, dict[str, int]] = {
    "fixed": {"snapshots": 3, "zoom_final": 4, "velocities": 5},
    "switching": {"snapshots": 8, "zoom_final": 9, "velocities": 10},
    "nonconvex": {"snapshots": 11, "zoom_final": 12, "velocities": 13},
    "collision-star": {"snapshots": 15, "zoom_final": 16, "velocities": 17, "pair_distances": 18},
    "collision-complete": {
        "snapshots": 19,
        "zoom_final": 20,
        "velocities": 21,
        "pair_distances": 22,
    },
    "collision-switching": {"snapshots": 23, "velocities": 24},
}


# ------------------------------------------------------------------------------ helpers


def _figure(**kw: Any) -> Any:
    """A pyplot-free Agg figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(**kw)


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    return path


def _fit(text: str, width_in: float, fontsize: float) -> str:
    """``text`` wrapped at word boundaries to fit a figure ``width_in`` inches wide (a title
    that is never clipped at the figure's edges); existing line breaks are kept."""
    import textwrap

    per_line = max(20, int(width_in * 72 / (0.56 * fontsize)))  # average glyph ≈ 0.56 em
    return "\n".join(
        textwrap.fill(line, per_line, break_long_words=False) for line in text.split("\n")
    )


def _trail_start(qs: np.ndarray, j: int, span: float, limit: float = 1.5, keep: float = 0.3) -> int:
    """First sample of the trail drawn up to sample ``j``: the whole path, unless the mean
    per-agent path length exceeds ``limit`` times the plot's diagonal ``span`` (a run that keeps
    oscillating: a full trail is an unreadable tangle); then only the latest ``keep · span`` of
    path. The paper's converging runs stay below 1.1 and keep their whole paths."""
    if j == 0:
        return 0
    step = np.linalg.norm(np.diff(qs[: j + 1], axis=0), axis=-1).mean(-1)  # (j,)
    from_end = np.cumsum(step[::-1])  # path length of the last k steps
    if from_end[-1] <= limit * span:
        return 0
    k = int(np.searchsorted(from_end, keep * span, side="right"))
    return max(0, j - k)


def _idx(T: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """At most ``max_points`` sample indices, evenly spread, first and last included."""
    if T <= max_points:
        return np.arange(T)
    return np.unique(np.linspace(0, T - 1, max_points).round().astype(np.int64))


def _block_min(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``x`` reduced to the samples ``idx`` by the minimum over each block between them."""
    if len(idx) == len(x):
        return x
    edges = np.concatenate([[0], (idx[1:] + idx[:-1]) // 2 + 1])
    return np.minimum.reduceat(x, edges)


def _colors(n: int) -> np.ndarray:
    """``(n, 3)`` float RGB, the same palette as :mod:`setagg_env.rendering.render`."""
    from .render import agent_colors

    return agent_colors(n).astype(np.float64) / 255.0


def _label(roll: Any) -> str:
    sc = roll.scenario
    law = roll.law.name
    thm = roll.law.theorem or law
    if not sc.sets.all_convex:
        thm += " n/a: non-convex sets"
    elif law == "control3" and not getattr(sc.graph, "is_fixed", True):
        thm += " n/a: switching graph"
    return f"{sc.name}: {law} ({thm})"


def _cite(roll: Any, kind: str) -> str:
    num = PAPER_FIGURES.get(roll.scenario.name, {}).get(kind)
    return f" — cf. paper Fig. {num}" if num else ""


def _polylines(s: Any, num: int = 128) -> list[np.ndarray]:
    """Outline of a 2-D set as polylines (an annulus as its two circles, no keyhole cut)."""
    if isinstance(s, st.Annulus):
        return [st.Ball(s.center, s.r_out).outline(num), st.Ball(s.center, s.r_in).outline(num)]
    return [np.asarray(s.outline(num))]


def _set_key(s: Any) -> str:
    try:
        return json.dumps(s.to_dict(), sort_keys=True)
    except Exception:  # noqa: BLE001 - sets without to_dict: compare outlines
        return np.round(np.asarray(s.outline()), 9).tobytes().hex()


def _unique_sets(sets: Any) -> list[tuple[Any, list[int]]]:
    """Distinct sets with the agents that share each (identical sets drawn once)."""
    groups: dict[str, tuple[Any, list[int]]] = {}
    for i, s in enumerate(sets):
        groups.setdefault(_set_key(s), (s, []))[1].append(i)
    return list(groups.values())


def _x0(sc: Any) -> tuple[Any, str]:
    """X_0 (or the intersection of the convex hulls for non-convex sets) and its label."""
    x0 = sc.x0()
    if x0 is not None:
        return x0, r"$X_0=\cap_i X_i$"
    return sc.hull_x0(), r"$X_0$ of the convex hulls"


def _draw_sets(ax: Any, roll: Any, colors: np.ndarray) -> None:
    """Local set outlines (light, per agent color), X_0 filled."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon

    sc = roll.scenario
    lines, cols = [], []
    for s, agents in _unique_sets(sc.sets):
        for pl in _polylines(s):
            lines.append(pl)
            cols.append((*colors[agents[0]], 0.45))
    ax.add_collection(
        LineCollection(
            lines, colors=cols, linewidths=0.9, linestyles="--", label=r"local sets $X_i$"
        )
    )
    x0, label = _x0(sc)
    try:
        poly = np.asarray(x0.outline())
    except Exception:  # noqa: BLE001 - an outline failure must not kill the figure
        poly = np.zeros((0, 2))
    if len(poly) >= 3:
        ax.add_patch(
            Polygon(
                poly, closed=True, facecolor=_X0_COLOR, alpha=0.3, edgecolor=_X0_COLOR, label=label
            )
        )


def _lims(points: np.ndarray, pad: float = 0.06, min_span: float = 1e-3) -> tuple:
    lo = np.nanmin(points, axis=0)
    hi = np.nanmax(points, axis=0)
    span = np.maximum(hi - lo, min_span)
    return lo - pad * span, hi + pad * span


def _set_bounds(roll: Any) -> np.ndarray:
    pts = []
    for s, _ in _unique_sets(roll.scenario.sets):
        lo, hi = s.bounds()
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
            pts += [lo, hi]
    return np.asarray(pts).reshape(-1, 2)


def _need_2d(roll: Any) -> None:
    if roll.q.shape[-1] != 2:
        raise ValueError(f"position plots need 2-D agents; this rollout has m={roll.q.shape[-1]}")


# ------------------------------------------------------------------------------ figures


def snapshots(
    roll: Any,
    path: str | Path,
    fractions: tuple[float, ...] = (0.0, 0.05, 0.2, 1.0),
    max_points: int = MAX_POINTS,
) -> Path:
    """Four snapshots (2×2) of the trajectories at ``fractions`` of the horizon: local set
    outlines, X_0 filled, paths so far as lines, current positions as circles."""
    from matplotlib.collections import LineCollection

    _need_2d(roll)
    t, q = roll.t, roll.q
    idx = _idx(len(t), max_points)
    qs = q[idx]  # (K, n, 2)
    n = q.shape[1]
    colors = _colors(n)
    lo, hi = _lims(np.vstack([qs.reshape(-1, 2), _set_bounds(roll)]))
    aspect = float(np.clip((hi[1] - lo[1]) / (hi[0] - lo[0]), 0.4, 2.5))
    w = 4.6 if aspect <= 1.2 else 4.6 * 1.2 / aspect  # panel width [in]
    fig = _figure(figsize=(2 * w + 1.0, 2 * w * aspect + 1.1), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True).ravel()
    span = float(np.hypot(*(hi - lo)))
    trimmed = False
    for k, (ax, frac) in enumerate(zip(axes, fractions)):
        j = int(round(frac * (len(idx) - 1)))
        _draw_sets(ax, roll, colors)
        s0 = _trail_start(qs, j, span)
        if j > 0:
            paths = [qs[s0 : j + 1, i] for i in range(n)]
            ax.add_collection(LineCollection(paths, colors=colors, linewidths=1.0, alpha=0.85))
        ax.scatter(
            qs[j, :, 0], qs[j, :, 1], s=36, c=colors, edgecolors="k", linewidths=0.6, zorder=3
        )
        since = f" (paths since t = {t[idx[s0]]:.3g} s)" if s0 > 0 else ""
        trimmed |= s0 > 0
        ax.set_title(f"t = {t[idx[j]]:.3g} s{since}", fontsize=10)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.25)
        if k >= 2:
            ax.set_xlabel(r"$q_x$")
        if k % 2 == 0:
            ax.set_ylabel(r"$q_y$")
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=len(h), fontsize=9, frameon=False)
    title = f"{_label(roll)}: positions and local sets (dashed){_cite(roll, 'snapshots')}"
    if trimmed:
        title += "\n(long oscillating paths are shown from the time given above each panel)"
    fig.suptitle(_fit(title, fig.get_figwidth(), 11), fontsize=11)
    return _save(fig, path)


def zoom_final(roll: Any, path: str | Path, tail: float = 0.3) -> Path:
    """Zoom on the final positions with X_0 (and the last ``tail`` of the paths); for a
    collision-avoiding law, disks of radius r/2 (two touch exactly at the safety distance r)."""
    from matplotlib.collections import EllipseCollection, LineCollection

    _need_2d(roll)
    sc = roll.scenario
    qf = roll.q[-1]
    n = qf.shape[0]
    colors = _colors(n)
    r = getattr(roll.law, "r", None) if roll.law.avoids_collisions else None
    x0, _ = _x0(sc)
    try:
        x0_pts = np.asarray(x0.outline())
    except Exception:  # noqa: BLE001
        x0_pts = np.zeros((0, 2))
    pts = np.vstack([qf, x0_pts]) if len(x0_pts) else qf
    lo, hi = _lims(pts, pad=0.12, min_span=0.5)
    if r is not None:
        lo, hi = lo - r, hi + r
    fig = _figure(figsize=(6.4, 6), layout="constrained")
    ax = fig.subplots()
    _draw_sets(ax, roll, colors)
    idx = _idx(len(roll.t))
    start = int(np.searchsorted(roll.t[idx], roll.t[-1] * (1 - tail)))
    qz = roll.q[idx[start:]]
    start += _trail_start(qz, len(qz) - 1, float(np.hypot(*(hi - lo))), limit=3.0, keep=0.6)
    paths = [roll.q[idx[start:], i] for i in range(n)]
    ax.add_collection(LineCollection(paths, colors=colors, linewidths=0.8, alpha=0.5))
    if r is not None:
        ax.add_collection(
            EllipseCollection(
                np.full(n, r),
                np.full(n, r),
                np.zeros(n),
                units="xy",
                offsets=qf,
                offset_transform=ax.transData,
                facecolors=[(*c, 0.25) for c in colors],
                edgecolors=[(*c, 0.9) for c in colors],
                linewidths=0.8,
            )
        )
        ax.plot(
            [], [], "o", mfc="none", mec="0.3", label=f"radius r/2 = {r / 2:g} (safety r = {r:g})"
        )
    ax.scatter(qf[:, 0], qf[:, 1], s=16, c=colors, edgecolors="k", linewidths=0.5, zorder=3)
    spread = float(mt.max_pair_distance(qf))
    d0 = float(np.max(x0.distance(qf)))
    which = "X_0" if sc.x0() is not None else "hull X_0"
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.grid(alpha=0.25)
    ax.set_xlabel(r"$q_x$")
    ax.set_ylabel(r"$q_y$")
    h, lab = ax.get_legend_handles_labels()  # below the axes: never over an agent
    fig.legend(h, lab, loc="outside lower center", ncol=len(h), fontsize=8, frameon=False)
    title = (
        f"{_label(roll)}{_cite(roll, 'zoom_final')}\nfinal positions at t = {roll.t[-1]:.3g} s "
        f"(paths since t = {roll.t[idx[start]]:.3g} s): max dist to {which} = {d0:.3g}, "
        f"pair spread = {spread:.3g}"
    )
    ax.set_title(_fit(title, fig.get_figwidth(), 10), fontsize=10)
    return _save(fig, path)


def velocities(roll: Any, path: str | Path, max_points: int = MAX_POINTS) -> Path:
    """q̇_x and q̇_y of every agent over time (two panels)."""
    from matplotlib.collections import LineCollection

    idx = _idx(len(roll.t), max_points)
    t = roll.t[idx]
    qd = roll.qd[idx]
    n, m = qd.shape[1], qd.shape[2]
    colors = _colors(n)
    fig = _figure(figsize=(9, 2.6 * min(m, 3) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(min(m, 3), 1, sharex=True))
    names = ["x", "y", "z"]
    for d, ax in enumerate(axes):
        lines = [np.column_stack([t, qd[:, i, d]]) for i in range(n)]
        ax.add_collection(LineCollection(lines, colors=colors, linewidths=0.9))
        v = qd[:, :, d]
        lo, hi = float(v.min()), float(v.max())
        pad = 0.05 * max(hi - lo, 1e-6)
        ax.set_ylim(lo - pad, hi + pad)
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.set_ylabel(rf"$\dot q_{names[d]}$")
        ax.grid(alpha=0.25)
    axes[-1].set_xlim(t[0], t[-1])
    axes[-1].set_xlabel("t [s]")
    final = float(mt.speeds(roll.qd[-1]).max())
    title = f"{_label(roll)}: velocities{_cite(roll, 'velocities')} (final max speed {final:.2g})"
    fig.suptitle(_fit(title, fig.get_figwidth(), 11), fontsize=11)
    return _save(fig, path)


def pair_distances(roll: Any, path: str | Path, max_points: int = MAX_POINTS) -> Path:
    """All pair distances ``‖q_i − q_j‖`` over time (log y), the minimum highlighted; for a
    collision-avoiding law the safety distance r (solid) and the sensing radius R (dotted)."""
    from matplotlib.collections import LineCollection

    n = roll.q.shape[1]
    if n < 2:
        raise ValueError("pair distances need at least two agents")
    ii, jj = np.triu_indices(n, 1)
    dmin_full = mt.min_pair_distance(roll.q)
    idx = _idx(len(roll.t), max_points)
    t = roll.t[idx]
    q = roll.q[idx]
    d = np.linalg.norm(q[:, ii] - q[:, jj], axis=-1)  # (K, P)
    dmin = _block_min(dmin_full, idx)
    floor = max(1e-12, 1e-3 * float(np.min(dmin_full[dmin_full > 0], initial=1.0)))
    fig = _figure(figsize=(9, 5.0), layout="constrained")
    ax = fig.subplots()
    lines = [np.column_stack([t, np.maximum(d[:, p], floor)]) for p in range(d.shape[1])]
    ax.add_collection(LineCollection(lines, colors=[(0.35, 0.45, 0.7, 0.35)], linewidths=0.6))
    ax.plot([], [], color=(0.35, 0.45, 0.7), lw=0.8, label=f"{len(ii)} pair distances")
    k = int(np.argmin(dmin_full))
    ax.plot(
        t,
        np.maximum(dmin, floor),
        color="crimson",
        lw=1.5,
        label=f"min pair distance (overall {dmin_full[k]:.3g} at t = {roll.t[k]:.3g} s)",
    )
    ax.plot([roll.t[k]], [max(dmin_full[k], floor)], "o", color="crimson", ms=5)
    ax.plot(t, d.max(-1), color="0.15", lw=1.0, label="max pair distance (spread)")
    lo_y = max(floor, float(np.min(np.maximum(d, floor))))
    hi_y = float(np.max(d))
    if roll.law.avoids_collisions:
        r, R = roll.law.r, roll.law.R
        ax.axhline(r, color="k", lw=1.4, label=f"safety distance r = {r:g}")
        ax.axhline(R, color="k", lw=0.9, ls=":", label=f"sensing radius R = {R:g}")
        lo_y = min(lo_y, 0.5 * r)
    ax.set_yscale("log")
    ax.set_ylim(lo_y / 1.5, hi_y * 1.5)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$\|q_i - q_j\|$")
    ax.grid(alpha=0.25, which="both")
    h, lab = ax.get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    title = f"{_label(roll)}: relative positions{_cite(roll, 'pair_distances')}"
    ax.set_title(_fit(title, fig.get_figwidth(), 11), fontsize=11)
    return _save(fig, path)


def lyapunov_defined(roll: Any) -> bool:
    """Whether V(t) is a Lyapunov function of the rollout (fixed graph, convex sets, control1/3)."""
    sc = roll.scenario
    return (
        roll.law.name in ("control1", "control3")
        and bool(getattr(sc.graph, "is_fixed", False))
        and sc.sets.all_convex
    )


def lyapunov(roll: Any, path: str | Path, max_points: int = MAX_POINTS) -> Path | None:
    """V(t) on a log scale (Theorem 1, or Theorem 3's V with the barrier); ``None`` (no file)
    where V is not a Lyapunov function (switching graph, non-convex sets, control2)."""
    if not lyapunov_defined(roll):
        return None
    V = mt.lyapunov_series(roll)
    idx = _idx(len(roll.t), max_points)
    inc = float(max(0.0, np.max(np.diff(V)))) if V.size > 1 else 0.0
    fig = _figure(figsize=(8, 4.2), layout="constrained")
    ax = fig.subplots()
    Vp = V[idx]
    pos = Vp > 0
    ax.plot(roll.t[idx][pos], Vp[pos], color="C0", lw=1.4, label="V(t)")
    ax.set_yscale("log")
    ax.set_xlim(roll.t[0], roll.t[-1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V")
    ax.grid(alpha=0.25, which="both")
    ax.legend(loc="upper right", fontsize=8)
    thm = roll.law.theorem or roll.law.name
    title = (
        f"{_label(roll)}: Lyapunov function of {thm}, V̇ = −kΣ‖q̇_i‖² ≤ 0\n"
        f"V(0) = {V[0]:.3g}, V(T) = {V[-1]:.3g}, largest one-sample increase {inc:.2g}"
    )
    ax.set_title(_fit(title, fig.get_figwidth(), 10), fontsize=10)
    return _save(fig, path)


def all_figures(roll: Any, out_dir: str | Path) -> list[Path]:
    """Every figure for the rollout into ``out_dir``; returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    if roll.q.shape[-1] == 2:
        paths.append(snapshots(roll, out / "snapshots.png"))
        paths.append(zoom_final(roll, out / "zoom_final.png"))
    paths.append(velocities(roll, out / "velocities.png"))
    if roll.q.shape[1] >= 2:
        paths.append(pair_distances(roll, out / "pair_distances.png"))
    p = lyapunov(roll, out / "lyapunov.png")
    if p is not None:
        paths.append(p)
    return paths
