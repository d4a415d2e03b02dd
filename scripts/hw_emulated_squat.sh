#!/usr/bin/env bash
# The MFAC static squat of the bundled configuration twice: on the simulated backend (lock-step)
# and over the real protocols against `exo hw emulate` (real time, about 85 s), then the two
# times to V = 0.8 and their difference. Release builds; bounded by `timeout`. The short version
# (V = 0.15) runs in CI as tests/controller_hw_session.rs.
#
#   scripts/hw_emulated_squat.sh [STOP_V]     (default 0.8)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
stop="${1:-0.8}"
cargo build --release --quiet --bin exo --bin exo-controller
dir="$(mktemp -d)"
trap 'kill "${emulator:-}" 2>/dev/null || true; rm -rf "$dir"' EXIT
sed -e "s|^gpr_model = \"../models/|gpr_model = \"$PWD/models/|" -e "s|^stop_at_fatigue = 0.8|stop_at_fatigue = $stop|" \
    config/default.toml > "$dir/sim.toml"

echo "== simulated backend (lock-step)"
target/release/exo-controller --config "$dir/sim.toml" --no-log --pace fast | tee "$dir/sim.out"

echo "== emulated devices (real time)"
timeout 300 target/release/exo hw emulate --config "$dir/sim.toml" --write-config "$dir/hw.toml" --limit 280 \
    > "$dir/emu.out" &
emulator=$!
for _ in $(seq 100); do grep -q '^run:' "$dir/emu.out" 2>/dev/null && break; sleep 0.1; done
timeout 280 target/release/exo-controller --config "$dir/hw.toml" --log "$dir/hw.mcap" --duration 200 | tee "$dir/hw.out"
wait "$emulator" || true
cat "$dir/emu.out" | tail -1

t_sim=$(sed -n 's/.*time to V = [0-9.]*: \([0-9.]*\) s.*/\1/p' "$dir/sim.out")
t_hw=$(sed -n 's/.*time to V = [0-9.]*: \([0-9.]*\) s.*/\1/p' "$dir/hw.out")
python3 - "$t_sim" "$t_hw" "$stop" <<'PY'
import sys
sim, hw, stop = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
diff = 100.0 * (hw - sim) / sim
print(f"time to V = {stop}: simulated backend {sim:.2f} s, emulated devices {hw:.2f} s ({diff:+.2f} %)")
sys.exit(0 if abs(diff) <= 2.0 else 1)
PY
