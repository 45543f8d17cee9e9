//! Opening a plugin file and checking its table before anything else is called.
//!
//! Order matters: the entry symbol is the only function called before the
//! table is validated, and of the table only the three leading `u32`s
//! (`abi_major`, `abi_minor`, `table_size`) are read before the major version
//! and the table size are known to be ours. Every problem becomes a
//! [`HostError`] naming the file.

use crate::HostError;
use crate::info::{
    EnvInfo, ObsRange, OptionDecl, OptionKind, OptionsFormat, RenderInfo, valid_key,
};
use maple_core::env::{EnvSpec, TaskParamSpec};
use maple_env_abi::{
    ABI_MAJOR, CreateFn, DestroyFn, ENTRY_SYMBOL, EntryFn, GetStateFn, LastErrorFn, MAPLE_OK,
    MAPLE_OPTION_BOOL, MAPLE_OPTION_INT, MAPLE_OPTION_REAL, MAPLE_OPTION_STRING,
    MAPLE_OPTIONS_KEY_VALUE, MAPLE_OPTIONS_NONE, MAPLE_OPTIONS_OPAQUE, MAPLE_TASK_PARAM_NAME_LEN,
    MAX_RENDER_SIDE, MapleEnvDesc, MapleEnvInfo, MapleEnvPlugin, MapleObsRange, MapleOptionDecl,
    MapleRenderInfo, MapleTaskParam, MapleTaskParamReport, RenderFn, ReportTaskParamsFn, ResetFn,
    SetStateFn, StepFn, table_size_of_minor,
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
    /// ABI 1.1, optional (both or neither).
    pub(crate) state: Option<(GetStateFn, SetStateFn)>,
    /// ABI 1.2, optional.
    pub(crate) render: Option<RenderFn>,
    /// ABI 1.3, optional.
    pub(crate) report: Option<ReportTaskParamsFn>,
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
    infos: Vec<EnvInfo>,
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
    /// The ABI 1.1 declarations of its envs, parallel to [`LoadedPlugin::envs`]
    /// ([`EnvInfo::abi_1_0`] for a 1.0 plugin).
    pub fn infos(&self) -> &[EnvInfo] {
        &self.infos
    }
    /// True when the plugin reports what opaque options define (ABI 1.3
    /// `report_task_params`): see [`LoadedPlugin::report_task_params`].
    pub fn reports_task_params(&self) -> bool {
        self.fns.report.is_some()
    }

    /// The task parameters that instances of env `index` made with `options`
    /// take, as the plugin reports them (ABI 1.3), checked like the static
    /// table: `Ok(None)` when the plugin has no `report_task_params`.
    ///
    /// Fails with [`HostError::Options`] (the plugin's message) when the plugin
    /// refuses the options, and with [`HostError::Invalid`] naming the file,
    /// the env and the problem when the report breaks the header's rules: an
    /// empty, unterminated, non-UTF-8 or repeated name, bounds or default not
    /// finite with `low <= default <= high`, or a count that changes between
    /// the two calls or exceeds the host's limit (65536).
    pub fn report_task_params(
        &self,
        index: usize,
        options: Option<&std::ffi::CStr>,
    ) -> Result<Option<Vec<TaskParamSpec>>, HostError> {
        let Some(report) = self.fns.report else {
            return Ok(None);
        };
        let id = &self.envs[index].id;
        let bad = |problem: String| HostError::Invalid {
            path: self.path.clone(),
            problem: format!("env `{id}`: report_task_params: {problem}"),
        };
        let options_ptr = options.map_or(std::ptr::null(), std::ffi::CStr::as_ptr);
        let mut buf = vec![MapleTaskParamReport::ZERO; 64];
        let mut first = None;
        loop {
            let mut n = u32::MAX;
            let mut err = [0 as c_char; 1024];
            // SAFETY: the table was validated at load; `options_ptr` is NULL or
            // NUL-terminated, `buf` holds `buf.len()` entries, `n` and `err` are writable.
            let rc = unsafe {
                report(
                    index as u32,
                    options_ptr,
                    buf.as_mut_ptr(),
                    buf.len() as u32,
                    &mut n,
                    err.as_mut_ptr(),
                    err.len(),
                )
            };
            if rc != MAPLE_OK {
                // Guard against a plugin that forgot the terminating NUL.
                err[err.len() - 1] = 0;
                // SAFETY: NUL-terminated (forced above), on our stack.
                let msg = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy();
                return Err(HostError::Options {
                    id: id.clone(),
                    problem: format!(
                        "the plugin {} refuses them (code {rc}): {msg}",
                        self.path.display()
                    ),
                });
            }
            if n > MAX_COUNT {
                return Err(bad(format!(
                    "reports {n} task parameters (limit {MAX_COUNT}; was *n_params written?)"
                )));
            }
            if let Some(before) = first
                && before != n
            {
                return Err(bad(format!(
                    "reported {before} task parameters, then {n} for the same options"
                )));
            }
            if n as usize <= buf.len() {
                buf.truncate(n as usize);
                break;
            }
            first = Some(n);
            buf = vec![MapleTaskParamReport::ZERO; n as usize];
        }
        let mut out: Vec<TaskParamSpec> = Vec::with_capacity(buf.len());
        for (i, p) in buf.iter().enumerate() {
            let bytes: Vec<u8> = p.name.iter().map(|&c| c as u8).collect();
            let Some(end) = bytes.iter().position(|&b| b == 0) else {
                return Err(bad(format!(
                    "the name of task parameter #{i} is not NUL-terminated within {MAPLE_TASK_PARAM_NAME_LEN} bytes"
                )));
            };
            let name = std::str::from_utf8(&bytes[..end])
                .map_err(|_| bad(format!("the name of task parameter #{i} is not UTF-8")))?
                .to_owned();
            let spec = TaskParamSpec {
                name,
                low: p.low,
                high: p.high,
                default_value: p.default_value,
            };
            let spec =
                check_task_param(spec, &out, &format!("task parameter #{i}: name")).map_err(bad)?;
            out.push(spec);
        }
        Ok(Some(out))
    }

    /// The ABI version the host reads the table as: `1.0` … `1.3`.
    pub fn abi(&self) -> String {
        format!(
            "{ABI_MAJOR}.{}",
            self.abi_minor.min(maple_env_abi::ABI_MINOR)
        )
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
        // dlopen says "No such file or directory" for a library of another
        // architecture: read the ELF header first and name both.
        if let Some(problem) = foreign_elf(&path) {
            return Err(bad(problem));
        }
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
        // SAFETY: the library stays loaded forever, so the table and every
        // pointer in it stay valid; the header makes them valid for their counts.
        unsafe { Self::from_table(&path, &canonical, table) }
    }

    /// Checks a plugin table already in memory and copies its declarations:
    /// every check [`LoadedPlugin::load`] makes after calling the entry
    /// symbol, and nothing else (`load` is the file and the symbol, then this).
    /// `path` and `canonical` name the plugin in errors and in the registry.
    ///
    /// Why apart from `load`: the checks are then reachable without a shared
    /// library, so the fuzz target `plugin_table` (fuzz/) can feed them
    /// tables whose every field comes from its input, and tests can check a
    /// table of a plugin linked into the test binary.
    ///
    /// # Safety
    /// `table` is null, or points to readable memory of at least 12 bytes and
    /// of `table_size` bytes when `abi_major` is ours; every pointer in it is
    /// null or valid for reads of the count it declares, strings are
    /// NUL-terminated (no host can check this), and all of it stays valid and
    /// unchanged while the returned plugin lives. Counts beyond the host's
    /// limits are refused before their arrays are read, so their pointers
    /// need not be valid for them.
    pub unsafe fn from_table(
        path: &Path,
        canonical: &Path,
        table: *const MapleEnvPlugin,
    ) -> Result<LoadedPlugin, HostError> {
        let path = path.to_path_buf();
        let canonical = canonical.to_path_buf();
        let bad = |problem: String| HostError::Invalid {
            path: path.clone(),
            problem,
        };
        if table.is_null() {
            return Err(bad("maple_env_entry returned NULL".into()));
        }
        if !table.cast::<u32>().is_aligned() {
            return Err(bad("maple_env_entry returned a misaligned table".into()));
        }
        // SAFETY: every version of the ABI starts the table with three u32s
        // (abi_major, abi_minor, table_size); we read nothing else yet (the
        // caller's contract makes them readable).
        let [major, minor, table_size] = unsafe { table.cast::<[u32; 3]>().read() };
        if major != ABI_MAJOR {
            return Err(HostError::AbiMajor {
                path,
                found: major,
                expected: ABI_MAJOR,
            });
        }
        // A 1.0 table ends where the 1.1 fields start, a 1.1 table where the
        // 1.2 fields start; a table must hold every field of its minor (of
        // ours, when it declares a newer one).
        let full = size_of::<MapleEnvPlugin>();
        let needed = table_size_of_minor(minor);
        if (table_size as usize) < needed {
            return Err(bad(format!(
                "table_size {table_size} is smaller than sizeof(MapleEnvPlugin) = {needed} of ABI {ABI_MAJOR}.{}",
                minor.min(maple_env_abi::ABI_MINOR)
            )));
        }
        if !table.is_aligned() {
            return Err(bad("maple_env_entry returned a misaligned table".into()));
        }
        // Copy the part of the table the plugin declares and we know into a
        // zeroed struct: the fields of later minors stay zero (NULL, None).
        // SAFETY: all-zero bytes are a valid MapleEnvPlugin (integers, raw
        // pointers and Option<fn> whose None is the null pointer).
        let mut t: MapleEnvPlugin = unsafe { std::mem::zeroed() };
        let n = needed;
        debug_assert!(n <= full);
        // SAFETY: major is ours and table_size >= n, so n bytes are readable;
        // the destination is a local of `full >= n` bytes.
        unsafe { std::ptr::copy_nonoverlapping(table.cast::<u8>(), (&raw mut t).cast::<u8>(), n) };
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
            state: match (t.get_state, t.set_state) {
                (Some(g), Some(s)) => Some((g, s)),
                (None, None) => None,
                _ => {
                    return Err(bad(
                        "get_state and set_state must both be set or both be NULL".into(),
                    ));
                }
            },
            render: t.render,
            report: t.report_task_params,
        };
        if !t.env_info.is_null() {
            check_info_sizes(&t).map_err(bad)?;
        }
        if !t.render_info.is_null() {
            check_render_size(&t).map_err(bad)?;
        }
        if t.report_task_params.is_some() {
            let ours = size_of::<MapleTaskParamReport>();
            if t.task_report_size as usize != ours {
                return Err(bad(format!(
                    "task_report_size {} differs from the host's {ours}",
                    t.task_report_size
                )));
            }
        }
        // SAFETY: name/version were checked non-null by check_table; the header
        // requires NUL-terminated static strings.
        let name = unsafe { read_str(t.name) }.map_err(|e| bad(format!("plugin name {e}")))?;
        // SAFETY: as above.
        let version =
            unsafe { read_str(t.version) }.map_err(|e| bad(format!("plugin version {e}")))?;
        let mut envs = Vec::with_capacity(t.n_envs as usize);
        let mut infos = Vec::with_capacity(t.n_envs as usize);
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
            let info = if t.env_info.is_null() {
                EnvInfo::abi_1_0(spec.task_params.len())
            } else {
                // SAFETY: env_info is non-null with n_envs entries of our
                // MapleEnvInfo size (checked by check_info_sizes).
                let raw = unsafe { t.env_info.add(i).read() };
                // SAFETY: raw comes from the plugin's static table.
                unsafe { read_info(&raw, &spec) }
                    .map_err(|e| bad(format!("env `{}`: {e}", spec.id)))?
            };
            let mut info = info;
            if !t.render_info.is_null() {
                // SAFETY: render_info is non-null with n_envs entries of our
                // MapleRenderInfo size (checked by check_render_size).
                let raw = unsafe { t.render_info.add(i).read() };
                // SAFETY: raw comes from the plugin's static table.
                info.render = unsafe { read_render(&raw) }
                    .map_err(|e| bad(format!("env `{}`: {e}", spec.id)))?;
            }
            if info.render.is_some() && fns.render.is_none() {
                return Err(bad(format!(
                    "env `{}` declares cameras but render is NULL",
                    spec.id
                )));
            }
            if info.state_dim > 0 && fns.state.is_none() {
                return Err(bad(format!(
                    "env `{}` declares state_dim {} but get_state/set_state are NULL",
                    spec.id, info.state_dim
                )));
            }
            envs.push(spec);
            infos.push(info);
        }
        Ok(LoadedPlugin {
            path,
            canonical,
            name,
            version,
            abi_minor: minor,
            fns,
            envs,
            infos,
        })
    }
}

