#!/usr/bin/env bash
# The libFuzzer targets of fuzz/ (docs/RELIABILITY.md "Fuzzing"): builds them
# with cargo-fuzz on the nightly toolchain (address sanitizer, debug
# assertions), runs each for SECONDS in one process at low priority on its
# committed corpus, then minimises the corpus (`cargo fuzz cmin`) in place.
#
#   scripts/fuzz.sh TARGET|all SECONDS
#   targets: artifact checkpoint config task_options plugin_table
#
# Prints one line per target: "fuzz: TARGET, S s, N executions, C corpus
# files (B bytes), F findings"; the log is fuzz/logs/TARGET.log, a crashing
# input fuzz/artifacts/TARGET/crash-* (reproduce: cargo +nightly fuzz run -O
# TARGET FILE). Record the figures in docs/RELIABILITY.md ("Fuzzing").
# Not part of the test suite: CI runs the property tests instead.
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

cd "$root/fuzz"
nice -n 15 cargo +nightly fuzz build -O
mkdir -p logs
status=0
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t"
    log="logs/$t.log"
    # One process (no -jobs/-workers: the machine is shared); a 10 s input is a finding.
    if nice -n 15 cargo +nightly fuzz run -O "$t" "corpus/$t" -- \
        -max_total_time="$seconds" -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
        findings=0
    else
        findings=1
        status=1
    fi
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1)
    nice -n 15 cargo +nightly fuzz cmin -O "$t" "corpus/$t" >>"$log" 2>&1
    files=$(find "corpus/$t" -type f | wc -l)
    bytes=$(find "corpus/$t" -type f -printf '%s\n' | awk '{s += $1} END {print s + 0}')
    echo "fuzz: $t, $seconds s, ${execs:-?} executions, $files corpus files ($bytes bytes), $findings findings"
done
exit $status
