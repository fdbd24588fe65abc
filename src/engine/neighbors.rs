//! Contact detection: a uniform cell grid (cell >= 2 R_max + skin) and a Verlet skin. The list
//! holds every pair closer than `R_i + R_j + skin` plus every intact bond, sorted by (i, j).
//! It is rebuilt only when particle motion plus platen travel since the last rebuild exceeds
//! half the skin, so no pair can come into contact unseen. History (linear shear force, bond
//! state and forces, platen shear force) is carried over by merging the old and new sorted lists.
use super::{
    Engine, FLAG_BONDED, History, J_BONDED, J_CLASS_SHIFT, NO_BOND, PARTICLE_CHUNK, WallContact,
    integrate::Partial,
};
use crate::contact::BOND_INTACT;

/// Reused grid buffers.
#[derive(Default)]
pub(super) struct Grid {
    cell_start: Vec<u32>,
    items: Vec<u32>,
    fill: Vec<u32>,
    cell_of: Vec<u32>,
    near: Vec<u32>,
    /// Per block of [`REBUILD_BLOCK`] particles: its part of the new list.
    pub(super) blocks: Vec<Block>,
    walls: Vec<WallContact>,
    /// Per contact of the new list: its index in the old one, or [`NEW`].
    pub(super) src: Vec<u32>,
    /// The particle ranges a rebuild reads (all of them on one rank; on several, those within
    /// reach of the rank's own, [`Engine::gather_positions`]), in order.
    pub(super) live: Vec<[usize; 2]>,
}

impl Grid {
    /// Bytes the grid and the blocks hold.
    pub(super) fn held(&self) -> u64 {
        use super::memory::held;
        let blocks: u64 = self
            .blocks
            .iter()
            .map(|b| {
                held(&b.near)
                    + held(&b.pairs)
                    + held(&b.class)
                    + held(&b.flags)
                    + held(&b.bond_of)
                    + held(&b.src)
            })
            .sum();
        held(&self.cell_start)
            + held(&self.items)
            + held(&self.fill)
            + held(&self.cell_of)
            + held(&self.near)
            + held(&self.blocks)
            + blocks
            + held(&self.walls)
            + held(&self.src)
            + held(&self.live)
    }
}

/// Particles per rayon task of the rebuild. Each block finds its particles' pairs and merges
/// them with their bonds and old contacts on its own; the blocks' lists are joined in block
/// order, so the list is the same whatever the thread count. A serial rebuild took 75-85 ms
/// at full scale, every 40 steps after the peak (about 15 % of the run there).
const REBUILD_BLOCK: usize = PARTICLE_CHUNK;

/// One block's part of the rebuilt list, in (i, j) order, and its scratch. A contact that
/// was listed before keeps its history and reference gap by the index it had (`src`), which
/// [`join_blocks`](Engine::join_blocks) follows in place: the blocks hold no copy of them.
#[derive(Default)]
pub(super) struct Block {
    near: Vec<u32>,
    pub(super) pairs: Vec<[u32; 2]>,
    class: Vec<u8>,
    flags: Vec<u8>,
    bond_of: Vec<u32>,
    src: Vec<u32>,
}

/// `src` of a contact the old list did not have.
const NEW: u32 = u32::MAX;

impl Engine {
    /// Rebuilds the contact list, the platen contacts and the CSR adjacency.
    pub(super) fn rebuild(&mut self) {
        // On several ranks the positions within reach of the rank's own chunks.
        self.gather_positions();
        let h = 2.0 * self.max_radius + self.skin;
        let cells = Cells::covering(&self.x, &self.y, &self.grid.live, h);
        self.grid.bin(&cells, &self.x, &self.y);
        // On several ranks each finds the contacts of its own chunks only.
        let own = self.own_chunks();
        self.rebuild_blocks(cells, own);
        self.join_blocks(own);
        self.rebuild_walls();
        // On several ranks the chunks are balanced again, and those changing hands move.
        self.balance_split();
        self.index_contacts();
        // The references the rebuild test reads, the own particles' (every one on one rank).
        let [pa, pb] = self.own_particles();
        self.x_ref[pa..pb].copy_from_slice(&self.x[pa..pb]);
        self.y_ref[pa..pb].copy_from_slice(&self.y[pa..pb]);
        self.max_disp = 0.0;
        self.platens.travel = 0.0;
        self.rebuilds += 1;
    }

