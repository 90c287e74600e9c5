# Shared by the client tests: a fixture database with a small map and a semedge-tiles on
# free loopback ports. Source it with BIN_DIR set; it defines TILES_HTTP, TILES_GRPC, WORK
# and cleans up on exit.
#
# The map (tiles_fixture.cc): the 2x2 processing tiles 16/34501..34502/23013..23014, 10 edges
# each, 2 per class per tile, heights near 450 m.

set -euo pipefail
WORK=$(mktemp -d /tmp/semedge-tiles-client.XXXXXX)
PIDS=()
cleanup() {
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  rm -rf "$WORK"
}
trap cleanup EXIT

free_port() {
  /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

"$BIN_DIR/semedge-tiles-fixture" --conninfo_file "$WORK/db.txt" > "$WORK/fixture.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 1 200); do [ -s "$WORK/db.txt" ] && break; sleep 0.05; done
[ -s "$WORK/db.txt" ] || { cat "$WORK/fixture.log" >&2; echo "fixture did not start" >&2; exit 1; }

HTTP_PORT=$(free_port)
GRPC_PORT=$(free_port)
"$BIN_DIR/semedge-tiles" --db_url "$(cat "$WORK/db.txt")" --http_address "127.0.0.1:$HTTP_PORT" \
  --grpc_address "127.0.0.1:$GRPC_PORT" --log_level warn > "$WORK/tiles.log" 2>&1 &
PIDS+=($!)
TILES_HTTP="http://127.0.0.1:$HTTP_PORT"
TILES_GRPC="127.0.0.1:$GRPC_PORT"
for _ in $(seq 1 200); do curl -sf "$TILES_HTTP/health" > /dev/null 2>&1 && break; sleep 0.05; done
curl -sf "$TILES_HTTP/health" > /dev/null || { cat "$WORK/tiles.log" >&2; echo "semedge-tiles did not start" >&2; exit 1; }

fail() { echo "FAIL: $*" >&2; exit 1; }
