//! Running one `maple` command on many MPI ranks (feature `mpi`, docs/CLUSTER.md).
//!
//! Rank 0 runs the command as a plain run would (trainer, optimizers, every
//! file and line of output). Every other rank runs no command: it loads the
//! same plugins and serves batches of episodes. Batches reach the ranks through
//! the env factory: [`attach`] wraps the factory a command builds so that
//! its task sets run their batches with the MPI runner (`mpi_runner.rs`),
//! which gives each rank a contiguous range of the batch's episodes and
//! concatenates the results in episode order. Episodes depend only on their
//! seeds, so the result is the same bits at any number of ranks and threads.
//!
//! Without the feature this module only refuses to run under a launcher that
//! started several ranks (they would all write the same run folder).
//!
//! Files: `env_source.rs` (what a worker rebuilds an env factory from: an
//! [`EnvSource`] and rank 0's [`PluginFile`]), `launcher.rs` (the launcher's
//! variables: the job's size), `wire.rs` (the messages between ranks),
//! `mpi_runner.rs` (the MPI side); this file only joins them ([`attach`],
//! [`plugin_file`], the featureless `Cluster`).

use maple_core::env::EnvFactory;
use std::sync::Arc;

mod env_source;
mod launcher;
#[cfg(feature = "mpi")]
mod mpi_runner;
#[cfg(feature = "mpi")]
mod wire;

pub use env_source::{EnvSource, PluginFile};
#[cfg(feature = "mpi")]
pub use mpi_runner::{Cluster, attach_runner};

/// Without the `mpi` feature: a process is always a job of one.
#[cfg(not(feature = "mpi"))]
#[derive(Debug)]
pub struct Cluster;

#[cfg(not(feature = "mpi"))]
impl Cluster {
    /// Refuses to start as one of several ranks (see [`launcher::refuse_multi_rank`]).
    pub fn start() -> anyhow::Result<Cluster> {
        launcher::refuse_multi_rank()?;
        Ok(Cluster)
    }
    /// Never: without MPI there are no workers.
    pub fn is_worker(&self) -> bool {
        false
    }
    /// Never called (no workers).
    pub fn serve(self, _: &crate::plugins::PluginArgs) {}
    /// Nothing to stop.
    pub fn finish(self) {}
}

/// The plugin file `registry` takes env `id` from, with its checksum, when
/// this process is rank 0 of an MPI job; `None` otherwise (a plain run reads
/// no file it does not need).
pub fn plugin_file(registry: &maple_env_host::Registry, id: &str) -> Option<PluginFile> {
    #[cfg(feature = "mpi")]
    {
        if !mpi_runner::is_root_of_many() {
            return None;
        }
        let entry = registry.envs().into_iter().find(|e| e.spec.id == id)?;
        let path = std::fs::canonicalize(&entry.plugin_path).unwrap_or(entry.plugin_path);
        let checksum = crate::plugins::file_checksum(&path).ok()?;
        Some(PluginFile { path, checksum })
    }
    #[cfg(not(feature = "mpi"))]
    {
        let _ = (registry, id);
        None
    }
}

/// `factory`, with its batches spread over the MPI ranks when this process is
/// rank 0 of several; unchanged otherwise (and always without the feature).
pub fn attach(factory: Arc<dyn EnvFactory>, source: EnvSource) -> Arc<dyn EnvFactory> {
    #[cfg(feature = "mpi")]
    {
        attach_runner(factory, source)
    }
    #[cfg(not(feature = "mpi"))]
    {
        let _ = source;
        factory
    }
}
