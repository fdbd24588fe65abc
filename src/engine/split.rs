//! One run over several ranks (MPI): each rank owns a run of whole particle chunks and does
//! their contacts and integration, so every particle's sums are formed exactly as on one
//! process (same chunks, same cross slots, same slot order) and the state is the same bits
//! whatever the rank count.
//!
//! Every rank holds every particle and bond array at full size; its contact arrays hold its own
//! chunks' contacts, numbered as in the whole specimen's list. A new run's engine is split
//! before its first neighbour search ([`Engine::new_split`]), so no rank builds the whole list;
//! a resumed one is restored whole on every rank and then split ([`Engine::distribute`]). After
//! a step only its own particles and contacts, their halo (the j of
//! its contacts that other ranks own, and every platen particle) and the replicated
//! quantities (bond states, breaks, platen contacts and forces, the largest displacement) are
//! current. Before a log frame every rank gets every particle's state
//! ([`Engine::synchronize_particles`]), and rank 0 each bond's forces from its owner
//! ([`Engine::bond_forces`]); before a checkpoint rank 0 gets the whole contact list with its
//! histories too ([`Engine::synchronize`]). A neighbour rebuild needs less: every rank gets the positions within a
//! contact's reach of its own chunks or of a platen ([`Engine::gather_positions`]), finds its
//! own chunks' contacts, and learns every chunk's contact count ([`Engine::chunk_counts`]);
//! ownership is then balanced by contact count, the chunks that change hands move to their new
//! owners with their contacts, each rank sends the others the cross slots its contacts write
//! for their particles ([`Engine::trade_slots`]), and every rank gets its new halo.
//!
//! Per step, two exchanges between neighbouring ranks only (point to point) and two
//! collectives: before the gather, the cross slots a contact of one rank writes for a j
//! another rank owns go to that rank; after the integration, each rank sends the halo
//! particles it owns to the ranks that read them, a gather gives every rank the particles
//! every rank reads (the platen particles and the watched ones), and a reduction the largest
//! displacement, the divergence flag, the signals and whether any rank broke a bond; on a
//! step with breaks, a gather brings every rank's (in rank order, which is contact order).
use super::{Engine, History, NO_BOND, PARTICLE_CHUNK, RawBreak, fold_partials};
use crate::contact::{BOND_INTACT, BondForces, Failure, FailureMode};
use crate::error::{Error, Result};
use crate::ranks::Comm;
use std::sync::Arc;
use std::time::Instant;

/// Values per particle in the halo: x, y, vx, vy, omega.
const HALO: usize = 5;
/// Values per particle in a full synchronisation: the halo's, theta, fx, fy, torque, and the
/// position at the last rebuild (current only on the owner, which had every own position then).
const FULL: usize = 11;
/// Values per particle of a chunk that changes hands at a rebuild (every rank has its
/// position then): vx, vy, omega, theta, fx, fy, torque.
const MOVED: usize = 7;
/// Values per contact in a synchronisation and a chunk's move: i, j, class and flags, bond,
/// the history (the linear shear force, the bond's fn, fs, m) and the reference gap.
const CONTACT: usize = 9;
/// Values per chunk in a rebuild's gather of boxes: the bounds of its centres (x min, x max, y
/// min, y max), and 1 where one of its particles is within a platen contact's reach.
const BOX: usize = 5;
/// Values per contact when rank 0 gathers the bonds' forces: the bond (-1 for none or a
/// broken one), its fn, fs and m.
const BOND: usize = 4;
/// Items per rank in one collective of a synchronisation.
const SYNC_PIECE: usize = 1 << 16;
/// Values per raw break: bond, mode, sigma, tau, x, y, angle.
const BREAK: usize = 7;
/// Values reduced after a step: the largest squared displacement, the bad flag, two signals,
/// the rank's break count.
const REDUCED: usize = 5;

/// A break as every rank resolves it: the bond, its failure, and where (x, y, the normal's
/// angle).
type Break = (u32, Failure, [f64; 3]);

/// What a rank spent on talking to the others, from [`Engine::exchange_stats`].
#[derive(Debug, Clone, Copy, Default)]
pub struct ExchangeStats {
    /// In the per-step exchanges and reductions.
    pub step_seconds: f64,
    pub step_bytes: u64,
    /// In the synchronisations (rebuilds, log frames, checkpoints) and the chunks' moves.
    pub sync_seconds: f64,
    pub sync_bytes: u64,
}

/// The split of a run over its ranks.
pub(super) struct Split {
    comm: Arc<dyn Comm>,
    rank: usize,
    /// Rank r owns chunks `bounds[r]..bounds[r + 1]`.
    bounds: Vec<usize>,
    /// Set by a synchronisation, cleared by a step: every particle array is current on this
    /// rank.
    pub synced: bool,
    /// Set by a synchronisation, cleared by a step, a rebuild and the split: rank 0 holds the
    /// whole contact list (the others hold their own chunks' part of it).
    gathered: bool,
    /// Items per rank in one collective of a synchronisation ([`SYNC_PIECE`]).
    piece: usize,
    /// The halo: own particles sent to each rank (by destination), and the particles received
    /// from each (by source), with the value counts per rank.
    halo_send: Vec<u32>,
    halo_send_n: Vec<usize>,
    halo_recv: Vec<u32>,
    halo_recv_n: Vec<usize>,
    /// The particles every rank reads (platen and watched), in order; rank r owns
    /// `shared[shared_at[r]..shared_at[r + 1]]`, `shared_n[r]` values.
    shared: Vec<u32>,
    shared_at: Vec<usize>,
    shared_n: Vec<usize>,
    /// Cross slots written here for a j another rank owns (by destination), and the slots
    /// received (by source) with their j, in slot order, with the value counts per rank.
    slot_send: Vec<u32>,
    slot_send_n: Vec<usize>,
    slot_recv: Vec<u32>,
    slot_recv_j: Vec<u32>,
    slot_recv_n: Vec<usize>,
    /// Message buffers, reused from step to step.
    send: Vec<f64>,
    recv: Vec<f64>,
    /// Every chunk's box at the last rebuild.
    boxes: Vec<f64>,
    /// Per rank, the values of its breaks this step.
    break_counts: Vec<usize>,
    /// This rank's breaks of the step as sent, and every rank's as received, reused from step
    /// to step.
    own_breaks: Vec<f64>,
    breaks: Vec<Break>,
    /// Seconds in the per-step exchanges and reductions, and the bytes this rank sent in
    /// them (the halo, the cross slots, the breaks; not the synchronisations).
    pub exchange_seconds: f64,
    pub exchange_bytes: u64,
    /// Seconds in the synchronisations (rebuilds, log frames, checkpoints) and the chunks'
    /// moves, and the bytes this rank sent in them.
    pub sync_seconds: f64,
    pub sync_bytes: u64,
    /// The bounds the next balance takes instead of its own (a test's chunk moves).
    #[cfg(test)]
    pub forced: Option<Vec<usize>>,
}

impl Split {
    pub fn new(comm: Arc<dyn Comm>) -> Split {
        let rank = comm.rank();
        Split {
            comm,
            rank,
            bounds: Vec::new(),
            synced: true,
            gathered: true,
            piece: SYNC_PIECE,
            halo_send: Vec::new(),
            halo_send_n: Vec::new(),
            halo_recv: Vec::new(),
            halo_recv_n: Vec::new(),
            shared: Vec::new(),
            shared_at: Vec::new(),
            shared_n: Vec::new(),
            slot_send: Vec::new(),
            slot_send_n: Vec::new(),
            slot_recv: Vec::new(),
            slot_recv_j: Vec::new(),
            slot_recv_n: Vec::new(),
            send: Vec::new(),
            recv: Vec::new(),
            boxes: Vec::new(),
            break_counts: Vec::new(),
            own_breaks: Vec::new(),
            breaks: Vec::new(),
            exchange_seconds: 0.0,
            exchange_bytes: 0,
            sync_seconds: 0.0,
            sync_bytes: 0,
            #[cfg(test)]
            forced: None,
        }
    }

    /// Bytes the split's index lists and message buffers hold.
    pub fn held(&self) -> u64 {
        use super::memory::held;
        held(&self.bounds)
            + held(&self.halo_send)
            + held(&self.halo_send_n)
            + held(&self.halo_recv)
            + held(&self.halo_recv_n)
            + held(&self.shared)
            + held(&self.shared_at)
            + held(&self.shared_n)
            + held(&self.slot_send)
            + held(&self.slot_send_n)
            + held(&self.slot_recv)
            + held(&self.slot_recv_j)
            + held(&self.slot_recv_n)
            + held(&self.send)
            + held(&self.recv)
            + held(&self.boxes)
            + held(&self.break_counts)
            + held(&self.own_breaks)
            + held(&self.breaks)
    }

    fn size(&self) -> usize {
        self.comm.size()
    }

