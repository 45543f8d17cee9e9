#!/usr/bin/env bash
# The paper-scale campaign (issue 22, docs/results/paper-scale/CAMPAIGN.md): every cell, in order,
# at low priority (nice 5), with one fixed build. Cells are run folders under $RUNS (not in the repository);
# each experiment's tables, CSVs and figures are copied to docs/results/paper-scale/<env>-<optimizer>/
# when its command finishes. Killed at any moment, a rerun resumes: finished cells are read back,
# an interrupted one continues from its checkpoint.
#
# Usage: scripts/paper_campaign.sh [STEP...]   (default: every step, in the order below)
#   MAPLE_CAMPAIGN_BIN  folder of the fixed build (maple, plugins, libmujoco) [target/release]
#   MAPLE_CAMPAIGN_RUNS where the cells go [runs/paper-scale]
#   MAPLE_CAMPAIGN_STATE where finished and interrupted cells are kept [docs/results/paper-scale/state]
#
# A machine's cells do not outlive it, so every finished cell is also kept, without what a rerun does
# not read back, under docs/results/paper-scale/state/<experiment>/ (committed): its checkpoint is
# dropped, and its snapshots are dropped once test_curve.json scores them (before that they are kept
# packed, snapshots.tar.xz, and unpacked on restore); its meta-policy stays (Q4 fine-tunes from it).
# Before a step runs, kept cells missing from $RUNS are restored, so `maple experiment` reads them back
# as finished instead of training them again. `scripts/paper_campaign.sh keep` keeps what is finished now.
# `scripts/paper_campaign.sh stop` ends a session's campaign: it kills the running cell (as kill -9 would:
# the cell resumes exactly from its checkpoint), keeps what is finished, and keeps the interrupted cell
# whole, packed (state/<experiment>/inflight/<cell>.tar.xz), so the next machine resumes it instead of
# training it from its start.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${MAPLE_CAMPAIGN_BIN:-target/release}
RUNS=${MAPLE_CAMPAIGN_RUNS:-runs/paper-scale}
DOCS=docs/results/paper-scale
CFG=$DOCS/campaign.toml
TEST="--test-tasks 20 --test-seed 1000"
mkdir -p "$RUNS"
log() { echo "$(date -u +%FT%TZ) $*" | tee -a "$RUNS/campaign.log"; }
STATE=${MAPLE_CAMPAIGN_STATE:-$DOCS/state}

# Keep every finished cell of $RUNS (summary.json written) in $STATE, with the experiment's marker.
keep() {
  local out name cell dst
  for out in "$RUNS"/*/; do
    name=$(basename "$out")
    [ -f "$out/.maple-output.json" ] || continue
    for cell in "$out"runs/*/; do
      # Q4's None cell is no run folder, only its fine-tunes: keep those (Q4 resumes from them).
      if [ ! -f "$cell/summary.json" ] && [ -f "$cell/finetune.json" ]; then
        mkdir -p "$STATE/$name/runs/$(basename "$cell")"
        cp "$cell/finetune.json" "$STATE/$name/runs/$(basename "$cell")/"
        continue
      fi
      [ -f "$cell/summary.json" ] || continue
      dst=$STATE/$name/runs/$(basename "$cell")
      mkdir -p "$dst"
      local ex=(--exclude=checkpoint.json --exclude=.lock --exclude='*.tmp')
      if [ -f "$cell/test_curve.json" ]; then
        # Scored: its snapshots are read no more (and are most of its size).
        ex+=(--exclude='snapshots/iter-*.json')
        rm -f "$dst/snapshots.tar.xz"
      elif [ -f "$cell/snapshots/index.csv" ]; then
        # Not scored yet (Q2 scores every cell's snapshots after the last cell trains): kept with
        # its snapshots packed (xz: 0.7-9.6 MB for a HalfCheetah cell against 2-60 MB), so that a
        # machine that dies before the scoring does not cost the cell's training again.
        ex+=(--exclude='snapshots/iter-*.json')
        if [ ! -f "$dst/snapshots.tar.xz" ]; then
          tar -C "$cell" -cf - snapshots | nice -n 19 xz -T2 -6 > "$dst/snapshots.tar.xz.tmp"
          mv "$dst/snapshots.tar.xz.tmp" "$dst/snapshots.tar.xz"
        fi
      fi
      tar -C "$cell" -cf - "${ex[@]}" . | tar -C "$dst" -xf -
      rm -f "$STATE/$name/inflight/$(basename "$cell").tar.xz"
    done
    [ -d "$STATE/$name" ] && cp "$out/.maple-output.json" "$STATE/$name/"
  done
  return 0
}

