#!/usr/bin/env bash
# Creates build/venv-mediapipe (git-ignored, like build/): the independent legibility detector (mediapipe hands
# + face mesh), kept out of the product's environment because mediapipe 0.10.21
# pins numpy < 2. Idempotent; prints the venv's python on success.
#   bash bench/legibility_env.sh [VENV_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${1:-build/venv-mediapipe}"
PY="${PYTHON:-python3}"
STAMP="$VENV/.mediapipe-stamp"
if [ ! -f "$STAMP" ]; then
    test -x "$VENV/bin/python" || "$PY" -m venv "$VENV"
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
        "mediapipe==0.10.21" "numpy==1.26.4" "pillow==11.3.0" >&2
    "$VENV/bin/python" -c "import mediapipe as mp; mp.solutions.hands; mp.solutions.face_mesh" >&2
    touch "$STAMP"
fi
echo "$VENV/bin/python"
