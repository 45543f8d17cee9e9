//! maple-optimizer-conformance (work in progress).
