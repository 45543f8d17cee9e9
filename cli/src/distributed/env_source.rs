//! What a worker rank needs to rebuild rank 0's env factory: the env's id,
//! options and spec override, and the plugin file rank 0 took it from.

use maple_core::env::EnvSpec;
use serde::{Deserialize, Serialize};

/// How a worker rank rebuilds an env factory: what `Registry::factory_with_options` takes,
/// and the plugin file rank 0 takes the env from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSource {
    pub id: String,
    pub options: Option<String>,
    pub spec_override: Option<EnvSpec>,
    /// Rank 0's plugin file for `id` (set only in an MPI job, by `distributed::plugin_file`).
    pub plugin: Option<PluginFile>,
}

/// A plugin file as rank 0 loaded it: a worker loads the same file (a plugin
/// rank 0 found in a run folder's plugins.json, not on the command line) and
/// refuses one whose bytes differ, since another build may compute other bits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PluginFile {
    pub path: std::path::PathBuf,
    /// As plugins.json records it (FNV-1a 64 of the file, hex).
    pub checksum: String,
}
