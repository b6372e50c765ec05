"""Benchmark-sized evaluation of the safety filter (issue 13; docs/safety.md): the README tables.

For each collision scenario (randomized starts, seeds 0..episodes-1) and each configuration
(env defaults: dt 0.05, 5 substeps, τ_max 20; the collision training config: dt 0.02,
2 substeps, τ_max 50, q0_range 6), it runs the zero, random, ramming and control3 proposals
through the env's action pipeline with ``safety_filter=True``, and control3 without it for
contrast, and (``--learned``) an SB3 model with and without the filter (``BatchCore.step``: the env's own integrator and swept collision detection). Also
Lemma B on a grid, the filtered step's cost for E = 1, 64, 1024, and (a separate mode) the same
starts under the continuous control3 of ``sa.simulate``.

    python benchmarks/safety_eval.py                       # 200 episodes, 20 s each (~9 min)
    python benchmarks/safety_eval.py --timing-only --timing-reps 50     # rerun the cost table
    python benchmarks/safety_eval.py --versus-simulate 10  # vs sa.simulate (~3 min)
    python benchmarks/safety_eval.py --episodes 20 --seconds 5 --out /tmp/s   # quick
    python benchmarks/safety_eval.py --learned docs/results/models/collision-star  # + a learned row

Writes ``results.json`` and ``tables.md`` to ``--out`` (default ``docs/results/safety``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from setagg_env.envs import safety
from setagg_env.envs.batch import BatchCore
from setagg_env.formatting import fmt

SCENARIOS = ("collision-star", "collision-complete", "collision-switching")
CONFIGS: dict[str, dict[str, Any]] = {
    "defaults": {"dt": 0.05, "substeps": 5, "tau_max": 20.0, "randomize": True},
    "training": {"dt": 0.02, "substeps": 2, "tau_max": 50.0, "randomize": {"q0_range": 6.0}},
}


def make_filter(b: BatchCore, option: Any = True) -> safety.SafetyFilter:
    """The filter for a core's configuration (what the env option builds)."""
    return safety.make_safety_filter(
        option, model=b.model, tau_max=b.tau_max, dt=b.dt, substeps=b.substeps, R=b.R, r=b.r
    )


def ram(b: BatchCore) -> np.ndarray:
    """Each agent pushed toward its nearest neighbour at full torque (max-norm τ_max)."""
    dq = b.q[:, None, :, :] - b.q[:, :, None, :]  # [e, i, j] = q_j - q_i
    d = np.linalg.norm(dq, axis=-1)
    d[:, np.arange(b.n), np.arange(b.n)] = np.inf
    j = d.argmin(-1)
    u = np.take_along_axis(dq, j[..., None, None], axis=2)[:, :, 0, :]
    return b.tau_max * u / np.abs(u).max(-1, keepdims=True).clip(1e-12)


def law(b: BatchCore) -> np.ndarray:
    """control3's torque (the expert), clipped to the box."""
    tau = b.law(b.q, b.qd, b.offset(b.q), b.adjacency(), b.model)
    return np.clip(np.nan_to_num(tau, nan=0.0), -b.tau_max, b.tau_max)


def proposer(
    name: str, rng: np.random.Generator, learned: Any = None
) -> Callable[[BatchCore, Any], np.ndarray]:
    """``(core, obs) -> action`` in the core's action space: the torque proposers divided by
    τ_max; ``learned`` is a loaded policy (``--learned``; it acts in its own action space)."""
    if name == "zero":
        return lambda b, obs: np.zeros_like(b.q)
    if name == "random":
        return lambda b, obs: rng.uniform(-1.0, 1.0, b.q.shape)
    if name == "ram":
        return lambda b, obs: ram(b) / b.tau_max
    if name == "control3":
        return lambda b, obs: law(b) / b.tau_max
    if name == "learned" and learned is not None:
        return lambda b, obs: learned.act_batch(obs)
    raise ValueError(f"unknown proposer {name!r} (learned needs --learned MODEL_FOLDER)")


