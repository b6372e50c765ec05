"""Train a parameter-shared policy with stable-baselines3 against the analytic laws.

``python -m training.train --seed 0 --out runs/fixed-wide-s0`` (the shipped default:
training/configs/default.yaml; ``--config FILE``, ``--option action=residual``,
``--set ppo.learning_rate=1e-4`` change it)

Every agent of every env is one slot of :class:`setagg_env.envs.vec_env.SetAggVecEnv` (parameter
sharing); the env's ``action=`` map says what an action means. Training episodes come from the
training seed split; the periodic validation (deterministic and stochastic) uses the validation
split and keeps the best model folder in ``best/``; report results on the test split with
``python -m training.report`` or ``python -m baselines.evaluate``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import functools
import json
import shutil
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from baselines.evaluate import (
    SEED_SPLITS,
    make_policy,
    rank_key,
    run_episodes,
    run_many,
    split_seeds,
)
from baselines.policies import ExpertPolicy, SB3Policy, log_features
from setagg_env.envs.vec_env import SetAggVecEnv
from setagg_env.formatting import fmt, json_clean
from setagg_env.options import merge_env, parse_options

from .config import load_config, schema_defaults, validation_env
from .overlap import overlap_update


def linear_schedule(value: float):
    """Learning rate decaying linearly from ``value`` to 0 over training."""

    def f(progress_remaining: float) -> float:
        return progress_remaining * value

    return f


def _log_features_wrapper(venv: Any, scale: float) -> Any:
    """``venv`` whose observations carry :func:`~baselines.policies.log_features` at ``scale``."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class LogFeatures(VecEnvWrapper):
        def __init__(self, venv: Any) -> None:
            d = venv.observation_space.shape[0]
            space = gym.spaces.Box(-np.inf, np.inf, (2 * d,), np.float32)
            super().__init__(venv, observation_space=space)

        def reset(self) -> Any:
            return log_features(self.venv.reset(), scale)

        def step_wait(self) -> Any:
            obs, rew, done, infos = self.venv.step_wait()
            for i in infos:  # SB3 bootstraps truncated episodes from this one
                if "terminal_observation" in i:
                    i["terminal_observation"] = log_features(i["terminal_observation"], scale)
            return log_features(obs, scale), rew, done, infos

    return LogFeatures(venv)


#: seeds between two tries' training episodes inside a seed's block of 10,000 (``tries``)
TRY_STRIDE = 1_000


def make_vec_env(cfg: dict[str, Any], seed: int, normalize: bool = True, attempt: int = 0):
    """The training VecEnv: every agent of every env one slot (the env applies the ``action=``
    map), then VecMonitor, :func:`~baselines.policies.log_features` (``normalize.log_features``)
    and (``cfg["normalize"]``) VecNormalize on top. Its episodes start at seed
    ``10_000·seed + 1_000·attempt`` of the training split (``attempt``: the try, ``tries``)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = SetAggVecEnv(num_envs=cfg["num_envs"], **dict(cfg["env"]))
    venv.seed(SEED_SPLITS["train"] + 10_000 * seed + TRY_STRIDE * attempt)
    venv = VecMonitor(venv)
    nz = cfg.get("normalize") or {}
    if nz.get("log_features") is not None:
        venv = _log_features_wrapper(venv, float(nz["log_features"]))
    if normalize and (nz.get("obs") or nz.get("reward")):
        gamma = cfg[cfg["algo"]]["gamma"]
        venv = VecNormalize(
            venv,
            norm_obs=bool(nz.get("obs")),
            norm_reward=bool(nz.get("reward")),
            clip_obs=float(nz.get("clip_obs", 10.0)),
            gamma=gamma,
        )
    return venv


@functools.cache
def _done_slots_only(cls: type) -> type:
    """``cls`` whose ``_update_info_buffer`` reads the infos of the slots that ended only.

    SB3's reads all ``num_envs × n`` infos every step (7.5 % of a rollout of the default in
    cProfile); ``VecMonitor`` puts ``"episode"`` in an info only when its slot ends, and SB3
    counts ``"is_success"`` only then, so the buffers are the same
    (``tests/test_training.py::test_done_slots_only_keeps_the_episode_buffers``)."""

    import numpy as np

    def _update_info_buffer(self: Any, infos: list[dict[str, Any]], dones: Any = None) -> None:
        if dones is None:
            return cls._update_info_buffer(self, infos, dones)
        idx = np.flatnonzero(dones)
        if idx.size:
            cls._update_info_buffer(self, [infos[i] for i in idx], np.ones(idx.size, bool))

    return type(cls.__name__, (cls,), {"_update_info_buffer": _update_info_buffer})


def build_model(cfg: dict[str, Any], venv: Any, seed: int, tb: str | None):
    """A fresh SB3 PPO or SAC model with the config's hyperparameters."""
    from stable_baselines3 import PPO, SAC

    from .nets import ACTIVATIONS

    algo = cfg["algo"]
    classes = {"ppo": _done_slots_only(PPO), "sac": _done_slots_only(SAC)}
    if algo not in classes:
        raise ValueError(f"algo must be ppo or sac, got {algo!r}")
    p = dict(cfg[algo])
    net = p.pop("net_arch")
    lr = p.pop("learning_rate")
    sched = p.pop("lr_schedule", "linear")
    act = ACTIVATIONS[p.pop("activation", "tanh")]
    pk: dict[str, Any] = {"net_arch": net, "activation_fn": act}
    compiled = overlap = False  # ppo.compile, ppo.overlap (SAC has no such keys)
    if algo == "ppo":
        pk["log_std_init"] = p.pop("log_std_init", 0.0)
        p.pop("log_std_final", None)  # the σ schedule is a callback: _log_std_schedule
        p.pop("log_std_frac", None)
        if not p.get("use_sde"):
            p.pop("sde_sample_freq", None)
        compiled = p.pop("compile", False)
        overlap = p.pop("overlap", False)
    model = classes[algo](
        "MlpPolicy",
        venv,
        learning_rate=linear_schedule(lr) if sched == "linear" else lr,
        seed=seed,
        verbose=0,
        tensorboard_log=tb,
        device="cpu",
        policy_kwargs=pk,
        **p,
    )
    _ppo_passes(model, compiled, overlap)
    return model