    /// Each block: candidate pairs in (i, j) order, merged with the intact bonds (they stay
    /// contacts whatever their gap), each pair with its index in the old list if it had one.
    /// Reads the grid binned by [`Grid::bin`] and the old list; writes blocks `q0..q1` of
    /// `grid.blocks` and empties the others.
    fn rebuild_blocks(&mut self, cells: Cells, [q0, q1]: [usize; 2]) {
        use rayon::prelude::*;
        let n = self.x.len();
        let g = &mut self.grid;
        g.blocks
            .resize_with(n.div_ceil(REBUILD_BLOCK), Block::default);
        for (q, blk) in g.blocks.iter_mut().enumerate() {
            if !(q0..q1).contains(&q) {
                *blk = Block::default();
            }
        }
        let grid = GridView {
            cells,
            cell_start: &g.cell_start,
            items: &g.items,
        };
        let disks = Disks {
            x: &self.x,
            y: &self.y,
            radius: &self.radius,
            skin: self.skin,
        };
        let bodies = self.bodies.as_ref();
        let old = OldList {
            pairs: &self.pairs,
            class: &self.class,
            start: &self.contact_start,
            base: self.cbase,
        };
        let bonds = Bonds {
            sorted: &self.bond_sorted,
            pairs: &self.bond_pairs,
            state: &self.bond_state,
            rigid: &self.bond_rigid,
            class: &self.bond_class,
        };
        let particle_class = &self.particle_class[..];
        g.blocks[q0..q1]
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, blk)| {
                let p0 = (q0 + k) * REBUILD_BLOCK;
                let p1 = (p0 + REBUILD_BLOCK).min(n);
                let mut cand = Candidates {
                    i: p0,
                    near: std::mem::take(&mut blk.near),
                    k: 0,
                    next: p0,
                    p1,
                    grid: &grid,
                    d: &disks,
                    bodies,
                };
                cand.near.clear();
                merge_block(
                    blk,
                    &mut cand,
                    p0 as u32,
                    p1 as u32,
                    &old,
                    &bonds,
                    particle_class,
                );
                blk.near = cand.near;
            });
    }

    /// The old list has been read; the blocks' parts replace it, in block order, and the
    /// histories and reference gaps move to their contacts' new places. Points each bond at
    /// its contact. On several ranks the list keeps the whole specimen's numbering, from every
    /// chunk's contact count ([`Engine::chunk_counts`]), and a rank's arrays hold its own
    /// chunks' part of it, from [`Engine::cbase`].
    fn join_blocks(&mut self, own: [usize; 2]) {
        let n = self.x.len();
        let counts = self.chunk_counts(own);
        // The new list's runs start at each chunk's first particle.
        let mut acc = 0u32;
        for (q, &c) in counts.iter().enumerate() {
            self.contact_start[q * PARTICLE_CHUNK] = acc;
            acc += c;
        }
        self.contact_start[n] = acc;
        let [ca, cb] = self.own_contacts();
        let nc = cb - ca;
        self.cbase = ca;
        self.pairs.resize(nc, [0; 2]);
        self.class.resize(nc, 0);
        self.flags.resize(nc, 0);
        self.bond_of.resize(nc, NO_BOND);
        self.grid.src.clear();
        let mut at = 0;
        for blk in &self.grid.blocks[own[0]..own[1]] {
            let m = blk.pairs.len();
            self.pairs[at..at + m].copy_from_slice(&blk.pairs);
            self.class[at..at + m].copy_from_slice(&blk.class);
            self.flags[at..at + m].copy_from_slice(&blk.flags);
            self.bond_of[at..at + m].copy_from_slice(&blk.bond_of);
            self.grid.src.extend_from_slice(&blk.src);
            at += m;
        }
        debug_assert_eq!(at, nc);
        move_kept(&mut self.hist, 0, nc, &self.grid.src, History::default());
        move_kept(&mut self.g0, 0, nc, &self.grid.src, 0.0);
        self.point_bonds(0..nc);
    }

    /// Points the bond of each of the contacts at `cs` in the arrays at its contact.
    pub(super) fn point_bonds(&mut self, cs: std::ops::Range<usize>) {
        for c in cs {
            if self.bond_of[c] != NO_BOND {
                self.bond_contact[self.bond_of[c] as usize] = (self.cbase + c) as u32;
            }
        }
    }

    /// Platen contacts, (side, particle) order, history carried over from the old list the
    /// same way; they replace `walls`.
    fn rebuild_walls(&mut self) {
        let g = &mut self.grid;
        g.walls.clear();
        if self.platens.installed {
            let sides = if self.sides.is_some() { 4 } else { 2 };
            for side in 0..sides {
                // On several ranks every particle within reach of a platen is in `live`.
                for k in g.live.iter().flat_map(|&[a, b]| a..b) {
                    let gap = wall_gap_of(
                        &self.platens,
                        self.sides.as_ref(),
                        side,
                        self.x[k],
                        self.y[k],
                        self.radius[k],
                    );
                    if gap >= self.skin + self.platen_cap {
                        continue;
                    }
                    if side < 2 && self.strip.is_some_and(|(c, h)| (self.x[k] - c).abs() > h) {
                        continue;
                    }
                    let mut cap = super::cap_gap(&self.caps, side, k as u32);
                    if gap - cap < self.skin {
                        let old = self
                            .walls
                            .binary_search_by_key(&(side, k as u32), |w| (w.side, w.particle));
                        if side < 2 && self.strip.is_some() && old.is_err() && gap < cap {
                            // A particle that entered a bearing strip sideways can be inside
                            // the platen when its contact is new (the skin keeps every other
                            // one listed before it closes): it starts force-free at that gap,
                            // as a capped particle does, not at the full overlap the platen
                            // made while it was outside, which would fling it out.
                            cap = gap;
                            super::set_cap_gap(&mut self.caps, side, k as u32, gap);
                        }
                        let fs = old.map_or(0.0, |i| self.walls[i].fs);
                        g.walls.push(WallContact {
                            particle: k as u32,
                            side,
                            fs,
                            fn_: 0.0,
                            cap,
                        });
                    }
                }
            }
        }
        std::mem::swap(&mut self.walls, &mut g.walls);
    }

    /// The smallest gap of particle `k` to a platen, or a lateral wall where there are.
    pub(super) fn wall_gap(&self, k: usize) -> f64 {
        let sides = if self.sides.is_some() { 4 } else { 2 };
        let (x, y, r) = (self.x[k], self.y[k], self.radius[k]);
        (0..sides)
            .map(|side| wall_gap_of(&self.platens, self.sides.as_ref(), side, x, y, r))
            .fold(f64::INFINITY, f64::min)
    }

    /// Each particle's run of contacts (those whose i it is) from the whole list.
    pub(super) fn count_runs(&mut self) {
        let n = self.x.len();
        self.contact_start.clear();
        self.contact_start.resize(n + 1, 0);
        for p in &self.pairs {
            self.contact_start[p[0] as usize + 1] += 1;
        }
        for k in 0..n {
            self.contact_start[k + 1] += self.contact_start[k];
        }
    }

    /// Derives everything the step reads from the contact and platen lists (contact runs,
    /// packed words, cross slots, CSR adjacency, buffer sizes); also used after a restore. On
    /// several ranks, for the rank's own chunks: their runs (each chunk's start is set by the
    /// join and the moves), their words and slots, and the slots other ranks' contacts write
    /// for its particles ([`Engine::trade_slots`], a collective).
    pub(super) fn index_contacts(&mut self) {
        let n = self.x.len();
        let nc = self.pairs.len();
        let base = self.cbase;
        let chunks = n.div_ceil(PARTICLE_CHUNK);
        let own = self.own_chunks();
        let span = |q: usize| super::split::particles_in([q, q + 1], n);
        if self.split.is_none() {
            self.count_runs();
        } else {
            for q in own[0]..own[1] {
                let [p0, p1] = span(q);
                let mut c = self.contact_start[p0] as usize;
                let end = self.contact_start[p1] as usize;
                for p in p0 + 1..p1 {
                    while c < end && (self.pairs[c - base][0] as usize) < p {
                        c += 1;
                    }
                    self.contact_start[p] = c as u32;
                }
            }
        }
        let [pa, pb] = self.own_particles();
        let [ca, cb] = [pa, pb].map(|p| self.contacts_from(p));
        // Packed hot words, and the cross slots: contacts whose j lies beyond i's chunk.
        self.cj.resize(nc, 0);
        for c in ca..cb {
            let bonded = if self.flags[c] & FLAG_BONDED != 0 {
                J_BONDED
            } else {
                0
            };
            self.cj[c] = self.pairs[c][1] | ((self.class[c] as u32) << J_CLASS_SHIFT) | bonded;
        }
        if self.bond_strength.is_empty() {
            self.contact_strength.clear();
        } else {
            self.contact_strength.resize(nc, 1.0);
            for c in ca..cb {
                self.contact_strength[c] = match self.bond_of[c] {
                    NO_BOND => 1.0,
                    b => self.bond_strength[b as usize],
                };
            }
        }
        let mut slot_j = std::mem::take(&mut self.grid.near);
        slot_j.clear();
        let mut cross = vec![0u32; chunks];
        for (q, count) in cross.iter_mut().enumerate().take(own[1]).skip(own[0]) {
            let [p0, p1] = span(q);
            let [c0, c1] = [p0, p1].map(|p| self.contacts_from(p));
            let before = slot_j.len();
            for c in c0..c1 {
                let j = self.pairs[c][1];
                if j as usize >= p1 {
                    slot_j.push(j);
                }
            }
            *count = (slot_j.len() - before) as u32;
        }
        self.cross_start.clear();
        self.cross_start.push(0);
        for &c in &self.chunk_cross_counts(own, cross) {
            let last = *self.cross_start.last().expect("one start at least");
            self.cross_start.push(last + c);
        }
        let ns = self.cross_start[chunks] as usize;
        self.n_cross = ns;
        let e0 = self.cross_start[own[0]];
        // The slots other ranks' contacts write for this rank's particles (their chunks come
        // first, so their slots do), then its own, then the platen contacts: each particle's
        // slots in slot order.
        let given = self.trade_slots(&slot_j, e0);
        let slots = || {
            given
                .iter()
                .copied()
                .chain(slot_j.iter().enumerate().map(|(k, &j)| [e0 + k as u32, j]))
        };
        // The adjacency of the own particles `pa..pb` (every particle on one rank), which the
        // gather reads: `adj_start[pa..=pb]`, from 0.
        let mine = |j: u32| (pa..pb).contains(&(j as usize));
        let wall_slots =
            || (self.walls.iter().enumerate()).map(|(w, wc)| [(ns + w) as u32, wc.particle]);
        self.adj_start.resize(n + 1, 0);
        let start = &mut self.adj_start[pa..=pb];
        start.fill(0);
        for [_, j] in slots().chain(wall_slots()).filter(|&[_, j]| mine(j)) {
            start[j as usize - pa + 1] += 1;
        }
        self.slotted.clear();
        for k in 0..pb - pa {
            if start[k + 1] > 0 {
                self.slotted.push((pa + k) as u32);
            }
            start[k + 1] += start[k];
        }
        self.adj.clear();
        self.adj.resize(start[pb - pa] as usize, 0);
        let fill = &mut self.grid.fill;
        fill.clear();
        fill.extend_from_slice(&start[..pb - pa]);
        for [e, j] in slots().chain(wall_slots()).filter(|&[_, j]| mine(j)) {
            let k = j as usize - pa;
            self.adj[fill[k] as usize] = e;
            fill[k] += 1;
        }
        self.out.clear();
        self.out.resize(ns + self.walls.len(), [0.0; 3]);
        // The deferred particles of the fused pass (one rank only): the cross slots' j, with
        // the earliest chunk that reads them (sorted by particle, then chunk).
        self.deferred.clear();
        if self.split.is_none() {
            for q in 0..chunks {
                let (s0, s1) = (
                    self.cross_start[q] as usize,
                    self.cross_start[q + 1] as usize,
                );
                self.deferred
                    .extend(slot_j[s0..s1].iter().map(|&j| [j, q as u32]));
            }
        }
        self.deferred.sort_unstable();
        self.deferred.dedup_by_key(|d| d[0]);
        self.deferred_done
            .resize_with(self.deferred.len(), Default::default);
        self.chunk_done.resize_with(chunks, Default::default);
        self.grid.near = slot_j;

        self.break_bufs.resize_with(chunks, Vec::new);
        self.partials
            .resize(n.div_ceil(PARTICLE_CHUNK), Partial::default());
    }
}

