"""One policy interface for analytic and learned policies (safe-control-gym style).

Every policy maps observations to normalized actions in ``[-1, 1]^m`` in two forms:
``act(obs_dict) -> action_dict`` (PettingZoo) and ``act_batch(obs (..., d)) -> (..., m)``,
where each row is one agent's observation — a row's action depends on that row alone.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from setagg_env import control as ctl
from setagg_env._validate import positive


def _unwrap(env: Any) -> Any:
    """The ``SetAggregationEnv`` (or anything with ``.batch``) under wrappers; a bare
    :class:`~setagg_env.envs.batch.BatchCore` is accepted as is."""
    from setagg_env.envs.batch import BatchCore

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


def action_map_of(env: Any) -> Any:
    """The env's action map (``BatchCore.action_map``; the torque map where the core has none)."""
    from setagg_env.envs.actions import TorqueMap

    b = _unwrap(env).batch
    return getattr(b, "action_map", None) or TorqueMap()


class ExpertPolicy(Policy):
    """The paper's law (control1, control2 or control3) from each agent's observation alone.

    ``law=None`` takes the scenario's law; ``law`` may be a :class:`~setagg_env.model.control.Law`, a
    name (``"control1"``…; the scenario's own law keeps its gains) or a dict
    (``{"type": "control2", "k": 2}``); ``k`` overrides the law's damping and ``position_gain``
    scales its set and consensus terms (the tuned expert's second gain); ``schedule`` (a
    :class:`~setagg_env.model.control.GainSchedule` or its dict) switches each agent to far gains
    while its own error is above the threshold (spec ``expert:...,far_k=2,far_gain=1,threshold=1``).

    Actions follow the env's action map (``env.unwrapped.batch.action_map``, or ``action_map=``):
    in the torque space the **raw** proposal ``τ/τ_max``, unclipped (the env clips and flags it);
    in a ``"gains"`` or ``"residual"`` space whose base law is this expert, 0; in a residual space
    with another base law, the correction that gives this law's torque."""

    name = "expert"

    def __init__(
        self,
        env: Any,
        law: ctl.Law | str | dict | None = None,
        position_gain: float = 1.0,
        k: float | None = None,
        action_map: Any = None,
        schedule: ctl.GainSchedule | dict | None = None,
    ) -> None:
        from dataclasses import replace

        b = _unwrap(env).batch
        if law is None:
            law = b.law
        elif isinstance(law, str) and law == getattr(b.law, "name", None):
            law = b.law
        elif isinstance(law, str | dict):
            law = ctl.law_from_dict(law)
        if law is None:
            raise ValueError("the scenario has no law: pass law=")
        if k is not None:
            law = replace(law, k=float(k))
        if law.avoids_collisions and b.layout.S == 0:
            raise ValueError(
                f"{law.name} needs sensed slots: build the env with sensed_slots > 0 and a sensing_radius"
            )
        self.law = law
        # the law the spec's bare name means here: the scenario's own, else the class defaults
        self._named_law = b.law if getattr(b.law, "name", None) == law.name else None
        self.position_gain = float(position_gain)
        positive("position_gain", self.position_gain)
        if isinstance(schedule, dict):
            schedule = ctl.GainSchedule(**schedule)
        self.schedule = schedule
        self.layout = b.layout
        self.tau_max = b.tau_max
        self.model = b.model
        self.action_map = action_map if action_map is not None else action_map_of(env)
        self._zero = self._is_base_of(self.action_map)
        if not self.action_map.is_torque and not self._zero and self.action_map.name != "residual":
            raise ValueError(
                f"the expert ({self.label()}) is not expressible in this env's "
                f"{self.action_map.name!r} action space (its base law is "
                f"{self.action_map.law.name} k={self.action_map.k:g}, "
                f"position_gain={self.action_map.position_gain:g}): evaluate it with action=torque"
            )

    def label(self) -> str:
        """``expert:law=control2,k=2,position_gain=4`` (the spec that rebuilds it; a law
        parameter other than the scenario's adds ``,R=..``, a schedule
        ``,far_k=..,far_gain=..,threshold=..``)."""
        s = f"expert:law={self.law.name},k={self.law.k:g},position_gain={self.position_gain:g}"
        ref = (self._named_law or ctl.law_from_dict(self.law.name)).to_dict()
        for key, v in self.law.to_dict().items():
            if key not in ("type", "k") and ref.get(key) != v:
                s += f",{key}={v:g}"
        if self.schedule is not None:
            sc = self.schedule
            s += f",far_k={sc.far_k:g},far_gain={sc.far_gain:g},threshold={sc.threshold:g}"
        return s

    def _is_base_of(self, amap: Any) -> bool:
        law = getattr(amap, "law", None)
        return (
            law is not None
            and getattr(amap, "schedule", None) == self.schedule
            and type(law) is type(self.law)
            and {**law.to_dict(), "k": 0} == {**self.law.to_dict(), "k": 0}
            and amap.k == self.law.k
            and amap.position_gain == self.position_gain
        )

    def tau_batch(
        self,
        obs: np.ndarray,
        law: ctl.Law | None = None,
        position_gain: float | None = None,
        schedule: ctl.GainSchedule | None = None,
        gains: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        """Torque ``(..., m)`` of the law (default this expert's, with its gain and schedule)
        from observations ``(..., d)``: :meth:`Law.local` at the law's ``k`` and the position
        gain, at the schedule's per-agent gains (the same arithmetic as the env's gains map), or
        at ``gains = (k_i, g_i)``, each ``(..., 1)`` (:class:`ExpertGrid`)."""
        if law is None:
            law, schedule = self.law, self.schedule
        g = self.position_gain if position_gain is None else position_gain
        f = self.layout.decode(obs)
        M = Cqd = None
        if law.needs_model:
            model = self.model.from_params(f["params"])
            M, Cqd = model.M(f["q"]), model.Cqd(f["q"], f["qd"])
        k, g_i = law.k, g
        if schedule is not None:  # per-agent gains (GainSchedule)
            k, g_i = schedule.gains(self.layout.schedule_error(f), law.k, g)
        if gains is not None:
            k, g_i = gains
        return law.local(
            f["qd"],
            f["offset"],
            f["nbr_rel"],
            np.where(f["nbr_mask"], f["nbr_weight"], 0.0),
            f["sensed_rel"],
            f["sensed_mask"],
            M=M,
            Cqd=Cqd,
            k=k,
            position_gain=g_i,
        )

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        amap = self.action_map
        if self._zero:
            return np.zeros(np.shape(obs)[:-1] + (self.layout.m,), dtype=np.float32)
        tau = self.tau_batch(obs)
        if amap.is_torque:
            return (tau / self.tau_max).astype(np.float32)
        from dataclasses import replace  # the residual's base law, at the map's gains

        base_law = amap.law if amap.law.k == amap.k else replace(amap.law, k=amap.k)
        base = self.tau_batch(obs, base_law, amap.position_gain, amap.schedule)
        return ((tau - base) / (amap.scale * self.tau_max)).astype(np.float32)


class PolicyBlocks(Policy):
    """Policies side by side, one per block of ``block`` consecutive envs, each acting on its
    own block's rows only: several policies' episodes on the same seeds in one env batch
    (``baselines.evaluate.run_blocks``; e.g. validation's deterministic and stochastic passes).
    They must act in one action space (``env_action``)."""

    name = "blocks"

    def __init__(self, policies: list[Policy], block: int) -> None:
        import json

        acts = [getattr(p, "env_action", None) for p in policies]  # a name or an action dict
        if not policies or block < 1 or len({json.dumps(a, sort_keys=True) for a in acts}) > 1:
            raise ValueError(
                "PolicyBlocks needs at least one policy, block >= 1 and one action space for "
                f"all (env_action: {sorted({str(a) for a in acts})})"
            )
        self.policies, self.block = list(policies), int(block)
        self.env_action = acts[0]

    def reset(self, seed: int | None = None) -> None:
        for p in self.policies:
            p.reset(seed)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        B = self.block
        if np.shape(obs)[0] != B * len(self.policies):
            raise ValueError(
                f"PolicyBlocks: obs has {np.shape(obs)[0]} envs, expected "
                f"{len(self.policies)} policies × {B}"
            )
        return np.concatenate(
            [p.act_batch(obs[i * B : (i + 1) * B]) for i, p in enumerate(self.policies)], axis=0
        )


class ExpertGrid(Policy):
    """Experts that differ only in ``k`` and ``position_gain``, one per block of ``block``
    consecutive envs: one law evaluation per step over every block (:meth:`Law.local` with
    per-env gains), so a front's grid points run in one env batch (``analytic_front``)."""

    name = "expert-grid"

    def __init__(self, experts: list[ExpertPolicy], block: int) -> None:
        if not experts or block < 1:
            raise ValueError("ExpertGrid needs at least one expert and block >= 1")
        keys = {self.key(e) for e in experts}
        if None in keys or len(keys) > 1:
            bad = next(e for e in experts if self.key(e) != self.key(experts[0]))
            raise ValueError(
                f"ExpertGrid: {bad.label()} differs from {experts[0].label()} in more than k "
                "and position_gain (or has a gain schedule, or acts outside the torque space); "
                "run it on its own"
            )
        self.experts, self.block, self.base = list(experts), int(block), experts[0]
        self.env_action = getattr(self.base, "env_action", None)  # the experts' space
        self._k = np.repeat([e.law.k for e in experts], block)[:, None, None]
        self._g = np.repeat([e.position_gain for e in experts], block)[:, None, None]

    @staticmethod
    def key(policy: Any) -> str | None:
        """What experts batched in one grid share (their law but for ``k``), ``None`` for a
        policy no grid takes (not an expert, a gain schedule, or outside the torque space)."""
        p = policy
        if not isinstance(p, ExpertPolicy) or p.schedule is not None:
            return None
        if not p.action_map.is_torque:
            return None
        return repr(sorted({**p.law.to_dict(), "k": 0}.items()))

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if obs.shape[0] != self._k.shape[0]:
            raise ValueError(
                f"ExpertGrid: obs has {obs.shape[0]} envs, expected "
                f"{len(self.experts)} experts × {self.block}"
            )
        n = obs.shape[1]
        k = np.broadcast_to(self._k, (self._k.shape[0], n, 1))
        g = np.broadcast_to(self._g, (self._g.shape[0], n, 1))
        tau = self.base.tau_batch(obs, gains=(k, g))
        return (tau / self.base.tau_max).astype(np.float32)


def parse_policy_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"expert:law=control2,k=2,position_gain=4"`` -> ``("expert", {"law": "control2", "k": 2,
    "position_gain": 4})``; values are read by :func:`setagg_env.options.parse_value` (YAML).
    A spec without ``key=value`` parameters after the colon (``residual:PATH``) is returned as
    ``(spec, {})``."""
    from setagg_env.options import parse_value

    name, sep, rest = spec.partition(":")
    if not sep or "=" not in rest:
        return spec, {}
    params: dict[str, Any] = {}
    for item in rest.split(","):
        key, eq, raw = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise ValueError(f"policy {spec!r}: parameters are key=value separated by commas")
        params[key] = parse_value(raw.strip(), name=f"policy {name}.{key}")
    return name, params


EXPERT_KEYS = ("law", "k", "position_gain")
#: the parameters of a :class:`~setagg_env.model.control.GainSchedule`, all three or none
SCHEDULE_KEYS = ("far_k", "far_gain", "threshold")


def expert_from_params(env: Any, params: dict[str, Any], action_map: Any = None) -> ExpertPolicy:
    """An :class:`ExpertPolicy` from a spec's parameters: ``law``, ``k``, ``position_gain``, and
    any other gain of the law (``R``, ``r`` for control3)."""
    p = dict(params)
    law = p.pop("law", None)
    k = p.pop("k", None)
    g = p.pop("position_gain", 1.0)
    sched = {key: p.pop(key) for key in SCHEDULE_KEYS if key in p}
    if sched and len(sched) < len(SCHEDULE_KEYS):
        missing = [key for key in SCHEDULE_KEYS if key not in sched]
        raise ValueError(
            f"policy expert: a gain schedule needs all of {list(SCHEDULE_KEYS)}; add {missing}"
        )
    for key, v in (("k", k), ("position_gain", g)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or v <= 0):
            raise ValueError(f"policy expert: {key} must be a positive number, got {v!r}")
    if p:
        if law is None:
            law = getattr(_unwrap(env).batch.law, "name", None)
        base = ctl.law_from_dict(law).to_dict() if isinstance(law, str) else dict(law or {})
        unknown = sorted(set(p) - set(base))
        if unknown:
            raise ValueError(
                f"policy expert: unknown parameter(s) {unknown}; valid: "
                f"{sorted(set(EXPERT_KEYS) | set(SCHEDULE_KEYS) | set(base) - {'type'})}"
            )
        law = {**base, **p}
    try:
        schedule = ctl.GainSchedule(**sched) if sched else None
        return ExpertPolicy(
            env, law=law, k=k, position_gain=g, action_map=action_map, schedule=schedule
        )
    except TypeError as exc:
        raise ValueError(f"policy expert: {exc}") from None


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


def log_features(obs: np.ndarray, scale: float | None) -> np.ndarray:
    """``obs (..., d)`` with ``sign(x)·log1p(|x|/scale)`` of every entry appended ``(..., 2d)``
    (the training config's ``normalize.log_features``); ``scale=None``: ``obs`` unchanged."""
    if scale is None:
        return obs
    o = np.asarray(obs, dtype=np.float32)
    return np.concatenate([o, np.sign(o) * np.log1p(np.abs(o) / np.float32(scale))], axis=-1)


class SB3Policy(Policy):
    """A stable-baselines3 model acting (deterministically by default: the mean action, i.e. the
    expected gains in a ``"gains"`` space) on each agent's row. ``model`` is a model object, a
    ``.zip`` or a model folder (``model.zip`` or ``best_model.zip``, ``vecnormalize.pkl``,
    ``config.yaml``); ``normalizer`` (a ``VecNormalize`` or its path; default the
    ``vecnormalize.pkl`` beside the model) normalizes the observations as in training, after
    :func:`log_features` at ``log_features`` (default the saved config's
    ``normalize.log_features``). Its actions mean what the env's action map (the model's
    training ``env.action``) says."""

    name = "sb3"

    def __init__(
        self,
        model: Any,
        *,
        env: Any = None,
        deterministic: bool = True,
        normalizer: Any = None,
        log_features: float | None = None,
    ) -> None:
        path = None
        #: the training config saved beside the model (``{}`` for a bare model object)
        self.config: dict[str, Any] = {}
        if isinstance(model, str | Path):
            path = model_file(model)
            model = load_sb3(str(path))
            self.config = model_config(path) or {}
            if log_features is None:
                log_features = (self.config.get("normalize") or {}).get("log_features")
        self.log_features = log_features
        self.model = model
        self.deterministic = deterministic
        if normalizer is None and path is not None:
            normalizer = normalizer_file(path)
        if isinstance(normalizer, str | Path):
            normalizer = load_normalizer(normalizer)
        self.normalizer = normalizer

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        flat = log_features(o.reshape(-1, o.shape[-1]), self.log_features)
        want = self.model.observation_space.shape[-1]
        if flat.shape[-1] != want:
            lf = f" with log_features {self.log_features:g}" if self.log_features else ""
            raise ValueError(
                f"the model was trained on {want} observation entries but gets {flat.shape[-1]} "
                f"(an observation of {o.shape[-1]}{lf}): evaluate it with the env options it was "
                "trained with (--config MODEL_FOLDER/config.yaml)"
            )
        if self.normalizer is not None:
            flat = self.normalizer.normalize_obs(flat).astype(np.float32)
        a, _ = self.model.predict(flat, deterministic=self.deterministic)
        a = np.asarray(a, dtype=np.float32).reshape(o.shape[:-1] + (-1,))
        return np.clip(a, -1.0, 1.0)


def model_file(path: str | Path) -> Path:
    """The ``.zip`` of a model path: the file itself, or ``model.zip`` / ``best_model.zip`` in a
    model folder."""
    p = Path(path)
    if p.is_dir():
        for name in ("model.zip", "best_model.zip"):
            if (p / name).is_file():
                return p / name
        raise ValueError(f"model folder {str(p)!r} has no model.zip or best_model.zip")
    if not p.is_file():
        raise ValueError(f"no such model file: {str(p)!r}")
    return p


def model_config(path: str | Path) -> dict[str, Any] | None:
    """The training config saved with a model (``config.yaml`` or ``config.json`` beside it)."""
    import json

    from setagg_env.options import load_yaml_file

    f = model_file(path)
    for name in ("config.yaml", "config.json"):
        c = f.with_name(name)
        if c.is_file():
            return json.loads(c.read_text()) if name.endswith(".json") else load_yaml_file(c)
    return None


def normalizer_file(path: str | Path) -> Path | None:
    """The ``vecnormalize.pkl`` beside a model (``None`` if there is none). A model whose saved
    config says it was trained on normalized observations (``normalize.obs``) but has no such
    file is refused: acting on raw observations would be silently wrong."""
    f = model_file(path)
    pkl = f.with_name("vecnormalize.pkl")
    if pkl.is_file():
        return pkl
    cfg = model_config(f) or {}
    if (cfg.get("normalize") or {}).get("obs"):
        raise ValueError(
            f"model {str(f)!r} was trained on normalized observations (normalize.obs in its "
            "config) but has no vecnormalize.pkl beside it: use its model folder (best/, "
            "checkpoints/model_<steps>_steps/) or pass the statistics as normalizer="
        )
    return None


def load_normalizer(path: str | Path) -> Any:
    """A saved ``VecNormalize`` (its statistics; no env attached): ``normalize_obs`` works."""
    import pickle

    with open(path, "rb") as f:
        vn = pickle.load(f)  # noqa: S301 - our own training output
    vn.training = False
    return vn


def load_sb3(path: str) -> Any:
    """Load an SB3 model (a ``.zip`` or a model folder), PPO or SAC as its config says."""
    from stable_baselines3 import PPO, SAC

    p = model_file(path)
    cfg = model_config(p) or {}
    algo = cfg.get("algo")
    for cls in [SAC, PPO] if algo == "sac" else [PPO, SAC]:
        try:
            return cls.load(str(p), device="cpu")
        except Exception:  # noqa: BLE001 - try the other algorithm
            continue
    raise ValueError(f"could not load an SB3 PPO or SAC model from {path!r}")


__all__ = [
    "ExpertGrid",
    "ExpertPolicy",
    "Policy",
    "PolicyBlocks",
    "RandomPolicy",
    "SB3Policy",
    "ZeroPolicy",
    "action_map_of",
    "expert_from_params",
    "load_normalizer",
    "log_features",
    "load_sb3",
    "model_config",
    "model_file",
    "parse_policy_spec",
]
