//! Helpers for the workspace integration tests (ripgrep's `tests/util.rs` idea):
//! find the real `maple` binary and plugin libraries built by
//! `cargo build --workspace`, run commands, and compile C plugins.
//!
//! Cargo builds no binary of another package for these tests, so the helpers
//! look next to the test executable (`target/<profile>/deps/..`) and panic
//! with the command to run when something is missing.
#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// What to run when the binary or a plugin is missing.
const BUILD_HINT: &str = "run `cargo build --workspace` first, with the same profile and CARGO_TARGET_DIR as the tests \
     (or at least `cargo build -p maple-cli -p maple-env-toy -p maple-env-bad-plugin`)";

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lives inside the repository")
        .to_path_buf()
}

/// `target/<profile>`: the directory holding `maple` and the plugin libraries.
///
/// The test executable is `target/<profile>/deps/<name>-<hash>`; walk up from
/// it until a directory contains the `maple` binary.
pub fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    let bin = format!("maple{}", std::env::consts::EXE_SUFFIX);
    exe.ancestors()
        .skip(1)
        .take(3)
        .find(|d| d.join(&bin).is_file())
        .map(Path::to_path_buf)
        .unwrap_or_else(|| {
            panic!(
                "the `maple` binary was not found in the directories above the test executable {}: {BUILD_HINT}",
                exe.display()
            )
        })
}

/// The `maple` binary built by cargo.
pub fn maple_bin() -> PathBuf {
    profile_dir().join(format!("maple{}", std::env::consts::EXE_SUFFIX))
}

/// The cdylib of crate library `lib_name` (e.g. `maple_env_toy`) next to the binary.
pub fn cdylib(lib_name: &str) -> PathBuf {
    let file = format!(
        "{}{lib_name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    let dir = profile_dir();
    [dir.join(&file), dir.join("deps").join(&file)]
        .into_iter()
        .find(|p| p.is_file())
        .unwrap_or_else(|| {
            panic!(
                "plugin library {file} not found in {}: {BUILD_HINT}",
                dir.display()
            )
        })
}

/// A `maple` command with a clean plugin environment (no `MAPLE_PLUGIN_PATH`).
pub fn maple(args: &[&str]) -> Command {
    let mut c = Command::new(maple_bin());
    c.args(args).env_remove("MAPLE_PLUGIN_PATH");
    c
}

/// Runs a command and returns its output, stdout and stderr as text.
pub fn run(mut cmd: Command) -> (Output, String, String) {
    let out = cmd.output().expect("the maple binary runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    (out, stdout, stderr)
}

/// Compiles the C file `src` (relative to the repository root) into the shared
/// library `dir/file_name` against the plugin header, with `-D` `defines`.
pub fn compile_c_plugin(src: &str, dir: &Path, file_name: &str, defines: &[&str]) -> PathBuf {
    let root = repo_root();
    let out = dir.join(file_name);
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let mut cmd = Command::new(&cc);
    cmd.args(["-O1", "-shared", "-fPIC", "-I"])
        .arg(root.join("env_plugins/abi/include"))
        .arg(root.join(src))
        .arg("-o")
        .arg(&out);
    for d in defines {
        cmd.arg(format!("-D{d}"));
    }
    cmd.arg("-lm");
    let res = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run the C compiler `{cc}` (set CC): {e}"));
    assert!(
        res.status.success(),
        "compiling {src} failed:\n{}",
        String::from_utf8_lossy(&res.stderr)
    );
    out
}

/// A fresh temporary directory, removed when dropped.
pub fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("maple-tests-")
        .tempdir()
        .expect("create a temp dir")
}