    /// Gathers to every rank (to rank 0 alone with `to_root`) what each rank r holds of items
    /// `ranges[r]` of `state`, `width` values each, packed by `pack(state, item, out)` and
    /// stored by `unpack(state, item, values)`. In pieces of at most `piece` items per rank, so
    /// a synchronisation needs no buffer the size of the whole state (a second copy of it on
    /// every rank).
    #[allow(clippy::too_many_arguments)]
    fn gather_pieces<S: ?Sized>(
        &mut self,
        ranges: &[[usize; 2]],
        width: usize,
        piece: usize,
        to_root: bool,
        state: &mut S,
        pack: impl Fn(&S, usize, &mut Vec<f64>),
        unpack: impl Fn(&mut S, usize, &[f64]),
    ) {
        let rounds = ranges
            .iter()
            .map(|[a, b]| (b - a).div_ceil(piece))
            .max()
            .unwrap_or(0);
        let piece = |r: usize, k: usize| {
            let [a, b] = ranges[r];
            [(a + k * piece).min(b), (a + (k + 1) * piece).min(b)]
        };
        let mut counts = vec![0; ranges.len()];
        let (mut to, none) = (vec![0; ranges.len()], vec![0; ranges.len()]);
        for k in 0..rounds {
            for (r, c) in counts.iter_mut().enumerate() {
                let [a, b] = piece(r, k);
                *c = width * (b - a);
            }
            let [a, b] = piece(self.rank, k);
            self.send.clear();
            for item in a..b {
                pack(state, item, &mut self.send);
            }
            // To the root: every rank sends its piece to rank 0 (rank 0's own stays in place).
            to[0] = counts[self.rank];
            if !to_root {
                self.recv.resize(counts.iter().sum(), 0.0);
                self.comm
                    .all_gather_f64(&self.send, &counts, &mut self.recv);
                self.sync_bytes += 8 * self.send.len() as u64;
            } else if self.rank == 0 {
                self.recv.resize(counts.iter().sum(), 0.0);
                self.comm
                    .exchange_f64(&self.send, &to, &mut self.recv, &counts);
            } else {
                self.comm.exchange_f64(&self.send, &to, &mut [], &none);
                self.sync_bytes += 8 * self.send.len() as u64;
                continue;
            }
            let mut at = 0;
            for r in 0..ranges.len() {
                let [a, b] = piece(r, k);
                if r != self.rank {
                    for (item, v) in (a..b).zip(self.recv[at..].chunks_exact(width)) {
                        unpack(state, item, v);
                    }
                }
                at += width * (b - a);
            }
        }
    }

    /// Every chunk's count, from each rank's counts of its own chunks in order (`own`), counted
    /// with the synchronisations.
    fn gather_chunks(&mut self, own: impl Iterator<Item = u32>) -> Vec<u32> {
        let t = Instant::now();
        let mine: Vec<f64> = own.map(f64::from).collect();
        let counts = self.per_chunk(1);
        let mut all = vec![0.0; counts.iter().sum()];
        self.comm.all_gather_f64(&mine, &counts, &mut all);
        self.sync_bytes += 8 * mine.len() as u64;
        self.sync_seconds += t.elapsed().as_secs_f64();
        all.into_iter().map(|c| c as u32).collect()
    }

    /// Adds an exchange that started at `t` and sent `values`.
    fn count(&mut self, t: Instant, values: usize) {
        self.exchange_seconds += t.elapsed().as_secs_f64();
        self.exchange_bytes += 8 * values as u64;
    }

    /// Chunks `[first, end)` of rank `r`.
    fn chunks_of(&self, r: usize) -> [usize; 2] {
        [self.bounds[r], self.bounds[r + 1]]
    }

    /// Per rank, `width` times its chunk count: the value counts of a gather of `width`
    /// values per chunk.
    fn per_chunk(&self, width: usize) -> Vec<usize> {
        (0..self.size())
            .map(|r| {
                let [a, b] = self.chunks_of(r);
                width * (b - a)
            })
            .collect()
    }

    /// The particle range of rank `r`.
    fn particles_of(&self, r: usize, n: usize) -> [usize; 2] {
        particles_in(self.chunks_of(r), n)
    }

    /// The rank that owns particle `p`.
    fn owner(&self, p: usize) -> usize {
        let q = p / PARTICLE_CHUNK;
        self.bounds.partition_point(|&b| b <= q) - 1
    }
}

impl Engine {
    /// Splits this engine's work over the ranks of `comm` (a run on more than one rank). Every
    /// rank must have built the same engine; every rank then takes the same steps. Refused
    /// for what the split does not carry: rigid aggregates, energy tracking.
    pub fn distribute(&mut self, comm: Arc<dyn Comm>) -> Result<()> {
        if self.energy.is_some() {
            return Err(energy_refused(comm.size()));
        }
        self.split_before_search(comm)?;
        self.balance_split();
        self.rebase_contacts(self.own_contacts());
        self.index_contacts();
        // Rank 0 no longer holds the others' contacts: the next synchronisation brings them.
        if let Some(s) = self.split.as_mut() {
            s.gathered = false;
        }
        Ok(())
    }

    /// The split over the ranks of `comm`, its chunks balanced by the contacts listed so far
    /// (by particles before the first neighbour search, where [`Engine::new_split`] then
    /// searches each rank's own).
    pub(super) fn split_before_search(&mut self, comm: Arc<dyn Comm>) -> Result<()> {
        if self.bodies.is_some() {
            return Err(Error::Ranks {
                ranks: comm.size(),
                key: "solver.rigid_aggregates".into(),
                got: "true".into(),
                allowed: "the aggregates stay deformable on more than one rank (set it to false)"
                    .into(),
            });
        }
        self.fuse = false;
        let mut s = Split::new(comm);
        s.bounds = balanced_bounds(&self.contact_start, s.size());
        #[cfg(test)]
        if let Some(b) = tests::FIRST_BOUNDS.with(|f| f.borrow_mut().take()) {
            s.bounds = b;
        }
        self.split = Some(Box::new(s));
        Ok(())
    }

    /// On several ranks, adds to each own particle the terms every rank's contacts give it:
    /// `terms(c)` are the (particle, values) pairs the contact at `c` of this rank's arrays
    /// gives, and `add(k, values)` is called for the own particles' terms in the whole list's
    /// order (the ranks' own contacts in rank order), as one process adds them. A collective;
    /// returns `false`, having done nothing, on one rank.
    pub(super) fn add_contact_terms(
        &self,
        terms: impl Fn(usize) -> [Option<(usize, [f64; 2])>; 2],
        mut add: impl FnMut(usize, [f64; 2]),
    ) -> bool {
        let Some(s) = self.split.as_ref() else {
            return false;
        };
        let (size, me) = (s.size(), s.rank);
        let mut to: Vec<Vec<f64>> = vec![Vec::new(); size];
        let [ca, cb] = self.own_contacts().map(|c| c - self.cbase);
        for c in ca..cb {
            for (k, [a, b]) in terms(c).into_iter().flatten() {
                to[s.owner(k)].extend_from_slice(&[k as f64, a, b]);
            }
        }
        // Every rank's count for every rank, so each knows what it receives from whom.
        let row: Vec<f64> = to.iter().map(|v| v.len() as f64).collect();
        let mut all = vec![0.0; size * size];
        s.comm.all_gather_f64(&row, &vec![size; size], &mut all);
        let other = |r: usize, n: usize| if r == me { 0 } else { n };
        let to_n: Vec<usize> = (0..size).map(|r| other(r, to[r].len())).collect();
        let from_n: Vec<usize> = (0..size)
            .map(|r| other(r, all[r * size + me] as usize))
            .collect();
        let send: Vec<f64> = (0..size)
            .filter(|&r| r != me)
            .flat_map(|r| to[r].iter().copied())
            .collect();
        let mut recv = vec![0.0; from_n.iter().sum()];
        s.comm.exchange_f64(&send, &to_n, &mut recv, &from_n);
        let mut at = 0;
        for (r, &m) in from_n.iter().enumerate() {
            let part = if r == me {
                &to[me][..]
            } else {
                &recv[at..at + m]
            };
            at += m;
            for v in part.chunks_exact(3) {
                add(v[0] as usize, [v[1], v[2]]);
            }
        }
        true
    }

    /// The smallest of each value over the ranks (`v` itself on one rank).
    pub(super) fn min_over_ranks<const K: usize>(&self, v: [f64; K]) -> [f64; K] {
        let Some(s) = self.split.as_ref() else {
            return v;
        };
        let mut all = vec![0.0; K * s.size()];
        s.comm.all_gather_f64(&v, &vec![K; s.size()], &mut all);
        let mut out = [f64::INFINITY; K];
        for row in all.chunks_exact(K) {
            for (o, &x) in out.iter_mut().zip(row) {
                *o = o.min(x);
            }
        }
        out
    }

    /// Gives every rank every owner's values of `v` (one per particle), where each rank set
    /// those of its own particles. Nothing to do on one rank.
    pub(super) fn share_particle_values(&mut self, v: &mut Vec<f64>) {
        let Some(mut s) = self.split.take() else {
            return;
        };
        let n = self.x.len();
        let ranges: Vec<[usize; 2]> = (0..s.size()).map(|r| s.particles_of(r, n)).collect();
        let piece = s.piece;
        s.gather_pieces(
            &ranges,
            1,
            piece,
            false,
            v,
            |v, k, out| out.push(v[k]),
            |v, k, x| v[k] = x[0],
        );
        self.split = Some(s);
    }

    /// The number of ranks the run spans.
    pub fn ranks(&self) -> usize {
        self.split.as_ref().map_or(1, |s| s.size())
    }

    /// On several ranks, since the start: seconds in the per-step exchanges and the bytes
    /// this rank sent in them, and the same of the synchronisations and the chunks' moves;
    /// zeros on one rank.
    pub fn exchange_stats(&self) -> ExchangeStats {
        self.split
            .as_ref()
            .map_or(ExchangeStats::default(), |s| ExchangeStats {
                step_seconds: s.exchange_seconds,
                step_bytes: s.exchange_bytes,
                sync_seconds: s.sync_seconds,
                sync_bytes: s.sync_bytes,
            })
    }

