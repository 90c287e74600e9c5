#!/usr/bin/env bash
# Fuzzes the ingest's submap decode and validation (tools/fuzz/submap_fuzzer.cc) with libFuzzer
# under ASan and UBSan: configures a clang-14 build with -DSEMEDGE_FUZZ=ON (first time), builds
# only the fuzz targets, writes the seed corpus, times one decode of the seeds as a baseline,
# fuzzes for N seconds and prints the figures.
# Usage: scripts/fuzz.sh [--seconds N] [--out DIR] [--json FILE]
#   --seconds N  fuzzing time (default 60)
#   --out DIR    seeds, corpus (kept: it grows from run to run), fuzz.log and any crash files
#                (default BUILD_DIR/fuzz)
#   --json FILE  the figures as a flat JSON object (default DIR/summary.json)
# Build dir: build-fuzz, or SEMEDGE_FUZZ_BUILD_DIR. Exit code 0 when nothing was found; 1 on a
# crash, sanitizer report, leak, timeout or out-of-memory (DIR/crash-* and the like; replay
# one with BUILD_DIR/bin/semedge-fuzz-submap FILE); 77 when clang-14 is missing and this is
# not root, so that it cannot be installed.
set -euo pipefail
cd "$(dirname "$0")/.."

FUZZ_SECONDS=60
OUT=""
JSON=""
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) FUZZ_SECONDS=${2:?--seconds needs a value}; shift 2 ;;
    --out) OUT=${2:?--out needs a value}; shift 2 ;;
    --json) JSON=${2:?--json needs a value}; shift 2 ;;
    *) echo "usage: scripts/fuzz.sh [--seconds N] [--out DIR] [--json FILE]" >&2; exit 2 ;;
  esac
done
[[ "$FUZZ_SECONDS" =~ ^[0-9]+$ ]] && [ "$FUZZ_SECONDS" -gt 0 ] || { echo "fuzz: --seconds must be a positive integer" >&2; exit 2; }
BUILD_DIR=${SEMEDGE_FUZZ_BUILD_DIR:-build-fuzz}
OUT=${OUT:-$BUILD_DIR/fuzz}
JSON=${JSON:-$OUT/summary.json}

# libFuzzer comes with clang's runtime libraries (libclang-rt-14-dev), not with clang itself.
have_libfuzzer() {
  command -v clang++-14 >/dev/null &&
    [ -n "$(find "$(clang++-14 -print-resource-dir)" -name 'libclang_rt.fuzzer-*.a' 2>/dev/null)" ]
}
if ! have_libfuzzer; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "fuzz: skipped: clang++-14 with libFuzzer is missing (clang-14, libclang-rt-14-dev); run as root: sudo bash scripts/setup.sh" >&2
    exit 77
  fi
  bash scripts/setup.sh
fi

if [ ! -f "$BUILD_DIR/build.ninja" ]; then
  mkdir -p "$BUILD_DIR"
  if ! cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 -DSEMEDGE_FUZZ=ON >"$BUILD_DIR/configure.log" 2>&1; then
    cat "$BUILD_DIR/configure.log" >&2
    exit 1
  fi
elif ! grep -q '^SEMEDGE_FUZZ:BOOL=ON' "$BUILD_DIR/CMakeCache.txt"; then
  echo "fuzz: $BUILD_DIR is not a -DSEMEDGE_FUZZ=ON build; remove it or set SEMEDGE_FUZZ_BUILD_DIR" >&2
  exit 1
fi
echo "fuzz: building the fuzz targets in $BUILD_DIR (log $BUILD_DIR/build.log)"
# Two cores and heavy template code: more jobs than cores only adds memory pressure.
if ! cmake --build "$BUILD_DIR" -j "${SEMEDGE_BUILD_JOBS:-$(nproc)}" --target semedge-fuzz-submap semedge-fuzz-seeds \
    >"$BUILD_DIR/build.log" 2>&1; then
  tail -n 40 "$BUILD_DIR/build.log" >&2
  exit 1
fi
FUZZER=$BUILD_DIR/bin/semedge-fuzz-submap

