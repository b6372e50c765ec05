"""The batched environment core: ``E`` environments × ``n`` agents stepped as arrays.

The PettingZoo env (``E = 1``), the Gymnasium centralized env and the SB3 vector env are
thin shells around :class:`BatchCore`; observations, rewards and flags are computed here
once, for every env and agent, with no Python loop over either.

The core is assembled from components, each owning its numpy and numba paths and each
injectable in the constructor (as Jumanji's environments take ``generator=``, ``reward_fn=``):
the configuration (:class:`EnvConfig`), the episode generator
(:class:`~setagg_env.scenarios.generator.EpisodeGenerator`), the action pipeline
(:class:`~setagg_env.envs.pipeline.ActionPipeline`), the observation
(:class:`~setagg_env.envs.observation.Observation`, layout in :mod:`setagg_env.envs.observation`), the
reward and the termination (:mod:`setagg_env.envs.reward`). :meth:`BatchCore.step` is one sequence
of their calls.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from .. import graphs as gr
from .. import sets as st
from .._validate import positive, positive_int, seed_value
from ..kernels import env_step as fe
from ..kernels import rk4 as _fast
from ..model import control as ctl
from ..model import metrics as mt
from ..scenarios.generator import (
    RANDOM_GRAPHS,
    EpisodeGenerator,
    Randomization,
    check_starts,
    min_separation_for,
)
from ..scenarios.generator import random_graph as _random_graph  # noqa: F401 - the old private name
from ..scenarios.scenario import Scenario, make_scenario
from .actions import ActionContext, ActionMap, make_action_map
from .observation import Observation, ObsLayout
from .pipeline import ActionPipeline, check_action, check_saturation
from .reward import Reward, RewardWeights, Termination, fast_x0

# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class EnvConfig:
    """Every option of the environments (README "Options"), validated at construction."""

    scenario: Any = "fixed"
    randomize: Any = False
    dt: float = 0.05
    substeps: int = 5
    max_cycles: int | None = None
    tau_max: float = 20.0
    reward: Any = None
    neighbor_slots: int | None = None
    sensed_slots: int | None = None
    sensing_radius: float | None = None
    terminate_on_collision: bool = False
    state_bound: float = 1e3
    eps: float = 0.05
    safety_radius: float | None = None
    action: Any = "torque"
    saturation: str = "clip"
    safety_filter: Any = False
    sensed_velocity: bool = True
    backend: str = "auto"

    @staticmethod
    def from_options(**options: Any) -> EnvConfig:
        names = {f.name for f in fields(EnvConfig)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise ValueError(f"unknown option(s) {unknown}; valid options are {sorted(names)}")
        return EnvConfig(**options)


MAX_DEFAULT_CYCLES = 1e9  # the default horizon t_final/dt must stay an episode length


def _resolve(cfg: EnvConfig) -> dict[str, Any]:
    """Checked, defaulted option values plus the scenario object."""
    sc: Scenario = make_scenario(cfg.scenario)
    law = sc.law
    out: dict[str, Any] = {"scenario": sc, "law": law}
    out.update(_resolve_timing(cfg, sc))
    rw = cfg.reward
    out["reward"] = (
        RewardWeights()
        if rw is None
        else rw
        if isinstance(rw, RewardWeights)
        else _from_mapping("reward", RewardWeights, rw)
    )
    out["randomize"] = _resolve_randomization(cfg.randomize, sc)
    out.update(_resolve_radii(cfg, law))
    _check_scenario(sc, law, out["randomize"], out["r"])
    out["K"], out["S"] = _slots(cfg, sc, out["randomize"], out["R"])
    if not isinstance(cfg.terminate_on_collision, bool):
        raise ValueError(
            f"terminate_on_collision must be a bool, got {cfg.terminate_on_collision!r}"
        )
    if cfg.terminate_on_collision and out["r"] is None:
        raise ValueError(
            "terminate_on_collision=True needs a safety_radius (the scenario's law has no r)"
        )
    out["state_bound"] = positive("state_bound", cfg.state_bound)
    if out["state_bound"] > 1e30:  # observations are float32: a larger state would read as inf
        raise ValueError(
            f"state_bound must be <= 1e30 (observations are float32), got {cfg.state_bound!r}"
        )
    out["eps"] = positive("eps", cfg.eps)
    if not isinstance(cfg.sensed_velocity, bool):
        raise ValueError(f"sensed_velocity must be a bool, got {cfg.sensed_velocity!r}")
    out["backend"] = resolve_backend(cfg.backend)
    out["action"] = make_action_map(cfg.action, sc)
    check_saturation(cfg.saturation)
    sf = cfg.safety_filter
    if sf is not False and sf is not None and not isinstance(sf, (bool, dict)):
        raise ValueError(
            f"safety_filter must be False, True or a dict of the filter's parameters, got {sf!r}"
        )
    rz_ = out["randomize"]
    check_starts(sc, rz_, out["state_bound"], min_separation_for(rz_, law, out["r"]))
    return out


def _resolve_timing(cfg: EnvConfig, sc: Scenario) -> dict[str, Any]:
    """``dt``, ``substeps``, ``max_cycles`` (default: the scenario's ``t_final / dt``), ``tau_max``."""
    out: dict[str, Any] = {"dt": positive("dt", cfg.dt)}
    out["substeps"] = positive_int("substeps", cfg.substeps)
    if cfg.max_cycles is None:
        cycles = sc.t_final / out["dt"]
        if not cycles <= MAX_DEFAULT_CYCLES:
            raise ValueError(
                f"dt={out['dt']!r} makes {cycles:.3g} control periods of the scenario's "
                f"t_final={sc.t_final:g} s (at most {MAX_DEFAULT_CYCLES:g}): raise dt or set "
                "max_cycles"
            )
        out["max_cycles"] = max(1, int(round(cycles)))
    else:
        out["max_cycles"] = positive_int("max_cycles", cfg.max_cycles)
    out["tau_max"] = positive("tau_max", cfg.tau_max)
    return out


def _resolve_randomization(rz: Any, sc: Scenario) -> Randomization | None:
    """The ``randomize`` option as a :class:`Randomization` (``None``: the scenario's start)."""
    if rz is False or rz is None:
        return None
    if rz is True:
        out = Randomization()
    elif isinstance(rz, Randomization):
        out = rz
    elif isinstance(rz, dict):
        out = _from_mapping("randomize", Randomization, rz)
    else:
        raise ValueError(f"randomize must be a bool, a dict or a Randomization, got {rz!r}")
    if out.graph is not None and not sc.graph.is_fixed:
        raise ValueError(
            "randomize.graph needs a fixed-graph scenario; "
            f"{sc.name!r} switches graphs: set randomize.graph=None"
        )
    return out


def _resolve_radii(cfg: EnvConfig, law: Any) -> dict[str, float | None]:
    """The sensing radius ``R`` and collision radius ``r`` (defaults: the law's), ``R > r``."""
    R = cfg.sensing_radius if cfg.sensing_radius is not None else getattr(law, "R", None)
    r = cfg.safety_radius if cfg.safety_radius is not None else getattr(law, "r", None)
    out = {
        "R": None if R is None else positive("sensing_radius", R),
        "r": None if r is None else positive("safety_radius", r),
    }
    if out["R"] is not None and out["r"] is not None and not out["R"] > out["r"]:
        raise ValueError(
            f"sensing_radius must be > safety_radius (R > r > 0), got R={out['R']}, r={out['r']}"
        )
    return out


BACKENDS = ("auto", "numpy", "numba")


def resolve_backend(backend: Any) -> str:
    """``"auto"`` (numba where installed, unless ``SETAGG_NUMBA=0``), ``"numpy"`` or ``"numba"``
    (an error where numba is not installed) -> ``"numpy"`` or ``"numba"``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        return "numba" if _fast.ENABLED else "numpy"
    if backend == "numba" and _fast.numba is None:
        raise ValueError("backend='numba' needs numba installed (pip install numba), or use 'auto'")
    return backend


def _slots(cfg: EnvConfig, sc: Scenario, rz: Randomization | None, R: float | None):
    """``(K, S)``: neighbour and sensed slots (defaults, or the options checked against n − 1)."""
    n = sc.n
    if cfg.neighbor_slots is None:
        if rz is not None and rz.graph is not None:
            K = n - 1
        else:
            modes = sc.graph.topologies()
            K = max(1, int(max(np.max((np.asarray(g.A) > 0).sum(-1)) for g in modes)))
    else:
        K = _slot_count("neighbor_slots", cfg.neighbor_slots, n)
    if cfg.sensed_slots is None:
        S = 0 if R is None else n - 1
    else:
        S = _slot_count("sensed_slots", cfg.sensed_slots, n)
        if S > 0 and R is None:
            raise ValueError(
                "sensed_slots > 0 needs a sensing_radius (the scenario's law has no R)"
            )
    return K, S


def _slot_count(name: str, value: Any, n: int) -> int:
    """A slot option: an integer in ``[0, n − 1]`` (agent i has at most n − 1 others)."""
    k = positive_int(name, value, minimum=0)
    if k > max(n - 1, 0):
        raise ValueError(
            f"{name} must be <= n - 1 = {n - 1} (agent i has at most {n - 1} other agents; "
            f"more slots would always be empty), got {value!r}"
        )
    return k


def _from_mapping(name: str, cls: type, d: Any) -> Any:
    """``cls(**d)`` with unknown keys and non-mappings reported as ``ValueError``."""
    if not isinstance(d, dict):
        raise ValueError(f"{name} must be a dict or a {cls.__name__}, got {d!r}")
    valid = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - valid)
    if unknown:
        raise ValueError(f"unknown {name} key(s) {unknown}; valid keys are {sorted(valid)}")
    return cls(**d)


def _check_scenario(sc: Scenario, law: Any, rz: Randomization | None, r: float | None) -> None:
    """What the env needs of its scenario: Assumption 1 (X_0, of the convex hulls where sets are
    non-convex, nonempty and bounded: an error naming the sets), the connectivity the law's
    theorem needs (a warning naming it; skipped when graphs are drawn per episode), and under a
    collision-avoiding law initial pairs farther apart than ``r`` (or valid placements)."""
    sets = list(sc.sets) if sc.sets.all_convex else list(sc.sets.convex_hulls())
    st.check_assumption1(sets)
    if law is not None and (rz is None or rz.graph is None):
        name = (law.theorem or law.name) if sc.graph.is_fixed else ctl.ModelBased.theorem
        gr.check_connectivity(sc.graph, name, horizon=sc.t_final)
    if law is None or not law.avoids_collisions or r is None:
        return
    if rz is None:
        i, j, dij = mt.closest_pair(sc.q0)
        if dij <= r:
            raise ValueError(
                f"q0: agents {i} and {j} of {sc.name!r} start {dij:.4g} apart, within the "
                f"safety radius r={r} of {law.name} (Theorem 3 needs every initial distance > r)"
            )
    elif rz.min_separation is not None and rz.min_separation <= r:
        raise ValueError(
            f"randomize.min_separation must be > the safety radius r={r} under {law.name} "
            f"(Theorem 3 needs every initial distance > r), got {rz.min_separation}"
        )


# --------------------------------------------------------------------------- core


@dataclass(frozen=True)
class EnvState:
    """The core's state, read-only (``BatchCore.state_view()``): views whose arrays cannot be
    written, so a reader cannot change an episode by accident."""

    q: np.ndarray  # (E, n, m)
    qd: np.ndarray  # (E, n, m)
    t: np.ndarray  # (E,) time [s]
    steps: np.ndarray  # (E,) control periods since the reset
    shift: np.ndarray  # (E, 1, m) the episode's translation of the sets (zeros without one)
    A: np.ndarray  # (E, n, n) current adjacency


def _read_only(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


class BatchCore:
    """``num_envs`` environments of one configuration, stepped together.

    Components (each built from the configuration unless given): ``generator``
    (:class:`EpisodeGenerator`), ``pipeline`` (:class:`ActionPipeline`), ``observation``
    (:class:`Observation`), ``reward_fn`` (:class:`Reward`), ``termination``
    (:class:`Termination`)."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        num_envs: int = 1,
        *,
        generator: EpisodeGenerator | None = None,
        pipeline: ActionPipeline | None = None,
        observation: Observation | None = None,
        reward_fn: Reward | None = None,
        termination: Termination | None = None,
        **options: Any,
    ) -> None:
        self.config = config if config is not None else EnvConfig.from_options(**options)
        o = _resolve(self.config)
        self.opts = o
        self.scenario: Scenario = o["scenario"]
        self.law: ctl.Law | None = o["law"]
        self.num_envs = positive_int("num_envs", num_envs)
        sc = self.scenario
        self.n, self.m = sc.n, sc.m
        self.dt, self.substeps, self.max_cycles = o["dt"], o["substeps"], o["max_cycles"]
        self.tau_max = o["tau_max"]
        self.R, self.r = o["R"], o["r"]
        self.eps, self.state_bound = o["eps"], o["state_bound"]
        self.model = sc.dynamics
        self.params = self.model.params(self.n)
        self.backend: str = o["backend"]
        compiled = self.backend == "numba"
        self._fast_env = compiled  # compiled observation/reward glue
        self.core = sc.core(backend=self.backend)
        self.generator = generator or EpisodeGenerator(
            sc, o["randomize"], min_separation_for(o["randomize"], self.law, self.r)
        )
        self.pipeline = pipeline or self._build_pipeline(o["action"], compiled)
        self.observation = observation or Observation(
            ObsLayout(self.m, o["K"], o["S"], self.params.shape[-1], self.config.sensed_velocity),
            self.params,
            self.R,
            compiled,
        )
        self.reward_fn = reward_fn or Reward(
            o["reward"], x0=fast_x0(sc.x0() or sc.hull_x0()), r=self.r, eps=self.eps,
            dt=self.dt, needs_spread=not (self.law is not None and self.law.avoids_collisions),
            compiled=compiled,
        )  # fmt: skip
        self.termination = termination or Termination(
            self.config.terminate_on_collision, self.max_cycles
        )
        rw, ob = self.reward_fn, self.observation
        self._fused = (  # the stock components run fused in one compiled call (_post_step)
            compiled
            and self.core.compiled
            and type(rw) is Reward
            and type(ob) is Observation
            and rw.compiled
            and ob.compiled
            and rw.x0_rings is not None
        )
        self._spec: tuple[Any, tuple] = (  # (reward weights, fe.post_step's constant groups)
            (rw.weights, self._post_step_spec()) if self._fused else (None, ())
        )
        E, n, m = self.num_envs, self.n, self.m
        self._no_ccd = np.full((E, n), np.inf)  # min_d without a radius r
        self.q = np.zeros((E, n, m))
        self.qd = np.zeros((E, n, m))
        self.t = np.zeros(E)
        self.steps = np.zeros(E, dtype=np.int64)
        self.started = np.zeros(E, dtype=bool)  # reset() since construction
        self._all_started = False  # every env started (the per-step check without numpy)
        self.q_start = np.zeros((E, n, m))  # each episode's initial state
        self.qd_start = np.zeros((E, n, m))
        self.shift = np.zeros((E, 1, m))
        self.A_env: np.ndarray | None = None  # (E, n, n) per-episode graphs
        self.rngs = [np.random.default_rng() for _ in range(E)]
        g = sc.graph
        self._A_fixed = (  # read-only broadcast of a fixed graph, built once
            np.broadcast_to(g.adjacency(0.0), (E, n, n)) if g.is_fixed else None
        )

    def _build_pipeline(self, action_map: ActionMap, compiled: bool) -> ActionPipeline:
        filt = None
        option = self.config.safety_filter
        if option not in (False, None):
            from .safety import make_safety_filter

            if option is True or (isinstance(option, dict) and "backend" not in option):
                # the filter follows the env's backend unless its own option says otherwise
                option = {**(option if isinstance(option, dict) else {}), "backend": self.backend}
            filt = make_safety_filter(
                option, model=self.model, tau_max=self.tau_max, dt=self.dt,
                substeps=self.substeps, R=self.R, r=self.r,
            )  # fmt: skip
        clip = fe.clip_action if compiled else None
        return ActionPipeline(action_map, self.tau_max, filt, clip, self.config.saturation)

    # -- what the components hold, under the names the shells and policies read
    @property
    def layout(self) -> ObsLayout:
        return self.observation.layout

    @property
    def action_map(self) -> ActionMap:
        return self.pipeline.action_map

    @property
    def reward_w(self) -> RewardWeights:
        return self.reward_fn.weights

    @property
    def rand(self) -> Randomization | None:
        return self.generator.randomization

    @property
    def x0(self) -> Any:
        return self.reward_fn.x0

    @property
    def needs_spread(self) -> bool:
        """Whether "at the target" asks for consensus: not when agents must keep ``r`` apart
        (a collision-avoiding law), where only the distance to X_0 counts."""
        return self.reward_fn.needs_spread

    def at_target(self, d0: np.ndarray, spread: np.ndarray | None) -> np.ndarray:
        """``‖q_i‖_X0 < ε`` and (without collision avoidance) pair spread ``< ε``."""
        return self.reward_fn.at_target(d0, spread)

    # -- time-varying pieces
    def adjacency(self) -> np.ndarray:
        """Current ``(E, n, n)`` adjacency (graph at each env's time)."""
        if self.A_env is not None:
            return self.A_env
        if self._A_fixed is not None:
            return self._A_fixed
        g = self.scenario.graph
        if g.kind == "switching":
            return g.adjacency(self.t + 1e-9 * self.dt)
        return np.stack([g.adjacency(float(ti)) for ti in self.t])  # continuously varying weights

    def offset(self, q: np.ndarray) -> np.ndarray:
        """``q_i − P_Xi(q_i)`` per agent (sets moved by each env's shift)."""
        x = q - self.shift if self.rand is not None else q
        fp = self.core._fast
        if self._fast_env and fp is not None and x.ndim == 3:
            return _fast.offset(fp, x)
        return self.scenario.sets.offset(x)

    # -- reset
    def seed(self, seeds: list[int | None]) -> None:
        self.rngs = [np.random.default_rng(seed_value("seed", s)) for s in seeds]

    def reset(self, idx: np.ndarray | None = None, seeds: list[int | None] | None = None) -> None:
        """Start new episodes in envs ``idx`` (all by default), optionally reseeding them
        (``seeds``: one ``None`` or non-negative int per env of ``idx``)."""
        idx = np.arange(self.num_envs) if idx is None else np.asarray(idx)
        if seeds is not None:
            seeds = list(seeds)
            if len(seeds) != len(idx):
                raise ValueError(
                    f"seed: expected {len(idx)} seeds (one per env), got {len(seeds)}: pass one "
                    "int, or a list with one entry (int or None) per env"
                )
            checked = [seed_value("seed", s) for s in seeds]
            for i, s in zip(idx, checked):
                if s is not None:
                    self.rngs[i] = np.random.default_rng(s)
        if self.rand is None:
            self.q[idx] = self.scenario.q0
            self.qd[idx] = self.scenario.qd0
        else:
            for e in idx:  # reset only: per-env generators keep seeding exact
                ep = self.generator.sample(self.rngs[e])
                self.q[e], self.qd[e], self.shift[e] = ep.q, ep.qd, ep.shift
                if ep.A is not None:
                    if self.A_env is None:
                        self.A_env = np.broadcast_to(
                            self.scenario.graph.adjacency(0.0), (self.num_envs, self.n, self.n)
                        ).copy()
                    self.A_env[e] = ep.A
        self.t[idx] = 0.0
        self.steps[idx] = 0
        self.started[idx] = True
        self.q_start[idx] = self.q[idx]
        self.qd_start[idx] = self.qd[idx]

    def state_view(self) -> EnvState:
        """The current state as read-only arrays (:class:`EnvState`)."""
        A = self.adjacency()
        arrays = (self.q, self.qd, self.t, self.steps, self.shift, A)
        return EnvState(*(_read_only(np.asarray(x)) for x in arrays))

    def episode_scenario(self, e: int = 0) -> Scenario:
        """Env ``e``'s current episode as a :class:`Scenario` (its sampled start, sets moved by
        its shift, its drawn graph), so the same start runs in ``sa.simulate`` too."""
        e = int(e)
        sc = self.scenario
        shift = self.shift[e, 0]
        sets = (
            st.AgentSets([s.translate(shift) for s in sc.sets])
            if self.rand is not None and np.any(shift != 0)
            else sc.sets
        )
        graph = gr.from_adjacency(self.A_env[e]) if self.A_env is not None else sc.graph
        return Scenario(
            dynamics=sc.dynamics, sets=sets, graph=graph, q0=self.q_start[e].copy(),
            qd0=self.qd_start[e].copy(), law=sc.law, t_final=self.max_cycles * self.dt,
            dt=sc.dt, name=f"{sc.name}[episode]", description=sc.description,
        )  # fmt: skip

    def reset_info(self) -> dict[str, np.ndarray]:
        """Per-env, per-agent arrays for the reset's ``info``: with the safety filter,
        ``filter_admissible`` (the start lies in the filter's admissible set, docs/safety.md)."""
        filt = self.pipeline.safety_filter
        if filt is None:
            return {}
        return {"filter_admissible": filt.admissible(self.q, self.qd)}

    # -- observation
    def observe(
        self, A: np.ndarray | None = None, dtype: Any = np.float32, off: np.ndarray | None = None
    ) -> np.ndarray:
        """Observations ``(E, n, obs_size)`` float32 (:mod:`setagg_env.envs.observation`);
        ``dtype=np.float64`` gives the same values unrounded (for exact reference checks).
        ``off``: :meth:`offset` of the current state, if already computed."""
        A = self.adjacency() if A is None else A
        off = self.offset(self.q) if off is None else off
        return self.observation(self.q, self.qd, off, A, dtype)

    # -- step
    def step(
        self, action: np.ndarray, checked: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One control period for every env: the action pipeline (:mod:`setagg_env.envs.pipeline`:
        validation, action map, clip, safety filter), the held torque integrated with swept
        collision detection, the bound check, then observation, reward and termination.
        Returns ``obs (E, n, d) float32, reward (E, n), terminated (E,), truncated (E,), info``.
        ``checked=True``: ``action`` is already a finite float64 array of that shape (the
        PettingZoo env validates its action dict itself)."""
        if not self._all_started and not self.started.all():
            raise RuntimeError("step() before reset(): call reset() first")
        self._all_started = True
        a = action if checked else check_action(action, self.q.shape)
        A = self.adjacency()
        applied = self.pipeline(a, self.q, self.qd, lambda: self.action_context(A))
        q, qd, min_d = self._integrate(applied.tau)
        bad = self._keep_finite(q, qd)
        self.t += self.dt
        self.steps += 1
        obs, reward, info = self._post_step(applied.effort_action, A, min_d)
        info.update(applied.info)
        info["diverged"] = bad
        pen = self.reward_fn.divergence(bad, self.max_cycles - self.steps, self.n)
        info["r_diverged"] = pen
        if bad.any():  # zeros unless reward.diverged > 0
            reward = reward + pen
        terminated, truncated = self.termination(bad, info["collided"], self.steps)
        return obs, reward, terminated, truncated, info

    def _integrate(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``tau`` held for ``dt`` in ``substeps`` RK4 steps from the current state; with a
        safety radius, each agent's smallest pair distance swept over the period (CCD)."""
        q, qd = self.q, self.qd
        h = self.dt / self.substeps
        min_d = np.full(q.shape[:-1], np.inf) if self.r is not None else self._no_ccd
        fp = self.core._fast  # the arm's compiled plan (None: other models, sets or numpy)
        if self._fast_env and fp is not None:  # every substep (and its CCD) in one call
            q_new, qd_new = np.empty_like(q), np.empty_like(qd)
            threaded = _fast.threaded(q.shape[0], self.n)
            (fe.hold_steps_parallel if threaded else fe.hold_steps_serial)(
                np.ascontiguousarray(q), np.ascontiguousarray(qd), tau, h, self.substeps,
                fp.theta, self.r is not None, q_new, qd_new, min_d,
            )  # fmt: skip
            return q_new, qd_new, min_d
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is flagged after
            for _ in range(self.substeps):
                q_new, qd_new = self.core.rk4_hold(q, qd, tau, h)
                if self.r is not None:
                    if self._fast_env:
                        fe.swept_min(q, q_new, min_d)  # fmin into min_d, compiled
                    else:
                        d = segment_min_pair_distance(q, q_new, per_agent=True)
                        min_d = np.fmin(min_d, d)
                q, qd = q_new, qd_new
        return q, qd, min_d

    def _keep_finite(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Commit the new state; envs that went non-finite or beyond ``state_bound`` keep their
        last finite state (never a NaN observation). Returns those envs ``(E,)``."""
        sb = self.state_bound
        if self._fast_env:
            bad = np.empty(q.shape[0], dtype=bool)
            any_bad = fe.out_of_bounds(q, qd, float(sb), bad)
        else:  # |x| <= bound is False for NaN and inf
            bad = ~((np.abs(q) <= sb).all((-1, -2)) & (np.abs(qd) <= sb).all((-1, -2)))
            any_bad = bad.any()
        if any_bad:
            q = np.where(bad[:, None, None], self.q, q)
            qd = np.where(bad[:, None, None], self.qd, qd)
        self.q, self.qd = q, qd
        return bad

    def _post_step(self, u: np.ndarray, A: np.ndarray, min_d: np.ndarray):
        """Observation and reward at the new state (``u``: applied torque over τ_max, ``A``: the
        step's adjacency, ``min_d``: the swept pair distances). With the numba backend, the arm
        and a polygon X₀, the stock components run fused in one compiled call
        (``fe.post_step``: the same kernels the components call); anything else — other
        models, X₀ or injected components — calls the components."""
        q, qd = self.q, self.qd
        A_new = self.adjacency()
        if not self._fused:
            off = self.offset(q)
            obs = self.observation(q, qd, off, A_new)
            reward, info = self.reward(u, A, min_d, off=off)
            return obs, reward, info
        rw = self.reward_fn
        if self._spec[0] is not rw.weights:  # the constructor's, unless the weights were replaced
            self._spec = (rw.weights, self._post_step_spec())
        E, n = q.shape[0], self.n
        obs = np.empty((E, n, self.observation.layout.size), dtype=np.float32)
        rows, n_col, success = rw.buffers((E, n))
        fe.post_step((q, qd, u, A_new, A, self.shift), self._spec[1], (obs, rows, n_col, success))
        reward, info = rw.info(rows, n_col, success, min_d)
        return obs, reward, info

    def _post_step_spec(self) -> tuple:
        """``fe.post_step``'s constant groups: the observation layout, the sets' compiled plan,
        X₀'s polygon rings and the reward constants (weights as an array)."""
        ob, rw, fp = self.observation, self.reward_fn, self.core._fast
        L = ob.layout
        w, eps5, r = rw.consts()
        layout = (ob.params, L.K, L.S, int(L.sensed_velocity), ob.R2)
        rew = (r, rw.eps, rw.needs_spread, rw.dt, eps5, w)
        return layout, (fp.kind, fp.p1, fp.p2), rw.x0_rings, rew

    def action_context(self, A: np.ndarray | None = None) -> ActionContext:
        """What an action map reads at the current state (:mod:`setagg_env.envs.actions`)."""
        return ActionContext(
            q=self.q,
            qd=self.qd,
            offset=self.offset(self.q),
            A=self.adjacency() if A is None else A,
            model=self.model,
            tau_max=self.tau_max,
            compiled=self._fast_env,
        )

    def dist_to_x0(self, q: np.ndarray) -> np.ndarray:
        """``‖q_i‖_X0`` per agent ``(E, n)`` (X₀ moved by each env's shift)."""
        return self.reward_fn.dist_to_x0(q, self.shift if self.rand is not None else None)

    def reward(
        self, a: np.ndarray, A: np.ndarray, min_d_env: np.ndarray, off: np.ndarray | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward terms and metrics per agent ``(E, n)`` at the current state (see
        :class:`RewardWeights`); ``a``: the applied torque over τ_max."""
        off = self.offset(self.q) if off is None else off
        shift = self.shift if self.rand is not None else None
        return self.reward_fn(self.q, self.qd, off, a, A, min_d_env, shift)

    # -- state for centralized critics
    def state(self) -> np.ndarray:
        """Global state ``(E, n·(2m) + n·m)``: all q, q̇ and offsets, float32."""
        return np.concatenate(
            [
                self.q.reshape(self.num_envs, -1),
                self.qd.reshape(self.num_envs, -1),
                self.offset(self.q).reshape(self.num_envs, -1),
            ],
            -1,
        ).astype(np.float32)

    def central_obs(self) -> np.ndarray:
        """Centralized observation ``(E, 3nm + n(n−1)/2 + 1)`` float32: :meth:`state`, the
        current weights ``a_ij`` (upper triangle, row by row) and ``steps / max_cycles``."""
        iu = np.triu_indices(self.n, 1)
        A = np.asarray(self.adjacency())[:, iu[0], iu[1]]
        frac = (self.steps / self.max_cycles)[:, None]
        return np.concatenate([self.state(), A, frac], -1).astype(np.float32)

    @property
    def state_size(self) -> int:
        return 3 * self.n * self.m

    def expert_action(self, law: ctl.Law | None = None) -> np.ndarray:
        """The law's full-state torque as a normalized action ``(E, n, m)`` (reference for the
        decentralized expert; the expert policy in ``baselines`` works from observations)."""
        law = law or self.law
        tau = law(self.q, self.qd, self.offset(self.q), self.adjacency(), self.model)
        return np.clip(tau / self.tau_max, -1.0, 1.0)

    def options_dict(self) -> dict[str, Any]:
        d = asdict(self.config)
        d["scenario"] = self.scenario.name
        return d


def segment_min_pair_distance(
    q0: np.ndarray, q1: np.ndarray, per_agent: bool = False
) -> np.ndarray:
    """Smallest pair distance over a substep with positions moving linearly from ``q0`` to
    ``q1`` (continuous collision detection: two agents cannot pass through each other unseen).
    ``(E, n, m) -> (E,)``; with ``per_agent=True`` each agent's smallest distance to any other
    ``(E, n)``."""
    d0 = ctl.pair_offsets(q0)
    d1 = ctl.pair_offsets(q1)
    dd = d1 - d0
    a = np.einsum("...m,...m->...", dd, dd)
    b = np.einsum("...m,...m->...", d0, dd)
    s = np.clip(np.where(a > 0, -b / np.where(a > 0, a, 1.0), 0.0), 0.0, 1.0)
    closest = d0 + s[..., None] * dd
    dist2 = np.einsum("...m,...m->...", closest, closest)
    n = q0.shape[-2]
    dist2 = np.where(np.eye(n, dtype=bool), np.inf, dist2)
    if per_agent:
        return np.sqrt(dist2.min(axis=-1))
    return np.sqrt(dist2.min(axis=(-1, -2)))


__all__ = [
    "RANDOM_GRAPHS",
    "BatchCore",
    "EnvConfig",
    "EnvState",
    "EpisodeGenerator",
    "ObsLayout",
    "Observation",
    "Randomization",
    "Reward",
    "RewardWeights",
    "Termination",
    "fast_x0",
    "segment_min_pair_distance",
]
