//! The one place that knows every optimizer backend: names → constructors.

use anyhow::{Context, bail};
use maple_core::search::{Optimizer, SearchError};
use serde_json::Value;

/// Backend names accepted by `--optimizer`.
pub const NAMES: [&str; 3] = ["cmaes", "racos", "trpo"];

/// The default settings of a backend, as JSON (the seed is set per run).
fn defaults(name: &str) -> anyhow::Result<Value> {
    Ok(match name {
        "cmaes" => serde_json::to_value(maple_cmaes::CmaEsConfig::new(0))?,
        // For policies: 8 samples per iteration, evaluated in parallel, and the
        // zero (linear) policy among the initial samples.
        "racos" => serde_json::to_value(
            maple_racos::RacosConfig::new(0)
                .with_mode(maple_racos::RacosMode::Parallel { batch: 8 })?
                .with_initial_point(true),
        )?,
        "trpo" => serde_json::to_value(maple_trpo::TrpoConfig::default())?,
        other => bail!(
            "unknown optimizer `{other}`: expected one of {}",
            NAMES.join(", ")
        ),
    })
}

/// The defaults of `name` with the user's settings laid over them. Unknown
/// keys are errors naming the key, so a typo never goes unnoticed.
pub fn resolve_settings(name: &str, overlay: Option<&Value>) -> anyhow::Result<Value> {
    let mut settings = defaults(name)?;
    if let Some(Value::Object(user)) = overlay {
        let base = settings
            .as_object_mut()
            .context("optimizer defaults are an object")?;
        for (k, v) in user {
            if k == "seed" {
                bail!(
                    "[{name}] seed: the optimizer's seed derives from the run's seed; set `seed` at the top level"
                );
            }
            if !base.contains_key(k) {
                let known: Vec<&String> = base.keys().filter(|k| *k != "seed").collect();
                bail!("unknown {name} setting `{k}` (known: {known:?})");
            }
            base.insert(k.clone(), v.clone());
        }
    } else if overlay.is_some() {
        bail!("[{name}] settings must be a table");
    }
    // Validate now, not in the middle of a run.
    make(name, &settings, 0).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(settings)
}

fn with_seed(settings: &Value, seed: u64) -> Value {
    let mut s = settings.clone();
    if let Some(o) = s.as_object_mut()
        && o.contains_key("seed")
    {
        o.insert("seed".into(), Value::from(seed));
    }
    s
}

fn parse<T: serde::de::DeserializeOwned>(name: &'static str, v: Value) -> Result<T, SearchError> {
    serde_json::from_value(v).map_err(|e| SearchError::Config {
        optimizer: name,
        message: e.to_string(),
    })
}

/// Construct backend `name` with resolved `settings` and `seed`.
pub fn make(name: &str, settings: &Value, seed: u64) -> Result<Box<dyn Optimizer>, SearchError> {
    let s = with_seed(settings, seed);
    Ok(match name {
        "cmaes" => Box::new(maple_cmaes::CmaEs::new(parse("cmaes", s)?)?),
        "racos" => Box::new(maple_racos::Racos::new(parse("racos", s)?)?),
        "trpo" => Box::new(maple_trpo::Trpo::new(parse("trpo", s)?, seed)?),
        other => {
            return Err(SearchError::Other(format!(
                "unknown optimizer `{other}`: expected one of {}",
                NAMES.join(", ")
            )));
        }
    })
}
