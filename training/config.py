"""Training configuration: the shipped YAML default merged with a user file and CLI overrides."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

DEFAULT = Path(__file__).with_name("configs") / "default.yaml"


def _merge(base: dict[str, Any], over: dict[str, Any], path: str = "") -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k not in out:
            raise ValueError(f"unknown config key {path + k!r}; known keys: {sorted(out)}")
        if isinstance(out[k], dict) and isinstance(v, dict) and k not in ("randomize", "reward"):
            out[k] = _merge(out[k], v, path + k + ".")
        else:
            out[k] = v
    return out


def load_config(path: str | Path | None = None, **overrides: Any) -> dict[str, Any]:
    """The default config, updated by the YAML file at ``path`` and then ``overrides``."""
    cfg = yaml.safe_load(DEFAULT.read_text())
    cfg["env"].setdefault("reward", {})
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"config file {str(p)!r} does not exist")
        user = yaml.safe_load(p.read_text()) or {}
        if not isinstance(user, dict):
            raise ValueError(f"config file {str(p)!r} must hold a mapping")
        if "env" in user:
            env = user.pop("env")
            cfg["env"].update(env)  # env options are validated by EnvConfig
        cfg = _merge(cfg, user)
    for k, v in overrides.items():
        if v is None:
            continue
        if k == "env":
            cfg["env"].update(v)
        else:
            cfg = _merge(cfg, {k: v})
    return cfg
