#!/usr/bin/env bash
# The whole system in deploy/docker-compose.yml against a native run of the same programs:
#   1. records a small scenario natively (10 sessions x 0.3 km, each its own vehicle, built-in
#      world, seed 7),
#   2. native reference: throwaway PostGIS (semedge-devdb), ingest, replay, then merge and
#      reconstruct, the map as GeoJSON from semedge-tiles,
#   3. compose: PostGIS, migrate, roles, ingest and tiles; 10 containers of the `fleet` service
#      replay the recording at once, each its vehicle (SEMEDGE_FLEET_SHARD=I/10); then merge
#      and reconstruct start (two replicas each), and once
#      no job is pending or running the map is read from the tiles service over HTTP,
#   4. checks: every submap stored once, every job done, every tile merged and published once,
#      every service role kept out of the schema, and the map equal to the native one.
# Workers start after the replay in both runs, so each tile is merged once from all its
# submaps and the map is the same however the replicas share the jobs.
#
#   tests/compose/fleet_test.sh [BUILD_DIR]      (from the repo root, as root; default build)
#
# Exit 0: passed, 1: failed, 77: skipped (no Docker engine, no compose, not root).
set -euo pipefail

TEST_NAME=fleet_test
# shellcheck source=tests/compose/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
compose_test_init "$@"

build_images
FLEET=10
record_scenario "$WORK/recording" "$FLEET" 0.3
SUBMAPS="$(find "$WORK/recording/submaps" -name '*.submap' | wc -l)"
native_reference "$WORK/recording" "$WORK/native.geojson"

start_stack_without_workers "$WORK/recording"

say "fleet: $FLEET vehicle containers replaying the recording at once (compose run fleet, one shard each)"
t0=$SECONDS
FLEET_PIDS=()
for ((i = 0; i < FLEET; i++)); do
  SEMEDGE_FLEET_SHARD="$i/$FLEET" SEMEDGE_FLEET_VEHICLES=1 compose --profile fleet run --rm fleet \
    >"$WORK/fleet.$i.log" 2>&1 &
  FLEET_PIDS+=($!)
done
for ((i = 0; i < FLEET; i++)); do
  if ! wait "${FLEET_PIDS[$i]}"; then
    sed "s/^/$TEST_NAME:   [fleet $i] /" "$WORK/fleet.$i.log"
    fail "fleet container $i failed"
  fi
done
say "fleet: $(tr '\r' '\n' <"$WORK/fleet.0.log" | grep 'submaps:' | tail -n 1) (container 0 of $FLEET)"
stored="$(pg "SELECT count(*) FROM submaps")"
[ "$stored" = "$SUBMAPS" ] || fail "expected $SUBMAPS submaps in PostGIS, found $stored"
vehicles="$(pg "SELECT count(DISTINCT vehicle_id) FROM submaps")"
[ "$vehicles" = "$FLEET" ] || fail "expected submaps of $FLEET vehicles, found $vehicles"
say "fleet: $stored submaps stored in $((SECONDS - t0)) s; $(pg "SELECT count(*) FROM jobs WHERE kind = 'merge' AND state = 'pending'") merge jobs pending"

say "starting the workers: merge and reconstruct, two replicas each"
t0=$SECONDS
compose up -d --no-build merge reconstruct 2>&1 | sed "s/^/$TEST_NAME:   /"
[ "${PIPESTATUS[0]}" -eq 0 ] || fail "compose up merge reconstruct failed"
for svc in merge reconstruct; do
  n="$(compose ps -q "$svc" | wc -l)"
  [ "$n" = 2 ] || fail "expected 2 $svc containers, found $n"
done
wait_jobs_idle 600
say "workers done in $((SECONDS - t0)) s"
wait_healthy 60 merge reconstruct tiles
check_jobs_and_versions
say "jobs per worker: $(pg "SELECT string_agg(lease_owner || '=' || n, ' ' ORDER BY lease_owner) FROM (SELECT lease_owner, count(*) AS n FROM jobs GROUP BY 1) AS w")"

say "least privilege: the service roles cannot change the schema; tiles cannot write"
for role in semedge_ingest semedge_merge semedge_reconstruct semedge_tiles; do
  if pg "SET ROLE $role; CREATE TABLE privilege_probe (i int)" >/dev/null 2>&1; then
    fail "$role may create tables"
  fi
done
[ "$(pg "SET ROLE semedge_tiles; SELECT count(*) > 0 FROM edges")" = t ] || fail "semedge_tiles cannot read edges"
if pg "SET ROLE semedge_tiles; UPDATE tiles SET version = version" >/dev/null 2>&1; then
  fail "semedge_tiles may update tiles"
fi
if pg "SET ROLE semedge_ingest; DELETE FROM edges" >/dev/null 2>&1; then
  fail "semedge_ingest may delete edges"
fi

say "reading the map from the tiles service (http://127.0.0.1:$SEMEDGE_TILES_PORT/edges.geojson)"
curl -fsS "http://127.0.0.1:$SEMEDGE_TILES_PORT/health" >/dev/null || fail "tiles /health failed"
fetch_map "http://127.0.0.1:$SEMEDGE_TILES_PORT" "$(map_bbox)" "$WORK/compose.geojson"
edges_db="$(pg "SELECT count(*) FROM edges")"
edges_http="$(python3 tests/compose/geojson.py count "$WORK/compose.geojson")"
[ "$edges_db" = "$edges_http" ] || fail "PostGIS holds $edges_db edges, the tiles service served $edges_http"
# The same edges and vertices, and confidences within 1e-6: the containers' merge solves
# agree with the host's only to about 1e-14 in the poses (same programs and library versions;
# two runs in either place agree exactly), which the refinement carries to 1e-8 in the
# residuals and confidences. fault_test and partition_test compare within one environment,
# exactly.
say "comparing with the native map"
compare_maps "$WORK/native.geojson" "$WORK/compose.geojson" --tol_confidence 1e-6 ||
  fail "the compose map differs from the native one"
say "1 passed, 0 failed"
