//! The rpath to libmujoco for the `maple` binary (it links maple-env-mujoco's rlib for `maple bench envs`).
//!
//! Why: mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` (set to the repo's
//! `third_party/mujoco/lib` in `.cargo/config.toml`) but leaves run-time lookup to the
//! loader. The rpath makes the cdylib, the tests and the benches find it without
//! `LD_LIBRARY_PATH`. Link args of a build script apply to this package's own targets only;
//! env_plugins/mujoco/build.rs does the same for the plugin.
include!("../env_plugins/mujoco/rpath.rs");
