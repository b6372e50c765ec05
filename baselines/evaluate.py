"""Evaluate policies side by side on the same seeded episodes.

``python -m baselines.evaluate --scenario fixed --randomize --policy expert --policy zero
--policy random --policy runs/X/model.zip --episodes 50 --seed 0 --out DIR``

All episodes of one policy run at once in a :class:`~setagg_env.envs.batch.BatchCore` with one env
per episode, seeded with the same seeds for every policy. Metrics (per episode, then mean):
success (at the end every agent within ε of X_0, pair spread below ε — dropped for
collision-avoiding laws, whose agents must stay r apart — and no collision during the episode), final distance to X_0 (mean and 95th percentile), time to ε (first time from
which success holds to the end), collisions and the smallest swept pair distance (over the substep segments), control energy
∫‖τ‖² dt (summed over agents), and return (mean over agents).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from setagg_env import metrics as mt
from setagg_env.envs.batch import BatchCore, EnvConfig
from setagg_env.formatting import fmt, json_clean

from .policies import (
    ExpertGrid,
    ExpertPolicy,
    Policy,
    RandomPolicy,
    SB3Policy,
    ZeroPolicy,
    expert_from_params,
    parse_policy_spec,
)

#: Disjoint seed ranges: training episodes, validation (checkpoint selection), test (reported).
SEED_SPLITS = {"train": 0, "validation": 1_000_000, "test": 2_000_000}


def split_seeds(split: str, episodes: int, offset: int = 0) -> list[int]:
    """``episodes`` seeds of ``split`` (``train``/``validation``/``test``), never overlapping."""
    if split not in SEED_SPLITS:
        raise ValueError(f"split must be one of {list(SEED_SPLITS)}, got {split!r}")
    if offset < 0 or offset + episodes > 1_000_000:
        raise ValueError(
            f"offset + episodes must stay within one split (1e6 seeds), got {offset}+{episodes}"
        )
    base = SEED_SPLITS[split] + offset
    return list(range(base, base + episodes))


@dataclass
class EpisodeBatch:
    """Per-episode results of one policy ``(episodes,)`` plus one recorded trajectory."""

    success: np.ndarray
    final_dist: np.ndarray
    time_to_eps: np.ndarray
    collisions: np.ndarray
    min_pair: np.ndarray
    energy: np.ndarray
    ret: np.ndarray
    diverged: np.ndarray
    clipped_frac: np.ndarray
    filter_active_frac: np.ndarray  # NaN where the env has no safety filter
    filter_infeasible: np.ndarray  # agent-steps where no certified action existed (backup applied)
    traj: np.ndarray  # (T, n, m) of episode 0
    t: np.ndarray
    shift0: np.ndarray  # episode 0's translation of the sets (m,)

    def summary(self) -> dict[str, float]:
        tt = self.time_to_eps[np.isfinite(self.time_to_eps)]
        return {
            "success_rate": float(self.success.mean()),
            "final_dist_mean": float(self.final_dist.mean()),
            "final_dist_p95": float(np.percentile(self.final_dist, 95)),
            "time_to_eps_mean": float(tt.mean()) if tt.size else float("nan"),
            "collisions_mean": float(self.collisions.mean()),
            "min_pair_dist": float(self.min_pair.min()),
            "energy_mean": float(self.energy.mean()),
            "return_mean": float(self.ret.mean()),
            "diverged_rate": float(self.diverged.mean()),
            "clipped_frac": float(self.clipped_frac.mean()),
            "filter_active_frac": float(self.filter_active_frac.mean()),
            "filter_infeasible": float(self.filter_infeasible.sum()),
        }


def make_core(env_options: dict[str, Any], num_envs: int = 1) -> BatchCore:
    """A :class:`BatchCore` for ``env_options`` (the ``action=`` option included)."""
    return BatchCore(EnvConfig.from_options(**dict(env_options)), num_envs=num_envs)


def policy_env_options(policy: Policy, env_options: dict[str, Any]) -> dict[str, Any]:
    """The env options a policy runs under: its own ``env_action`` (analytic laws act in the
    torque space, a learned model in the space it was trained in) over ``env_options``."""
    act = getattr(policy, "env_action", None)
    if act is None:
        return env_options
    return {**env_options, "action": act}


def run_episodes(policy: Policy, seeds: list[int], env_options: dict[str, Any]) -> EpisodeBatch:
    """Roll ``policy`` out on one env per seed, all at once; each episode runs to its horizon.
    Energy is ``Σ_t Σ_i ‖τ_i‖² dt`` of the applied (clipped) torque."""
    return run_blocks(policy, seeds, env_options, 1)[0]


#: envs per batch of :func:`run_many` (policies or grid points × seeds side by side)
FRONT_BATCH_ENVS = 2048


def run_many(
    policies: list[Policy], seeds: list[int], env_options: dict[str, Any], progress: bool = False
) -> list[EpisodeBatch]:
    """:func:`run_episodes` of each policy on the same ``seeds``, those that run under the same
    env options (:func:`policy_env_options`: one action space) side by side in one env batch
    of up to :data:`FRONT_BATCH_ENVS` envs — experts of one law that differ in k and position
    gain as an :class:`~baselines.policies.ExpertGrid` (one law evaluation per step), others as
    :class:`~baselines.policies.PolicyBlocks`; each result exactly the policy's run alone, in
    the order given; ``progress``: a bar over each batch's env steps."""
    from .policies import PolicyBlocks

    groups: dict[tuple[str, str | None, int], list[int]] = {}
    seen: dict[int, int] = {}
    for i, p in enumerate(policies):
        key = json.dumps(policy_env_options(p, env_options), sort_keys=True, default=str)
        seen[id(p)] = seen.get(id(p), -1) + 1  # one policy given twice: a batch per time
        groups.setdefault((key, ExpertGrid.key(p), seen[id(p)]), []).append(i)
    out: list[EpisodeBatch | None] = [None] * len(policies)
    per_batch = max(1, FRONT_BATCH_ENVS // len(seeds))
    for (_, grid_key, _), idx in groups.items():
        for lo in range(0, len(idx), per_batch):
            part = idx[lo : lo + per_batch]
            pols = [policies[i] for i in part]
            one = (
                pols[0]
                if len(pols) == 1
                else (ExpertGrid if grid_key else PolicyBlocks)(pols, len(seeds))
            )
            bar = f"{len(pols)} polic{'ies' if len(pols) > 1 else 'y'} × {len(seeds)} episodes"
            bar = bar if progress else None
            ebs = run_blocks(one, seeds, env_options, len(pols), progress=bar)
            for i, eb in zip(part, ebs, strict=True):
                out[i] = eb
    return out  # type: ignore[return-value]


def run_blocks(
    policy: Policy,
    seeds: list[int],
    env_options: dict[str, Any],
    blocks: int,
    progress: str | None = None,
) -> list[EpisodeBatch]:
    """:func:`run_episodes` over ``blocks`` copies of ``seeds`` in one env batch (block ``b``
    is envs ``b·len(seeds)…``; ``policy`` acts on all of them, e.g. an :class:`ExpertGrid`):
    one :class:`EpisodeBatch` per block, each exactly what its block run alone gives (episodes
    never interact; a block's step count and trajectory end where its own episodes end).
    ``progress``: the label of a bar over env steps (none by default)."""
    S = len(seeds)
    b = make_core(policy_env_options(policy, env_options), num_envs=S * blocks)
    b.reset(seeds=list(seeds) * blocks)
    policy.reset(seeds[0])
    E = b.num_envs
    first = np.arange(blocks) * S  # each block's episode 0
    obs = b.observe()
    alive = np.ones(E, dtype=bool)
    alive_steps = np.zeros(E, dtype=np.int64)
    ok_since = np.full(E, np.nan)
    ret = np.zeros(E)
    energy = np.zeros(E)
    collisions = np.zeros(E, dtype=np.int64)
    ever_collided = np.zeros(E, dtype=bool)
    min_pair = np.full(E, np.inf)
    diverged = np.zeros(E, dtype=bool)
    clipped = np.zeros(E)
    active = np.zeros(E)
    infeasible = np.zeros(E, dtype=np.int64)
    filtered = b.pipeline.safety_filter is not None
    traj, ts = [b.q[first].copy()], [b.t[first].copy()]
    last_dist = np.zeros(E)
    success_now = np.zeros(E, dtype=bool)
    spread_counts = b.reward_fn.needs_spread  # collision-avoiding laws: ε of X_0 alone
    bar = _step_bar(progress, b.max_cycles)
    while alive.any():
        if bar is not None:
            bar.update()
        act = policy.act_batch(obs)
        act = np.where(alive[:, None, None], act, 0.0)
        obs, rew, term, trunc, info = b.step(act)
        alive_steps += alive
        energy += np.where(alive, (info["tau"] ** 2).sum((-1, -2)), 0.0) * b.dt
        ret += np.where(alive, rew.mean(-1), 0.0)
        col = info["collided"].any(-1) & alive
        collisions += col
        ever_collided |= col
        min_pair = np.minimum(
            min_pair, np.where(alive, info["swept_min_pair_dist"].min(-1), np.inf)
        )
        clipped += np.where(alive, info["clipped"].mean(-1), 0.0)
        if filtered:
            active += np.where(alive, info["filter_active"].mean(-1), 0.0)
            infeasible += np.where(alive, info["filter_infeasible"].sum(-1), 0)
        d0 = info["dist_to_x0"].max(-1)
        ok = b.at_target(d0, mt.max_pair_distance(b.q) if spread_counts else None)
        t_now = b.t
        ok_since = np.where(alive & ok & np.isnan(ok_since), t_now, ok_since)
        ok_since = np.where(alive & ~ok, np.nan, ok_since)
        last_dist = np.where(alive, d0, last_dist)
        success_now = np.where(alive, ok, success_now)
        diverged |= info["diverged"] & alive
        traj.append(b.q[first].copy())
        ts.append(b.t[first].copy())
        alive &= ~(term | trunc)
    if bar is not None:
        bar.close()
    success = success_now & ~ever_collided & ~diverged
    traj_a, ts_a = np.asarray(traj), np.asarray(ts, dtype=float)
    out = []
    for i, lo in enumerate(first):
        sl = slice(lo, lo + S)
        steps = int(alive_steps[sl].max())  # the loop's length had this block run alone
        out.append(
            EpisodeBatch(
                success=success[sl],
                final_dist=last_dist[sl],
                time_to_eps=np.where(success[sl], ok_since[sl], np.nan),
                collisions=collisions[sl],
                min_pair=min_pair[sl],
                energy=energy[sl],
                ret=ret[sl],
                diverged=diverged[sl],
                clipped_frac=clipped[sl] / max(steps, 1),
                filter_active_frac=(active[sl] / max(steps, 1) if filtered else np.full(S, np.nan)),
                filter_infeasible=infeasible[sl],
                traj=traj_a[: steps + 1, i],
                t=ts_a[: steps + 1, i],
                shift0=b.shift[lo, 0].copy(),
            )
        )
    return out


def _step_bar(label: str | None, total: int) -> Any:
    """A tqdm bar over env steps labelled ``label`` (``None``: no bar, or tqdm missing)."""
    if label is None:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc=label, unit="step", leave=False)


