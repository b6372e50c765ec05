"""PettingZoo ParallelEnv for cooperative set aggregation (``setagg_v1``).

A thin shell over :class:`setagg_env.envs.batch.BatchCore` with one environment: arrays become
per-agent dicts at this boundary only. Agents ``agent_0 … agent_{n-1}``.

Observation: float32 ``Box`` of size ``3m + K(2m+2) + S(2m+1) + p`` (layout in
:mod:`setagg_env.envs.batch`; ``S(m+1)`` with ``sensed_velocity=False``, the v0 layout). Action:
``Box(-1, 1, (m,), float32)`` whose meaning the ``action=`` option sets (default: torque
``τ = τ_max·a``); the action pipeline (:mod:`setagg_env.envs.pipeline`) flags a proposal outside the
torque box with ``info["clipped"]`` and reports the applied torque in ``info["tau"]``. Reward: see
:class:`setagg_env.envs.batch.RewardWeights`.
Episode end: truncation after ``max_cycles`` steps; termination on collision
(``terminate_on_collision=True``) or divergence (``info["diverged"]``).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from .._validate import seed_value
from .batch import BatchCore, EnvConfig


class SetAggregationEnv(ParallelEnv):
    """Parallel multi-agent env: n Lagrangian agents, their local sets, a (switching) graph."""

    metadata = {
        "name": "setagg_v1",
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
        low, high = b.action_map.bounds(b.m)
        act_space = spaces.Box(low, high, (b.m,), np.float32)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (b.state_size,), np.float32)
        self.layout = b.layout
        self._scene = SceneRenderer(b, render_mode, self.metadata["render_fps"], trail)
        self._last_obs: np.ndarray | None = None
        self._done = np.zeros(b.n, dtype=bool)

    # PettingZoo API -----------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``seed`` reseeds the episode generator (used with ``randomize``);
        ``options`` is accepted for API compatibility and ignored: environment options are
        constructor arguments (``EnvConfig``)."""
        seed = seed_value("seed", seed)
        self.batch.reset(seeds=[seed] if seed is not None else None)
        self.agents = list(self.possible_agents)
        self._done[:] = False
        obs = self.batch.observe()[0]
        self._last_obs = obs
        self._scene.reset()
        extra = self.batch.reset_info()
        infos = {a: {k: v[0, i].item() for k, v in extra.items()} for a, i in self._items()}
        return {a: obs[i].copy() for a, i in self._items()}, infos

    def _items(self):
        return ((a, self._index[a]) for a in self.agents)

    def _actions_array(self, actions: dict[str, Any]) -> np.ndarray:
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict agent -> action, got {type(actions).__name__}"
            )
        m = self.batch.m
        if actions.keys() == self._index.keys():  # one action per agent (all live while stepping)
            try:
                x = np.array([actions[a] for a in self.agents])
            except (TypeError, ValueError):
                x = None
            if x is not None and x.dtype.kind in "iuf" and x.shape == (self.batch.n, m):
                x = x.astype(np.float64)
                if np.isfinite(x).all():
                    return x[None]
        extra = [k for k in actions if k not in self.agents]
        if extra:
            raise ValueError(
                f"actions for unknown or finished agents {extra}; live agents are {self.agents}"
            )
        arr = np.zeros((1, self.batch.n, m))
        for a, i in self._items():  # boundary only: dict -> array; names the bad agent
            if a not in actions:
                raise ValueError(f"missing action for agent {a!r}")
            try:
                raw = np.asarray(actions[a])
                if raw.dtype.kind not in "iuf":  # booleans, strings, objects, complex: refused
                    raise TypeError(raw.dtype)
                x = raw.astype(np.float64)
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
        obs, rew, term, trunc, info = self.batch.step(arr, checked=True)
        obs = obs[0]
        live = list(self.agents)
        self._scene.record(info["collided"][0])
        t = bool(term[0])
        tr = bool(trunc[0])
        # one tolist() per key: Python bool/int/float per agent (or one per env), then rows
        n = self.batch.n
        keys = list(info) + ["t"]
        cols = [v[0].tolist() if v.ndim >= 2 else [v[0].item()] * n for v in info.values()]
        cols.append([float(self.batch.t[0])] * n)
        rows = list(zip(*cols))
        rews = rew[0].tolist()
        obs_rows = list(obs)  # rows of the step's fresh array: no copy needed
        idx = range(n) if live == self.possible_agents else [self._index[a] for a in live]
        out_obs = {a: obs_rows[i] for a, i in zip(live, idx)}
        out_rew = {a: rews[i] for a, i in zip(live, idx)}
        out_term = dict.fromkeys(live, t)
        out_trunc = dict.fromkeys(live, tr)
        out_info = {a: dict(zip(keys, rows[i])) for a, i in zip(live, idx)}
        if t or tr:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return out_obs, out_rew, out_term, out_trunc, out_info

    def state(self) -> np.ndarray:
        return self.batch.state()[0]

    # rendering ----------------------------------------------------------------------
    def render(self):
        return self._scene.render()

    def close(self) -> None:
        self._scene.close()