/// The name of an ELF `e_machine` value, as `file(1)` writes the common ones.
fn elf_machine_name(machine: u16) -> String {
    match machine {
        3 => "x86 (i386)".into(),
        8 => "mips".into(),
        20 => "powerpc".into(),
        21 => "powerpc64".into(),
        22 => "s390x".into(),
        40 => "arm".into(),
        62 => "x86-64".into(),
        183 => "aarch64".into(),
        243 => "riscv".into(),
        258 => "loongarch".into(),
        other => format!("ELF machine {other}"),
    }
}

/// The `e_machine` and ELF class (1: 32-bit, 2: 64-bit) of this build.
fn host_elf() -> Option<(u16, u8)> {
    let class = if cfg!(target_pointer_width = "64") {
        2
    } else {
        1
    };
    let machine = match std::env::consts::ARCH {
        "x86" => 3,
        "x86_64" => 62,
        "arm" => 40,
        "aarch64" => 183,
        "powerpc" => 20,
        "powerpc64" => 21,
        "s390x" => 22,
        "mips" | "mips64" => 8,
        "riscv64" | "riscv32" => 243,
        "loongarch64" => 258,
        _ => return None,
    };
    Some((machine, class))
}

/// Why the ELF file `path` cannot be loaded by this build (another
/// architecture or word size), or `None` (not ELF, unreadable, or ours).
pub(crate) fn foreign_elf(path: &Path) -> Option<String> {
    use std::io::Read;
    let mut head = [0u8; 20];
    std::fs::File::open(path).ok()?.read_exact(&mut head).ok()?;
    if head[..4] != *b"\x7fELF" {
        return None;
    }
    let (class, data) = (head[4], head[5]);
    let machine = match data {
        1 => u16::from_le_bytes([head[18], head[19]]),
        2 => u16::from_be_bytes([head[18], head[19]]),
        _ => return Some(format!("ELF header has an unknown byte order ({data})")),
    };
    let (ours, our_class) = host_elf()?;
    let bits = |c: u8| if c == 1 { "32-bit" } else { "64-bit" };
    if machine != ours {
        Some(format!(
            "built for {}, this is {}: rebuild the plugin for this machine",
            elf_machine_name(machine),
            elf_machine_name(ours)
        ))
    } else if class != our_class {
        Some(format!(
            "built as a {} library, this maple is {}: rebuild the plugin for this machine",
            bits(class),
            bits(our_class)
        ))
    } else {
        None
    }
}

