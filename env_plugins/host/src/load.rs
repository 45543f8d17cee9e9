//! Opening a plugin file and checking its table before anything else is called.
//!
//! Order matters: the entry symbol is the only function called before the
//! table is validated, and of the table only the three leading `u32`s
//! (`abi_major`, `abi_minor`, `table_size`) are read before the major version
//! and the table size are known to be ours. Every problem becomes a
//! [`HostError`] naming the file.

use crate::HostError;
use maple_core::env::{EnvSpec, TaskParamSpec};
use maple_env_abi::{
    ABI_MAJOR, CreateFn, DestroyFn, ENTRY_SYMBOL, EntryFn, LastErrorFn, MapleEnvDesc,
    MapleEnvPlugin, MapleTaskParam, ResetFn, StepFn,
};
use std::collections::HashSet;
use std::ffi::{CStr, c_char};
use std::path::{Path, PathBuf};

/// Largest dimension or count the host accepts; a bigger value is a corrupt table, not a real env.
const MAX_COUNT: u32 = 1 << 16;

/// The function pointers of a validated table (all non-null).
#[derive(Clone, Copy)]
pub(crate) struct PluginFns {
    pub(crate) create: CreateFn,
    pub(crate) reset: ResetFn,
    pub(crate) step: StepFn,
    pub(crate) destroy: DestroyFn,
    pub(crate) last_error: LastErrorFn,
}

/// A plugin whose table passed every check; its library stays loaded forever.
pub struct LoadedPlugin {
    path: PathBuf,
    canonical: PathBuf,
    name: String,
    version: String,
    abi_minor: u32,
    pub(crate) fns: PluginFns,
    envs: Vec<EnvSpec>,
}

impl std::fmt::Debug for LoadedPlugin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedPlugin")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("version", &self.version)
            .field("abi_minor", &self.abi_minor)
            .field("envs", &self.envs.iter().map(|e| &e.id).collect::<Vec<_>>())
            .finish()
    }
}

impl LoadedPlugin {
    /// The file it was loaded from (made absolute).
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// The canonical path, used to load a file only once.
    pub(crate) fn canonical(&self) -> &Path {
        &self.canonical
    }
    /// The plugin's declared name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The plugin's declared version string.
    pub fn version(&self) -> &str {
        &self.version
    }
    /// The ABI minor version it was built against (may exceed ours).
    pub fn abi_minor(&self) -> u32 {
        self.abi_minor
    }
    /// Its envs in table order (the index is the `env_index` of `create`).
    pub fn envs(&self) -> &[EnvSpec] {
        &self.envs
    }