    /// Each flag OR-ed over the ranks (an interrupt one rank saw, a checkpoint one rank's
    /// clock found due), so that every rank takes the same decision; `local` on one rank.
    pub fn agree<const K: usize>(&mut self, local: [bool; K]) -> [bool; K] {
        let Some(s) = &self.split else {
            return local;
        };
        let mut v = local.map(u64::from);
        s.comm.max_u64(&mut v);
        v.map(|b| b != 0)
    }

    /// Posts this rank's signals (an interrupt its handler saw, a checkpoint its clock finds
    /// due) for the next step, whose reduction OR-s them over the ranks with no collective of
    /// their own; [`Engine::signals`] reads the outcome after the step.
    pub fn post_signals(&mut self, local: [bool; 2]) {
        self.signals = local;
    }

    /// The signals of the last step, OR-ed over the ranks (the posted ones on one rank), so that
    /// every rank takes the same decision at the same step.
    pub fn signals(&self) -> [bool; 2] {
        self.signals
    }

    /// Keeps `particles` current on every rank after every step, as the platen particles are
    /// (for a measurement that reads a few particles every sample, as the lateral gauge).
    pub fn watch(&mut self, particles: impl IntoIterator<Item = u32>) {
        self.watched.extend(particles);
        self.watched.sort_unstable();
        self.watched.dedup();
        if let Some(mut s) = self.split.take() {
            self.plan_halo(&mut s);
            self.split = Some(s);
        }
    }

    /// The x positions, current on this rank for its own particles, its halo and the watched
    /// particles ([`Engine::watch`]), and for all after a synchronisation: for reading
    /// watched particles between synchronisations.
    pub fn x_watched(&self) -> &[f64] {
        &self.x
    }

    /// Sums of `f` over the particles or the contacts, with the bits of
    /// [`Engine::in_order_sum`]: each rank forms its own chunks' partials (a rank holds whole
    /// chunks, and their contacts), and one gather brings every chunk's partial to every rank,
    /// which adds them in chunk order. `None` on one rank or when every particle array is
    /// current and the sums are over particles only (the caller then sums itself); every rank
    /// must call it at the same point.
    pub(super) fn split_sums<const K: usize>(
        &self,
        sums: [(Over, &(dyn Fn(usize) -> f64 + Sync)); K],
    ) -> Option<[(f64, usize); K]> {
        let s = self.split.as_ref()?;
        if s.synced && sums.iter().all(|(over, _)| matches!(over, Over::Particles)) {
            return None;
        }
        // Each rank's message: per sum, per own chunk, its sum and its positive count.
        let mut partials = Vec::new();
        let mut send = Vec::new();
        for (over, f) in &sums {
            self.chunk_partials(*over, s.chunks_of(s.rank), *f, &mut partials);
            send.extend(
                partials
                    .iter()
                    .flat_map(|&(sum, count)| [sum, count as f64]),
            );
        }
        let owned = s.per_chunk(1);
        let counts = s.per_chunk(2 * K);
        let mut recv = vec![0.0; counts.iter().sum()];
        s.comm.all_gather_f64(&send, &counts, &mut recv);
        let mut out = [(0.0, 0usize); K];
        for (k, o) in out.iter_mut().enumerate() {
            partials.clear();
            let mut at = 0;
            for (&c, &m) in owned.iter().zip(&counts) {
                let part = &recv[at + 2 * c * k..at + 2 * c * (k + 1)];
                partials.extend(part.chunks_exact(2).map(|v| (v[0], v[1] as usize)));
                at += m;
            }
            *o = fold_partials(&partials);
        }
        Some(out)
    }

    /// The chunks this rank computes: all of them on one rank.
    pub(super) fn own_chunks(&self) -> [usize; 2] {
        let n = self.x.len();
        match &self.split {
            None => [0, n.div_ceil(PARTICLE_CHUNK)],
            Some(s) => s.chunks_of(s.rank),
        }
    }

    /// The particles of [`Engine::own_chunks`].
    pub(super) fn own_particles(&self) -> [usize; 2] {
        particles_in(self.own_chunks(), self.x.len())
    }

    /// Whether this is the one process or rank 0, which writes the log.
    pub(super) fn is_root(&self) -> bool {
        self.split.as_ref().is_none_or(|s| s.rank == 0)
    }

    /// Whether this rank holds the whole contact list now: one process always; on several
    /// ranks rank 0 after [`Engine::synchronize`] and before the next step (the others hold
    /// their own chunks' contacts).
    pub fn holds_contacts(&self) -> bool {
        self.split
            .as_ref()
            .is_none_or(|s| s.gathered && s.rank == 0)
    }

    /// Panics when a rank reads contacts it does not hold ([`Engine::holds_contacts`]): a
    /// program error, never user input.
    pub(super) fn assert_contacts_here(&self) {
        assert!(
            self.holds_contacts(),
            "contact list read on rank {} without it",
            self.split.as_ref().map_or(0, |s| s.rank)
        );
    }

    /// Panics when a rank reads state it does not hold: the loading loop synchronises before
    /// every read of the whole state, so this is a program error, never user input.
    pub(super) fn assert_synced(&self) {
        if let Some(s) = &self.split {
            assert!(
                s.synced,
                "engine state read on rank {} without Engine::synchronize_particles",
                s.rank
            );
        }
    }

    /// Makes the particle arrays (state and forces) current on every rank and gives rank 0
    /// the whole contact list, which a checkpoint saves (a collective: every rank calls it at
    /// the same point). Nothing to do on one rank or when nothing moved since the last one.
    pub fn synchronize(&mut self) {
        self.synchronize_parts(true);
    }

    /// The particle arrays of [`Engine::synchronize`] alone: what a particle frame, a stress
    /// sample and the bond frames ([`Engine::bond_forces`] gathers the bonds' forces itself)
    /// need.
    pub fn synchronize_particles(&mut self) {
        self.synchronize_parts(false);
    }

    fn synchronize_parts(&mut self, contacts: bool) {
        let Some(mut s) = self.split.take() else {
            return;
        };
        let t = Instant::now();
        if !s.synced {
            self.gather_particles(&mut s);
            s.synced = true;
        }
        if contacts && !s.gathered {
            self.gather_contacts(&mut s);
            s.gathered = true;
        }
        s.sync_seconds += t.elapsed().as_secs_f64();
        self.split = Some(s);
    }

    /// Before a rebuild on several ranks: the positions the rebuild reads. Each rank gathers
    /// its own chunks' bounding boxes (of the centres) and whether a particle of theirs is
    /// within a platen contact's reach, and receives from their owners the positions of every
    /// chunk within a contact's reach of one of its own (`2 R_max + skin` between the boxes)
    /// or of a platen. Those chunks and its own are `grid.live`, which the search, the binning
    /// and the platen contacts read; every other particle is out of reach of them. The rest of
    /// the state (velocities, forces, histories) stays with its owner, and only the chunks that
    /// change hands move ([`Engine::balance_split`]).
    pub(super) fn gather_positions(&mut self) {
        let n = self.x.len();
        let mut live = std::mem::take(&mut self.grid.live);
        live.clear();
        let mut s = match self.split.take() {
            Some(s) if !s.synced => s,
            other => {
                self.split = other;
                live.push([0, n]);
                self.grid.live = live;
                return;
            }
        };
        let t = Instant::now();
        let (size, me) = (s.size(), s.rank);
        let span = |q: usize| particles_in([q, q + 1], n);
        let reach = self.skin + self.platen_cap;
        let [qa, qb] = s.chunks_of(me);
        s.send.clear();
        for q in qa..qb {
            let [p0, p1] = span(q);
            let b = super::neighbors::centre_box(&self.x, &self.y, p0..p1);
            let near = self.platens.installed && (p0..p1).any(|k| self.wall_gap(k) < reach);
            s.send
                .extend_from_slice(&[b[0], b[1], b[2], b[3], f64::from(u8::from(near))]);
        }
        let counts = s.per_chunk(BOX);
        let chunks = n.div_ceil(PARTICLE_CHUNK);
        s.boxes.resize(BOX * chunks, 0.0);
        s.comm.all_gather_f64(&s.send, &counts, &mut s.boxes);
        s.sync_bytes += 8 * s.send.len() as u64;
        let h = 2.0 * self.max_radius + self.skin;
        let boxes = &s.boxes;
        let needs = |own: [usize; 2], q: usize| reads_chunk(boxes, own, q, h);
        let mut to_n = vec![0; size];
        let mut from_n = vec![0; size];
        let mut send = std::mem::take(&mut s.send);
        send.clear();
        for r in (0..size).filter(|&r| r != me) {
            let theirs = s.chunks_of(r);
            for q in (qa..qb).filter(|&q| needs(theirs, q)) {
                let [p0, p1] = span(q);
                to_n[r] += 2 * (p1 - p0);
                for k in p0..p1 {
                    send.extend_from_slice(&[self.x[k], self.y[k]]);
                }
            }
        }
        let mut read: Vec<usize> = Vec::new();
        for src in (0..size).filter(|&r| r != me) {
            let [sa, sb] = s.chunks_of(src);
            for q in (sa..sb).filter(|&q| needs([qa, qb], q)) {
                let [p0, p1] = span(q);
                from_n[src] += 2 * (p1 - p0);
                read.push(q);
            }
        }
        s.recv.resize(from_n.iter().sum(), 0.0);
        s.comm.exchange_f64(&send, &to_n, &mut s.recv, &from_n);
        s.sync_bytes += 8 * send.len() as u64;
        s.send = send;
        // Received in rank order, then chunk order: the chunk order, as ranks own runs of them.
        let mut v = &s.recv[..];
        for &q in &read {
            let [p0, p1] = span(q);
            for k in p0..p1 {
                [self.x[k], self.y[k]] = [v[0], v[1]];
                v = &v[2..];
            }
        }
        read.extend(qa..qb);
        read.sort_unstable();
        for q in read {
            let [p0, p1] = span(q);
            match live.last_mut() {
                Some(last) if last[1] == p0 => last[1] = p1,
                _ => live.push([p0, p1]),
            }
        }
        self.grid.live = live;
        s.sync_seconds += t.elapsed().as_secs_f64();
        self.split = Some(s);
    }

