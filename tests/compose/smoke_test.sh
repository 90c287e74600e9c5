#!/usr/bin/env bash
# End-to-end smoke test of deploy/docker-compose.yml:
# builds the images, starts PostGIS and ingest (with the one-shot migration and roles) under a
# unique project name, uploads one generated submap from the host and checks that PostGIS
# stored it; always tears down. tests/compose/fleet_test.sh and fault_test.sh run the rest.
#
#   tests/compose/smoke_test.sh [BUILD_DIR]     (from the repo root, as root; default build)
#
# Exit 0: passed, 1: failed, 77: skipped (no Docker engine, no compose, or not root).
# Environment: SEMEDGE_INGEST_PORT, SEMEDGE_TILES_PORT (default: free ports), SMOKE_TIMEOUT_S
# (default 180).
set -euo pipefail

say() { printf 'smoke: %s\n' "$*"; }
skip() { say "SKIP: $*"; exit 77; }
fail() { say "FAIL: $*"; FAILED=1; exit 1; }

BUILD_DIR="${1:-build}"
case "$BUILD_DIR" in /*) ;; *) BUILD_DIR="$PWD/$BUILD_DIR" ;; esac
REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
TIMEOUT_S="${SMOKE_TIMEOUT_S:-180}"
FAILED=0

[ "$(id -u)" -eq 0 ] || skip "needs root (image builds use debootstrap and chroot)"
command -v docker >/dev/null 2>&1 || skip "docker not installed"
docker info >/dev/null 2>&1 || skip "no Docker engine answers (docker info failed)"
if command -v docker-compose >/dev/null 2>&1; then
  COMPOSE=(docker-compose)
elif docker compose version >/dev/null 2>&1; then
  COMPOSE=(docker compose)
else
  skip "neither docker-compose nor docker compose is available"
fi

for p in semedge-ingest semedge-upload; do
  [ -x "$BUILD_DIR/bin/$p" ] || fail "$BUILD_DIR/bin/$p missing: build the project first"
done

cd "$REPO_ROOT"
PROJECT="semedge-smoke-$$"
if [ -n "${SEMEDGE_INGEST_PORT:-}" ]; then
  PORT="$SEMEDGE_INGEST_PORT"
else
  PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo 50051)"
fi
export SEMEDGE_INGEST_PORT="$PORT"
if [ -z "${SEMEDGE_TILES_PORT:-}" ]; then
  SEMEDGE_TILES_PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo 8080)"
fi
export SEMEDGE_TILES_PORT
compose() { "${COMPOSE[@]}" -f deploy/docker-compose.yml -p "$PROJECT" "$@"; }

cleanup() {
  local rc=$?
  if [ "$rc" -ne 0 ] || [ "$FAILED" -ne 0 ]; then
    say "logs of project $PROJECT:"
    compose ps 2>&1 || true
    compose logs --no-color --tail=100 2>&1 || true
    say "0 passed, 1 failed"
  fi
  say "tearing down project $PROJECT (down -v)"
  compose down -v --remove-orphans --timeout 10 >/dev/null 2>&1 || true
  exit "$rc"
}

say "building images: scripts/images.sh $BUILD_DIR"
scripts/images.sh "$BUILD_DIR" || fail "scripts/images.sh failed"

mkdir -p deploy/secrets
chmod 700 deploy/secrets
for s in db_password db_password_ingest db_password_merge db_password_reconstruct db_password_tiles token_secret; do
  if [ ! -s "deploy/secrets/$s.txt" ]; then
    (umask 022; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' >"deploy/secrets/$s.txt")
    say "wrote deploy/secrets/$s.txt"
  fi
done

trap cleanup EXIT
say "starting project $PROJECT (${COMPOSE[*]} up -d ingest), ingest on 127.0.0.1:$PORT"
compose up -d --no-build ingest || fail "compose up failed"

say "waiting up to ${TIMEOUT_S} s for postgis and ingest to be healthy"
deadline=$((SECONDS + TIMEOUT_S))
while :; do
  all_healthy=1
  for svc in postgis ingest; do
    cid="$(compose ps -q "$svc" 2>/dev/null || true)"
    if [ -z "$cid" ]; then all_healthy=0; continue; fi
    state="$(docker inspect -f '{{.State.Status}} {{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}' "$cid")"
    case "$state" in
      "running healthy") ;;
      exited*|dead*) fail "$svc stopped ($state)" ;;
      *) all_healthy=0 ;;
    esac
  done
  [ "$all_healthy" -eq 1 ] && break
  [ "$SECONDS" -lt "$deadline" ] || fail "not healthy after ${TIMEOUT_S} s"
  sleep 2
done
say "healthy after $((TIMEOUT_S - (deadline - SECONDS))) s"

say "uploading one generated submap: semedge-upload --target 127.0.0.1:$PORT --vehicle smoke-1 --generate 1"
timeout 120 "$BUILD_DIR/bin/semedge-upload" --target "127.0.0.1:$PORT" --vehicle smoke-1 \
  --token_secret_file deploy/secrets/token_secret.txt --generate 1 || fail "upload failed (exit $?)"

say "counting submaps in PostGIS"
count="$(compose exec -T postgis psql -U postgres -d semedge -tAc 'select count(*) from submaps' | tr -d '[:space:]')" ||
  fail "query failed"
[ "$count" = 1 ] || fail "expected 1 submap, found '$count'"
say "submaps stored: $count"
say "1 passed, 0 failed"
