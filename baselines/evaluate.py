"""Evaluate policies side by side on the same seeded episodes.

``python -m baselines.evaluate --scenario fixed --randomize --policy expert --policy zero
--policy random --policy runs/X/model.zip --episodes 50 --seed 0 --out DIR``

All episodes of one policy run at once in a :class:`~setagg_env.batch.BatchCore` with one env
per episode, seeded with the same seeds for every policy. Metrics (per episode, then mean):
success (at the end every agent within ε of X_0, pair spread below ε — dropped for
collision-avoiding laws, whose agents must stay r apart — and no collision during the episode), final distance to X_0 (mean and 95th percentile), time to ε (first time from
which success holds to the end), collisions and smallest pair distance, control energy
∫‖τ‖² dt (summed over agents), and return (mean over agents).
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from setagg_env import metrics as mt
from setagg_env.batch import BatchCore, EnvConfig

from .policies import ExpertPolicy, Policy, RandomPolicy, SB3Policy, ZeroPolicy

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
        }


def run_episodes(policy: Policy, seeds: list[int], env_options: dict[str, Any]) -> EpisodeBatch:
    """Roll ``policy`` out on one env per seed, all at once; each episode runs to its horizon."""
    b = BatchCore(EnvConfig.from_options(**env_options), num_envs=len(seeds))
    b.reset(seeds=list(seeds))
    policy.reset(seeds[0])
    E = b.num_envs
    obs = b.observe()
    alive = np.ones(E, dtype=bool)
    ok_since = np.full(E, np.nan)
    ret = np.zeros(E)
    energy = np.zeros(E)
    collisions = np.zeros(E, dtype=np.int64)
    ever_collided = np.zeros(E, dtype=bool)
    min_pair = np.full(E, np.inf)
    diverged = np.zeros(E, dtype=bool)
    clipped = np.zeros(E)
    traj, ts = [b.q[0].copy()], [0.0]
    last_dist = np.zeros(E)
    success_now = np.zeros(E, dtype=bool)
    steps = 0
    while alive.any():
        act = policy.act_batch(obs)
        act = np.where(alive[:, None, None], act, 0.0)
        obs, rew, term, trunc, info = b.step(act)
        steps += 1
        a = np.clip(act, -1, 1)
        energy += np.where(alive, ((b.tau_max * a) ** 2).sum((-1, -2)), 0.0) * b.dt
        ret += np.where(alive, rew.mean(-1), 0.0)
        col = info["collided"].any(-1) & alive
        collisions += col
        ever_collided |= col
        min_pair = np.minimum(min_pair, np.where(alive, info["min_pair_dist"].min(-1), np.inf))
        clipped += np.where(alive, info["clipped"].mean(-1), 0.0)
        d0 = info["dist_to_x0"].max(-1)
        ok = b.at_target(d0, mt.max_pair_distance(b.q))
        t_now = b.t
        ok_since = np.where(alive & ok & np.isnan(ok_since), t_now, ok_since)
        ok_since = np.where(alive & ~ok, np.nan, ok_since)
        last_dist = np.where(alive, d0, last_dist)
        success_now = np.where(alive, ok, success_now)
        diverged |= info["diverged"] & alive
        traj.append(b.q[0].copy())
        ts.append(float(b.t[0]))
        alive &= ~(term | trunc)
    success = success_now & ~ever_collided & ~diverged
    return EpisodeBatch(
        success=success,
        final_dist=last_dist,
        time_to_eps=np.where(success, ok_since, np.nan),
        collisions=collisions,
        min_pair=min_pair,
        energy=energy,
        ret=ret,
        diverged=diverged,
        clipped_frac=clipped / max(steps, 1),
        traj=np.asarray(traj),
        t=np.asarray(ts),
        shift0=b.shift[0, 0].copy(),
    )


# ---------------------------------------------------------------------------------- policies


def tune_expert(
    env_options: dict[str, Any],
    seeds: list[int],
    k_grid=(0.5, 0.75, 1.0, 1.5, 2.0, 3.0),
    gain_grid=(0.5, 1.0, 1.5, 2.0, 3.0, 4.0),
) -> tuple[ExpertPolicy, dict[str, Any]]:
    """The honest opponent: the scenario's law with its damping ``k`` and one common gain on
    the position terms picked by grid search on training ``seeds`` under the same torque bound.
    Ranked by success rate, then time to ε."""
    from dataclasses import replace

    env = _BatchHolder(env_options)
    best, best_key, table = None, None, []
    for k in k_grid:
        for g in gain_grid:
            pol = ExpertPolicy(env, law=replace(env.batch.law, k=k), position_gain=g)
            s = run_episodes(pol, seeds, env_options).summary()
            t = s["time_to_eps_mean"]
            key = (s["success_rate"], -(t if np.isfinite(t) else 1e9))
            table.append({"k": k, "position_gain": g, **s})
            if best_key is None or key > best_key:
                best, best_key = pol, key
    assert best is not None
    best.name = "tuned-expert"
    return best, {"k": best.law.k, "position_gain": best.position_gain, "grid": table}


class _BatchHolder:
    def __init__(self, env_options: dict[str, Any]) -> None:
        self.batch = BatchCore(EnvConfig.from_options(**env_options), num_envs=1)


def make_policy(
    spec: str, env_options: dict[str, Any], tune_seeds: list[int] | None = None
) -> Policy:
    """``expert``, ``tuned-expert``, ``zero``, ``random``, a ``.zip`` SB3 model (``residual:PATH``
    for a residual one) or an RLlib checkpoint directory."""
    holder = _BatchHolder(env_options)
    if spec == "expert":
        return ExpertPolicy(holder)
    if spec == "tuned-expert":
        return tune_expert(env_options, tune_seeds or split_seeds("train", 20))[0]
    if spec == "zero":
        return ZeroPolicy(holder)
    if spec == "random":
        return RandomPolicy(holder, seed=0)
    residual = spec.startswith("residual:")
    path = spec.split(":", 1)[1] if residual else spec
    p = Path(path)
    if p.suffix == ".zip" and p.is_file():
        cfg = p.with_name("config.json")
        if cfg.is_file() and json.loads(cfg.read_text()).get("residual"):
            residual = True
        pol = SB3Policy(str(p), env=holder, residual=residual)
        pol.name = ("residual:" if residual else "") + p.parent.name + "/" + p.stem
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
            return pol
    raise ValueError(
        f"policy must be expert, tuned-expert, zero, random, a .zip SB3 model or an RLlib "
        f"checkpoint directory, got {spec!r}"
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
        lines.append(f"| {name} | " + " | ".join(_fmt(s[k]) for k, _ in COLUMNS) + " |")
    md = "\n".join(lines) + "\n"
    (out / "results.md").write_text(md)
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy", *[k for k, _ in COLUMNS]])
        for name, s in results.items():
            w.writerow([name, *[s[k] for k, _ in COLUMNS]])
    (out / "results.json").write_text(json.dumps(_jsonable(results), indent=2))
    return md


def _fmt(v: float) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    return f"{v:.3g}"


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def plot_results(
    results: dict[str, dict[str, float]],
    batches: dict[str, EpisodeBatch],
    env_options: dict[str, Any],
    out: Path,
) -> list[Path]:
    """Bar charts of the metrics side by side, and each policy's trajectory on episode 0."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    keys = [
        "success_rate",
        "final_dist_mean",
        "time_to_eps_mean",
        "min_pair_dist",
        "energy_mean",
        "return_mean",
    ]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, k in zip(axes.ravel(), keys):
        vals = [results[nm][k] if np.isfinite(results[nm][k]) else 0.0 for nm in names]
        ax.bar(range(len(names)), vals, color=[f"C{i}" for i in range(len(names))])
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right", fontsize=8)
        ax.set_title(dict(COLUMNS).get(k, k))
        if k in ("final_dist_mean",):
            ax.set_yscale("log")
    fig.tight_layout()
    p1 = out / "metrics.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)

    b = BatchCore(EnvConfig.from_options(**env_options), num_envs=1)
    x0 = b.x0
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 4.2), squeeze=False)
    for ax, nm in zip(axes[0], names):
        tr = batches[nm].traj
        if tr.shape[-1] == 2:
            if hasattr(x0, "outline"):
                o = x0.outline()
                o = o + batches[nm].shift0  # X0 moved with episode 0's sets
                ax.fill(
                    o[:, 0],
                    o[:, 1],
                    color="tab:green",
                    alpha=0.3,
                    label="X0",
                )
            for i in range(tr.shape[1]):
                ax.plot(tr[:, i, 0], tr[:, i, 1], lw=0.8)
                ax.plot(tr[-1, i, 0], tr[-1, i, 1], "o", ms=4)
            ax.set_aspect("equal", "datalim")
        ax.set_title(f"{nm}\nsuccess {results[nm]['success_rate']:.2f}", fontsize=9)
    fig.tight_layout()
    p2 = out / "trajectories.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def evaluate(
    policies: list[str],
    env_options: dict[str, Any],
    episodes: int = 50,
    seed: int = 0,
    split: str = "test",
    out: Path | None = None,
    progress: bool = True,
) -> dict[str, dict[str, float]]:
    """Run every policy on the same seeded episodes; write tables and figures to ``out``."""
    seeds = split_seeds(split, episodes, offset=seed)
    results: dict[str, dict[str, float]] = {}
    batches: dict[str, EpisodeBatch] = {}
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    it = tqdm(policies, desc="policies", disable=not progress) if tqdm else policies
    for spec in it:
        pol = make_policy(spec, env_options, tune_seeds=split_seeds("train", min(episodes, 20)))
        name = getattr(pol, "name", spec)
        if name in results:
            name = f"{name}#{len(results)}"
        eb = run_episodes(pol, seeds, env_options)
        batches[name] = eb
        results[name] = eb.summary()
        if name == "tuned-expert":
            results[name]["k"] = pol.law.k
            results[name]["position_gain"] = pol.position_gain
    if out is not None:
        b = BatchCore(EnvConfig.from_options(**env_options), num_envs=1)
        header = (
            f"Scenario `{b.scenario.name}`, {episodes} {split} episodes (seeds {seeds[0]}…{seeds[-1]}), "
            f"eps = {b.eps}, tau_max = {b.tau_max}, dt = {b.dt}, horizon = {b.max_cycles * b.dt:g} s, "
            f"randomize = {env_options.get('randomize', False)}"
        )
        md = write_table(results, out, header)
        plot_results(results, batches, env_options, out)
        print(md)
    return results


def _parse_options(items: list[str]) -> dict[str, Any]:
    import yaml

    out: dict[str, Any] = {}
    for it in items:
        if "=" not in it:
            raise ValueError(f"--option must be key=value, got {it!r}")
        k, v = it.split("=", 1)
        out[k] = yaml.safe_load(v)
    return out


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
    ap.add_argument("--out", default="runs/eval", help="output folder for tables and figures")
    args = ap.parse_args(argv)
    try:
        env_options: dict[str, Any] = {}
        if args.config:
            from training.config import load_config

            env_options.update(load_config(args.config)["env"])
        env_options["scenario"] = args.scenario or env_options.get("scenario", "fixed")
        if args.randomize:
            env_options.setdefault("randomize", True)
        env_options.update(_parse_options(args.option))
        EnvConfig.from_options(**env_options)
        evaluate(
            args.policy or ["expert", "zero", "random"],
            env_options,
            args.episodes,
            args.seed,
            args.split,
            Path(args.out),
        )
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
