//! maple-env-host (work in progress).