def load_learned(path: str) -> Any:
    """The ``--learned`` SB3 model folder as a policy (``env_action``: its action space)."""
    from baselines.evaluate import make_policy

    pol = make_policy(path, {"scenario": "collision-star"})
    pol.reset(0)
    return pol


def rollout(
    scenario: str,
    config: dict[str, Any],
    seeds: list[int],
    steps: int,
    policy: str,
    filtered: bool,
    option: Any = True,
    learned: Any = None,
) -> dict[str, Any]:
    """Run ``len(seeds)`` episodes of ``steps`` control periods in one batch through the env's
    action pipeline (``safety_filter=option`` when ``filtered``; the proposal handed over raw, the
    pipeline clips and flags it); per-episode metrics (collided agent-steps, closest swept pair,
    final max ‖q_i‖_X0, time to ε, energy Σ‖τ‖²dt of the applied torque) and filter counters."""
    act = {"action": learned.env_action} if policy == "learned" else {}
    b = BatchCore(
        num_envs=len(seeds), scenario=scenario, safety_filter=option if filtered else False,
        **config, **act,
    )  # fmt: skip
    b.reset(seeds=list(seeds))
    rng = np.random.default_rng(12345)
    prop = proposer(policy, rng, learned)
    obs = b.observe()
    E, n = b.num_envs, b.n
    collided = np.zeros(E, dtype=np.int64)
    closest = np.full(E, np.inf)
    energy = np.zeros(E)
    t_eps = np.full(E, np.nan)
    active = infeasible = 0
    max_corr = 0.0
    admissible0 = bool(b.reset_info()["filter_admissible"].all()) if filtered else None
    for k in range(steps):
        obs, _, term, _, info = b.step(prop(b, obs))
        tau = info["tau"]
        energy += (tau**2).sum((-1, -2)) * b.dt
        if filtered:
            active += int(info["filter_active"].sum())
            infeasible += int(info["filter_infeasible"].sum())
            max_corr = max(max_corr, float(info["filter_correction"].max()))
        collided += info["collided"].sum(-1)
        closest = np.minimum(closest, info["swept_min_pair_dist"].min(-1))
        reached = info["dist_to_x0"].max(-1) <= b.eps
        t_eps = np.where(np.isnan(t_eps) & reached, (k + 1) * b.dt, t_eps)
        if term.any():
            break
    d_final = b.dist_to_x0(b.q).max(-1)
    return {
        "scenario": scenario, "policy": policy, "filtered": filtered, "episodes": E,
        "steps": steps, "dt": b.dt, "tau_max": b.tau_max,
        "episodes_with_collision": int((collided > 0).sum()),
        "collided_agent_steps": int(collided.sum()),
        "closest_swept_pair": float(closest.min()),
        "final_max_dist_x0_median": float(np.median(d_final)),
        "time_to_eps_median": float(np.nanmedian(t_eps)) if np.isfinite(t_eps).any() else None,
        "reached_eps": int(np.isfinite(t_eps).sum()),
        "energy_median": float(np.median(energy)),
        "filter_active_frac": active / (E * n * steps) if filtered else None,
        "infeasible_agent_steps": infeasible if filtered else None,
        "max_correction": max_corr if filtered else None,
        "admissible_at_reset": admissible0,
        "final_max_speed": float(np.linalg.norm(b.qd, axis=-1).max()),
    }  # fmt: skip


