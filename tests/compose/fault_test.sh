#!/usr/bin/env bash
# Faults in the compose stack, against the same stack's undisturbed map of the scenario
# (compose_reference, a project of its own):
#   1. PostGIS goes down for 8 s and comes back while the fleet uploads (rate-limited
#      vehicles): the vehicles retry, every submap of the recording is acknowledged and stored
#      exactly once, ingest and tiles recover without a restart.
#   2. Workers start (two merge, two reconstruct replicas, 10 s leases); one merge and one
#      reconstruct container are killed (docker kill) while they hold a running job: the
#      other replica finishes those jobs once the lease ran out, no job is left pending,
#      running or failed, every tile is merged and published exactly once, and the map equals
#      the undisturbed one.
#
#   tests/compose/fault_test.sh [BUILD_DIR]      (from the repo root, as root; default build)
#
# Exit 0: passed, 1: failed, 77: skipped (no Docker engine, no compose, not root).
set -euo pipefail

TEST_NAME=fault_test
# shellcheck source=tests/compose/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
compose_test_init "$@"

export SEMEDGE_LEASE_S=10 SEMEDGE_POLL_MS=1000
# One submap per vehicle every 5 s, so the uploads outlast a database restart.
export SEMEDGE_FLEET_RATE=0.2

build_images
record_scenario "$WORK/recording"
SUBMAPS="$(find "$WORK/recording/submaps" -name '*.submap' | wc -l)"
compose_reference "$WORK/recording" "$WORK/reference.geojson"

start_stack_without_workers "$WORK/recording"

# --- 1. PostGIS restarts during the uploads --------------------------------------------------

say "fleet: replaying as 4 vehicles at $SEMEDGE_FLEET_RATE submaps/s each, in the background"
t0=$SECONDS
compose --profile fleet run --rm fleet >"$WORK/fleet.log" 2>&1 &
FLEET_PID=$!
deadline=$((SECONDS + 120))
until [ "$(pg "SELECT count(*) FROM submaps" 2>/dev/null || echo 0)" -gt 0 ]; do
  kill -0 "$FLEET_PID" 2>/dev/null || { cat "$WORK/fleet.log"; fail "fleet ended before the first submap was stored"; }
  [ "$SECONDS" -lt "$deadline" ] || fail "no submap stored after 120 s"
  sleep 0.2
done
# Down for 8 s: the vehicles' next submaps (5 s later) meet the outage and must be retried.
POSTGIS_CID="$PG_CID"
down_s=$SECONDS
docker stop -t 10 "$POSTGIS_CID" >/dev/null || fail "docker stop postgis failed"
say "stopped PostGIS (docker stop) after the first submaps were stored; starting it again in 8 s"
sleep 8
docker start "$POSTGIS_CID" >/dev/null || fail "docker start postgis failed"
say "PostGIS started again after $((SECONDS - down_s)) s down; waiting for the fleet"
if ! wait "$FLEET_PID"; then
  sed "s/^/$TEST_NAME:   /" "$WORK/fleet.log"
  fail "the fleet's replay failed across the restart"
fi
summary="$(tr '\r' '\n' <"$WORK/fleet.log" | grep 'submaps:' | tail -n 1)"
say "fleet: $summary ($((SECONDS - t0)) s)"
wait_healthy 120 postgis ingest tiles
stored="$(pg "SELECT count(*) FROM submaps")"
distinct="$(pg "SELECT count(DISTINCT content_sha256) FROM submaps")"
[ "$stored" = "$SUBMAPS" ] || fail "expected $SUBMAPS submaps in PostGIS, found $stored"
[ "$distinct" = "$SUBMAPS" ] || fail "$stored submaps stored but only $distinct distinct contents"
case "$summary" in
  *" 0 retries"*) fail "no upload was retried: the restart missed the uploads" ;;
esac
say "every acknowledged submap stored once ($stored)"

# --- 2. workers killed in the middle of jobs --------------------------------------------------

# A kill that lands after the job finished is undone by starting the container again (it
# rejoins as a new worker), and the next running job is tried.
start_container() { docker start "$1"; }
FAULT_UNDO=start_container start_workers_with_fault killed docker kill

wait_jobs_idle 600
say "workers done in $((SECONDS - WORKERS_T0)) s"
check_taken_over merge "$MERGE_JOB" "$MERGE_WORKER" "$MERGE_CID"
check_taken_over reconstruct "$REC_JOB" "$REC_WORKER" "$REC_CID"
check_jobs_and_versions
say "jobs per worker: $(pg "SELECT string_agg(lease_owner || '=' || n, ' ' ORDER BY lease_owner) FROM (SELECT lease_owner, count(*) AS n FROM jobs GROUP BY 1) AS w")"

say "reading the map from the tiles service"
wait_healthy 60 tiles
fetch_map "http://127.0.0.1:$SEMEDGE_TILES_PORT" "$(map_bbox)" "$WORK/compose.geojson"
say "comparing with the undisturbed map"
compare_maps "$WORK/reference.geojson" "$WORK/compose.geojson" || fail "the map after the faults differs from the undisturbed one"
say "1 passed, 0 failed"
