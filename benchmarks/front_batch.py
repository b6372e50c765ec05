"""The analytic front's grid points side by side in one env batch against point by point.

``python benchmarks/front_batch.py --config training/configs/default.yaml --law control2``

``baselines.evaluate.analytic_front`` runs every k × position-gain point of a law on the same
seeds as one batch of ``points × seeds`` envs (an ``ExpertGrid``); this times it against
``run_episodes`` once per point (how the front ran before), interleaved ``--runs`` times in one
process, and checks that both give the same energy per point. ``--validation MODEL`` times a
training validation instead: the model's deterministic and stochastic passes on 64 validation
episodes side by side (``PolicyBlocks``, as ``training.train`` runs them) against one after
the other, and checks that both give the same episodes.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from baselines.evaluate import (
    GAIN_GRID,
    K_GRID,
    analytic_front,
    front_params,
    make_core,
    one_thread,
    run_episodes,
    split_seeds,
)
from baselines.policies import expert_from_params
from training.config import code_commit, load_config


def point_by_point(env: dict, seeds: list[int], rows: list[dict]) -> list[dict]:
    """The rows' points, each run alone (:func:`run_episodes`)."""
    core = make_core({**env, "action": "torque"}, 1)
    out = []
    for r in rows:
        pol = expert_from_params(core, front_params(r))
        pol.env_action = "torque"
        out.append(run_episodes(pol, seeds, env).summary())
    return out


def validation(model: str, runs: int) -> dict:
    """A training validation's two passes of ``model``, side by side and one after the other."""
    import torch

    from baselines.evaluate import run_blocks
    from baselines.policies import PolicyBlocks, SB3Policy, model_config
    from training.config import validation_env

    cfg = model_config(Path(model))
    env, seeds = validation_env(cfg), split_seeds("validation", 64)
    rec = {"model": model, "episodes": 64, "commit": code_commit(), "batch_s": [], "alone_s": []}
    for i in range(runs):
        pols = [SB3Policy(model, deterministic=d) for d in (True, False)]
        torch.manual_seed(0)
        t = time.perf_counter()
        both = run_blocks(PolicyBlocks(pols, len(seeds)), seeds, env, 2)
        rec["batch_s"].append(time.perf_counter() - t)
        torch.manual_seed(0)
        t = time.perf_counter()
        alone = [run_episodes(p, seeds, env) for p in pols]
        rec["alone_s"].append(time.perf_counter() - t)
        if [json.dumps(b.summary()) for b in both] != [json.dumps(a.summary()) for a in alone]:
            raise SystemExit("the side-by-side passes differ from the passes one after the other")
        print(
            f"run {i}: validation of {model} (deterministic + stochastic, 64 episodes): side by "
            f"side {rec['batch_s'][-1]:.1f} s, one after the other {rec['alone_s'][-1]:.1f} s "
            f"({rec['alone_s'][-1] / rec['batch_s'][-1]:.2f}×)",
            flush=True,
        )
    return rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="training/configs/default.yaml", help="training config")
    ap.add_argument("--law", default="control2", help="the front law timed (default: control2)")
    ap.add_argument("--episodes", type=int, default=50, help="test episodes (default: 50)")
    ap.add_argument("--runs", type=int, default=2, help="interleaved repeats (default: 2)")
    ap.add_argument("--json", default=None, help="append the record to this JSON file")
    ap.add_argument("--validation", metavar="MODEL", help="time a model folder's validation")
    args = ap.parse_args(argv)
    one_thread()
    if args.validation:
        rec = validation(args.validation, args.runs)
        _append(args.json, rec)
        return 0
    env = load_config(args.config)["env"]
    seeds = split_seeds("test", args.episodes)
    grid = {"laws": [args.law], "k_grid": K_GRID, "gain_grid": GAIN_GRID}
    analytic_front(env, seeds[:2], laws=[args.law], k_grid=(1.0,), gain_grid=(1.0,))  # warm-up
    rec = {"config": args.config, "law": args.law, "points": len(K_GRID) * len(GAIN_GRID),
           "episodes": args.episodes, "commit": code_commit(), "batch_s": [], "alone_s": []}  # fmt: skip
    for i in range(args.runs):
        t = time.perf_counter()
        rows = analytic_front(env, seeds, **grid)
        rec["batch_s"].append(time.perf_counter() - t)
        t = time.perf_counter()
        alone = point_by_point(env, seeds, rows)
        rec["alone_s"].append(time.perf_counter() - t)
        same = [json.dumps(a) == json.dumps({k: r[k] for k in a}) for a, r in zip(alone, rows)]
        if not all(same):
            raise SystemExit("the batched front differs from the points run alone")
        print(
            f"run {i}: {rec['points']} points × {args.episodes} episodes of {args.config} "
            f"({args.law}): one batch {rec['batch_s'][-1]:.1f} s, point by point "
            f"{rec['alone_s'][-1]:.1f} s ({rec['alone_s'][-1] / rec['batch_s'][-1]:.2f}×)",
            flush=True,
        )
    _append(args.json, rec)
    return 0


def _append(path: str | None, rec: dict) -> None:
    if path:
        p = Path(path)
        old = json.loads(p.read_text()) if p.is_file() else []
        p.write_text(json.dumps([*old, rec], indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
