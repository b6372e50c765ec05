"""Train a parameter-shared policy with stable-baselines3 against the analytic laws.

``python -m training.train --algo ppo --scenario fixed --timesteps 6000000 --num-envs 16
--seed 0 --out runs/fixed``

Every agent of every env is one slot of :class:`setagg_env.vec_env.SetAggVecEnv` (parameter
sharing). Training episodes come from the training seed split; the periodic evaluation
against the expert uses the validation split (it picks ``best_model.zip``); report results
on the test split with ``python -m baselines.evaluate``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluate import SEED_SPLITS, run_episodes, split_seeds
from baselines.policies import ExpertPolicy, SB3Policy
from setagg_env.batch import EnvConfig
from setagg_env.vec_env import SetAggVecEnv

from .config import load_config


def linear_schedule(value: float):
    """Learning rate decaying linearly from ``value`` to 0 over training."""

    def f(progress_remaining: float) -> float:
        return progress_remaining * value

    return f


def make_vec_env(cfg: dict[str, Any], seed: int):
    """The training VecEnv (VecMonitor on top; residual wrapper when configured)."""
    from stable_baselines3.common.vec_env import VecMonitor

    venv = SetAggVecEnv(num_envs=cfg["num_envs"], **cfg["env"])
    venv.seed(SEED_SPLITS["train"] + 10_000 * seed)
    if cfg["residual"]:
        venv = ResidualVecEnv(venv)
    return VecMonitor(venv)


try:
    from stable_baselines3.common.vec_env import VecEnvWrapper
except ImportError:  # pragma: no cover
    VecEnvWrapper = object  # type: ignore[misc,assignment]


class ResidualVecEnv(VecEnvWrapper):
    """Residual mode: the applied action is the expert's plus the policy's correction."""

    def __init__(self, venv: SetAggVecEnv) -> None:
        super().__init__(venv)
        self.expert = ExpertPolicy(venv)
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        a = np.clip(self.expert.act_batch(self._obs) + actions, -1.0, 1.0)
        self.venv.step_async(a)

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = obs
        return obs, rew, done, infos


def build_model(cfg: dict[str, Any], venv: Any, seed: int, tb: str | None):
    """A fresh SB3 PPO or SAC model with the config's hyperparameters (learning rate decaying
    linearly to 0)."""
    from stable_baselines3 import PPO, SAC

    algo = cfg["algo"]
    classes = {"ppo": PPO, "sac": SAC}
    if algo not in classes:
        raise ValueError(f"--algo must be ppo or sac, got {algo!r}")
    p = dict(cfg[algo])
    net = p.pop("net_arch")
    lr = p.pop("learning_rate")
    return classes[algo](
        "MlpPolicy",
        venv,
        learning_rate=linear_schedule(lr),
        seed=seed,
        verbose=0,
        tensorboard_log=tb,
        device="cpu",
        policy_kwargs={"net_arch": net},
        **p,
    )


def _callback(
    cfg: dict[str, Any], out: Path, env_opts: dict[str, Any], n_slots: int, residual: bool
):
    from stable_baselines3.common.callbacks import BaseCallback

    seeds = split_seeds("validation", cfg["eval_episodes"])
    every = max(1, cfg["eval_every"] // n_slots)
    holder = SetAggVecEnv(num_envs=1, **env_opts)

    class EvalVsExpert(BaseCallback):
        """Periodic validation of the policy next to the expert; keeps the best model."""

        def _on_training_start(self) -> None:
            self.t0 = time.time()
            self.best: tuple[float, float] | None = None
            self.rows: list[dict[str, float]] = []
            self.expert = run_episodes(ExpertPolicy(holder), seeds, env_opts).summary()
            print(
                f"expert on validation seeds: success {self.expert['success_rate']:.2f}, "
                f"time to eps {self.expert['time_to_eps_mean']:.2f} s"
            )
            self._evaluate()

        def _evaluate(self) -> None:
            pol = SB3Policy(self.model, env=holder, residual=residual)
            s = run_episodes(pol, seeds, env_opts).summary()
            row = {"timesteps": int(self.num_timesteps), "wall_s": time.time() - self.t0, **s}
            self.rows.append(row)
            for k in ("success_rate", "time_to_eps_mean", "final_dist_mean", "return_mean"):
                self.logger.record(f"eval/{k}", s[k])
                self.logger.record(f"expert/{k}", self.expert[k])
            tte = s["time_to_eps_mean"] if np.isfinite(s["time_to_eps_mean"]) else 1e9
            key = (s["success_rate"], -tte)
            if self.best is None or key > self.best:
                self.best = key
                self.model.save(out / "best_model.zip")
            with open(out / "eval.csv", "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(self.rows[0]))
                w.writeheader()
                w.writerows(self.rows)
            print(
                f"[{row['wall_s']:6.0f}s] {self.num_timesteps:>10d} agent-steps: success "
                f"{s['success_rate']:.2f}, time to eps {s['time_to_eps_mean']:.2f} s, "
                f"final dist {s['final_dist_mean']:.3g}"
            )

        def _on_step(self) -> bool:
            if self.n_calls % every == 0:
                self._evaluate()
            return True

    return EvalVsExpert()


def train(
    cfg: dict[str, Any],
    out: Path,
    seed: int = 0,
    resume: str | None = None,
    progress: bool = True,
    threads: int = 1,
) -> Path:
    """Train, evaluate periodically, save ``model.zip``, ``best_model.zip``, ``config.json``."""
    import torch as th
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    th.set_num_threads(threads)
    EnvConfig.from_options(**cfg["env"])  # validate before any work
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({**cfg, "seed": seed}, indent=2, default=str))
    venv = make_vec_env(cfg, seed)
    n_slots = venv.num_envs
    try:
        import tensorboard  # noqa: F401

        tb = str(out / "tb")
    except ImportError:
        tb = None
    t_start = time.time()
    info: dict[str, Any] = {}
    if resume:
        from baselines.policies import load_sb3

        model = load_sb3(resume)
        model.set_env(venv)
    else:
        model = build_model(cfg, venv, seed, tb)
        if cfg["bc_episodes"] > 0 and not cfg["residual"]:
            from .imitation import action_error, behaviour_clone, collect_demos

            demo_seeds = split_seeds("train", cfg["bc_episodes"], offset=500_000 + 1000 * seed)
            demos = collect_demos(cfg["env"], demo_seeds, gamma=cfg["ppo"]["gamma"])
            held = collect_demos(cfg["env"], split_seeds("train", 4, offset=900_000 + 1000 * seed))
            before = action_error(model, held["obs"], held["act"])
            bc = behaviour_clone(
                model,
                demos,
                epochs=cfg["bc_epochs"],
                lr=cfg["bc_lr"],
                log_std=cfg["bc_log_std"],
                seed=seed,
                progress=progress,
            )
            if cfg["dagger_rounds"] > 0:
                from .imitation import dagger

                teacher = ExpertPolicy(SetAggVecEnv(num_envs=1, **cfg["env"]))
                dagger(
                    model,
                    teacher,
                    cfg["env"],
                    split_seeds("train", cfg["dagger_episodes"], offset=600_000 + 1000 * seed),
                    demos,
                    rounds=cfg["dagger_rounds"],
                    epochs=cfg["dagger_epochs"],
                    lr=cfg["bc_lr"],
                    seed=seed,
                    progress=progress,
                )
            after = action_error(model, held["obs"], held["act"])
            info["bc"] = {
                **bc,
                "heldout_action_mse_before": before,
                "heldout_action_mse_after": after,
                "demo_samples": int(len(demos["act"])),
                "seconds": time.time() - t_start,
            }
            print(
                f"behaviour cloning + {cfg['dagger_rounds']} DAgger round(s): held-out action MSE {before:.4f} -> {after:.4f} "
                f"({len(demos['act'])} samples, {time.time() - t_start:.0f} s)"
            )
        elif cfg["residual"] and hasattr(model.policy, "action_net"):
            import torch as th

            with th.no_grad():  # start as the expert: zero correction
                model.policy.action_net.weight.zero_()
                model.policy.action_net.bias.zero_()
                model.policy.log_std.fill_(cfg["bc_log_std"])
    cbs = CallbackList(
        [
            _callback(cfg, out, cfg["env"], n_slots, cfg["residual"]),
            CheckpointCallback(
                save_freq=max(1, cfg["eval_every"] // n_slots),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
            ),
        ]
    )
    remaining = cfg["timesteps"] - (model.num_timesteps if resume else 0)
    model.learn(
        total_timesteps=max(remaining, 1),
        callback=cbs,
        progress_bar=progress,
        reset_num_timesteps=not resume,
        tb_log_name=cfg["algo"],
    )
    model.save(out / "model.zip")
    info["wall_s"] = time.time() - t_start
    info["timesteps"] = int(model.num_timesteps)
    (out / "train_info.json").write_text(json.dumps(info, indent=2))
    print(
        f"done in {info['wall_s']:.0f} s: {out / 'model.zip'} (best on validation: {out / 'best_model.zip'})"
    )
    return out / "model.zip"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m training.train",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument(
        "--algo", choices=["ppo", "sac"], default=None, help="RL algorithm (config default: ppo)"
    )
    ap.add_argument(
        "--scenario", default=None, help="scenario name or .yaml/.toml (config default: fixed)"
    )
    ap.add_argument(
        "--config", default=None, help="YAML file overriding training/configs/default.yaml"
    )
    ap.add_argument(
        "--timesteps", type=int, default=None, help="agent-steps to train (config default: 2000000)"
    )
    ap.add_argument(
        "--num-envs", type=int, default=None, help="parallel environments (config default: 16)"
    )
    ap.add_argument(
        "--seed", type=int, default=0, help="training seed (picks the training-seed block)"
    )
    ap.add_argument("--out", default="runs/train", help="output folder")
    ap.add_argument(
        "--bc-episodes",
        type=int,
        default=None,
        help="expert episodes for the imitation warm start; 0 = none (config default: 32)",
    )
    ap.add_argument(
        "--dagger-rounds",
        type=int,
        default=None,
        help="DAgger rounds after cloning (config default: 1)",
    )
    ap.add_argument(
        "--residual",
        action="store_true",
        help="learn a correction added to the expert's action (labelled residual)",
    )
    ap.add_argument(
        "--eval-every",
        type=int,
        default=None,
        help="agent-steps between validation evaluations (config default: 250000)",
    )
    ap.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="validation episodes per evaluation (config default: 16)",
    )
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        help="env option key=value (YAML value), repeatable",
    )
    ap.add_argument("--resume", default=None, help="checkpoint .zip to continue training from")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = ap.parse_args(argv)
    try:
        from baselines.evaluate import _parse_options

        env_over = _parse_options(args.option)
        if args.scenario:
            env_over["scenario"] = args.scenario
        cfg = load_config(
            args.config,
            algo=args.algo,
            timesteps=args.timesteps,
            num_envs=args.num_envs,
            bc_episodes=args.bc_episodes,
            dagger_rounds=args.dagger_rounds,
            eval_every=args.eval_every,
            eval_episodes=args.eval_episodes,
            residual=True if args.residual else None,
            env=env_over,
        )
        train(
            cfg,
            Path(args.out),
            seed=args.seed,
            resume=args.resume,
            progress=not args.no_progress,
            threads=args.threads,
        )
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