# Kill the campaign (the script, then the cell it runs), keep what is finished, and pack every
# interrupted cell (a checkpoint, no summary.json) whole but for its lock into
# state/<experiment>/inflight/ (a running cell's files would be packed mid-write, hence the kill).
stop() {
  local pid
  for pid in $(pgrep -f "paper_campaign.sh" | grep -vx "$$"); do kill -KILL "$pid" 2>/dev/null || true; done
  pkill -KILL -f "$BIN/(tasks-lstm/)?maple experiment" 2>/dev/null || true
  sleep 1
  keep
  pack
}

# Pack every interrupted cell of $RUNS (see stop); refused while a cell of this build runs.
pack() {
  if pgrep -f "$BIN/(tasks-lstm/)?maple experiment" > /dev/null; then
    echo "a cell of $BIN is running: stop the campaign first" >&2
    return 1
  fi
  local out name cell dst
  for out in "$RUNS"/*/; do
    name=$(basename "$out")
    for cell in "$out"runs/*/; do
      [ -f "$cell/checkpoint.json" ] && [ ! -f "$cell/summary.json" ] || continue
      cell=$(basename "$cell")
      dst=$STATE/$name/inflight/$cell.tar.xz
      mkdir -p "$STATE/$name/inflight"
      # The experiment's marker too: this may be the folder's first cell.
      [ -f "$out/.maple-output.json" ] && cp "$out/.maple-output.json" "$STATE/$name/"
      tar -C "$out/runs" -cf - --exclude=.lock --exclude='*.tmp' "$cell" | xz -T2 -6 > "$dst.tmp"
      mv "$dst.tmp" "$dst"
      log "kept interrupted cell $name/$cell ($(du -h "$dst" | cut -f1))"
    done
  done
  return 0
}