    fn gather_particles(&mut self, s: &mut Split) {
        let n = self.x.len();
        let ranges: Vec<[usize; 2]> = (0..s.size()).map(|r| s.particles_of(r, n)).collect();
        s.gather_pieces(
            &ranges,
            FULL,
            s.piece,
            false,
            self,
            |e, p, out| {
                out.extend_from_slice(&[
                    e.x[p],
                    e.y[p],
                    e.vx[p],
                    e.vy[p],
                    e.omega[p],
                    e.theta[p],
                    e.fx[p],
                    e.fy[p],
                    e.torque[p],
                    e.x_ref[p],
                    e.y_ref[p],
                ])
            },
            |e, p, v| {
                e.x[p] = v[0];
                e.y[p] = v[1];
                e.vx[p] = v[2];
                e.vy[p] = v[3];
                e.omega[p] = v[4];
                e.theta[p] = v[5];
                e.fx[p] = v[6];
                e.fy[p] = v[7];
                e.torque[p] = v[8];
                e.x_ref[p] = v[9];
                e.y_ref[p] = v[10];
            },
        );
    }

    /// In a rebuild, once each rank has merged its own chunks' blocks: every chunk's contact
    /// count, from its blocks on one rank, and gathered from every rank on several (each
    /// rank's chunks in order, so the list keeps one numbering for the whole specimen). On
    /// several ranks the other ranks' part of the list is stale from here on.
    pub(super) fn chunk_counts(&mut self, [q0, q1]: [usize; 2]) -> Vec<u32> {
        let counts = self.grid.blocks.iter().map(|b| b.pairs.len() as u32);
        let Some(s) = self.split.as_mut() else {
            return counts.collect();
        };
        s.synced = false;
        s.gathered = false;
        s.gather_chunks(counts.skip(q0).take(q1 - q0))
    }

    /// In an index of the contacts: every chunk's count of cross slots, from `own` (those of
    /// the own chunks `q0..q1` current), gathered on several ranks.
    pub(super) fn chunk_cross_counts(&mut self, [q0, q1]: [usize; 2], own: Vec<u32>) -> Vec<u32> {
        match self.split.as_mut() {
            None => own,
            Some(s) => s.gather_chunks(own[q0..q1].iter().copied()),
        }
    }

    /// In an index of the contacts on several ranks, from the cross slots of the own chunks
    /// (their j in slot order, the first slot `e0`): the slots each rank writes for another's
    /// particles go to that rank as (slot, j), so that both plan the step's exchange of them
    /// in slot order; then the halo follows from them and from the own contacts, and unless
    /// every array is current, every rank gets its new halo's state. Returns the (slot, j)
    /// the other ranks' contacts write for this rank's particles, in slot order. Nothing on
    /// one rank.
    pub(super) fn trade_slots(&mut self, slot_j: &[u32], e0: u32) -> Vec<[u32; 2]> {
        let Some(mut s) = self.split.take() else {
            return Vec::new();
        };
        let t = Instant::now();
        let (size, me) = (s.size(), s.rank);
        let mut to: Vec<Vec<u32>> = vec![Vec::new(); size];
        let mut to_j: Vec<Vec<u32>> = vec![Vec::new(); size];
        for (k, &j) in slot_j.iter().enumerate() {
            let r = s.owner(j as usize);
            if r != me {
                to[r].push(e0 + k as u32);
                to_j[r].push(j);
            }
        }
        // How many each rank sends each: every rank's (destination, count) for the ranks it
        // sends to, a few neighbours each, so this grows with the ranks, not their square.
        let row: Vec<f64> = to
            .iter()
            .enumerate()
            .filter(|(_, v)| !v.is_empty())
            .flat_map(|(r, v)| [r as f64, v.len() as f64])
            .collect();
        let mut lens = Vec::new();
        s.comm.all_gather_len(row.len(), &mut lens);
        let mut rows = vec![0.0; lens.iter().sum()];
        s.comm.all_gather_f64(&row, &lens, &mut rows);
        let mut from_n = vec![0; size];
        let mut at = 0;
        for (src, &m) in lens.iter().enumerate() {
            for d in rows[at..at + m].chunks_exact(2) {
                if d[0] as usize == me {
                    from_n[src] = 2 * d[1] as usize;
                }
            }
            at += m;
        }
        let to_n: Vec<usize> = to.iter().map(|v| 2 * v.len()).collect();
        s.send.clear();
        for (e, j) in to.iter().zip(&to_j) {
            for (&e, &j) in e.iter().zip(j) {
                s.send.extend_from_slice(&[f64::from(e), f64::from(j)]);
            }
        }
        s.recv.resize(from_n.iter().sum(), 0.0);
        s.comm.exchange_f64(&s.send, &to_n, &mut s.recv, &from_n);
        s.sync_bytes += 8 * (s.send.len() + row.len()) as u64;
        let given: Vec<[u32; 2]> = s
            .recv
            .chunks_exact(2)
            .map(|v| [v[0] as u32, v[1] as u32])
            .collect();
        s.slot_send = to.concat();
        s.slot_send_n = to.iter().map(|v| 3 * v.len()).collect();
        s.slot_recv = given.iter().map(|g| g[0]).collect();
        s.slot_recv_j = given.iter().map(|g| g[1]).collect();
        s.slot_recv_n = from_n.iter().map(|&m| 3 * (m / 2)).collect();
        self.plan_halo(&mut s);
        if !s.synced {
            let sent = self.send_state(&mut s);
            s.sync_bytes += 8 * sent as u64;
        }
        s.sync_seconds += t.elapsed().as_secs_f64();
        self.split = Some(s);
        given
    }

    /// Calls `f(k, forces)` once for every intact bond k on the rank that reads the bonds:
    /// every bond on one process or where rank 0 holds the whole list (rank 0's calls only);
    /// else, a collective in which every rank sends rank 0 its own contacts' bond and forces
    /// (4 values a contact, not the whole contact), and rank 0 calls `f` for each.
    pub(super) fn visit_bond_forces(&mut self, mut f: impl FnMut(usize, BondForces)) {
        let intact = |e: &Engine, k: usize| {
            e.bond_state[k] == BOND_INTACT && !super::is_rigid_bond(&e.bond_rigid, k)
        };
        let mut s = match self.split.take() {
            Some(s) if !s.gathered => s,
            other => {
                self.split = other;
                if self.holds_contacts() {
                    for k in (0..self.bond_state.len()).filter(|&k| intact(self, k)) {
                        f(k, self.hist[self.bond_contact[k] as usize].bond);
                    }
                }
                return;
            }
        };
        let t = Instant::now();
        let ranges = self.contact_ranges(&s);
        let bond = |e: &Engine, c: usize| {
            let k = e.bond_of[c];
            (k != NO_BOND && intact(e, k as usize)).then_some(k as usize)
        };
        if s.rank == 0 {
            // Its own contacts only: after a checkpoint's synchronisation its arrays still
            // hold the others', stale, until the next rebuild.
            let [ca, cb] = ranges[0].map(|c| c - self.cbase);
            for c in ca..cb {
                if let Some(k) = bond(self, c) {
                    f(k, self.hist[c].bond);
                }
            }
        }
        let piece = s.piece;
        let mut state = (&*self, &mut f);
        s.gather_pieces(
            &ranges,
            BOND,
            piece,
            true,
            &mut state,
            |(e, _), c, out| {
                let h = e.hist[c - e.cbase].bond;
                let k = bond(e, c - e.cbase).map_or(-1.0, |k| k as f64);
                out.extend_from_slice(&[k, h.fn_, h.fs, h.m]);
            },
            |(_, f), _, v| {
                if v[0] >= 0.0 {
                    let (fn_, fs, m) = (v[1], v[2], v[3]);
                    f(v[0] as usize, BondForces { fn_, fs, m });
                }
            },
        );
        s.sync_seconds += t.elapsed().as_secs_f64();
        self.split = Some(s);
    }

    /// Each rank's own contacts, by their whole-list numbers.
    fn contact_ranges(&self, s: &Split) -> Vec<[usize; 2]> {
        let n = self.x.len();
        (0..s.size())
            .map(|r| s.particles_of(r, n).map(|p| self.contact_start[p] as usize))
            .collect()
    }

