//! One Gymnasium env instance behind the ABI: the adapter object (src/adapter.py) and the calls
//! into it, each under the GIL.
//!
//! The GIL is why episodes of one process do not run in parallel through this plugin: maple
//! steps instances on many threads, and each call waits for the interpreter lock (README.md,
//! BENCHMARKS.md measure what it costs).

use crate::config::{EnvEntry, Target};
use maple_env_abi::export::{PluginEnv, PluginError, StepOut};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyModule};

/// What the plugin learnt of one env when it loaded.
pub struct Offered {
    pub entry: EnvEntry,
    pub max_episode_steps: u32,
    pub obs_dim: usize,
    /// maple's action bounds: a Box's own, or [-1, 1] for each score of a Discrete.
    pub act_low: Vec<f64>,
    pub act_high: Vec<f64>,
}

/// `gymnasium.make` keyword arguments of the envs file, as Python objects.
fn make_kwargs<'py>(py: Python<'py>, entry: &EnvEntry) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in &entry.make_kwargs {
        match v {
            toml::Value::String(s) => d.set_item(k, s)?,
            toml::Value::Integer(i) => d.set_item(k, i)?,
            toml::Value::Float(f) => d.set_item(k, f)?,
            toml::Value::Boolean(b) => d.set_item(k, b)?,
            // config::check refused every other kind.
            other => d.set_item(k, other.to_string())?,
        }
    }
    Ok(d)
}

/// Makes the adapter of `entry` in the task `values` (the parameters' order); `limit` is the
/// step limit passed to gymnasium.make (None: the spec's).
pub fn make_adapter<'py>(
    py: Python<'py>,
    module: &Bound<'py, PyModule>,
    entry: &EnvEntry,
    values: &[f64],
    limit: Option<u32>,
) -> Result<Bound<'py, PyAny>, String> {
    let params: Vec<(String, &str, String)> = entry
        .param
        .iter()
        .map(|p| match p.target() {
            Target::Kwarg(k) => (p.name.clone(), "kwarg", k),
            Target::Attribute(a) => (p.name.clone(), "attribute", a),
        })
        .collect();
    let derived: Vec<(String, String)> = entry
        .derived
        .iter()
        .map(|d| (d.attribute.clone(), d.expr.clone()))
        .collect();
    let describe = |e: PyErr| crate::python::describe(py, module, &e);
    let kwargs = make_kwargs(py, entry).map_err(describe)?;
    module
        .getattr("Adapter")
        .and_then(|cls| {
            cls.call1((
                entry.id.as_str(),
                kwargs,
                params,
                values.to_vec(),
                derived,
                limit,
            ))
        })
        .map_err(describe)
}

/// A live instance.
pub struct GymEnv {
    /// `gym:<id>`, for messages.
    id: String,
    module: Py<PyModule>,
    /// Taken (and closed) in Drop, under the GIL.
    adapter: Option<Py<PyAny>>,
}

impl GymEnv {
    pub fn new(
        module: &Py<PyModule>,
        offered: &Offered,
        task: &[f64],
    ) -> Result<Self, PluginError> {
        let id = format!("gym:{}", offered.entry.id);
        for (p, v) in offered.entry.param.iter().zip(task) {
            if !(v.is_finite() && p.low <= *v && *v <= p.high) {
                return Err(PluginError::invalid(format!(
                    "{id}: task parameter `{}` = {v} is outside [{}, {}]",
                    p.name, p.low, p.high
                )));
            }
        }
        crate::python::attach(|py| {
            let m = module.bind(py);
            let adapter =
                make_adapter(py, m, &offered.entry, task, Some(offered.max_episode_steps))
                    .map_err(|e| PluginError::invalid(format!("{id}: creating the env: {e}")))?;
            Ok(Self {
                id,
                module: module.clone_ref(py),
                adapter: Some(adapter.unbind()),
            })
        })
    }

    /// Calls `method` of the adapter; a Python exception becomes MAPLE_ERR_INTERNAL with its text.
    fn call<T>(
        &self,
        method: &str,
        args: impl for<'py> FnOnce(Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyTuple>>,
        read: impl for<'py> FnOnce(&Bound<'py, PyAny>) -> PyResult<T>,
    ) -> Result<T, PluginError> {
        let adapter = self
            .adapter
            .as_ref()
            .ok_or_else(|| PluginError::invalid(format!("{}: the instance was closed", self.id)))?;
        crate::python::attach(|py| {
            let out = args(py).and_then(|a| adapter.bind(py).call_method1(method, a));
            out.and_then(|o| read(&o)).map_err(|e| PluginError {
                code: maple_env_abi::MAPLE_ERR_INTERNAL,
                message: format!(
                    "{}: Python raised in {method}: {}",
                    self.id,
                    crate::python::describe(py, self.module.bind(py), &e)
                ),
            })
        })
    }
}

/// Copies `values` into `out`, which has the declared size.
fn write(id: &str, what: &str, values: &[f64], out: &mut [f64]) -> Result<(), PluginError> {
    if values.len() != out.len() {
        return Err(PluginError {
            code: maple_env_abi::MAPLE_ERR_INTERNAL,
            message: format!(
                "{id}: {what} returned {} observation values, the space declared {}",
                values.len(),
                out.len()
            ),
        });
    }
    out.copy_from_slice(values);
    Ok(())
}

impl PluginEnv for GymEnv {
    fn reset(&mut self, seed: u64, obs: &mut [f64]) -> Result<(), PluginError> {
        let values: Vec<f64> = self.call(
            "reset",
            |py| pyo3::types::PyTuple::new(py, [seed]),
            |o| o.extract(),
        )?;
        write(&self.id, "reset", &values, obs)
    }

    fn step(
        &mut self,
        action: &[f64],
        obs: &mut [f64],
        _reward_terms: &mut [f64],
    ) -> Result<StepOut, PluginError> {
        let (values, reward, terminated, truncated): (Vec<f64>, f64, bool, bool) = self.call(
            "step",
            |py| pyo3::types::PyTuple::new(py, [action.to_vec()]),
            |o| o.extract(),
        )?;
        write(&self.id, "step", &values, obs)?;
        Ok(StepOut {
            reward,
            terminated,
            truncated,
        })
    }
}

impl Drop for GymEnv {
    fn drop(&mut self) {
        if let Some(adapter) = self.adapter.take() {
            crate::python::attach(|py| {
                // An exception while closing is of no use to anyone: the instance is gone.
                let _ = adapter.bind(py).call_method0("close");
                drop(adapter);
            });
        }
    }
}