# ---------------------------------------------------------------------------------- policies

K_GRID = (0.5, 1.0, 2.0, 3.0, 5.0)
GAIN_GRID = (1.0, 2.0, 4.0, 8.0)


def front_laws(env_options: dict[str, Any]) -> list[str]:
    """The laws applicable to a scenario: control3 where the scenario's law avoids collisions,
    else control1 and control2 (the arm's model-free and model-based laws)."""
    b = make_core({**env_options, "action": "torque"}, 1)
    if b.law is not None and b.law.avoids_collisions:
        return [b.law.name]
    return ["control1", "control2"]


def rank_key(s: dict[str, float]) -> tuple[float, float]:
    """The tuned expert's (and checkpoint selection's) order: success, then time to ε."""
    t = s["time_to_eps_mean"]
    return (s["success_rate"], -(t if np.isfinite(t) else 1e9))


def check_front(
    env_options: dict[str, Any],
    laws: list[str] | None = None,
    law_grid: dict[str, Any] | None = None,
    env: BatchCore | None = None,
) -> list[dict[str, Any]]:
    """Every front law (``laws``, or the scenario's) accepts every ``law_grid`` combination: a
    ``ValueError`` naming the parameter otherwise, before any episode. Returns the
    combinations (``[{}]`` without a law grid)."""
    env = env or make_core({**env_options, "action": "torque"}, 1)
    names = list(law_grid or {})
    extras = [
        dict(zip(names, v, strict=True)) for v in itertools.product(*(law_grid or {}).values())
    ]
    for law in laws or front_laws(env_options):
        for extra in extras:
            expert_from_params(env, {"law": law, **extra})
    return extras


