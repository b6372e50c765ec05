"""Scenarios: the paper's seven experiments (docs/spec.md §5, exact values), a registry, and
scenario files (YAML or TOML). Agent numbers in docs/spec.md are 1-based; here they are
0-based."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import graphs as gr
from .. import sets as st
from .._validate import as_array, positive
from ..model import control as ctl
from ..model import metrics as mt
from ..model.dynamics import Lagrangian, TwoLinkArm, dynamics_from_dict
from ..options import load_yaml_file


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only copy: a validated start cannot be edited in place (``sc.q0[0, 0] = nan``
    raises); build a new one with ``sc.with_(q0=...)``."""
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass
class Scenario:
    """Everything one experiment needs: agents' model, local sets, graph, initial state, law.

    ``q0`` and ``qd0`` are stored as read-only float64 copies (validated once, they stay valid);
    change them with :meth:`with_`.
    """

    dynamics: Lagrangian
    sets: Any  # list of sets or st.AgentSets
    graph: Any
    q0: Any
    qd0: Any = None
    law: ctl.Law | None = None
    t_final: float = 100.0
    dt: float = 0.01
    name: str = "custom"
    description: str = ""
    expect: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.graph, gr.GraphProcess):
            raise ValueError(
                f"graph must be a setagg_env.graphs graph (Graph, Switching, TimeVarying), "
                f"got {self.graph!r}"
            )
        if not all(callable(getattr(self.dynamics, a, None)) for a in ("M", "C", "accel")) or (
            isinstance(getattr(self.dynamics, "dim", None), bool)
            or not isinstance(getattr(self.dynamics, "dim", None), int | np.integer)
        ):
            raise ValueError(
                "dynamics must be a Lagrangian model with dim, M(q), C(q, qd) and accel "
                f"(e.g. TwoLinkArm(), PointMass()), got {self.dynamics!r}"
            )
        if self.law is not None and not isinstance(self.law, ctl.Law):
            raise ValueError(
                f"law must be a setagg_env.model.control.Law (SetAggregation, ModelBased, "
                f"CollisionAvoiding) or None, got {self.law!r}"
            )
        if isinstance(self.sets, st.Set):
            raise ValueError(f"sets must be a sequence of one set per agent, got {self.sets!r}")
        if not isinstance(self.sets, st.AgentSets):
            try:
                self.sets = st.AgentSets(list(self.sets))
            except TypeError as exc:
                raise ValueError(
                    f"sets must be a sequence of one set per agent, got {self.sets!r}"
                ) from exc
        n = self.graph.n
        m = self.dynamics.dim
        self.q0 = _read_only(as_array("q0", self.q0, shape=(n, m)))
        self.qd0 = _read_only(
            np.zeros((n, m)) if self.qd0 is None else as_array("qd0", self.qd0, shape=(n, m))
        )
        if self.sets.n != n:
            raise ValueError(
                f"sets has {self.sets.n} sets but the graph has n={n} agents: give one set per agent"
            )
        if self.sets.dim != m:
            raise ValueError(f"sets are {self.sets.dim}-dimensional but the dynamics has dim={m}")
        if hasattr(self.dynamics, "check_agents"):
            self.dynamics.check_agents(n)
        self.t_final = positive("t_final", self.t_final)
        self.dt = positive("dt", self.dt)

    @property
    def n(self) -> int:
        return self.graph.n

    @property
    def m(self) -> int:
        return self.dynamics.dim

    def core(self, shift: np.ndarray | None = None, backend: str = "auto"):
        """The batched core (:class:`setagg_env.simulation.sim.Core`) of this scenario."""
        from ..simulation.sim import Core

        return Core(self.dynamics, self.sets, self.graph, shift=shift, backend=backend)

    def x0(self) -> st.Intersection | None:
        """X_0 = ∩ X_i (None where a set is non-convex: the paper's X_0 is then undefined)."""
        if not self.sets.all_convex:
            return None
        return st.Intersection(list(self.sets))

    def hull_x0(self) -> st.Intersection:
        """X_0 of the convex hulls of the sets (equals :meth:`x0` for convex sets)."""
        return st.Intersection(list(self.sets.convex_hulls()))

    def validate_for(self, law: ctl.Law) -> None:
        """Check the theorem's assumptions: errors for what makes the law ill-defined,
        warnings (naming the theorem) for what only voids its guarantee."""
        theorem = law.theorem or law.name
        if self.sets.all_convex:
            st.check_assumption1(list(self.sets))
        else:
            warnings.warn(
                f"{self.name}: some local sets are non-convex, so Assumption 1 and {theorem} do not "
                "apply (projection is onto a nearest point); use .convex_hulls() for the paper's fix",
                UserWarning,
                stacklevel=3,
            )
        if law.name == "control2":
            gr.check_connectivity(self.graph, theorem, horizon=self.t_final)
            law.check_gain(self.n, self.graph.a_max)  # type: ignore[attr-defined]
        else:
            gr.check_connectivity(self.graph, theorem, horizon=self.t_final)
        if law.avoids_collisions:
            i, j, dij = mt.closest_pair(self.q0)
            if dij <= law.r:  # type: ignore[attr-defined]
                raise ValueError(
                    f"q0: agents {i} and {j} start {dij:.4g} apart, within the safety radius "
                    f"r={law.r} of control3 (Theorem 3 needs every initial distance > r)"
                )  # type: ignore[attr-defined]

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (``sc.with_(law=..., t_final=...)``)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "dynamics": self.dynamics.to_dict(),
            "sets": [s.to_dict() for s in self.sets],
            "graph": self.graph.to_dict(),
            "q0": self.q0.tolist(),
            "qd0": self.qd0.tolist(),
            "law": None if self.law is None else self.law.to_dict(),
            "t_final": self.t_final,
            "dt": self.dt,
        }


