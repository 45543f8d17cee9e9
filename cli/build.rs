//! The rpath to libmujoco for the `maple` binary (it links maple-env-mujoco's rlib for `maple bench envs`).
//!
//! Why: mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` (set to the repo's
//! `third_party/mujoco/lib` in `.cargo/config.toml`) but leaves run-time lookup to the
//! loader. The rpath makes the cdylib, the tests and the benches find it without
//! `LD_LIBRARY_PATH`. Link args of a build script apply to this package's own targets only;
//! env_plugins/mujoco/build.rs does the same for the plugin.
use std::path::PathBuf;

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(PathBuf::from) else {
        panic!(
            "MUJOCO_DYNAMIC_LINK_DIR is not set: build from the maple repository (its \
             .cargo/config.toml sets it) after running scripts/setup_mujoco.sh"
        );
    };
    let lib = dir.join("libmujoco.so");
    println!("cargo::rerun-if-changed={}", lib.display());
    if !lib.is_file() {
        panic!(
            "MuJoCo is not installed: {} is missing. Run scripts/setup_mujoco.sh from the \
             repository root, then build again.",
            lib.display()
        );
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
