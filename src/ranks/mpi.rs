//! [`Comm`] over MPI (the `mpi` feature): MPICH or Open MPI through the `mpi` crate.
use super::Comm;
use ::mpi::collective::SystemOperation;
use ::mpi::datatype::PartitionMut;
use ::mpi::environment::Universe;
use ::mpi::request::LocalScope;
use ::mpi::topology::SimpleCommunicator;
use ::mpi::traits::*;
use ::mpi::{Count, Rank, Tag, Threading};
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
    /// Counts and displacements of a gather.
    counts: [Vec<Count>; 2],
    lens: Vec<u64>,
}

impl Scratch {
    /// `counts` and their displacements as MPI counts.
    fn set(&mut self, counts: &[usize]) {
        let [c, d] = &mut self.counts;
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

    /// Every rank's `send` into `recv` in rank order, `counts[r]` values from rank r.
    fn gather_var<T: Equivalence>(&self, send: &[T], counts: &[usize], recv: &mut [T]) {
        let mut sc = self.scratch();
        sc.set(counts);
        let [c, d] = &sc.counts;
        let mut part = PartitionMut::new(recv, &c[..], &d[..]);
        self.world.all_gather_varcount_into(send, &mut part);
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
        self.gather_var(send, counts, recv);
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
        let me = self.rank;
        let start = |counts: &[usize]| counts[..me].iter().sum::<usize>();
        let (so, ro, n) = (start(to_counts), start(from_counts), to_counts[me]);
        assert_eq!(n, from_counts[me], "a rank's part to itself has one length");
        recv[ro..ro + n].copy_from_slice(&send[so..so + n]);
        let mut at = 0;
        let mut sends = to_counts.iter().enumerate().filter_map(|(r, &n)| {
            let part = &send[at..at + n];
            at += n;
            (r != me && n > 0).then_some((r, part))
        });
        let mut rest = recv;
        let mut recvs = from_counts.iter().enumerate().filter_map(|(r, &n)| {
            let (part, tail) = std::mem::take(&mut rest).split_at_mut(n);
            rest = tail;
            (r != me && n > 0).then_some((r, part))
        });
        ::mpi::request::scope(|scope| post(&self.world, scope, &mut recvs, &mut sends));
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

/// The tag of [`Comm::exchange_f64`]'s messages, the only point-to-point ones.
const EXCHANGE: Tag = 1;

/// Posts every receive, then every send, of an exchange, and waits for them all (in the
/// reverse order, as each level of the recursion returns): the requests live on the stack,
/// so an exchange allocates nothing however many ranks it meets.
fn post<'a>(
    world: &SimpleCommunicator,
    scope: &LocalScope<'a>,
    recvs: &mut dyn Iterator<Item = (usize, &'a mut [f64])>,
    sends: &mut dyn Iterator<Item = (usize, &'a [f64])>,
) {
    if let Some((r, part)) = recvs.next() {
        let p = world.process_at_rank(r as Rank);
        let req = p.immediate_receive_into_with_tag(scope, part, EXCHANGE);
        post(world, scope, recvs, sends);
        req.wait();
    } else if let Some((r, part)) = sends.next() {
        let p = world.process_at_rank(r as Rank);
        let req = p.immediate_send_with_tag(scope, part, EXCHANGE);
        post(world, scope, recvs, sends);
        req.wait();
    }
}
