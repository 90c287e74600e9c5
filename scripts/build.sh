#!/usr/bin/env bash
# Configures (first time) and builds semedge; every program lands in build/bin/.
# Usage: scripts/build.sh [BUILD_DIR]   (default: build; SEMEDGE_BUILD_TYPE=Release|RelWithDebInfo|Debug)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build}
if ! command -v cmake >/dev/null || ! command -v ninja >/dev/null || ! dpkg-query -W libgrpc++-dev >/dev/null 2>&1; then
  bash scripts/setup.sh
fi
if [ ! -f "$BUILD_DIR/build.ninja" ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="${SEMEDGE_BUILD_TYPE:-RelWithDebInfo}"
fi
# Two cores and heavy template code: more jobs than cores only adds memory pressure.
cmake --build "$BUILD_DIR" -j "${SEMEDGE_BUILD_JOBS:-$(nproc)}"
