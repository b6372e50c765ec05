"""The import floors of docs/design.md hold: every project import (module level or inside a
function) goes to the same or a lower floor, and every module is on a floor."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("setagg_env", "baselines", "training")


def _floors() -> dict[str, int]:
    """``module -> floor`` from the numbered list under "## Floors" in docs/design.md."""
    text = (ROOT / "docs" / "design.md").read_text()
    section = text.split("## Floors", 1)[1].split("\n## ", 1)[0]
    out: dict[str, int] = {}
    for line in section.splitlines():
        m = re.match(r"^(\d+)\.\s+(.*)$", line.strip())
        if not m:
            continue
        for name in re.findall(r"`([\w.]+(?:\.\*)?)`", m.group(2).split("—")[0]):
            out[name] = int(m.group(1))
    return out


def _floor_of(name: str, floors: dict[str, int]) -> int | None:
    """A module's floor: its own entry, or its package's ``pkg.*`` entry (subpackages)."""
    if name in floors:
        return floors[name]
    parts = name.split(".")
    for k in range(len(parts) - 1, 0, -1):
        star = ".".join(parts[:k]) + ".*"
        if star in floors:
            return floors[star]
    return None


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = f.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                continue  # a package's __init__ re-exports its floors: not a floor itself
            mods[".".join(parts)] = f
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """Project modules that ``name`` imports anywhere in its file."""
    pkg = name.rsplit(".", 1)[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = [f"{target}.{a.name}" for a in node.names]
            hits = [s for s in subs if s in mods]
            found.update(hits or ([target] if target in mods else []))
            if not hits and target in PACKAGES:
                found.add(target)  # ``from setagg_env import X`` (a re-export)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in mods or a.name in PACKAGES)
    found.discard(name)
    return found


def test_every_module_has_a_floor():
    floors, mods = _floors(), _modules()
    missing = sorted(m for m in mods if _floor_of(m, floors) is None)
    assert not missing, f"modules missing from docs/design.md's floors: {missing}"

    def exists(f: str) -> bool:
        return any(m.startswith(f[:-1]) for m in mods) if f.endswith(".*") else f in mods

    stale = sorted(f for f in floors if not exists(f))
    assert not stale, f"docs/design.md names modules that do not exist: {stale}"


def test_no_upward_import():
    floors, mods = _floors(), _modules()
    upward = []
    for name, path in sorted(mods.items()):
        for dep in sorted(_imports(name, path, mods)):
            if dep in PACKAGES:
                continue  # package re-exports: checked through the modules they re-export
            fn, fd = _floor_of(name, floors), _floor_of(dep, floors)
            if fd > fn:
                upward.append(f"{name} (floor {fn}) -> {dep} (floor {fd})")
    assert not upward, "upward imports:\n" + "\n".join(upward)


def test_checker_sees_a_violation(tmp_path):
    """The checker itself can fail: a lower module importing a higher one is reported."""
    mods = {
        "setagg_env.model.dynamics": tmp_path / "d.py",
        "setagg_env.envs.batch": tmp_path / "b.py",
    }
    mods["setagg_env.model.dynamics"].write_text(
        "def f():\n    from ..envs.batch import BatchCore\n"
    )
    assert _imports("setagg_env.model.dynamics", mods["setagg_env.model.dynamics"], mods) == {
        "setagg_env.envs.batch"
    }
