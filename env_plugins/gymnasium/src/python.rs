//! Starting the embedded interpreter inside `maple` and finding the venv's packages.
//!
//! `maple` is a process with no Python: the interpreter this plugin links is started here, once,
//! and it sees its own standard library but not the packages of a venv. So the venv is named
//! (`MAPLE_GYM_VENV`, else `VIRTUAL_ENV`, else the venv the plugin was built against) and its
//! `site-packages` is put at the front of `sys.path` (with `site.addsitedir`, so `.pth` files of
//! editable installs work). When the plugin is loaded into a running Python (maple's own
//! package, `maple.make(..., plugin=...)`), that process's `sys.path` is used as it is.

use pyo3::prelude::*;
use pyo3::types::{PyList, PyModule};
use std::ffi::CString;
use std::path::{Path, PathBuf};

/// The env variable naming the venv whose packages the plugin imports.
pub const VENV_VAR: &str = "MAPLE_GYM_VENV";

/// The venv of the interpreter the plugin was built against (build.rs), if any.
const BUILD_VENV: Option<&str> = option_env!("MAPLE_GYM_BUILD_VENV");

/// Whether the plugin started the interpreter (inside `maple`) rather than joining a running one.
/// Then no thread holds the GIL outside this plugin's own calls.
static OWNER: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Runs `f` attached to the interpreter, with the thread's Python thread state pinned when the
/// plugin owns the interpreter (inside `maple`; see [`pin_thread_state`]). In a running Python
/// (a guest) nothing is pinned: the calling thread may hold the GIL already.
///
/// Calls of several threads queue on the GIL itself. A plain mutex in front of it was tried and
/// measured slower at 2 threads (0.88× of 1 thread against 1.32× without), since the work
/// outside Python (the host's checks, the caller's own) no longer overlapped.
pub fn attach<R>(f: impl for<'py> FnOnce(Python<'py>) -> R) -> R {
    if OWNER.load(std::sync::atomic::Ordering::Acquire) {
        pin_thread_state();
    }
    Python::attach(f)
}

