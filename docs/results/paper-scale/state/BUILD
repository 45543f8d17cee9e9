# The campaign's fixed build: every kept cell here was trained by it (scripts/paper_campaign.sh).
# A later session continues the campaign with the same bits: check out this commit in /work/main
# (the plugin's RUNPATH holds that path, so its checksum, which each cell's plugins.json records,
# depends on it), run scripts/setup_mujoco.sh and cargo build --release --workspace, check the two
# sums below, and copy maple, libmaple_env_mujoco.so and libmujoco.so* into a folder of their own.
commit 4bc7f69a4e2c95fdb733d14bf5655d69ce14f93e
03ac695b6cb2c90ff2391fd565cb2b6a096cda8c32c3cb701d1110369031c27e  maple
3fc4ee494f5e5c461aa47d1b9b406ccf9df766b1f719ff8781ef7bf10f918f89  libmaple_env_mujoco.so
rustc 1.95.0 (59807616e 2026-04-14)
#
# The task sweeps (steps hctasks, hctasks200) run on this build plus tasks_lstm.patch (beside this
# file: q3's task sweep trains the LSTM at each m, as main does from fda812e on; only
# cli/src/experiment/mod.rs changes, no training code, no plugin),
# built in the worktree /work/tasks-build (its sum depends on that path) into <the build's
# folder>/tasks-lstm/, with symlinks to the build's plugins (they resolve to the plugin the cells
# recorded). `scripts/campaign_build.sh [BIN]` (from session 16 on) makes both binaries on a new
# machine and checks every sum in this file.
# tasks-lstm/COMMIT: 4bc7f69a4e2c95fdb733d14bf5655d69ce14f93e + docs/results/paper-scale/state/tasks_lstm.patch
01b5839c3df616c19a1f2c9372a3588dc26ac50d7a81b6a1b7ec53259466f6ad  tasks-lstm/maple
