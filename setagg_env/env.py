"""PettingZoo ParallelEnv for cooperative set aggregation (``setagg_v0``).

A thin shell over :class:`setagg_env.batch.BatchCore` with one environment: arrays become
per-agent dicts at this boundary only. Agents ``agent_0 … agent_{n-1}``.

Observation: float32 ``Box`` of size ``3m + K(2m+2) + S(m+1) + p`` (layout in
:mod:`setagg_env.batch`). Action: ``Box(-1, 1, (m,), float32)``, torque ``τ = τ_max·a``; a clipped
action is flagged with ``info["clipped"]``. Reward: see :class:`setagg_env.batch.RewardWeights`.
Episode end: truncation after ``max_cycles`` steps; termination on collision
(``terminate_on_collision=True``) or divergence (``info["diverged"]``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from .batch import BatchCore, EnvConfig


class SetAggregationEnv(ParallelEnv):
    """Parallel multi-agent env: n Lagrangian agents, their local sets, a (switching) graph."""

    metadata = {
        "name": "setagg_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(self, render_mode: str | None = None, trail: int = 60, **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.config = EnvConfig.from_options(**options)
        self.batch = BatchCore(self.config, num_envs=1)
        b = self.batch
        self.render_mode = render_mode
        self.possible_agents = [f"agent_{i}" for i in range(b.n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space = spaces.Box(-np.inf, np.inf, (b.layout.size,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (b.m,), np.float32)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (b.state_size,), np.float32)
        self.layout = b.layout
        self._trail_len = int(trail)
        self._trail: list[np.ndarray] = []
        self._renderer = None
        self._last_obs: np.ndarray | None = None
        self._done = np.zeros(b.n, dtype=bool)

    # PettingZoo API -----------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if options:
            raise ValueError(
                f"reset(options=...) takes no options, got {sorted(options)}; pass "
                "options to the constructor"
            )
        self.batch.reset(seeds=[seed] if seed is not None else None)
        self.agents = list(self.possible_agents)
        self._done[:] = False
        obs = self.batch.observe()[0]
        self._last_obs = obs
        self._trail = [self.batch.q[0].copy()]
        infos = {a: {} for a in self.agents}
        return {a: obs[i].copy() for a, i in self._items()}, infos

    def _items(self):
        return ((a, self._index[a]) for a in self.agents)

    def _actions_array(self, actions: dict[str, Any]) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict agent -> action, got {type(actions).__name__}"
            )
        extra = [k for k in actions if k not in self.agents]
        if extra:
            raise ValueError(
                f"actions for unknown or finished agents {extra}; live agents are {self.agents}"
            )
        m = self.batch.m
        arr = np.zeros((1, self.batch.n, m))
        for a, i in self._items():  # boundary only: dict -> array
            if a not in actions:
                raise ValueError(f"missing action for agent {a!r}")
            try:
                x = np.asarray(actions[a], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"action of agent {a!r} must be numeric, got {actions[a]!r}"
                ) from exc
            if x.shape != (m,):
                raise ValueError(f"action of agent {a!r} must have shape ({m},), got {x.shape}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"action of agent {a!r} must be finite, got {x.tolist()}")
            arr[0, i] = x
        return arr

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called with no live agents: call reset() first")
        arr = self._actions_array(actions)
        obs, rew, term, trunc, info = self.batch.step(arr)
        obs = obs[0]
        live = list(self.agents)
        self._trail.append(self.batch.q[0].copy())
        del self._trail[: -self._trail_len]
        t = bool(term[0])
        tr = bool(trunc[0])
        out_obs, out_rew, out_term, out_trunc, out_info = {}, {}, {}, {}, {}
        for a in live:
            i = self._index[a]
            out_obs[a] = obs[i].copy()
            out_rew[a] = float(rew[0, i])
            out_term[a] = t
            out_trunc[a] = tr
            out_info[a] = {k: _scalar(v[0], i) for k, v in info.items()}
            out_info[a]["t"] = float(self.batch.t[0])
        if t or tr:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out_obs, out_rew, out_term, out_trunc, out_info

    def state(self) -> np.ndarray:
        return self.batch.state()[0]

    # rendering ----------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn(
                "render() called without render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        from .render import Frame, Renderer

        b = self.batch
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, fps=self.metadata["render_fps"])
            shift = b.shift[0, 0]
            self._outlines = [o + shift for o in _outlines(b.scenario.sets)]
            x0 = b.x0.outline() if b.m == 2 else None
            self._x0_outline = None if x0 is None else x0 + shift
        if b.m != 2:
            raise ValueError(f"rendering draws 2-D agents; this scenario has m={b.m}")
        A = b.adjacency()[0]
        ii, jj = np.nonzero(np.triu(A > 0, 1))
        trails = np.asarray(self._trail) if len(self._trail) > 1 else None
        frame = Frame(
            positions=b.q[0],
            set_outlines=self._outlines,
            x0_outline=self._x0_outline,
            edges=np.stack([ii, jj], -1),
            safety_radius=b.r,
            sensing_radius=b.R,
            trails=trails,
            text=f"{b.scenario.name}  t = {b.t[0]:.2f} s",
            collided=None,
        )
        return self._renderer.render(frame)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _scalar(v: np.ndarray, i: int):
    x = v[i] if np.ndim(v) >= 1 else v
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return float(x)


def _outlines(sets) -> list[np.ndarray]:
    return [s.outline() for s in sets]


def raw_env(render_mode: str | None = None, **options: Any) -> SetAggregationEnv:
    """The raw ParallelEnv (no wrappers)."""
    return SetAggregationEnv(render_mode=render_mode, **options)


def parallel_env(
    scenario: Any = "fixed", render_mode: str | None = None, **options: Any
) -> SetAggregationEnv:
    """``setagg_env.parallel_env(scenario="fixed", **options)``: the PettingZoo ParallelEnv."""
    return SetAggregationEnv(render_mode=render_mode, scenario=scenario, **options)


def env(scenario: Any = "fixed", render_mode: str | None = None, **options: Any):
    """The AEC version, by PettingZoo's ``parallel_to_aec``."""
    return parallel_to_aec(parallel_env(scenario=scenario, render_mode=render_mode, **options))


__all__ = ["SetAggregationEnv", "env", "parallel_env", "raw_env"]
