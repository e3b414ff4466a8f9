#!/usr/bin/env bash
# Set up (idempotent) and run the test suite. Extra arguments go to pytest. Slow tests are skipped unless a
# -m expression is given:
#   scripts/test.sh -m slow                  # only the slow tests
#   scripts/test.sh -m "slow or not slow"    # everything
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
marker=(-m "not slow")
for a in "$@"; do [ "$a" = "-m" ] && marker=(); done
exec .venv/bin/python -m pytest "${marker[@]}" "$@"
