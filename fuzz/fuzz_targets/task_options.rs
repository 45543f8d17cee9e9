//! The task-parameter options of the MuJoCo plugin: `spec_for_options` (what
//! the host asks before it draws tasks), then the plugin's `create` at the
//! spec's defaults or at its bounds, through the host (the plugin's table
//! linked in and registered through the host's checks). Each model is
//! compiled once per process (the plugin caches its base models); each input
//! copies one and applies the task to it.
//!
//! Input: the first byte picks the env, the rest is the options text.
//! Properties: no panic; a spec that is returned has one entry per name,
//! finite bounds with low <= default <= high, all within the physical ranges
//! (|x| <= 10⁴); an env is made at those values or refused with an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use maple_core::env::{EnvSpec, TaskParamSpec};
use maple_env_host::{LoadedPlugin, Registry};
use maple_env_mujoco::{EnvKind, spec_for_options};
use std::path::Path;
use std::sync::OnceLock;

fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        let path = Path::new("libmaple_env_mujoco (linked in)");
        // SAFETY: the plugin is linked into this binary: its table is a
        // static that lives as long as the process.
        let table = maple_env_mujoco::plugin::maple_env_entry();
        let plugin = unsafe { LoadedPlugin::from_table(path, path, table) }
            .expect("the MuJoCo plugin's table is valid");
        let mut registry = Registry::new();
        registry.add(plugin).expect("one plugin, distinct ids");
        registry
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let Ok(options) = std::str::from_utf8(rest) else {
        return; // options reach the plugin as a C string of UTF-8 JSON
    };
    let kind = EnvKind::ALL[pick as usize % EnvKind::ALL.len()];
    let id = kind.id();
    let Ok((names, lows, highs, defaults)) = spec_for_options(id, Some(options)) else {
        return;
    };
    assert!(
        names.len() == lows.len() && lows.len() == highs.len() && highs.len() == defaults.len(),
        "one bound and default per name"
    );
    for i in 0..names.len() {
        let (lo, hi, d) = (lows[i], highs[i], defaults[i]);
        assert!(
            lo.is_finite() && hi.is_finite() && d.is_finite(),
            "{options}"
        );
        assert!(lo <= d && d <= hi, "low <= default <= high: {options}");
        assert!(
            lo.abs() <= 1e4 && hi.abs() <= 1e4,
            "physical ranges: {options}"
        );
    }
    let Ok(base) = registry().factory(id) else {
        panic!("{id} is an env of the plugin");
    };
    let spec = EnvSpec {
        task_params: (0..names.len())
            .map(|i| TaskParamSpec {
                name: names[i].clone(),
                low: lows[i],
                high: highs[i],
                default_value: defaults[i],
            })
            .collect(),
        ..base.spec().clone()
    };
    let Ok(factory) = registry().factory_with_options(id, Some(options), Some(spec)) else {
        return;
    };
    // One instance per input (a model copy each): at the defaults, the lows or the highs.
    let task = match (pick as usize / EnvKind::ALL.len()) % 3 {
        0 => &defaults,
        1 => &lows,
        _ => &highs,
    };
    let _ = factory.make(task);
});
