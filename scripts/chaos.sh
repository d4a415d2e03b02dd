#!/usr/bin/env bash
# A long chaos run of the deployed controller on the simulated device (tests/chaos.rs): random
# fault schedules and commands, the safety properties checked on every tick. Bounded in time:
#   ./scripts/chaos.sh [SESSIONS] [SECONDS_PER_SESSION] [SEED]   (defaults 200, 30, a fresh seed)
# CI runs the short version (12 sessions of 12 s) with `cargo test`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
sessions="${1:-200}"
seconds="${2:-30}"
seed="${3:-$(date +%s)}"
echo "chaos: $sessions sessions of $seconds s, seed $seed (at most 2 h)"
EXO_CHAOS_SESSIONS="$sessions" EXO_CHAOS_SECONDS="$seconds" EXO_CHAOS_SEED="$seed" \
    timeout 7200 cargo test --release --locked --test chaos random_faults_and_commands -- --nocapture
