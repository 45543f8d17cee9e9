//! maple-env-mujoco (work in progress).
