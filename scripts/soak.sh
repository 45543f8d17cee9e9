#!/usr/bin/env bash
# The long soak of issue 10: many short toy trainings, each killed at random
# moments with a random signal (SIGKILL, SIGTERM, SIGINT) and resumed until it
# finishes, every file compared byte for byte with the uninterrupted run
# (wall-time fields aside). The test suite runs the same test with 3 runs.
#
#   scripts/soak.sh [RUNS] [SEED]      (defaults: 100 runs, seed 1)
#
# Prints "soak: seed S, R runs, K kills, M mismatches, T s"; record the
# figures in docs/RELIABILITY.md ("Soak").
set -euo pipefail
cd "$(dirname "$0")/.."
runs="${1:-100}"
seed="${2:-1}"
cargo build -p maple-cli -p maple-env-toy -p maple-env-bad-plugin
MAPLE_SOAK_RUNS="$runs" MAPLE_SOAK_SEED="$seed" \
    cargo test -p maple-tests --test run_folders issue_10_soak -- --nocapture
