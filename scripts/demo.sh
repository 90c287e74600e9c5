#!/usr/bin/env bash
# The semedge demo: what runs end to end today. Starts a throwaway PostGIS and the ingest
# service on loopback, lets a small fleet of vehicles upload submaps, shows what was stored
# and which processing tiles wait for merging, then keeps the stack up until Ctrl-C.
#
# Usage: scripts/demo.sh [--no-serve] [--vehicles K] [--submaps N]
# SEMEDGE_DB_URL: use this database instead of a throwaway one.
set -euo pipefail
cd "$(dirname "$0")/.."

SERVE=1
VEHICLES=4
SUBMAPS=5
while [ $# -gt 0 ]; do
  case "$1" in
    --no-serve) SERVE=0 ;;
    --vehicles) VEHICLES=$2; shift ;;
    --submaps) SUBMAPS=$2; shift ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "demo: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done

if [ "$(id -u)" -eq 0 ]; then bash scripts/setup.sh; fi
bash scripts/build.sh build >/dev/null
BIN=build/bin

WORK=$(mktemp -d /tmp/semedge-demo-XXXXXX)
PIDS=()
cleanup() {
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$WORK"
}
trap cleanup EXIT INT TERM

step() { printf '\n\033[1m== %s\033[0m\n' "$*"; }

free_port() {
  python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

if [ -z "${SEMEDGE_DB_URL:-}" ]; then
  step "starting a throwaway PostGIS"
  "$BIN/semedge-devdb" > "$WORK/db.env" &
  PIDS+=($!)
  for _ in $(seq 100); do [ -s "$WORK/db.env" ] && break; sleep 0.1; done
  # shellcheck disable=SC1091
  source "$WORK/db.env"
  export SEMEDGE_DB_URL
fi
echo "database: $SEMEDGE_DB_URL"

head -c 32 /dev/urandom | od -An -tx1 | tr -d ' \n' > "$WORK/token_secret"
PORT=${SEMEDGE_INGEST_PORT:-$(free_port)}

step "starting semedge-ingest on 127.0.0.1:$PORT"
"$BIN/semedge-ingest" --listen "127.0.0.1:$PORT" --token_secret_file "$WORK/token_secret" \
  2> "$WORK/ingest.log" &
PIDS+=($!)
for _ in $(seq 100); do
  "$BIN/semedge-upload" --health "127.0.0.1:$PORT" >/dev/null 2>&1 && break
  sleep 0.1
done
"$BIN/semedge-upload" --health "127.0.0.1:$PORT"

step "$VEHICLES vehicles upload $SUBMAPS submaps each"
UPLOADERS=()
for v in $(seq 1 "$VEHICLES"); do
  "$BIN/semedge-upload" --target "127.0.0.1:$PORT" --vehicle "car-$v" --seed "$v" \
    --token_secret_file "$WORK/token_secret" --generate "$SUBMAPS" > "$WORK/upload-$v.log" 2>&1 &
  UPLOADERS+=($!)
done
failed=0
for pid in "${UPLOADERS[@]}"; do wait "$pid" || failed=1; done
tail -qn1 "$WORK"/upload-*.log | sed 's/^/  /'
[ "$failed" -eq 0 ] || { echo "demo: some uploads failed"; cat "$WORK"/upload-*.log; exit 1; }

step "what the backend holds"
psql "$SEMEDGE_DB_URL" -X -q -P pager=off <<'SQL'
SELECT count(*) AS submaps, count(DISTINCT vehicle_id) AS vehicles,
       round(sum(blob_bytes) / 1024.0) AS kib, round((sum(length_m) / 1000.0)::numeric, 2) AS km,
       round((sum(blob_bytes) / nullif(sum(length_m) / 1000.0, 0) / 1024.0)::numeric, 1) AS kib_per_km
  FROM submaps;
SELECT z || '/' || x || '/' || y AS processing_tile, input_count AS submaps,
       (SELECT count(*) FROM jobs j WHERE j.z = t.z AND j.x = t.x AND j.y = t.y AND state = 'pending') AS pending_jobs
  FROM tiles t ORDER BY input_count DESC LIMIT 10;
SQL
echo "stages run: ingest (merge, reconstruct and serving are not built yet)"

if [ "$SERVE" -eq 1 ]; then
  step "serving until Ctrl-C"
  echo "ingest (gRPC): 127.0.0.1:$PORT"
  echo "database:      $SEMEDGE_DB_URL"
  echo "token secret:  $WORK/token_secret"
  wait "${PIDS[@]}"
fi
