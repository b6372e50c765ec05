"""Vector environments over the batched core.

- :class:`SetAggVecEnv` — a stable-baselines3 ``VecEnv`` with parameter sharing: ``E``
  environments × ``n`` agents become ``E·n`` slots (slot ``e·n + i`` is agent i of env e),
  stepped by one :meth:`BatchCore.step` call. Auto-reset per env, ``terminal_observation``,
  ``TimeLimit.truncated``, ``seed``; ``VecMonitor`` works on top (one episode per slot).
- :class:`SetAggVectorEnv` — a Gymnasium ``VectorEnv`` of the centralized env (one action =
  all torques), autoreset mode ``SAME_STEP`` declared in ``metadata``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .batch import BatchCore, EnvConfig


class _Shared:
    """What ``get_attr``/``set_attr``/``env_method`` reach: one object shared by every slot."""

    def __init__(self, batch: BatchCore, render_mode: str | None) -> None:
        self.batch = batch
        self.render_mode = render_mode
        self.scenario = batch.scenario
        self.config = batch.config
        self.n_agents = batch.n


class SetAggVecEnv(VecEnv):
    """SB3 ``VecEnv``: ``num_envs`` setagg environments with the agents as parameter-shared slots."""

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **options: Any) -> None:
        self.config = EnvConfig.from_options(**options)
        self.batch = BatchCore(self.config, num_envs=num_envs)
        b = self.batch
        self.n_envs, self.n_agents = b.num_envs, b.n
        self._shared = _Shared(b, render_mode)
        obs_space = spaces.Box(-np.inf, np.inf, (b.layout.size,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (b.m,), np.float32)
        super().__init__(self.n_envs * self.n_agents, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._ep_return = np.zeros((self.n_envs, self.n_agents))

    # -- seeding: SB3 gives slot seeds seed+slot; env e uses the seed of its first slot
    def _env_seeds(self) -> list[int | None]:
        return [self._seeds[e * self.n_agents] for e in range(self.n_envs)]

    def reset(self) -> np.ndarray:
        seeds = self._env_seeds()
        self.batch.reset(seeds=seeds if any(s is not None for s in seeds) else None)
        self._reset_seeds()
        self._reset_options()
        self._ep_return[:] = 0.0
        return self.batch.observe().reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        raw = np.asarray(actions)
        if raw.dtype.kind not in "biuf":  # strings, objects, complex: refused
            raise ValueError(
                f"actions must be a numeric array of shape ({self.num_envs}, {self.batch.m}) "
                f"(one row per slot), got dtype {raw.dtype}"
            )
        a = raw.astype(np.float64)
        if a.shape != (self.num_envs, self.batch.m):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {self.batch.m}), got {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(a).all(-1))
            raise ValueError(f"actions of slots {bad.tolist()} are not finite")
        self._actions = a.reshape(self.n_envs, self.n_agents, -1)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        obs, rew, term, trunc, info = self.batch.step(self._actions)
        self._actions = None
        E, n = self.n_envs, self.n_agents
        done_env = term | trunc
        dones = np.repeat(done_env, n)
        infos: list[dict[str, Any]] = [{} for _ in range(E * n)]
        for s in np.flatnonzero(info["clipped"].reshape(-1)):  # out-of-range actions: flagged
            infos[s]["clipped"] = True
        if np.any(done_env):
            done_idx = np.flatnonzero(done_env)
            for e in done_idx:
                for i in range(n):
                    s = e * n + i
                    infos[s]["terminal_observation"] = obs[e, i].copy()
                    infos[s]["TimeLimit.truncated"] = bool(trunc[e] and not term[e])
                    infos[s]["diverged"] = bool(info["diverged"][e])
                    infos[s]["dist_to_x0"] = float(info["dist_to_x0"][e, i])
                    infos[s]["collided"] = bool(info["collided"][e, i])
            self.batch.reset(done_idx)
            obs[done_idx] = self.batch.observe()[done_idx]
        return (obs.reshape(E * n, -1), rew.reshape(E * n).astype(np.float32), dones, infos)

    def close(self) -> None:
        pass

    # -- attribute access (shared by all slots)
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        target = self.__dict__.get("_shared")
        if target is None:  # during VecEnv.__init__
            raise AttributeError(attr_name)
        return [getattr(target, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self._shared, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        fn = getattr(self._shared, method_name, None) or getattr(self.batch, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs


class SetAggVectorEnv(gymnasium.vector.VectorEnv):
    """Gymnasium ``VectorEnv`` of the centralized env (``gymnasium.make_vec`` of
    ``setagg_env/SetAggregation-v0``): the same observation as the single env
    (:meth:`BatchCore.central_obs`), action = all torques ``(num_envs, n·m)``, reward = mean
    agent reward. Autoreset: ``SAME_STEP`` (the final
    observation is in ``infos["final_obs"]``)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **options: Any) -> None:
        if render_mode is not None:
            raise ValueError("SetAggVectorEnv does not render: pass render_mode=None")
        self.config = EnvConfig.from_options(**options)
        self.batch = BatchCore(self.config, num_envs=num_envs)
        b = self.batch
        self.num_envs = b.num_envs
        from .gym_env import central_observation_space

        self.single_observation_space = central_observation_space(b)
        self.single_action_space = spaces.Box(-1.0, 1.0, (b.n * b.m,), np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(
            self.single_action_space, self.num_envs
        )
        self.render_mode = None

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        if seed is None:
            seeds = None
        elif isinstance(seed, int):
            seeds = [seed + e for e in range(self.num_envs)]
        else:
            seeds = list(seed)
        self.batch.reset(seeds=seeds)
        return self.batch.central_obs(), {}

    def step(self, actions: np.ndarray):
        b = self.batch
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, b.n, b.m)
        _, rew, term, trunc, info = b.step(a)
        obs = b.central_obs()
        infos: dict[str, Any] = {}
        done = term | trunc
        if np.any(done):
            infos["final_obs"] = np.where(done[:, None], obs, np.nan).astype(np.float32)
            infos["_final_obs"] = done.copy()
            b.reset(np.flatnonzero(done))
            obs = np.where(done[:, None], b.central_obs(), obs)
        infos["dist_to_x0"] = info["dist_to_x0"].max(-1)
        infos["diverged"] = info["diverged"].copy()
        return obs, rew.mean(-1), term.copy(), trunc.copy(), infos


__all__ = ["SetAggVecEnv", "SetAggVectorEnv"]