/// Class of a new unbonded contact: by its particles' materials (aggregate-aggregate is
/// aggregate, anything else mortar; ITZ classes belong to bonds only).
fn unbonded_class(particle_class: &[u8], pair: [u32; 2]) -> u8 {
    let a = particle_class[pair[0] as usize];
    let b = particle_class[pair[1] as usize];
    if a == b {
        a
    } else {
        crate::material::ContactClass::Mortar as u8
    }
}

/// The cell grid of a rebuild: square cells of side `h` from (xmin, ymin), nx by ny.
#[derive(Clone, Copy)]
struct Cells {
    xmin: f64,
    ymin: f64,
    h: f64,
    nx: usize,
    ny: usize,
}

impl Cells {
    /// Square cells of side `h` over the bounding box of the points.
    fn covering(x: &[f64], y: &[f64], live: &[[usize; 2]], h: f64) -> Self {
        let [xmin, xmax, ymin, ymax] = centre_box(x, y, live.iter().flat_map(|&[a, b]| a..b));
        // The guard keeps particles inside the domain, so the grid stays bounded.
        let nx = (((xmax - xmin) / h) as usize + 1).max(1);
        let ny = (((ymax - ymin) / h) as usize + 1).max(1);
        Self {
            xmin,
            ymin,
            h,
            nx,
            ny,
        }
    }

