//! MuJoCo's log output, routed away from `MUJOCO_LOG.TXT`.
//!
//! Why: MuJoCo's default handler appends every warning to `MUJOCO_LOG.TXT` in the working
//! directory, and Gymnasium's `half_cheetah.xml` triggers a `settotalmass` deprecation
//! warning on every compile. The hook prints each distinct warning once to stderr and drops
//! that known deprecation (documented in the README).
use mujoco_rs::prelude::{MjLogMessage, MjtLogLevel, set_log_handler};
use std::collections::HashSet;
use std::sync::{Mutex, Once};

static INSTALL: Once = Once::new();
static SEEN: Mutex<Option<HashSet<String>>> = Mutex::new(None);

/// Install the hook; every path of this crate that touches MuJoCo calls this first.
pub(crate) fn ensure_installed() {
    INSTALL.call_once(|| {
        // SAFETY: `Once` runs this once; every MuJoCo call of this crate (model loading,
        // stepping) happens after `ensure_installed` returns, so no thread of ours uses MuJoCo
        // while the global handler is written. `handler` is thread-safe (a Mutex) and never
        // unwinds (catch_unwind).
        unsafe { set_log_handler(handler) };
    });
}

fn handler(message: &MjLogMessage) {
    let _ = std::panic::catch_unwind(|| {
        let text = match message.body() {
            Some(body) if !body.is_empty() => format!("{}: {}", message.subject(), body),
            _ => message.subject().to_string(),
        };
        if text.contains("settotalmass") {
            return;
        }
        let level = match message.level() {
            MjtLogLevel::mjLOG_ERROR => "error",
            MjtLogLevel::mjLOG_WARNING => "warning",
            _ => return,
        };
        if let Ok(mut seen) = SEEN.lock()
            && seen.get_or_insert_with(HashSet::new).insert(text.clone())
        {
            eprintln!("maple-env-mujoco: MuJoCo {level}: {text}");
        }
    });
}
