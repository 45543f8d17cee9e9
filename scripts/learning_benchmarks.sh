#!/usr/bin/env bash
# The learning and cost figures of BENCHMARKS.md, rerun end to end.
# Usage: scripts/learning_benchmarks.sh [section...]   sections: df trpo stages (default: all)
# Needs: scripts/setup_mujoco.sh && cargo build --release --workspace
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
M=target/release/maple
OUT=${OUT:-runs/bench}
sections=${*:-df trpo stages}
for s in $sections; do
  case $s in
    df) # Issue 4: CMA-ES and RACOS, linear policy, single task, 3 seeds.
      for env in Swimmer-v5 HalfCheetah-v5; do
        $M bench learning --env "$env" --optimizers cmaes,racos --seeds 1,2,3 --env-steps 300000 \
          --out "$OUT/df-$env" --json > "$OUT/df-$env.json"
      done ;;
    trpo) # Issue 5: TRPO, 64x64 tanh MLP, 1M env steps, 3 seeds.
      for env in Swimmer-v5 HalfCheetah-v5 Walker2d-v5; do
        $M bench learning --env "$env" --optimizers trpo --seeds 1,2,3 --env-steps 1000000 \
          --out "$OUT/trpo-$env" --json > "$OUT/trpo-$env.json"
      done ;;
    stages) # Issue 6: stage costs of MAPLE-R on HalfCheetah-v5, N = 2, T = 3, m = 10, 20, 40.
      for m in 10 20 40; do
        rm -rf "$OUT/stages-m$m"
        $M train --env HalfCheetah-v5 --method maple-r --optimizer racos --train-tasks $m --depth 2 \
          --iterations 3 --seed 1 --out "$OUT/stages-m$m" --json > "$OUT/stages-m$m.json"
      done ;;
    *) echo "unknown section $s" >&2; exit 2 ;;
  esac
done
