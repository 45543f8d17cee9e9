//! The environment plugin ABI of maple, mirrored from `include/maple_env.h`.
//!
//! The header is the contract; this crate repeats its `#[repr(C)]` types for
//! Rust hosts and plugins, and a test (`tests/header_sync.rs`) compiles the
//! header with the system C compiler and checks that every size and field
//! offset agrees. This crate has no dependencies so that a plugin depends on
//! it alone.
//!
//! Rust plugins implement [`export::Plugin`] and call [`export_plugin!`],
//! which generates the entry symbol and `extern "C"` functions that catch
//! every panic, so none crosses the boundary.

use std::ffi::c_char;

pub mod export;
pub mod rng;

pub use rng::SplitMix64;

/// ABI major version: the host refuses a plugin whose major differs.
pub const ABI_MAJOR: u32 = 1;
/// ABI minor version: bumped when fields are appended.
pub const ABI_MINOR: u32 = 0;
/// Name of the one exported symbol, `const MapleEnvPlugin *maple_env_entry(void)`.
pub const ENTRY_SYMBOL: &str = "maple_env_entry";

/// Success.
pub const MAPLE_OK: i32 = 0;
/// An argument is invalid (count, bounds, NaN, options).
pub const MAPLE_ERR_INVALID_ARGUMENT: i32 = 1;
/// The simulation failed; reset before stepping again.
pub const MAPLE_ERR_SIMULATION: i32 = 2;
/// A bug in the plugin (a caught panic); destroy the instance.
pub const MAPLE_ERR_INTERNAL: i32 = 3;

/// `flags` bit: the MDP reached a terminal state.
pub const MAPLE_STEP_TERMINATED: u32 = 1;
/// `flags` bit: the episode was cut by a time limit.
pub const MAPLE_STEP_TRUNCATED: u32 = 2;

/// One task parameter (`MapleTaskParam`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct MapleTaskParam {
    pub name: *const c_char,
    pub low: f64,
    pub high: f64,
    pub default_value: f64,
}

/// One environment a plugin offers (`MapleEnvDesc`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct MapleEnvDesc {
    pub struct_size: u32,
    pub obs_dim: u32,
    pub act_dim: u32,
    pub n_task_params: u32,
    pub n_reward_terms: u32,
    pub max_episode_steps: u32,
    pub id: *const c_char,
    pub description: *const c_char,
    pub act_low: *const f64,
    pub act_high: *const f64,
    pub task_params: *const MapleTaskParam,
    pub reward_terms: *const *const c_char,
}

/// An env instance, opaque to the host (`MapleEnv`).
#[repr(C)]
pub struct MapleEnv {
    _private: [u8; 0],
}

/// `create(env_index, task_params, n_task_params, options, out, err, err_len)`.
pub type CreateFn = unsafe extern "C" fn(
    u32,
    *const f64,
    u32,
    *const c_char,
    *mut *mut MapleEnv,
    *mut c_char,
    usize,
) -> i32;
/// `reset(env, seed, obs)`.
pub type ResetFn = unsafe extern "C" fn(*mut MapleEnv, u64, *mut f64) -> i32;
/// `step(env, action, obs, reward, reward_terms, flags)`.
pub type StepFn =
    unsafe extern "C" fn(*mut MapleEnv, *const f64, *mut f64, *mut f64, *mut f64, *mut u32) -> i32;
/// `destroy(env)`.
pub type DestroyFn = unsafe extern "C" fn(*mut MapleEnv);
/// `last_error(env, buf, len) -> full length`.
pub type LastErrorFn = unsafe extern "C" fn(*const MapleEnv, *mut c_char, usize) -> usize;
/// `maple_env_entry()`.
pub type EntryFn = unsafe extern "C" fn() -> *const MapleEnvPlugin;

/// The table returned by the entry symbol (`MapleEnvPlugin`).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct MapleEnvPlugin {
    pub abi_major: u32,
    pub abi_minor: u32,
    pub table_size: u32,
    pub env_desc_size: u32,
    pub task_param_size: u32,
    pub n_envs: u32,
    pub name: *const c_char,
    pub version: *const c_char,
    pub envs: *const MapleEnvDesc,
    pub create: Option<CreateFn>,
    pub reset: Option<ResetFn>,
    pub step: Option<StepFn>,
    pub destroy: Option<DestroyFn>,
    pub last_error: Option<LastErrorFn>,
}

// SAFETY: the table and everything it points to are immutable statics of the
// plugin that live as long as the library stays loaded (the host never unloads).
unsafe impl Sync for MapleEnvPlugin {}
unsafe impl Send for MapleEnvPlugin {}
unsafe impl Sync for MapleEnvDesc {}
unsafe impl Send for MapleEnvDesc {}
unsafe impl Sync for MapleTaskParam {}
unsafe impl Send for MapleTaskParam {}

/// The path of the C header, for tests and build scripts.
pub fn header_path() -> &'static str {
    concat!(env!("CARGO_MANIFEST_DIR"), "/include/maple_env.h")
}
