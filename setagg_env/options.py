"""The one grammar for options on every command line and in every config file.

``--option key=value``: the value is read as YAML (numbers, booleans, ``null``, lists, dicts);
a dotted key nests (``reward.x0=2`` -> ``{"reward": {"x0": 2}}``). YAML is read with YAML 1.2's
float rule, so ``3e-5`` is the float 3e-05 (PyYAML's YAML 1.1 rule reads it as a string).
Every error is a ``ValueError`` naming the option (or the file) and the fix.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

__all__ = ["load_yaml", "load_yaml_file", "merge", "merge_env", "parse_options", "parse_value"]


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (``1e-3``, ``3E+5``: no dot needed)."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


def load_yaml(text: str, source: str = "<string>") -> Any:
    """YAML text -> Python values; a syntax error names ``source`` and the line."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ValueError(f"{source}: not valid YAML{where}: {problem}") from None


def load_yaml_file(path: str | Path) -> Any:
    """A YAML file -> Python values (``ValueError`` naming the file on a syntax error)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"no such file: {str(p)!r}")
    return load_yaml(p.read_text(), source=str(p))


def parse_value(text: str, name: str = "option") -> Any:
    """One option value, read as YAML; a plain word stays a string; broken YAML is refused
    (``ValueError`` naming ``name``, the value and how to pass it as a plain string)."""
    try:
        return load_yaml(text, source=name)
    except ValueError as exc:
        detail = str(exc).removeprefix(f"{name}: ")
        raise ValueError(
            f"{name}: value {text!r} is {detail}; fix it, or quote it to pass a string "
            f"(e.g. '\"{text}\"')"
        ) from None


def parse_options(items: list[str] | None, flag: str = "--option") -> dict[str, Any]:
    """``["dt=0.02", "reward.x0=2"]`` -> ``{"dt": 0.02, "reward": {"x0": 2}}``.

    A repeated key takes its last value (``dt=0.1 dt=0.2`` -> 0.2); an empty value is YAML's
    ``null`` (``None``: the option's default); a key given both as a value and as a mapping of
    dotted fields is refused."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        parts = key.split(".")
        if not sep or not key or any(not p for p in parts):
            raise ValueError(f"{flag} takes key=value (dotted keys nest), got {item!r}")
        d = out
        for p in parts[:-1]:
            nxt = d.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"{flag} {key}: {p!r} was already set to a value, not a mapping")
            d = nxt
        if isinstance(d.get(parts[-1]), dict):
            raise ValueError(
                f"{flag} {key}: already set as a mapping by a dotted key ({key}.…=…); "
                f"give either {key}=<value> or its {key}.<field>=… entries, not both"
            )
        d[parts[-1]] = parse_value(raw, name=f"{flag} {key}")
    return out


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base``; nested dicts merge key by key."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = v
    return out


#: env options whose dict values merge key by key over a base (``--option reward.effort=0.05``
#: changes one weight); every other option (``action``, ``randomize``, …) is replaced whole
MERGED_ENV_OPTIONS = ("reward",)


def merge_env(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Env options ``over`` applied to a copy of ``base`` (a config's env section): ``reward``
    merges weight by weight, any other option replaces the base's value whole (a user's
    ``action`` or ``randomize`` is not mixed with the config's)."""
    out = dict(base)
    for k, v in over.items():
        if k in MERGED_ENV_OPTIONS and isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    return out