    /// The cell of a point (clamped to the grid).
    #[inline]
    fn of(&self, x: f64, y: f64) -> (usize, usize) {
        (
            (((x - self.xmin) / self.h) as usize).min(self.nx - 1),
            (((y - self.ymin) / self.h) as usize).min(self.ny - 1),
        )
    }
}

impl Grid {
    /// Counting-sorts the particles of `live` by cell: `cell_start` holds each cell's offset
    /// into `items`, and particles inside a cell stay in index order.
    fn bin(&mut self, cells: &Cells, x: &[f64], y: &[f64]) {
        let nx = cells.nx;
        let n_cells = nx * cells.ny;
        self.cell_start.clear();
        self.cell_start.resize(n_cells + 1, 0);
        self.cell_of.clear();
        for k in self.live.iter().flat_map(|&[a, b]| a..b) {
            let (cx, cy) = cells.of(x[k], y[k]);
            let c = (cy * nx + cx) as u32;
            self.cell_of.push(c);
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.items.clear();
        self.items.resize(self.cell_of.len(), 0);
        self.fill.clear();
        self.fill.extend_from_slice(&self.cell_start[..n_cells]);
        let live = self.live.iter().flat_map(|&[a, b]| a..b);
        for (m, k) in live.enumerate() {
            let c = self.cell_of[m] as usize;
            self.items[self.fill[c] as usize] = k as u32;
            self.fill[c] += 1;
        }
    }
}

/// The bounds of the centres of particles `ks`: x min, x max, y min, y max (infinite and
/// inverted where `ks` is empty).
pub(super) fn centre_box(x: &[f64], y: &[f64], ks: impl Iterator<Item = usize>) -> [f64; 4] {
    ks.fold(
        [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ],
        |b, k| {
            [
                b[0].min(x[k]),
                b[1].max(x[k]),
                b[2].min(y[k]),
                b[3].max(y[k]),
            ]
        },
    )
}

/// The surface gap of a particle at (`x`, `y`) of radius `r` to platen `side` (0 bottom, 1
/// top) or lateral wall `side` (2 left, 3 right).
fn wall_gap_of(
    platens: &super::Platens,
    sides: Option<&super::SideWalls>,
    side: u8,
    x: f64,
    y: f64,
    r: f64,
) -> f64 {
    match sides {
        Some(sw) if side >= 2 => super::side_gap(sw, side, x, r),
        _ => super::platen_gap(platens, side, y, r),
    }
}

/// The cell grid of a rebuild with its particles, counting-sorted by cell.
struct GridView<'a> {
    cells: Cells,
    cell_start: &'a [u32],
    items: &'a [u32],
}

