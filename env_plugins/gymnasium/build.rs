//! Links libpython with an rpath to its folder (the `maple` binary that loads this plugin knows
//! nothing of Python, so the loader must find libpython by itself), and records the venv of the
//! interpreter it was built against (PYO3_PYTHON = VENV/bin/python) as the plugin's last-resort
//! venv, so a plugin built by scripts/setup_python.sh finds `.venv-python/` with no setting.

use std::path::Path;

fn main() {
    pyo3_build_config::add_libpython_rpath_link_args();
    println!("cargo:rerun-if-env-changed=PYO3_PYTHON");
    let venv = std::env::var("PYO3_PYTHON").ok().and_then(|python| {
        let dir = Path::new(&python).parent()?.parent()?.to_path_buf();
        dir.join("pyvenv.cfg").is_file().then_some(dir)
    });
    if let Some(dir) = venv {
        let dir = dir.canonicalize().unwrap_or(dir);
        println!("cargo:rustc-env=MAPLE_GYM_BUILD_VENV={}", dir.display());
    }
}
