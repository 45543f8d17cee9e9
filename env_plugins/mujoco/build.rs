//! Finds libmujoco (installed by `scripts/setup_mujoco.sh`) and records its folder as rpath.
//!
//! Why: mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` (set to the repo's
//! `third_party/mujoco/lib` in `.cargo/config.toml`) but leaves run-time lookup to the
//! loader. The rpath makes the cdylib, the tests and the benches find it without
//! `LD_LIBRARY_PATH`. Link args of a build script apply to this package's own targets only,
//! so `cli/build.rs` includes the same `rpath.rs` for the `maple` binary.
include!("rpath.rs");
