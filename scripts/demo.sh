#!/usr/bin/env bash
# Set-up + the main job on the embedded default.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "[demo] the full pipeline is not assembled yet; running the environment check (doctor)"
.venv/bin/python -m maniskill_tactile.doctor
