#!/usr/bin/env bash
# Make the paper-scale campaign's fixed build on a new machine (docs/results/paper-scale/state/BUILD):
# the release build of the commit BUILD names, in this checkout (the MuJoCo plugin's RUNPATH holds
# its path, so the plugin's checksum, which every kept cell recorded, depends on it), checked against
# BUILD's sums and copied into BIN; then the task sweeps' binary (the same commit plus
# state/tasks_lstm.patch, built in a worktree) into BIN/tasks-lstm/, also checked.
#
# Usage: scripts/campaign_build.sh [BIN]   (default /work/campaign-bin)
# Needs a clean work tree (it checks the commit out and returns to where it was). Prints the sums.
# Then: MAPLE_CAMPAIGN_BIN=BIN scripts/paper_campaign.sh [STEP...] (CAMPAIGN.md).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BIN=${1:-/work/campaign-bin}
STATE=$ROOT/docs/results/paper-scale/state
COMMIT=$(sed -n 's/^commit //p' "$STATE/BUILD")
# Paths the task binary was built at: its debug info holds them, and so does its checksum.
TASKS_SRC=/work/tasks-build
TASKS_TARGET=/work/tasks-target

[ -n "$COMMIT" ] || { echo "campaign_build: no 'commit' line in $STATE/BUILD" >&2; exit 1; }
if [ -n "$(git status --porcelain --untracked-files=no)" ]; then
  echo "campaign_build: the work tree has changes; commit or stash them first" >&2
  exit 1
fi
# BUILD's sums, read before the checkout (the fixed commit's BUILD predates them).
sums=$(mktemp)
trap 'rm -f "$sums" "$sums.patch"' EXIT
grep -E '^[0-9a-f]{64}  ' "$STATE/BUILD" > "$sums"
cp "$STATE/tasks_lstm.patch" "$sums.patch"
back=$(git symbolic-ref --short -q HEAD || git rev-parse HEAD)
# check NAME FILE: FILE has the sum BUILD records for NAME.
check() {
  local want; want=$(awk -v n="$1" '$2 == n { print $1 }' "$sums")
  [ -n "$want" ] && [ "$(sha256sum < "$2" | cut -d' ' -f1)" = "$want" ]
}

if check maple "$BIN/maple" 2>/dev/null && check libmaple_env_mujoco.so "$BIN/libmaple_env_mujoco.so" 2>/dev/null; then
  echo "campaign_build: $BIN already holds the fixed build"
else
  scripts/setup_mujoco.sh
  git checkout -q "$COMMIT"
  build_ok=0
  cargo build --release --workspace && build_ok=1
  git checkout -q "$back"
  [ $build_ok = 1 ] || { echo "campaign_build: cargo build of $COMMIT failed" >&2; exit 1; }
  for f in maple libmaple_env_mujoco.so; do
    check "$f" "target/release/$f" || {
      echo "campaign_build: target/release/$f differs from state/BUILD's sum: not the campaign's build (kept cells would be refused); nothing copied" >&2
      exit 1
    }
  done
  mkdir -p "$BIN/lib"
  cp target/release/maple target/release/libmaple_env_mujoco.so target/release/libmaple_env_toy.so "$BIN/"
  cp -a third_party/mujoco/lib/libmujoco.so* "$BIN/"
  cp -a third_party/mujoco/lib/libmujoco.so* "$BIN/lib/"
  echo "$COMMIT" > "$BIN/COMMIT"
fi

# The task sweeps' binary: maple only (the plugins are the build's, symlinked).
if check tasks-lstm/maple "$BIN/tasks-lstm/maple" 2>/dev/null; then
  echo "campaign_build: $BIN/tasks-lstm already holds the task sweeps' binary"
else
  [ -d "$TASKS_SRC" ] || git worktree add -q --detach "$TASKS_SRC" "$COMMIT"
  git -C "$TASKS_SRC" checkout -q --detach "$COMMIT"
  git -C "$TASKS_SRC" checkout -q -- .
  git -C "$TASKS_SRC" apply "$sums.patch"
  (cd "$TASKS_SRC" && CARGO_TARGET_DIR=$TASKS_TARGET cargo build --release -p maple-cli)
  check tasks-lstm/maple "$TASKS_TARGET/release/maple" || {
    echo "campaign_build: $TASKS_TARGET/release/maple differs from state/BUILD's sum; nothing copied" >&2
    exit 1
  }
  mkdir -p "$BIN/tasks-lstm"
  cp "$TASKS_TARGET/release/maple" "$BIN/tasks-lstm/"
  ln -sf ../libmaple_env_mujoco.so "$BIN/tasks-lstm/libmaple_env_mujoco.so"
  ln -sf ../libmaple_env_toy.so "$BIN/tasks-lstm/libmaple_env_toy.so"
  echo "$COMMIT + docs/results/paper-scale/state/tasks_lstm.patch" > "$BIN/tasks-lstm/COMMIT"
fi
(cd "$BIN" && sha256sum maple libmaple_env_mujoco.so tasks-lstm/maple)
echo "campaign_build: $BIN holds the campaign's build ($COMMIT), sums as in state/BUILD"
