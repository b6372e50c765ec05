"""What gains a policy in a ``"gains"`` action space applies, against each agent's own error.

Rolls the policy out on seeded validation episodes and bins every agent-step by the agent's
error ``e_i = max(‖q_i − P_Xi(q_i)‖, max over current neighbours ‖q_i − q_j‖)`` (the error of
:class:`~setagg_env.model.control.GainSchedule`), printing the median damping ``k_i`` and
position gain ``g_i`` per bin: a learned schedule shows gains that move with the error, a
constant-gain law one row of the same numbers. Run::

    python -m training.gain_profile --config training/configs/default.yaml \
        --policy docs/results/models/fixed-wide-sigma --episodes 16

``--timeline`` prints instead, for any policy, the share of its energy spent by t and the
median largest distance to X₀ and pair spread at t.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from baselines.evaluate import make_core, make_policy, policy_env_options, split_seeds
from setagg_env._validate import positive_int

BINS = (0.0, 0.01, 0.05, 0.1, 0.3, 1.0, 3.0, 10.0, np.inf)


def gain_profile(
    spec: str, env_options: dict[str, Any], episodes: int = 16, steps: int | None = None
) -> list[dict[str, float]]:
    """Per error bin: ``{"lo", "hi", "share", "k", "position_gain"}`` (medians over the
    agent-steps in the bin) of ``spec`` acting in its own gains space on ``episodes`` validation
    seeds for ``steps`` control periods (default the episode)."""
    positive_int("episodes", episodes)
    pol = make_policy(spec, env_options)
    opts = policy_env_options(pol, env_options)
    seeds = split_seeds("validation", episodes)
    b = make_core(opts, num_envs=len(seeds))
    amap = b.pipeline.action_map
    if amap.name != "gains":
        raise ValueError(
            f"policy {spec!r} acts in the {amap.name!r} space: a gain profile needs a 'gains' "
            "space (a model trained with action: gains, or --option action=...)"
        )
    b.reset(seeds=seeds)
    pol.reset(seeds[0])
    obs = b.observe()
    es, ks, gs = [], [], []
    for _ in range(steps or b.max_cycles):
        f = b.layout.decode(obs)
        e = b.layout.schedule_error(f)
        a = pol.act_batch(obs)
        k, g = amap.gains(a, *amap.base_gains(b.action_context()))
        es.append(e.ravel())
        ks.append(np.broadcast_to(k, e.shape + (1,)).ravel())
        gs.append(np.broadcast_to(g, e.shape + (1,)).ravel())
        obs, *_ = b.step(a)
    e, k, g = np.concatenate(es), np.concatenate(ks), np.concatenate(gs)
    rows = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        m = (e >= lo) & (e < hi)
        if m.any():
            rows.append({"lo": lo, "hi": hi, "share": float(m.mean()),
                         "k": float(np.median(k[m])), "position_gain": float(np.median(g[m]))})  # fmt: skip
    return rows


def timeline(
    spec: str, env_options: dict[str, Any], episodes: int = 16, times=(0.5, 1, 2, 5, 10, 20, 40)
) -> list[dict[str, float]]:
    """Where a policy (any: analytic laws in the torque space) spends its energy and when it
    closes each error, on ``episodes`` validation seeds: per time ``t`` the share of the
    episode's energy spent by ``t`` (mean over episodes), the median of the largest distance to
    X₀ and of the largest pair spread (times beyond the episode are left out)."""
    from setagg_env.model import metrics as mt

    positive_int("episodes", episodes)
    pol = make_policy(spec, env_options)
    seeds = split_seeds("validation", episodes)
    b = make_core(policy_env_options(pol, env_options), num_envs=len(seeds))
    b.reset(seeds=seeds)
    pol.reset(seeds[0])
    obs = b.observe()
    cum, d0, spread = [], [], []
    energy = np.zeros(len(seeds))
    for _ in range(b.max_cycles):
        obs, _, _, _, info = b.step(pol.act_batch(obs))
        energy = energy + (info["tau"] ** 2).sum((-1, -2)) * b.dt
        cum.append(energy)
        d0.append(info["dist_to_x0"].max(-1))
        spread.append(mt.max_pair_distance(b.q))
    total = np.maximum(cum[-1], 1e-300)
    rows = []
    for t in times:
        i = int(round(t / b.dt)) - 1
        if 0 <= i < len(cum):
            rows.append({"t": float(t), "energy_share": float(np.mean(cum[i] / total)),
                         "dist_x0": float(np.median(d0[i])), "spread": float(np.median(spread[i]))})  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    from training.config import load_config

    ap = argparse.ArgumentParser(
        prog="python -m training.gain_profile", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--config", default=None, help="training config whose env options to use")
    ap.add_argument(
        "--policy", required=True, action="append", help="policy spec or model folder (repeatable)"
    )
    ap.add_argument("--episodes", type=int, default=16, help="validation episodes (default: 16)")
    ap.add_argument(
        "--steps", type=int, default=None, help="control periods (default: the episode)"
    )
    ap.add_argument(
        "--timeline",
        action="store_true",
        help="instead: the energy share spent and the errors over time (any policy)",
    )
    args = ap.parse_args(argv)
    env = load_config(args.config)["env"]
    if args.timeline:
        for spec in args.policy:
            print(f"{spec} ({args.episodes} validation episodes)")
            print("| t [s] | energy spent by t | median max ‖q_i‖_X0 | median max pair spread |")
            print("|---|---|---|---|")
            for r in timeline(spec, env, args.episodes):
                print(
                    f"| {r['t']:g} | {r['energy_share']:.2f} | {r['dist_x0']:.3g} | "
                    f"{r['spread']:.3g} |"
                )
            print()
        return 0
    for spec in args.policy:
        print(f"{spec} ({args.episodes} validation episodes)")
        print("| error e_i | share of agent-steps | median k_i | median g_i |")
        print("|---|---|---|---|")
        for r in gain_profile(spec, env, args.episodes, args.steps):
            print(
                f"| [{r['lo']:g}, {r['hi']:g}) | {r['share']:.3f} | {r['k']:.2f} | {r['position_gain']:.2f} |"
            )
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
