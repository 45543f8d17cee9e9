//! The envs file: which Gymnasium envs the plugin offers and where each task parameter goes.
//!
//! Read once when the plugin loads, from `MAPLE_GYM_ENVS` or else the `envs.toml` compiled in,
//! and validated here, before Python is asked anything: every mistake a user can make in the
//! file is named with the env and the key (README.md documents the format).

use serde::Deserialize;
use std::collections::BTreeMap;

/// The env variable naming a user's envs file.
pub const ENVS_VAR: &str = "MAPLE_GYM_ENVS";

/// The envs file shipped with the plugin (`envs.toml` next to the crate).
pub const DEFAULT_ENVS: &str = include_str!("../envs.toml");

/// The longest step limit accepted (the ABI's field is a u32; a limit this long is a mistake).
const MAX_STEP_LIMIT: u32 = 10_000_000;

/// The whole file: a list of `[[env]]` tables.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvsFile {
    #[serde(default)]
    pub env: Vec<EnvEntry>,
}

/// One `[[env]]`: a Gymnasium id, offered to maple as `gym:<id>`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvEntry {
    /// The id `gymnasium.make` takes, `module:Id` included (the module is imported first).
    pub id: String,
    /// Shown by `maple envs list`; default: the id and the spaces.
    pub description: Option<String>,
    /// The step limit; default: the Gymnasium spec's `max_episode_steps`.
    pub max_episode_steps: Option<u32>,
    /// Fixed keyword arguments of `gymnasium.make` (numbers, strings, booleans).
    #[serde(default)]
    pub make_kwargs: BTreeMap<String, toml::Value>,
    /// The task parameters, in the order maple passes them.
    #[serde(default)]
    pub param: Vec<ParamEntry>,
    /// Attributes of `env.unwrapped` computed after the parameters are set, in order.
    #[serde(default)]
    pub derived: Vec<DerivedEntry>,
}

/// One task parameter, and where its value goes: exactly one of `kwarg` and `attribute`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamEntry {
    pub name: String,
    pub low: f64,
    pub high: f64,
    pub default: f64,
    pub unit: Option<String>,
    /// A keyword argument of `gymnasium.make` (the env's constructor).
    pub kwarg: Option<String>,
    /// An attribute of `env.unwrapped`, set after construction.
    pub attribute: Option<String>,
}

/// `env.unwrapped.<attribute> = eval(expr)`, with the env's attributes as names (and `math`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DerivedEntry {
    pub attribute: String,
    pub expr: String,
}

/// Where a parameter's value goes (validated form of `kwarg`/`attribute`).
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    Kwarg(String),
    Attribute(String),
}

impl ParamEntry {
    /// The target; only called after [`check`] accepted the entry.
    pub fn target(&self) -> Target {
        match (&self.kwarg, &self.attribute) {
            (Some(k), _) => Target::Kwarg(k.clone()),
            (None, Some(a)) => Target::Attribute(a.clone()),
            // check() refused a parameter with neither.
            (None, None) => unreachable!("checked: a parameter has a target"),
        }
    }
}

/// Where the envs file came from, for messages.
#[derive(Debug, Clone)]
pub enum Source {
    Default,
    File(String),
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Default => write!(f, "the plugin's default envs.toml"),
            Source::File(p) => write!(f, "{ENVS_VAR}={p}"),
        }
    }
}

/// Reads the envs file `MAPLE_GYM_ENVS` names, else the default one, and checks it.
pub fn load() -> Result<(Vec<EnvEntry>, Source), String> {
    match std::env::var_os(ENVS_VAR) {
        Some(path) if !path.is_empty() => {
            let shown = path.to_string_lossy().into_owned();
            let source = Source::File(shown.clone());
            let text = std::fs::read_to_string(&path)
                .map_err(|e| format!("{source}: cannot read the envs file: {e}"))?;
            Ok((parse(&text).map_err(|e| format!("{source}: {e}"))?, source))
        }
        _ => Ok((
            parse(DEFAULT_ENVS).map_err(|e| format!("{}: {e}", Source::Default))?,
            Source::Default,
        )),
    }
}

/// Parses and checks an envs file.
pub fn parse(text: &str) -> Result<Vec<EnvEntry>, String> {
    let file: EnvsFile = toml::from_str(text).map_err(|e| format!("not a valid envs file: {e}"))?;
    check(&file.env)?;
    Ok(file.env)
}

