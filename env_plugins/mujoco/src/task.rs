//! Task parameters: which model attribute each one sets, their bounds, and the JSON override.
//!
//! Every env declares MAPLE.md's task distribution by default ([`EnvKind::default_task_params`]).
//! The `options` string of `create()` may replace it with a user-defined list, so a new
//! distribution needs a config file, not a recompile:
//!
//! ```json
//! {"task_params": [
//!   {"name": "bshin_upper", "attribute": "joint_range_upper", "target": "bshin",
//!    "low": 0.5, "high": 1.2, "unit": "rad"},
//!   {"name": "torso_mass", "attribute": "body_mass", "target": "torso", "low": 5, "high": 9}
//! ]}
//! ```
//!
//! Attributes: `joint_range_lower`, `joint_range_upper` (unit `deg` or `rad`, default the model
//! file's angle unit; slide joints take lengths and no unit), `body_mass` (kg),
//! `geom_friction` (the sliding coefficient), `dof_damping` (every dof of the joint named by
//! `target`). `default` is optional: without it, the model's own value clamped into
//! `[low, high]`. Bounds outside the physical range of their kind ([`physical`]: hinge limits
//! within ±180°, masses from 1 g to 10 t, ...) are refused when the options are read.

use crate::MujocoEnvError;
use crate::envs::EnvKind;
use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// The model attribute a task parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Attribute {
    /// Lower limit of a joint's range (the joint becomes `limited`).
    JointRangeLower,
    /// Upper limit of a joint's range (the joint becomes `limited`).
    JointRangeUpper,
    /// Mass of a body in kg (`mj_setConst` is rerun so derived constants follow).
    BodyMass,
    /// Sliding friction coefficient of a geom.
    GeomFriction,
    /// Damping of every dof of a joint.
    DofDamping,
}

/// The physical range of each kind of task parameter, in the parameter's own
/// unit: a value outside it has no physical meaning (or makes the simulation
/// meaningless), so bounds and defaults beyond it are refused when the
/// options are read. Why these numbers: a hinge turns at most half a turn
/// either way from its reference (±180°, ±π rad); a slide limit is a length
/// within the 100 m a locomotion model could use; masses from 1 g to 10 t
/// (MuJoCo's bodies weigh 0.1 to 40 kg); sliding friction from 0 (ice) to 10
/// (real materials stay below 2); damping from 0 to 10⁴ (the models use 0 to 6).
pub mod physical {
    /// Hinge joint limit, degrees.
    pub const HINGE_DEG: (f64, f64) = (-180.0, 180.0);
    /// Hinge joint limit, radians.
    pub const HINGE_RAD: (f64, f64) = (-std::f64::consts::PI, std::f64::consts::PI);
    /// Slide joint limit, metres.
    pub const SLIDE_M: (f64, f64) = (-100.0, 100.0);
    /// Body mass, kg.
    pub const MASS_KG: (f64, f64) = (1e-3, 1e4);
    /// Sliding friction coefficient.
    pub const FRICTION: (f64, f64) = (0.0, 10.0);
    /// Dof damping (N·m·s/rad or N·s/m).
    pub const DAMPING: (f64, f64) = (0.0, 1e4);
}

/// Refuse bounds `[low, high]` of parameter `name` outside `range` (`what` and
/// `unit` say which range, for the message).
fn within(
    name: &str,
    low: f64,
    high: f64,
    range: (f64, f64),
    what: &str,
) -> Result<(), MujocoEnvError> {
    if low < range.0 || high > range.1 {
        return Err(MujocoEnvError::InvalidOptions(format!(
            "task parameter {name:?}: bounds [{low}, {high}] leave the physical range of {what}, [{}, {}]",
            range.0, range.1
        )));
    }
    Ok(())
}

/// Angle unit of a joint-range parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// Radians (the compiled model's unit).
    Rad,
    /// Degrees.
    Deg,
}

