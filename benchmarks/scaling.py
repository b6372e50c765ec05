"""control3 on one environment with many agents: time per agent-step and peak memory.

    python benchmarks/scaling.py                    # n in {8, 64, 512, 4096}, scenario `local`
    python benchmarks/scaling.py --scenario far     # the earlier generator, for comparison
    python benchmarks/scaling.py --n 64 4096 --numpy --json out.json

What is timed: ``Core.step_law`` (dt = 0.01, its step-size control, spec §7) over the first
``--window`` control periods from t = 0, repeated from the initial state until ``--seconds``
have passed (at least once), so every n is timed over the same stretch of its dynamics. (The
earlier script ran each n from t = 0 for a fixed wall time: n = 64 was then timed mostly at
rest, 150 s simulated, and n = 4096 in its first 0.03 s, which alone made a 60× difference in
RK4 evaluations per step.) Each n runs in its own subprocess, one thread (its own peak RSS).

Both scenarios: n two-link arms on a square grid with jitter ±0.2 per coordinate, a
grid-lattice communication graph (4 neighbours, connected), alternating boxes and disks about
(±0.5, ±0.5) (X_0 nonempty and bounded), control3 with k = 1, R = 2, r = 0.2.

- ``local`` (default): per-agent dynamics that do not depend on n. Spacing 1.65, near where a
  lattice edge's consensus pull ``a·d`` balances the barrier's push ``|∂V_ij/∂q_i|`` (d ≈ 1.66
  for R = 2, r = 0.2), so apart from the jitter the lattice starts at rest; the sets grow with
  the grid (box half-width and disk radius 1 inside the grid's outer ring and corners), so
  every agent starts within ≈ 1.7 of its own set whatever n. Each agent's lattice neighbours
  stay within R: the barrier and the step-size control are active throughout.
- ``far``: the earlier generator. Spacing 1, the fixed sets of the small case (boxes
  ``[-2, 2]²``, disks of radius 3): an agent of the n-grid starts up to ≈ 0.7 √n from its set,
  so the outer agents accelerate to speeds that grow with n (|q̇| ≈ 27 at n = 4096 against
  ≈ 9 at n = 64 after 0.2-0.3 s) into the crowd, and the step size the accuracy test needs falls
  with n: the physics gets harder with n, not the implementation.

Avoidance pairs come from a cell list (compiled core) or a k-d tree (numpy path,
``control.avoidance_pairs``); the step-size control's smallest pair distance from a k-d tree
(``metrics.min_pair_distance_tree``) from 128 agents on, when its displacement bound does not
decide.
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


def _grid(n: int, spacing: float, seed: int):
    import numpy as np

    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), -1).reshape(-1, 2)
    ij = ij[:n]
    q0 = (ij - (side - 1) / 2.0) * spacing + rng.uniform(-0.2, 0.2, (n, 2))
    index = {tuple(x): k for k, x in enumerate(ij.tolist())}
    edges = []
    for k, (a, b) in enumerate(ij.tolist()):
        for nb in ((a + 1, b), (a, b + 1)):
            if nb in index:
                edges.append((k, index[nb]))
    return q0, edges, 0.5 * (side - 1) * spacing


def _scenario(n: int, q0: Any, edges: list, half_box: float, radius: float, name: str):
    import numpy as np

    import setagg_env as sa

    shifts = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
    sets = [
        sa.sets.Box(shifts[i % 4] - half_box, shifts[i % 4] + half_box)
        if i % 2
        else sa.sets.Ball(shifts[i % 4], radius)
        for i in range(n)
    ]
    return sa.Scenario(
        sa.dynamics.TwoLinkArm(),
        sets,
        sa.graphs.from_edges(n, edges),
        q0,
        np.zeros((n, 2)),
        sa.control.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
        t_final=10.0,
        name=name,
    )


def local_grid_scenario(n: int, spacing: float = 1.65, seed: int = 0):
    """A valid control3 scenario with ``n`` agents whose per-agent dynamics do not depend on
    ``n`` (scenario ``local`` of the module docstring): lattice near force balance, each agent
    within ≈ 1.7 of its own set."""
    import numpy as np

    q0, edges, half = _grid(n, spacing, seed)
    half_box = max(half - 1.0, 1.5)
    radius = max(np.sqrt(2.0) * half - 1.0, 1.5 * np.sqrt(2.0))
    return _scenario(n, q0, edges, half_box, radius, f"local-grid-collision-{n}")


def grid_collision_scenario(n: int, spacing: float = 1.0, seed: int = 0):
    """The earlier generator (scenario ``far``): spacing 1 (jitter ±0.2 keeps every pair
    > 0.6 > r apart) and fixed sets, so agents start farther from their sets as ``n`` grows."""
    q0, edges, _ = _grid(n, spacing, seed)
    return _scenario(n, q0, edges, 2.0, 3.0, f"grid-collision-{n}")


SCENARIOS = {"local": local_grid_scenario, "far": grid_collision_scenario}


def child(spec: dict[str, Any]) -> dict[str, Any]:
    import numpy as np

    from setagg_env import metrics as mt

    n, seconds, window = spec["n"], spec["seconds"], spec["window"]
    base = peak_rss_mb()
    sc = SCENARIOS[spec["scenario"]](n)
    core = sc.core(backend="numpy" if spec.get("numpy") else "auto")
    law = sc.law
    barrier = (law.R, law.r)
    q0, qd0 = sc.q0[None].copy(), sc.qd0[None].copy()
    h = 0.01
    core.step_law(law, 0.0, q0, qd0, h, barrier)  # warm up (compile or load the cache)
    rk4 = core.rk4_law
    calls = [0]

    def counted(*a, **k):  # RK4 evaluations: the step-size control's cost apart from its count
        calls[0] += 1
        return rk4(*a, **k)

    core.rk4_law = counted
    steps, subs, runs = 0, 0, 0
    t0 = time.perf_counter()
    while True:  # the same window of the dynamics for every n, repeated to fill --seconds
        q, qd, t = q0, qd0, 0.0
        for _ in range(window):
            q, qd, ns = core.step_law(law, t, q, qd, h, barrier)
            t += h
            subs += ns
        steps += window
        runs += 1
        wall = time.perf_counter() - t0
        if wall >= seconds:
            break
    return {
        "name": "scaling-control3",
        "scenario": spec["scenario"],
        "path": "compiled" if core.compiled else "numpy",
        "n_agents": n,
        "num_envs": 1,
        "threads": 1,
        "window": window,
        "runs": runs,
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
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="local")
    ap.add_argument("--window", type=int, default=100, help="control periods timed from t = 0")
    ap.add_argument("--seconds", type=float, default=3.0, help="repeat the window this long")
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
            spec.update(scenario=args.scenario, window=args.window, numpy=numpy_path)
            rec = run_child(spec, script=Path(__file__), timeout=1200)
            recs.append(rec)
            print(f"  n={n} numpy={numpy_path}: {rec.get('us_per_agent_step', rec.get('error'))}")
    ok = [r for r in recs if "error" not in r]
    ref = {r["path"]: r for r in ok if r["n_agents"] == 64}
    print(
        f"\nscenario {args.scenario}, first {args.window} steps of dt = 0.01\n"
        f"{'path':<10}{'n':>6}{'us/agent-step':>15}{'x n=64':>8}{'substeps':>10}"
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
