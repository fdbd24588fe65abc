//! The processes one run spans. A run on one process has none of this; a run launched by
//! `mpirun -n N` or `srun` (a build with the `mpi` feature) gets a [`Comm`] over the N ranks,
//! which the engine uses to split its particle chunks between them ([`crate::engine`]) and the
//! loading loop to agree on every decision that is not computed from the replicated state.
//!
//! The trait holds only the collectives the engine needs, each with a fixed order of
//! contributions (rank order), so that nothing a rank computes depends on the rank count.
use std::sync::Arc;

/// The collectives over a run's ranks. Every rank calls the same methods in the same order.
pub trait Comm: Send + Sync {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Every rank's `send`, concatenated in rank order into `recv`; `counts[r]` is rank r's
    /// length (the same on every rank) and `recv` their sum.
    fn all_gather_f64(&self, send: &[f64], counts: &[usize], recv: &mut [f64]);
    /// Every rank's `n`, in rank order, into `out`.
    fn all_gather_len(&self, n: usize, out: &mut Vec<usize>);
    /// Sends `send` piecewise, the first `to_counts[0]` values to rank 0, the next
    /// `to_counts[1]` to rank 1 and so on, and receives `from_counts[r]` values from each rank
    /// r into `recv`, in rank order (both sides agree on the counts). Point to point: only
    /// the pairs of ranks with a count above zero exchange a message.
    fn exchange_f64(
        &self,
        send: &[f64],
        to_counts: &[usize],
        recv: &mut [f64],
        from_counts: &[usize],
    );
    /// The element-wise maximum of `v` over the ranks, in place.
    fn max_u64(&self, v: &mut [u64]);
    /// Waits until every rank has called it.
    fn barrier(&self);
    /// Ends every rank's process with `code` (after one rank's error).
    fn abort(&self, code: i32) -> !;
}

/// The ranks of this process: `None` on one (the default build, or an MPI launch of one).
pub type World = Option<Arc<dyn Comm>>;

/// The process count of the MPI launcher or Slurm job step this process was started in, when
/// it is more than one (MPICH's Hydra and PMI set PMI_SIZE, Open MPI OMPI_COMM_WORLD_SIZE,
/// srun SLURM_STEP_NUM_TASKS): a run that finds no ranks then refuses to start.
pub fn launched_ranks() -> Option<usize> {
    ["PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "SLURM_STEP_NUM_TASKS"]
        .iter()
        .filter_map(|k| std::env::var(k).ok()?.parse::<usize>().ok())
        .find(|&n| n > 1)
}

#[cfg(feature = "mpi")]
pub mod mpi;
