# Helpers of the compose tests (sourced; bash). Before sourcing set TEST_NAME (and, to need
# fewer programs than the whole system, REQUIRED_PROGRAMS); after it call
# compose_test_init "$@" (BUILD_DIR as $1). Provides:
#   say/skip/fail              messages prefixed with TEST_NAME; skip exits 77, fail exits 1
#   compose ...                docker-compose (v1) or docker compose (v2) on deploy/docker-compose.yml
#                              under the unique project $PROJECT
#   build_images               scripts/images.sh BUILD_DIR (quick when the images exist)
#   wait_healthy TIMEOUT SVC.. every container of each service running and healthy
#   pg SQL                     psql in the postgis container as postgres (unaligned, tuples only)
#   wait_jobs_idle TIMEOUT     no merge/reconstruct job pending or running
#   record_scenario DIR [N KM] the small fixed scenario (N sessions of KM km), recorded natively
#   await_native NAME LOG CMD  waits until CMD succeeds while the last native process lives
#   native_reference REC OUT   the same programs natively on a throwaway PostGIS: replay REC,
#                              then merge and reconstruct, then OUT = GeoJSON from semedge-tiles
#   compose_reference REC OUT  the stack itself undisturbed, in a project of its own (torn
#                              down after): the fleet uploads REC, two workers of each kind
#                              merge and reconstruct it, OUT = GeoJSON from its tiles service
#   fetch_map URL BBOX OUT     all edges of BBOX from a tiles HTTP service (all pages)
#   compare_maps A B [OPT..]   the two GeoJSON maps are equal (edge ids aside; OPT: geojson.py
#                              compare's tolerances)
#   map_bbox                   lon0,lat0,lon1,lat1 of the stack's tiles
#   running_job KIND T         "job_id lease_owner" of the first running job of KIND (waits T s)
#   container_of SVC WORKER    the container of a worker id
#   during_job KIND VERB CMD.. CMD on the container of the first running job of KIND
#   check_taken_over KIND JOB WORKER CID   the job was finished by another worker
#   start_workers_with_fault VERB CMD..    the workers started, CMD on one of each kind in a job
# Cleanup: on exit the project is torn down (down -v) and native processes are stopped.

say() { printf '%s: [%4d s] %s\n' "$TEST_NAME" "$((SECONDS - TEST_START_S))" "$*"; }
skip() { say "SKIP: $*"; exit 77; }
fail() { say "FAIL: $*"; FAILED=1; exit 1; }