def _part(key: str, build: Callable[[Any], Any], d: Any) -> Any:
    """``build(d)`` for the scenario's ``dynamics``/``law`` entry, with every key checked: a key
    that does not round-trip through the built object's ``to_dict()`` is unknown and refused
    (naming the scenario key, the bad key and the valid ones), and a constructor's
    ``TypeError`` becomes a ``ValueError`` naming ``key``."""
    if not isinstance(d, dict):
        raise ValueError(f"scenario {key!r} must be a mapping with a 'type', got {d!r}")
    try:
        obj = build(d)
    except TypeError as exc:
        raise ValueError(f"scenario {key!r}: {exc}") from None
    valid = sorted(obj.to_dict())
    unknown = sorted(str(k) for k in d if k not in valid)
    if unknown:
        raise ValueError(
            f"unknown key(s) {unknown} in scenario {key!r} ({d.get('type')!r}); valid keys are "
            f"{valid}"
        )
    return obj


def scenario_from_dict(d: dict[str, Any]) -> Scenario:
    """Build a scenario from a plain dict (the schema of :meth:`Scenario.to_dict`). A dict with
    ``base: NAME`` starts from a registered scenario and overrides the fields it gives."""
    d = dict(d)
    known = {
        "name",
        "description",
        "dynamics",
        "sets",
        "graph",
        "q0",
        "qd0",
        "law",
        "t_final",
        "dt",
        "base",
    }
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"unknown scenario keys {sorted(unknown)}; known keys are {sorted(known)}")
    base = d.pop("base", None)
    if base is not None:
        sc = make_scenario(base)
        kw: dict[str, Any] = {}
        if "dynamics" in d:
            kw["dynamics"] = _part("dynamics", dynamics_from_dict, d["dynamics"])
        if "sets" in d:
            kw["sets"] = [st.set_from_dict(s) for s in d["sets"]]
        if "graph" in d:
            kw["graph"] = gr.graph_from_dict(d["graph"])
        if "law" in d:
            kw["law"] = None if d["law"] is None else _part("law", ctl.law_from_dict, d["law"])
        for key in ("q0", "qd0", "t_final", "dt", "name", "description"):
            if key in d:
                kw[key] = d[key]
        return Scenario(**{**_fields(sc), **kw})
    for key in ("dynamics", "sets", "graph", "q0"):
        if key not in d:
            raise ValueError(
                f"scenario file needs '{key}' (or 'base: NAME' of a registered scenario)"
            )
    return Scenario(
        dynamics=_part("dynamics", dynamics_from_dict, d["dynamics"]),
        sets=[st.set_from_dict(s) for s in d["sets"]],
        graph=gr.graph_from_dict(d["graph"]),
        q0=d["q0"],
        qd0=d.get("qd0"),
        law=None if d.get("law") is None else _part("law", ctl.law_from_dict, d["law"]),
        t_final=d.get("t_final", 100.0),
        dt=d.get("dt", 0.01),
        name=d.get("name", "custom"),
        description=d.get("description", ""),
    )