/// Particle positions and radii, and the Verlet skin.
struct Disks<'a> {
    x: &'a [f64],
    y: &'a [f64],
    radius: &'a [f64],
    skin: f64,
}

/// The pairs (i, j > i) with i in `[p0, p1)` closer than `R_i + R_j + skin`, in (i, j) order
/// (pairs inside one rigid body left out), found one particle at a time as the merge reads
/// them: a block holds one particle's candidates, not all of its own.
struct Candidates<'a> {
    /// The particle whose candidates `near` holds (sorted), the next one to read, and the
    /// next particle to search.
    i: usize,
    near: Vec<u32>,
    k: usize,
    next: usize,
    p1: usize,
    grid: &'a GridView<'a>,
    d: &'a Disks<'a>,
    bodies: Option<&'a super::rigid::Bodies>,
}

impl Candidates<'_> {
    /// The next pair, not consumed.
    fn peek(&mut self) -> Option<[u32; 2]> {
        while self.k == self.near.len() {
            if self.next >= self.p1 {
                return None;
            }
            self.search(self.next);
            self.next += 1;
        }
        Some([self.i as u32, self.near[self.k]])
    }

    /// Consumes the pair [`peek`](Self::peek) gave.
    fn advance(&mut self) {
        self.k += 1;
    }

    fn search(&mut self, i: usize) {
        let (grid, d) = (self.grid, self.d);
        let Cells { nx, ny, .. } = grid.cells;
        let (cx, cy) = grid.cells.of(d.x[i], d.y[i]);
        self.near.clear();
        for yy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
            for xx in cx.saturating_sub(1)..=(cx + 1).min(nx - 1) {
                let c = yy * nx + xx;
                let cell = grid.cell_start[c] as usize..grid.cell_start[c + 1] as usize;
                for &j in &grid.items[cell] {
                    let j_ = j as usize;
                    if j_ <= i || self.bodies.is_some_and(|b| b.skips(i, j_)) {
                        continue;
                    }
                    let reach = d.radius[i] + d.radius[j_] + d.skin;
                    let dx = d.x[j_] - d.x[i];
                    let dy = d.y[j_] - d.y[i];
                    if dx * dx + dy * dy < reach * reach {
                        self.near.push(j);
                    }
                }
            }
        }
        self.near.sort_unstable();
        self.i = i;
        self.k = 0;
    }
}