def lemma_grid(config: dict[str, Any]) -> dict[str, float]:
    """Lemma B on a grid of (q_y, speed, direction): its smallest slack (≥ 0: holds there)."""
    b = BatchCore(num_envs=1, scenario="collision-star", **config)
    f = make_filter(b)
    qy = np.linspace(0, 2 * np.pi, 181)[:-1]
    sp = np.concatenate([np.geomspace(1e-6, 0.01, 10), np.linspace(0.01, f.p.v_max, 120)])
    ang = np.linspace(0, 2 * np.pi, 73)[:-1]
    Q, S, T = np.meshgrid(qy, sp, ang, indexing="ij")
    q = np.stack([np.zeros(Q.size), Q.ravel()], -1)[None]
    v = np.stack([S.ravel() * np.cos(T.ravel()), S.ravel() * np.sin(T.ravel())], -1)[None]
    sl = f.braking_lemma_slack(q, v)[0]
    rel = sl / f.rho(S.ravel())
    return {
        **f.constants(), "lemma_grid_points": int(sl.size), "lemma_min_slack": float(sl.min()),
        "lemma_min_relative_slack": float(rel.min()), "lemma_violations": int((sl < 0).sum()),
    }  # fmt: skip


def timing(E: int, reps: int, policy: str = "random") -> dict[str, Any]:
    """Seconds per env step (``BatchCore.step``, env defaults, collision-star, ``policy``'s
    proposals) with ``safety_filter`` off and on, interleaved, each the median of ``reps`` timed
    steps after a warm-up."""
    cores = [
        BatchCore(num_envs=E, scenario="collision-star", randomize=True, safety_filter=f)
        for f in (False, True)
    ]
    prop = proposer(policy, np.random.default_rng(0))
    for b in cores:
        b.reset(seeds=list(range(E)))
        for _ in range(3):
            b.step(prop(b, None))
    times: list[list[float]] = [[], []]
    cpu: list[list[float]] = [[], []]
    for _ in range(reps):
        for k, b in enumerate(cores):
            a = prop(b, None)
            t0, c0 = time.perf_counter(), time.process_time()
            b.step(a)
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    off, on = float(np.median(times[0])), float(np.median(times[1]))
    c_off, c_on = float(np.median(cpu[0])), float(np.median(cpu[1]))
    return {
        "E": E, "policy": policy, "step_s": off, "filtered_step_s": on, "factor": on / off,
        "cpu_step_s": c_off, "cpu_filtered_step_s": c_on, "cpu_factor": c_on / c_off,
    }  # fmt: skip


def tables(res: dict[str, Any]) -> str:
    out = []
    for cname, rows in res["episodes"].items():
        c = CONFIGS[cname]
        out.append(
            f"\n### {cname}: dt {c['dt']}, substeps {c['substeps']}, τ_max {c['tau_max']}, "
            f"randomize {c['randomize']}\n"
        )
        out.append(
            "| scenario | proposal | filter | episodes with a collision | collided agent-steps "
            "| closest swept pair | final max ‖q‖_X0 (median) | time to ε (median, reached) "
            "| energy Σ‖τ‖²dt (median) | filter active | infeasible agent-steps |"
        )
        out.append("|" + "---|" * 11)
        for r in rows:
            tte = "–" if r["time_to_eps_median"] is None else f"{r['time_to_eps_median']:.3g} s"
            out.append(
                f"| {r['scenario']} | {r['policy']} | {'on' if r['filtered'] else 'off'} "
                f"| {r['episodes_with_collision']}/{r['episodes']} | {r['collided_agent_steps']} "
                f"| {r['closest_swept_pair']:.4f} | {r['final_max_dist_x0_median']:.3g} "
                f"| {tte} ({r['reached_eps']}/{r['episodes']}) | {r['energy_median']:.4g} "
                f"| {fmt(r['filter_active_frac'])} | {fmt(r['infeasible_agent_steps'])} |"
            )
    out.append(
        "\n### Lemma B on a grid (the proof on the continuum: docs/safety.md §3) and the constants\n"
    )
    out.append("| config | " + " | ".join(next(iter(res["lemma"].values()))) + " |")
    out.append("|" + "---|" * (1 + len(next(iter(res["lemma"].values())))))
    for cname, lm in res["lemma"].items():
        out.append(f"| {cname} | " + " | ".join(fmt(v) for v in lm.values()) + " |")
    if res.get("timing"):
        out.append("\n### Cost per env step (BatchCore.step, collision-star, env defaults)\n")
        out.append(
            "| E | proposals | step, filter off (s) | step, filter on (s) | on / off "
            "| CPU s, off | CPU s, on | on / off (CPU) |"
        )
        out.append("|---|---|---|---|---|---|---|---|")
        for t in res["timing"]:
            out.append(
                f"| {t['E']} | {t['policy']} | {t['step_s']:.3g} | {t['filtered_step_s']:.3g} "
                f"| {t['factor']:.2f}× | {t.get('cpu_step_s', float('nan')):.3g} "
                f"| {t.get('cpu_filtered_step_s', float('nan')):.3g} "
                f"| {t.get('cpu_factor', float('nan')):.2f}× |"
            )
    return "\n".join(out) + "\n"


