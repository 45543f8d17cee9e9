//! maple-cmaes (work in progress).
