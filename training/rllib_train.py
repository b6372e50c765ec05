"""PPO with parameter sharing on RLlib's new API stack (RLModule + Learner + EnvRunner).

One policy, ``"shared"``, acts for every agent (``policy_mapping_fn -> "shared"``); the env is
``setagg_env.envs.env.parallel_env(scenario, **options)`` wrapped in RLlib's
``ParallelPettingZooEnv``. Needs the ``rllib`` extra (``pip install -e ".[rllib]"``).

Local::

    python -m training.rllib_train --scenario fixed --iterations 50 --num-env-runners 2 --out runs/ppo

On an existing Ray cluster (its nodes need this project's dependencies; the project's own
packages are shipped with the job unless ``--no-ship-code``)::

    python -m training.rllib_train --address auto ...            # on a cluster node
    python -m training.rllib_train --address ray://HEAD:10001 ...  # Ray Client

Writes into ``--out``: ``config.json`` (the run's settings), ``metrics.jsonl`` (one line per
iteration) and ``checkpoint/`` (``algo.save``; the shared RLModule lies under
``checkpoint/learner_group/learner/rl_module/shared``, which
:class:`baselines.rllib_policy.RLlibPolicy` loads).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

ENV_NAME = "setagg_v0"
POLICY_ID = "shared"


# --------------------------------------------------------------------------- options
from setagg_env.formatting import fmt  # noqa: E402 - the one number format
from setagg_env.options import parse_options  # noqa: E402 - the one option grammar


def env_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of ``parallel_env`` for this run (``--option action=gains`` picks
    the action space, as in ``training.train``)."""
    opts = parse_options(args.option)
    if "scenario" in opts:
        raise ValueError("set the scenario with --scenario, not --option scenario=...")
    opts["scenario"] = args.scenario
    if args.max_cycles is not None:
        opts["max_cycles"] = args.max_cycles
    return opts


def _add_run_args(p: argparse.ArgumentParser) -> None:
    """Scenario, iterations, sampling, the Ray cluster, output folder and seed."""
    p.add_argument(
        "--scenario", default="fixed", help="scenario name (setagg_env.list_scenarios())"
    )
    p.add_argument("--iterations", type=int, default=100, help="training iterations")
    p.add_argument(
        "--num-env-runners",
        type=int,
        default=2,
        help="remote EnvRunner actors sampling in parallel (0: sample in the driver)",
    )
    p.add_argument(
        "--num-envs-per-env-runner", type=int, default=1, help="envs stepped by each EnvRunner"
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join: 'auto' (a cluster started with `ray start` on this node) or "
        "'ray://HOST:10001' (Ray Client), or HOST:PORT; default: start a new local Ray",
    )
    p.add_argument(
        "--num-cpus",
        type=int,
        default=None,
        help="CPUs of the local Ray started without --address (None: all of them)",
    )
    p.add_argument(
        "--no-ship-code",
        action="store_true",
        help="with --address: don't upload setagg_env/baselines/training with the job "
        "(the cluster has the project installed)",
    )
    p.add_argument("--out", default="runs/rllib_ppo", help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of RLlib (and so of the env resets)")


def _add_ppo_args(p: argparse.ArgumentParser) -> None:
    """PPO hyperparameters and the network."""
    p.add_argument(
        "--train-batch-size",
        type=int,
        default=4000,
        help="env steps per training iteration (train_batch_size_per_learner)",
    )
    p.add_argument("--minibatch-size", type=int, default=512, help="PPO minibatch size")
    p.add_argument("--num-epochs", type=int, default=10, help="PPO epochs over each batch")
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate")
    p.add_argument("--gamma", type=float, default=0.99, help="discount")
    p.add_argument(
        "--vf-clip-param",
        type=float,
        default=1e6,
        help="PPO value-loss clip; RLlib's own default (10) zeroes the value gradient at this "
        "env's return scale (returns of -100s), so it is effectively off here",
    )
    p.add_argument(
        "--hidden",
        default="256,256",
        help="hidden layer sizes of the policy and value MLPs, comma-separated",
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m training.rllib_train",
        description=(
            "PPO (RLlib new API stack) with one shared policy for all agents on a setagg "
            "scenario; writes config.json, metrics.jsonl and checkpoint/ into --out."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    _add_run_args(p)
    _add_ppo_args(p)
    p.add_argument(
        "--max-cycles",
        type=int,
        default=None,
        help="episode length in steps (None: the scenario's t_final / dt)",
    )
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="env option (see setagg_env.envs.batch.EnvConfig), repeatable; YAML values, dotted keys "
        "nest: --option randomize=true --option reward.x0=2 --option sensed_slots=3",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=10,
        help="also save out/checkpoint every N iterations (0: only at the end)",
    )
    p.add_argument("--no-progress", action="store_true", help="no tqdm bar (log lines only)")
    return p


# --------------------------------------------------------------------------- RLlib pieces
def env_creator(env_config: dict[str, Any] | None = None):
    """RLlib env creator: ``ParallelPettingZooEnv(parallel_env(**env_config))``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from setagg_env.envs.env import parallel_env

    return ParallelPettingZooEnv(parallel_env(**dict(env_config or {})))


def policy_mapping_fn(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    """Parameter sharing: every agent acts with the one module ``"shared"``."""
    return POLICY_ID


def _hidden(text: str) -> list[int]:
    try:
        sizes = [int(x) for x in str(text).split(",") if x.strip()]
    except ValueError as exc:
        raise ValueError(f"--hidden takes comma-separated ints, got {text!r}") from exc
    if not sizes or min(sizes) < 1:
        raise ValueError(f"--hidden takes positive ints, got {text!r}")
    return sizes


def build_config(args: argparse.Namespace, options: dict[str, Any]):
    """The ``PPOConfig`` of a run."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, env_creator)
    hidden = _hidden(args.hidden)
    return (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .framework("torch")
        .environment(ENV_NAME, env_config=options)
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=args.num_envs_per_env_runner,
        )
        .learners(num_learners=0)
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=policy_mapping_fn)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(rl_module_specs={POLICY_ID: RLModuleSpec()}),
            model_config=DefaultModelConfig(
                fcnet_hiddens=hidden, fcnet_activation="tanh", vf_share_layers=False
            ),
        )
        .training(
            train_batch_size_per_learner=args.train_batch_size,
            minibatch_size=args.minibatch_size,
            num_epochs=args.num_epochs,
            lr=args.lr,
            gamma=args.gamma,
            vf_clip_param=args.vf_clip_param,
        )
        .debugging(seed=args.seed)
    )


