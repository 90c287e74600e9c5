#!/usr/bin/env bash
# A worker cut off the network in the middle of a job, against the same stack's undisturbed
# map of the scenario (compose_reference, a project of its own): one merge and one
# reconstruct container are disconnected (docker network disconnect) while each holds a
# running job. Their leases (10 s) run out and the other replica finishes the jobs; then the
# two are connected again. Checked: the jobs were finished by the other replicas, the cut-off
# workers noticed (their database calls failed or were refused as stale: lease lost) and kept
# running, work they did meanwhile was never written (every tile merged and published exactly
# once), they are healthy again after coming back, and the map equals the undisturbed one.
# Beside them a psql client that holds a job locked is cut off too: the server has to end its
# session (keepalives) and free the job.
#
#   tests/compose/partition_test.sh [BUILD_DIR]      (from the repo root, as root; default build)
#
# Exit 0: passed, 1: failed, 77: skipped (no Docker engine, no compose, not root).
set -euo pipefail

TEST_NAME=partition_test
# shellcheck source=tests/compose/lib.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
compose_test_init "$@"

export SEMEDGE_LEASE_S=10 SEMEDGE_POLL_MS=1000

build_images
record_scenario "$WORK/recording"
compose_reference "$WORK/recording" "$WORK/reference.geojson"

start_stack_without_workers "$WORK/recording"
say "fleet: replaying the recording"
compose --profile fleet run --rm fleet >"$WORK/fleet.log" 2>&1 || { cat "$WORK/fleet.log"; fail "fleet replay failed"; }

# cut_off CID: disconnects the container from each of its networks (listed in $WORK/nets.CID).
cut_off() {
  local cid="$1" net
  docker inspect -f '{{range $k, $v := .NetworkSettings.Networks}}{{$k}} {{end}}' "$cid" >"$WORK/nets.${cid:0:12}"
  for net in $(cat "$WORK/nets.${cid:0:12}"); do docker network disconnect "$net" "$cid" || return 1; done
}
reconnect() {
  local cid="$1" net
  for net in $(cat "$WORK/nets.${cid:0:12}"); do docker network connect "$net" "$cid" || return 1; done
}

# wait_taken_over JOB WORKER TIMEOUT_S: until another worker finished the job.
wait_taken_over() {
  local job="$1" worker="$2" deadline=$((SECONDS + $3)) row
  while :; do
    row="$(pg "SELECT state, lease_owner FROM jobs WHERE job_id = $job")"
    [ "${row%% *}" = done ] && [ "${row#* }" != "$worker" ] && return 0
    [ "$SECONDS" -lt "$deadline" ] || return 1
    sleep 1
  done
}

# A client of its own (psql, without semedge's connection settings) locks the first merge job
# inside a transaction and drops off the network: the server's keepalives have to end its
# session within about half a minute, or the job stays locked and no worker can claim it.
LOCK_JOB="$(pg "SELECT min(job_id) FROM jobs WHERE kind = 'merge' AND state = 'pending'")"
[ -n "$LOCK_JOB" ] || fail "no pending merge job after the replay"
LOCK_APP=semedge-lock-holder
if ! compose run -d --rm --no-deps --name "$PROJECT-lock-holder" --entrypoint sh postgis -c \
  "{ echo 'BEGIN; SELECT 1 FROM jobs WHERE job_id = $LOCK_JOB FOR UPDATE;'; sleep 600; } |
   PGPASSWORD=\"\$(cat /run/secrets/db_password)\" PGAPPNAME=$LOCK_APP psql -X -q -h postgis -U semedge -d semedge" \
  2>&1 | sed "s/^/$TEST_NAME:   /"; then
  fail "could not start the lock holder"
fi
LOCK_CID="$(docker inspect -f '{{.Id}}' "$PROJECT-lock-holder")"
deadline=$((SECONDS + 60))
until [ "$(pg "SELECT count(*) FROM pg_stat_activity WHERE application_name = '$LOCK_APP' AND state = 'idle in transaction'")" = 1 ]; do
  [ "$SECONDS" -lt "$deadline" ] || fail "the lock holder did not lock merge job $LOCK_JOB within 60 s"
  sleep 0.5
done
cut_off "$LOCK_CID" || fail "docker network disconnect (lock holder) failed"
LOCK_CUT_S=$SECONDS
say "a psql client holding merge job $LOCK_JOB locked is cut off"

