#!/usr/bin/env bash
# Eq 10's check over seeds, in a release build. For each seed and each of the paper's subjects:
# the training recording and its GPR (`exo experiment table1`, exo-train), the endurance trials
# and their C_F (`exo sim record --endurance`, `exo calibrate-cf`), then the unassisted static
# squat with that model and C_F until V-GPR reaches 0.95. Prints, per (seed, subject), when
# V-GPR, V-EMG and the subject's true V reach 0.8 and V-GPR's error against the truth (the
# check: within 5 %), and writes the table to OUT/eq10_seeds.csv.
#
#   scripts/eq10_seeds.sh [SEEDS [OUT]]     # default: 5 seeds (0-4), OUT a temporary folder
#
# About 80 s per seed on 2 cores. exo-train from $EXO_TRAIN, .venv or PATH.
set -euo pipefail
cd "$(dirname "$0")/.."
seeds="${1:-5}"
out="${2:-$(mktemp -d)}"
train="${EXO_TRAIN:-}"
if [ -z "$train" ]; then
  if [ -x .venv/bin/exo-train ]; then train=$PWD/.venv/bin/exo-train; else train=$(command -v exo-train || true); fi
fi
[ -n "$train" ] || { echo "eq10_seeds.sh: no exo-train (build the Python package: scripts/test.sh, or set EXO_TRAIN)" >&2; exit 2; }
cargo build --release --locked --bin exo
exo="${CARGO_TARGET_DIR:-target}/release/exo"
mkdir -p "$out"
table="$out/eq10_seeds.csv"
echo "seed,subject,c_f_s,t_gpr_s,t_emg_s,t_true_s,error_pct" > "$table"
for ((seed = 0; seed < seeds; seed++)); do
  dir="$out/seed$seed"
  "$exo" experiment table1 --subjects s1,s2,s3 --seed "$seed" --out "$dir" --exo-train "$train" 2> "$dir.log"
  args=()
  for s in s1 s2 s3; do
    "$exo" sim record --subject "$s" --endurance --seed "$seed" --out "$dir/$s-endurance" > /dev/null
    c_f=$("$exo" calibrate-cf "$dir/$s-endurance" | sed -n 's/.*C_F = \([0-9.]*\) s.*/\1/p' | tail -1)
    args+=(--model "$s=$dir/table1/models/$s.gpr.json" --c-f "$s=$c_f")
  done
  "$exo" experiment static-squat --subjects s1,s2,s3 --seed "$seed" --stop-v 0.95 --out "$dir" "${args[@]}" 2>> "$dir.log"
  # summary.csv: subject,law,motion,seed,w_r,duration_s,time_to_v08_gpr_s,time_to_v08_emg_s,time_to_v08_true_s,...,c_f
  awk -F, -v seed="$seed" 'NR > 1 && $2 == "none" {
      err = ($7 == "" || $9 == "") ? "" : sprintf("%.1f", 100 * ($7 - $9) / $9)
      printf "%s,%s,%.2f,%s,%s,%s,%s\n", seed, $1, $NF, $7, $8, $9, err }' \
    "$dir/static-squat/summary.csv" | tee -a "$table"
done
awk -F, 'NR > 1 { n++; if ($7 == "") { missing++; next }; e = $7 < 0 ? -$7 : $7; m++; sum += e; if (e <= 5) ok++ }
  END { printf "eq10_seeds.sh: %d of %d (seed, subject) pairs within 5 %%, mean |error| %.1f %% over %d (%d without a time)\n",
        ok, n, m ? sum / m : 0, m, missing }' "$table"
echo "eq10_seeds.sh: $table"
