"""One policy interface for analytic and learned policies (safe-control-gym style).

Every policy maps observations to normalized actions in ``[-1, 1]^m`` in two forms:
``act(obs_dict) -> action_dict`` (PettingZoo) and ``act_batch(obs (..., d)) -> (..., m)``,
where each row is one agent's observation — a row's action depends on that row alone.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from setagg_env import control as ctl


def _unwrap(env: Any) -> Any:
    """The ``SetAggregationEnv`` (or anything with ``.batch``) under wrappers; a bare
    :class:`~setagg_env.batch.BatchCore` is accepted as is."""
    from setagg_env.batch import BatchCore

    if isinstance(env, BatchCore):
        return SimpleNamespace(batch=env)
    e = env
    for _ in range(20):
        if hasattr(e, "batch"):
            return e
        e = getattr(e, "env", None) or getattr(e, "unwrapped", None) or getattr(e, "par_env", None)
        if e is None:
            break
    raise ValueError("env must be a setagg env (ParallelEnv, AEC, Gymnasium or vector env)")


class Policy:
    """Base: subclasses implement :meth:`act_batch`."""

    name = "policy"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(obs)
        if not agents:
            return {}
        acts = self.act_batch(np.stack([obs[a] for a in agents]))
        return {a: acts[i].astype(np.float32) for i, a in enumerate(agents)}

    def reset(self, seed: int | None = None) -> None:
        """Called at episode start (stateless policies ignore it)."""

    __call__ = act


class ExpertPolicy(Policy):
    """The paper's law (control1, control2 or control3) from each agent's observation alone.

    ``law=None`` takes the scenario's law; ``law`` may be a :class:`~setagg_env.control.Law` or a
    name (``"control1"``…; then with the scenario law's gains where it has them).
    ``position_gain`` scales the set and consensus terms (the tuned expert's second gain)."""

    name = "expert"

    def __init__(
        self, env: Any, law: ctl.Law | str | None = None, position_gain: float = 1.0
    ) -> None:
        b = _unwrap(env).batch
        if law is None:
            law = b.law
        elif isinstance(law, str):
            law = ctl.law_from_dict(law) if law != getattr(b.law, "name", None) else b.law
        if law is None:
            raise ValueError("the scenario has no law: pass law=")
        if law.avoids_collisions and b.layout.S == 0:
            raise ValueError(
                f"{law.name} needs sensed slots: build the env with sensed_slots > 0 and a sensing_radius"
            )
        self.law = law
        self.position_gain = float(position_gain)
        self.layout = b.layout
        self.tau_max = b.tau_max
        self.model = b.model

    def tau_batch(self, obs: np.ndarray) -> np.ndarray:
        """Torque ``(..., m)`` of the law from observations ``(..., d)``."""
        f = self.layout.decode(obs)
        M = Cqd = None
        if self.law.needs_model:
            model = self.model.from_params(f["params"])
            M, Cqd = model.M(f["q"]), model.Cqd(f["q"], f["qd"])
        g = self.position_gain
        w = np.where(f["nbr_mask"], f["nbr_weight"], 0.0) * g
        return self.law.local(
            f["qd"],
            g * f["offset"],
            f["nbr_rel"],
            w,
            f["sensed_rel"],
            f["sensed_mask"],
            M=M,
            Cqd=Cqd,
        )

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.tau_batch(obs) / self.tau_max, -1.0, 1.0).astype(np.float32)


class ZeroPolicy(Policy):
    """No torque."""

    name = "zero"

    def __init__(self, env: Any = None, dim: int | None = None) -> None:
        self.m = _unwrap(env).batch.m if env is not None else int(dim or 2)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(obs)[:-1] + (self.m,), dtype=np.float32)


class RandomPolicy(Policy):
    """Uniform actions in ``[-1, 1]^m`` from a seeded generator."""

    name = "random"

    def __init__(self, env: Any = None, dim: int | None = None, seed: int | None = 0) -> None:
        self.m = _unwrap(env).batch.m if env is not None else int(dim or 2)
        self._seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1, 1, np.shape(obs)[:-1] + (self.m,)).astype(np.float32)


class SB3Policy(Policy):
    """A stable-baselines3 model (``.zip``) acting deterministically on each agent's row;
    ``residual=True`` adds its output to the expert's action (labelled residual)."""

    name = "sb3"

    def __init__(
        self, model: Any, env: Any = None, residual: bool = False, deterministic: bool = True
    ) -> None:
        if isinstance(model, str):
            model = load_sb3(model)
        self.model = model
        self.deterministic = deterministic
        self.residual = residual
        self.expert = ExpertPolicy(env) if residual else None
        if residual and env is None:
            raise ValueError("residual=True needs env= to build the expert")

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        flat = o.reshape(-1, o.shape[-1])
        a, _ = self.model.predict(flat, deterministic=self.deterministic)
        a = np.asarray(a, dtype=np.float32).reshape(o.shape[:-1] + (-1,))
        if self.expert is not None:
            a = a + self.expert.act_batch(o)
        return np.clip(a, -1.0, 1.0)


def load_sb3(path: str) -> Any:
    """Load an SB3 model, trying PPO then SAC (or the algo named in a sidecar ``config.json``)."""
    import json
    from pathlib import Path

    from stable_baselines3 import PPO, SAC

    p = Path(path)
    cfg = p.with_name("config.json")
    algo = None
    if cfg.is_file():
        algo = json.loads(cfg.read_text()).get("algo")
    for cls in [SAC, PPO] if algo == "sac" else [PPO, SAC]:
        try:
            return cls.load(str(p), device="cpu")
        except Exception:  # noqa: BLE001 - try the other algorithm
            continue
    raise ValueError(f"could not load an SB3 PPO or SAC model from {path!r}")


__all__ = ["ExpertPolicy", "Policy", "RandomPolicy", "SB3Policy", "ZeroPolicy", "load_sb3"]