/// A Python identifier (what `setattr` and keyword arguments take in practice).
fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Every rule of the file that needs no Python.
pub fn check(envs: &[EnvEntry]) -> Result<(), String> {
    if envs.is_empty() {
        return Err("it declares no env: add an [[env]] table with an `id`".into());
    }
    let mut ids = std::collections::BTreeSet::new();
    for e in envs {
        if e.id.trim().is_empty() || e.id.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(format!("env id {:?} is empty or contains whitespace", e.id));
        }
        if !ids.insert(e.id.as_str()) {
            return Err(format!("env `{}` is declared twice", e.id));
        }
        let ctx = |m: String| format!("env `{}`: {m}", e.id);
        if let Some(n) = e.max_episode_steps
            && !(1..=MAX_STEP_LIMIT).contains(&n)
        {
            return Err(ctx(format!(
                "max_episode_steps = {n} is outside [1, {MAX_STEP_LIMIT}]"
            )));
        }
        for (k, v) in &e.make_kwargs {
            if !is_identifier(k) {
                return Err(ctx(format!(
                    "make_kwargs key `{k}` is not a Python identifier"
                )));
            }
            if !matches!(
                v,
                toml::Value::String(_)
                    | toml::Value::Integer(_)
                    | toml::Value::Float(_)
                    | toml::Value::Boolean(_)
            ) {
                return Err(ctx(format!(
                    "make_kwargs `{k}` = {v}: only numbers, strings and booleans are passed"
                )));
            }
        }
        let mut names = std::collections::BTreeSet::new();
        let mut kwargs = std::collections::BTreeSet::new();
        for p in &e.param {
            let ctx = |m: String| format!("env `{}`, task parameter `{}`: {m}", e.id, p.name);
            if !is_identifier(&p.name) {
                return Err(ctx("the name must be letters, digits and `_`".into()));
            }
            if !names.insert(p.name.as_str()) {
                return Err(ctx("declared twice".into()));
            }
            if !(p.low.is_finite() && p.high.is_finite() && p.default.is_finite()) {
                return Err(ctx("low, high and default must be finite numbers".into()));
            }
            if !(p.low <= p.default && p.default <= p.high) {
                return Err(ctx(format!(
                    "needs low <= default <= high, got low = {}, default = {}, high = {}",
                    p.low, p.default, p.high
                )));
            }
            if let Some(u) = &p.unit
                && (u.is_empty() || u.len() > 16 || u.chars().any(char::is_whitespace))
            {
                return Err(ctx(format!(
                    "unit {u:?} must be 1 to 16 bytes without whitespace (the ABI's rule)"
                )));
            }
            match (&p.kwarg, &p.attribute) {
                (Some(k), None) => {
                    if !is_identifier(k) {
                        return Err(ctx(format!("kwarg `{k}` is not a Python identifier")));
                    }
                    if e.make_kwargs.contains_key(k) || !kwargs.insert(k.as_str()) {
                        return Err(ctx(format!("kwarg `{k}` is given twice")));
                    }
                }
                (None, Some(a)) => {
                    if !is_identifier(a) {
                        return Err(ctx(format!("attribute `{a}` is not a Python identifier")));
                    }
                }
                _ => {
                    return Err(ctx(
                        "give exactly one of `kwarg` (an argument of gymnasium.make) and \
                         `attribute` (of env.unwrapped, set after construction)"
                            .into(),
                    ));
                }
            }
        }
        for d in &e.derived {
            if !is_identifier(&d.attribute) {
                return Err(ctx(format!(
                    "derived attribute `{}` is not a Python identifier",
                    d.attribute
                )));
            }
            if d.expr.trim().is_empty() {
                return Err(ctx(format!("derived `{}` has an empty expr", d.attribute)));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_file_is_valid() {
        let envs = parse(DEFAULT_ENVS).unwrap();
        let ids: Vec<&str> = envs.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["CartPole-v1", "Pendulum-v1", "Acrobot-v1"]);
        assert_eq!(
            envs[1].param[2].target(),
            Target::Kwarg("g".into()),
            "Pendulum's gravity is a constructor argument"
        );
    }

    #[test]
    fn mistakes_are_named() {
        let bad = |body: &str, needle: &str| {
            let e = parse(body).unwrap_err();
            assert!(e.contains(needle), "{e:?} should name {needle:?}");
        };
        bad("", "declares no env");
        bad(
            "[[env]]\nid = \"A-v0\"\n[[env]]\nid = \"A-v0\"",
            "declared twice",
        );
        bad("[[env]]\nid = \"A-v0\"\nlow = 1", "unknown field `low`");
        let param =
            |rest: &str| format!("[[env]]\nid = \"A-v0\"\n[[env.param]]\nname = \"x\"\n{rest}");
        bad(
            &param("low = 2.0\nhigh = 1.0\ndefault = 1.5\nattribute = \"x\""),
            "low <= default <= high",
        );
        bad(
            &param("low = 0.0\nhigh = 1.0\ndefault = 0.5"),
            "exactly one of",
        );
        bad(
            &param("low = 0.0\nhigh = 1.0\ndefault = 0.5\nkwarg = \"a\"\nattribute = \"b\""),
            "exactly one of",
        );
        bad(
            &param("low = 0.0\nhigh = nan\ndefault = 0.5\nattribute = \"x\""),
            "finite",
        );
        bad(
            &param("low = 0.0\nhigh = 1.0\ndefault = 0.5\nattribute = \"x\"\nunit = \"m s\""),
            "unit",
        );
    }
}