def analytic_front(
    env_options: dict[str, Any],
    seeds: list[int],
    laws: list[str] | None = None,
    k_grid=K_GRID,
    gain_grid=GAIN_GRID,
    progress: bool = False,
    law_grid: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Every applicable law over ``k × position_gain`` (× every ``law_grid`` parameter, e.g.
    ``{"R": (0.5, 1, 2)}`` for control3's barrier radius) on the same ``seeds`` (torque action
    space): rows ``{"law", "k", "position_gain", "spec", "law_params", **summary}``. Every
    law's parameters are checked (:func:`check_front`) before the first episode."""
    env = make_core({**env_options, "action": "torque"}, 1)
    extras = check_front(env_options, laws, law_grid, env)
    rows = []
    for law in laws or front_laws(env_options):
        for extra in extras:  # one law's k × gain points side by side (run_many: ExpertGrid)
            pols = []
            for k in k_grid:
                for g in gain_grid:
                    pol = expert_from_params(env, {"law": law, "k": k, "position_gain": g, **extra})
                    pol.env_action = "torque"
                    pols.append((pol, k, g))
            ebs = run_many([p for p, _, _ in pols], seeds, env_options)
            for (pol, k, g), eb in zip(pols, ebs, strict=True):
                s = eb.summary()
                rows.append(
                    {"law": law, "k": k, "position_gain": g,
                     "spec": pol.label(), "law_params": extra, **s}
                )  # fmt: skip
                if progress:
                    print(
                        f"  {pol.label():45s} success {s['success_rate']:.2f}  time to eps "
                        f"{fmt(s['time_to_eps_mean'])} s  energy {fmt(s['energy_mean'])}",
                        flush=True,
                    )
    return rows


def speed_limit_bound(env_options: dict[str, Any], seeds: list[int]) -> np.ndarray:
    """Per episode, a lower bound on any policy's time to ε behind the safety filter: the filter
    keeps every agent at ``‖q̇_i‖ ≤ v_max`` (docs/safety.md, the admissible set), so the group is
    not within ε of X₀ before ``max_i (‖q_i(0) − X₀‖ − ε) / v_max``."""
    b = make_core({**env_options, "action": "torque"}, len(seeds))
    sf = b.pipeline.safety_filter
    if sf is None:
        raise ValueError("speed_limit_bound: the env has no safety filter; set safety_filter: true")
    b.reset(seeds=list(seeds))
    d = b.dist_to_x0(b.q).max(-1)
    return np.maximum(d - b.eps, 0.0) / sf.p.v_max


def front_params(row: dict[str, Any]) -> dict[str, Any]:
    """The expert parameters of a grid row (``law``, ``k``, ``position_gain``, its law grid's)."""
    return {
        **{k: row[k] for k in ("law", "k", "position_gain")},
        **row.get("law_params", {}),
    }


def pareto(rows: list[dict[str, Any]], min_success: float = 0.0) -> list[dict[str, Any]]:
    """The rows with success ≥ ``min_success`` that no other such row of success ≥ their own
    beats in both time to ε and energy (the front), sorted by energy."""
    ok = [
        r for r in rows if r["success_rate"] >= min_success and np.isfinite(r["time_to_eps_mean"])
    ]
    front = [
        r
        for r in ok
        if not any(
            o["success_rate"] >= r["success_rate"]
            and o["time_to_eps_mean"] <= r["time_to_eps_mean"]
            and o["energy_mean"] <= r["energy_mean"]
            and (o["time_to_eps_mean"], o["energy_mean"])
            != (r["time_to_eps_mean"], r["energy_mean"])
            for o in ok
        )
    ]
    return sorted(front, key=lambda r: r["energy_mean"])


def beats_front(
    s: dict[str, float], rows: list[dict[str, Any]], margin: float = 1.2
) -> dict[str, Any]:
    """The target test: every grid row with success ≥ the policy's is ≥ ``margin``× slower to ε
    or uses ≥ ``margin``× its energy. Returns ``{"beats", "worst", "factor"}``: ``factor`` is the
    largest margin the policy achieves against every such row (≥ ``margin`` means it beats
    the front), ``worst`` the row that limits it."""
    t, e = s["time_to_eps_mean"], s["energy_mean"]
    rivals = [
        r
        for r in rows
        if r["success_rate"] >= s["success_rate"] and np.isfinite(r["time_to_eps_mean"])
    ]
    if not np.isfinite(t) or s["success_rate"] == 0:
        return {"beats": False, "factor": 0.0, "worst": None, "rivals": len(rivals)}
    worst, factor = None, float("inf")
    for r in rivals:
        f = max(r["time_to_eps_mean"] / t, r["energy_mean"] / e)
        if f < factor:
            worst, factor = r, f
    return {
        "beats": bool(factor >= margin),
        "factor": factor,
        "worst": worst,
        "rivals": len(rivals),
    }


def tune_expert(
    env_options: dict[str, Any],
    seeds: list[int],
    validation_seeds: list[int] | None = None,
    laws: list[str] | None = None,
    k_grid=K_GRID,
    gain_grid=GAIN_GRID,
    law_grid: dict[str, Any] | None = None,
) -> tuple[ExpertPolicy, dict[str, Any]]:
    """The honest opponent: the best point of the analytic front (every applicable law over
    ``k × position_gain``, same torque bound) on training ``seeds``, ranked by success rate,
    then time to ε; its validation-seed summary is reported beside it."""
    rows = analytic_front(env_options, seeds, laws, k_grid, gain_grid, law_grid=law_grid)
    best = max(rows, key=rank_key)
    env = make_core({**env_options, "action": "torque"}, 1)
    pol = expert_from_params(env, front_params(best))
    pol.env_action = "torque"
    pol.name = "tuned-expert"
    info: dict[str, Any] = {k: best[k] for k in ("law", "k", "position_gain", "spec", "law_params")}
    info["train"] = {k: v for k, v in best.items() if k not in info}
    if validation_seeds:
        info["validation"] = run_episodes(pol, validation_seeds, env_options).summary()
    info["grid"] = rows
    return pol, info


def make_policy(
    spec: str, env_options: dict[str, Any], tune_seeds: list[int] | None = None
) -> Policy:
    """A policy from its spec: ``expert`` (optionally ``expert:law=control2,k=2,position_gain=4``,
    any law with any gains), ``tuned-expert``, ``zero``, ``random``, an SB3 model (``.zip`` or a
    model folder with ``vecnormalize.pkl`` and ``config.yaml``) or an RLlib checkpoint folder.
    Analytic policies act in the torque space; a model in the action space of its config."""
    name, params = parse_policy_spec(spec)
    holder = make_core({**env_options, "action": "torque"}, 1)
    if name == "expert":
        pol = expert_from_params(holder, params)
        pol.name = pol.label() if params else "expert"
        pol.env_action = "torque"
        return pol
    if params:
        raise ValueError(f"policy {name!r} takes no parameters (only expert:key=value,...)")
    if spec == "tuned-expert":
        seeds = tune_seeds or split_seeds("train", 20)
        return tune_expert(env_options, seeds)[0]
    if spec in ("zero", "random"):  # no torque / uniform torques, whatever the env's map
        pol = ZeroPolicy(holder) if spec == "zero" else RandomPolicy(holder, seed=0)
        pol.env_action = "torque"
        return pol
    p = Path(spec)
    if (p.suffix == ".zip" and p.is_file()) or (
        p.is_dir() and ((p / "model.zip").is_file() or (p / "best_model.zip").is_file())
    ):
        pol = SB3Policy(str(p))
        pol.env_action = (pol.config.get("env") or {}).get("action", env_options.get("action"))
        pol.name = p.parent.name + "/" + p.stem if not p.is_dir() or p.name == "best" else p.name
        return pol
    if p.is_dir():
        from .rllib_policy import is_rllib_checkpoint

        if is_rllib_checkpoint(p):
            try:
                from .rllib_policy import RLlibPolicy

                pol = RLlibPolicy(str(p), env=holder)
            except ImportError as exc:  # pragma: no cover - needs the rllib extra
                raise ValueError(
                    f"policy {spec!r} is an RLlib checkpoint: install the 'rllib' extra"
                ) from exc
            pol.name = "rllib:" + (p.parent.name if p.name == "checkpoint" else p.name)
            run = p.parent if p.name == "checkpoint" else p
            if (run / "config.json").is_file():  # the action space it was trained in
                opts = json.loads((run / "config.json").read_text()).get("env_options") or {}
                pol.env_action = opts.get("action", env_options.get("action"))
            return pol
    raise ValueError(
        "policy must be expert (or expert:law=L,k=K,position_gain=G), tuned-expert, zero, "
        f"random, an SB3 .zip or model folder, or an RLlib checkpoint directory, got {spec!r}"
    )


# ---------------------------------------------------------------------------------- output

COLUMNS = [
    ("success_rate", "success"),
    ("final_dist_mean", "final dist X0"),
    ("final_dist_p95", "p95 dist"),
    ("time_to_eps_mean", "time to eps [s]"),
    ("collisions_mean", "collisions"),
    ("min_pair_dist", "min pair dist"),
    ("energy_mean", "energy"),
    ("return_mean", "return"),
    ("filter_active_frac", "filter active"),
]


def write_table(results: dict[str, dict[str, float]], out: Path, header: str) -> str:
    """Markdown, CSV and JSON tables; returns the Markdown."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        header,
        "",
        "| policy | " + " | ".join(c for _, c in COLUMNS) + " |",
        "|---" * (len(COLUMNS) + 1) + "|",
    ]
    for name, s in results.items():
        lines.append(f"| {name} | " + " | ".join(fmt(s[k]) for k, _ in COLUMNS) + " |")
    md = "\n".join(lines) + "\n"
    (out / "results.md").write_text(md)
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", *[k for k, _ in COLUMNS]])
        for name, s in results.items():
            w.writerow([name, *[s[k] for k, _ in COLUMNS]])
    (out / "results.json").write_text(json.dumps(json_clean(results), indent=2))
    return md


#: the per-episode columns of ``episodes.csv`` (:class:`EpisodeBatch` fields)
EPISODE_COLUMNS = ("success", "final_dist", "time_to_eps", "diverged", "energy", "collisions")


def write_episodes(batches: dict[str, EpisodeBatch], seeds: list[int], path: Path) -> None:
    """``episodes.csv``: one row per policy and episode seed with :data:`EPISODE_COLUMNS`
    (``time_to_eps`` empty where ε was not reached): which starts a policy fails on, and how."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", "seed", *EPISODE_COLUMNS])
        for name, eb in batches.items():
            cols = [getattr(eb, c) for c in EPISODE_COLUMNS]
            for i, s in enumerate(seeds):
                vals = [c[i].item() for c in cols]
                w.writerow([name, s, *("" if isinstance(v, float) and v != v else v for v in vals)])


