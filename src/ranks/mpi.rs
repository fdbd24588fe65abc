//! [`Comm`] over MPI (the `mpi` feature): MPICH or Open MPI through the `mpi` crate.
use super::Comm;
use ::mpi::collective::SystemOperation;
use ::mpi::datatype::{Partition, PartitionMut};
use ::mpi::environment::Universe;
use ::mpi::topology::SimpleCommunicator;
use ::mpi::traits::*;
use ::mpi::{Count, Threading};
use std::sync::{Arc, Mutex};

/// MPI's world communicator, with count buffers reused from call to call (the engine calls
/// it every step).
pub struct MpiComm {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    scratch: Mutex<Scratch>,
}

#[derive(Default)]
struct Scratch {
    counts: [Vec<Count>; 4],
    lens: Vec<u64>,
}

impl Scratch {
    /// `counts` and their displacements as MPI counts, into buffers `2k` and `2k + 1`.
    fn set(&mut self, k: usize, counts: &[usize]) {
        let [c, d] = &mut self.counts[2 * k..2 * k + 2] else {
            unreachable!("two buffers per side")
        };
        c.clear();
        d.clear();
        let mut at = 0;
        for &n in counts {
            c.push(n as Count);
            d.push(at as Count);
            at += n;
        }
    }
}

/// Starts MPI. Returns the universe (MPI ends when it is dropped, so the caller keeps it to
/// the end of `main`) and the world, `None` when this process is the only rank. The run's
/// rayon worker calls MPI while the main thread waits, so MPI must allow calls from any one
/// thread at a time (`MPI_THREAD_SERIALIZED`).
pub fn start() -> std::result::Result<(Universe, super::World), String> {
    let (universe, level) = ::mpi::initialize_with_threading(Threading::Serialized)
        .ok_or("MPI was initialised already")?;
    if level < Threading::Serialized {
        return Err(format!(
            "the MPI library gives threading level {level:?}, and a run needs at least Serialized"
        ));
    }
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    let comm: super::World = (size > 1).then(|| {
        Arc::new(MpiComm {
            world,
            rank,
            size,
            scratch: Mutex::new(Scratch::default()),
        }) as Arc<dyn Comm>
    });
    Ok((universe, comm))
}

impl MpiComm {
    fn scratch(&self) -> std::sync::MutexGuard<'_, Scratch> {
        // A panic elsewhere cannot leave the count buffers inconsistent: each call refills them.
        self.scratch.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_gather_f64(&self, send: &[f64], counts: &[usize], recv: &mut [f64]) {
        let mut sc = self.scratch();
        sc.set(0, counts);
        let [c, d, ..] = &sc.counts;
        let mut part = PartitionMut::new(recv, &c[..], &d[..]);
        self.world.all_gather_varcount_into(send, &mut part);
    }

    fn all_gather_len(&self, n: usize, out: &mut Vec<usize>) {
        let mut sc = self.scratch();
        sc.lens.resize(self.size, 0);
        self.world.all_gather_into(&(n as u64), &mut sc.lens[..]);
        out.clear();
        out.extend(sc.lens.iter().map(|&v| v as usize));
    }

    fn exchange_f64(
        &self,
        send: &[f64],
        to_counts: &[usize],
        recv: &mut [f64],
        from_counts: &[usize],
    ) {
        let mut sc = self.scratch();
        sc.set(0, to_counts);
        sc.set(1, from_counts);
        let [sc_, sd, rc, rd] = &sc.counts;
        let out = Partition::new(send, &sc_[..], &sd[..]);
        let mut inp = PartitionMut::new(recv, &rc[..], &rd[..]);
        self.world.all_to_all_varcount_into(&out, &mut inp);
    }

    fn barrier(&self) {
        self.world.barrier();
    }

    fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }

    fn max_u64(&self, v: &mut [u64]) {
        let mut sc = self.scratch();
        sc.lens.clear();
        sc.lens.extend_from_slice(v);
        self.world
            .all_reduce_into(&sc.lens[..], v, SystemOperation::max());
    }
}