/// The contact list before the rebuild, sorted by (i, j), with its runs per first particle
/// (on several ranks only the rank's own chunks' are current).
struct OldList<'a> {
    pairs: &'a [[u32; 2]],
    class: &'a [u8],
    start: &'a [u32],
    /// The first contact `pairs` and `class` hold ([`Engine::cbase`]).
    base: usize,
}

/// Rearranges `v`, one value per contact of the old list, into one per contact of the new,
/// `len` in all: entry `at + c` takes the old `v[src[c]]`, or `fresh` where `src[c]` is
/// [`NEW`]; the entries outside `at..at + src.len()` (other ranks' contacts) are left stale.
/// In place, so a rebuild holds one copy of the histories, not two. Both lists are sorted by
/// pair, so the kept entries keep their order (`src` increases over them); moving those that
/// go down in increasing order, then those that go up in decreasing order, reads every value
/// before its place is written.
fn move_kept<T: Copy>(v: &mut Vec<T>, at: usize, len: usize, src: &[u32], fresh: T) {
    if len > v.len() {
        v.reserve_exact(len - v.len());
        v.resize(len, fresh);
    }
    for (c, &s) in src.iter().enumerate() {
        if s != NEW && s as usize > at + c {
            v[at + c] = v[s as usize];
        }
    }
    for (c, &s) in src.iter().enumerate().rev() {
        if s != NEW && (s as usize) < at + c {
            v[at + c] = v[s as usize];
        }
    }
    for (c, &s) in src.iter().enumerate() {
        if s == NEW {
            v[at + c] = fresh;
        }
    }
    v.truncate(len);
}

