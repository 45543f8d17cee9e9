//! `--plugin PATH` handling shared by every subcommand that needs envs.

use anyhow::Context;
use maple_env_host::Registry;
use std::path::PathBuf;

/// Extra plugin files, on top of those next to the `maple` binary and in
/// `MAPLE_PLUGIN_PATH`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct PluginArgs {
    /// Load this env plugin (a shared library); repeatable. A plugin that
    /// fails its checks is an error. Plugins are native code running with
    /// your rights: load only trusted ones.
    #[arg(long = "plugin", value_name = "PATH")]
    pub plugins: Vec<PathBuf>,
}

/// The registry for a command: discovered plugins plus `--plugin` paths.
pub fn registry(args: &PluginArgs) -> anyhow::Result<Registry> {
    Registry::discover(&args.plugins).context("loading env plugins")
}
