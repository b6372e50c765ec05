"""The README's learning result: test-seed table (mean ± std over training seeds) and the
validation learning curves, from finished ``training.train`` runs.

``python -m training.report --group default runs/fixed-default-s0 runs/fixed-default-s1 ...
--group ppo-scratch runs/fixed-scratch-s0 --episodes 50 --out docs/results``
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate import COLUMNS, _fmt, evaluate


def _read_curve(run: Path) -> dict[str, np.ndarray]:
    with open(run / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def learning_curves(groups: dict[str, list[Path]], expert: dict[str, float], path: Path) -> None:
    """Validation success rate and time to ε against agent-steps, mean ± std over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for gi, (name, runs) in enumerate(groups.items()):
        curves = [_read_curve(r) for r in runs]
        L = min(len(c["timesteps"]) for c in curves)
        x = curves[0]["timesteps"][:L] / 1e6
        for ax, key in zip(axes, ("success_rate", "time_to_eps_mean")):
            ys = np.array([c[key][:L] for c in curves])
            mu, sd = np.nanmean(ys, 0), np.nanstd(ys, 0)
            ax.plot(
                x, mu, color=f"C{gi}", label=f"{name} ({len(runs)} seed{'s' * (len(runs) > 1)})"
            )
            ax.fill_between(x, mu - sd, mu + sd, color=f"C{gi}", alpha=0.2)
    for ax, key, lab in zip(
        axes, ("success_rate", "time_to_eps_mean"), ("success rate", "time to ε [s]")
    ):
        ax.axhline(expert[key], color="k", ls="--", lw=1, label="expert (control1, k=1)")
        ax.set_xlabel("agent-steps [M]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.05, 1.05)
    axes[0].legend(fontsize=8)
    fig.suptitle("randomized fixed: validation seeds during training (16 episodes per point)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m training.report",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--group",
        nargs="+",
        action="append",
        required=True,
        metavar=("NAME", "RUN"),
        help="a label and its run folders (repeatable)",
    )
    ap.add_argument(
        "--baselines",
        nargs="*",
        default=["expert", "tuned-expert", "zero", "random"],
        help="baseline policies for the table",
    )
    ap.add_argument("--episodes", type=int, default=50, help="test episodes")
    ap.add_argument("--model", default="best_model.zip", help="model file inside each run")
    ap.add_argument("--out", default="docs/results", help="output folder")
    args = ap.parse_args(argv)
    groups = {g[0]: [Path(p) for p in g[1:]] for g in args.group}
    first = next(iter(groups.values()))[0]
    env_opts: dict[str, Any] = json.loads((first / "config.json").read_text())["env"]
    out = Path(args.out)
    base = evaluate(
        args.baselines, env_opts, episodes=args.episodes, out=out / "baselines", progress=False
    )
    rows: dict[str, dict[str, tuple[float, float]]] = {}
    for name, s in base.items():
        rows[name] = {k: (s[k], 0.0) for k, _ in COLUMNS}
    for name, runs in groups.items():
        per = [
            evaluate(
                [str(r / args.model)], env_opts, episodes=args.episodes, out=None, progress=False
            )
            for r in runs
        ]
        vals = [next(iter(p.values())) for p in per]
        rows[name] = {
            k: (float(np.nanmean([v[k] for v in vals])), float(np.nanstd([v[k] for v in vals])))
            for k, _ in COLUMNS
        }
        rows[name]["_seeds"] = len(runs)  # type: ignore[assignment]
    lines = [
        "| policy | " + " | ".join(c for _, c in COLUMNS) + " |",
        "|---" * (len(COLUMNS) + 1) + "|",
    ]
    for name, r in rows.items():
        cells = []
        for k, _ in COLUMNS:
            mu, sd = r[k]
            cells.append(_fmt(mu) + (f" ± {_fmt(sd)}" if r.get("_seeds", 1) > 1 else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    md = "\n".join(lines) + "\n"
    (out / "table.md").write_text(md)
    (out / "table.json").write_text(json.dumps(rows, indent=2, default=float))
    expert = base["expert"]
    learning_curves(groups, expert, out / "learning_curve.png")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
