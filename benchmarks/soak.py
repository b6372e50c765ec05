"""Soak test (issue 6): ~10^6 agent-steps of randomized episodes through the batched core.

Every registered scenario with ``randomize`` on (fixed-graph ones also with a random graph per
episode), under a random policy and the expert (the paper's law from observations), with
auto-reset. Reports NaNs in observations/rewards, collisions (expert, collision scenarios),
divergences, clipping, and memory growth (RSS and tracemalloc)::

    python benchmarks/soak.py --agent-steps 1000000 --seed 0
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # baselines/ lives at the root

import setagg_env as se  # noqa: E402
from baselines.policies import ExpertPolicy  # noqa: E402
from setagg_env.envs.batch import BatchCore, EnvConfig  # noqa: E402


def rss_mib() -> float:
    try:
        import psutil

        return psutil.Process().memory_info().rss / 2**20
    except ImportError:  # peak RSS (KiB on Linux)
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class _Holder:  # what ExpertPolicy unwraps: anything with .batch
    def __init__(self, batch: BatchCore) -> None:
        self.batch = batch


def configs() -> list[dict]:
    out = []
    for j, name in enumerate(se.list_scenarios()):
        sc = se.make_scenario(name)
        random_graph = "random_geometric" if j % 2 else "erdos_renyi"
        graphs = [None] + ([random_graph] if sc.graph.is_fixed else [])
        for g in graphs:
            rz = {"q0_range": 8.0, "qd0_range": 0.5, "set_shift": 2.0, "graph": g}
            if g == "random_geometric":
                rz["graph_param"] = 12.0
            for policy in ("random", "expert"):
                out.append({"scenario": name, "randomize": rz, "policy": policy, "graph": g or "-"})
    return out


def run(cfg: dict, agent_steps: int, num_envs: int, seed: int, bar: tqdm) -> dict:
    opts = {"scenario": cfg["scenario"], "randomize": cfg["randomize"], "max_cycles": 40}
    b = BatchCore(EnvConfig.from_options(**opts), num_envs=num_envs)
    b.reset(seeds=[seed * 100_003 + e for e in range(num_envs)])
    policy = ExpertPolicy(_Holder(b)) if cfg["policy"] == "expert" else None
    rng = np.random.default_rng(seed)
    per_step = num_envs * b.n
    steps = max(1, -(-agent_steps // per_step))
    obs = b.observe()
    s = dict(nan_obs=0, nan_rew=0, collided=0, diverged=0, clipped=0, episodes=0)
    s["min_pair_r"] = np.inf
    for _ in range(steps):
        if policy is None:
            act = rng.uniform(-1.5, 1.5, (num_envs, b.n, b.m))
        else:
            act = policy.act_batch(obs)
        obs, rew, term, trunc, info = b.step(act)
        s["nan_obs"] += int((~np.isfinite(obs)).any(-1).sum())
        s["nan_rew"] += int((~np.isfinite(rew)).sum())
        s["collided"] += int(info["collided"].sum())
        s["diverged"] += int(info["diverged"].sum())
        s["clipped"] += int(info["clipped"].sum())
        if b.r is not None:
            s["min_pair_r"] = min(s["min_pair_r"], float(info["min_pair_dist"].min()) / b.r)
        done = term | trunc
        if done.any():
            idx = np.flatnonzero(done)
            s["episodes"] += len(idx)
            b.reset(idx)
            obs[idx] = b.observe()[idx]
        bar.update(per_step)
    s["agent_steps"] = steps * per_step
    return s


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--agent-steps", type=int, default=1_000_000, help="total agent-steps (all configs)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=64)
    args = p.parse_args(argv)
    if args.agent_steps < 1 or args.num_envs < 1:
        p.error("--agent-steps and --num-envs must be >= 1")
    warnings.simplefilter("ignore", UserWarning)  # theorem warnings of the registered scenarios
    cfgs = configs()
    per_cfg = args.agent_steps // len(cfgs)
    tracemalloc.start()
    rss0, t0 = rss_mib(), time.time()
    rows = []
    with tqdm(total=per_cfg * len(cfgs), unit="agent-step", unit_scale=True, desc="soak") as bar:
        for i, cfg in enumerate(cfgs):
            tm0 = tracemalloc.get_traced_memory()[0]
            r0 = rss_mib()
            s = run(cfg, per_cfg, args.num_envs, args.seed + i, bar)
            s["rss_growth_mib"] = rss_mib() - r0
            s["traced_growth_kib"] = (tracemalloc.get_traced_memory()[0] - tm0) / 1024
            rows.append({**cfg, **s})
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    wall, rss1 = time.time() - t0, rss_mib()

    head = (
        f"{'scenario':20s} {'graph':16s} {'policy':7s} {'agent-steps':>11s} {'episodes':>8s} "
        f"{'NaN obs':>7s} {'NaN rew':>7s} {'collided':>8s} {'min d/r':>7s} {'diverged':>8s} "
        f"{'clipped':>8s} {'dRSS MiB':>8s} {'dTraced KiB':>11s}"
    )
    print("\n" + head + "\n" + "-" * len(head))
    for r in rows:
        md = "-" if not np.isfinite(r["min_pair_r"]) else f"{r['min_pair_r']:.3f}"
        print(
            f"{r['scenario']:20s} {r['graph']:16s} {r['policy']:7s} {r['agent_steps']:11d} "
            f"{r['episodes']:8d} {r['nan_obs']:7d} {r['nan_rew']:7d} {r['collided']:8d} {md:>7s} "
            f"{r['diverged']:8d} {r['clipped']:8d} {r['rss_growth_mib']:8.2f} {r['traced_growth_kib']:11.1f}"
        )
    tot = {
        k: sum(r[k] for r in rows)
        for k in ("agent_steps", "episodes", "nan_obs", "nan_rew", "diverged")
    }
    exp_col = sum(r["collided"] for r in rows if r["policy"] == "expert")
    print("-" * len(head))
    print(
        f"total: {tot['agent_steps']} agent-steps, {tot['episodes']} episodes, NaN obs {tot['nan_obs']}, "
        f"NaN rewards {tot['nan_rew']}, expert collisions (agent-steps) {exp_col}, divergences "
        f"(env-steps x agents) {tot['diverged']}"
    )
    print(
        f"memory: RSS {rss0:.1f} -> {rss1:.1f} MiB ({rss1 - rss0:+.1f}), tracemalloc peak "
        f"{peak / 2**20:.1f} MiB; wall {wall:.0f} s (machine shared: not a speed measurement)"
    )
    bad = tot["nan_obs"] + tot["nan_rew"]
    print(
        ("no NaNs" if bad == 0 else "NaNs FOUND")
        + (f"; the expert collided ({exp_col} agent-steps)" if exp_col else "; no expert collision")
    )
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
