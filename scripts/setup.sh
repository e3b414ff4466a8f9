#!/usr/bin/env bash
# Idempotent set-up: .venv with the package (+dev extras) and a working SAPIEN render device.
# Quick when already done: the pip step is skipped while pyproject.toml is unchanged, and the render probe is
# one short Python call.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
STAMP="$VENV/.setup-stamp"
say() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

# --- 1. Python venv -------------------------------------------------------------------------------------------
PY=${PYTHON:-}
if [ -z "$PY" ]; then
  for c in python3.11 python3.12 python3.10 python3; do
    if command -v "$c" >/dev/null 2>&1; then PY=$c; break; fi
  done
fi
[ -n "$PY" ] || die "no python3 found; install Python 3.10-3.12"
if [ ! -x "$VENV/bin/python" ]; then
  say "creating $VENV with $($PY --version)"
  "$PY" -m venv "$VENV"
fi
VPY="$VENV/bin/python"

# --- 2. packages ----------------------------------------------------------------------------------------------
want=$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ] || ! "$VPY" -c "import maniskill_tactile, torch, sapien" 2>/dev/null; then
  say "installing the package and its dependencies (first time: ~2-5 min, ~7 GB)"
  # torch's CUDA build alone is ~5.5 GB: say so up front rather than fail midway with pip's "[Errno 28]"
  free_kb=$(df -Pk "$VENV" | awk 'NR==2 {print $4}')
  if [ -n "$free_kb" ] && [ "$free_kb" -lt $((8 * 1024 * 1024)) ] && ! "$VPY" -c "import torch" 2>/dev/null; then
    die "$(df -Ph "$VENV" | awk 'NR==2 {print $4}') free on the disk holding $VENV; the install needs ~8 GB (torch, torchvision, SAPIEN). Free space or set up on another disk (PYTHON=... and a clone there)"
  fi
  "$VPY" -m pip install -q --upgrade pip wheel setuptools
  # torch/torchvision are pinned as a pair: on this project's build machines torch 2.14.1 and torchvision 0.29.1
  # install from local disk, and PyPI's torchvision fails to import beside the 2.13 CPU wheel
  # ("operator torchvision::nms does not exist"). Override with TORCH_SPEC="torch==X torchvision==Y".
  TORCH_SPEC=${TORCH_SPEC:-"torch==2.14.1 torchvision==0.29.1"}
  # shellcheck disable=SC2086
  "$VPY" -m pip install -q $TORCH_SPEC
  "$VPY" -m pip install -q -e ".[dev]"
  echo "$want" > "$STAMP"
else
  say "packages up to date"
fi

# --- 3. rendering ---------------------------------------------------------------------------------------------
probe() { "$VPY" -m maniskill_tactile.doctor --probe-render >/dev/null 2>&1; }
if probe; then
  say "SAPIEN render device OK"
  exit 0
fi
say "SAPIEN found no render device; lavapipe (CPU Vulkan) needs Mesa >= 24.3 (VK_KHR_external_semaphore_fd)"
. /etc/os-release 2>/dev/null || true
SUDO=""
if [ "$(id -u)" != 0 ]; then
  if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then SUDO="sudo -n"; else
    die "no root: ask an admin to install Mesa >= 24.3 Vulkan drivers (Debian 12: 'apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1'; Debian 13/Ubuntu >= 24.10: 'apt-get install mesa-vulkan-drivers libvulkan1'), or use a machine with an NVIDIA driver"
  fi
fi
export DEBIAN_FRONTEND=noninteractive
case "${ID:-}:${VERSION_CODENAME:-}" in
  debian:bookworm)
    say "Debian 12: installing mesa-vulkan-drivers from bookworm-backports (Mesa 25)"
    if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
      echo "deb http://deb.debian.org/debian bookworm-backports main" | $SUDO tee /etc/apt/sources.list.d/bookworm-backports.list >/dev/null
    fi
    $SUDO apt-get update -q >/dev/null
    $SUDO apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
    ;;
  debian:*|ubuntu:*)
    say "${PRETTY_NAME:-$ID}: installing the distribution's mesa-vulkan-drivers libvulkan1"
    $SUDO apt-get update -q >/dev/null
    $SUDO apt-get install -y -q mesa-vulkan-drivers libvulkan1 >/dev/null
    ;;
  *)
    die "unsupported OS '${PRETTY_NAME:-unknown}': install Vulkan drivers (Mesa >= 24.3 lavapipe, or an NVIDIA driver) so that SAPIEN can render, then re-run"
    ;;
esac
if probe; then
  say "SAPIEN render device OK after installing Mesa"
else
  "$VPY" -m maniskill_tactile.doctor || true
  die "SAPIEN still finds no render device after installing Mesa; see the doctor output above"
fi