/// The specimen's bonds: `sorted` lists them by particle pair.
struct Bonds<'a> {
    sorted: &'a [u32],
    pairs: &'a [[u32; 2]],
    state: &'a [u8],
    rigid: &'a [bool],
    class: &'a [crate::material::ContactClass],
}

/// Block `[p0, p1)`'s part of the new list: the union of its candidate pairs (`cand`, over the
/// same particles) with its intact bonds, each with the class and old index of the same pair
/// in the old list.
fn merge_block(
    blk: &mut Block,
    cand: &mut Candidates,
    p0: u32,
    p1: u32,
    old_list: &OldList,
    bonds: &Bonds,
    particle_class: &[u8],
) {
    blk.pairs.clear();
    blk.class.clear();
    blk.flags.clear();
    blk.bond_of.clear();
    blk.src.clear();
    let bond_end = bonds
        .sorted
        .partition_point(|&k| bonds.pairs[k as usize][0] < p1);
    let mut b = bonds
        .sorted
        .partition_point(|&k| bonds.pairs[k as usize][0] < p0);
    let mut old = old_list.start[p0 as usize] as usize - old_list.base;
    let old_pairs = &old_list.pairs[..old_list.start[p1 as usize] as usize - old_list.base];
    loop {
        while b < bond_end
            && (bonds.state[bonds.sorted[b] as usize] != BOND_INTACT
                || super::is_rigid_bond(bonds.rigid, bonds.sorted[b] as usize))
        {
            b += 1;
        }
        let pa = cand.peek();
        let pb = if b < bond_end {
            Some(bonds.pairs[bonds.sorted[b] as usize])
        } else {
            None
        };
        let (pair, bond) = match (pa, pb) {
            (None, None) => break,
            (Some(p), None) => {
                cand.advance();
                (p, NO_BOND)
            }
            (None, Some(p)) => {
                b += 1;
                (p, bonds.sorted[b - 1])
            }
            (Some(p), Some(q)) => {
                if p < q {
                    cand.advance();
                    (p, NO_BOND)
                } else if q < p {
                    b += 1;
                    (q, bonds.sorted[b - 1])
                } else {
                    cand.advance();
                    b += 1;
                    (p, bonds.sorted[b - 1])
                }
            }
        };
        // Carry the history of the same pair from the old list.
        while old < old_pairs.len() && old_pairs[old] < pair {
            old += 1;
        }
        let same = old < old_pairs.len() && old_pairs[old] == pair;
        let class = if bond != NO_BOND {
            bonds.class[bond as usize] as u8
        } else if same {
            old_list.class[old]
        } else {
            unbonded_class(particle_class, pair)
        };
        blk.pairs.push(pair);
        blk.class.push(class);
        blk.flags
            .push(if bond != NO_BOND { FLAG_BONDED } else { 0 });
        blk.bond_of.push(bond);
        blk.src.push(if same { old as u32 } else { NEW });
    }
}

