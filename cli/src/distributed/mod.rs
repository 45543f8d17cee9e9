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

use maple_core::env::{EnvFactory, EnvSpec};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

#[cfg(feature = "mpi")]
mod mpi_runner;
#[cfg(feature = "mpi")]
mod wire;

#[cfg(feature = "mpi")]
pub use mpi_runner::{Cluster, attach_runner};

/// Without the `mpi` feature: a process is always a job of one.
#[cfg(not(feature = "mpi"))]
#[derive(Debug)]
pub struct Cluster;

#[cfg(not(feature = "mpi"))]
impl Cluster {
    /// Refuses to start as one of several ranks (see [`refuse_multi_rank`]).
    pub fn start() -> anyhow::Result<Cluster> {
        refuse_multi_rank()?;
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

/// How a worker rank rebuilds an env factory: what `Registry::factory_with_options` takes,
/// and the plugin file rank 0 takes the env from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSource {
    pub id: String,
    pub options: Option<String>,
    pub spec_override: Option<EnvSpec>,
    /// Rank 0's plugin file for `id` (set only in an MPI job, see [`plugin_file`]).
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

/// The number of processes a launcher (mpirun, srun) started for this job, from
/// the variables it sets (OpenMPI's, PMI's, or PMIx's under a Slurm step);
/// `None` when not launched by one. With the feature, MPI is initialised only
/// then, so a plain run never touches MPI.
pub fn launched_size() -> Option<usize> {
    let var = |v: &str| std::env::var(v).ok()?.trim().parse::<usize>().ok();
    var("OMPI_COMM_WORLD_SIZE")
        .or_else(|| var("PMI_SIZE"))
        .or_else(|| {
            std::env::var_os("PMIX_RANK")?;
            var("SLURM_STEP_NUM_TASKS").or(Some(1))
        })
}

/// Without the `mpi` feature: refuse to run as one of several ranks.
#[cfg(not(feature = "mpi"))]
pub fn refuse_multi_rank() -> anyhow::Result<()> {
    match launched_size() {
        Some(n) if n > 1 => anyhow::bail!(
            "this maple was built without the `mpi` feature but was started as one of {n} MPI ranks \
             (every rank would run the whole command and write the same files): rebuild with \
             `cargo build --release --features maple-cli/mpi` (docs/CLUSTER.md) or run it without mpirun"
        ),
        _ => Ok(()),
    }
}
