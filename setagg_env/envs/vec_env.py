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

from .._validate import seed_value
from .batch import BatchCore, EnvConfig
from .pipeline import check_action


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
        low, high = b.action_map.bounds(b.m)
        act_space = spaces.Box(low, high, (b.m,), np.float32)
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
        """``actions (num_envs·n, m)``: one row per slot (validated by the core's pipeline)."""
        a = check_action(
            actions, (self.num_envs, self.batch.m), name="actions (slots, dim)", rows="slots"
        )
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
        if "filter_active" in info:  # the safety filter's report, per slot
            act = info["filter_active"].reshape(-1).tolist()
            cor = info["filter_correction"].reshape(-1).tolist()
            inf = info["filter_infeasible"].reshape(-1).tolist()
            for s, (x, y, z) in enumerate(zip(act, cor, inf)):
                infos[s].update(filter_active=x, filter_correction=y, filter_infeasible=z)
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
    ``setagg_env/SetAggregationCentral-v1``): the same observation as the single env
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
        low, high = b.action_map.bounds(b.m)
        self.single_action_space = spaces.Box(
            np.tile(low, b.n), np.tile(high, b.n), (b.n * b.m,), np.float32
        )
        self.observation_space = gymnasium.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gymnasium.vector.utils.batch_space(
            self.single_action_space, self.num_envs
        )
        self.render_mode = None

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        """``seed``: ``None``, one int (env e gets ``seed + e``) or one entry (int or ``None``)
        per env, as Gymnasium's sync vector env takes it."""
        if seed is None:
            seeds = None
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            s0 = seed_value("seed", seed)
            seeds = [s0 + e for e in range(self.num_envs)]
        elif isinstance(seed, list | tuple | np.ndarray):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed: a list of seeds must have one entry per env ({self.num_envs}), "
                    f"got {len(seeds)}"
                )
        else:
            raise ValueError(f"seed must be None, an int or a list of ints, got {seed!r}")
        self.batch.reset(seeds=seeds)
        return self.batch.central_obs(), dict(self.batch.reset_info())

    def step(self, actions: np.ndarray):
        b = self.batch
        a = check_action(
            actions, (self.num_envs, b.n * b.m), name="actions (envs, n*m)", rows="envs"
        )
        _, rew, term, trunc, info = b.step(a.reshape(self.num_envs, b.n, b.m), checked=True)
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


def make_vec_v0(**options: Any) -> SetAggVectorEnv:
    """Vector entry point of the deprecated Gymnasium id ``setagg_env/SetAggregation-v0``."""
    from .gym_env import _warn_v0

    _warn_v0()
    return SetAggVectorEnv(**options)


__all__ = ["SetAggVecEnv", "SetAggVectorEnv", "make_vec_v0"]
