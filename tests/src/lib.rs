//! maple-tests (work in progress).