FAULT_UNDO=reconnect start_workers_with_fault "cut off" cut_off

until [ "$(pg "SELECT count(*) FROM pg_stat_activity WHERE application_name = '$LOCK_APP'")" = 0 ]; do
  [ "$SECONDS" -lt $((LOCK_CUT_S + 120)) ] ||
    fail "the server still holds the session (and merge job $LOCK_JOB's lock) of a client cut off $((SECONDS - LOCK_CUT_S)) s ago"
  sleep 1
done
say "the server ended the cut-off psql client's session $((SECONDS - LOCK_CUT_S)) s after the cut, releasing merge job $LOCK_JOB"
docker rm -f "$LOCK_CID" >/dev/null 2>&1 || true

for kind in merge reconstruct; do
  if [ "$kind" = merge ]; then job=$MERGE_JOB worker=$MERGE_WORKER; else job=$REC_JOB worker=$REC_WORKER; fi
  wait_taken_over "$job" "$worker" 180 || fail "$kind job $job was not taken over within 180 s of the cut"
  say "$kind job $job finished by $(pg "SELECT lease_owner || ' at attempt ' || attempts FROM jobs WHERE job_id = $job") while $worker was cut off"
done
# Back on the network: whatever the cut-off workers still hold must be refused.
reconnect "$MERGE_CID" || fail "docker network connect (merge) failed"
reconnect "$REC_CID" || fail "docker network connect (reconstruct) failed"
say "reconnected both after $((SECONDS - WORKERS_T0)) s"

wait_jobs_idle 600
check_taken_over merge "$MERGE_JOB" "$MERGE_WORKER" "$MERGE_CID"
check_taken_over reconstruct "$REC_JOB" "$REC_WORKER" "$REC_CID"
check_jobs_and_versions

# The cut-off workers noticed, survived and are healthy again.
for kind in merge reconstruct; do
  if [ "$kind" = merge ]; then cid=$MERGE_CID job=$MERGE_JOB; else cid=$REC_CID job=$REC_JOB; fi
  [ "$(docker inspect -f '{{.State.Running}} {{.RestartCount}}' "$cid")" = "true 0" ] ||
    fail "container ${cid:0:12} did not keep running through the cut"
  # Its pending database calls end once the network is back (or after the TCP user timeout).
  # A worker that knew it held the job reports the lost lease. Where the cut fell between the
  # claim's commit and its reply, the worker never learned of the job it is charged with (no
  # job_claimed for it): it retries the claim and can report only the lost database, or the
  # claim it tried again.
  # (The logs are read whole before grep: under pipefail, grep -q leaving early would fail
  # the pipeline with docker logs' SIGPIPE.)
  noticed='lease_lost|job_dropped|job_fail_unrecorded|heartbeat_failed'
  logs="$(docker logs "$cid" 2>&1)"
  if ! grep -qE "job_claimed job_id=$job " <<<"$logs"; then
    say "container ${cid:0:12} never logged its claim of $kind job $job: the cut took the claim's reply"
    noticed='listen_lost|claim_failed|claim_retried'
  fi
  deadline=$((SECONDS + 90))
  until grep -qE "$noticed" <<<"$logs"; do
    [ "$SECONDS" -lt "$deadline" ] || fail "container ${cid:0:12} logged nothing about its lost lease or database in 90 s"
    sleep 1
    logs="$(docker logs "$cid" 2>&1)"
  done
  say "container ${cid:0:12}: $(grep -oE "$noticed" <<<"$logs" | sort | uniq -c | tr -s ' \n' ' ')"
done
wait_healthy 120 merge reconstruct

say "jobs per worker: $(pg "SELECT string_agg(lease_owner || '=' || n, ' ' ORDER BY lease_owner) FROM (SELECT lease_owner, count(*) AS n FROM jobs GROUP BY 1) AS w")"

say "reading the map from the tiles service"
wait_healthy 60 tiles
fetch_map "http://127.0.0.1:$SEMEDGE_TILES_PORT" "$(map_bbox)" "$WORK/compose.geojson"
say "comparing with the undisturbed map"
compare_maps "$WORK/reference.geojson" "$WORK/compose.geojson" || fail "the map after the partition differs from the undisturbed one"
say "1 passed, 0 failed"
