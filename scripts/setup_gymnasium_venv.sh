#!/usr/bin/env bash
# Create the git-ignored venv .venv-gymnasium/ with the pinned gymnasium and mujoco
# (scripts/requirements-gymnasium.txt), used by record_gymnasium_fixtures.py and
# bench_gymnasium.py. Idempotent: an existing venv with the pinned versions is kept.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV="$ROOT/.venv-gymnasium"
PYTHON=${PYTHON:-python3}
if [[ -x "$VENV/bin/python" ]] && "$VENV/bin/python" -c \
    'import gymnasium, mujoco, imageio, sys; sys.exit(0 if (gymnasium.__version__, mujoco.__version__) == ("1.4.0", "3.17.0") else 1)' 2>/dev/null; then
    echo "setup_gymnasium_venv: $VENV ready, nothing to do"
    exit 0
fi
"$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet -r "$ROOT/scripts/requirements-gymnasium.txt"
"$VENV/bin/python" -c 'import gymnasium, mujoco; print("setup_gymnasium_venv: gymnasium", gymnasium.__version__, "mujoco", mujoco.__version__)'