/// The rebuild tests' case: the paper's materials with weak mortar and ITZ bonds (0.5 MPa),
/// bare platens, 9,000 disks (five rebuild blocks), so that bonds break and pairs come and go.
#[cfg(test)]
pub(super) fn breaking_case() -> (super::EngineParams, crate::specimen::Specimen) {
    use crate::material::ContactClass;
    let mut p = crate::bench::paper_params().expect("paper parameters");
    for (k, c) in p.props.iter_mut().enumerate() {
        if k != ContactClass::Aggregate as usize {
            c.tensile_strength = 0.5e6;
            c.cohesion = 0.5e6;
        }
    }
    p.platen_cap = 0.0;
    (p, crate::bench::bench_specimen(9000, 3))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `move_kept` gives what a second array would, for old and new lists of every kind: kept
    /// entries moving up, down and in place, dropped ones, new ones, longer and shorter lists,
    /// and a rank's part of lists numbered over the whole specimen.
    #[test]
    fn moving_kept_entries_in_place_matches_a_copy() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..2000 {
            // One rank's part of the old list at `oa` and of the new at `at`, the rest of
            // both lists another rank's (their values stale here).
            let (oa, at) = (rng.random_range(0..40), rng.random_range(0..40));
            let old_len = rng.random_range(0..60);
            let old_total = oa + old_len + rng.random_range(0..20);
            let old: Vec<u64> = (0..old_total).map(|k| 1000 + k as u64).collect();
            let (p_keep, p_new) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            let mut src = Vec::new();
            for k in oa..oa + old_len {
                while rng.random_bool(p_new) {
                    src.push(NEW);
                }
                if rng.random_bool(p_keep) {
                    src.push(k as u32);
                }
            }
            while rng.random_bool(p_new) {
                src.push(NEW);
            }
            let expected: Vec<u64> = src
                .iter()
                .map(|&s| if s == NEW { 7 } else { old[s as usize] })
                .collect();
            let len = at + src.len() + rng.random_range(0..20);
            let mut v = old.clone();
            move_kept(&mut v, at, len, &src, 7);
            assert_eq!(v.len(), len, "case {case}");
            assert_eq!(
                v[at..at + src.len()],
                expected[..],
                "case {case}: at {at}, src {src:?}"
            );
        }
    }

    /// After rebuilds in a breaking, moving specimen of several rebuild blocks, the list is
    /// exactly the pairs within reach (by brute force over all pairs) and the intact bonds, in
    /// (i, j) order, and every pair that was listed before keeps its history bit for bit.
    #[test]
    fn rebuilt_list_is_every_pair_in_reach_and_every_intact_bond_with_its_history() {
        let (p, s) = breaking_case();
        let mut e = Engine::new(&s, &p).expect("engine");
        assert!(
            e.x.len() > 3 * REBUILD_BLOCK,
            "the test needs several blocks"
        );
        e.install_platens();
        e.set_platen_velocity(2.0);
        let first = e.rebuild_count();
        let mut steps = 0;
        while e.rebuild_count() < first + 3 && steps < 5000 {
            e.step().expect("step");
            steps += 1;
        }
        assert!(
            e.rebuild_count() >= first + 3,
            "no rebuilds in {steps} steps"
        );
        assert!(
            e.bond_state.iter().any(|&b| b != BOND_INTACT),
            "bonds must break"
        );
        let (old_pairs, old_hist, old_g0) = (e.pairs.clone(), e.hist.clone(), e.g0.clone());
        e.rebuild();

        let n = e.x.len();
        let mut expected = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let reach = e.radius[i] + e.radius[j] + e.skin;
                let (dx, dy) = (e.x[j] - e.x[i], e.y[j] - e.y[i]);
                if dx * dx + dy * dy < reach * reach {
                    expected.push([i as u32, j as u32]);
                }
            }
        }
        for (b, pair) in e.bond_pairs.iter().enumerate() {
            if e.bond_state[b] == BOND_INTACT {
                expected.push(*pair);
            }
        }
        expected.sort_unstable();
        expected.dedup();
        // The first difference only: the lists hold tens of thousands of pairs.
        let first = e.pairs.iter().zip(&expected).position(|(a, b)| a != b);
        assert!(
            first.is_none() && e.pairs.len() == expected.len(),
            "list of {} pairs against {} in reach or bonded; first difference at {first:?}",
            e.pairs.len(),
            expected.len()
        );
        for (c, pair) in e.pairs.iter().enumerate() {
            let bonded = e.flags[c] & FLAG_BONDED != 0;
            assert_eq!(bonded, e.bond_of[c] != NO_BOND);
            if let Ok(k) = old_pairs.binary_search(pair) {
                assert_eq!(e.hist[c], old_hist[k], "history of pair {pair:?}");
                assert_eq!(e.g0[c], old_g0[k], "reference gap of pair {pair:?}");
            }
        }
    }
}
