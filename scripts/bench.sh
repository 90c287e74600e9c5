#!/usr/bin/env bash
# Runs a benchmark: figures beside a baseline measured in the same run, also written to
# build/bench/NAME.json.
# Usage: scripts/bench.sh NAME [args...]     NAME: ingest | sim | merge | reconstruct | tiles | load | eval | fuzz
set -euo pipefail
cd "$(dirname "$0")/.."
NAME=${1:-}
[ -n "$NAME" ] || { echo "usage: scripts/bench.sh NAME   (ingest, sim, merge, reconstruct, tiles, load, eval, fuzz)" >&2; exit 2; }
shift
if [ "$(id -u)" -eq 0 ]; then bash scripts/setup.sh >/dev/null; fi
bash scripts/build.sh build >/dev/null
mkdir -p build/bench
case "$NAME" in
  ingest) exec build/bin/semedge-bench-ingest --out build/bench/ingest.json "$@" ;;
  # Beside the raw ST_AsMVT query, Martin serving the same edges: built once with cargo from
  # crates.io into build/tools/martin (1.14.0: the newest release that rustc 1.95 builds;
  # SEMEDGE_MARTIN_VERSION to change), with only its PostgreSQL sources (the default features
  # add server-side rendering, whose build fetches sources from outside crates.io); skipped
  # with a reason where cargo is missing.
  tiles)
    MARTIN=build/tools/martin/bin/martin
    if [ ! -x "$MARTIN" ]; then
      if command -v cargo >/dev/null 2>&1; then
        echo "bench tiles: building Martin ${SEMEDGE_MARTIN_VERSION:-1.14.0} with cargo (once, 15-30 min on 2 cores)" >&2
        cargo install "martin@${SEMEDGE_MARTIN_VERSION:-1.14.0}" --locked --no-default-features \
          --features postgres --root build/tools/martin ||
          echo "bench tiles: Martin did not build; measuring without it" >&2
      else
        echo "bench tiles: no cargo on this machine; measuring without Martin" >&2
      fi
    fi
    MARTIN_ARGS=()
    [ -x "$MARTIN" ] && MARTIN_ARGS=(--martin "$MARTIN")
    exec build/bin/semedge-bench-tiles --out build/bench/tiles.json "${MARTIN_ARGS[@]}" "$@" ;;
  # One thread, as the workers run (the solves hold SuiteSparse's OpenMP teams to their own
  # thread themselves, common/slam/solve.h; this covers any other OpenMP region).
  sim | merge | reconstruct | load)
    OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" exec "build/bin/semedge-bench-$NAME" --out "build/bench/$NAME.json" "$@" ;;
  # The standard scenario through the services: Vaduz, 20 sessions of 2 km, seed 1, GPS sigma
  # 1.5 m; the map's accuracy beside the GPS-averaging bound, the frontend's ATE beside the
  # merged one. The whole report is build/bench/eval/ (report.md, pictures).
  eval)
    OSM="${SEMEDGE_SHARED_DIR:-../shared}/data/osm/liechtenstein-2013-08-03.osm.pbf"
    [ -f "$OSM" ] || { echo "bench eval: $OSM missing (set SEMEDGE_SHARED_DIR)" >&2; exit 2; }
    OMP_NUM_THREADS=1 build/bin/semedge-eval --osm "$OSM" --bbox 9.51,47.13,9.53,47.15 --sessions 20 \
      --km_per_session 2 --seed 1 --gps_sigma 1.5 --out build/bench/eval "$@"
    cp build/bench/eval/report.json build/bench/eval.json
    echo "written: build/bench/eval.json (report: build/bench/eval/report.md)" ;;
  # Ten minutes of libFuzzer from the seeds alone (a fresh corpus, so that runs compare),
  # beside the exec/s of decoding the seeds; scripts/fuzz.sh [--seconds N] [--out DIR].
  fuzz)
    rm -rf build/bench/fuzz/corpus
    exec bash scripts/fuzz.sh --seconds 600 --out build/bench/fuzz --json build/bench/fuzz.json "$@" ;;
  *) echo "bench: unknown benchmark '$NAME' (have: ingest, sim, merge, reconstruct, tiles, load, eval, fuzz)" >&2; exit 2 ;;
esac
