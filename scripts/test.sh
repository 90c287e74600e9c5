#!/usr/bin/env bash
# Runs every test: installs what is missing, builds, then ctest (unit, service and
# end-to-end tests against a throwaway PostGIS and real gRPC on loopback; the compose smoke
# test where a Docker engine answers).
# Usage: scripts/test.sh [ctest arguments...]     e.g. scripts/test.sh -R ingest
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" -eq 0 ]; then
  bash scripts/setup.sh
fi
bash scripts/build.sh build
cd build
exec ctest --output-on-failure --timeout 1800 -j "${SEMEDGE_TEST_JOBS:-2}" "$@"