    /// Opens `path`, checks the table and every env declaration, and copies
    /// them into owned [`EnvSpec`]s.
    ///
    /// Fails with a [`HostError`] naming the file when it is not a shared
    /// library, lacks the entry symbol, speaks another ABI major, or declares
    /// anything inconsistent (see the crate README for the list). The library
    /// is never unloaded, even on failure: its initialisers have run and
    /// unloading such code is what crashes hosts.
    pub fn load(path: &Path) -> Result<LoadedPlugin, HostError> {
        // dlopen searches the system library path for a bare file name: make it absolute.
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        let bad = |problem: String| HostError::Invalid {
            path: path.clone(),
            problem,
        };
        if !path.is_file() {
            return Err(bad(if path.exists() {
                "not a regular file".into()
            } else {
                "no such file".into()
            }));
        }
        let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
        // SAFETY: loading a library runs its initialisers with our rights. That
        // is the documented trust model: the user chose this file (or put it on
        // the plugin path), and the README says to load only trusted plugins.
        let lib = unsafe { libloading::Library::new(&path) }.map_err(|source| {
            HostError::NotALibrary {
                path: path.clone(),
                source,
            }
        })?;
        // SAFETY: the header fixes the symbol's type: `const MapleEnvPlugin *maple_env_entry(void)`.
        let entry = unsafe { lib.get::<EntryFn>(ENTRY_SYMBOL.as_bytes()) }
            .map(|symbol| *symbol)
            .map_err(|_| HostError::NoEntrySymbol {
                path: path.clone(),
                symbol: ENTRY_SYMBOL,
            });
        // Never unload (see above); `entry` and all table pointers stay valid.
        std::mem::forget(lib);
        let entry = entry?;
        // SAFETY: the entry takes no arguments and must return a static table or NULL.
        let table = unsafe { entry() };
        if table.is_null() {
            return Err(bad("maple_env_entry returned NULL".into()));
        }
        if !table.cast::<u32>().is_aligned() {
            return Err(bad("maple_env_entry returned a misaligned table".into()));
        }
        // SAFETY: every version of the ABI starts the table with three u32s
        // (abi_major, abi_minor, table_size); we read nothing else yet.
        let [major, minor, table_size] = unsafe { table.cast::<[u32; 3]>().read() };
        if major != ABI_MAJOR {
            return Err(HostError::AbiMajor {
                path,
                found: major,
                expected: ABI_MAJOR,
            });
        }
        let ours = size_of::<MapleEnvPlugin>();
        if (table_size as usize) < ours {
            return Err(bad(format!(
                "table_size {table_size} is smaller than sizeof(MapleEnvPlugin) = {ours} of ABI {ABI_MAJOR}.{minor}"
            )));
        }
        if !table.is_aligned() {
            return Err(bad("maple_env_entry returned a misaligned table".into()));
        }
        // SAFETY: major is ours and the plugin declares at least our table size,
        // so the whole struct is readable; later fields (minor > ours) are ignored.
        let t: MapleEnvPlugin = unsafe { table.read() };
        check_table(&t).map_err(bad)?;
        let fns = PluginFns {
            // The four `ok_or` cannot fail: check_table refused null pointers.
            create: t.create.ok_or_else(|| bad("create is NULL".into()))?,
            reset: t.reset.ok_or_else(|| bad("reset is NULL".into()))?,
            step: t.step.ok_or_else(|| bad("step is NULL".into()))?,
            destroy: t.destroy.ok_or_else(|| bad("destroy is NULL".into()))?,
            last_error: t
                .last_error
                .ok_or_else(|| bad("last_error is NULL".into()))?,
        };
        // SAFETY: name/version were checked non-null by check_table; the header
        // requires NUL-terminated static strings.
        let name = unsafe { read_str(t.name) }.map_err(|e| bad(format!("plugin name {e}")))?;
        // SAFETY: as above.
        let version =
            unsafe { read_str(t.version) }.map_err(|e| bad(format!("plugin version {e}")))?;
        let mut envs = Vec::with_capacity(t.n_envs as usize);
        let mut ids = HashSet::new();
        for i in 0..t.n_envs as usize {
            // SAFETY: envs is non-null with n_envs entries of our MapleEnvDesc size
            // (env_desc_size was checked equal to ours).
            let desc = unsafe { t.envs.add(i).read() };
            // SAFETY: desc comes from the plugin's static table, checked field by field.
            let spec = unsafe { read_desc(&desc) }.map_err(|e| bad(format!("env #{i}: {e}")))?;
            if !ids.insert(spec.id.clone()) {
                return Err(bad(format!("env id `{}` is declared twice", spec.id)));
            }
            envs.push(spec);
        }
        Ok(LoadedPlugin {
            path,
            canonical,
            name,
            version,
            abi_minor: minor,
            fns,
            envs,
        })
    }
}

/// Checks of the table itself (sizes, counts, non-null pointers).
fn check_table(t: &MapleEnvPlugin) -> Result<(), String> {
    let desc = size_of::<MapleEnvDesc>();
    if t.env_desc_size as usize != desc {
        return Err(format!(
            "env_desc_size {} differs from sizeof(MapleEnvDesc) = {desc}",
            t.env_desc_size
        ));
    }
    let param = size_of::<MapleTaskParam>();
    if t.task_param_size as usize != param {
        return Err(format!(
            "task_param_size {} differs from sizeof(MapleTaskParam) = {param}",
            t.task_param_size
        ));
    }
    if t.n_envs == 0 {
        return Err("declares no envs (n_envs = 0)".into());
    }
    if t.n_envs > MAX_COUNT {
        return Err(format!(
            "n_envs {} is implausible (limit {MAX_COUNT})",
            t.n_envs
        ));
    }
    let nulls = [
        ("envs", t.envs.is_null()),
        ("name", t.name.is_null()),
        ("version", t.version.is_null()),
        ("create", t.create.is_none()),
        ("reset", t.reset.is_none()),
        ("step", t.step.is_none()),
        ("destroy", t.destroy.is_none()),
        ("last_error", t.last_error.is_none()),
    ];
    if let Some((field, _)) = nulls.iter().find(|(_, null)| *null) {
        return Err(format!("table field `{field}` is NULL"));
    }
    if !t.envs.is_aligned() {
        return Err("envs pointer is misaligned".into());
    }
    Ok(())
}

