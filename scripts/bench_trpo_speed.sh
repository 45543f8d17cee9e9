#!/usr/bin/env bash
# Side-by-side TRPO speed on HalfCheetah-v5: maple-trpo on 1 and 2 threads, then sb3-contrib
# (scripts/bench_sb3_trpo.py, its venv from `python3 scripts/bench_sb3_trpo.py --setup`),
# interleaved in one run so that the ratios see the same machine load. Wall and CPU seconds
# (user + sys, every thread) per run from /usr/bin/time; the update alone from the crate's timing
# test. Usage: scripts/bench_trpo_speed.sh [maple env steps, default 40000] [sb3 steps, default 20480]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-40000}
sb3_steps=${2:-20480}
out=${OUT:-runs/bench/trpo-speed}
mkdir -p "$out"
maple=target/release/maple
timed() { /usr/bin/time -f "%e %U %S" -o "$out/time.txt" "$@" > /dev/null 2>&1; read -r w u s < "$out/time.txt"; echo "$w $(echo "$u + $s" | bc)"; }
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
for t in 1 2; do
  rm -rf "$out/maple-t$t"
  read -r w c < <(timed "$maple" bench learning --env HalfCheetah-v5 --optimizers trpo --seeds 1 \
      --env-steps "$steps" --eval-episodes 1 --threads "$t" --out "$out/maple-t$t")
  echo "maple-trpo threads=$t steps=$steps wall_s=$w cpu_s=$c wall_per_1M=$(echo "$w * 1000000 / $steps" | bc) load=$(cut -d' ' -f1 /proc/loadavg)"
done
for t in 1 2; do
  RAYON_NUM_THREADS=$t cargo test -q --release -p maple-trpo --test trpo -- --ignored --nocapture --test-threads 1 2>&1 | grep "TRPO update"
done
if [ -x .venv-sb3/bin/python ]; then
  .venv-sb3/bin/python scripts/bench_sb3_trpo.py --steps "$sb3_steps" --json 2>/dev/null | tail -1
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