# Copy kept cells that $RUNS lacks back into it (a cell folder that exists is left as it is); an
# interrupted cell kept by `stop` is unpacked where no finished copy of it is kept.
restore() {
  local kept name cell
  for kept in "$STATE"/*/; do
    [ -d "$kept" ] || continue
    name=$(basename "$kept")
    mkdir -p "$RUNS/$name/runs"
    if [ ! -f "$RUNS/$name/.maple-output.json" ] && [ -f "$kept/.maple-output.json" ]; then
      cp "$kept/.maple-output.json" "$RUNS/$name/"
    fi
    for cell in "$kept"runs/*/; do
      [ -d "$cell" ] || continue
      local run=$RUNS/$name/runs/$(basename "$cell")
      [ -d "$run" ] && continue
      cp -a "$cell" "$RUNS/$name/runs/"
      # A cell kept before its snapshots were scored: unpack them where Q2 reads them.
      if [ -f "$run/snapshots.tar.xz" ]; then
        xz -dc "$run/snapshots.tar.xz" | tar -C "$run" -xf - && rm "$run/snapshots.tar.xz"
      fi
    done
    local pack
    for pack in "$kept"inflight/*.tar.xz; do
      [ -f "$pack" ] || continue
      cell=$(basename "$pack" .tar.xz)
      [ -d "$RUNS/$name/runs/$cell" ] || [ -d "$kept/runs/$cell" ] && continue
      xz -dc "$pack" | tar -C "$RUNS/$name/runs" -xf -
    done
  done
  return 0
}

# One experiment command into $RUNS/<env>-<opt>[$SUFFIX], then its results into docs. Cell names carry
# the method, optimizer, N, m and seed but not T, so a sweep at another T needs a folder of its own.
exp() {
  local q=$1 env=$2 opt=$3 seeds=$4; shift 4
  local name; name=$(echo "$env" | tr 'A-Z' 'a-z' | sed 's/-v5//')-$opt${SUFFIX:-}
  local out=$RUNS/$name
  log "start $q $env $opt seeds $seeds $* (build $(cat "$BIN/COMMIT" 2>/dev/null || git rev-parse HEAD))"
  local t0; t0=$(date +%s)
  # Q1 scores on the training tasks only: it takes no test tasks.
  local test=$TEST; [ "$q" = q1 ] && test=
  nice -n 5 "$BIN/maple" experiment "$q" --env "$env" --optimizers "$opt" --seeds "$seeds" \
      --preset paper --config "$CFG" $test --out "$out" "$@" > "$out.$q.stdout" 2>> "$RUNS/campaign.stderr" \
    || { log "FAILED $q $env $opt seeds $seeds (rc $?)"; return 1; }
  log "done $q $env $opt seeds $seeds in $(( $(date +%s) - t0 )) s"
  keep
  mkdir -p "$DOCS/$name"
  find "$out" -maxdepth 1 -type f \( -name '*.csv' -o -name '*.md' -o -name '*.json' -o -name '*.svg' -o -name '*.png' \) \
    -exec cp {} "$DOCS/$name/" \;
  # Each cell's wall time, env steps, K and machine, for the campaign file.
  for s in "$out"/runs/*/summary.json; do
    [ -f "$s" ] || continue
    python3 - "$s" "$(nproc)" "$(lscpu | sed -n 's/^Model name: *//p')" <<'PY' >> "$DOCS/$name/cells.tsv.new"
import json, sys, os
s = json.load(open(sys.argv[1]))
print("\t".join(str(x) for x in [os.path.basename(os.path.dirname(sys.argv[1])), s["method"], s["seed"], s["k"],
      round(s["wall_time"], 1), s["env_steps"], round(s["mean_train_return"], 2), sys.argv[2] + " x " + sys.argv[3]]))
PY
  done
  { echo -e "cell\tmethod\tseed\tK\twall_s\tenv_steps\tmean_train_return\tmachine"; sort -u "$DOCS/$name/cells.tsv.new"; } > "$DOCS/$name/cells.tsv"
  rm -f "$DOCS/$name/cells.tsv.new"
  claims
}

# Q1-Q4 on one env with TRPO: q2 trains the cells (Q1 reads them back), q3 adds NoGrouping-P/R,
# q4 fine-tunes every warm start on the 20 test tasks for FT iterations.
FT=50
env_step() {
  local env=$1 seeds=$2
  exp q2 "$env" trpo "$seeds" --snapshot-every 10 && exp q1 "$env" trpo "$seeds" \
    && exp q3 "$env" trpo "$seeds" --sweeps grouping \
    && exp q4 "$env" trpo "$seeds" --finetune-iterations $FT
}

# Our derivative-free variant: the same cells as Q1-Q3 with CMA-ES or RACOS (the paper's preset
# otherwise: m 40, N 2, T 100, the 64x64 MLP).
dfo_step() {
  local env=$1 opt=$2 seeds=$3
  exp q2 "$env" "$opt" "$seeds" --snapshot-every 10 && exp q1 "$env" "$opt" "$seeds" \
    && exp q3 "$env" "$opt" "$seeds" --sweeps grouping
}