def versus_simulate(scenario: str, seeds: list[int], seconds: float) -> dict[str, Any]:
    """The same randomized starts (env defaults) under the continuous control3 of
    ``sa.simulate`` (RK4 dt 0.01 with its step-size control, torque unbounded) and under the
    env's filtered and unfiltered expert: final max ‖q_i‖_X0, closest pair (sa.simulate: at the
    recorded states every 0.05 s; the env: swept), energy ∫‖τ‖²dt (medians)."""
    import dataclasses

    import setagg_env as sa

    b = BatchCore(num_envs=len(seeds), scenario=scenario, randomize=True)
    b.reset(seeds=list(seeds))
    assert not b.shift.any(), "the starts must not shift the sets (randomize.set_shift = 0)"
    d_fin, close, energy = [], [], []
    for e in range(len(seeds)):
        sc = dataclasses.replace(b.scenario, q0=b.q[e].copy(), qd0=b.qd[e].copy())
        ro = sa.simulate(sc, t_final=seconds, dt=0.01, record_dt=0.05)
        d = np.linalg.norm(ro.q[:, :, None] - ro.q[:, None], axis=-1)
        d[:, np.arange(b.n), np.arange(b.n)] = np.inf
        close.append(float(d.min()))
        d_fin.append(float(b.dist_to_x0(np.broadcast_to(ro.q[-1], b.q.shape))[e].max()))
        energy.append(float(((ro.tau[:-1] ** 2).sum((-1, -2)) * np.diff(ro.t)).sum()))
    steps = int(round(seconds / b.dt))
    on = rollout(scenario, CONFIGS["defaults"], seeds, steps, "control3", True)
    off = rollout(scenario, CONFIGS["defaults"], seeds, steps, "control3", False)
    return {
        "scenario": scenario, "episodes": len(seeds), "seconds": seconds,
        "simulate": {"final_max_dist_x0_median": float(np.median(d_fin)),
                     "closest_pair": float(min(close)), "energy_median": float(np.median(energy))},
        "filtered": on, "unfiltered": off,
    }  # fmt: skip


