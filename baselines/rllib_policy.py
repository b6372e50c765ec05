"""A policy trained by ``training.rllib_train`` (RLlib PPO, new API stack), as a :class:`Policy`.

``RLlibPolicy(path)`` loads the shared RLModule of a checkpoint and acts deterministically: the
mean of its diagonal-Gaussian action distribution, clipped to ``[-1, 1]``, computed with torch
for all rows at once. ``path`` may be

- a run folder written by ``training.rllib_train`` (holding ``checkpoint/``),
- an Algorithm checkpoint (``algo.save(...)``: holds ``rllib_checkpoint.json`` and
  ``learner_group/``), or
- an RLModule checkpoint itself (``.../learner_group/learner/rl_module/shared``).

:func:`is_rllib_checkpoint` tells these apart from other policy files without importing ray, so
a loader can dispatch on it; loading needs the ``rllib`` extra.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .policies import Policy, _unwrap

DEFAULT_MODULE_ID = "shared"
#: ``COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE`` of ``ray.rllib.core``.
RL_MODULE_SUBDIR = ("learner_group", "learner", "rl_module")
_CTOR_FILE = "class_and_ctor_args.pkl"  # Checkpointable.CLASS_AND_CTOR_ARGS_FILE_NAME
_ALGO_MARKER = "rllib_checkpoint.json"


def _is_algo_checkpoint(p: Path) -> bool:
    return (p / _ALGO_MARKER).is_file() and p.joinpath(*RL_MODULE_SUBDIR).is_dir()


def _is_module_checkpoint(p: Path) -> bool:
    """An RLModule's (or a MultiRLModule's) own checkpoint: its metadata names ``module_state``."""
    meta = p / "metadata.json"
    if not ((p / _CTOR_FILE).is_file() and meta.is_file()):
        return False
    try:
        return json.loads(meta.read_text()).get("state_file") == "module_state"
    except (OSError, ValueError):
        return False


def _submodules(p: Path) -> list[str]:
    """Module ids stored in a MultiRLModule checkpoint folder (empty for a single RLModule)."""
    return sorted(d.name for d in p.iterdir() if d.is_dir() and _is_module_checkpoint(d))


def _module_id_from_run(p: Path) -> str | None:
    cfg = p / "config.json"
    if cfg.is_file():
        try:
            return json.loads(cfg.read_text()).get("policy_id")
        except (OSError, ValueError):
            return None
    return None


def resolve_module_dir(path: str | Path, module_id: str | None = None) -> Path:
    """The RLModule checkpoint folder for ``path`` (run folder, Algorithm checkpoint or RLModule
    checkpoint); raises ``ValueError`` naming what was looked for."""
    p = Path(path).expanduser().resolve()
    if not p.is_dir():
        raise ValueError(f"{str(path)!r} is not a folder: an RLlib checkpoint is a folder")
    mid = module_id
    if (p / "checkpoint").is_dir() and _is_algo_checkpoint(p / "checkpoint"):
        mid = mid or _module_id_from_run(p)
        p = p / "checkpoint"
    if _is_algo_checkpoint(p):
        mid = mid or _module_id_from_run(p.parent) or DEFAULT_MODULE_ID
        p = p.joinpath(*RL_MODULE_SUBDIR)
    if _is_module_checkpoint(p):
        subs = _submodules(p)
        if not subs:  # a single RLModule
            if module_id is not None and p.name != module_id:
                raise ValueError(f"{str(p)!r} is the RLModule {p.name!r}, not {module_id!r}")
            return p
        mid = mid or DEFAULT_MODULE_ID  # a MultiRLModule: pick one of its modules
        if mid not in subs:
            raise ValueError(f"checkpoint {str(p)!r} has no RLModule {mid!r}; it has {subs}")
        return p / mid
    raise ValueError(
        f"{str(path)!r} is not an RLlib checkpoint: expected a run folder with checkpoint/, an "
        f"Algorithm checkpoint ({_ALGO_MARKER} + {'/'.join(RL_MODULE_SUBDIR)}/) or an RLModule "
        f"checkpoint ({_CTOR_FILE})"
    )


def is_rllib_checkpoint(path: str | Path) -> bool:
    """Whether ``path`` is something :class:`RLlibPolicy` loads (file checks only, no ray)."""
    try:
        resolve_module_dir(path)
    except (ValueError, OSError):
        return False
    return True


class RLlibPolicy(Policy):
    """The deterministic action of an RLlib RLModule (new API stack, torch) on each row.

    ``act_batch(obs (..., d)) -> (..., m)`` float32 in ``[-1, 1]``; a row's action depends on
    that row alone (the module is an MLP run in eval mode without gradients)."""

    name = "rllib"

    def __init__(
        self,
        checkpoint_dir: str | Path,
        module_id: str | None = None,
        device: str = "cpu",
        env: Any = None,
    ) -> None:
        """``env`` (optional): a setagg env (or anything with ``.batch``) to check the
        observation size against."""
        try:
            import torch
            from ray.rllib.core.rl_module.rl_module import RLModule
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError(
                'RLlibPolicy needs the rllib extra: pip install -e ".[rllib]"'
            ) from exc
        self.module_dir = resolve_module_dir(checkpoint_dir, module_id)
        self.module_id = self.module_dir.name
        self.device = torch.device(device)
        module = RLModule.from_checkpoint(self.module_dir.as_posix())
        if hasattr(module, "to"):
            module = module.to(self.device)
        if hasattr(module, "eval"):
            module.eval()
        self.module = module
        self.observation_space = module.observation_space
        self.action_space = module.action_space
        self.obs_dim = int(np.prod(self.observation_space.shape))
        self.act_dim = int(np.prod(self.action_space.shape))
        self._dist_cls = module.get_inference_action_dist_cls()
        if env is not None:
            self._check_env(env)

    def _check_env(self, env: Any) -> None:
        """Fail early when ``env`` (any setagg env, wrapped or not, or anything with ``.batch``)
        gives observations of another size than the module takes."""
        d = int(_unwrap(env).batch.layout.size)
        if d != self.obs_dim:
            raise ValueError(
                f"the checkpoint's module takes observations of size {self.obs_dim}, the env "
                f"gives {d}: was it trained on another scenario or options?"
            )

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        import torch
        from ray.rllib.core.columns import Columns

        o = np.asarray(obs, dtype=np.float32)
        if o.ndim == 0 or o.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observations must have shape (..., {self.obs_dim}), got {np.shape(obs)}"
            )
        lead = o.shape[:-1]
        flat = o.reshape(-1, self.obs_dim)
        if flat.shape[0] == 0:
            return np.zeros(lead + (self.act_dim,), dtype=np.float32)
        with torch.no_grad():
            batch = {Columns.OBS: torch.from_numpy(np.ascontiguousarray(flat)).to(self.device)}
            out = self.module.forward_inference(batch)
            if Columns.ACTION_DIST_INPUTS in out:
                dist = self._dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS])
                a = dist.to_deterministic().sample()  # the mean for a diagonal Gaussian
            else:
                a = out[Columns.ACTIONS]
        a = np.asarray(a.detach().cpu().numpy(), dtype=np.float32).reshape(lead + (self.act_dim,))
        return np.clip(a, -1.0, 1.0)


__all__ = ["RLlibPolicy", "is_rllib_checkpoint", "resolve_module_dir"]