/// One task parameter as declared (by default or in the options JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskParamSpec {
    /// Unique name, e.g. `bthigh_lower`.
    pub name: String,
    /// What it sets.
    pub attribute: Attribute,
    /// The joint, body or geom name in the model file.
    pub target: String,
    /// Lower bound of the uniform distribution.
    pub low: f64,
    /// Upper bound of the uniform distribution.
    pub high: f64,
    /// Value of the unmodified task; must lie in `[low, high]`. Default: the model's value, clamped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default: Option<f64>,
    /// Angle unit of a joint-range parameter on a hinge joint; default the model file's unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<Unit>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskOptions {
    task_params: Vec<TaskParamSpec>,
}

/// Where a resolved parameter writes in the compiled model.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Target {
    JointRange { joint: usize, side: usize },
    BodyMass { body: usize },
    GeomFriction { geom: usize },
    DofDamping { dofs: std::ops::Range<usize> },
}

/// A parameter checked against the model: its target id, bounds and unit factor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ResolvedParam {
    pub(crate) name: String,
    pub(crate) target: Target,
    pub(crate) low: f64,
    pub(crate) high: f64,
    pub(crate) default: f64,
    /// Multiply a parameter value by this to get the model's unit (π/180 for degrees).
    pub(crate) to_model: f64,
}

/// The task-parameter layout of an env: names, bounds and defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// Names in order.
    pub names: Vec<String>,
    /// Lower bounds.
    pub lows: Vec<f64>,
    /// Upper bounds.
    pub highs: Vec<f64>,
    /// Values of the unmodified task.
    pub defaults: Vec<f64>,
}

/// Parse the `options` string: `None` or an object with `task_params`.
pub(crate) fn parse_options(
    options: Option<&str>,
) -> Result<Option<Vec<TaskParamSpec>>, MujocoEnvError> {
    let Some(text) = options else { return Ok(None) };
    if text.trim().is_empty() {
        return Ok(None);
    }
    let parsed: TaskOptions = serde_json::from_str(text).map_err(|e| {
        MujocoEnvError::InvalidOptions(format!("options are not valid task-parameter JSON: {e}"))
    })?;
    Ok(Some(parsed.task_params))
}

fn model_id(
    model: &MjModel,
    kind: MjtObjBase,
    what: &str,
    name: &str,
) -> Result<usize, MujocoEnvError> {
    if name.contains('\0') {
        return Err(MujocoEnvError::InvalidOptions(format!(
            "{what} name {name:?} contains NUL"
        )));
    }
    model.name_to_id(kind, name).ok_or_else(|| {
        MujocoEnvError::InvalidOptions(format!("the model has no {what} named {name:?}"))
    })
}

