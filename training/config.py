"""Training configuration: a typed schema (dataclasses) filled from the shipped YAML default, a
user file and command-line overrides, in that order.

Every value is checked at load: numbers are coerced where that loses nothing (``2e6`` → the
int 2000000; an int where a float is expected), anything else is refused with a ``ValueError``
naming the key (``ppo.learning_rate``); unknown keys are refused with the valid ones. YAML is
read with YAML 1.2 floats (``3e-5`` is a float). The env options (``env:``) are checked by the
env itself (``EnvConfig``) when training starts. :func:`load_config` returns the plain dict
that the trainer reads (``asdict`` of :class:`TrainConfig`).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from setagg_env.options import load_yaml_file, merge, merge_env

DEFAULT = Path(__file__).with_name("configs") / "default.yaml"


@dataclass
class PPOConfig:
    """SB3 PPO hyperparameters (``learning_rate`` decays linearly to 0 when ``lr_schedule`` is
    ``linear``)."""

    learning_rate: float = 3e-4
    lr_schedule: str = "linear"
    n_steps: int = 128
    batch_size: int = 8192
    n_epochs: int = 4
    gamma: float = 0.995
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    target_kl: float | None = None
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    activation: str = "tanh"
    log_std_init: float = 0.0
    #: σ schedule: log σ moves linearly from ``log_std_init`` to this value over the run (by
    #: agent-steps of ``timesteps`` or seconds of ``time_limit_s``, whichever ends first) and is
    #: not learned; ``None`` (default): log σ is a learned parameter
    log_std_final: float | None = None
    #: the fraction of the run (agent-steps or seconds) over which the σ schedule moves; log σ
    #: stays at ``log_std_final`` after it (1.0: over the whole run)
    log_std_frac: float = 1.0
    use_sde: bool = False
    sde_sample_freq: int = -1
    #: ``torch.compile`` the policy's rollout forward pass and the update's ``evaluate_actions``
    #: (inductor, needs a C++ compiler: ``g++`` or ``$CXX``); same values to float32 rounding
    compile: bool = False
    #: update beside the next rollout in a second thread, each rollout collected by the policy
    #: one update behind (``training.overlap``; two cores, ``threads: 1``)
    overlap: bool = False


@dataclass
class SACConfig:
    """SB3 SAC hyperparameters."""

    learning_rate: float = 3e-4
    lr_schedule: str = "linear"
    buffer_size: int = 1_000_000
    batch_size: int = 1024
    learning_starts: int = 10_000
    train_freq: int = 1
    gradient_steps: int = 1
    gamma: float = 0.995
    net_arch: list[int] = field(default_factory=lambda: [256, 256])
    activation: str = "relu"


@dataclass
class NormalizeConfig:
    """VecNormalize: running observation (and return) statistics, saved beside the model as
    ``vecnormalize.pkl`` and applied by ``SB3Policy`` at evaluation."""

    obs: bool = True
    reward: bool = False
    clip_obs: float = 10.0
    #: append ``sign(x)·log1p(|x|/log_features)`` of every observation entry before the
    #: statistics (``baselines.policies.log_features``): resolution across the decades of the
    #: errors; ``None`` (default): the observation as the env gives it
    log_features: float | None = None

    def __post_init__(self) -> None:
        if self.log_features is not None and not self.log_features > 0:
            raise ValueError(
                f"log_features must be a positive scale (e.g. 0.01) or null, got {self.log_features}"
            )


@dataclass
class SelectGrid:
    """The analytic front that ``select: margin`` ranks checkpoints against
    (``baselines.evaluate.analytic_front`` on the validation seeds): ``k`` and ``position_gain``
    (null: the issue's grid, ``K_GRID`` × ``GAIN_GRID``) and ``law``, more law parameters with
    their values (``{R: [0.5, 0.75]}``: control3's barrier radius)."""

    k: list[float] | None = None
    position_gain: list[float] | None = None
    law: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("k", "position_gain"):
            v = getattr(self, name)
            if v is not None and (not v or min(v) <= 0):
                raise ValueError(
                    f"{name} must be a non-empty list of positive numbers or null "
                    f"(the issue's grid), got {v!r}"
                )
        for name, v in self.law.items():
            ok = isinstance(v, list | tuple) and len(v) > 0
            ok = ok and all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
            if not ok:
                raise ValueError(
                    f"law.{name} must be a non-empty list of finite numbers "
                    f"(e.g. [0.5, 0.75]), got {v!r}"
                )


@dataclass
class TrainConfig:
    """Everything ``python -m training.train`` reads (README "Training")."""

    algo: str = "ppo"
    bc_episodes: int = 0
    bc_epochs: int = 20
    bc_lr: float = 1e-3
    bc_log_std: float = -3.0
    dagger_rounds: int = 0
    dagger_episodes: int = 16
    dagger_epochs: int = 8
    num_envs: int = 64
    timesteps: int = 20_000_000
    eval_every: int = 2_000_000
    eval_episodes: int = 16
    eval_stochastic: bool = True
    #: validation episode length in env steps (the expert's, the front's and the checkpoints'
    #: validation episodes); ``None`` (default): the training env's ``max_cycles``
    eval_max_cycles: int | None = None
    time_limit_s: float | None = None
    #: independent tries of the whole recipe in one run (try i: its own training episodes and
    #: torch seed; each with ``time_limit_s / tries``); the try whose ``best/`` ranks first on
    #: validation is the run (``training.train._train_tries``)
    tries: int = 1
    #: torch threads for the policy's forward passes and the PPO update (the env steps on its own)
    threads: int = 1
    #: checkpoint selection on validation: ``time`` (success, then time to ε) or ``margin``
    #: (success, then the margin against the analytic front on the validation seeds)
    select: str = "time"
    select_grid: SelectGrid = field(default_factory=SelectGrid)
    env: dict[str, Any] = field(default_factory=dict)
    normalize: NormalizeConfig = field(default_factory=NormalizeConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)

    def __post_init__(self) -> None:
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"algo must be ppo or sac, got {self.algo!r}")
        for name in ("num_envs", "timesteps", "eval_every", "eval_episodes", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 1 <= self.tries <= 10:
            raise ValueError(
                f"tries must be 1-10 (try i's training episodes start 1,000·i seeds into the "
                f"seed's block of 10,000), got {self.tries}"
            )
        if self.time_limit_s is not None and not 0 < self.time_limit_s < math.inf:
            raise ValueError(
                f"time_limit_s must be a positive number of seconds, or null for no limit, "
                f"got {self.time_limit_s}"
            )
        if self.eval_max_cycles is not None and self.eval_max_cycles < 1:
            raise ValueError(
                f"eval_max_cycles must be >= 1 env steps or null, got {self.eval_max_cycles}"
            )
        if self.normalize.log_features is not None and (self.algo != "ppo" or self.bc_episodes):
            raise ValueError(
                "normalize.log_features is built for PPO without imitation (algo: ppo, "
                "bc_episodes: 0); set it to null"
            )
        if self.ppo.log_std_final is not None and self.algo != "ppo":
            raise ValueError(
                "ppo.log_std_final (the σ schedule) is built for algo: ppo; set it to null"
            )
        if not 0.0 < self.ppo.log_std_frac <= 1.0:
            raise ValueError(
                f"ppo.log_std_frac must be in (0, 1] (the fraction of the run the σ schedule "
                f"moves over), got {self.ppo.log_std_frac}"
            )
        if self.select not in ("time", "margin"):
            raise ValueError(f"select must be time or margin, got {self.select!r}")
        for sec in (self.ppo, self.sac):
            if sec.lr_schedule not in ("linear", "constant"):
                raise ValueError(f"lr_schedule must be linear or constant, got {sec.lr_schedule!r}")
            if sec.activation not in ("tanh", "relu"):
                raise ValueError(f"activation must be tanh or relu, got {sec.activation!r}")


def _coerce(key: str, tp: Any, v: Any) -> Any:
    """``v`` as type ``tp`` (the dataclass field's), or ``ValueError`` naming ``key``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if v is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(key, inner, v)
    if dataclasses.is_dataclass(tp):
        return _build(tp, v, key + ".")
    if tp is bool:
        if not isinstance(v, bool):
            raise ValueError(f"{key} must be true or false, got {v!r}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int | float) or not float(v).is_integer():
            raise ValueError(f"{key} must be an integer, got {v!r}")
        return int(v)
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{key} must be a finite number, got {v!r}")
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise ValueError(f"{key} must be a string, got {v!r}")
        return v
    if origin is list:
        (inner,) = typing.get_args(tp)
        if not isinstance(v, list | tuple):
            raise ValueError(f"{key} must be a list, got {v!r}")
        return [_coerce(f"{key}[{i}]", inner, x) for i, x in enumerate(v)]
    if origin is dict:
        if not isinstance(v, dict):
            raise ValueError(f"{key} must be a mapping, got {v!r}")
        return dict(v)
    return v  # pragma: no cover


def _build(cls: type, d: Any, prefix: str = "") -> Any:
    """``cls`` from the mapping ``d`` (missing keys take the defaults), every value checked."""
    if not isinstance(d, dict):
        raise ValueError(f"{prefix.rstrip('.') or 'config'} must be a mapping, got {d!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        hint = ""
        if "residual" in unknown:
            hint = " (the residual mode is the env option action: residual)"
        raise ValueError(
            f"unknown config key(s) {[prefix + k for k in unknown]}{hint}; valid keys: {names}"
        )
    kw = {k: _coerce(prefix + k, hints[k], v) for k, v in d.items()}
    try:
        return cls(**kw)
    except ValueError as exc:
        raise ValueError(f"{prefix}{exc}" if prefix else str(exc)) from None


def schema_defaults() -> dict[str, Any]:
    """The shipped default configuration as a dict (``training/configs/default.yaml``)."""
    return dataclasses.asdict(_build(TrainConfig, load_yaml_file(DEFAULT) or {}))


def load_config(path: str | Path | None = None, **overrides: Any) -> dict[str, Any]:
    """The default config, updated by the YAML file at ``path`` and then ``overrides``
    (``env`` merges option by option; a ``None`` is YAML's ``null``, e.g. ``time_limit_s=None``:
    no time limit), checked by the schema."""
    cfg = load_yaml_file(DEFAULT) or {}
    if path is not None:
        user = load_yaml_file(path) or {}
        if not isinstance(user, dict):
            raise ValueError(f"config file {str(path)!r} must hold a mapping")
        cfg = _merge_config(cfg, user)
    cfg = _merge_config(cfg, overrides)
    return dataclasses.asdict(_build(TrainConfig, cfg))


def _merge_config(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Sections (``ppo``, ``env``, …) merge key by key; inside ``env``, ``reward`` merges weight
    by weight and every other option (``randomize``, ``action``, …) is replaced whole
    (:func:`setagg_env.options.merge_env`)."""
    out = dict(base)
    for k, v in over.items():
        if k == "env" and isinstance(v, dict):
            out["env"] = merge_env(dict(out.get("env") or {}), v)
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


def validation_env(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env options of a run's validation episodes: the training env's, with ``max_cycles``
    set to ``eval_max_cycles`` where the config has one."""
    env = dict(cfg.get("env") or {})
    if cfg.get("eval_max_cycles") is not None:
        env["max_cycles"] = cfg["eval_max_cycles"]
    return env


def cli_env(
    config: str | Path | None,
    options: list[str] | None = None,
    *,
    scenario: str | None = None,
    randomize: bool = False,
    base: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The env options a command line names (``baselines.evaluate``, ``training.report``,
    ``training.scan``): ``config``'s env section (without one, ``base``, else none), then
    ``--scenario``, then ``--randomize`` (the default distribution unless the config has one),
    then the ``--option key=value`` entries (:func:`~setagg_env.options.merge_env`)."""
    from setagg_env.options import parse_options

    env = dict(load_config(config)["env"] if config else base or {})
    if scenario:
        env["scenario"] = scenario
    if randomize:
        env.setdefault("randomize", True)
    return merge_env(env, parse_options(options))


def code_commit() -> str:
    """The short hash of the checkout's HEAD (``"unknown"`` outside a git checkout): the commit
    a run or a report came from."""
    import subprocess

    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):  # pragma: no cover
        return "unknown"


__all__ = [
    "DEFAULT",
    "NormalizeConfig",
    "PPOConfig",
    "SACConfig",
    "TrainConfig",
    "cli_env",
    "code_commit",
    "load_config",
    "schema_defaults",
]
