"""numba's on-disk cache follows every source file a kernel is built from (kernels/cache.py)."""

from __future__ import annotations

import inspect
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

numba = pytest.importorskip("numba")

from setagg_env.envs import safety  # noqa: E402
from setagg_env.kernels import cache, env_step, rk4  # noqa: E402

if not rk4.ENABLED:  # pragma: no cover - SETAGG_NUMBA=0
    pytest.skip("the compiled core is turned off", allow_module_level=True)

PROBE = """
import json
from setagg_env.kernels import cache, rk4
a = rk4._arm(1.0, 0.5, 0.3, 0.2, 0.1, 0.1, 0.5, 0.5)
print(json.dumps({"a": a, "hits": sum(rk4._arm.stats.cache_hits.values()), "dir": cache.cache_dir()}))
"""


def _probe(root: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, cwd=root, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_edit_to_a_callee_recompiles_the_cached_caller(tmp_path: Path) -> None:
    """rk4._arm (rk4.py) calls dynamics.arm_qdd_cs (dynamics.py): an edit to dynamics.py alone
    must change what the cached rk4._arm returns (numba's per-file cache kept the old code)."""
    shutil.copytree(
        cache.PACKAGE, tmp_path / "setagg_env", ignore=shutil.ignore_patterns("__pycache__")
    )
    first, again = _probe(tmp_path), _probe(tmp_path)
    assert first["hits"] == 0 and again["hits"] >= 1  # the cache is used when nothing changed
    assert again["a"] == first["a"]
    dyn = tmp_path / "setagg_env" / "model" / "dynamics.py"
    src = dyn.read_text()
    old = "    return (m22 * r0 - m12 * r1) / det, (m11 * r1 - m12 * r0) / det\n"
    assert src.count(old) == 1
    dyn.write_text(src.replace(old, old.replace("return (", "return 2.0 * (")))
    edited = _probe(tmp_path)
    assert edited["hits"] == 0
    assert edited["a"][0] == pytest.approx(2.0 * first["a"][0], rel=1e-3)
    assert edited["dir"] != first["dir"]
    assert not Path(first["dir"]).exists()  # the checkout's older digest is removed


def test_every_compiled_function_comes_from_a_hashed_source() -> None:
    files = set()
    for mod in (rk4, env_step, safety):
        for v in vars(mod).values():
            if isinstance(v, numba.core.dispatcher.Dispatcher):
                files.add(Path(inspect.getfile(v.py_func)).resolve())
                # and the cache of each lives under the digest's directory
                assert v.stats.cache_path.startswith(cache.cache_dir())
    hashed = {(cache.PACKAGE / rel).resolve() for rel in cache.SOURCES}
    assert files and files <= hashed, sorted(map(str, files - hashed))
    # any module that compiles or marks code for numba is hashed too
    marked = {
        p.resolve()
        for p in cache.PACKAGE.rglob("*.py")
        if p.name != "cache.py" and ("njit(" in (t := p.read_text()) or "register_jitable" in t)
    }
    assert marked <= hashed, sorted(map(str, marked - hashed))
