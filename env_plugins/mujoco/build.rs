//! Finds libmujoco (installed by `scripts/setup_mujoco.sh`) and records where the plugin looks
//! for it at run time.
//!
//! Why: mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` (set to the repo's
//! `third_party/mujoco/lib` in `.cargo/config.toml`) but leaves run-time lookup to the loader.
//! Two rpath entries, in this order: `$ORIGIN` (the plugin's own folder), so a release folder
//! holding `maple`, the plugins and `libmujoco.so*` can be copied anywhere and still runs; then
//! the build-tree folder, so the cdylib, the tests and the benches find it without
//! `LD_LIBRARY_PATH`. Link args of a build script apply to this package's own targets only: the
//! `maple` binary links no MuJoCo.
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
    // Passed to the linker as one argument, not through a shell: `$ORIGIN` stays literal.
    println!("cargo::rustc-link-arg=-Wl,-rpath,$ORIGIN");
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
}
