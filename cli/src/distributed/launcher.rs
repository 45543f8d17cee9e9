//! What the launcher (mpirun, srun) tells a process about its job, from the
//! variables it sets.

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
