#!/usr/bin/env bash
# Runs a benchmark: figures beside a baseline measured in the same run, also written to
# build/bench/NAME.json.
# Usage: scripts/bench.sh NAME [args...]     NAME: ingest | sim | merge | reconstruct | tiles
set -euo pipefail
cd "$(dirname "$0")/.."
NAME=${1:-}
[ -n "$NAME" ] || { echo "usage: scripts/bench.sh NAME   (ingest, sim, merge, reconstruct, tiles)" >&2; exit 2; }
shift
if [ "$(id -u)" -eq 0 ]; then bash scripts/setup.sh >/dev/null; fi
bash scripts/build.sh build >/dev/null
mkdir -p build/bench
case "$NAME" in
  ingest) exec build/bin/semedge-bench-ingest --out build/bench/ingest.json "$@" ;;
  sim | merge | reconstruct | tiles)
    exec "build/bin/semedge-bench-$NAME" --out "build/bench/$NAME.json" "$@" ;;
  *) echo "bench: unknown benchmark '$NAME' (have: ingest, sim, merge, reconstruct, tiles)" >&2; exit 2 ;;
esac
