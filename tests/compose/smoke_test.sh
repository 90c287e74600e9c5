#!/usr/bin/env bash
# End-to-end smoke test of deploy/docker-compose.yml:
# builds the images, starts PostGIS and ingest (with the one-shot migration and roles) under a
# unique project name, uploads one generated submap from the host and checks that PostGIS
# stored it; always tears down. tests/compose/fleet_test.sh, fault_test.sh and
# partition_test.sh run the rest.
#
#   tests/compose/smoke_test.sh [BUILD_DIR]     (from the repo root, as root; default build)
#
# Exit 0: passed, 1: failed, 77: skipped (no Docker engine, no compose, or not root).
# Environment: SEMEDGE_INGEST_PORT, SEMEDGE_TILES_PORT (default: free ports), SMOKE_TIMEOUT_S
# (default 180).
set -euo pipefail

TEST_NAME=smoke
REQUIRED_PROGRAMS="semedge-ingest semedge-upload"
# shellcheck source=tests/compose/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
compose_test_init "$@"
TIMEOUT_S="${SMOKE_TIMEOUT_S:-180}"

build_images
say "starting project $PROJECT (up -d ingest), ingest on 127.0.0.1:$SEMEDGE_INGEST_PORT"
compose up -d --no-build ingest || fail "compose up failed"
say "waiting up to ${TIMEOUT_S} s for postgis and ingest to be healthy"
t0=$SECONDS
wait_healthy "$TIMEOUT_S" postgis ingest
say "healthy after $((SECONDS - t0)) s"

say "uploading one generated submap: semedge-upload --target 127.0.0.1:$SEMEDGE_INGEST_PORT --vehicle smoke-1 --generate 1"
timeout 120 "$BUILD_DIR/bin/semedge-upload" --target "127.0.0.1:$SEMEDGE_INGEST_PORT" --vehicle smoke-1 \
  --token_secret_file deploy/secrets/token_secret.txt --generate 1 || fail "upload failed (exit $?)"

count="$(pg 'SELECT count(*) FROM submaps')" || fail "query failed"
[ "$count" = 1 ] || fail "expected 1 submap, found '$count'"
say "submaps stored: $count"
say "1 passed, 0 failed"
