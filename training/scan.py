"""A law's gains scanned against the analytic front on the same seeded episodes: every point's
success, time to ε, energy and margin against the front (the 20 % target test,
``baselines.evaluate.beats_front``) — how a gains-space config's base law is chosen on
validation episodes before any training.

``python -m training.scan --config training/configs/collision.yaml --scenario
collision-complete --law tracking --k-grid 0.75,1,1.5 --gain-grid 0.75,1,1.5 --law-grid v=2,3
--law-grid R=0.75 --front-k-grid 2,2.5 --front-gain-grid 0.03,0.04,0.06 --front-law-grid
R=0.5,0.75 --out runs/scan``

Writes ``table.md`` (the points by margin, then the front), ``table.json`` and ``scan.png``
(time to ε against energy: the front's grid and its staircase, the points coloured by margin).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate import (
    GAIN_GRID,
    K_GRID,
    SEED_SPLITS,
    analytic_front,
    beats_front,
    check_front,
    front_laws,
    make_core,
    pareto,
    split_seeds,
)
from setagg_env.formatting import fmt, json_clean
from training.config import cli_env, code_commit
from training.report import _grid, _grid_str, _law_grid, _named_grid, command_line, front_staircase

#: the front grid's marker per law (as in the report's front figure)
FRONT_MARKERS = {"control1": "o", "control2": "s", "control3": "^", "tracking": "v"}


def scan(
    env_options: dict[str, Any],
    seeds: list[int],
    law: str,
    k_grid: tuple[float, ...],
    gain_grid: tuple[float, ...],
    law_grid: dict[str, tuple[float, ...]] | None = None,
    front: dict[str, Any] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """``law`` over ``k_grid × gain_grid × law_grid`` and the front (``front``: ``laws``,
    ``k_grid``, ``gain_grid``, ``law_grid``; default the scenario's laws over the issue's
    grid) on the same ``seeds``. Every parameter of both is checked before the first episode.
    Returns ``{"points", "front"}``: the points (rows of ``analytic_front``) with ``margin``
    and ``limiting`` (the front row's spec that limits it), sorted by margin."""
    front = dict(front or {})
    f_laws = front.get("laws") or front_laws(env_options)
    f_args = {
        "laws": f_laws,
        "k_grid": tuple(front.get("k_grid", K_GRID)),
        "gain_grid": tuple(front.get("gain_grid", GAIN_GRID)),
        "law_grid": front.get("law_grid") or None,
    }
    check_front(env_options, [law], law_grid or None)
    check_front(env_options, f_laws, f_args["law_grid"])
    t0 = time.perf_counter()
    points = analytic_front(
        env_options, seeds, laws=[law], k_grid=k_grid, gain_grid=gain_grid,
        law_grid=law_grid or None, progress=progress,
    )  # fmt: skip
    rows = analytic_front(env_options, seeds, progress=progress, **f_args)
    for p in points:
        b = beats_front(p, rows)
        p["margin"] = b["factor"]
        p["limiting"] = b["worst"]["spec"] if b["worst"] is not None else None
    points.sort(key=lambda p: -p["margin"])
    if progress:
        print(
            f"scan: {len(points)} points, front {len(rows)} points, {time.perf_counter() - t0:.0f} s"
        )
    return {"points": points, "front": rows}


def _point_row(r: dict[str, Any]) -> str:
    m = r["margin"]  # inf: no front point has its success
    cells = [r["spec"], f"{r['success_rate']:.2f}", fmt(r["time_to_eps_mean"]),
             fmt(r["energy_mean"]), f"{m:.3f}" if np.isfinite(m) else "∞", r["limiting"] or "–"]  # fmt: skip
    return "| " + " | ".join(cells) + " |"


def table_md(result: dict[str, Any], header: str) -> str:
    """The points by margin, then the front's rows on the time-energy front."""
    lines = [header, "", "| point | success | time to ε [s] | energy | margin | limiting front point |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    lines += [_point_row(p) for p in result["points"]]
    lines += ["", f"Front ({len(result['front'])} points; on the time-energy front):", "",
              "| front point | success | time to ε [s] | energy |", "|---|---|---|---|"]  # fmt: skip
    for r in pareto(result["front"]):
        lines.append(f"| {r['spec']} | {r['success_rate']:.2f} | {fmt(r['time_to_eps_mean'])} "
                     f"| {fmt(r['energy_mean'])} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def scan_figure(result: dict[str, Any], title: str, path: Path) -> None:
    """Time to ε against energy (log axes): the front's grid (grey, marker by law) and its
    staircase (success ≥ the best point's), every point coloured by its margin, the best
    point starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator

    pts = [p for p in result["points"] if np.isfinite(p["time_to_eps_mean"])]
    smax = max((p["success_rate"] for p in pts), default=0.0)
    fig, ax = plt.subplots(figsize=(8.5, 7))
    grid = [r for r in result["front"] if np.isfinite(r["time_to_eps_mean"])]
    for law in sorted({r["law"] for r in grid}):
        rs = [r for r in grid if r["law"] == law]
        ax.scatter([r["energy_mean"] for r in rs], [r["time_to_eps_mean"] for r in rs],
                   marker=FRONT_MARKERS.get(law, "s"), s=30, color="0.75", edgecolors="0.35",
                   linewidths=0.5, zorder=2, label=f"front grid: {law} ({len(rs)} points reached ε)")  # fmt: skip
    stair = front_staircase(grid, smax)
    if stair:
        ax.step([r["energy_mean"] for r in stair], [r["time_to_eps_mean"] for r in stair],
                where="post", color="0.3", lw=1.2, zorder=1,
                label=f"front (success ≥ {smax:.2f})")  # fmt: skip
    if pts:
        m = np.array([p["margin"] for p in pts])
        sc = ax.scatter([p["energy_mean"] for p in pts], [p["time_to_eps_mean"] for p in pts],
                        c=np.minimum(m, 2.0), cmap="plasma", vmin=0.5, vmax=1.5, marker="o",
                        s=34, edgecolors="k", linewidths=0.4, zorder=3,
                        label=f"{pts[0]['law']} scan ({len(pts)} points reached ε)")  # fmt: skip
        fig.colorbar(sc, ax=ax, label="margin against the front (≥ 1.2 meets the target)")
        best = pts[0]
        ax.plot(best["energy_mean"], best["time_to_eps_mean"], "*", ms=16, color="tab:red",
                mec="k", zorder=4, label=f"best: {best['spec']} (margin {best['margin']:.3f})")  # fmt: skip
    if pts or grid:
        ax.set_xscale("log")
        ax.set_yscale("log")
        label = FuncFormatter(lambda v, _: f"{v:g}")
        for axis, subs in ((ax.xaxis, (2, 5)), (ax.yaxis, (2, 3, 5, 7))):  # x: no crowding
            axis.set_major_formatter(label)
            axis.set_minor_locator(LogLocator(subs=subs))
            axis.set_minor_formatter(label)
    else:
        ax.text(0.5, 0.5, "nothing reached ε", ha="center", transform=ax.transAxes)
    ax.set_xlabel("control energy Σ‖τ‖² dt of the applied torque [N²·m²·s]")
    ax.set_ylabel("time to ε [s] (successful episodes)")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=1, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _title(law: str, header: str) -> str:
    """``tracking scan against the front: collision-complete, 32 validation episodes``."""
    return f"{law} scan against the front: " + header.split(" (seeds")[0].replace("`", "")


def replot(folder: Path) -> None:
    """Redraw ``folder/scan.png`` from ``folder/table.json`` (its nulls read as NaN)."""
    res = json.loads((folder / "table.json").read_text())
    nan = float("nan")
    for key in ("points", "front"):
        res[key] = [{k: (nan if v is None else v) for k, v in r.items()} for r in res[key]]
    law = res["points"][0]["law"] if res["points"] else "law"
    scan_figure(res, res.get("title") or _title(law, res["header"]), folder / "scan.png")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m training.scan", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--config", default=None, help="training config whose env options to use")
    ap.add_argument("--scenario", default=None, help="scenario over the config's")
    ap.add_argument(
        "--option", action="append", default=[], help="env option key=value, repeatable"
    )
    ap.add_argument("--split", default="validation", choices=list(SEED_SPLITS),
                    help="seed split (default: validation)")  # fmt: skip
    ap.add_argument("--episodes", type=int, default=32, help="episodes (default: 32)")
    ap.add_argument("--seed", type=int, default=0, help="offset into the split (default: 0)")
    ap.add_argument(
        "--law", help="the law scanned (control1, control2, control3, tracking; required)"
    )
    for pre, what in (("", "the scanned law's"), ("front-", "the front's")):
        ap.add_argument(f"--{pre}k-grid", type=_grid, default=tuple(K_GRID),
                        help=f"{what} k values (default: {_grid_str(K_GRID)})")  # fmt: skip
        ap.add_argument(f"--{pre}gain-grid", type=_grid, default=tuple(GAIN_GRID),
                        help=f"{what} position gains (default: {_grid_str(GAIN_GRID)})")  # fmt: skip
        ap.add_argument(f"--{pre}law-grid", action="append", type=_law_grid, default=[],
                        metavar="NAME=V1,V2", help=f"{what} other parameter values, repeatable")  # fmt: skip
    ap.add_argument("--front-law", action="append", default=None,
                    help="a front law, repeatable (default: the scenario's applicable laws)")  # fmt: skip
    ap.add_argument("--out", default="runs/scan", help="output folder (default: runs/scan)")
    ap.add_argument("--no-progress", action="store_true", help="no line per point")
    ap.add_argument("--replot", metavar="DIR", help="only redraw DIR/scan.png from DIR/table.json")
    args = ap.parse_args(argv)
    if args.replot:
        replot(Path(args.replot))
        return 0
    if not args.law:
        ap.error("--law is required (or --replot DIR)")
    from baselines.evaluate import one_thread

    one_thread()
    try:
        if args.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {args.episodes}")
        env = cli_env(args.config, args.option, scenario=args.scenario)
        make_core({**env, "action": "torque"}, 1)  # the options, checked before any episode
        seeds = split_seeds(args.split, args.episodes, args.seed)
        front = {"laws": args.front_law, "k_grid": args.front_k_grid,
                 "gain_grid": args.front_gain_grid,
                 "law_grid": _named_grid(args.front_law_grid, "--front-law-grid")}  # fmt: skip
        law_grid = _named_grid(args.law_grid, "--law-grid")
        res = scan(env, seeds, args.law, args.k_grid, args.gain_grid, law_grid, front,
                   progress=not args.no_progress)  # fmt: skip
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    header = (
        f"`{env.get('scenario', 'fixed')}`, {args.episodes} {args.split} episodes (seeds "
        f"{seeds[0]}…{seeds[-1]}), config {args.config or '(none)'}"
        + "".join(f" --option {o}" for o in args.option)
        + f", commit {code_commit()}"
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    md = table_md(res, header) + f"\nWritten by `{command_line('training.scan', argv)}`.\n"
    (out / "table.md").write_text(md)
    title = _title(args.law, header)
    meta = {"header": header, "title": title, "argv": argv}
    (out / "table.json").write_text(json.dumps(json_clean({**meta, **res}), indent=1))
    scan_figure(res, title, out / "scan.png")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