    /// Every rank's part of the contact list (pairs, classes, flags, bonds, histories,
    /// reference gaps) to rank 0, which then holds and indexes the whole list until the next
    /// step (its arrays keep it, stale but for its own chunks, until the next rebuild): only
    /// rank 0 reads the others' contacts (a checkpoint), and the other ranks hold their own
    /// part.
    fn gather_contacts(&mut self, s: &mut Split) {
        let ranges = self.contact_ranges(s);
        if s.rank == 0 {
            let nc = self.num_contacts();
            self.pairs.resize(nc, [0; 2]);
            self.class.resize(nc, 0);
            self.flags.resize(nc, 0);
            self.bond_of.resize(nc, NO_BOND);
            self.hist.resize(nc, History::default());
            self.g0.resize(nc, 0.0);
        }
        s.gather_pieces(
            &ranges,
            CONTACT,
            s.piece,
            true,
            self,
            |e, c, out| out.extend_from_slice(&contact_values(e, c - e.cbase)),
            set_contact,
        );
        if s.rank == 0 {
            self.count_runs();
            self.point_bonds(0..self.pairs.len());
        }
    }

    /// In a rebuild, once every chunk's contacts are numbered: the chunks of each rank,
    /// balanced by their contacts, and the chunks that change hands move to their new owners.
    /// Nothing to do on one rank.
    pub(super) fn balance_split(&mut self) {
        let Some(mut s) = self.split.take() else {
            return;
        };
        let bounds = balanced_bounds(&self.contact_start, s.size());
        #[cfg(test)]
        let bounds = s.forced.take().unwrap_or(bounds);
        let old = std::mem::replace(&mut s.bounds, bounds);
        if !s.synced && !old.is_empty() && old != s.bounds {
            self.move_chunks(&mut s, &old);
        }
        self.split = Some(s);
    }

    /// Sends each chunk that `old` gave to one rank and `s.bounds` to another from the first
    /// to the second: its particles' state but the positions (every rank has those at a
    /// rebuild) and its contacts (pairs, classes, flags, bonds, histories, reference gaps).
    /// Both sides find the same chunks from the two bounds, in rank order, then chunk order.
    fn move_chunks(&mut self, s: &mut Split, old: &[usize]) {
        let t = Instant::now();
        let (size, me, n) = (s.size(), s.rank, self.x.len());
        let meet =
            |a: [usize; 2], b: [usize; 2]| [a[0].max(b[0]), a[1].min(b[1]).max(a[0].max(b[0]))];
        let range = |b: &[usize], r: usize| [b[r], b[r + 1]];
        let particles = |chunks: [usize; 2]| particles_in(chunks, n);
        let cs = &self.contact_start;
        let values =
            |[pa, pb]: [usize; 2]| MOVED * (pb - pa) + CONTACT * (cs[pb] - cs[pa]) as usize;
        let mut to_n = vec![0; size];
        let mut from_n = vec![0; size];
        s.send.clear();
        for r in (0..size).filter(|&r| r != me) {
            let out = particles(meet(range(old, me), range(&s.bounds, r)));
            to_n[r] = values(out);
            let [pa, pb] = out;
            for p in pa..pb {
                s.send.extend_from_slice(&[
                    self.vx[p],
                    self.vy[p],
                    self.omega[p],
                    self.theta[p],
                    self.fx[p],
                    self.fy[p],
                    self.torque[p],
                ]);
            }
            for c in cs[pa] as usize..cs[pb] as usize {
                s.send
                    .extend_from_slice(&contact_values(self, c - self.cbase));
            }
            from_n[r] = values(particles(meet(range(old, r), range(&s.bounds, me))));
        }
        s.recv.resize(from_n.iter().sum(), 0.0);
        s.comm.exchange_f64(&s.send, &to_n, &mut s.recv, &from_n);
        let own = particles(range(&s.bounds, me));
        self.rebase_contacts(own.map(|p| self.contact_start[p] as usize));
        let mut v = &s.recv[..];
        for r in (0..size).filter(|&r| r != me) {
            let [pa, pb] = particles(meet(range(old, r), range(&s.bounds, me)));
            for p in pa..pb {
                [
                    self.vx[p],
                    self.vy[p],
                    self.omega[p],
                    self.theta[p],
                    self.fx[p],
                    self.fy[p],
                    self.torque[p],
                ] = [v[0], v[1], v[2], v[3], v[4], v[5], v[6]];
                v = &v[MOVED..];
            }
            let [ca, cb] = [pa, pb].map(|p| self.contacts_from(p));
            for c in ca..cb {
                set_contact(self, c, v);
                v = &v[CONTACT..];
            }
            self.point_bonds(ca..cb);
        }
        s.sync_seconds += t.elapsed().as_secs_f64();
        s.sync_bytes += 8 * s.send.len() as u64;
    }

    /// Makes the contact arrays hold contacts `ca..cb` (a rank's own chunks' after a chunk
    /// changed hands, or at the split): those it held of them stay, the rest are left for the
    /// caller to fill.
    pub(super) fn rebase_contacts(&mut self, [ca, cb]: [usize; 2]) {
        let from = self.cbase;
        rebase(&mut self.pairs, from, [ca, cb], [0; 2]);
        rebase(&mut self.class, from, [ca, cb], 0);
        rebase(&mut self.flags, from, [ca, cb], 0);
        rebase(&mut self.bond_of, from, [ca, cb], NO_BOND);
        rebase(&mut self.hist, from, [ca, cb], History::default());
        rebase(&mut self.g0, from, [ca, cb], 0.0);
        self.cbase = ca;
    }

    /// The halo and the shared particles, from the own contacts (the j they read that other
    /// ranks own) and the cross slots other ranks' contacts write here (the own particles
    /// they read).
    fn plan_halo(&self, s: &mut Split) {
        let (size, me, n) = (s.size(), s.rank, self.x.len());
        let mut shared: Vec<u32> = self.walls.iter().map(|w| w.particle).collect();
        shared.extend_from_slice(&self.watched);
        shared.sort_unstable();
        shared.dedup();
        let mut at: Vec<usize> = (0..size)
            .map(|r| {
                let a = s.particles_of(r, n)[0];
                shared.partition_point(|&p| (p as usize) < a)
            })
            .collect();
        at.push(shared.len());
        s.shared_n = at.windows(2).map(|w| HALO * (w[1] - w[0])).collect();
        s.shared_at = at;
        let not_shared = |j: &u32| shared.binary_search(j).is_err();
        // The particles this rank reads, does not own, and does not get as shared.
        let [a, b] = s.particles_of(me, n);
        let [ca, cb] = [a, b].map(|p| self.contacts_from(p));
        let mut need: Vec<u32> = self.pairs[ca..cb]
            .iter()
            .map(|p| p[1])
            .filter(|&j| j as usize >= b && not_shared(&j))
            .collect();
        need.sort_unstable();
        need.dedup();
        s.halo_send.clear();
        s.halo_send_n.clear();
        s.halo_recv.clear();
        s.halo_recv_n.clear();
        // Those each rank reads of this one's: the j of the slots it writes here.
        let mut from = 0;
        for r in 0..size {
            let m = s.slot_recv_n.get(r).map_or(0, |&m| m / 3);
            let mut mine: Vec<u32> = s.slot_recv_j[from..from + m]
                .iter()
                .copied()
                .filter(not_shared)
                .collect();
            from += m;
            mine.sort_unstable();
            mine.dedup();
            s.halo_send.extend_from_slice(&mine);
            s.halo_send_n.push(HALO * mine.len());
        }
        for src in 0..size {
            let before = s.halo_recv.len();
            if src != me {
                let theirs: Vec<u32> = need
                    .iter()
                    .copied()
                    .filter(|&p| s.owner(p as usize) == src)
                    .collect();
                s.halo_recv.extend_from_slice(&theirs);
            }
            s.halo_recv_n.push(HALO * (s.halo_recv.len() - before));
        }
        s.shared = shared;
    }

    /// Sends the cross slots this rank wrote for other ranks' particles and receives theirs.
    pub(super) fn exchange_slots(&mut self) {
        let Some(s) = self.split.as_mut() else {
            return;
        };
        let t = Instant::now();
        s.send.clear();
        for &e in &s.slot_send {
            s.send.extend_from_slice(&self.out[e as usize]);
        }
        s.recv.resize(3 * s.slot_recv.len(), 0.0);
        s.comm
            .exchange_f64(&s.send, &s.slot_send_n, &mut s.recv, &s.slot_recv_n);
        for (&slot, v) in s.slot_recv.iter().zip(s.recv.chunks_exact(3)) {
            self.out[slot as usize] = [v[0], v[1], v[2]];
        }
        let sent = s.send.len();
        s.count(t, sent);
    }