thread_local! {
    /// Whether this OS thread has its own Python thread state for good.
    static PINNED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Gives this thread a Python thread state that outlives the call. `Python::attach` on a thread
/// without one creates a thread state and deletes it again on every call (PyGILState_Ensure and
/// Release), which was most of the cost of a step on maple's worker threads; with one pinned,
/// attaching is a plain take of the GIL. The state is never freed: a thread that ends leaves
/// its few kilobytes behind (maple's worker pools live for a whole run), and the interpreter is
/// never finalised.
fn pin_thread_state() {
    if PINNED.with(|p| p.replace(true)) {
        return;
    }
    // SAFETY: the interpreter is initialised (OWNER is set after Python::initialize) and this
    // thread is not attached: the plugin owns the interpreter, so only its own calls take the
    // GIL, and none of them calls `attach` again from inside Python. Ensure takes the GIL
    // with a new thread state whose count stays 1; SaveThread releases the GIL and keeps the
    // state, which later PyGILState_Ensure calls on this thread find and reuse.
    unsafe {
        pyo3::ffi::PyGILState_Ensure();
        pyo3::ffi::PyEval_SaveThread();
    }
}

/// The Python side (src/adapter.py), compiled once.
const ADAPTER: &str = include_str!("adapter.py");

/// Which venv to use and who named it.
fn chosen_venv() -> Option<(PathBuf, String)> {
    for var in [VENV_VAR, "VIRTUAL_ENV"] {
        if let Some(v) = std::env::var_os(var).filter(|v| !v.is_empty()) {
            let shown = format!("{var}={}", v.to_string_lossy());
            return Some((PathBuf::from(v), shown));
        }
    }
    BUILD_VENV
        .map(PathBuf::from)
        .filter(|p| p.is_dir())
        .map(|p| {
            let shown = format!("the venv this plugin was built against ({})", p.display());
            (p, shown)
        })
}

/// The text of a Python exception, with where it was raised.
pub fn describe(py: Python<'_>, module: &Bound<'_, PyModule>, err: &PyErr) -> String {
    module
        .call_method1("describe_error", (err.value(py), err.traceback(py)))
        .and_then(|s| s.extract::<String>())
        .unwrap_or_else(|_| err.to_string())
}

/// Adds `venv`'s site-packages to the front of `sys.path`.
fn add_venv(py: Python<'_>, venv: &Path, shown: &str) -> Result<(), String> {
    let fail = |e: PyErr| format!("adding the packages of {shown}: {e}");
    let sys = py.import("sys").map_err(fail)?;
    let (major, minor): (u32, u32) = {
        let v = sys.getattr("version_info").map_err(fail)?;
        (
            v.getattr("major").and_then(|x| x.extract()).map_err(fail)?,
            v.getattr("minor").and_then(|x| x.extract()).map_err(fail)?,
        )
    };
    let base: String = sys
        .getattr("base_prefix")
        .and_then(|x| x.extract())
        .map_err(fail)?;
    let version = format!("python{major}.{minor}");
    let candidates =
        ["lib", "lib64"].map(|lib| venv.join(lib).join(&version).join("site-packages"));
    let Some(site_packages) = candidates.iter().find(|p| p.is_dir()) else {
        return Err(format!(
            "{shown} has no {} : it is not a venv of Python {major}.{minor}, the Python this plugin \
             embeds (from {base}). Set {VENV_VAR} to a venv made with that Python \
             (scripts/setup_python.sh makes .venv-python/), or rebuild the plugin with \
             PYO3_PYTHON naming your venv's python",
            candidates[0].display()
        ));
    };
    let path: Bound<'_, PyList> = sys
        .getattr("path")
        .and_then(|p| p.cast_into::<PyList>().map_err(PyErr::from))
        .map_err(fail)?;
    let before: Vec<String> = path.extract().map_err(fail)?;
    py.import("site")
        .and_then(|site| {
            site.call_method1("addsitedir", (site_packages.to_string_lossy().as_ref(),))
        })
        .map_err(fail)?;
    // addsitedir appends; the venv's packages must win over the base interpreter's.
    let after: Vec<String> = path.extract().map_err(fail)?;
    let added: Vec<&String> = after.iter().filter(|p| !before.contains(p)).collect();
    let reordered: Vec<&String> = added.iter().copied().chain(before.iter()).collect();
    sys.setattr("path", PyList::new(py, reordered).map_err(fail)?)
        .map_err(fail)?;
    Ok(())
}

/// Makes libpython's symbols global. `maple` loads this plugin with `RTLD_LOCAL`, so libpython,
/// loaded as its dependency, is local too; but Python's extension modules (numpy's, ...) do not
/// link libpython and expect its symbols to be global, as they are in a `python` process
/// (without this: `undefined symbol: PyObject_SelfIter` when numpy is imported). Reopening the
/// already loaded library with `RTLD_GLOBAL | RTLD_NOLOAD` promotes it without loading anything.
fn promote_libpython() -> Result<(), String> {
    // SAFETY: Dl_info is plain data (pointers and integers); all-zero is a valid value.
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    let probe = pyo3::ffi::Py_IsInitialized as *const libc::c_void;
    // SAFETY: dladdr only reads the loader's tables; `info` is a valid out pointer.
    if unsafe { libc::dladdr(probe, &mut info) } == 0 || info.dli_fname.is_null() {
        return Err("cannot locate the loaded libpython (dladdr failed)".into());
    }
    // SAFETY: dli_fname is a NUL-terminated path owned by the loader; RTLD_NOLOAD loads nothing
    // new, it only changes the flags of the library already mapped.
    let handle = unsafe {
        libc::dlopen(
            info.dli_fname,
            libc::RTLD_NOW | libc::RTLD_GLOBAL | libc::RTLD_NOLOAD,
        )
    };
    if handle.is_null() {
        // SAFETY: as above, a NUL-terminated string.
        let path = unsafe { std::ffi::CStr::from_ptr(info.dli_fname) };
        return Err(format!(
            "cannot make {} global (dlopen RTLD_NOLOAD failed)",
            path.to_string_lossy()
        ));
    }
    // The handle is kept: the library stays loaded for the life of the process anyway.
    Ok(())
}

/// Starts Python (or joins the running one), makes gymnasium importable and compiles the
/// adapter. Every failure is a sentence saying what to set.
pub fn start() -> Result<Py<PyModule>, String> {
    // SAFETY: a plain query of the interpreter's state, allowed before initialisation.
    let guest = unsafe { pyo3::ffi::Py_IsInitialized() } != 0;
    if !guest {
        promote_libpython()?;
        Python::initialize();
        OWNER.store(true, std::sync::atomic::Ordering::Release);
    }
    Python::attach(|py| {
        let venv = if guest { None } else { chosen_venv() };
        if let Some((dir, shown)) = &venv {
            add_venv(py, dir, shown)?;
        }
        if let Err(e) = py.import("gymnasium") {
            let searched = py
                .import("sys")
                .and_then(|s| s.getattr("path"))
                .map(|p| p.to_string())
                .unwrap_or_default();
            let hint = match (&venv, guest) {
                (_, true) => "install gymnasium into the Python that loads the plugin".to_string(),
                (Some((_, shown)), _) => format!(
                    "{shown} has no gymnasium: pip install gymnasium there, or set {VENV_VAR} to a venv that has it"
                ),
                (None, _) => format!(
                    "set {VENV_VAR} (or activate a venv: VIRTUAL_ENV) to a venv with gymnasium installed; scripts/setup_python.sh makes .venv-python/"
                ),
            };
            return Err(format!(
                "cannot import gymnasium ({e}); searched sys.path = {searched}. Fix: {hint}"
            ));
        }
        let code = CString::new(ADAPTER).map_err(|e| format!("adapter.py: {e}"))?;
        let module = PyModule::from_code(
            py,
            &code,
            c"maple_env_gymnasium/adapter.py",
            c"maple_env_gymnasium_adapter",
        )
        .map_err(|e| format!("loading the plugin's adapter.py: {e}"))?;
        Ok(module.unbind())
    })
}
