//! The config reader: TOML text → `RunConfig::from_toml_str` → `resolve` →
//! the env factory (`RunConfig::factory`) on the toy plugin, linked in and
//! registered through the host's table checks.
//!
//! Properties: no panic; a config that resolves is written as `config.json`
//! and reads back equal (non-finite numbers must have been refused, JSON has
//! none); the factory is made or refused, and the env it makes for a drawn
//! task is made or refused, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use maple_cli::config::RunConfig;
use maple_env_host::{LoadedPlugin, Registry};
use std::path::Path;
use std::sync::OnceLock;

fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        let path = Path::new("libmaple_env_toy (linked in)");
        // SAFETY: the toy plugin is linked into this binary: its table is a
        // static that lives as long as the process.
        let plugin =
            unsafe { LoadedPlugin::from_table(path, path, maple_env_toy::maple_env_entry()) }
                .expect("the toy plugin's table is valid");
        let mut registry = Registry::new();
        registry.add(plugin).expect("one plugin, distinct ids");
        registry
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return; // `load_toml` reads the file as UTF-8 and refuses anything else
    };
    let Ok(config) = RunConfig::from_toml_str(text) else {
        return;
    };
    if config.resolve().is_err() {
        return;
    }
    let json = serde_json::to_string(&config).expect("a resolved config serialises");
    let back: RunConfig = serde_json::from_str(&json).expect("its config.json reads back");
    assert_eq!(back, config, "config.json reads back equal");
    let Ok(factory) = config.factory(registry()) else {
        return;
    };
    let spec = factory.spec();
    let task: Vec<f64> = spec.task_params.iter().map(|p| p.default_value).collect();
    let _ = factory.make(&task);
});
