"""control3 on one environment with many agents: time per agent-step and peak memory.

    python benchmarks/scaling.py                    # n in {8, 64, 512, 4096}
    python benchmarks/scaling.py --n 64 4096 --numpy --json out.json

The scenario generator places n two-link arms on a jittered square grid (spacing 1, jitter
±0.2, so every pair starts > 0.6 > r apart), gives them alternating boxes ``[-2, 2]²`` and disks
of radius 3 about (±0.5, ±0.5) (X_0 nonempty and bounded), a grid-lattice communication
graph (4 neighbours, connected) and control3 with k = 1, R = 2, r = 0.2. Steps are
``Core.step_law`` with dt = 0.01 and its step-size control. Avoidance pairs come from a cell
list (compiled core) or a k-d tree (numpy path, ``control.avoidance_pairs``), the nearest pair
of the step-size control from a k-d tree (``metrics.min_pair_distance_tree``) from 128 agents on.
Each n runs in its own subprocess (its own peak RSS).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from throughput import peak_rss_mb, run_child  # noqa: E402


def grid_collision_scenario(n: int, spacing: float = 1.0, seed: int = 0):
    """A valid control3 scenario with ``n`` agents (see the module docstring)."""
    import numpy as np

    import setagg_env as sa

    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    ij = ij[:n]
    q0 = (ij - (side - 1) / 2.0) * spacing + rng.uniform(-0.2, 0.2, (n, 2)) * spacing
    shifts = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
    sets = [
        sa.sets.Box(np.array([-2.0, -2.0]) + shifts[i % 4], np.array([2.0, 2.0]) + shifts[i % 4])
        if i % 2
        else sa.sets.Ball(shifts[i % 4], 3.0)
        for i in range(n)
    ]
    index = {tuple(x): k for k, x in enumerate(ij.tolist())}
    edges = []
    for k, (a, b) in enumerate(ij.tolist()):
        for nb in ((a + 1, b), (a, b + 1)):
            if nb in index:
                edges.append((k, index[nb]))
    return sa.Scenario(
        sa.dynamics.TwoLinkArm(),
        sets,
        sa.graphs.from_edges(n, edges),
        q0,
        np.zeros((n, 2)),
        sa.control.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
        t_final=10.0,
        name=f"grid-collision-{n}",
    )


def child(spec: dict[str, Any]) -> dict[str, Any]:
    import numpy as np

    n, seconds = spec["n"], spec["seconds"]
    base = peak_rss_mb()
    sc = grid_collision_scenario(n)
    core = sc.core()
    if spec.get("numpy"):
        core._fast = None
    law = sc.law
    q, qd = sc.q0[None].copy(), sc.qd0[None].copy()
    h = 0.01
    core.step_law(law, 0.0, q, qd, h, (law.R, law.r))  # warm up (compile or load the cache)
    rk4 = core.rk4_law
    calls = [0]

    def counted(*a, **k):  # RK4 evaluations: the step-size control's cost apart from its count
        calls[0] += 1
        return rk4(*a, **k)

    core.rk4_law = counted
    t, steps, subs = 0.0, 0, 0
    t0 = time.perf_counter()
    while True:
        q, qd, ns = core.step_law(law, t, q, qd, h, (law.R, law.r))
        t += h
        steps += 1
        subs += ns
        wall = time.perf_counter() - t0
        if (wall >= seconds and steps >= 3) or steps >= spec.get("max_steps", 10**9):
            break
    from setagg_env import metrics as mt

    return {
        "name": "scaling-control3",
        "path": "numpy" if core._fast is None else "compiled",
        "n_agents": n,
        "num_envs": 1,
        "threads": 1,
        "steps": steps,
        "substeps_per_step": subs / steps,
        "us_per_agent_step": 1e6 * wall / (steps * n),
        "rk4_per_step": calls[0] / steps,
        "us_per_agent_rk4": 1e6 * wall / (calls[0] * n),
        "agent_steps_per_s": steps * n / wall,
        "min_pair_dist": float(mt.min_pair_distance(q)[0]),
        "finite": bool(np.isfinite(q).all()),
        "peak_rss_mb": peak_rss_mb(),
        "rss_after_import_mb": base,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="*", default=[8, 64, 512, 4096])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--numpy", action="store_true", help="also the numpy path (no numba)")
    ap.add_argument("--json", metavar="PATH")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    recs = []
    for numpy_path in [False, True] if args.numpy else [False]:
        for n in args.n:
            spec = {"name": "scaling", "n": n, "seconds": args.seconds, "threads": 1}
            spec["numpy"] = numpy_path
            rec = run_child(spec, script=Path(__file__), timeout=1200)
            recs.append(rec)
            print(f"  n={n} numpy={numpy_path}: {rec.get('us_per_agent_step', rec.get('error'))}")
    ok = [r for r in recs if "error" not in r]
    ref = {r["path"]: r for r in ok if r["n_agents"] == 64}
    print(
        f"\n{'path':<10}{'n':>6}{'us/agent-step':>15}{'x n=64':>8}{'substeps':>10}"
        f"{'RK4/step':>10}{'us/agent-RK4':>14}{'x n=64':>8}{'steps':>7}{'RSS MB':>8}"
        f"{'(start)':>9}{'min dist':>10}"
    )
    for r in recs:
        if "error" in r:
            print(f"{'':<10}{r.get('n', ''):>6}  error: {r['error']}")
            continue
        base = ref.get(r["path"])
        x = r["us_per_agent_step"] / base["us_per_agent_step"] if base else float("nan")
        x4 = r["us_per_agent_rk4"] / base["us_per_agent_rk4"] if base else float("nan")
        print(
            f"{r['path']:<10}{r['n_agents']:>6}{r['us_per_agent_step']:>15.3f}{x:>8.2f}"
            f"{r['substeps_per_step']:>10.2f}{r['rk4_per_step']:>10.1f}"
            f"{r['us_per_agent_rk4']:>14.3f}{x4:>8.2f}{r['steps']:>7}{r['peak_rss_mb']:>8.0f}"
            f"{r['rss_after_import_mb']:>9.0f}{r['min_pair_dist']:>10.3f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