/// Check `specs` against `model` and resolve names to ids.
pub(crate) fn resolve(
    env: EnvKind,
    model: &MjModel,
    specs: &[TaskParamSpec],
) -> Result<Vec<ResolvedParam>, MujocoEnvError> {
    let bad = |m: String| MujocoEnvError::InvalidOptions(m);
    let mut names = HashSet::new();
    let mut out = Vec::with_capacity(specs.len());
    for s in specs {
        if s.name.is_empty() || s.name.contains('\0') {
            return Err(bad(format!(
                "task parameter name {:?} is empty or contains NUL",
                s.name
            )));
        }
        if !names.insert(s.name.clone()) {
            return Err(bad(format!(
                "task parameter {:?} is declared twice",
                s.name
            )));
        }
        if !(s.low.is_finite() && s.high.is_finite() && s.low <= s.high) {
            return Err(bad(format!(
                "task parameter {:?}: bounds [{}, {}] must be finite with low <= high",
                s.name, s.low, s.high
            )));
        }
        let mut to_model = 1.0;
        let (target, model_value) = match s.attribute {
            Attribute::JointRangeLower | Attribute::JointRangeUpper => {
                let joint = model_id(model, MjtObjBase::mjOBJ_JOINT, "joint", &s.target)?;
                let jtype = model.jnt_type()[joint];
                let angular = jtype == MjtJoint::mjJNT_HINGE;
                if !(angular || jtype == MjtJoint::mjJNT_SLIDE) {
                    return Err(bad(format!(
                        "task parameter {:?}: joint {:?} is not a hinge or slide joint",
                        s.name, s.target
                    )));
                }
                let degrees = match (angular, s.unit) {
                    (true, Some(Unit::Deg)) => true,
                    (true, Some(Unit::Rad)) => false,
                    (true, None) => env.angle_in_degrees(),
                    (false, None) => false,
                    (false, Some(_)) => {
                        return Err(bad(format!(
                            "task parameter {:?}: slide joint {:?} takes a length, not an angle unit",
                            s.name, s.target
                        )));
                    }
                };
                if degrees {
                    to_model = std::f64::consts::PI / 180.0;
                }
                match (angular, degrees) {
                    (true, true) => within(
                        &s.name,
                        s.low,
                        s.high,
                        physical::HINGE_DEG,
                        "a hinge limit in degrees",
                    )?,
                    (true, false) => within(
                        &s.name,
                        s.low,
                        s.high,
                        physical::HINGE_RAD,
                        "a hinge limit in radians",
                    )?,
                    (false, _) => within(
                        &s.name,
                        s.low,
                        s.high,
                        physical::SLIDE_M,
                        "a slide limit in metres",
                    )?,
                }
                let side = usize::from(s.attribute == Attribute::JointRangeUpper);
                (
                    Target::JointRange { joint, side },
                    model.jnt_range()[joint][side] / to_model,
                )
            }
            other => {
                if s.unit.is_some() {
                    return Err(bad(format!(
                        "task parameter {:?}: `unit` applies to joint ranges only",
                        s.name
                    )));
                }
                match other {
                    Attribute::BodyMass => {
                        let body = model_id(model, MjtObjBase::mjOBJ_BODY, "body", &s.target)?;
                        within(
                            &s.name,
                            s.low,
                            s.high,
                            physical::MASS_KG,
                            "a body mass in kg",
                        )?;
                        (Target::BodyMass { body }, model.body_mass()[body])
                    }
                    Attribute::GeomFriction => {
                        let geom = model_id(model, MjtObjBase::mjOBJ_GEOM, "geom", &s.target)?;
                        within(
                            &s.name,
                            s.low,
                            s.high,
                            physical::FRICTION,
                            "a sliding friction coefficient",
                        )?;
                        (
                            Target::GeomFriction { geom },
                            model.geom_friction()[geom][0],
                        )
                    }
                    Attribute::DofDamping => {
                        let joint = model_id(model, MjtObjBase::mjOBJ_JOINT, "joint", &s.target)?;
                        within(&s.name, s.low, s.high, physical::DAMPING, "a dof damping")?;
                        let start = model.jnt_dofadr()[joint] as usize;
                        let n = match model.jnt_type()[joint] {
                            MjtJoint::mjJNT_FREE => 6,
                            MjtJoint::mjJNT_BALL => 3,
                            _ => 1,
                        };
                        (
                            Target::DofDamping {
                                dofs: start..start + n,
                            },
                            model.dof_damping()[start],
                        )
                    }
                    // The outer match arm took the joint ranges.
                    Attribute::JointRangeLower | Attribute::JointRangeUpper => unreachable!(),
                }
            }
        };
        let default = s
            .default
            .unwrap_or_else(|| model_value.clamp(s.low, s.high));
        if !(default.is_finite() && s.low <= default && default <= s.high) {
            return Err(bad(format!(
                "task parameter {:?}: default {} is outside [{}, {}]",
                s.name, default, s.low, s.high
            )));
        }
        out.push(ResolvedParam {
            name: s.name.clone(),
            target,
            low: s.low,
            high: s.high,
            default,
            to_model,
        });
    }
    Ok(out)
}

