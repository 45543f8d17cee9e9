//! maple-trpo (work in progress).
