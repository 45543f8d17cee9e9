#!/usr/bin/env bash
# The libFuzzer targets of fuzz/ (docs/RELIABILITY.md "Fuzzing"): builds them
# with cargo-fuzz on the nightly toolchain (address sanitizer, debug
# assertions) and runs each for SECONDS in one process at low priority.
#
#   scripts/fuzz.sh TARGET|all SECONDS
#   targets: artifact checkpoint config task_options plugin_table
#
# Corpora: each run starts from fuzz/work/TARGET (git-ignored; made from the
# committed fuzz/corpus/TARGET the first time) and minimises it afterwards
# with `cargo fuzz cmin`. The committed corpus stays small: the real files it
# was seeded with (seed-*), plus what libFuzzer's merge (the step cmin runs)
# keeps of the work corpus's inputs under 1 KB for their edge coverage.
#
# Prints one line per target: "fuzz: TARGET, S s, N executions, C corpus
# files (B bytes), F findings" (the work corpus after cmin); the log is
# fuzz/logs/TARGET.log, a crashing input fuzz/artifacts/TARGET/crash-*
# (reproduce: cargo +nightly fuzz run -O TARGET FILE). Not part of the test
# suite: CI runs the property tests instead.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
all=(artifact checkpoint config task_options plugin_table)
if [[ $# -ne 2 || ! $2 =~ ^[0-9]+$ ]]; then
    echo "usage: scripts/fuzz.sh TARGET|all SECONDS (targets: ${all[*]})" >&2
    exit 2
fi
if [[ $1 == all ]]; then
    targets=("${all[@]}")
else
    [[ " ${all[*]} " == *" $1 "* ]] || { echo "unknown target $1 (targets: ${all[*]})" >&2; exit 2; }
    targets=("$1")
fi
seconds=$2

rustup toolchain list | grep -q '^nightly' || rustup toolchain install nightly --profile minimal
cargo fuzz --version >/dev/null 2>&1 || cargo install cargo-fuzz --version 0.13.2 --locked
bash "$root/scripts/setup_mujoco.sh"
# The fuzz binaries link the MuJoCo plugin's rlib, whose rpath is its own.
export LD_LIBRARY_PATH="$root/third_party/mujoco/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# cargo-fuzz builds into fuzz/target; a target dir set for the main workspace would mix toolchains.
unset CARGO_TARGET_DIR

cd "$root/fuzz"
nice -n 15 cargo +nightly fuzz build -O
mkdir -p logs
status=0
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "work/$t"
    if [[ -z $(ls -A "work/$t") ]]; then
        find "corpus/$t" -type f -exec cp {} "work/$t/" \;
    fi
    log="logs/$t.log"
    # One process (no -jobs/-workers: the machine is shared); a 10 s input is a finding.
    if nice -n 15 cargo +nightly fuzz run -O "$t" "work/$t" -- \
        -max_total_time="$seconds" -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
        findings=0
    else
        findings=$(find "artifacts/$t" -type f 2>/dev/null | wc -l)
        status=1
    fi
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
    nice -n 15 cargo +nightly fuzz cmin -O "$t" "work/$t" >>"$log" 2>&1
    files=$(find "work/$t" -type f | wc -l)
    bytes=$(find "work/$t" -type f -printf '%s\n' | awk '{s += $1} END {print s + 0}')
    echo "fuzz: $t, $seconds s, ${execs:-?} executions, $files corpus files ($bytes bytes), $findings findings"
    # The committed corpus: its files, plus the small inputs that add edges to them.
    small=$(mktemp -d)
    find "work/$t" -type f -size -1024c -exec cp {} "$small/" \;
    nice -n 15 cargo +nightly fuzz run -O "$t" "corpus/$t" "$small" -- \
        -merge=1 -use_counters=0 >>"$log" 2>&1
    rm -rf "$small"
done
exit $status
