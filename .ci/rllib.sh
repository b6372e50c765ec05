#!/usr/bin/env bash
# The rllib extra in its own venv: ray[rllib] pins gymnasium==1.2.2, so it does not share the
# main venv. Builds .venv-rllib (reused when present), installs the CPU torch from local disk
# FIRST (a bare torch requirement would pull a multi-GB CUDA build), then the project with
# .[rllib,dev], then runs tests/rllib. Run from anywhere: bash .ci/rllib.sh
set -euo pipefail

cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=${RLLIB_VENV:-.venv-rllib}
TORCH_VERSION=${TORCH_VERSION:-2.13.0}
GYMNASIUM_VERSION=1.2.2 # what ray[rllib] pins; the project supports it
export RAY_USAGE_STATS_ENABLED=0 # Ray reports usage to its makers by default: not from here
export PIP_DISABLE_PIP_VERSION_CHECK=1

start=$SECONDS
step() { printf '\n[rllib.sh %4ds] %s\n' "$((SECONDS - start))" "$*"; }

step "venv $VENV ($($PYTHON --version))"
"$PYTHON" -m venv "$VENV"
PY="$VENV/bin/python"

step "torch==$TORCH_VERSION first (CPU build from local disk)"
"$PY" -m pip install -q "torch==$TORCH_VERSION"

# Pin what must not move: torch stays the CPU build installed above, gymnasium at RLlib's pin.
constraints="$VENV/rllib-constraints.txt"
torch_installed=$("$PY" -c 'import importlib.metadata as m; print(m.version("torch"))')
printf 'torch==%s\ngymnasium==%s\n' "$torch_installed" "$GYMNASIUM_VERSION" >"$constraints"

step "pip install -e .[rllib,dev] (constraints: $(tr '\n' ' ' <"$constraints"))"
"$PY" -m pip install -q -c "$constraints" -e ".[rllib,dev]"

"$PY" - <<'EOF'
import importlib.metadata as m

v = {p: m.version(p) for p in ["ray", "gymnasium", "pettingzoo", "torch", "numpy"]}
print("versions:", v)
assert v["gymnasium"] == "1.2.2", v
assert "+cpu" in v["torch"] or v["torch"].startswith("2.13.0"), v
EOF

step "ruff on the rllib files"
"$VENV/bin/ruff" check training/rllib_train.py baselines/rllib_policy.py tests/rllib
"$VENV/bin/ruff" format --check training/rllib_train.py baselines/rllib_policy.py tests/rllib

step "pytest tests/rllib"
"$PY" -m pytest tests/rllib -q -p no:cacheprovider -o addopts="-ra"

step "done"
