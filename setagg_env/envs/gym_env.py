"""Gymnasium centralized env (``setagg_env/SetAggregationCentral-v1``): one controller for all agents.

A thin shell over :class:`setagg_env.envs.batch.BatchCore` with one environment, taking the same
options as the PettingZoo env (:meth:`setagg_env.envs.batch.EnvConfig.from_options`).

- Action: ``Box(low, high, (n·m,), float32)``, every agent's action, agent-major
  (``action.reshape(n, m)[i]`` is agent i's), meaning set by the ``action=`` option (default
  torque ``τ = τ_max·a``), through the same action pipeline as the PettingZoo env.
- Observation: float32 vector of size ``3nm + n(n−1)/2 + 1`` (a Markov state, since the graph
  may switch or be drawn per episode):

  ==================  ===========  ===========================================================
  field               size         meaning
  ==================  ===========  ===========================================================
  ``q``               n·m          all positions (agent-major), as :meth:`BatchCore.state`
  ``qd``              n·m          all velocities
  ``offset``          n·m          ``q_i − P_Xi(q_i)`` for every agent
  ``A``               n(n−1)/2     current weights ``a_ij``, upper triangle row by row (≥ 0)
  ``time``            1            ``steps / max_cycles`` in ``[0, 1]``
  ==================  ===========  ===========================================================

- Reward: the mean over agents of the per-agent rewards (:class:`~setagg_env.envs.batch.RewardWeights`).
- Episode end: the env truncates itself after ``max_cycles`` steps (so the registration sets no
  ``max_episode_steps``); terminates on divergence (``info["diverged"]``) or, with
  ``terminate_on_collision=True``, on a collision.
- ``info``: fresh per-agent arrays ``(n,)`` (``dist_to_x0``, ``clipped``, ``collided``, reward
  terms, …), ``diverged`` (bool) and ``t`` (float).
- Seeding: ``reset(seed=s)`` seeds Gymnasium's ``np_random`` and the core's episode generator
  with ``s``, so it starts the same episode as the PettingZoo env's ``reset(seed=s)``.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from .._validate import seed_value
from .batch import BatchCore, EnvConfig
from .env import SceneRenderer

GYM_ID = "setagg_env/SetAggregationCentral-v1"
GYM_ID_V0 = "setagg_env/SetAggregation-v0"  # deprecated: the same id string as PettingZoo's v0


def central_observation_space(b: BatchCore) -> spaces.Box:
    """The Box of :meth:`BatchCore.central_obs` (weights ≥ 0, time fraction in [0, 1])."""
    nm, n_edges = b.n * b.m, b.n * (b.n - 1) // 2
    low = np.concatenate([np.full(3 * nm, -np.inf), np.zeros(n_edges + 1)]).astype(np.float32)
    high = np.concatenate([np.full(3 * nm + n_edges, np.inf), np.ones(1)]).astype(np.float32)
    return spaces.Box(low, high, dtype=np.float32)


class SetAggregationGymEnv(gymnasium.Env):
    """All n agents' torques as one action; global state as observation; mean reward."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, trail: int = 60, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, "
                f"got {render_mode!r}"
            )
        self.config = EnvConfig.from_options(**options)
        self.batch = BatchCore(self.config, num_envs=1)
        b = self.batch
        self.render_mode = render_mode
        self.n, self.m = b.n, b.m
        self.observation_space = central_observation_space(b)
        nm = b.n * b.m
        n_edges = b.n * (b.n - 1) // 2
        low, high = b.action_map.bounds(b.m)
        self.action_space = spaces.Box(np.tile(low, b.n), np.tile(high, b.n), (nm,), np.float32)
        self.obs_slices = {
            "q": slice(0, nm),
            "qd": slice(nm, 2 * nm),
            "offset": slice(2 * nm, 3 * nm),
            "A": slice(3 * nm, 3 * nm + n_edges),
            "time": slice(3 * nm + n_edges, 3 * nm + n_edges + 1),
        }
        self._scene = SceneRenderer(b, render_mode, self.metadata["render_fps"], trail)

    def _obs(self) -> np.ndarray:
        return self.batch.central_obs()[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """``options`` is accepted for API compatibility and ignored (options are constructor
        arguments)."""
        seed = seed_value("seed", seed)
        super().reset(seed=seed)
        self.batch.reset(seeds=[seed] if seed is not None else None)
        self._scene.reset()
        if self.render_mode == "human":
            self._scene.render()
        info: dict[str, Any] = {k: v[0] for k, v in self.batch.reset_info().items()}
        info["t"] = float(self.batch.t[0])
        return self._obs(), info

    def step(self, action: Any):
        nm = self.n * self.m
        a = np.asarray(action)
        if a.shape != (nm,):
            raise ValueError(f"action must have shape ({nm},) (n*m), got {a.shape}")
        # dtype and finiteness are checked by the core's pipeline, naming the agents
        _, rew, term, trunc, info = self.batch.step(a.reshape(1, self.n, self.m))
        self._scene.record(info["collided"][0])
        out_info: dict[str, Any] = {}
        for k, v in info.items():
            v0 = np.asarray(v[0])
            out_info[k] = bool(v0) if v0.ndim == 0 and v0.dtype == bool else np.array(v0)
        out_info["t"] = float(self.batch.t[0])
        if self.render_mode == "human":
            self._scene.render()
        return self._obs(), float(rew[0].mean()), bool(term[0]), bool(trunc[0]), out_info

    def state(self) -> np.ndarray:
        """:meth:`BatchCore.state` of this env ``(3nm,)`` float32."""
        return self.batch.state()[0]

    def render(self):
        return self._scene.render()

    def close(self) -> None:
        self._scene.close()


def _warn_v0() -> None:
    warnings.warn(
        f"{GYM_ID_V0!r} is deprecated in Gymnasium's registry: use {GYM_ID!r} (the same "
        "centralized env; the PettingZoo env is setagg_env/SetAggregation-v1)",
        DeprecationWarning,
        stacklevel=3,
    )


def make_v0(**options: Any) -> SetAggregationGymEnv:
    """Entry point of the deprecated id :data:`GYM_ID_V0` (warns, then builds the v1 env)."""
    _warn_v0()
    return SetAggregationGymEnv(**options)


def register() -> None:
    """Register :data:`GYM_ID` (and the deprecated :data:`GYM_ID_V0`) with Gymnasium
    (idempotent); no ``max_episode_steps``: the env truncates itself after ``max_cycles``."""
    if GYM_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYM_ID,
            entry_point="setagg_env.envs.gym_env:SetAggregationGymEnv",
            vector_entry_point="setagg_env.envs.vec_env:SetAggVectorEnv",
        )
    if GYM_ID_V0 not in gymnasium.registry:
        gymnasium.register(
            id=GYM_ID_V0,
            entry_point="setagg_env.envs.gym_env:make_v0",
            vector_entry_point="setagg_env.envs.vec_env:make_vec_v0",
        )


__all__ = ["GYM_ID", "GYM_ID_V0", "SetAggregationGymEnv", "register"]
