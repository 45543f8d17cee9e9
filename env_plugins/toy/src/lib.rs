//! maple-env-toy (work in progress).
