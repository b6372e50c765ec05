"""The batched environment core: ``E`` environments × ``n`` agents stepped as arrays.

The PettingZoo env (``E = 1``), the Gymnasium centralized env and the SB3 vector env are
thin shells around :class:`BatchCore`; observations, rewards and flags are computed here
once, for every env and agent, with no Python loop over either.

Observation of agent i (float32, in this order; ``K`` neighbour slots, ``S`` sensed slots,
``p`` model parameters; spec §6 — only what agent i may know):

=======================  =========  =====================================================
field                    size       meaning
=======================  =========  =====================================================
``q``                    m          own position q_i (absolute, unscaled)
``qd``                   m          own velocity q̇_i
``offset``               m          q_i − P_Xi(q_i)
``nbr[k].rel``           m (×K)     q_i − q_j of the k-th current neighbour (by index j)
``nbr[k].rel_vel``       m (×K)     q̇_i − q̇_j
``nbr[k].weight``        1 (×K)     a_ij(t)
``nbr[k].mask``          1 (×K)     1 if the slot holds a neighbour
``sensed[s].rel``        m (×S)     q_i − q_j of the s-th nearest agent within R
``sensed[s].rel_vel``    m (×S)     q̇_i − q̇_j (``sensed_velocity=True``, the default: beyond
                                    the paper's information structure, spec §8)
``sensed[s].mask``       1 (×S)     1 if the slot holds an agent
``params``               p          own model parameters (θ of the arm, mass, …)
=======================  =========  =====================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from . import _fast
from . import _fast_env as fe
from . import control as ctl
from . import graphs as gr
from . import metrics as mt
from . import sets as st
from ._validate import positive, positive_int, seed_value
from .actions import ActionContext, ActionMap, make_action_map
from .pipeline import ActionPipeline, check_action
from .scenarios import Scenario, make_scenario

# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class Randomization:
    """A seeded distribution over episodes (``randomize=`` option); n stays fixed.

    - ``q0_range``: initial positions uniform in ``[-q0_range, q0_range]^m`` (around the sets' shift)
    - ``qd0_range``: initial velocities uniform in ``[-qd0_range, qd0_range]^m``
    - ``set_shift``: the whole configuration of sets translated by ``U(-set_shift, set_shift)^m``
      (so X_0 stays nonempty and bounded)
    - ``graph``: ``None`` keeps the scenario's graph; ``"random_geometric"``, ``"erdos_renyi"``,
      ``"ring"``, ``"path"``, ``"star"``, ``"complete"``, ``"ladder"`` draws a connected graph per
      episode (fixed-graph scenarios only; ``graph_param`` is the radius or edge probability)
    - ``min_separation``: smallest initial pair distance (default ``2 r`` with a collision law)
    """

    q0_range: float = 10.0
    qd0_range: float = 0.0
    set_shift: float = 0.0
    graph: str | None = None
    graph_param: float = 0.5
    min_separation: float | None = None

    def __post_init__(self) -> None:
        positive("randomize.q0_range", self.q0_range)
        positive("randomize.qd0_range", self.qd0_range, strict=False)
        positive("randomize.set_shift", self.set_shift, strict=False)
        if self.graph not in RANDOM_GRAPHS:
            raise ValueError(
                f"randomize.graph must be one of {list(RANDOM_GRAPHS)}, got {self.graph!r}"
            )
        positive("randomize.graph_param", self.graph_param)
        if self.graph == "erdos_renyi" and self.graph_param > 1:
            raise ValueError(
                "randomize.graph_param is the edge probability p of erdos_renyi and must be in "
                f"(0, 1], got {self.graph_param!r}"
            )
        if self.min_separation is not None:
            positive("randomize.min_separation", self.min_separation)


RANDOM_GRAPHS = (
    None,
    "random_geometric",
    "erdos_renyi",
    "ring",
    "path",
    "star",
    "complete",
    "ladder",
)


@dataclass(frozen=True)
class RewardWeights:
    """Per-agent reward (README "Reward"): ``r_i = −dt·(x0·‖q_i‖_X0 + x0_log·log(1 + ‖q_i‖_X0/(ε/5)) + own·‖q_i‖_Xi +
    nbr·mean_j∈N_i ‖q_i − q_j‖ + effort·‖a_i‖² + collision·#{j: ‖q_i − q_j‖ < r}) + dt·success·1[done_i]``,
    then mixed ``(1 − global_mix)·r_i + global_mix·mean_j r_j``."""

    x0: float = 1.0
    x0_log: float = 0.0
    own: float = 0.0
    nbr: float = 0.5
    effort: float = 0.01
    collision: float = 10.0
    success: float = 0.0
    global_mix: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(f"reward.{f.name}", getattr(self, f.name), strict=False)
        if self.global_mix > 1:
            raise ValueError(f"reward.global_mix must be in [0, 1], got {self.global_mix}")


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


def _resolve(cfg: EnvConfig) -> dict[str, Any]:
    """Checked, defaulted option values plus the scenario object."""
    sc: Scenario = make_scenario(cfg.scenario)
    law = sc.law
    out: dict[str, Any] = {"scenario": sc, "law": law}
    out["dt"] = positive("dt", cfg.dt)
    out["substeps"] = positive_int("substeps", cfg.substeps)
    out["max_cycles"] = (
        max(1, int(round(sc.t_final / out["dt"])))
        if cfg.max_cycles is None
        else positive_int("max_cycles", cfg.max_cycles)
    )
    out["tau_max"] = positive("tau_max", cfg.tau_max)
    rw = cfg.reward
    out["reward"] = (
        RewardWeights()
        if rw is None
        else rw
        if isinstance(rw, RewardWeights)
        else _from_mapping("reward", RewardWeights, rw)
    )
    rz = cfg.randomize
    if rz is False or rz is None:
        out["randomize"] = None
    elif rz is True:
        out["randomize"] = Randomization()
    elif isinstance(rz, Randomization):
        out["randomize"] = rz
    elif isinstance(rz, dict):
        out["randomize"] = _from_mapping("randomize", Randomization, rz)
    else:
        raise ValueError(f"randomize must be a bool, a dict or a Randomization, got {rz!r}")
    if (
        out["randomize"] is not None
        and out["randomize"].graph is not None
        and not sc.graph.is_fixed
    ):
        raise ValueError(
            "randomize.graph needs a fixed-graph scenario; "
            f"{sc.name!r} switches graphs: set randomize.graph=None"
        )
    law_R = getattr(law, "R", None)
    R = cfg.sensing_radius if cfg.sensing_radius is not None else law_R
    out["R"] = None if R is None else positive("sensing_radius", R)
    r = cfg.safety_radius if cfg.safety_radius is not None else getattr(law, "r", None)
    out["r"] = None if r is None else positive("safety_radius", r)
    if out["R"] is not None and out["r"] is not None and not out["R"] > out["r"]:
        raise ValueError(
            f"sensing_radius must be > safety_radius (R > r > 0), got R={out['R']}, r={out['r']}"
        )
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
    sf = cfg.safety_filter
    if sf is not False and sf is not None and not isinstance(sf, (bool, dict)):
        raise ValueError(
            f"safety_filter must be False, True or a dict of the filter's parameters, got {sf!r}"
        )
    rz_ = out["randomize"]
    _check_starts(sc, rz_, out["state_bound"], _min_separation(rz_, law, out["r"]))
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


def _min_separation(rz: Randomization | None, law: Any, r: float | None) -> float | None:
    """The smallest initial pair distance of a drawn episode: ``randomize.min_separation``, else
    ``2 r`` under a collision-avoiding law, else none."""
    if rz is None:
        return None
    if rz.min_separation is None and r is not None and law is not None and law.avoids_collisions:
        return 2.0 * r
    return rz.min_separation


def _check_starts(
    sc: Scenario, rz: Randomization | None, bound: float, min_sep: float | None
) -> None:
    """Initial states the env can run: inside ``state_bound`` (beyond it an episode would end at
    step 1; ``state_bound <= 1e30`` keeps float32 observations finite), a random graph that can
    be drawn, and room to place the agents ``min_sep`` apart."""
    if rz is None:
        for name, x in (("q0", sc.q0), ("qd0", sc.qd0)):
            big = float(np.max(np.abs(x))) if x.size else 0.0
            if big > bound:
                raise ValueError(
                    f"{name} of scenario {sc.name!r} reaches |{name}| = {big:.4g} > "
                    f"state_bound={bound:.4g}: every episode would end at step 1; raise "
                    f"state_bound (at most 1e30, observations are float32) or move the start"
                )
        return
    if rz.set_shift + rz.q0_range > bound:
        raise ValueError(
            f"randomize.q0_range + randomize.set_shift = {rz.q0_range:.4g} + {rz.set_shift:.4g} "
            f"must be <= state_bound={bound:.4g} (a start beyond it ends the episode at step 1; "
            "observations are float32): lower them or raise state_bound (at most 1e30)"
        )
    if rz.qd0_range > bound:
        raise ValueError(
            f"randomize.qd0_range={rz.qd0_range:.4g} must be <= state_bound={bound:.4g} (a start "
            "beyond it ends the episode at step 1): lower it or raise state_bound (at most 1e30)"
        )
    if rz.graph is not None:
        _check_random_graph(rz, sc.n)
    if min_sep is not None and sc.n > 1:
        _check_packing(rz, sc.n, sc.m, min_sep)


def _check_random_graph(rz: Randomization, n: int) -> None:
    """Draw one graph of ``rz.graph`` with a throwaway generator: what reset will do."""
    try:
        _random_graph(rz.graph, n, rz.graph_param, np.random.default_rng(0))
    except ValueError as exc:
        hint = ""
        if rz.graph == "random_geometric":
            thr = float(np.sqrt(np.log(max(n, 2)) / (np.pi * n)))
            hint = (
                f" (agents are uniform in the unit square: the connectivity threshold is about "
                f"sqrt(ln n / (pi n)) = {thr:.3g}; a radius >= sqrt(2) always connects)"
            )
        elif rz.graph == "erdos_renyi":
            hint = f" (connectivity needs p above about ln(n)/n = {np.log(max(n, 2)) / n:.3g})"
        if not hint:
            raise ValueError(
                f"randomize.graph={rz.graph!r} cannot be built for n={n} agents ({exc}): "
                "choose another randomize.graph"
            ) from None
        raise ValueError(
            f"randomize.graph_param={rz.graph_param!r} cannot give a connected {rz.graph} graph "
            f"of n={n} agents{hint}: raise randomize.graph_param ({exc})"
        ) from None


def _check_packing(rz: Randomization, n: int, m: int, min_sep: float) -> None:
    """Room for ``n`` agents pairwise ``> min_sep`` apart in ``[-q0_range, q0_range]^m``: the
    volume bound first (balls of radius ``min_sep/2`` around the agents are disjoint and lie in
    the cube grown by ``min_sep/2``), then one trial of reset's sampler (1000 draws)."""
    from math import gamma, pi

    vol_ball = pi ** (m / 2) / gamma(m / 2 + 1) * (min_sep / 2) ** m
    need = ((n * vol_ball) ** (1.0 / m) - min_sep) / 2  # smallest q0_range by volume
    if rz.q0_range < need:
        raise ValueError(
            f"randomize.q0_range={rz.q0_range:.4g} is too small to place n={n} agents "
            f"{min_sep:.4g} apart in [-q0_range, q0_range]^{m} (volume bound: q0_range >= "
            f"{need:.4g}): raise randomize.q0_range or lower randomize.min_separation"
        )
    rng = np.random.default_rng(0)
    for _ in range(1000):
        q = rng.uniform(-rz.q0_range, rz.q0_range, (n, m))
        if mt.min_pair_distance(q) > min_sep:
            return
    raise ValueError(
        f"randomize.q0_range={rz.q0_range:.4g}: drawing n={n} agents uniformly in "
        f"[-q0_range, q0_range]^{m} gives no placement {min_sep:.4g} apart in 1000 draws "
        "(reset would fail): raise randomize.q0_range or lower randomize.min_separation"
    )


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
        theorem = {"control1": "Theorem 1", "control2": "Theorem 2", "control3": "Theorem 3"}
        name = theorem.get(law.name, law.name) if sc.graph.is_fixed else "Theorem 2"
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


# --------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class ObsLayout:
    """Where each field sits in an agent's observation vector."""

    m: int
    K: int
    S: int
    p: int
    sensed_velocity: bool = True

    @property
    def nbr_width(self) -> int:
        return 2 * self.m + 2

    @property
    def sensed_width(self) -> int:
        return (2 if self.sensed_velocity else 1) * self.m + 1

    @property
    def size(self) -> int:
        return 3 * self.m + self.K * self.nbr_width + self.S * self.sensed_width + self.p

    def slices(self) -> dict[str, slice]:
        m, K, S = self.m, self.K, self.S
        a = 3 * m
        b = a + K * self.nbr_width
        c = b + S * self.sensed_width
        return {
            "q": slice(0, m),
            "qd": slice(m, 2 * m),
            "offset": slice(2 * m, 3 * m),
            "nbr": slice(a, b),
            "sensed": slice(b, c),
            "params": slice(c, c + self.p),
        }

    def decode(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Split observations ``(..., size)`` into named fields (float64)."""
        o = np.asarray(obs, dtype=np.float64)
        sl = self.slices()
        m = self.m
        nbr = o[..., sl["nbr"]].reshape(o.shape[:-1] + (self.K, self.nbr_width))
        sen = o[..., sl["sensed"]].reshape(o.shape[:-1] + (self.S, self.sensed_width))
        sv = self.sensed_velocity
        return {
            "q": o[..., sl["q"]],
            "qd": o[..., sl["qd"]],
            "offset": o[..., sl["offset"]],
            "nbr_rel": nbr[..., :m],
            "nbr_rel_vel": nbr[..., m : 2 * m],
            "nbr_weight": nbr[..., 2 * m],
            "nbr_mask": nbr[..., 2 * m + 1] > 0.5,
            "sensed_rel": sen[..., :m],
            "sensed_rel_vel": sen[..., m : 2 * m] if sv else np.zeros_like(sen[..., :m]),
            "sensed_mask": sen[..., -1] > 0.5,
            "params": o[..., sl["params"]],
        }

    def table(self) -> list[tuple[str, int]]:
        return [
            ("q", self.m),
            ("qd", self.m),
            ("offset", self.m),
            (f"nbr x{self.K}: rel, rel_vel, weight, mask", self.K * self.nbr_width),
            (
                f"sensed x{self.S}: rel, {'rel_vel, ' if self.sensed_velocity else ''}mask",
                self.S * self.sensed_width,
            ),
            ("params", self.p),
        ]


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


@dataclass
class StepInfo:
    """Per-env, per-agent arrays reported in ``info``."""

    arrays: dict[str, np.ndarray] = field(default_factory=dict)


class BatchCore:
    """``num_envs`` environments of one configuration, stepped together."""

    def __init__(self, config: EnvConfig | None = None, num_envs: int = 1, **options: Any) -> None:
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
        self.reward_w: RewardWeights = o["reward"]
        self._reward_wv: tuple[Any, np.ndarray] = (None, np.empty(0))  # (weights, as an array)
        self._no_ccd = np.full((self.num_envs, self.n), np.inf)  # min_d without a radius r
        self.rand: Randomization | None = o["randomize"]
        self.R, self.r = o["R"], o["r"]
        self.eps, self.state_bound = o["eps"], o["state_bound"]
        self.model = sc.dynamics
        self.params = self.model.params(self.n)
        self.layout = ObsLayout(
            self.m, o["K"], o["S"], self.params.shape[-1], self.config.sensed_velocity
        )
        self.x0 = fast_x0(sc.x0() or sc.hull_x0())
        self._x0_rings = (
            fe.polygon_rings(self.x0.vertices) if isinstance(self.x0, st.ConvexPolygon) else None
        )
        self.backend: str = o["backend"]
        self._fast_env = self.backend == "numba"  # compiled observation/reward glue
        self.core = sc.core(backend=self.backend)
        self.action_map: ActionMap = o["action"]
        filt = None
        if self.config.safety_filter not in (False, None):
            from .safety import make_safety_filter

            filt = make_safety_filter(
                self.config.safety_filter, model=self.model, tau_max=self.tau_max, dt=self.dt,
                substeps=self.substeps, R=self.R, r=self.r,
            )  # fmt: skip
        self.pipeline = ActionPipeline(
            self.action_map, self.tau_max, filt, fe.clip_action if self._fast_env else None
        )
        E, n, m = self.num_envs, self.n, self.m
        self.q = np.zeros((E, n, m))
        self.qd = np.zeros((E, n, m))
        self.t = np.zeros(E)
        self.steps = np.zeros(E, dtype=np.int64)
        self.started = np.zeros(E, dtype=bool)  # reset() since construction
        self.q_start = np.zeros((E, n, m))  # each episode's initial state
        self.qd_start = np.zeros((E, n, m))
        self.shift = np.zeros((E, 1, m))
        self.A_env: np.ndarray | None = None  # (E, n, n) per-episode graphs
        self.rngs = [np.random.default_rng() for _ in range(E)]
        self._eye = np.eye(n, dtype=bool)
        g = sc.graph
        self._A_fixed = (  # read-only broadcast of a fixed graph, built once
            np.broadcast_to(g.adjacency(0.0), (E, n, n)) if g.is_fixed else None
        )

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
        self.rngs = [np.random.default_rng(s) for s in seeds]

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
        sc = self.scenario
        if self.rand is None:
            self.q[idx] = sc.q0
            self.qd[idx] = sc.qd0
        else:
            self._sample(idx)
        self.t[idx] = 0.0
        self.steps[idx] = 0
        self.started[idx] = True
        self.q_start[idx] = self.q[idx]
        self.qd_start[idx] = self.qd[idx]

    def state_view(self) -> EnvState:
        """The current state as read-only arrays (:class:`EnvState`)."""
        A = self.adjacency()
        return EnvState(
            *(
                _read_only(np.asarray(x))
                for x in (self.q, self.qd, self.t, self.steps, self.shift, A)
            )
        )

    def episode_scenario(self, e: int = 0) -> Scenario:
        """Env ``e``'s current episode as a :class:`Scenario` (its sampled start, sets moved by
        its shift, its drawn graph), so the same start runs in ``sa.simulate`` too."""
        from . import graphs as gr_

        e = int(e)
        sc = self.scenario
        shift = self.shift[e, 0]
        sets = (
            st.AgentSets([s.translate(shift) for s in sc.sets])
            if self.rand is not None and np.any(shift != 0)
            else sc.sets
        )
        graph = gr_.from_adjacency(self.A_env[e]) if self.A_env is not None else sc.graph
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

    def _sample(self, idx: np.ndarray) -> None:
        rz = self.rand
        n, m = self.n, self.m
        min_sep = _min_separation(rz, self.law, self.r)
        for e in idx:  # reset only: per-env generators keep seeding exact
            rng = self.rngs[e]
            shift = (
                rng.uniform(-rz.set_shift, rz.set_shift, (1, m))
                if rz.set_shift > 0
                else np.zeros((1, m))
            )
            for _ in range(1000):
                q = shift + rng.uniform(-rz.q0_range, rz.q0_range, (n, m))
                if min_sep is None or mt.min_pair_distance(q) > min_sep:
                    break
            else:
                raise ValueError(
                    f"randomize: could not place {n} agents {min_sep} apart in "
                    f"[-{rz.q0_range}, {rz.q0_range}]^{m}: raise q0_range"
                )
            self.q[e] = q
            self.qd[e] = (
                rng.uniform(-rz.qd0_range, rz.qd0_range, (n, m)) if rz.qd0_range > 0 else 0.0
            )
            self.shift[e] = shift
            if rz.graph is not None:
                if self.A_env is None:
                    self.A_env = np.broadcast_to(
                        self.scenario.graph.adjacency(0.0), (self.num_envs, n, n)
                    ).copy()
                self.A_env[e] = _random_graph(rz.graph, n, rz.graph_param, rng).A

    # -- observation
    def observe(
        self, A: np.ndarray | None = None, dtype: Any = np.float32, off: np.ndarray | None = None
    ) -> np.ndarray:
        """Observations ``(E, n, obs_size)`` float32 (layout in the module docstring);
        ``dtype=np.float64`` gives the same values unrounded (for exact reference checks).
        ``off``: :meth:`offset` of the current state, if already computed."""
        E, n, m = self.num_envs, self.n, self.m
        L = self.layout
        A = self.adjacency() if A is None else A
        off = self.offset(self.q) if off is None else off
        dtype = np.dtype(dtype)
        if self._fast_env and dtype in (np.float32, np.float64):
            out = np.empty((E, n, L.size), dtype=dtype)
            R2 = 0.0 if self.R is None else float(self.R) ** 2
            SV = int(L.sensed_velocity)
            fe.observe(self.q, self.qd, off, A, self.params, L.K, L.S, SV, R2, out)
            return out
        out = np.zeros((E, n, L.size), dtype=np.float64)
        sl = L.slices()
        out[..., sl["q"]] = self.q
        out[..., sl["qd"]] = self.qd
        out[..., sl["offset"]] = off
        rel = ctl.pair_offsets(self.q)  # (E, n, n, m)
        if L.K:
            mask = A > 0
            order = np.argsort(~mask, axis=-1, kind="stable")[
                ..., : L.K
            ]  # neighbours first, by index

            def take(a: np.ndarray) -> np.ndarray:
                return np.take_along_axis(a, order[..., None] if a.ndim == 4 else order, axis=2)

            relv = ctl.pair_offsets(self.qd)
            nb = np.zeros((E, n, L.K, L.nbr_width))  # slots beyond n stay empty (zeros)
            k = order.shape[-1]
            mk = take(mask)
            nb[..., :k, :m] = take(rel) * mk[..., None]
            nb[..., :k, m : 2 * m] = take(relv) * mk[..., None]
            nb[..., :k, 2 * m] = take(A)
            nb[..., :k, 2 * m + 1] = mk
            out[..., sl["nbr"]] = nb.reshape(E, n, -1)
        if L.S:
            d2 = np.einsum("eijm,eijm->eij", rel, rel)
            d2 = np.where(self._eye, np.inf, d2)
            order = np.argsort(d2, axis=-1, kind="stable")[..., : L.S]
            near = np.take_along_axis(d2, order, axis=2) < self.R**2
            se = np.zeros((E, n, L.S, L.sensed_width))
            k = order.shape[-1]
            se[..., :k, :m] = np.take_along_axis(rel, order[..., None], axis=2) * near[..., None]
            if L.sensed_velocity:
                relv = ctl.pair_offsets(self.qd)
                se[..., :k, m : 2 * m] = (
                    np.take_along_axis(relv, order[..., None], axis=2) * near[..., None]
                )
            se[..., :k, -1] = near
            out[..., sl["sensed"]] = se.reshape(E, n, -1)
        if L.p:
            out[..., sl["params"]] = self.params
        return out.astype(dtype)

    # -- step
    def step(
        self, action: np.ndarray, checked: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Apply policy actions ``(E, n, m)`` for one control period through the action pipeline
        (:mod:`setagg_env.pipeline`: action map, clip, safety filter). Returns ``obs (E,n,d) float32, reward (E,n), terminated (E,), truncated (E,), info``.
        ``checked=True``: ``action`` is already a finite float64 array of that shape (the
        PettingZoo env validates its action dict itself)."""
        if not self.started.all():
            raise RuntimeError("step() before reset(): call reset() first")
        a = action if checked else check_action(action, self.q.shape)
        fast = self._fast_env
        A = self.adjacency()
        applied = self.pipeline(a, self.q, self.qd, lambda: self.action_context(A))
        tau, a = applied.tau, applied.effort_action
        q, qd = self.q, self.qd
        h = self.dt / self.substeps
        # per agent, the smallest swept pair distance over the control period (only with r)
        min_d = np.full(q.shape[:-1], np.inf) if self.r is not None else self._no_ccd
        fp = self.core._fast  # the arm's compiled plan (None: other models or sets)
        arm = fast and fp is not None
        if arm:  # every substep (and its CCD) in one compiled call
            q_new, qd_new = np.empty_like(q), np.empty_like(qd)
            threaded = _fast.threaded(q.shape[0], self.n)
            (fe.hold_steps_parallel if threaded else fe.hold_steps_serial)(
                np.ascontiguousarray(q), np.ascontiguousarray(qd), tau, h, self.substeps,
                fp.theta, self.r is not None, q_new, qd_new, min_d,
            )  # fmt: skip
            q, qd = q_new, qd_new
        else:
            with np.errstate(over="ignore", invalid="ignore"):  # divergence is flagged below
                for _ in range(self.substeps):
                    q_new, qd_new = self.core.rk4_hold(q, qd, tau, h)
                    if self.r is not None:
                        if fast:
                            fe.swept_min(q, q_new, min_d)  # fmin into min_d, compiled
                        else:
                            d = segment_min_pair_distance(q, q_new, per_agent=True)
                            min_d = np.fmin(min_d, d)
                    q, qd = q_new, qd_new
        # non-finite or beyond state_bound (|x| <= bound is False for NaN and inf)
        sb = self.state_bound
        if fast:
            bad = np.empty(q.shape[0], dtype=bool)
            any_bad = fe.out_of_bounds(q, qd, float(sb), bad)
        else:
            bad = ~((np.abs(q) <= sb).all((-1, -2)) & (np.abs(qd) <= sb).all((-1, -2)))
            any_bad = bad.any()
        if any_bad:  # keep the last finite state: never a NaN observation
            q = np.where(bad[:, None, None], self.q, q)
            qd = np.where(bad[:, None, None], self.qd, qd)
        self.q, self.qd = q, qd
        self.t += self.dt
        self.steps += 1
        A_new = self.adjacency()
        if arm and self._x0_rings is not None:
            # offsets, observations, X0 distances and reward rows in one compiled call
            E, n, L = self.num_envs, self.n, self.layout
            obs = np.empty((E, n, L.size), dtype=np.float32)
            off, d0 = np.empty_like(q), np.empty((E, n))
            buf, n_col, success = self._reward_buffers()
            wv, eps5, r_ = self._reward_consts()
            R2 = 0.0 if self.R is None else float(self.R) ** 2
            fe.post_step(
                q, qd, a, A_new, A, self.params, L.K, L.S, int(L.sensed_velocity), R2, fp.kind, fp.p1, fp.p2, self.shift,
                *self._x0_rings, r_, self.eps, self.needs_spread, self.dt, eps5, wv,
                obs, off, d0, buf, n_col, success,
            )  # fmt: skip
            reward, info = self._reward_info(buf, n_col, success, min_d)
        else:
            off = self.offset(q)
            obs = self.observe(A_new, off=off)
            reward, info = self.reward(a, A, min_d, off=off)
        info.update(applied.info)
        info["diverged"] = bad
        if self.config.terminate_on_collision:
            terminated = bad | info["collided"].any(-1)
        else:
            terminated = bad.copy()  # not the info array
        truncated = (self.steps >= self.max_cycles) & ~terminated
        return obs, reward, terminated, truncated, info

    def action_context(self, A: np.ndarray | None = None) -> ActionContext:
        """What an action map reads at the current state (:mod:`setagg_env.actions`)."""
        return ActionContext(
            q=self.q,
            qd=self.qd,
            offset=self.offset(self.q),
            A=self.adjacency() if A is None else A,
            model=self.model,
            tau_max=self.tau_max,
        )

    def dist_to_x0(self, q: np.ndarray) -> np.ndarray:
        """``‖q_i‖_X0`` per agent ``(E, n)`` (X₀ moved by each env's shift), with
        :func:`fast_x0`'s polygon where it has one (compiled with numba)."""
        shift = self.shift if self.rand is not None else None
        if self._x0_rings is None:
            return mt.dist_to_x0(q, self.x0, shift)
        x = q if shift is None else q - shift
        if not self._fast_env:
            return fe.polygon_distance_np(x, self._x0_rings)
        out = np.empty(x.shape[:-1])
        fe.polygon_distance(
            np.ascontiguousarray(x).reshape(-1, 2), *self._x0_rings, out.reshape(-1)
        )
        return out

    def reward(
        self,
        a: np.ndarray,
        A: np.ndarray,
        min_d_env: np.ndarray,
        off: np.ndarray | None = None,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward terms and metrics per agent ``(E, n)`` (see :class:`RewardWeights`).
        ``min_d_env``: the smallest pair distance swept during the step (continuous collision
        detection), per agent ``(E, n)`` or per env ``(E,)``; ``off``: :meth:`offset` of the
        current state, if already computed."""
        q = self.q
        off = self.offset(q) if off is None else off
        d0 = self.dist_to_x0(q)
        wv, eps5, r_ = self._reward_consts()
        if self._fast_env:
            buf, n_col, success = self._reward_buffers()
            fe.reward(
                q, self.qd, off, a, A, d0, r_, self.eps, self.needs_spread, self.dt, eps5, wv,
                buf, n_col, success,
            )  # fmt: skip
            return self._reward_info(buf, n_col, success, min_d_env)
        own = np.sqrt(np.einsum("...m,...m->...", off, off))
        rel = ctl.pair_offsets(q)
        dist = np.sqrt(np.einsum("eijm,eijm->eij", rel, rel))
        mask = A > 0
        deg = mask.sum(-1)
        nbr = np.where(deg > 0, (dist * mask).sum(-1) / np.maximum(deg, 1), 0.0)
        dist_off = np.where(self._eye, np.inf, dist)
        min_pair_i = dist_off.min(-1)
        n_col = (dist_off < self.r).sum(-1) if self.r is not None else np.zeros_like(deg)
        effort = np.einsum("...m,...m->...", a, a)
        success = self.at_target(d0, dist.max(-1))
        *terms, r = fe.reward_terms(d0, own, nbr, effort, n_col, success, self.dt, eps5, wv)
        rows = (*terms, r, d0, own, min_pair_i, mt.speeds(self.qd))
        return self._reward_info(rows, n_col, success, min_d_env)

    def _reward_consts(self) -> tuple[np.ndarray, float, float]:
        """The kernel's reward constants: weights as an array (cached per frozen
        :class:`RewardWeights`), ``ε/5``, and ``r`` (``-1``: no pair counts as a collision)."""
        w = self.reward_w
        if self._reward_wv[0] is not w:
            wv = np.array([w.x0, w.x0_log, w.own, w.nbr, w.effort, w.collision, w.success])
            self._reward_wv = (w, wv)
        return self._reward_wv[1], 0.2 * self.eps, -1.0 if self.r is None else float(self.r)

    def _reward_buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        shape = self.q.shape[:-1]
        return np.empty((12,) + shape), np.empty(shape, np.int64), np.empty(shape, bool)

    def _reward_info(self, rows, n_col, success, min_d_env):
        """``(reward, info)`` from the per-agent rows (the seven terms, the reward before
        ``global_mix``, d0, own-set distance, nearest other agent, speed: ``fe.reward``'s
        layout) and the collision count."""
        rows = list(rows)  # of a (12, E, n) buffer: 12 views at once
        terms, r, d0, own, min_pair_i, speed = rows[:7], rows[7], *rows[8:]
        w = self.reward_w
        swept = np.asarray(min_d_env, dtype=np.float64)
        if self.r is not None:
            if swept.ndim == 1:  # per env: flag the agents that end near another one
                collided = (n_col > 0) | ((swept < self.r)[:, None] & (min_pair_i < 2 * self.r))
                swept = min_pair_i  # the info field is per agent
            else:  # per agent: a pair that passed through each other within the step
                collided = (n_col > 0) | (swept < self.r)
        else:
            collided = np.zeros(n_col.shape, dtype=bool)
            swept = min_pair_i
        if w.global_mix > 0:
            r = (1 - w.global_mix) * r + w.global_mix * r.mean(-1, keepdims=True)
        names = ("r_x0", "r_x0_log", "r_own", "r_nbr", "r_effort", "r_collision", "r_success")
        info = dict(zip(names, terms))
        info["dist_to_x0"] = d0
        info["dist_to_own_set"] = own
        info["min_pair_dist"] = min_pair_i
        info["swept_min_pair_dist"] = swept
        info["collided"] = collided
        info["at_target"] = success
        info["speed"] = speed
        return r, info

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

    @property
    def needs_spread(self) -> bool:
        """Whether "at the target" asks for consensus: not when agents must keep ``r`` apart
        (a collision-avoiding law), where only the distance to X_0 counts."""
        return not (self.law is not None and self.law.avoids_collisions)

    def at_target(self, d0: np.ndarray, spread: np.ndarray) -> np.ndarray:
        """``‖q_i‖_X0 < ε`` and (without collision avoidance) pair spread ``< ε``."""
        ok = d0 < self.eps
        return ok & (spread < self.eps) if self.needs_spread else ok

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


def fast_x0(x0: Any, num: int = 360) -> Any:
    """X_0 for per-step metrics: in 2-D a ``ConvexPolygon`` of ``num`` vertices on its exact
    boundary (an inscribed polygon, within ``R(1 − cos(π/num))`` of X_0 for curved sides —
    1.2e-4 for the paper's disks) whose projection is exact and vectorized, instead of Dykstra at
    every step; closed-form intersections (boxes) and other dimensions are kept as they are."""
    parts = getattr(x0, "_parts", None)
    if x0.dim != 2 or (parts is not None and len(parts) == 1):
        return x0
    from .sets import ConvexPolygon

    try:
        return ConvexPolygon(x0.outline(num=num)[:-1])
    except ValueError:
        return x0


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


def _random_graph(kind: str, n: int, param: float, rng: np.random.Generator) -> gr.Graph:
    if kind == "random_geometric":
        return gr.random_geometric(n, param, rng=rng, connected=True)
    if kind == "erdos_renyi":
        return gr.erdos_renyi(n, param, rng=rng, connected=True)
    if kind == "ladder":
        return gr.ladder(n)
    if kind == "star":
        return gr.star(n, center=int(rng.integers(n)))
    perm = rng.permutation(n)
    g = {"ring": gr.ring, "path": gr.path, "complete": gr.complete}[kind](n)
    return gr.from_adjacency(g.A[np.ix_(perm, perm)])


__all__ = [
    "BatchCore",
    "EnvConfig",
    "ObsLayout",
    "Randomization",
    "RewardWeights",
    "segment_min_pair_distance",
]