/// The sizes of the 1.1 nested structs must equal ours (arrays are strided by them).
fn check_info_sizes(t: &MapleEnvPlugin) -> Result<(), String> {
    for (what, declared, ours) in [
        ("env_info_size", t.env_info_size, size_of::<MapleEnvInfo>()),
        (
            "obs_range_size",
            t.obs_range_size,
            size_of::<MapleObsRange>(),
        ),
        (
            "option_decl_size",
            t.option_decl_size,
            size_of::<MapleOptionDecl>(),
        ),
    ] {
        if declared as usize != ours {
            return Err(format!("{what} {declared} differs from the host's {ours}"));
        }
    }
    if !t.env_info.is_aligned() {
        return Err("env_info pointer is misaligned".into());
    }
    Ok(())
}

/// The size of the 1.2 render declaration must equal ours (its array is strided by it).
fn check_render_size(t: &MapleEnvPlugin) -> Result<(), String> {
    let ours = size_of::<MapleRenderInfo>();
    if t.render_info_size as usize != ours {
        return Err(format!(
            "render_info_size {} differs from the host's {ours}",
            t.render_info_size
        ));
    }
    if !t.render_info.is_aligned() {
        return Err("render_info pointer is misaligned".into());
    }
    Ok(())
}

/// Checks one env's 1.2 render declaration and copies it (`None`: `n_cameras` is 0).
///
/// # Safety
/// Every pointer in `r` is null or valid for the counts it declares.
unsafe fn read_render(r: &MapleRenderInfo) -> Result<Option<RenderInfo>, String> {
    if r.struct_size as usize != size_of::<MapleRenderInfo>() {
        return Err(format!(
            "render_info struct_size {} differs from {}",
            r.struct_size,
            size_of::<MapleRenderInfo>()
        ));
    }
    if r.n_cameras == 0 {
        return Ok(None);
    }
    if r.n_cameras > 64 {
        return Err(format!(
            "n_cameras {} is implausible (limit 64)",
            r.n_cameras
        ));
    }
    let max = (r.max_width, r.max_height);
    let default = (r.default_width, r.default_height);
    if !(1..=MAX_RENDER_SIDE).contains(&max.0) || !(1..=MAX_RENDER_SIDE).contains(&max.1) {
        return Err(format!(
            "render max size {}x{} is outside 1..={MAX_RENDER_SIDE} on a side",
            max.0, max.1
        ));
    }
    if default.0 == 0 || default.1 == 0 || default.0 > max.0 || default.1 > max.1 {
        return Err(format!(
            "render default size {}x{} is not within 1x1 ..= {}x{}",
            default.0, default.1, max.0, max.1
        ));
    }
    // SAFETY: forwarded contract (n_cameras entries).
    let raw = unsafe { read_array(r.cameras, r.n_cameras, "cameras") }?;
    let mut cameras: Vec<String> = Vec::with_capacity(raw.len());
    for (i, &p) in raw.iter().enumerate() {
        // SAFETY: forwarded contract.
        let name = unsafe { read_str(p) }.map_err(|e| format!("camera #{i} name {e}"))?;
        if name.is_empty()
            || name.chars().any(|c| c.is_whitespace() || c.is_control())
            || cameras.contains(&name)
        {
            return Err(format!(
                "camera name {name:?} is empty, repeated or contains whitespace"
            ));
        }
        cameras.push(name);
    }
    Ok(Some(RenderInfo {
        cameras,
        default_size: default,
        max_size: max,
    }))
}