# The claims table over every experiment folder copied to docs so far (`maple experiment report`,
# docs/REPORT.md): written after each experiment, so it is never older than the cells.
# Written into a new folder, then moved over the old one: the campaign's build refuses a report
# folder whose claims.json is over 64 KiB as "not an earlier report's" (fixed on main in session 15).
claims() {
  local dirs=("$DOCS"/*-*/)
  [ -d "${dirs[0]}" ] || return 0
  local tmp="$RUNS/claims.new"
  rm -rf "$tmp"
  if "$BIN/maple" experiment report "${dirs[@]}" --out "$tmp" > /dev/null 2>> "$RUNS/campaign.stderr"; then
    rm -rf "$DOCS/claims" && mv "$tmp" "$DOCS/claims"
  else
    log "claims table FAILED"
  fi
}

# The task sweeps' build: refused when it is missing (state/BUILD says how to make it).
tasks_bin() {
  [ -x "$BIN/tasks-lstm/maple" ] && return 0
  echo "no $BIN/tasks-lstm/maple: build the fixed build with state/tasks_lstm.patch (state/BUILD)" >&2
  return 1
}

step() {
  case $1 in
    claims) claims ;;
    hc1) env_step HalfCheetah-v5 1 ;;
    hc23) env_step HalfCheetah-v5 1,2,3 ;;
    sw1) env_step Swimmer-v5 1 ;;
    sw23) env_step Swimmer-v5 1,2,3 ;;
    wk1) env_step Walker2d-v5 1 ;;
    wk23) env_step Walker2d-v5 1,2,3 ;;
    # The paper's Figures 5-6: depth N and training tasks m on HalfCheetah (the base N 2, m 40
    # cells are read back from hc23), and the task sweep again at T = 200 in a folder of its own.
    # q3.csv holds the sweeps of the command that wrote it, so each step names the sweeps already
    # run too (their cells are read back): a depth-only q3 would drop the grouping rows.
    hcdepth) exp q3 HalfCheetah-v5 trpo 1,2,3 --sweeps grouping,depth --depths 1,2,4,8 ;;
    # The task sweeps run on the fixed build plus state/tasks_lstm.patch (q3's task sweep trains the
    # LSTM at each m too; nothing else changes: state/BUILD), in $BIN/tasks-lstm/.
    hctasks) tasks_bin && BIN=$BIN/tasks-lstm exp q3 HalfCheetah-v5 trpo 1,2,3 --sweeps grouping,depth,tasks --depths 1,2,4,8 --task-counts 5,10,20,40 ;;
    hctasks200) tasks_bin && BIN=$BIN/tasks-lstm SUFFIX=-t200 exp q3 HalfCheetah-v5 trpo 1,2,3 --sweeps tasks --task-counts 5,10,20,40 --iterations 200 ;;
    ant1) exp q2 Ant-v5 trpo 1 --snapshot-every 10 && exp q1 Ant-v5 trpo 1 ;;
    hum1) exp q2 Humanoid-v5 trpo 1 --snapshot-every 10 && exp q1 Humanoid-v5 trpo 1 ;;
    hst1) exp q2 HumanoidStandup-v5 trpo 1 --snapshot-every 10 && exp q1 HumanoidStandup-v5 trpo 1 ;;
    dfo-sw) dfo_step Swimmer-v5 cmaes 1 && dfo_step Swimmer-v5 racos 1 ;;
    dfo-hc) dfo_step HalfCheetah-v5 cmaes 1 && dfo_step HalfCheetah-v5 racos 1 ;;
    keep) keep ;;
    restore) ;;
    stop) stop ;;
    pack) pack ;;
    *) echo "unknown step $1" >&2; return 2 ;;
  esac
}

steps=("$@")
[ ${#steps[@]} -gt 0 ] || steps=(hc1 hc23 sw1 sw23 wk1 wk23 hcdepth hctasks hctasks200 ant1 hum1 hst1 dfo-sw dfo-hc)
restore
for s in "${steps[@]}"; do step "$s" || exit 1; done
log "campaign steps ${steps[*]} finished"