def versus_table(rows: list[dict[str, Any]]) -> str:
    out = [
        "| scenario | episodes | run | final max ‖q‖_X0 (median) | closest pair "
        "| energy (median) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        s, on, off = r["simulate"], r["filtered"], r["unfiltered"]
        k = f"| {r['scenario']} | {r['episodes']} "
        out.append(
            k + f"| sa.simulate control3 (continuous) | {s['final_max_dist_x0_median']:.3g} "
            f"| {s['closest_pair']:.4f} | {s['energy_median']:.4g} |"
        )
        for name, x in (("env expert + filter", on), ("env expert, no filter", off)):
            out.append(
                k + f"| {name} | {x['final_max_dist_x0_median']:.3g} "
                f"| {x['closest_swept_pair']:.4f} | {x['energy_median']:.4g} |"
            )
    return "\n".join(out) + "\n"


def episodes(a: argparse.Namespace, res: dict[str, Any], out: Path, learned: Any = None) -> None:
    """Lemma B's grid and every (config, scenario, proposal, filter) row into ``res``; the JSON is
    rewritten after each row (a long run can be read while it goes)."""
    for cname in a.configs:
        c = CONFIGS[cname]
        res["lemma"][cname] = lemma_grid(c)
        print(f"[lemma] {cname}: {res['lemma'][cname]}", flush=True)
        steps = int(round(a.seconds / c["dt"]))
        rows = res["episodes"][cname] = []
        for sc in a.scenarios:
            runs = [(p, True) for p in a.policies] + [("control3", False)]
            runs += [("learned", False)] if a.learned else []
            for pol, filt in runs:
                t0 = time.perf_counter()
                r = rollout(sc, c, list(range(a.episodes)), steps, pol, filt, learned=learned)
                r["wall_s"] = time.perf_counter() - t0
                rows.append(r)
                print(
                    f"[{cname}] {sc} {pol} filter={'on' if filt else 'off'}: "
                    f"{r['episodes_with_collision']}/{r['episodes']} episodes collided, closest "
                    f"{r['closest_swept_pair']:.4f}, "
                    f"final max d0 {r['final_max_dist_x0_median']:.3g}"
                    f", infeasible {r['infeasible_agent_steps']}, {r['wall_s']:.1f} s",
                    flush=True,
                )
                (out / "results.json").write_text(json.dumps(res, indent=1))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seconds", type=float, default=20.0, help="episode length (simulated)")
    ap.add_argument("--configs", nargs="*", default=list(CONFIGS))
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--policies", nargs="*", default=["zero", "random", "ram", "control3"])
    ap.add_argument(
        "--learned", default=None, metavar="MODEL",
        help="an SB3 model folder: adds its rows (filter on and off) to every scenario",
    )  # fmt: skip
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--timing-reps", type=int, default=20)
    ap.add_argument("--out", default="docs/results/safety")
    ap.add_argument(
        "--versus-simulate", type=int, default=0, metavar="N",
        help="only compare N starts per scenario with sa.simulate's continuous control3",
    )  # fmt: skip
    ap.add_argument(
        "--timing-only", action="store_true",
        help="rerun only the cost table into the existing results.json / tables.md",
    )  # fmt: skip
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    learned = load_learned(a.learned) if a.learned else None
    if a.learned:
        a.policies = [*a.policies, "learned"]
    if a.timing_only:
        res = json.loads((out / "results.json").read_text())
        res["timing"] = [
            timing(E, a.timing_reps, pol) for pol in ("random", "control3") for E in (1, 64, 1024)
        ]
        res["timing_args"] = {"timing_reps": a.timing_reps}
        (out / "results.json").write_text(json.dumps(res, indent=1))
        (out / "tables.md").write_text(tables(res))
        print(tables(res).split("### Cost")[-1])
        return
    if a.versus_simulate:
        rows = []
        for sc in a.scenarios:
            rows.append(versus_simulate(sc, list(range(a.versus_simulate)), a.seconds))
            print(f"[versus] {sc}: {rows[-1]['simulate']}", flush=True)
        (out / "versus_simulate.json").write_text(json.dumps(rows, indent=1))
        (out / "versus_simulate.md").write_text(versus_table(rows))
        print(versus_table(rows))
        return
    res: dict[str, Any] = {"args": vars(a), "episodes": {}, "lemma": {}, "timing": []}
    t_all = time.perf_counter()
    episodes(a, res, out, learned)
    if not a.no_timing:
        for pol in ("random", "control3"):
            for E in (1, 64, 1024):
                res["timing"].append(timing(E, a.timing_reps, pol))
                print(f"[timing] {res['timing'][-1]}", flush=True)
    res["wall_s"] = time.perf_counter() - t_all
    (out / "results.json").write_text(json.dumps(res, indent=1))
    (out / "tables.md").write_text(tables(res))
    print(tables(res))
    print(f"total {res['wall_s']:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
