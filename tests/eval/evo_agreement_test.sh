#!/usr/bin/env bash
# Our keyframe ATE agrees with the evo tool's (PyPI) within 1 mm, unaligned and with SE(3)
# alignment, on one small scenario. Skipped (exit 77) where evo cannot be installed.
# Usage: evo_agreement_test.sh BIN_DIR WORK_DIR
set -euo pipefail
BIN_DIR=$1
WORK=$2
VENV=${SEMEDGE_EVO_VENV:-$WORK/venv-evo}
mkdir -p "$WORK"
if [ ! -x "$VENV/bin/evo_ape" ]; then
  if ! python3 -m venv "$VENV" >"$WORK/venv.log" 2>&1 || ! "$VENV/bin/pip" install -q evo >>"$WORK/venv.log" 2>&1; then
    echo "evo could not be installed (see $WORK/venv.log); skipped"
    exit 77
  fi
fi
OUT="$WORK/eval"
rm -rf "$OUT"
"$BIN_DIR/semedge-eval" --world builtin --sessions 1 --km_per_session 0.5 --seed 3 --inproc --out "$OUT" >"$WORK/eval.log" 2>&1 ||
  { cat "$WORK/eval.log"; exit 1; }
rmse() { "$VENV/bin/evo_ape" tum "$OUT/trajectories/truth.tum" "$OUT/trajectories/frontend.tum" "$@" 2>/dev/null |
  awk '$1 == "rmse" { print $2 }'; }
EVO=$(rmse)
EVO_ALIGNED=$(rmse -a)
OURS=$(python3 -c "import json; print(json.load(open('$OUT/report.json'))['trajectory']['ate_frontend_m'])")
OURS_ALIGNED=$(python3 -c "import json; print(json.load(open('$OUT/report.json'))['trajectory']['ate_frontend_aligned_m'])")
echo "ATE unaligned: ours $OURS, evo $EVO; aligned: ours $OURS_ALIGNED, evo $EVO_ALIGNED"
python3 - "$OURS" "$EVO" "$OURS_ALIGNED" "$EVO_ALIGNED" <<'PY'
import sys
ours, evo, ours_aligned, evo_aligned = map(float, sys.argv[1:])
bad = [(name, a, b) for name, a, b in (("unaligned", ours, evo), ("aligned", ours_aligned, evo_aligned)) if abs(a - b) > 1e-3]
for name, a, b in bad:
    print(f"{name}: ours {a} differs from evo {b} by more than 1 mm")
sys.exit(1 if bad else 0)
PY