/// Check `values` against the resolved parameters and write them into `model`.
///
/// A value whose model-unit conversion equals the compiled value to 1e-12 (relative) leaves the
/// compiled number untouched, so the default task is bit-identical to Gymnasium's model.
/// Returns whether a body mass changed (then the caller reruns `mj_setConst`).
pub(crate) fn apply(
    env: EnvKind,
    model: &mut MjModel,
    params: &[ResolvedParam],
    values: &[f64],
) -> Result<bool, MujocoEnvError> {
    let bad = |m: String| MujocoEnvError::InvalidTaskParams(m);
    if values.len() != params.len() {
        return Err(bad(format!(
            "{} takes {} task parameters ({}), got {}",
            env.id(),
            params.len(),
            params
                .iter()
                .map(|p| p.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            values.len()
        )));
    }
    for (p, &v) in params.iter().zip(values) {
        if v.is_nan() || !(p.low <= v && v <= p.high) {
            return Err(bad(format!(
                "{}: task parameter {} = {} is outside [{}, {}]",
                env.id(),
                p.name,
                v,
                p.low,
                p.high
            )));
        }
    }
    let near = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300);
    let mut mass_changed = false;
    let mut touched_joints = Vec::new();
    for (p, &v) in params.iter().zip(values) {
        let x = v * p.to_model;
        match &p.target {
            Target::JointRange { joint, side } => {
                let cur = &mut model.jnt_range_mut()[*joint][*side];
                if !near(*cur, x) {
                    *cur = x;
                }
                model.jnt_limited_mut()[*joint] = true;
                touched_joints.push(*joint);
            }
            Target::BodyMass { body } => {
                let cur = &mut model.body_mass_mut()[*body];
                if !near(*cur, x) {
                    *cur = x;
                    mass_changed = true;
                }
            }
            Target::GeomFriction { geom } => {
                let cur = &mut model.geom_friction_mut()[*geom][0];
                if !near(*cur, x) {
                    *cur = x;
                }
            }
            Target::DofDamping { dofs } => {
                for d in dofs.clone() {
                    let cur = &mut model.dof_damping_mut()[d];
                    if !near(*cur, x) {
                        *cur = x;
                    }
                }
            }
        }
    }
    for j in touched_joints {
        let [lo, hi] = model.jnt_range()[j];
        if lo >= hi || lo.is_nan() || hi.is_nan() {
            let name = model.id_to_name(MjtObjBase::mjOBJ_JOINT, j).unwrap_or("?");
            return Err(bad(format!(
                "{}: joint {name}: the lower limit ({lo} rad) must be below the upper limit ({hi} rad)",
                env.id()
            )));
        }
    }
    Ok(mass_changed)
}

/// `(names, lows, highs, defaults)` of a task-parameter layout.
pub type SpecTuple = (Vec<String>, Vec<f64>, Vec<f64>, Vec<f64>);

/// The task-parameter spec of `env_id` under `options` (the host's spec override).
///
/// Why a pure function: the host needs the names, bounds and defaults of a user-defined
/// distribution before it creates an instance, to draw tasks from it. Fails on an unknown
/// env id or on options `create()` would refuse.
pub fn spec_for_options(env_id: &str, options: Option<&str>) -> Result<SpecTuple, String> {
    let s = task_spec(env_id, options).map_err(|e| e.to_string())?;
    Ok((s.names, s.lows, s.highs, s.defaults))
}

/// [`spec_for_options`] as a struct, with a typed error.
pub fn task_spec(env_id: &str, options: Option<&str>) -> Result<TaskSpec, MujocoEnvError> {
    let env =
        EnvKind::from_id(env_id).ok_or_else(|| MujocoEnvError::UnknownEnv(env_id.to_string()))?;
    let specs = parse_options(options)?.unwrap_or_else(|| env.default_task_params());
    let model = crate::env::base_model(env)?;
    let resolved = resolve(env, model, &specs)?;
    Ok(TaskSpec {
        names: resolved.iter().map(|p| p.name.clone()).collect(),
        lows: resolved.iter().map(|p| p.low).collect(),
        highs: resolved.iter().map(|p| p.high).collect(),
        defaults: resolved.iter().map(|p| p.default).collect(),
    })
}