/// Checks one env's 1.1 declaration against its spec and copies it.
///
/// # Safety
/// Every pointer in `r` is null or valid for the counts it declares.
unsafe fn read_info(r: &MapleEnvInfo, spec: &EnvSpec) -> Result<EnvInfo, String> {
    if r.struct_size as usize != size_of::<MapleEnvInfo>() {
        return Err(format!(
            "env_info struct_size {} differs from {}",
            r.struct_size,
            size_of::<MapleEnvInfo>()
        ));
    }
    for (what, n) in [
        ("state_dim", r.state_dim),
        ("n_obs_ranges", r.n_obs_ranges),
        ("n_options", r.n_options),
    ] {
        if n > MAX_COUNT {
            return Err(format!("{what} {n} is implausible (limit {MAX_COUNT})"));
        }
    }
    // SAFETY: forwarded contract (n_obs_ranges entries).
    let raw_ranges = unsafe { read_array(r.obs_ranges, r.n_obs_ranges, "obs_ranges") }?;
    let mut obs_layout: Vec<ObsRange> = Vec::with_capacity(raw_ranges.len());
    for (i, o) in raw_ranges.iter().enumerate() {
        // SAFETY: forwarded contract.
        let name = unsafe { read_str(o.name) }.map_err(|e| format!("obs range #{i} name {e}"))?;
        let (start, len) = (o.start as usize, o.len as usize);
        if name.is_empty() || obs_layout.iter().any(|r| r.name == name) {
            return Err(format!("obs range name {name:?} is empty or repeated"));
        }
        if len == 0 || start + len > spec.obs_dim {
            return Err(format!(
                "obs range `{name}` [{start}, {}) is empty or exceeds obs_dim {}",
                start + len,
                spec.obs_dim
            ));
        }
        if let Some(other) = obs_layout
            .iter()
            .find(|r| start < r.start + r.len && r.start < start + len)
        {
            return Err(format!("obs ranges `{name}` and `{}` overlap", other.name));
        }
        obs_layout.push(ObsRange { name, start, len });
    }
    let n_params = spec.task_params.len();
    let mut task_param_units = vec![None; n_params];
    if !r.task_param_units.is_null() && n_params > 0 {
        // SAFETY: forwarded contract (n_task_params entries when non-null).
        let raw = unsafe { read_array(r.task_param_units, n_params as u32, "task_param_units") }?;
        for (i, &p) in raw.iter().enumerate() {
            if p.is_null() {
                continue;
            }
            // SAFETY: forwarded contract.
            let unit = unsafe { read_str(p) }
                .map_err(|e| format!("unit of `{}` {e}", spec.task_params[i].name))?;
            if unit.len() > 16 || unit.chars().any(|c| c.is_whitespace() || c.is_control()) {
                return Err(format!(
                    "unit {unit:?} of `{}` is longer than 16 bytes or contains whitespace",
                    spec.task_params[i].name
                ));
            }
            if !unit.is_empty() {
                task_param_units[i] = Some(unit);
            }
        }
    }
    let options_format = match r.options_format {
        MAPLE_OPTIONS_NONE => OptionsFormat::None,
        MAPLE_OPTIONS_OPAQUE => OptionsFormat::Opaque,
        MAPLE_OPTIONS_KEY_VALUE => OptionsFormat::KeyValue,
        other => {
            return Err(format!(
                "options_format {other} is not a MAPLE_OPTIONS_* value"
            ));
        }
    };
    if r.n_options > 0 && options_format != OptionsFormat::KeyValue {
        return Err(format!(
            "declares {} options but its options_format is not MAPLE_OPTIONS_KEY_VALUE",
            r.n_options
        ));
    }
    // SAFETY: forwarded contract (n_options entries).
    let raw_options = unsafe { read_array(r.options, r.n_options, "options") }?;
    let mut options: Vec<OptionDecl> = Vec::with_capacity(raw_options.len());
    for (i, o) in raw_options.iter().enumerate() {
        // SAFETY: forwarded contract.
        let key = unsafe { read_str(o.key) }.map_err(|e| format!("option #{i} key {e}"))?;
        if !valid_key(&key) || options.iter().any(|d| d.key == key) {
            return Err(format!(
                "option key {key:?} is repeated or not [A-Za-z0-9_.-]+"
            ));
        }
        // SAFETY: forwarded contract.
        let description = unsafe { read_str(o.description) }
            .map_err(|e| format!("option `{key}` description {e}"))?;
        let bounds_ok = o.low.is_finite() && o.high.is_finite() && o.low <= o.high;
        let kind = match o.r#type {
            MAPLE_OPTION_REAL if bounds_ok => OptionKind::Real {
                low: o.low,
                high: o.high,
            },
            MAPLE_OPTION_INT if bounds_ok && o.low.fract() == 0.0 && o.high.fract() == 0.0 => {
                OptionKind::Int {
                    low: o.low as i64,
                    high: o.high as i64,
                }
            }
            MAPLE_OPTION_BOOL => OptionKind::Bool,
            MAPLE_OPTION_STRING => OptionKind::String,
            MAPLE_OPTION_REAL | MAPLE_OPTION_INT => {
                return Err(format!(
                    "option `{key}`: bounds [{}, {}] are not finite (integers for INT) with low <= high",
                    o.low, o.high
                ));
            }
            other => {
                return Err(format!(
                    "option `{key}`: type {other} is not a MAPLE_OPTION_* value"
                ));
            }
        };
        options.push(OptionDecl {
            key,
            description,
            kind,
        });
    }
    Ok(EnvInfo {
        state_dim: r.state_dim as usize,
        obs_layout,
        task_param_units,
        options_format,
        options,
        render: None,
    })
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