def _fields(sc: Scenario) -> dict[str, Any]:
    return {
        f: getattr(sc, f)
        for f in (
            "dynamics",
            "sets",
            "graph",
            "q0",
            "qd0",
            "law",
            "t_final",
            "dt",
            "name",
            "description",
            "expect",
        )
    }


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario from a ``.yaml``/``.yml`` or ``.toml`` file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"scenario file {str(path)!r} does not exist")
    if path.suffix in (".yaml", ".yml"):
        data = load_yaml_file(path)  # a syntax error names the file and the line
    elif path.suffix == ".toml":
        import tomllib

        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML: {exc}") from None
    else:
        raise ValueError(f"scenario file must end in .yaml, .yml or .toml, got {path.suffix!r}")
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {str(path)!r} must hold a mapping at the top level")
    return scenario_from_dict(data)


# ------------------------------------------------------------------------ the paper's values

DISK_CENTERS = [
    (1.5, 1.5),
    (-1.5, -1.5),
    (1.5, 1.5),
    (0, -1.5),
    (0, -1.5),
    (-1.5, -1.5),
    (1, 1),
    (-1.5, -1.5),
]
Q0_FIXED = [(-8, 8), (6.4, 12), (-8, -8), (6, -8), (-8.8, -4), (4.8, -12), (-4, -8), (3.2, -12)]
QD0_FIXED = [
    (-0.4, 0.4),
    (0.8, -0.8),
    (2.8, -2.8),
    (1.6, -1.6),
    (-1.2, 0.8),
    (1.6, -0.4),
    (1.6, -2),
    (0.8, -0.8),
]
RECTANGLES = [
    ((-2, 2), (-1, 3)),
    ((-3, 1), (-2, 2)),
    ((-1, 3), (-2, 2)),
    ((-2, 2), (-3, 1)),
    ((-1.5, 2.5), (-2.5, 1.5)),
    ((-2.5, 1.5), (-1.5, 2.5)),
    ((-1, 2), (-2, 1)),
    ((-2, 1), (-1, 2)),
]


def paper_disks() -> list[st.Ball]:
    return [st.Ball(center=c, radius=3.0) for c in DISK_CENTERS]


def paper_rectangles() -> list[st.Box]:
    return [st.Box(lo=(x[0], y[0]), hi=(x[1], y[1])) for x, y in RECTANGLES]


def grid_4x4(spacing: float = 3.0) -> np.ndarray:
    """16 agents on a 4×4 grid centred on the origin, row by row from (−4.5, −4.5)."""
    c = (np.arange(4) - 1.5) * spacing
    yy, xx = np.meshgrid(c, c, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel()], axis=-1)


def _fixed() -> Scenario:
    return Scenario(
        TwoLinkArm(),
        paper_disks(),
        gr.ladder(8),
        Q0_FIXED,
        QD0_FIXED,
        ctl.SetAggregation(k=1.0),
        t_final=60.0,
        name="fixed",
        description="control1, disks of radius 3, 2x4 ladder graph (Theorem 1)",
        expect={"aggregates": True},
    )


