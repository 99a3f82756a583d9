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
    # mediapipe 0.10.21 ships its hand and face-mesh models in the wheel (later releases do not);
    # its dependencies pinned as they were when the legibility figures were measured
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check \
        "mediapipe==0.10.21" "numpy==1.26.4" "pillow==11.3.0" \
        "absl-py==2.5.1" "attrs==26.1.0" "cffi==2.1.1" "contourpy==1.3.3" "cycler==0.12.1" "flatbuffers==25.12.19" "fonttools==4.69.1" "jax==0.7.1" "jaxlib==0.7.1" "kiwisolver==1.5.1" "matplotlib==3.11.2" "ml_dtypes==0.5.4" "opencv-contrib-python==4.11.0.86" "opt_einsum==3.4.0" "packaging==26.4" "protobuf==4.25.9" "pycparser==3.12" "pyparsing==3.3.3" "python-dateutil==4.0.0" "scipy==1.17.1" "sentencepiece==0.2.3" "sounddevice==0.5.6" "tzdata==2026.6" >&2
    "$VENV/bin/python" -c "import mediapipe as mp; mp.solutions.hands; mp.solutions.face_mesh" >&2
    touch "$STAMP"
fi
echo "$VENV/bin/python"