def _get(d: dict, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def summarize(result: dict[str, Any]) -> dict[str, Any]:
    """The few numbers of one ``algo.train()`` result that are logged per iteration."""
    from ray.rllib.utils.metrics import (
        ENV_RUNNER_RESULTS,
        EPISODE_LEN_MEAN,
        EPISODE_RETURN_MEAN,
        NUM_ENV_STEPS_SAMPLED_LIFETIME,
        NUM_EPISODES_LIFETIME,
    )

    er = result.get(ENV_RUNNER_RESULTS, {}) or {}

    def num(x: Any) -> float | None:
        try:
            x = float(x)
        except (TypeError, ValueError):
            return None
        return x if math.isfinite(x) else None

    n_agents = None
    agent_returns = er.get("agent_episode_returns_mean") or {}
    if isinstance(agent_returns, dict) and agent_returns:
        n_agents = len(agent_returns)
    ret = num(er.get(EPISODE_RETURN_MEAN))
    return {
        "iteration": int(result.get("training_iteration", 0)),
        "episode_return_mean": ret,
        "agent_return_mean": None if ret is None or not n_agents else ret / n_agents,
        "episode_len_mean": num(er.get(EPISODE_LEN_MEAN)),
        "episodes": num(er.get(NUM_EPISODES_LIFETIME)),
        "env_steps": num(er.get(NUM_ENV_STEPS_SAMPLED_LIFETIME))
        or num(result.get(NUM_ENV_STEPS_SAMPLED_LIFETIME)),
        "policy_loss": num(_get(result, "learners", POLICY_ID, "policy_loss")),
        "vf_loss": num(_get(result, "learners", POLICY_ID, "vf_loss")),
        "time_s": num(result.get("time_this_iter_s")),
    }


def save_checkpoint(algo: Any, out: Path) -> Path:
    """``algo.save(out/checkpoint)``, replacing the previous one only once the new one is
    complete."""
    final = (out / "checkpoint").resolve()
    tmp = final.with_name("checkpoint.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    algo.save(str(tmp))
    if final.exists():
        shutil.rmtree(final)
    tmp.rename(final)
    return final


def _ship_code_runtime_env() -> dict[str, Any]:
    """``runtime_env`` that uploads this project's packages to the cluster's workers."""
    import baselines
    import setagg_env

    dirs = [
        Path(setagg_env.__file__).parent,
        Path(baselines.__file__).parent,
        Path(__file__).resolve().parent,  # training/
    ]
    return {"py_modules": [str(d) for d in dirs]}


# --------------------------------------------------------------------------- main
def _probe_env(options: dict[str, Any]) -> dict[str, int]:
    """Build the env once (a bad option fails here, with the env's own message); its agent
    count, episode length and observation and action sizes."""
    probe = env_creator(options)
    obs_space = probe.par_env.observation_space(probe.par_env.possible_agents[0])
    act_space = probe.par_env.action_space(probe.par_env.possible_agents[0])
    n_agents = len(probe.par_env.possible_agents)
    max_cycles = int(probe.par_env.batch.max_cycles)
    probe.close()
    return {
        "n_agents": n_agents,
        "max_cycles": max_cycles,
        "obs_dim": int(obs_space.shape[0]),
        "act_dim": int(act_space.shape[0]),
    }


def _init_ray(args: argparse.Namespace) -> bool:
    """Join ``--address`` or start a new local Ray, unless Ray is up; True if it started one."""
    import ray

    if ray.is_initialized():
        return False
    # Ray reports usage stats to its makers by default; off unless asked for (set 1 to allow)
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    init: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
    if args.address:
        init["address"] = args.address
        if not args.no_ship_code:
            init["runtime_env"] = _ship_code_runtime_env()
    else:  # a new local Ray, even where RAY_ADDRESS or a `ray start` cluster exists
        init["address"] = "local"
        if args.num_cpus is not None:
            init["num_cpus"] = args.num_cpus
    ray.init(**init)
    return True


def _run_info(
    args: argparse.Namespace, options: dict[str, Any], env: dict[str, int]
) -> dict[str, Any]:
    """The run's settings, as written to ``config.json`` (``env``: from :func:`_probe_env`)."""
    import ray

    import setagg_env

    return {
        "algo": "ppo",
        "framework": "rllib",
        "api_stack": "new",
        "policy_id": POLICY_ID,
        "checkpoint": "checkpoint",
        "rl_module": f"checkpoint/learner_group/learner/rl_module/{POLICY_ID}",
        "scenario": args.scenario,
        "env_options": options,
        **env,
        "args": vars(args),
        "versions": {
            "ray": ray.__version__,
            "setagg_env": getattr(setagg_env, "__version__", None),
            "python": sys.version.split()[0],
        },
        "ray_address": args.address,
    }


def _iterate(algo: Any, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """The training iterations: one line per iteration to ``metrics.jsonl`` and stdout, a
    checkpoint every ``--checkpoint-every``; returns the last iteration's summary."""
    from tqdm import tqdm

    last: dict[str, Any] = {}
    bar = tqdm(
        range(1, args.iterations + 1),
        desc=f"PPO {args.scenario}",
        unit="it",
        disable=args.no_progress,
        file=sys.stderr,
    )
    with (out / "metrics.jsonl").open("w") as log:
        for it in bar:
            last = summarize(algo.train())
            last["iteration"] = it
            log.write(json.dumps(last) + "\n")
            log.flush()
            bar.set_postfix(
                reward=fmt(last["episode_return_mean"], ".4g"),
                per_agent=fmt(last["agent_return_mean"], ".4g"),
            )
            tqdm.write(
                f"iter {it}/{args.iterations}  episode_return_mean="
                f"{fmt(last['episode_return_mean'], '.4g')}  per_agent="
                f"{fmt(last['agent_return_mean'], '.4g')}  episodes={fmt(last['episodes'], '.4g')}  "
                f"env_steps={fmt(last['env_steps'], '.4g')}",
                file=sys.stdout,
            )
            if args.checkpoint_every and it % args.checkpoint_every == 0:
                save_checkpoint(algo, out)
    return last


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Run the training; returns the summary written to ``config.json`` (plus ``last``)."""
    import ray

    if args.iterations < 1:
        raise ValueError(f"--iterations must be >= 1, got {args.iterations}")
    if args.num_env_runners < 0:
        raise ValueError(f"--num-env-runners must be >= 0, got {args.num_env_runners}")
    options = env_options(args)
    env = _probe_env(options)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    started = _init_ray(args)
    config = build_config(args, options)
    run_info = _run_info(args, options, env)
    (out / "config.json").write_text(json.dumps(run_info, indent=2, default=str) + "\n")

    algo = config.build_algo() if hasattr(config, "build_algo") else config.build()
    t0 = time.perf_counter()
    try:
        last = _iterate(algo, args, out)
        ckpt = save_checkpoint(algo, out)
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    run_info["train_time_s"] = time.perf_counter() - t0
    run_info["last"] = last
    (out / "config.json").write_text(json.dumps(run_info, indent=2, default=str) + "\n")
    print(f"checkpoint: {ckpt}")
    return run_info


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        import ray  # noqa: F401
    except ImportError:
        parser.error('needs the rllib extra: pip install -e ".[rllib]"')
    try:
        env_options(args)
        _hidden(args.hidden)
    except ValueError as exc:
        parser.error(str(exc))
    train(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
