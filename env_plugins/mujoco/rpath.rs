// Shared by env_plugins/mujoco/build.rs and cli/build.rs (via `include!`): finds libmujoco
// (installed by scripts/setup_mujoco.sh) and records its folder as rpath of the package's targets.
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