def _ppo_passes(model: Any, compiled: bool, overlap: bool) -> None:
    """``ppo.compile``, then ``ppo.overlap`` (its behaviour copy compiled too), on a built or
    resumed PPO model."""
    if compiled:
        compile_policy(model.policy)
    if overlap:
        overlap_update(model, compiled)


def check_compiler() -> None:
    """``ValueError`` unless torch's inductor finds a C++ compiler (``ppo.compile``)."""
    from torch._inductor import cpp_builder, exc

    try:
        cpp_builder.get_cpp_compiler()
    except exc.InvalidCxxCompiler:
        raise ValueError(
            "ppo.compile: true needs a C++ compiler for torch.compile (g++, or the one named by "
            "$CXX); install one or set ppo.compile: false (--set ppo.compile=false)"
        ) from None


def compile_policy(policy: Any) -> None:
    """``torch.compile`` the two passes PPO spends its time in: the rollout's ``forward`` and
    the update's ``evaluate_actions`` (forward and backward). The module, its parameters and
    what ``save`` writes are unchanged; values agree with the eager passes to float32 rounding
    (tests/test_training.py). Refused (:func:`check_compiler`) without a C++ compiler."""
    import torch as th

    check_compiler()
    policy.forward = th.compile(policy.forward)
    policy.evaluate_actions = th.compile(policy.evaluate_actions)


def _normalizer(model: Any) -> Any:
    from stable_baselines3.common.vec_env import VecNormalize

    e = model.get_env()
    while e is not None and not isinstance(e, VecNormalize):
        e = getattr(e, "venv", None)
    return e


def save_model(model: Any, folder: Path, cfg: dict[str, Any]) -> Path:
    """A model folder: ``folder/model.zip``, ``vecnormalize.pkl`` (the observation statistics at
    save time, where the run normalizes) and ``config.yaml`` (the run's config)."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    vn = _normalizer(model)
    if vn is not None:
        vn.save(str(folder / "vecnormalize.pkl"))
    write_model_config(folder, cfg)
    return folder / "model.zip"


def write_model_config(folder: Path, cfg: dict[str, Any], note: str = "") -> None:
    """``folder/config.yaml``: ``cfg`` (its ``seed`` in the header line, with ``note``)."""
    import yaml

    cfg = dict(cfg)
    seed = cfg.pop("seed", None)
    head = f"# written by training.train (seed {seed}, commit {_commit()}{note}); reload with --config\n"
    (folder / "config.yaml").write_text(head + yaml.safe_dump(json_clean(cfg), sort_keys=False))


def checkpoint_folder(out: Path, steps: int) -> Path:
    """The model folder of the checkpoint validated at ``steps`` agent-steps of run ``out``."""
    return out / "checkpoints" / f"model_{steps}_steps"


def checkpoint_folders(run: Path) -> list[tuple[int, Path]]:
    """A run's checkpoint model folders as ``(steps, folder)``, in training order."""
    found = [(int(f.name.split("_")[1]), f) for f in (run / "checkpoints").glob("model_*_steps")]
    return sorted(f for f in found if f[1].is_dir())