    /// The exchanges after the integration: the own halo particles to the ranks that read
    /// them; the own shared particles to every rank; in one reduction, the largest squared
    /// displacement (the maximum of its bits, as values >= 0 order as their bits do), the bad
    /// flag, the posted signals and the break count, which sets the signals;
    /// then, where any rank broke a bond, every rank's breaks, resolved in rank order (contact
    /// order). Returns the displacement and the flag. Nothing is done on one rank.
    pub(super) fn exchange_after(&mut self, max_disp2: f64, bad: bool) -> (f64, bool) {
        let Some(mut s) = self.split.take() else {
            return (max_disp2, bad);
        };
        let t = Instant::now();
        let mut sent = self.send_state(&mut s);
        let [qa, qb] = s.chunks_of(s.rank);
        let mut own = std::mem::take(&mut s.own_breaks);
        own.clear();
        for q in qa..qb {
            for k in 0..self.break_bufs[q].len() {
                let b = self.break_bufs[q][k];
                let bond = self.unbond(b.contact as usize);
                own.extend_from_slice(&encode_break(bond, &b));
            }
            self.break_bufs[q].clear();
        }
        // Every value is below 2^63 (the displacement's bits are those of a value >= 0), so the
        // maximum is the same whether the MPI library compares them as signed or unsigned.
        let mut r: [u64; REDUCED] = [
            max_disp2.to_bits(),
            u64::from(bad),
            u64::from(self.signals[0]),
            u64::from(self.signals[1]),
            own.len() as u64,
        ];
        s.comm.max_u64(&mut r);
        sent += REDUCED;
        self.signals = [r[2] != 0, r[3] != 0];
        let mut breaks = std::mem::take(&mut s.breaks);
        breaks.clear();
        if r[4] > 0 {
            let mut counts = std::mem::take(&mut s.break_counts);
            s.comm.all_gather_len(own.len(), &mut counts);
            s.recv.resize(counts.iter().sum(), 0.0);
            s.comm.all_gather_f64(&own, &counts, &mut s.recv);
            sent += 1 + own.len();
            breaks.extend(s.recv.chunks_exact(BREAK).map(decode_break));
            s.break_counts = counts;
        }
        s.own_breaks = own;
        s.count(t, sent);
        // The state moved: only the own, halo and shared particles are current now.
        s.synced = false;
        s.gathered = false;
        self.split = Some(s);
        for &(bond, failure, at) in &breaks {
            self.record_break(bond, failure, at);
        }
        if let Some(s) = self.split.as_mut() {
            s.breaks = breaks;
        }
        (f64::from_bits(r[0]), r[1] != 0)
    }
}

impl Engine {
    /// The own halo particles' state to the ranks that read them, and the own shared
    /// particles' to every rank. Returns the values sent.
    fn send_state(&mut self, s: &mut Split) -> usize {
        let me = s.rank;
        let state = |e: &Engine, p: u32, out: &mut Vec<f64>| {
            let p = p as usize;
            out.extend_from_slice(&[e.x[p], e.y[p], e.vx[p], e.vy[p], e.omega[p]]);
        };
        let set = |e: &mut Engine, p: u32, v: &[f64]| {
            let p = p as usize;
            [e.x[p], e.y[p], e.vx[p], e.vy[p], e.omega[p]] = [v[0], v[1], v[2], v[3], v[4]];
        };
        s.send.clear();
        for &p in &s.halo_send {
            state(self, p, &mut s.send);
        }
        s.recv.resize(HALO * s.halo_recv.len(), 0.0);
        s.comm
            .exchange_f64(&s.send, &s.halo_send_n, &mut s.recv, &s.halo_recv_n);
        for (&p, v) in s.halo_recv.iter().zip(s.recv.chunks_exact(HALO)) {
            set(self, p, v);
        }
        let mut sent = s.send.len();
        let [a, b] = [s.shared_at[me], s.shared_at[me + 1]];
        if !s.shared.is_empty() {
            s.send.clear();
            for &p in &s.shared[a..b] {
                state(self, p, &mut s.send);
            }
            s.recv.resize(HALO * s.shared.len(), 0.0);
            s.comm.all_gather_f64(&s.send, &s.shared_n, &mut s.recv);
            sent += s.send.len();
            for (k, (&p, v)) in s.shared.iter().zip(s.recv.chunks_exact(HALO)).enumerate() {
                if !(a..b).contains(&k) {
                    set(self, p, v);
                }
            }
        }
        sent
    }
}

/// What a split sum runs over.
#[derive(Clone, Copy)]
pub(super) enum Over {
    Particles,
    Contacts,
}

/// Whether a rank that owns chunks `[ra, rb)` reads the positions of chunk `q` at a rebuild,
/// from every chunk's box in `boxes` ([`BOX`] values each): where `q` is another rank's and
/// near a platen, or its box is closer than `h` (a contact's largest reach between centres)
/// to an own chunk's box on both axes, so that a pair between the two may be closer than `h`.
fn reads_chunk(boxes: &[f64], [ra, rb]: [usize; 2], q: usize, h: f64) -> bool {
    let bx = |q: usize| &boxes[BOX * q..BOX * q + BOX];
    let close = |p: usize| {
        let (a, b) = (bx(p), bx(q));
        a[0] - b[1] < h && b[0] - a[1] < h && a[2] - b[3] < h && b[2] - a[3] < h
    };
    !(ra..rb).contains(&q) && (bx(q)[4] != 0.0 || (ra..rb).any(close))
}

/// The particles of chunks `[qa, qb)` among `n`.
pub(super) fn particles_in([qa, qb]: [usize; 2], n: usize) -> [usize; 2] {
    [(qa * PARTICLE_CHUNK).min(n), (qb * PARTICLE_CHUNK).min(n)]
}

/// `v`, which holds items `from..from + v.len()`, made to hold items `ca..cb` (new ones
/// `fresh`), in a new allocation of that size.
fn rebase<T: Copy>(v: &mut Vec<T>, from: usize, [ca, cb]: [usize; 2], fresh: T) {
    let mut w = vec![fresh; cb - ca];
    let [a, b] = [ca.max(from), cb.min(from + v.len())];
    if a < b {
        w[a - ca..b - ca].copy_from_slice(&v[a - from..b - from]);
    }
    *v = w;
}

/// The contact at `c` in the arrays as the values it travels as (each exact in an f64), and
/// back.
fn contact_values(e: &Engine, c: usize) -> [f64; CONTACT] {
    let h = &e.hist[c];
    [
        f64::from(e.pairs[c][0]),
        f64::from(e.pairs[c][1]),
        f64::from(u32::from(e.class[c]) | u32::from(e.flags[c]) << 8),
        f64::from(e.bond_of[c]),
        h.fs,
        h.bond.fn_,
        h.bond.fs,
        h.bond.m,
        e.g0[c],
    ]
}

fn set_contact(e: &mut Engine, c: usize, v: &[f64]) {
    e.pairs[c] = [v[0] as u32, v[1] as u32];
    let kind = v[2] as u32;
    e.class[c] = kind as u8;
    e.flags[c] = (kind >> 8) as u8;
    e.bond_of[c] = v[3] as u32;
    let h = &mut e.hist[c];
    [h.fs, h.bond.fn_, h.bond.fs, h.bond.m] = [v[4], v[5], v[6], v[7]];
    e.g0[c] = v[8];
}

/// A raw break of bond `bond` as the values it travels as, and back as the bond, the failure
/// and where.
fn encode_break(bond: u32, b: &RawBreak) -> [f64; BREAK] {
    [
        f64::from(bond),
        f64::from(b.failure.mode.state_code()),
        b.failure.sigma,
        b.failure.tau,
        b.at[0],
        b.at[1],
        b.at[2],
    ]
}

fn decode_break(v: &[f64]) -> Break {
    let failure = Failure {
        mode: if v[1] == f64::from(FailureMode::Tensile.state_code()) {
            FailureMode::Tensile
        } else {
            FailureMode::Shear
        },
        sigma: v[2],
        tau: v[3],
    };
    (v[0] as u32, failure, [v[4], v[5], v[6]])
}

/// Energy tracking refused on `ranks` ranks: it is kept on one.
pub(crate) fn energy_refused(ranks: usize) -> Error {
    Error::Ranks {
        ranks,
        key: "recording.energy".into(),
        got: "true".into(),
        allowed: "energy is tracked on one rank only (set it to false)".into(),
    }
}

