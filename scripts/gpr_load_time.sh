#!/usr/bin/env bash
# Measures how long an exact GPR model file takes to load (its kernel matrix, factor and
# eigenbasis are rebuilt, O(n^3)) at n = 1000 and at the default cap MAX_TRAINING_POINTS, and the
# bundled model's load: the figures in the doc of exo_gpr::MAX_TRAINING_POINTS.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo test --release --locked -p exo-gpr --test model_file -- --ignored --nocapture load_time_at_the_point_cap
