//! The ABI crate is the SDK of plugin authors: it must build outside this repository, so its
//! manifest inherits nothing from the workspace, and a copy of its folder builds on its own.

use maple_tests::{repo_root, temp_dir};
use std::path::Path;
use std::process::Command;

/// Every key path of `v` that names `workspace` (`version.workspace = true`, `[lints] workspace`).
fn workspace_keys(v: &toml::Value, at: &str, out: &mut Vec<String>) {
    if let toml::Value::Table(t) = v {
        for (k, child) in t {
            let path = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            if k == "workspace" {
                out.push(path.clone());
            }
            workspace_keys(child, &path, out);
        }
    }
}

#[test]
fn the_abi_manifest_inherits_nothing_from_the_workspace() {
    let path = repo_root().join("env_plugins/abi/Cargo.toml");
    let text = std::fs::read_to_string(&path).expect("read the ABI manifest");
    let manifest: toml::Value = toml::from_str(&text).expect("the ABI manifest is TOML");
    let mut found = Vec::new();
    workspace_keys(&manifest, "", &mut found);
    assert!(
        found.is_empty(),
        "{} inherits from the workspace: {found:?}",
        path.display()
    );
    let package = &manifest["package"];
    for field in ["name", "version", "edition", "license", "description"] {
        assert!(
            package.get(field).is_some_and(toml::Value::is_str),
            "the ABI manifest lacks its own package.{field}"
        );
    }
    for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
        assert!(
            manifest.get(section).is_none(),
            "the ABI crate must not have [{section}]: a plugin depends on it alone"
        );
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create a folder of the copy");
    for entry in std::fs::read_dir(from).expect("read the ABI folder") {
        let entry = entry.expect("a folder entry");
        let (src, dst) = (entry.path(), to.join(entry.file_name()));
        if entry.file_type().expect("file type").is_dir() {
            copy_dir(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).expect("copy a file of the ABI crate");
        }
    }
}

#[test]
fn a_copy_of_the_abi_crate_builds_outside_the_workspace() {
    let tmp = temp_dir();
    let copy = tmp.path().join("maple-env-abi");
    copy_dir(&repo_root().join("env_plugins/abi"), &copy);
    assert!(
        !tmp.path()
            .ancestors()
            .any(|d| d.join("Cargo.toml").is_file()),
        "the temp folder must lie outside any cargo workspace"
    );
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // --offline: the crate has no dependencies, so no registry is needed.
    let out = Command::new(&cargo)
        .args(["build", "--offline", "--all-targets", "--quiet"])
        .current_dir(&copy)
        .env("CARGO_TARGET_DIR", tmp.path().join("target"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cargo}: {e}"));
    assert!(
        out.status.success(),
        "the copied ABI crate does not build on its own:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