/// Reads a NUL-terminated UTF-8 string.
///
/// # Safety
/// `p` is null or points to a NUL-terminated string that stays valid.
unsafe fn read_str(p: *const c_char) -> Result<String, String> {
    if p.is_null() {
        return Err("is NULL".into());
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(str::to_owned)
        .map_err(|_| format!("is not valid UTF-8 ({:?})", s.to_string_lossy()))
}

/// Reads `n` values of a plugin array, refusing null for `n > 0`.
///
/// # Safety
/// `p` is null or points to at least `n` readable, aligned values.
unsafe fn read_array<T: Copy>(p: *const T, n: u32, what: &str) -> Result<Vec<T>, String> {
    if n == 0 {
        return Ok(Vec::new());
    }
    if p.is_null() {
        return Err(format!("{what} is NULL but its count is {n}"));
    }
    if !p.is_aligned() {
        return Err(format!("{what} is misaligned"));
    }
    // SAFETY: non-null, aligned, with n values by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, n as usize) }.to_vec())
}

/// Checks one env declaration and copies it into an [`EnvSpec`].
///
/// # Safety
/// Every pointer in `d` is null or valid for the counts it declares.
unsafe fn read_desc(d: &MapleEnvDesc) -> Result<EnvSpec, String> {
    if d.struct_size as usize != size_of::<MapleEnvDesc>() {
        return Err(format!(
            "struct_size {} differs from env_desc_size {}",
            d.struct_size,
            size_of::<MapleEnvDesc>()
        ));
    }
    // SAFETY: forwarded contract.
    let id = unsafe { read_str(d.id) }.map_err(|e| format!("id {e}"))?;
    if id.is_empty() || id.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(format!("id {id:?} is empty or contains whitespace"));
    }
    let ctx = |e: String| format!("`{id}`: {e}");
    // SAFETY: forwarded contract.
    let description =
        unsafe { read_str(d.description) }.map_err(|e| ctx(format!("description {e}")))?;
    for (what, n) in [
        ("obs_dim", d.obs_dim),
        ("act_dim", d.act_dim),
        ("n_task_params", d.n_task_params),
        ("n_reward_terms", d.n_reward_terms),
    ] {
        if n > MAX_COUNT {
            return Err(ctx(format!(
                "{what} {n} is implausible (limit {MAX_COUNT})"
            )));
        }
    }
    if d.obs_dim == 0 {
        return Err(ctx("obs_dim is 0 (must be >= 1)".into()));
    }
    if d.act_dim == 0 {
        return Err(ctx("act_dim is 0 (must be >= 1)".into()));
    }
    if d.max_episode_steps == 0 {
        return Err(ctx("max_episode_steps is 0 (must be >= 1)".into()));
    }
    // SAFETY: forwarded contract (act_dim values each).
    let act_low = unsafe { read_array(d.act_low, d.act_dim, "act_low") }.map_err(ctx)?;
    // SAFETY: as above.
    let act_high = unsafe { read_array(d.act_high, d.act_dim, "act_high") }.map_err(ctx)?;
    for (i, (&lo, &hi)) in act_low.iter().zip(&act_high).enumerate() {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(ctx(format!(
                "action bounds [{lo}, {hi}] of dimension {i} are not finite with low < high"
            )));
        }
    }
    // SAFETY: forwarded contract (n_task_params entries).
    let raw_params =
        unsafe { read_array(d.task_params, d.n_task_params, "task_params") }.map_err(ctx)?;
    let mut task_params = Vec::with_capacity(raw_params.len());
    for (i, p) in raw_params.iter().enumerate() {
        // SAFETY: forwarded contract.
        let name = unsafe { read_str(p.name) }
            .map_err(|e| ctx(format!("task parameter #{i} name {e}")))?;
        if name.is_empty() || task_params.iter().any(|t: &TaskParamSpec| t.name == name) {
            return Err(ctx(format!(
                "task parameter name {name:?} is empty or repeated"
            )));
        }
        let (low, high, default_value) = (p.low, p.high, p.default_value);
        if !(low.is_finite()
            && high.is_finite()
            && default_value.is_finite()
            && low <= default_value
            && default_value <= high)
        {
            return Err(ctx(format!(
                "task parameter `{name}`: bounds [{low}, {high}] with default {default_value} are not finite with low <= default <= high"
            )));
        }
        task_params.push(TaskParamSpec {
            name,
            low,
            high,
            default_value,
        });
    }
    // SAFETY: forwarded contract (n_reward_terms entries).
    let raw_terms =
        unsafe { read_array(d.reward_terms, d.n_reward_terms, "reward_terms") }.map_err(ctx)?;
    let mut reward_terms = Vec::with_capacity(raw_terms.len());
    for (i, &p) in raw_terms.iter().enumerate() {
        // SAFETY: forwarded contract.
        let term = unsafe { read_str(p) }.map_err(|e| ctx(format!("reward term #{i} {e}")))?;
        reward_terms.push(term);
    }
    Ok(EnvSpec {
        id,
        description,
        obs_dim: d.obs_dim as usize,
        act_dim: d.act_dim as usize,
        act_low,
        act_high,
        task_params,
        reward_terms,
        max_episode_steps: d.max_episode_steps,
    })
}