def _switching() -> Scenario:
    g = gr.Switching([gr.ladder_rows(8), gr.ladder_rungs(8)], period=5.0)
    return Scenario(
        TwoLinkArm(),
        paper_rectangles(),
        g,
        Q0_FIXED,
        QD0_FIXED,
        ctl.ModelBased(k=5.0),
        t_final=200.0,
        name="switching",
        description="control2, rectangles, graph alternates rows/rungs every 5 s (Theorem 2)",
        expect={"aggregates": True},
    )


def _annuli() -> list[st.Annulus]:
    return [st.Annulus(center=c, r_in=2.0, r_out=3.0) for c in DISK_CENTERS]


def _nonconvex() -> Scenario:
    return _fixed().with_(
        sets=_annuli(),
        name="nonconvex",
        description="control1 projecting onto non-convex annuli 2<=|q-c_i|<=3: no aggregation",
        expect={"aggregates": False},
    )


def _nonconvex_hull() -> Scenario:
    return _fixed().with_(
        sets=[a.convex_hull() for a in _annuli()],
        name="nonconvex-hull",
        description="control1 projecting onto the convex hulls (disks) of the annuli",
        expect={"aggregates": True},
    )


def _collision(graph: Any, name: str, description: str, expect: dict[str, Any]) -> Scenario:
    rects = paper_rectangles()
    return Scenario(
        TwoLinkArm(),
        rects + rects,
        graph,
        grid_4x4(),
        np.zeros((16, 2)),
        ctl.CollisionAvoiding(k=1.0, R=2.0, r=0.2),
        t_final=100.0,
        name=name,
        description=description,
        expect=expect,
    )


def _collision_star() -> Scenario:
    return _collision(
        gr.star(16, center=0),
        "collision-star",
        "control3 (R=2, r=0.2), 16 agents, star graph centred on agent 0 (Theorem 3)",
        {"aggregates": True, "no_collision": True},
    )


def _collision_complete() -> Scenario:
    return _collision(
        gr.complete(16),
        "collision-complete",
        "control3 (R=2, r=0.2), 16 agents, complete graph (Theorem 3)",
        {"aggregates": True, "no_collision": True},
    )


def _collision_switching() -> Scenario:
    g = gr.Switching([gr.star(16, center=0), gr.complete(16)], period=5.0)
    return _collision(
        g,
        "collision-switching",
        "control3 (R=2, r=0.2), 16 agents, star <-> complete every 5 s: keeps moving",
        {"aggregates": False, "no_collision": True, "keeps_moving": True},
    )


_REGISTRY: dict[str, Callable[[], Scenario]] = {
    "fixed": _fixed,
    "switching": _switching,
    "nonconvex": _nonconvex,
    "nonconvex-hull": _nonconvex_hull,
    "collision-star": _collision_star,
    "collision-complete": _collision_complete,
    "collision-switching": _collision_switching,
}
PAPER_SCENARIOS = tuple(_REGISTRY)


def register_scenario(name: str, factory: Callable[[], Scenario], overwrite: bool = False) -> None:
    """Add a scenario factory to the registry (``make_scenario(name)`` then builds it)."""
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"scenario name {name!r} is already registered (pass overwrite=True)")
    _REGISTRY[name] = factory


def list_scenarios() -> list[str]:
    return list(_REGISTRY)


def make_scenario(name: str | Scenario | Path) -> Scenario:
    """A fresh scenario by registered name, from a ``.yaml``/``.toml`` path, or a Scenario as is."""
    if isinstance(name, Scenario):
        return name
    name_s = str(name)
    if name_s in _REGISTRY:
        return _REGISTRY[name_s]()
    if name_s.endswith((".yaml", ".yml", ".toml")):
        return load_scenario(name_s)
    raise ValueError(
        f"scenario must be one of {list(_REGISTRY)} or a .yaml/.toml file, got {name!r}"
    )


__all__ = [
    "PAPER_SCENARIOS",
    "Scenario",
    "grid_4x4",
    "list_scenarios",
    "load_scenario",
    "make_scenario",
    "paper_disks",
    "paper_rectangles",
    "register_scenario",
    "scenario_from_dict",
]