mkdir -p "$OUT/corpus"
rm -rf "$OUT/seeds"
"$BUILD_DIR/bin/semedge-fuzz-seeds" --out "$OUT/seeds"
seeds=("$OUT"/seeds/*)

# Baseline: the same binary decoding only the (valid and truncated) seeds, passes over them.
BASELINE_PASSES=200
start_s=$(date +%s.%N)
if ! "$FUZZER" -runs="$BASELINE_PASSES" "${seeds[@]}" >"$OUT/baseline.log" 2>&1; then
  tail -n 30 "$OUT/baseline.log" >&2
  echo "fuzz: FAILED on a seed; full report in $OUT/baseline.log" >&2
  exit 1
fi
end_s=$(date +%s.%N)
baseline_execs=$((BASELINE_PASSES * ${#seeds[@]}))
baseline_rate=$(awk -v n="$baseline_execs" -v a="$start_s" -v b="$end_s" 'BEGIN { printf "%.0f", n / (b - a) }')

# Artifacts of earlier runs stay in OUT; this run's are those newer than the stamp.
stamp=$OUT/.run-start
touch "$stamp"
log=$OUT/fuzz.log
echo "fuzz: ${FUZZ_SECONDS} s of libFuzzer, log $log"
# -error_exitcode: libFuzzer's default is 77, which ctest would take for a skip.
"$FUZZER" -max_total_time="$FUZZ_SECONDS" -max_len=65536 -rss_limit_mb=2048 -timeout=30 \
  -print_final_stats=1 -error_exitcode=1 -timeout_exitcode=1 -artifact_prefix="$OUT/" \
  "$OUT/corpus" "$OUT/seeds" >"$log" 2>&1 &
fuzzer_pid=$!
trap 'kill "$fuzzer_pid" 2>/dev/null || true' EXIT
trap 'echo; echo "fuzz: interrupted" >&2; exit 130' INT TERM

# The newest libFuzzer status line: "#RUNS KIND cov: C ft: F corp: N/SIZE ... exec/s: E ...".
last_status() { tail -c 65536 "$log" | grep -a '^#[0-9]' | tail -n 1 || true; }
field() { awk -v key="$1" '{ for (i = 1; i < NF; ++i) if ($i == key) { print $(i + 1); exit } }'; }
progress() {
  local status elapsed_s
  status=$(last_status)
  elapsed_s=$(($(date +%s) - ${stamp_s}))
  printf 'fuzz: %3d/%d s  execs %s  cov %s  ft %s  corpus %s  exec/s %s' "$elapsed_s" "$FUZZ_SECONDS" \
    "$(sed -E 's/^#([0-9]+).*/\1/' <<<"$status")" "$(field cov: <<<"$status")" "$(field ft: <<<"$status")" \
    "$(field corp: <<<"$status")" "$(field exec/s: <<<"$status")"
}
stamp_s=$(date +%s)
tick=0
while kill -0 "$fuzzer_pid" 2>/dev/null; do
  sleep 1
  tick=$((tick + 1))
  if [ -t 1 ]; then
    printf '\r%s\033[K' "$(progress)"
  elif [ $((tick % 15)) -eq 0 ]; then
    echo "$(progress)"
  fi
done
fuzzer_rc=0
wait "$fuzzer_pid" || fuzzer_rc=$?
trap - EXIT INT TERM
if [ -t 1 ]; then printf '\r%s\033[K\n' "$(progress)"; fi

final_stat() { sed -nE "s/^stat::$1: *([0-9]+).*/\1/p" "$log" | tail -n 1; }
executions=$(final_stat number_of_executed_units)
execs_per_s=$(final_stat average_exec_per_sec)
peak_rss_mb=$(final_stat peak_rss_mb)
final=$(grep -a '^#[0-9].*DONE' "$log" | tail -n 1 || true)
[ -n "$final" ] || final=$(last_status)
coverage=$(field cov: <<<"$final")
features=$(field ft: <<<"$final")
corpus=$(field corp: <<<"$final")
corpus_files=$(find "$OUT/corpus" -type f | wc -l)
mapfile -t findings < <(find "$OUT" -maxdepth 1 -type f -newer "$stamp" \
  \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' -o -name 'oom-*' \) | sort)
ratio=$(awk -v a="${execs_per_s:-0}" -v b="$baseline_rate" 'BEGIN { printf "%.2f", (b > 0 ? a / b : 0) }')

mkdir -p "$(dirname "$JSON")"
cat >"$JSON" <<EOF
{
  "seconds": $FUZZ_SECONDS,
  "executions": ${executions:-0},
  "execs_per_s": ${execs_per_s:-0},
  "crashes": ${#findings[@]},
  "fuzzer_exit_code": $fuzzer_rc,
  "coverage": ${coverage:-0},
  "features": ${features:-0},
  "corpus": "${corpus:-}",
  "corpus_files": $corpus_files,
  "peak_rss_mb": ${peak_rss_mb:-0},
  "baseline_seed_decode_execs_per_s": $baseline_rate,
  "execs_per_s_over_baseline": $ratio
}
EOF

echo "fuzz: ${FUZZ_SECONDS} s, ${executions:-0} executions, ${execs_per_s:-0} exec/s" \
  "(decoding the ${#seeds[@]} seeds alone: $baseline_rate exec/s; ratio $ratio)"
echo "fuzz: coverage cov ${coverage:-?} ft ${features:-?}, corpus ${corpus:-?} (inputs/size; $corpus_files files in $OUT/corpus)," \
  "peak rss ${peak_rss_mb:-?} MB, findings ${#findings[@]}; figures in $JSON"
if [ ${#findings[@]} -gt 0 ] || [ "$fuzzer_rc" -ne 0 ]; then
  grep -a -E '^(==[0-9]+==ERROR|SUMMARY|.*runtime error:)' "$log" | head -n 5 >&2 || true
  for f in "${findings[@]}"; do echo "fuzz: FOUND $f (replay: $FUZZER $f)" >&2; done
  echo "fuzz: FAILED (libFuzzer exit code $fuzzer_rc); full report in $log" >&2
  exit 1
fi