/// Checks one task parameter, of the static table or of an ABI 1.3 report,
/// against the header's rules and returns it: a name neither empty nor one of
/// `seen` (the parameters before it), bounds and default finite with
/// `low <= default <= high`. The error is the problem in words; a bad name is
/// written after `name_label` (`task parameter name "x" is empty or repeated`).
fn check_task_param(
    p: TaskParamSpec,
    seen: &[TaskParamSpec],
    name_label: &str,
) -> Result<TaskParamSpec, String> {
    let name = &p.name;
    if name.is_empty() || seen.iter().any(|t| t.name == *name) {
        return Err(format!("{name_label} {name:?} is empty or repeated"));
    }
    let (low, high, default_value) = (p.low, p.high, p.default_value);
    if !(low.is_finite()
        && high.is_finite()
        && default_value.is_finite()
        && low <= default_value
        && default_value <= high)
    {
        return Err(format!(
            "task parameter `{name}`: bounds [{low}, {high}] with default {default_value} are not finite with low <= default <= high"
        ));
    }
    Ok(p)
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
        let spec = TaskParamSpec {
            name,
            low: p.low,
            high: p.high,
            default_value: p.default_value,
        };
        task_params.push(check_task_param(spec, &task_params, "task parameter name").map_err(ctx)?);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The toy plugin's table, linked into this test binary (a dev-dependency).
    fn toy_table() -> MapleEnvPlugin {
        let table = maple_env_toy::maple_env_entry();
        assert!(!table.is_null());
        // SAFETY: the entry returns its static table.
        unsafe { table.read() }
    }

    /// Issue 23, item 8: a library of another architecture is named as such
    /// (dlopen said "cannot open shared object file: No such file or
    /// directory"), read from its ELF header before anything is loaded.
    #[test]
    fn issue_23_a_plugin_for_another_architecture_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let (ours, _) = host_elf().expect("a known architecture");
        let other: u16 = if ours == 183 { 62 } else { 183 };
        let mut head = vec![0x7f, b'E', b'L', b'F', 2, 1, 1, 0];
        head.resize(16, 0);
        head.extend_from_slice(&3u16.to_le_bytes()); // e_type ET_DYN
        head.extend_from_slice(&other.to_le_bytes());
        head.resize(64, 0);
        let path = dir.path().join("libmaple_env_foreign.so");
        std::fs::write(&path, &head).unwrap();
        let e = LoadedPlugin::load(&path).unwrap_err().to_string();
        let want = format!(
            "built for {}, this is {}",
            elf_machine_name(other),
            elf_machine_name(ours)
        );
        assert!(
            e.contains(&want) && e.contains("libmaple_env_foreign.so"),
            "{e}"
        );
        if ours == 62 {
            assert!(e.contains("built for aarch64, this is x86-64"), "{e}");
        }
        // Our own architecture is no refusal of this check.
        head[18..20].copy_from_slice(&ours.to_le_bytes());
        std::fs::write(&path, &head).unwrap();
        assert_eq!(foreign_elf(&path), None);
    }

    /// The one task-parameter check of the static table and of an ABI 1.3
    /// report: each caller's wording of a bad name, one wording of bad bounds.
    #[test]
    fn a_task_parameter_is_checked_alike_from_the_table_and_from_a_report() {
        let spec = |name: &str, low, high, default_value| TaskParamSpec {
            name: name.into(),
            low,
            high,
            default_value,
        };
        let seen = [spec("p", 0.0, 1.0, 0.5)];
        let ok = check_task_param(spec("q", 0.0, 1.0, 1.0), &seen, "task parameter name");
        assert_eq!(ok, Ok(spec("q", 0.0, 1.0, 1.0)));
        let e = check_task_param(spec("p", 0.0, 1.0, 0.5), &seen, "task parameter name");
        assert_eq!(
            e.unwrap_err(),
            "task parameter name \"p\" is empty or repeated"
        );
        let e = check_task_param(spec("", 0.0, 1.0, 0.5), &[], "task parameter #1: name");
        assert_eq!(
            e.unwrap_err(),
            "task parameter #1: name \"\" is empty or repeated"
        );
        for bad in [
            spec("q", f64::NAN, 1.0, 0.5),
            spec("q", 0.0, f64::INFINITY, 0.5),
            spec("q", 2.0, 1.0, 1.5),
            spec("q", 0.0, 1.0, 3.0),
        ] {
            let want = format!(
                "task parameter `q`: bounds [{}, {}] with default {} are not finite with low <= default <= high",
                bad.low, bad.high, bad.default_value
            );
            for label in ["task parameter name", "task parameter #0: name"] {
                let e = check_task_param(bad.clone(), &seen, label);
                assert_eq!(e.unwrap_err(), want);
            }
        }
    }

    fn check(table: &MapleEnvPlugin) -> Result<LoadedPlugin, HostError> {
        let path = Path::new("toy-copy.so");
        // SAFETY: a copy of the toy plugin's table: its pointers are the
        // plugin's statics, valid for the counts they declare.
        unsafe { LoadedPlugin::from_table(path, path, table) }
    }

    #[test]
    fn a_table_in_memory_is_checked_and_copied_as_load_does() {
        let plugin = check(&toy_table()).expect("the toy table is valid");
        let ids: Vec<&str> = plugin.envs().iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["PointGoal-v0", "Pendulum-v0"]);
        assert_eq!(plugin.infos().len(), 2);
        assert_eq!(plugin.path(), Path::new("toy-copy.so"));
        // SAFETY: a null table is allowed by the contract, and refused.
        let e = unsafe { LoadedPlugin::from_table(plugin.path(), plugin.path(), std::ptr::null()) }
            .unwrap_err();
        assert!(e.to_string().contains("returned NULL"), "{e}");
    }

    #[test]
    fn a_broken_field_of_a_table_in_memory_is_refused_with_its_reason() {
        type Breaks = fn(&mut MapleEnvPlugin);
        let cases: [(Breaks, &str); 5] = [
            (|t| t.abi_major = 2, "ABI"),
            (|t| t.table_size = 8, "table_size 8 is smaller than"),
            (|t| t.n_envs = 0, "declares no envs"),
            (|t| t.n_envs = MAX_COUNT + 1, "implausible"),
            (|t| t.env_info_size = 1, "env_info_size 1 differs"),
        ];
        for (breaks, reason) in cases {
            let mut t = toy_table();
            breaks(&mut t);
            let e = check(&t).unwrap_err().to_string();
            assert!(
                e.contains(reason) && e.contains("toy-copy.so"),
                "{reason}: {e}"
            );
        }
    }
}
