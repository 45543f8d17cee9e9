//! Step-rate measurement helpers (used by `maple bench envs`).
