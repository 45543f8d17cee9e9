//! maple-racos (work in progress).