@functools.lru_cache(maxsize=1)
def _commit() -> str:
    """HEAD when the run first saves (at its step-0 validation: the code it started from)."""
    from training.config import code_commit

    return code_commit()


def _write_eval_csv(path: Path, rows: list[dict[str, float]]) -> None:
    """All validation rows so far, the last row's keys as the header."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[-1]))
        w.writeheader()
        w.writerows(rows)


def _eval_line(row: dict[str, float], steps: int, stochastic: bool) -> str:
    """The log line of one validation row."""
    extra = ""
    if stochastic:
        extra = (
            f" | stochastic: success {row['stoch_success_rate']:.2f}, time to eps "
            f"{fmt(row['stoch_time_to_eps_mean'])} s"
        )
    return (
        f"[{row['wall_s']:6.0f}s] {steps:>10d} agent-steps: success "
        f"{row['success_rate']:.2f}, time to eps {fmt(row['time_to_eps_mean'])} s, "
        f"energy {fmt(row['energy_mean'])}, final dist {fmt(row['final_dist_mean'])}"
        + (f", margin {row['margin']:.3f}" if "margin" in row else "")
        + extra
    )


@contextlib.contextmanager
def _rng_kept() -> Iterator[None]:
    """Restore the global random states (torch, NumPy, ``random``) on exit: the stochastic
    validation samples from torch's generator, which PPO's rollouts and minibatches share."""
    import random

    import numpy as np
    import torch as th

    # SB3 shuffles minibatches with NumPy's legacy global generator: that is the state kept
    states = th.get_rng_state(), np.random.get_state(), random.getstate()  # noqa: NPY002
    try:
        yield
    finally:
        th.set_rng_state(states[0])
        np.random.set_state(states[1])  # noqa: NPY002
        random.setstate(states[2])


def _callback(
    cfg: dict[str, Any], out: Path, n_slots: int, seed: int, refs: dict[str, Any] | None = None
):
    """The validation callback; ``refs`` holds the expert's validation summary and the analytic
    front once computed (filled on first use; ``_train_tries`` hands one to every try)."""
    from stable_baselines3.common.callbacks import BaseCallback

    refs = {} if refs is None else refs

    env_opts = validation_env(cfg)
    seeds = split_seeds("validation", cfg["eval_episodes"])
    every = max(1, cfg["eval_every"] // n_slots)
    limit = cfg.get("time_limit_s")

    class EvalVsExpert(BaseCallback):
        """Periodic validation (deterministic and, optionally, stochastic) next to the expert;
        keeps the best deterministic model in ``best/``: by success, then time to ε, or (``select:
        margin``) by success, then the margin against the analytic front on the same seeds. Each
        validated model is also kept as a model folder ``checkpoints/model_<steps>_steps/``
        (model, observation statistics, config: it evaluates and resumes like ``best/``)."""

        def _on_training_start(self) -> None:
            self.t0 = time.time()
            self.best: tuple[float, float] | None = None
            self.rows: list[dict[str, float]] = []
            if "expert" not in refs:
                pol = make_policy("expert", env_opts)
                refs["expert"] = run_episodes(pol, seeds, env_opts).summary()
            self.expert = refs["expert"]
            print(
                f"expert on validation seeds: success {self.expert['success_rate']:.2f}, "
                f"time to eps {fmt(self.expert['time_to_eps_mean'])} s",
                flush=True,
            )
            self.grid = None
            if cfg.get("select") == "margin":
                from baselines.evaluate import analytic_front

                if "grid" in refs:
                    print("analytic front on validation seeds: the first try's", flush=True)
                else:
                    t = time.time()
                    refs["grid"] = analytic_front(env_opts, seeds, **select_front_args(cfg))
                    print(
                        f"analytic front on validation seeds: {time.time() - t:.0f} s", flush=True
                    )
                self.grid = refs["grid"]
            self._evaluate()

        def _policy(self, deterministic: bool) -> SB3Policy:
            vn = _normalizer(self.model)
            lf = cfg["normalize"].get("log_features")
            return SB3Policy(
                self.model, deterministic=deterministic, normalizer=vn, log_features=lf
            )

        def _evaluate(self) -> None:
            with _rng_kept():  # training draws the same numbers whatever validation does
                self._validate()

        def _validate(self) -> None:
            t_eval = time.time()
            # the deterministic and the stochastic pass side by side in one env batch
            pols = [self._policy(True)] + [self._policy(False)] * bool(cfg["eval_stochastic"])
            s, *st = [eb.summary() for eb in run_many(pols, seeds, env_opts)]
            row = {"timesteps": int(self.num_timesteps), "wall_s": time.time() - self.t0, **s}
            if st:
                row.update({f"stoch_{k}": v for k, v in st[0].items()})
            row["eval_s"] = time.time() - t_eval
            self.rows.append(row)
            for k in ("success_rate", "time_to_eps_mean", "final_dist_mean", "energy_mean"):
                self.logger.record(f"eval/{k}", s[k])
            if self.grid is not None:
                from baselines.evaluate import beats_front

                row["margin"] = beats_front(s, self.grid)["factor"]
            key = selection_key(s, row.get("margin"))
            ck = checkpoint_folder(out, int(self.num_timesteps))
            save_model(self.model, ck, {**cfg, "seed": seed})
            if self.best is None or key > self.best:
                self.best = key
                shutil.copytree(ck, out / "best", dirs_exist_ok=True)
            _write_eval_csv(out / "eval.csv", self.rows)
            print(_eval_line(row, self.num_timesteps, cfg["eval_stochastic"]), flush=True)

        def _on_step(self) -> bool:
            if self.n_calls % every == 0:
                self._evaluate()
            if limit is not None and time.time() - self.t0 > limit:
                print(f"time limit {limit:g} s reached at {self.num_timesteps} agent-steps")
                return False
            return True

    return EvalVsExpert()


def select_front_args(cfg: dict[str, Any]) -> dict[str, Any]:
    """``analytic_front``'s grid arguments from the config's ``select_grid`` (the front that
    ``select: margin`` ranks checkpoints against)."""
    g = cfg["select_grid"]
    out: dict[str, Any] = {}
    if g["k"] is not None:
        out["k_grid"] = tuple(g["k"])
    if g["position_gain"] is not None:
        out["gain_grid"] = tuple(g["position_gain"])
    if g["law"]:
        out["law_grid"] = {name: tuple(v) for name, v in g["law"].items()}
    return out


def _check_select_grid(cfg: dict[str, Any]) -> None:
    """Every law of the selection front accepts ``select_grid.law``'s parameters, before any
    work (``baselines.evaluate.check_front``)."""
    if cfg["select"] != "margin" or not cfg["select_grid"]["law"]:
        return
    from baselines.evaluate import check_front

    try:
        check_front(cfg["env"], law_grid=select_front_args(cfg)["law_grid"])
    except ValueError as exc:
        raise ValueError(f"select_grid.law: {exc}") from None


def selection_key(s: dict[str, float], margin: float | None = None) -> tuple[float, ...]:
    """The order of ``best/``: success, then (``select: margin``) the margin against the
    validation front, then time to ε. The margin is ``inf`` where no grid point has the
    checkpoint's success (a 32-episode front on collision-complete has none at 1.00): time
    then breaks the tie instead of the first such checkpoint being kept."""
    if margin is None:
        return rank_key(s)
    return (s["success_rate"], margin, rank_key(s)[1])


def log_std_at(cfg: dict[str, Any], steps: int, elapsed_s: float) -> float:
    """log σ of the σ schedule (``ppo.log_std_final``) after ``steps`` agent-steps and
    ``elapsed_s`` seconds: linear from ``log_std_init`` to ``log_std_final`` over the first
    ``log_std_frac`` of ``timesteps`` or of ``time_limit_s``, whichever ends first, then
    constant."""
    p = cfg["ppo"]
    frac = steps / cfg["timesteps"]
    if cfg.get("time_limit_s"):
        frac = max(frac, elapsed_s / cfg["time_limit_s"])
    a, b = p["log_std_init"], p["log_std_final"]
    return a + (b - a) * min(frac / p["log_std_frac"], 1.0)


def _log_std_schedule(cfg: dict[str, Any]):
    """The σ schedule (``ppo.log_std_final``): before each rollout, log σ (the Gaussian's, or
    gSDE's matrix of scales) is set to :func:`log_std_at` and the noise resampled; log σ is not
    trained. On ``--resume`` the agent-steps carry over and the clock restarts."""
    from stable_baselines3.common.callbacks import BaseCallback

    class LogStdSchedule(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.time()
            self.model.policy.log_std.requires_grad_(False)

        def _on_rollout_start(self) -> None:
            v = log_std_at(cfg, int(self.num_timesteps), time.time() - self.t0)
            self.model.policy.log_std.data.fill_(v)
            if self.model.use_sde:
                self.model.policy.reset_noise(self.training_env.num_envs)
            self.logger.record("train/log_std_scheduled", v)

        def _on_step(self) -> bool:
            return True

    return LogStdSchedule()


def _tensorboard_dir(out: Path) -> str | None:
    """``out/tb`` where tensorboard is installed, else None (no logging)."""
    try:
        import tensorboard  # noqa: F401

        return str(out / "tb")
    except ImportError:
        return None


def _resume_model(resume: str, venv: Any) -> Any:
    """The checkpoint ``resume`` (a model folder or its ``.zip``) on ``venv``, with the
    observation statistics saved beside it, as the class ``build_model`` trains."""
    from baselines.policies import load_sb3, normalizer_file

    pkl = normalizer_file(resume)  # refuses a normalized model without its statistics
    model = load_sb3(resume)
    model.__class__ = _done_slots_only(type(model))
    model.set_env(venv)
    vn = _normalizer(model)
    if vn is not None and pkl is None:
        raise ValueError(
            f"--resume {resume!r}: this config normalizes observations but no vecnormalize.pkl "
            "is beside the checkpoint; resume from a model folder (runs/NAME/best or "
            "runs/NAME/checkpoints/model_<steps>_steps)"
        )
    if vn is not None:  # continue from the saved statistics
        from baselines.policies import load_normalizer

        saved = load_normalizer(pkl)
        vn.obs_rms, vn.ret_rms = saved.obs_rms, saved.ret_rms
    return model


def _warm_start(
    model: Any, cfg: dict[str, Any], seed: int, progress: bool, t_start: float
) -> dict[str, Any]:
    """Behaviour cloning of the expert (then DAgger rounds) into ``model``; returns its info."""
    from baselines.evaluate import make_core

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

        teacher = ExpertPolicy(make_core({**cfg["env"], "action": "torque"}, 1))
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
    info = {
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
    return info


def train(
    cfg: dict[str, Any],
    out: Path,
    seed: int = 0,
    resume: str | None = None,
    progress: bool = True,
    attempt: int = 0,
    refs: dict[str, Any] | None = None,
) -> Path:
    """Train, evaluate periodically; write ``model.zip`` (final) and ``best/`` (the model folder
    selected on validation: ``model.zip``, ``vecnormalize.pkl``, ``config.yaml``), ``eval.csv``
    and ``train_info.json``. ``tries`` > 1: :func:`_train_tries`; ``attempt``: which try this
    is (its training episodes and torch seed); ``refs``: the validation references of an
    earlier try of the same run (the expert's summary, the analytic front), reused."""
    import torch as th

    if cfg["tries"] > 1:
        if resume:
            raise ValueError(
                f"--resume continues one run, and tries is {cfg['tries']}: resume a try's "
                "folder (runs/NAME/tries/try-<i>/...) with --set tries=1"
            )
        return _train_tries(cfg, out, seed, progress)

    th.set_num_threads(cfg["threads"])
    if cfg["algo"] == "ppo" and cfg["ppo"]["overlap"] and cfg["threads"] > 1:
        warnings.warn(
            f"ppo.overlap with threads {cfg['threads']}: the update's and the rollout's torch "
            "thread pools contend for the cores (3x slower than threads: 1 on this project's "
            "2-core machine, docs/learning/fixed.md 'The update beside the rollout'); set "
            "threads: 1",
            stacklevel=2,
        )
    from baselines.evaluate import make_core

    make_core(cfg["env"], 1)  # validate the env options (action= included) before any work
    _check_select_grid(cfg)
    _write_run_config(out, cfg, seed)
    venv = make_vec_env(cfg, seed, attempt=attempt)
    n_slots = venv.num_envs
    tb = _tensorboard_dir(out)
    t_start = time.time()
    info: dict[str, Any] = {}
    if resume:
        model = _resume_model(resume, venv)
        if cfg["algo"] == "ppo":
            _ppo_passes(model, cfg["ppo"]["compile"], cfg["ppo"]["overlap"])
    else:
        model = build_model(cfg, venv, seed + TRY_STRIDE * attempt, tb)
        torque = (cfg["env"].get("action") or "torque") in ("torque", {"type": "torque"})
        if cfg["bc_episodes"] > 0 and torque:
            info["bc"] = _warm_start(model, cfg, seed, progress, t_start)
    remaining = cfg["timesteps"] - (model.num_timesteps if resume else 0)
    callback = _callback(cfg, out, n_slots, seed, refs)
    if cfg["algo"] == "ppo" and cfg["ppo"]["log_std_final"] is not None:
        from stable_baselines3.common.callbacks import CallbackList

        callback = CallbackList([_log_std_schedule(cfg), callback])
    model.learn(
        total_timesteps=max(remaining, 1),
        callback=callback,
        progress_bar=progress,
        reset_num_timesteps=not resume,
        tb_log_name=cfg["algo"],
    )
    save_model(model, out, {**cfg, "seed": seed})
    info["wall_s"] = time.time() - t_start
    info["timesteps"] = int(model.num_timesteps)
    (out / "train_info.json").write_text(json.dumps(info, indent=2))
    print(
        f"done in {info['wall_s']:.0f} s: {out / 'model.zip'} (best on validation: {out / 'best'})"
    )
    return out / "model.zip"


def _write_run_config(out: Path, cfg: dict[str, Any], seed: int) -> None:
    """``out/config.json``: the run's whole config and seed, written before any training."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({**cfg, "seed": seed}, indent=2, default=str))


def best_validation(run: Path, cfg: dict[str, Any]) -> tuple[dict[str, float], tuple]:
    """The ``eval.csv`` row of a run's ``best/`` and its :func:`selection_key` (the first row
    with the largest key, as the validation callback keeps it)."""
    import numpy as np

    with open(run / "eval.csv") as f:
        rows = [{k: float(v) if v else np.nan for k, v in r.items()} for r in csv.DictReader(f)]
    margin = cfg.get("select") == "margin"
    keys = [selection_key(r, r.get("margin") if margin else None) for r in rows]
    i = keys.index(max(keys))
    return rows[i], keys[i]


def _train_tries(cfg: dict[str, Any], out: Path, seed: int, progress: bool) -> Path:
    """``tries``: the recipe trained ``tries`` times into ``out/tries/try-<i>/`` (try i: training
    episodes 1,000·i seeds further into the seed's block, torch seed ``seed + 1000·i``, a
    ``time_limit_s / tries`` share of the time limit); the try whose ``best/`` ranks first on
    validation (:func:`best_validation`) is the run: its ``best/``, final model, statistics,
    ``eval.csv`` and ``checkpoints/`` are copied into ``out``; ``out/tries.json`` lists every
    try. The validation episodes are the same for every try, so the expert's validation and the
    analytic front are computed once, in the first try's time."""
    n = cfg["tries"]
    one = {**cfg, "tries": 1}
    if cfg.get("time_limit_s"):
        one["time_limit_s"] = cfg["time_limit_s"] / n
    _write_run_config(out, cfg, seed)
    t0 = time.time()
    tries: list[dict[str, Any]] = []
    keys: list[tuple] = []
    refs: dict[str, Any] = {}
    for i in range(n):
        sub = out / "tries" / f"try-{i}"
        print(f"try {i + 1} of {n}: {sub}", flush=True)
        train(one, sub, seed=seed, progress=progress, attempt=i, refs=refs)
        row, key = best_validation(sub, cfg)
        keys.append(key)
        info = json.loads((sub / "train_info.json").read_text())
        tries.append({"try": i, "folder": f"tries/try-{i}", "best_timesteps": int(row["timesteps"]),
                      **{k: row[k] for k in ("success_rate", "time_to_eps_mean", "energy_mean")},
                      "margin": row.get("margin"), "wall_s": info["wall_s"],
                      "timesteps": info["timesteps"]})  # fmt: skip
    chosen = keys.index(max(keys))
    src = out / tries[chosen]["folder"]
    for name in ("best", "checkpoints"):
        shutil.rmtree(out / name, ignore_errors=True)
        shutil.copytree(src / name, out / name)
    for name in ("model.zip", "vecnormalize.pkl", "eval.csv"):
        if (src / name).is_file():
            shutil.copy2(src / name, out / name)
    # best/ is the run's selected model: its config is the recipe (tries: n), not the try's
    write_model_config(out / "best", {**cfg, "seed": seed}, f"; try {chosen} of {n}")
    info = {"wall_s": time.time() - t0, "timesteps": sum(t["timesteps"] for t in tries),
            "tries": n, "chosen": chosen}  # fmt: skip
    (out / "train_info.json").write_text(json.dumps(info, indent=2))
    (out / "tries.json").write_text(
        json.dumps(json_clean({"chosen": chosen, "tries": tries}), indent=2)
    )
    for t in tries:
        print(f"try {t['try']}: best on validation at {t['best_timesteps']} agent-steps, success "
              f"{t['success_rate']:.2f}, time to eps {fmt(t['time_to_eps_mean'])} s, margin "
              f"{fmt(t['margin'])}" + ("  <- the run's" if t["try"] == chosen else ""))  # fmt: skip
    print(f"done in {info['wall_s']:.0f} s ({n} tries): {out / 'best'} is try {chosen}'s best/")
    return out / "model.zip"


#: command-line flags that each set one training-config key: (flag, key, type, help)
CONFIG_FLAGS = (
    ("--timesteps", "timesteps", int, "agent-steps"),
    ("--num-envs", "num_envs", int, "parallel envs"),
    (
        "--bc-episodes",
        "bc_episodes",
        int,
        "expert episodes for an imitation warm start, torque space only",
    ),
    ("--dagger-rounds", "dagger_rounds", int, "DAgger rounds after cloning"),
    ("--eval-every", "eval_every", int, "agent-steps between validation evaluations"),
    ("--eval-episodes", "eval_episodes", int, "validation episodes per evaluation"),
    ("--time-limit", "time_limit_s", float, "seconds of training before a clean stop"),
    ("--tries", "tries", int, "independent tries of the recipe; the best on validation is kept"),
    ("--threads", "threads", int, "torch threads"),
)


def main(argv: list[str] | None = None) -> int:
    d = schema_defaults()
    ap = argparse.ArgumentParser(
        prog="python -m training.train",
        description=__doc__.split("\n\n")[0],
        epilog="Defaults shown are training/configs/default.yaml's; --config and --option "
        "override them (the command line last).",
    )
    ap.add_argument("--config", default=None, help="YAML file over the default config")
    ap.add_argument("--algo", choices=["ppo", "sac"], default=None, help=f"(default: {d['algo']})")
    ap.add_argument(
        "--scenario", default=None, help=f"scenario name or file (default: {d['env']['scenario']})"
    )
    ap.add_argument(
        "--seed",
        type=int,
        default=0,
        help="training seed: picks the training-seed block (default: 0)",
    )
    ap.add_argument("--out", default="runs/train", help="output folder (default: runs/train)")
    for flag, key, typ, what in CONFIG_FLAGS:
        ap.add_argument(flag, type=typ, default=None, help=f"{what} (default: {d[key]})")
    ap.add_argument(
        "--option",
        action="append",
        default=[],
        help="env option key=value (YAML value; dotted keys nest: action.type=gains), repeatable",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="training config key=value (dotted: ppo.learning_rate=1e-4), repeatable",
    )
    ap.add_argument(
        "--resume",
        default=None,
        help="model folder (e.g. runs/NAME/checkpoints/model_<steps>_steps) to continue from",
    )
    ap.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = ap.parse_args(argv)
    try:
        env_over = parse_options(args.option)
        if args.scenario:
            env_over["scenario"] = args.scenario
        sets = parse_options(args.set, flag="--set")
        flags = {"algo": args.algo}
        for flag, key, _, _ in CONFIG_FLAGS:
            flags[key] = getattr(args, flag[2:].replace("-", "_"))
        over = {**sets, **{k: v for k, v in flags.items() if v is not None}}
        if env_over:
            over["env"] = merge_env(sets.get("env") or {}, env_over)
        cfg = load_config(args.config, **over)
        train(
            cfg,
            Path(args.out),
            seed=args.seed,
            resume=args.resume,
            progress=not args.no_progress,
        )
    except ValueError as exc:
        print(f"error: {exc}")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