class SceneRenderer:
    """The drawing of one env of a :class:`BatchCore` (env index ``index``): sets (moved by the
    episode's shift), X_0, agents, current edges, trails. Shared by the PettingZoo and the
    Gymnasium envs; the pygame :class:`~setagg_env.rendering.render.Renderer` is made on first use."""

    def __init__(
        self, batch: BatchCore, render_mode: str | None, fps: int, trail: int = 60, index: int = 0
    ) -> None:
        self.batch = batch
        self.render_mode = render_mode
        self.fps = int(fps)
        self.index = int(index)
        self.trail_len = int(trail)
        self.trail: list[np.ndarray] = []
        self.renderer = None
        self._outlines: list[np.ndarray] | None = None
        self._x0_outline: np.ndarray | None = None
        self.collided: np.ndarray | None = None

    def __getstate__(self) -> dict[str, Any]:
        """Picklable (subprocess / Ray workers): the pygame renderer is dropped and rebuilt on the
        next ``render()``."""
        state = self.__dict__.copy()
        state["renderer"] = None
        return state

    def reset(self) -> None:
        """A new episode: restart the trail, redraw the sets at the episode's shift."""
        self.trail = [self.batch.q[self.index].copy()]
        self.collided = None
        self._outlines = None

    def record(self, collided: np.ndarray | None = None) -> None:
        """After a step: extend the trail; ``collided (n,)`` marks agents red (nothing to keep
        without a render mode)."""
        if self.render_mode is None:
            return
        self.trail.append(self.batch.q[self.index].copy())
        del self.trail[: -self.trail_len]
        self.collided = None if collided is None else np.asarray(collided, dtype=bool).copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn(
                "render() called without render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        from ..rendering.render import Frame, Renderer

        b, e = self.batch, self.index
        if b.m != 2:
            raise ValueError(f"rendering draws 2-D agents; this scenario has m={b.m}")
        if self.renderer is None:
            self.renderer = Renderer(self.render_mode, fps=self.fps)
        if self._outlines is None:
            shift = b.shift[e, 0]
            self._outlines = [o + shift for o in _outlines(b.scenario.sets)]
            self._x0_outline = b.x0.outline() + shift
        A = b.adjacency()[e]
        ii, jj = np.nonzero(np.triu(A > 0, 1))
        trails = np.asarray(self.trail) if len(self.trail) > 1 else None
        frame = Frame(
            positions=b.q[e],
            set_outlines=self._outlines,
            x0_outline=self._x0_outline,
            edges=np.stack([ii, jj], -1),
            safety_radius=b.r,
            sensing_radius=b.R,
            trails=trails,
            text=f"{b.scenario.name}  t = {b.t[e]:.2f} s",
            collided=self.collided,
        )
        return self.renderer.render(frame)

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None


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


def _deprecated_v0(kind: str):
    """Entry point of the old id ``setagg_env/SetAggregation-v0``: the v0 observation layout
    (no sensed relative velocities), with a ``DeprecationWarning`` naming the new id."""

    def make(**options: Any):
        warnings.warn(
            f"{PETTINGZOO_ID_V0!r} is deprecated: use {PETTINGZOO_ID!r} (observation layout v1 "
            "adds sensed relative velocities; the v0 id builds sensed_velocity=False)",
            DeprecationWarning,
            stacklevel=2,
        )
        options.setdefault("sensed_velocity", False)
        return (parallel_env if kind == "parallel" else env)(**options)

    return make


def _register_pettingzoo() -> None:
    """Register :data:`PETTINGZOO_ID` (and the deprecated v0 id) in PettingZoo's registries
    (PettingZoo >= 1.25 has ``pettingzoo.register``; older versions have none: skipped)."""
    import pettingzoo

    register = getattr(pettingzoo, "register", None)
    if register is None:
        return
    for kind, fn in (("parallel", "parallel_env"), ("aec", "env")):
        registry = getattr(pettingzoo, f"{kind}_registry", {})
        if PETTINGZOO_ID not in registry:
            register(kind, PETTINGZOO_ID, entry_point=f"setagg_env.envs.env:{fn}")
        if PETTINGZOO_ID_V0 not in registry:
            register(kind, PETTINGZOO_ID_V0, entry_point=_deprecated_v0(kind))


# Versioning rule (docs/design.md "Versions"): the version of both ids bumps together whenever a
# change would alter a trained policy's inputs or outcomes at the same options (observation
# layout, action meaning, reward, dynamics or episode defaults); the previous id stays registered
# as a deprecated alias that rebuilds the previous behaviour where an option can.
PETTINGZOO_ID = "setagg_env/SetAggregation-v1"
PETTINGZOO_ID_V0 = "setagg_env/SetAggregation-v0"
_register_pettingzoo()

__all__ = [
    "PETTINGZOO_ID",
    "PETTINGZOO_ID_V0",
    "SceneRenderer",
    "SetAggregationEnv",
    "env",
    "parallel_env",
    "raw_env",
]