/// The first chunk of each rank and the end, so that each gets about the same number of
/// contacts plus particles (the two passes' work), and every rank at least one chunk while
/// there are chunks left.
fn balanced_bounds(contact_start: &[u32], ranks: usize) -> Vec<usize> {
    let n = contact_start.len() - 1;
    let chunks = n.div_ceil(PARTICLE_CHUNK);
    let work = |q: usize| {
        let (a, b) = (q * PARTICLE_CHUNK, ((q + 1) * PARTICLE_CHUNK).min(n));
        (contact_start[b] - contact_start[a]) as u64 + (b - a) as u64
    };
    let total: u64 = (0..chunks).map(work).sum();
    let mut bounds = vec![0usize];
    let mut acc = 0u64;
    let mut q = 0;
    for r in 1..ranks {
        let target = total * r as u64 / ranks as u64;
        let first = q;
        while q < chunks && acc + work(q) / 2 < target {
            acc += work(q);
            q += 1;
        }
        // At least one chunk per rank while chunks remain.
        if q == first && q < chunks {
            acc += work(q);
            q += 1;
        }
        bounds.push(q);
    }
    bounds.push(chunks);
    bounds
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Loads `e` between the platens until it has rebuilt its list `k` times more; returns
    /// the rebuild count it started from.
    fn load_for_rebuilds(e: &mut Engine, k: u64) -> u64 {
        e.install_platens();
        e.set_platen_velocity(2.0);
        let first = e.rebuild_count();
        while e.rebuild_count() < first + k {
            e.step().expect("step");
        }
        first
    }

    thread_local! {
        /// The bounds the next split on this thread starts from instead of the particles'
        /// balance (a test's chunk moves at the first search).
        pub(super) static FIRST_BOUNDS: std::cell::RefCell<Option<Vec<usize>>> =
            const { std::cell::RefCell::new(None) };
    }

    #[test]
    fn bounds_cover_every_chunk_once_in_order_and_balance_the_work() {
        // 8 chunks of 2048 particles, 10 contacts each, but chunk 0 has 1000.
        let n = 8 * PARTICLE_CHUNK;
        let mut cs = vec![0u32; n + 1];
        for p in 0..n {
            let c = if p < PARTICLE_CHUNK { 1000 } else { 10 };
            cs[p + 1] = cs[p] + c;
        }
        for ranks in 1..=4 {
            let b = balanced_bounds(&cs, ranks);
            assert_eq!(b.len(), ranks + 1);
            assert_eq!((b[0], b[ranks]), (0, 8));
            assert!(b.windows(2).all(|w| w[0] < w[1]), "{b:?}");
        }
        // Chunk 0 holds most of the work: rank 0 gets it alone.
        assert_eq!(balanced_bounds(&cs, 2), vec![0, 1, 8]);
    }

    /// Ranks as threads of one process, for the collectives' tests.
    struct ThreadComm {
        rank: usize,
        size: usize,
        slots: Arc<std::sync::Mutex<Vec<Vec<f64>>>>,
        barrier: Arc<Rendezvous>,
    }

    /// A barrier that gives up: ranks that disagree on their collectives (or one that
    /// panicked) fail the test instead of leaving the others waiting for ever.
    struct Rendezvous {
        size: usize,
        /// Ranks arrived, and the generation (how many times all arrived).
        state: std::sync::Mutex<(usize, u64)>,
        all_here: std::sync::Condvar,
    }

    impl Rendezvous {
        /// Far longer than any test's work between two collectives.
        const PATIENCE: std::time::Duration = std::time::Duration::from_secs(60);

        fn wait(&self, rank: usize) {
            let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
            let generation = st.1;
            st.0 += 1;
            if st.0 == self.size {
                *st = (0, generation + 1);
                self.all_here.notify_all();
                return;
            }
            let (_st, waited) = self
                .all_here
                .wait_timeout_while(st, Self::PATIENCE, |st| st.1 == generation)
                .unwrap_or_else(|e| e.into_inner());
            assert!(
                !waited.timed_out(),
                "rank {rank}: the other ranks did not reach this collective within {:?} (they \
                 disagree on the collectives, or one failed)",
                Self::PATIENCE
            );
        }
    }

    impl ThreadComm {
        fn world(size: usize) -> Vec<ThreadComm> {
            let slots = Arc::new(std::sync::Mutex::new(vec![Vec::new(); size]));
            let barrier = Arc::new(Rendezvous {
                size,
                state: std::sync::Mutex::new((0, 0)),
                all_here: std::sync::Condvar::new(),
            });
            (0..size)
                .map(|rank| ThreadComm {
                    rank,
                    size,
                    slots: slots.clone(),
                    barrier: barrier.clone(),
                })
                .collect()
        }

        /// Every rank's `v`, in rank order.
        fn share(&self, v: &[f64]) -> Vec<Vec<f64>> {
            let lock = || self.slots.lock().unwrap_or_else(|e| e.into_inner());
            lock()[self.rank] = v.to_vec();
            self.barrier.wait(self.rank);
            let all = lock().clone();
            self.barrier.wait(self.rank);
            all
        }
    }

    impl Comm for ThreadComm {
        fn rank(&self) -> usize {
            self.rank
        }
        fn size(&self) -> usize {
            self.size
        }
        fn all_gather_f64(&self, send: &[f64], counts: &[usize], recv: &mut [f64]) {
            assert_eq!(send.len(), counts[self.rank]);
            let all = self.share(send);
            recv.copy_from_slice(&all.concat());
        }
        fn all_gather_len(&self, n: usize, out: &mut Vec<usize>) {
            out.clear();
            out.extend(self.share(&[n as f64]).iter().map(|v| v[0] as usize));
        }
        fn exchange_f64(&self, send: &[f64], to: &[usize], recv: &mut [f64], from: &[usize]) {
            let sends = self.share(send);
            let tos = self.share(&to.iter().map(|&c| c as f64).collect::<Vec<_>>());
            let mut at = 0;
            for ((s, t), &m) in sends.iter().zip(&tos).zip(from) {
                let start = t[..self.rank].iter().sum::<f64>() as usize;
                recv[at..at + m].copy_from_slice(&s[start..start + m]);
                at += m;
            }
        }
        fn max_u64(&self, v: &mut [u64]) {
            // Carried as f64 bits, so that every u64 (a displacement's bits) comes through.
            let f: Vec<f64> = v.iter().map(|&x| f64::from_bits(x)).collect();
            for other in self.share(&f) {
                for (a, b) in v.iter_mut().zip(other) {
                    *a = (*a).max(b.to_bits());
                }
            }
        }
        fn barrier(&self) {
            self.barrier.wait(self.rank);
        }
        fn abort(&self, code: i32) -> ! {
            panic!("rank {} aborted with {code}", self.rank)
        }
    }

    /// A synchronisation in pieces: every rank ends with every rank's items, whatever the
    /// piece size (one item, a few, more than any rank holds) and with empty ranks.
    #[test]
    fn pieces_of_a_gather_bring_every_ranks_items_to_every_rank() {
        let ranges = [[0, 7], [7, 7], [7, 30], [30, 31]];
        for (piece, to_root) in [1, 3, 8, 100]
            .into_iter()
            .flat_map(|p| [(p, false), (p, true)])
        {
            std::thread::scope(|sc| {
                for comm in ThreadComm::world(ranges.len()) {
                    sc.spawn(move || {
                        let rank = comm.rank;
                        let mut split = Split::new(Arc::new(comm));
                        // Rank r knows its own items (2 values each); the rest is stale.
                        let mut v = vec![-1.0; 2 * 31];
                        let [a, b] = ranges[rank];
                        for k in a..b {
                            v[2 * k] = k as f64;
                            v[2 * k + 1] = 0.5 + k as f64;
                        }
                        split.gather_pieces(
                            &ranges,
                            2,
                            piece,
                            to_root,
                            &mut v[..],
                            |v, k, out| out.extend_from_slice(&v[2 * k..2 * k + 2]),
                            |v, k, x| v[2 * k..2 * k + 2].copy_from_slice(x),
                        );
                        for k in 0..31 {
                            // A gather to the root leaves the others' items stale elsewhere.
                            let want = if to_root && rank != 0 && !(a..b).contains(&k) {
                                (-1.0, -1.0)
                            } else {
                                (k as f64, 0.5 + k as f64)
                            };
                            assert_eq!(
                                (v[2 * k], v[2 * k + 1]),
                                want,
                                "piece {piece}, to root {to_root}, rank {rank}, item {k}"
                            );
                        }
                    });
                }
            });
        }
    }

    /// After rebuilds in a breaking, moving specimen of five chunks split over two ranks (each
    /// finding its own chunks' contacts), and a synchronisation, every rank holds the state
    /// the single process has, and rank 0 its whole list and histories, rank 1 its own part of
    /// them; also after a chunk changes hands between rebuilds, its state and histories moved
    /// (forced here: this run's balance never moves a bound).
    #[test]
    fn a_rebuild_on_two_ranks_leaves_every_rank_the_single_process_arrays() {
        let (p, s) = super::super::neighbors::breaking_case();
        let run = |comm: Option<ThreadComm>| {
            let mut e = Engine::new(&s, &p).expect("engine");
            if let Some(c) = comm {
                e.distribute(Arc::new(c)).expect("split");
                // Pieces far smaller than a rank's items, so that every gather takes rounds.
                e.split.as_mut().expect("split").piece = 700;
            }
            let first = load_for_rebuilds(&mut e, 3);
            e.rebuild();
            if e.split.as_ref().is_some_and(|sp| sp.rank == 0) {
                let read: usize = e.grid.live.iter().map(|[a, b]| b - a).sum();
                assert!(
                    read < e.x.len(),
                    "rank 0 read every position: none out of reach"
                );
            }
            // A rebuild that moves a chunk from rank 1 to rank 0, and a later balance that
            // moves it back.
            if let Some(sp) = e.split.as_mut() {
                assert_eq!(sp.bounds, [0, 2, 5], "the balance this test starts from");
                sp.forced = Some(vec![0, 3, 5]);
            }
            e.rebuild();
            if let Some(sp) = e.split.as_ref() {
                assert_eq!(sp.bounds, [0, 3, 5], "the forced bounds");
            }
            while e.rebuild_count() < first + 6 {
                e.step().expect("step");
            }
            if let Some(sp) = e.split.as_ref() {
                assert_eq!(sp.bounds, [0, 2, 5], "the balance moved the chunk back");
            }
            // A stress sample's sums, each rank adding its own chunks' partials.
            let sums = [e.kinetic_energy(), e.unbalanced_force_ratio()].map(f64::to_bits);
            e.rebuild();
            e.synchronize();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let hist: Vec<[u64; 4]> = e
                .hist
                .iter()
                .map(|h| [h.fs, h.bond.fn_, h.bond.fs, h.bond.m].map(f64::to_bits))
                .collect();
            let intact_contacts: Vec<Option<u32>> = e
                .bond_contact
                .iter()
                .zip(&e.bond_state)
                .map(|(&c, &b)| (b == crate::contact::BOND_INTACT).then_some(c))
                .collect();
            let broken = e
                .bond_state
                .iter()
                .filter(|&&b| b != crate::contact::BOND_INTACT)
                .count();
            (
                (
                    e.pairs.clone(),
                    e.class.clone(),
                    e.flags.clone(),
                    e.bond_of.clone(),
                ),
                // A broken bond's contact is not read (nor kept current).
                (hist, bits(&e.g0), intact_contacts),
                (
                    bits(&e.x),
                    bits(&e.vx),
                    bits(&e.torque),
                    bits(&e.x_ref),
                    bits(&e.y_ref),
                ),
                (e.step_count(), broken),
                sums,
                // The contacts this rank holds: all of them on rank 0 after the synchronisation.
                match e.holds_contacts() {
                    true => [0, e.pairs.len()],
                    false => e.own_particles().map(|p| e.contact_start[p] as usize),
                },
                // And the runs of the particles whose contacts it holds.
                match e.holds_contacts() {
                    true => [0, e.x.len()],
                    false => e.own_particles(),
                },
                e.contact_start.clone(),
            )
        };
        let single = run(None);
        assert!(single.3.1 > 0, "bonds must break");
        std::thread::scope(|sc| {
            let ranks: Vec<_> = ThreadComm::world(2)
                .into_iter()
                .map(|comm| sc.spawn(|| run(Some(comm))))
                .collect();
            for (r, h) in ranks.into_iter().enumerate() {
                let got = h.join().expect("rank");
                assert_eq!(got.3, single.3, "rank {r}: steps and breaks");
                let [ca, cb] = got.5;
                assert_eq!(
                    ca == 0 && cb == single.0.0.len(),
                    r == 0,
                    "rank {r}: contacts held"
                );
                assert!(cb > ca, "rank {r} holds contacts");
                // A rank's contact arrays hold contacts ca..cb, from their start.
                let (l, m) = (&got.0, &single.0);
                assert!(
                    l.0 == m.0[ca..cb]
                        && l.1 == m.1[ca..cb]
                        && l.2 == m.2[ca..cb]
                        && l.3 == m.3[ca..cb],
                    "rank {r}: the list differs"
                );
                let (h, g) = (&got.1, &single.1);
                assert!(
                    h.0 == g.0[ca..cb] && h.1 == g.1[ca..cb],
                    "rank {r}: histories differ"
                );
                let bonds = g.2.iter().zip(&h.2);
                assert!(
                    bonds
                        .filter(|(c, _)| c.is_some_and(|c| (ca..cb).contains(&(c as usize))))
                        .all(|(c, d)| c == d),
                    "rank {r}: the bonds' contacts differ"
                );
                let [pa, pb] = got.6;
                assert!(
                    got.7[pa..=pb] == single.7[pa..=pb],
                    "rank {r}: the runs differ"
                );
                assert!(got.2 == single.2, "rank {r}: particle state differs");
                assert_eq!(got.4, single.4, "rank {r}: the sample's sums differ");
            }
        });
    }

    /// An engine split over two ranks from its first neighbour search has what the engine
    /// built whole and then split has: the same time step and masses (selective mass scaling
    /// on, from springs that cross the ranks), each rank the same contacts, and after steps
    /// with rebuilds and breaks the same state; here with the chunks that the first search's
    /// balance moves from rank 0 to rank 1.
    #[test]
    fn an_engine_split_at_its_first_search_is_the_one_split_after_it() {
        let (mut p, s) = super::super::neighbors::breaking_case();
        p.selective_mass_scaling = true;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let run = |comm: ThreadComm, at_search: bool| {
            let comm = Arc::new(comm);
            let mut e = if at_search {
                FIRST_BOUNDS.with(|f| *f.borrow_mut() = Some(vec![0, 4, 5]));
                Engine::new_split(&s, &p, comm).expect("engine")
            } else {
                let mut e = Engine::new(&s, &p).expect("engine");
                e.distribute(comm).expect("split");
                e
            };
            let setup = (
                [e.dt, e.dt_critical, e.selective_mass.1].map(f64::to_bits),
                e.selective_mass.0,
                [bits(&e.mass), bits(&e.inv_mass), bits(&e.inv_inertia)],
                (
                    e.pairs.clone(),
                    e.flags.clone(),
                    e.bond_of.clone(),
                    bits(&e.g0),
                ),
                e.cbase,
                e.split.as_ref().expect("split").bounds.clone(),
            );
            load_for_rebuilds(&mut e, 3);
            e.synchronize();
            let broken = e
                .bond_states()
                .iter()
                .filter(|&&b| b != crate::contact::BOND_INTACT)
                .count();
            let state = [bits(&e.x), bits(&e.vy), bits(&e.omega), bits(&e.fx)];
            (setup, state, e.step_count(), broken)
        };
        let world = |at_search: bool| {
            std::thread::scope(|sc| {
                let ranks: Vec<_> = ThreadComm::world(2)
                    .into_iter()
                    .map(|comm| sc.spawn(move || run(comm, at_search)))
                    .collect();
                ranks
                    .into_iter()
                    .map(|h| h.join().expect("rank"))
                    .collect::<Vec<_>>()
            })
        };
        let (after, at) = (world(false), world(true));
        for (r, (a, b)) in after.iter().zip(&at).enumerate() {
            assert_eq!(
                b.0.5,
                [0, 2, 5],
                "rank {r}: the balance after the first search"
            );
            assert!(a.0.1 > 0, "aggregate particles are scaled");
            assert!(a.0 == b.0, "rank {r}: time step, masses or contacts differ");
            assert!(a.3 > 0, "bonds break");
            assert!(
                a.1 == b.1 && a.2 == b.2 && a.3 == b.3,
                "rank {r}: the state differs"
            );
        }
    }

    /// Energy tracking is refused on an engine split over two ranks (each would sum its own
    /// contacts' energy only).
    #[test]
    fn energy_tracking_is_refused_on_a_split_engine() {
        let (p, s) = super::super::neighbors::breaking_case();
        std::thread::scope(|sc| {
            for comm in ThreadComm::world(2) {
                let (p, s) = (&p, &s);
                sc.spawn(move || {
                    let mut e = Engine::new_split(s, p, Arc::new(comm)).expect("engine");
                    assert!(e.set_energy_tracking(true).is_err(), "energy on two ranks");
                    assert!(e.set_energy_tracking(false).is_ok());
                });
            }
        });
    }

    /// A run resumed on two ranks from a loaded state: rank 0 gets every bond's forces and
    /// the bonds' stress state from their owners right after the split (each rank holding its
    /// own chunks' contacts), and again from the whole list after a synchronisation.
    #[test]
    fn rank_0_reads_every_bond_after_a_split_and_a_synchronisation() {
        let (p, s) = super::super::neighbors::breaking_case();
        let forces = |e: &mut Engine| {
            let n = e.bond_states().len();
            let mut v = [vec![1.0f32; n], vec![1.0f32; n], vec![1.0f32; n]];
            let [a, b, c] = &mut v;
            e.bond_forces(a, b, c);
            (v, e.bond_stress_state())
        };
        let mut loaded = Engine::new(&s, &p).expect("engine");
        loaded.install_platens();
        loaded.set_platen_velocity(2.0);
        for _ in 0..30 {
            loaded.step().expect("step");
        }
        let saved = loaded.save_state();
        let single = forces(&mut loaded);
        assert!(single.0[0].iter().any(|&f| f != 0.0), "bonds carry forces");
        assert!(single.0[0].contains(&0.0), "and some are broken");
        std::thread::scope(|sc| {
            for comm in ThreadComm::world(2) {
                let (single, saved) = (&single, &saved);
                let (p, s) = (&p, &s);
                sc.spawn(move || {
                    let rank = comm.rank;
                    let mut e = Engine::restore(s, p, saved).expect("restore");
                    e.distribute(Arc::new(comm)).expect("split");
                    e.synchronize_particles();
                    assert!(!e.holds_contacts());
                    let gathered = forces(&mut e);
                    e.synchronize();
                    assert_eq!(e.holds_contacts(), rank == 0);
                    let listed = forces(&mut e);
                    if rank == 0 {
                        assert!(
                            gathered == *single,
                            "rank 0's bond forces from their owners"
                        );
                        assert!(listed == *single, "rank 0's bond forces from the list");
                    }
                });
            }
        });
    }

    #[test]
    fn a_rank_reads_the_chunks_within_reach_of_its_own_or_of_a_platen() {
        let h = 1.0;
        // Chunk 0 (own) spans [0, 2] x [0, 2]; chunk 1 starts 0.9 h to its right, chunk 2 1.1 h
        // to its right, chunk 3 0.9 h above and 1.1 h to the right (out of reach on x), chunk
        // 4 far away but near a platen, chunk 5 0.95 h to its left.
        let boxes = [
            [0.0, 2.0, 0.0, 2.0, 0.0],
            [2.9, 4.0, 0.0, 2.0, 0.0],
            [3.1, 4.0, 0.0, 2.0, 0.0],
            [3.1, 4.0, 2.9, 4.0, 0.0],
            [50.0, 51.0, 50.0, 51.0, 1.0],
            [-1.5, -0.95, 0.5, 1.0, 0.0],
        ]
        .concat();
        let read: Vec<bool> = (0..6).map(|q| reads_chunk(&boxes, [0, 1], q, h)).collect();
        assert_eq!(read, [false, true, false, false, true, true]);
        // A rank of no chunks reads only those near a platen.
        let read: Vec<bool> = (0..6).map(|q| reads_chunk(&boxes, [1, 1], q, h)).collect();
        assert_eq!(read, [false, false, false, false, true, false]);
    }

    #[test]
    fn more_ranks_than_chunks_leave_the_last_ones_empty() {
        let n = 2 * PARTICLE_CHUNK;
        let cs: Vec<u32> = (0..=n as u32).collect();
        assert_eq!(balanced_bounds(&cs, 4), vec![0, 1, 2, 2, 2]);
    }
}
