//! maple-env-toy: small pure-Rust env plugin with conflicting tasks.
//!
//! Two envs, fast enough (well over thousands of episodes per second) for
//! unit tests of the method and for measuring the cost of the plugin ABI:
//!
//! - [`PointGoal`] (`PointGoal-v0`): a 2-D point steered towards a goal at
//!   distance 1 in direction `goal_angle`. Opposite goals conflict: a policy
//!   that is good on one is bad on the other, which is what MAPLE's grouping
//!   must discover.
//! - [`Pendulum`] (`Pendulum-v0`): Gymnasium's pendulum swing-up with the
//!   pole `length` and `mass` as task parameters, so the dynamics vary.
//!
//! Built as a cdylib (`libmaple_env_toy.so`, the plugin the host discovers)
//! and as an rlib, so benchmarks can call the very same types in-process
//! through [`maple_env_abi::export::PluginEnv`]. The crate depends on the ABI
//! crate alone, as every plugin must; its PRNG is a local SplitMix64.
#![forbid(unsafe_code)]

mod pendulum;
mod point_goal;
mod rng;

pub use pendulum::Pendulum;
pub use point_goal::PointGoal;
pub use rng::SplitMix64;

use maple_env_abi::export::{
    EnvDef, OptionDef, OptionType, OptionsFormat, Plugin, PluginEnv, PluginError,
};

/// Both toy envs take declared `key=value` options (ABI 1.1), so the host
/// validates them before `create`.
pub(crate) const OPTIONS_FORMAT: OptionsFormat = OptionsFormat::KeyValue;

/// The one option of the toy envs: `work` (see [`parse_options`]).
pub(crate) fn options() -> Vec<OptionDef> {
    vec![OptionDef {
        key: "work".into(),
        description: "iterations of dummy arithmetic per step (benchmarks); the MDP is unchanged"
            .into(),
        ty: OptionType::Int {
            low: 0,
            high: 1_000_000_000,
        },
    }]
}

/// The toy plugin: `PointGoal-v0` (index 0) and `Pendulum-v0` (index 1).
pub struct ToyPlugin;

impl Plugin for ToyPlugin {
    const NAME: &'static str = "maple-env-toy";
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");

    fn envs() -> Vec<EnvDef> {
        vec![PointGoal::def(), Pendulum::def()]
    }

    fn create(
        index: usize,
        task_params: &[f64],
        options: Option<&str>,
    ) -> Result<Box<dyn PluginEnv>, PluginError> {
        match index {
            0 => Ok(Box::new(PointGoal::new(task_params, options)?)),
            1 => Ok(Box::new(Pendulum::new(task_params, options)?)),
            _ => Err(PluginError::invalid(format!("no env with index {index}"))),
        }
    }
}

maple_env_abi::export_plugin!(ToyPlugin);

/// Parses the options string shared by the toy envs: `work=N` (or nothing).
///
/// `work=N` adds N iterations of dummy floating-point arithmetic to every
/// step without changing the MDP; it exists so the ABI benchmark can model a
/// "MuJoCo-sized" step (N = 4000 is about 20 µs on a 2020s x86 core).
/// Any other option is refused, as the header requires.
fn parse_options(id: &str, options: Option<&str>) -> Result<u32, PluginError> {
    let Some(options) = options else {
        return Ok(0);
    };
    let mut work = 0;
    for item in options.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match item.split_once('=') {
            Some(("work", n)) => {
                work = n.trim().parse().map_err(|_| {
                    PluginError::invalid(format!(
                        "{id}: option work={n}: not a non-negative integer"
                    ))
                })?
            }
            _ => {
                return Err(PluginError::invalid(format!(
                    "{id}: unknown option `{item}` (known: work=N)"
                )));
            }
        }
    }
    Ok(work)
}

/// `n` iterations of a dependent floating-point chain seeded by `x`; the
/// result is passed through `black_box` so the work cannot be optimised away.
#[inline(never)]
fn busy_work(x: f64, n: u32) -> f64 {
    let mut acc = x;
    for _ in 0..n {
        acc = std::hint::black_box(acc * 0.999_999_9 + 1e-9);
    }
    acc
}

/// Checks a task parameter against its declared bounds (the host checks too;
/// the in-process path has no host).
fn check_param(id: &str, name: &str, value: f64, low: f64, high: f64) -> Result<(), PluginError> {
    if value.is_finite() && value >= low && value <= high {
        Ok(())
    } else {
        Err(PluginError::invalid(format!(
            "{id}: task parameter `{name}` = {value} is outside [{low}, {high}]"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_parsed_or_refused() {
        assert_eq!(parse_options("X", None).unwrap(), 0);
        assert_eq!(parse_options("X", Some("work=12")).unwrap(), 12);
        assert!(parse_options("X", Some("speed=3")).is_err());
        assert!(parse_options("X", Some("work=-1")).is_err());
    }
}