def plot_results(
    results: dict[str, dict[str, float]],
    batches: dict[str, EpisodeBatch],
    env_options: dict[str, Any],
    out: Path,
    title: str = "",
    seed0: int | None = None,
) -> list[Path]:
    """``metrics.png`` (:func:`metrics_figure`) and ``trajectories.png``
    (:func:`trajectories_figure`) into ``out``."""
    r = make_core(env_options, 1).r
    return [
        metrics_figure(results, out / "metrics.png", title, r=r),
        trajectories_figure(results, batches, env_options, out / "trajectories.png", seed0),
    ]


METRIC_PANELS = [
    ("success_rate", "success rate", False),
    ("final_dist_mean", "final distance to X₀ [rad]", True),
    ("time_to_eps_mean", "time to ε [s]", False),
    ("min_pair_dist", "smallest pair distance [rad]", True),
    ("energy_mean", "energy Σ‖τ‖²dt [N²·m²·s]", True),
    ("return_mean", "return (mean over agents)", False),
]


def metrics_figure(
    results: dict[str, dict[str, float]], path: Path, title: str = "", r: float | None = None
) -> Path:
    """The metrics side by side, one bar per policy labelled with its value (log scales where
    values span more than a decade; a time to ε never reached reads "not reached"); ``r``: the
    collision distance, drawn on the pair-distance panel."""
    plt = _pyplot()
    names = list(results)
    colors = [plt.cm.tab10(i % 10) for i in range(len(names))]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    for ax, (k, lab, log) in zip(axes.ravel(), METRIC_PANELS):
        vals = np.array([results[nm][k] for nm in names], dtype=float)
        pos = vals[np.isfinite(vals) & (vals > 0)]
        log = log and pos.size > 0 and pos.max() > 10 * pos.min()
        fin = np.isfinite(vals) & ((not log) | (vals > 0))
        bars = ax.bar(np.flatnonzero(fin), vals[fin], color=[c for c, f in zip(colors, fin) if f])
        # each bar's value (a log axis makes small bars look like nothing): 3 significant digits
        ax.bar_label(bars, labels=[f"{v:.3g}".replace("e+0", "e") for v in vals[fin]], fontsize=7,
                     padding=1.5)  # fmt: skip
        ax.margins(y=0.12)
        if log and fin.any():
            ax.set_yscale("log")
        if k == "return_mean" and fin.any() and np.nanmin(vals) < 0 < -np.nanmin(vals) / 1e3:
            ax.set_yscale("symlog", linthresh=max(1.0, np.nanmax(np.abs(vals)) * 1e-3))
        if log and fin.any():
            ax.yaxis.set_minor_formatter(plt.NullFormatter())
        zero = fin & (vals == 0)
        if zero.all():  # a flat panel (e.g. agents that meet: pair distance 0): no ±0.05 axis
            ax.set_ylim(0, 1 if r is None or k != "min_pair_dist" else 1.5 * r)
        for i in np.flatnonzero(~fin):  # a drawn zero bar has its label
            txt = "not reached" if k == "time_to_eps_mean" else "0" if vals[i] == 0 else "n/a"
            ax.text(i, 0.5, txt, transform=ax.get_xaxis_transform(), ha="center", va="center",
                    rotation=90, fontsize=8, color="0.3")  # fmt: skip
        ticks = [nm.replace(":", ":\n").replace(",", ", ") for nm in names]
        ax.set_xticks(range(len(names)), ticks, rotation=30, ha="right", fontsize=7.5)
        ax.set_xlim(-0.6, len(names) - 0.4)
        if k == "min_pair_dist" and r is not None:
            ax.axhline(r, color="k", ls="--", lw=1)
            ax.text(0.01, r, f" r = {r:g}", transform=ax.get_yaxis_transform(), va="top",
                    ha="left", fontsize=7, bbox={"fc": "white", "ec": "none", "pad": 1})  # fmt: skip
        ax.set_title(lab, fontsize=10)
        ax.grid(axis="y", alpha=0.3, which="both")
    fig.suptitle(title or "evaluation", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def trajectories_figure(
    results: dict[str, dict[str, float]],
    batches: dict[str, EpisodeBatch],
    env_options: dict[str, Any],
    path: Path,
    seed0: int | None = None,
) -> Path:
    """Each policy's joint trajectories on episode 0 with X₀ (an inset around X₀ where the
    trajectories dwarf it)."""
    plt = _pyplot()
    names = list(results)
    x0 = make_core(env_options, 1).x0
    ncol = min(len(names), 3)
    nrow = -(-len(names) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 4.8 * nrow), squeeze=False)
    for ax in axes.ravel()[len(names) :]:
        ax.set_visible(False)
    for ax, nm in zip(axes.ravel(), names):
        tr = batches[nm].traj
        o = None
        if tr.shape[-1] == 2:
            o = x0.outline() + batches[nm].shift0 if hasattr(x0, "outline") else None
            _draw_trajectories(ax, tr, o)
        ep = f"episode 0 (seed {seed0})" if seed0 is not None else "episode 0"
        key = "× start, ● end" + (", green: X₀" if o is not None else "")  # no legend on the data
        ax.set_title(
            f"{nm}\n{ep}; success over all episodes {results[nm]['success_rate']:.2f}\n{key}",
            fontsize=8,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_trajectories(ax: Any, tr: np.ndarray, o: np.ndarray | None) -> None:
    """Trajectories ``tr (T, n, 2)`` and X₀'s outline ``o`` (moved with the episode's sets)."""
    plt = _pyplot()
    n = tr.shape[1]
    cmap = plt.cm.tab10 if n <= 10 else plt.cm.tab20
    for i in range(n):
        c = cmap(i % cmap.N)
        ax.plot(tr[:, i, 0], tr[:, i, 1], lw=0.9, color=c)
        ax.plot(tr[0, i, 0], tr[0, i, 1], "x", ms=5, color=c)
        ax.plot(tr[-1, i, 0], tr[-1, i, 1], "o", ms=6, color=c, mec="k", zorder=4)
    if o is not None:
        ax.fill(o[:, 0], o[:, 1], color="tab:green", alpha=0.35, zorder=3)
        ax.plot(o[:, 0], o[:, 1], color="darkgreen", lw=1.5, zorder=3)
        span = np.ptp(tr.reshape(-1, 2), axis=0).max()
        size = max(np.ptp(o, axis=0).max(), 1e-9)
        if span > 15 * size:  # X0 would vanish: an inset around it
            ins = ax.inset_axes([0.62, 0.62, 0.36, 0.36])
            ins.fill(o[:, 0], o[:, 1], color="tab:green", alpha=0.35)
            for i in range(n):
                ins.plot(tr[:, i, 0], tr[:, i, 1], lw=0.8, color=cmap(i % cmap.N))
            c0 = o.mean(0)
            ins.set_xlim(c0[0] - 1.5 * size, c0[0] + 1.5 * size)
            ins.set_ylim(c0[1] - 1.5 * size, c0[1] + 1.5 * size)
            ins.set_title("near X₀", fontsize=7)
            ins.tick_params(labelsize=6)
    ax.set_aspect("equal", "datalim")
    ax.set_xlabel("q₁ [rad]")
    ax.set_ylabel("q₂ [rad]")


FILTER_MODES = ("config", "off", "on", "both")


def filter_variants(env_options: dict[str, Any], mode: str) -> list[tuple[str, dict[str, Any]]]:
    """``(name suffix, env options)`` per safety-filter setting a policy is evaluated under:
    ``config`` as the options say, ``off``, ``on`` (the options' filter parameters, else the
    defaults) or ``both`` (off, then on: the rows side by side). Filtered rows end in
    ``" + filter"``."""
    if mode not in FILTER_MODES:
        raise ValueError(f"safety_filter mode must be one of {list(FILTER_MODES)}, got {mode!r}")
    cur = env_options.get("safety_filter", False)
    param = cur if cur not in (False, None) else True
    off = ("", {**env_options, "safety_filter": False})
    on = (" + filter", {**env_options, "safety_filter": param})
    if mode == "config":
        return [on if cur not in (False, None) else off]
    return {"off": [off], "on": [on], "both": [off, on]}[mode]


def evaluate(
    policies: list[str],
    env_options: dict[str, Any],
    episodes: int = 50,
    seed: int = 0,
    split: str = "test",
    out: Path | None = None,
    progress: bool = True,
    safety_filter: str = "config",
) -> dict[str, dict[str, float]]:
    """Run every policy on the same seeded episodes, under each setting of
    :func:`filter_variants`; write tables and figures to ``out``."""
    seeds = split_seeds(split, episodes, offset=seed)
    variants = filter_variants(env_options, safety_filter)
    results: dict[str, dict[str, float]] = {}
    batches: dict[str, EpisodeBatch] = {}
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    it = tqdm(policies, desc="loading policies", disable=not progress) if tqdm else policies
    tune = split_seeds("train", min(episodes, 20))
    pols = [make_policy(spec, env_options, tune_seeds=tune) for spec in it]
    runs = [run_many(pols, seeds, opts, progress) for _, opts in variants]  # side by side
    for j, (spec, pol) in enumerate(zip(policies, pols, strict=True)):
        for (suffix, _), ebs in zip(variants, runs, strict=True):
            name = getattr(pol, "name", spec) + suffix
            if name in results:
                name = f"{name}#{len(results)}"
            batches[name] = ebs[j]
            results[name] = ebs[j].summary()
            if getattr(pol, "name", spec) == "tuned-expert":
                results[name]["k"] = pol.law.k
                results[name]["position_gain"] = pol.position_gain
    if out is not None:
        b = make_core(env_options, 1)
        header = (
            f"Scenario `{b.scenario.name}`, {episodes} {split} episodes (seeds {seeds[0]}…{seeds[-1]}), "
            f"eps = {b.eps}, tau_max = {b.tau_max}, dt = {b.dt}, horizon = {b.max_cycles * b.dt:g} s, "
            f"randomize = {env_options.get('randomize', False)}, safety filter = {safety_filter}"
        )
        md = write_table(results, out, header)
        write_episodes(batches, seeds, out / "episodes.csv")
        ttl = header.replace("`", "").replace(", eps = ", "\neps = ")
        plot_results(results, batches, variants[0][1], out, title=ttl, seed0=seeds[0])
        print(md)
    return results


def one_thread() -> None:
    """Torch on one thread: evaluation runs small batches, where threads only contend."""
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m baselines.evaluate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--scenario",
        default=None,
        help="registered scenario name or .yaml/.toml file (default: the config's, else fixed)",
    )
    ap.add_argument(
        "--policy",
        action="append",
        default=None,
        help="expert | tuned-expert | zero | random | PATH.zip | residual:PATH.zip | RLlib checkpoint dir "
        "(repeat; default: expert, zero, random)",
    )
    ap.add_argument(
        "--episodes", type=int, default=50, help="episodes per policy (same seeds for all)"
    )
    ap.add_argument("--seed", type=int, default=0, help="offset into the seed split")
    ap.add_argument("--split", default="test", choices=list(SEED_SPLITS), help="seed split")
    ap.add_argument("--config", default=None, help="training config YAML whose env options to use")
    ap.add_argument(
        "--randomize", action="store_true", help="randomized episodes (default distribution)"
    )
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        help="env option key=value (YAML value), repeatable",
    )
    ap.add_argument(
        "--safety-filter",
        default="config",
        choices=FILTER_MODES,
        help="evaluate with the safety filter as the options say, off, on, or both side by side",
    )
    ap.add_argument(
        "--speed-bound",
        action="store_true",
        help="also print the safety filter's lower bound on time to eps for these episodes",
    )
    ap.add_argument("--out", default="runs/eval", help="output folder for tables and figures")
    args = ap.parse_args(argv)
    one_thread()
    try:
        from training.config import cli_env

        env_options = cli_env(
            args.config, args.option, scenario=args.scenario, randomize=args.randomize
        )
        env_options.setdefault("scenario", "fixed")
        make_core(env_options, 1)  # validate the options (action= included) up front
        evaluate(
            args.policy or ["expert", "zero", "random"],
            env_options,
            args.episodes,
            args.seed,
            args.split,
            Path(args.out),
            safety_filter=args.safety_filter,
        )
        if args.speed_bound:
            lb = speed_limit_bound(env_options, split_seeds(args.split, args.episodes, args.seed))
            print(
                f"speed-limit bound on time to eps (no policy is faster): mean {lb.mean():.3g} s, "
                f"{lb.min():.3g}–{lb.max():.3g} s over the episodes"
            )
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
