#!/usr/bin/env bash
# The semedge demo: an evaluation scenario through the whole system. A fleet drives the
# built-in town, records submaps, and uploads them as vehicles over gRPC into semedge-ingest
# with a throwaway PostGIS; semedge-merge and semedge-reconstruct workers build the map,
# semedge-tiles serves it; semedge-eval reads it back through the tile server, measures it
# against the ground truth, prints the summary and where the pictures are, then keeps the
# services up for browsing (the map viewer's address is printed) until Ctrl-C.
#
# Usage: scripts/demo.sh [--no-serve] [--sessions N] [--km K] [--seed S] [--out DIR]
# SEMEDGE_DB_URL: use this database instead of a throwaway one.
set -euo pipefail
cd "$(dirname "$0")/.."

SERVE=1
SESSIONS=8
KM=2
SEED=1
OUT=build/demo
while [ $# -gt 0 ]; do
  case "$1" in
    --no-serve) SERVE=0 ;;
    --sessions) SESSIONS=$2; shift ;;
    --km) KM=$2; shift ;;
    --seed) SEED=$2; shift ;;
    --out) OUT=$2; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "demo: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done

if [ "$(id -u)" -eq 0 ]; then bash scripts/setup.sh; fi
bash scripts/build.sh build >/dev/null

ARGS=(--world builtin --sessions "$SESSIONS" --km_per_session "$KM" --seed "$SEED" --out "$OUT")
[ -n "${SEMEDGE_DB_URL:-}" ] && ARGS+=(--db_url "$SEMEDGE_DB_URL")
[ "$SERVE" -eq 1 ] && ARGS+=(--serve)
exec build/bin/semedge-eval "${ARGS[@]}"