compose_test_init() {
  BUILD_DIR="${1:-build}"
  case "$BUILD_DIR" in /*) ;; *) BUILD_DIR="$PWD/$BUILD_DIR" ;; esac
  REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
  TEST_START_S=$SECONDS
  FAILED=0
  NATIVE_PIDS=()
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
  command -v python3 >/dev/null 2>&1 || skip "python3 not installed (free ports, GeoJSON comparison)"
  local p
  for p in ${REQUIRED_PROGRAMS:-semedge-ingest semedge-merge semedge-reconstruct semedge-tiles semedge-vehicle-sim \
    semedge-upload semedge-devdb}; do
    [ -x "$BUILD_DIR/bin/$p" ] || fail "$BUILD_DIR/bin/$p missing: build the project first"
  done
  cd "$REPO_ROOT"
  PROJECT="semedge-${TEST_NAME//_/-}-$$"
  WORK="$(mktemp -d "/tmp/semedge-$TEST_NAME.XXXXXX")"
  chmod 755 "$WORK"
  export SEMEDGE_INGEST_PORT="${SEMEDGE_INGEST_PORT:-$(free_port)}"
  export SEMEDGE_TILES_PORT="${SEMEDGE_TILES_PORT:-$(free_port)}"
  trap compose_test_cleanup EXIT
}

free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

compose() { "${COMPOSE[@]}" -f deploy/docker-compose.yml -p "$PROJECT" "$@"; }

compose_test_cleanup() {
  local rc=$? pid
  trap - EXIT
  for pid in "${NATIVE_PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${NATIVE_PIDS[@]}"; do wait "$pid" 2>/dev/null || true; done
  if [ "$rc" -ne 0 ] || [ "$FAILED" -ne 0 ]; then
    say "state of project $PROJECT:"
    compose --profile fleet ps 2>&1 || true
    pg "SELECT kind, state, count(*), max(attempts) FROM jobs GROUP BY 1, 2 ORDER BY 1, 2" 2>&1 || true
    compose --profile fleet logs --no-color --tail=60 2>&1 || true
    if [ -d "${WORK:-}/native" ]; then
      say "native logs ($WORK/native):"
      tail -n 20 "$WORK"/native/*.log 2>&1 || true
    fi
    say "0 passed, 1 failed"
  fi
  say "tearing down project $PROJECT (down -v)"
  compose --profile fleet down -v --remove-orphans --timeout 10 >/dev/null 2>&1 || true
  [ -n "${WORK:-}" ] && [ "${KEEP_WORK:-0}" != 1 ] && rm -rf "$WORK"
  exit "$rc"
}

build_images() {
  say "building images: scripts/images.sh $BUILD_DIR"
  local t0=$SECONDS
  scripts/images.sh "$BUILD_DIR" 2>&1 | sed "s/^/$TEST_NAME:   /" || fail "scripts/images.sh failed"
  [ "${PIPESTATUS[0]}" -eq 0 ] || fail "scripts/images.sh failed"
  say "images ready in $((SECONDS - t0)) s"
}

# wait_healthy TIMEOUT_S SERVICE...: every container of each service is running and healthy.
wait_healthy() {
  local timeout_s="$1" deadline svc cid state ok
  shift
  deadline=$((SECONDS + timeout_s))
  while :; do
    ok=1
    for svc in "$@"; do
      local cids
      cids="$(compose ps -q "$svc" 2>/dev/null || true)"
      [ -n "$cids" ] || { ok=0; continue; }
      for cid in $cids; do
        state="$(docker inspect -f '{{.State.Status}} {{if .State.Health}}{{.State.Health.Status}}{{else}}none{{end}}' "$cid")"
        case "$state" in
          "running healthy") ;;
          exited*|dead*) fail "$svc container ${cid:0:12} stopped ($state)" ;;
          *) ok=0 ;;
        esac
      done
    done
    [ "$ok" -eq 1 ] && return 0
    [ "$SECONDS" -lt "$deadline" ] || fail "$* not healthy after $timeout_s s"
    sleep 2
  done
}

# psql through `docker exec` (a compose exec costs a second or two of start-up); the container
# id (PG_CID, set once the stack is up; pg runs in subshells) stays the same across restarts.
pg() {
  [ -n "${PG_CID:-}" ] || PG_CID="$(compose ps -q postgis)"
  [ -n "$PG_CID" ] || return 1
  docker exec "$PG_CID" psql -X -q -v ON_ERROR_STOP=1 -U postgres -d semedge -tA -F ' ' -c "$1"
}

# wait_jobs_idle TIMEOUT_S: polls until no job is pending or running; prints progress.
wait_jobs_idle() {
  local timeout_s="$1" deadline last="" now
  deadline=$((SECONDS + timeout_s))
  while :; do
    now="$(pg "SELECT coalesce(string_agg(kind || ' ' || state || '=' || n, ', ' ORDER BY kind, state), 'none')
               FROM (SELECT kind, state, count(*) AS n FROM jobs GROUP BY 1, 2) AS c" 2>/dev/null || echo '?')"
    if [ "$now" != "$last" ]; then say "jobs: $now"; last="$now"; fi
    if [ "$(pg "SELECT count(*) FROM jobs WHERE state IN ('pending', 'running')" 2>/dev/null || echo '?')" = 0 ]; then
      return 0
    fi
    [ "$SECONDS" -lt "$deadline" ] || fail "jobs still pending or running after $timeout_s s"
    sleep 2
  done
}

# record_scenario DIR [SESSIONS [KM]]: the scenario of the tests, recorded natively: SESSIONS
# drives (default 4, each its own vehicle) of KM km (default 0.6) in the built-in town, seed 7
# (the default: 8 submaps, 4 tiles).
record_scenario() {
  local out="$1" sessions="${2:-4}" km="${3:-0.6}" t0=$SECONDS
  say "recording $sessions sessions x $km km (built-in world, seed 7) natively into $out"
  "$BUILD_DIR/bin/semedge-vehicle-sim" record --world builtin --sessions "$sessions" --km_per_session "$km" --seed 7 \
    --out "$out" >"$WORK/record.log" 2>&1 || { tail -n 20 "$WORK/record.log"; fail "record failed"; }
  chmod -R a+rX "$out"
  say "recorded $(find "$out/submaps" -name '*.submap' | wc -l) submaps in $((SECONDS - t0)) s"
}

native_psql() { psql "$NATIVE_DB_URL" -X -q -v ON_ERROR_STOP=1 -tA -F ' ' -c "$1"; }

# await_native NAME LOG CMD..: waits up to 30 s until CMD succeeds; fails at once, with the
# log's tail, when the native process started last has exited.
await_native() {
  local name="$1" log="$2" pid="${NATIVE_PIDS[-1]}" i
  shift 2
  for i in $(seq 60); do
    "$@" >/dev/null 2>&1 && return 0
    kill -0 "$pid" 2>/dev/null || fail "native $name exited: $(tail -n 5 "$log" | tr '\n' ' ')"
    sleep 0.5
  done
  fail "native $name not answering after 30 s: $(tail -n 5 "$log" | tr '\n' ' ')"
}

# native_reference RECORDING OUT_GEOJSON: the undisturbed map. Workers start only after the
# replay, as in the compose tests, so each tile is merged and reconstructed exactly once.
native_reference() {
  local rec="$1" out="$2" t0=$SECONDS dir="$WORK/native" bin="$BUILD_DIR/bin" port http_port i
  command -v psql >/dev/null 2>&1 || skip "psql not installed (native reference run)"
  mkdir -p "$dir"
  say "native reference: throwaway PostGIS (semedge-devdb)"
  "$bin/semedge-devdb" >"$dir/db.env" 2>"$dir/devdb.log" &
  NATIVE_PIDS+=($!)
  for i in $(seq 120); do [ -s "$dir/db.env" ] && break; sleep 0.5; done
  [ -s "$dir/db.env" ] || fail "semedge-devdb did not start"
  NATIVE_DB_URL="$(sed -n "s/^SEMEDGE_DB_URL='\(.*\)'$/\1/p" "$dir/db.env")"
  (umask 077; od -An -N32 -tx1 /dev/urandom | tr -d ' \n' >"$dir/token_secret.txt")
  port="$(free_port)"
  SEMEDGE_DB_URL="$NATIVE_DB_URL" "$bin/semedge-ingest" --listen "127.0.0.1:$port" \
    --token_secret_file "$dir/token_secret.txt" >"$dir/ingest.log" 2>&1 &
  NATIVE_PIDS+=($!)
  await_native ingest "$dir/ingest.log" "$bin/semedge-upload" --health "127.0.0.1:$port"
  say "native reference: replaying with 4 vehicles"
  "$bin/semedge-vehicle-sim" replay "$rec" --target "127.0.0.1:$port" --vehicles 4 \
    --token_secret_file "$dir/token_secret.txt" 2>/dev/null | sed "s/^/$TEST_NAME:   /"
  [ "${PIPESTATUS[0]}" -eq 0 ] || fail "native replay failed"
  say "native reference: merge and reconstruct (one worker each)"
  SEMEDGE_DB_URL="$NATIVE_DB_URL" OMP_NUM_THREADS=1 "$bin/semedge-merge" --poll_ms 500 >"$dir/merge.log" 2>&1 &
  NATIVE_PIDS+=($!)
  SEMEDGE_DB_URL="$NATIVE_DB_URL" OMP_NUM_THREADS=1 "$bin/semedge-reconstruct" --poll_ms 500 >"$dir/reconstruct.log" 2>&1 &
  NATIVE_PIDS+=($!)
  local deadline=$((SECONDS + 600))
  until [ "$(native_psql "SELECT count(*) FROM jobs WHERE state IN ('pending', 'running')")" = 0 ]; do
    [ "$SECONDS" -lt "$deadline" ] || fail "native jobs not done after 600 s"
    sleep 1
  done
  [ "$(native_psql "SELECT count(*) FROM jobs WHERE state <> 'done'")" = 0 ] || fail "native run left failed jobs"
  NATIVE_BBOX="$(native_psql "SELECT concat_ws(',', ST_XMin(e), ST_YMin(e), ST_XMax(e), ST_YMax(e))
                              FROM (SELECT ST_Extent(bounds) AS e FROM tiles) AS t")"
  http_port="$(free_port)"
  SEMEDGE_DB_URL="$NATIVE_DB_URL" "$bin/semedge-tiles" --grpc_address 127.0.0.1:0 \
    --http_address "127.0.0.1:$http_port" >"$dir/tiles.log" 2>&1 &
  NATIVE_PIDS+=($!)
  await_native tiles "$dir/tiles.log" curl -fs "http://127.0.0.1:$http_port/health"
  fetch_map "http://127.0.0.1:$http_port" "$NATIVE_BBOX" "$out"
  say "native reference: $(native_psql "SELECT count(*) FROM tiles") tiles, $(python3 "$REPO_ROOT/tests/compose/geojson.py" count "$out") edges in $((SECONDS - t0)) s"
  for i in "${NATIVE_PIDS[@]}"; do kill "$i" 2>/dev/null || true; done
  for i in "${NATIVE_PIDS[@]}"; do wait "$i" 2>/dev/null || true; done
  NATIVE_PIDS=()
}

# compose_reference RECORDING OUT_GEOJSON: the undisturbed map of the stack itself, which the
# fault tests compare with. Against the native map the containers' solves can differ in the
# last bits (on one Debian 12 host the poses of tiles that SuiteSparse solves, 1e-14 deg apart,
# with the same programs and library versions), and the refinement's stopping test carries
# that into the eighth digit of a few outlines' residuals and confidences: the faults' effect is
# measured against the same stack undisturbed, in a project of its own that is torn down after.
compose_reference() {
  local rec="$1" out="$2" t0=$SECONDS main_project="$PROJECT"
  PROJECT="$main_project-reference"
  PG_CID=""
  start_stack_without_workers "$rec"
  say "reference: the fleet uploads the recording, then two workers of each kind"
  SEMEDGE_FLEET_RATE=0 compose --profile fleet run --rm fleet >"$WORK/reference_fleet.log" 2>&1 ||
    { tail -n 20 "$WORK/reference_fleet.log"; fail "reference fleet failed"; }
  compose up -d --no-build merge reconstruct 2>&1 | sed "s/^/$TEST_NAME:   /"
  [ "${PIPESTATUS[0]}" -eq 0 ] || fail "compose up merge reconstruct failed (reference)"
  wait_jobs_idle 600
  wait_healthy 60 merge reconstruct tiles
  fetch_map "http://127.0.0.1:$SEMEDGE_TILES_PORT" "$(map_bbox)" "$out"
  say "reference: $(python3 "$REPO_ROOT/tests/compose/geojson.py" count "$out") edges in $((SECONDS - t0)) s; tearing it down"
  compose --profile fleet down -v --remove-orphans --timeout 10 >/dev/null 2>&1 || true
  PROJECT="$main_project"
  PG_CID=""
}

fetch_map() {
  python3 "$REPO_ROOT/tests/compose/geojson.py" fetch "$1" "$2" "$3" || fail "fetching the map from $1 failed"
}

compare_maps() {
  python3 "$REPO_ROOT/tests/compose/geojson.py" compare "$@" | sed "s/^/$TEST_NAME:   /"
  [ "${PIPESTATUS[0]}" -eq 0 ]
}

map_bbox() {
  pg "SELECT concat_ws(',', ST_XMin(e), ST_YMin(e), ST_XMax(e), ST_YMax(e)) FROM (SELECT ST_Extent(bounds) AS e FROM tiles) AS t"
}

# Starts PostGIS, the one-shot migration and roles, ingest and tiles; no workers yet.
start_stack_without_workers() {
  local t0=$SECONDS
  export SEMEDGE_FLEET_RECORDING="$1"
  say "starting project $PROJECT: postgis, migrate, roles, ingest, tiles (ingest 127.0.0.1:$SEMEDGE_INGEST_PORT, tiles 127.0.0.1:$SEMEDGE_TILES_PORT)"
  compose up -d --no-build ingest tiles 2>&1 | sed "s/^/$TEST_NAME:   /"
  [ "${PIPESTATUS[0]}" -eq 0 ] || fail "compose up failed"
  wait_healthy 240 postgis ingest tiles
  PG_CID="$(compose ps -q postgis)"
  say "stack healthy in $((SECONDS - t0)) s"
}

# Checks the final state of a stack that took the scenario: every job done once or more, no
# job left pending, running or failed, every tile merged and published exactly once.
check_jobs_and_versions() {
  local bad tiles
  bad="$(pg "SELECT count(*) FROM jobs WHERE state <> 'done'")"
  [ "$bad" = 0 ] || fail "$bad jobs not done: $(pg "SELECT job_id, kind, state, attempts, last_error FROM jobs WHERE state <> 'done'")"
  tiles="$(pg "SELECT count(*) FROM tiles")"
  [ "$tiles" -gt 0 ] || fail "no tiles"
  bad="$(pg "SELECT z || '/' || x || '/' || y || ' version=' || version || ' merge_version=' || merge_version
             FROM tiles WHERE version <> 1 OR merge_version <> 1")"
  [ -z "$bad" ] || fail "tiles not published exactly once: $bad"
  bad="$(pg "SELECT count(*) FROM (SELECT kind, z, x, y FROM jobs GROUP BY 1, 2, 3, 4 HAVING count(*) > 1) AS d")"
  [ "$bad" = 0 ] || fail "$bad tiles have more than one job of a kind"
  say "jobs: $(pg "SELECT count(*) FROM jobs") done; $tiles tiles, each merged and published once (version 1)"
}

# running_job KIND TIMEOUT_S: waits in one psql session for a running job of KIND and prints
# "job_id lease_owner".
running_job() {
  pg "DO \$\$ BEGIN
        FOR i IN 1..($2 * 50) LOOP
          EXIT WHEN EXISTS (SELECT 1 FROM jobs WHERE kind = '$1' AND state = 'running');
          PERFORM pg_sleep(0.02);
        END LOOP;
      END \$\$;
      SELECT job_id, lease_owner FROM jobs WHERE kind = '$1' AND state = 'running' ORDER BY job_id LIMIT 1"
}

# container_of SERVICE WORKER_ID: the container whose hostname is in the worker id
# (<kind>-<hostname>-<pid>).
container_of() {
  local host="${2#"$1"-}" cid
  host="${host%-*}"
  for cid in $(docker ps -q --filter "label=com.docker.compose.project=$PROJECT" \
    --filter "label=com.docker.compose.service=$1"); do
    [ "$(docker inspect -f '{{.Config.Hostname}}' "$cid")" = "$host" ] && { docker inspect -f '{{.Id}}' "$cid"; return 0; }
  done
  return 1
}

# during_job KIND VERB COMMAND...: runs COMMAND CONTAINER_ID on the container of the first
# running job of KIND and prints "job_id worker_id container_id", its messages on stderr (run
# it in the background before the workers start: a merge takes a few seconds only). VERB
# names the act in the messages. A job can finish between the query and the act; with
# FAULT_UNDO set (a command taking CONTAINER_ID that reverses COMMAND), the act is undone and
# tried again on the next running job, up to 5 times.
during_job() {
  local kind="$1" verb="$2" found job worker host cid try
  shift 2
  for try in 1 2 3 4 5; do
    found="$(running_job "$kind" 300)"
    [ -n "$found" ] || { say "no $kind job ran within 300 s" >&2; return 1; }
    job="${found%% *}"
    worker="${found#* }"
    # At once: a job takes a second or two. A container's hostname is the start of its id, so
    # the act goes to it straight away where it is one of the project's; the full id after.
    host="${worker#"$kind"-}"
    host="${host%-*}"
    if docker ps -q --no-trunc --filter "label=com.docker.compose.project=$PROJECT" | grep -q "^$host"; then
      "$@" "$host" >/dev/null || { say "$* $host failed" >&2; return 1; }
      cid="$(docker inspect -f '{{.Id}}' "$host")" || { say "no container $host" >&2; return 1; }
    else
      cid="$(container_of "$kind" "$worker")" || { say "no $kind container is worker $worker" >&2; return 1; }
      "$@" "$cid" >/dev/null || { say "$* ${cid:0:12} failed" >&2; return 1; }
    fi
    # The job it holds now: the one found may have finished between the query and the act.
    job="$(pg "SELECT job_id FROM jobs WHERE lease_owner = '$worker' AND state = 'running' ORDER BY job_id LIMIT 1")"
    if [ -n "$job" ]; then
      say >&2 "$verb $kind container ${cid:0:12} (worker $worker) during job $job: $(pg "SELECT state || ', attempt ' || attempts FROM jobs WHERE job_id = $job")"
      echo "$job $worker $cid"
      return 0
    fi
    say "worker $worker held no running job any more when it was $verb (try $try)" >&2
    [ -n "${FAULT_UNDO:-}" ] || return 1
    "$FAULT_UNDO" "$cid" >/dev/null || { say "$FAULT_UNDO ${cid:0:12} failed" >&2; return 1; }
  done
  return 1
}

# check_taken_over KIND JOB WORKER CID: the job was finished by another worker after the
# worker was killed or cut off.
check_taken_over() {
  local kind="$1" job="$2" worker="$3" cid="$4" row state attempts owner restarted
  row="$(pg "SELECT state, attempts, lease_owner FROM jobs WHERE job_id = $job")"
  read -r state attempts owner <<<"$row"
  restarted="$(docker inspect -f '{{.State.Running}}' "$cid" 2>/dev/null || echo false)"
  [ "$state" = done ] || fail "$kind job $job is $state"
  if [ "$attempts" -lt 2 ]; then
    [ "$owner" = "$worker" ] || fail "$kind job $job: attempt 1 by $owner, expected $worker"
    fail "$kind job $job was completed by $worker before the fault landed; no takeover to check"
  fi
  if [ "$restarted" = false ]; then
    [ "$owner" != "$worker" ] || fail "$kind job $job finished by the killed worker $worker"
  fi
  say "$kind job $job: done at attempt $attempts by $owner (faulted: $worker, container running: $restarted)"
}

# start_workers_with_fault VERB COMMAND...: starts the workers (merge and reconstruct, two
# replicas each) while watching for the first running job of each kind, on whose container
# COMMAND CONTAINER_ID runs at once; sets MERGE_JOB MERGE_WORKER MERGE_CID and REC_JOB
# REC_WORKER REC_CID (the jobs their workers held then) and WORKERS_T0 (their start).
start_workers_with_fault() {
  local verb="$1" merge_pid rec_pid
  shift
  say "watching for running jobs; starting the workers: merge and reconstruct, two replicas each, leases of $SEMEDGE_LEASE_S s"
  during_job merge "$verb" "$@" >"$WORK/fault.merge" &
  merge_pid=$!
  during_job reconstruct "$verb" "$@" >"$WORK/fault.reconstruct" &
  rec_pid=$!
  sleep 0.5
  WORKERS_T0=$SECONDS
  compose up -d --no-build merge reconstruct 2>&1 | sed "s/^/$TEST_NAME:   /"
  [ "${PIPESTATUS[0]}" -eq 0 ] || fail "compose up merge reconstruct failed"
  wait "$merge_pid" || fail "no merge worker was $verb during a job"
  wait "$rec_pid" || fail "no reconstruct worker was $verb during a job"
  read -r MERGE_JOB MERGE_WORKER MERGE_CID <"$WORK/fault.merge"
  read -r REC_JOB REC_WORKER REC_CID <"$WORK/fault.reconstruct"
}
