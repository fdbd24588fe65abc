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
    new_pairs: Vec<[u32; 2]>,
    merged: Vec<[u32; 2]>,
    class: Vec<u8>,
    flags: Vec<u8>,
    bond_of: Vec<u32>,
    hist: Vec<History>,
    walls: Vec<WallContact>,
}

impl Engine {
    /// Rebuilds the contact list, the platen contacts and the CSR adjacency.
    pub(super) fn rebuild(&mut self) {
        let n = self.x.len();
        let g = &mut self.grid;
        let h = 2.0 * self.max_radius + self.skin;
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for k in 0..n {
            xmin = xmin.min(self.x[k]);
            xmax = xmax.max(self.x[k]);
            ymin = ymin.min(self.y[k]);
            ymax = ymax.max(self.y[k]);
        }
        // The guard keeps particles inside the domain, so the grid stays bounded.
        let nx = (((xmax - xmin) / h) as usize + 1).max(1);
        let ny = (((ymax - ymin) / h) as usize + 1).max(1);
        let cell = |x: f64, y: f64| -> (usize, usize) {
            (
                (((x - xmin) / h) as usize).min(nx - 1),
                (((y - ymin) / h) as usize).min(ny - 1),
            )
        };
        g.cell_start.clear();
        g.cell_start.resize(nx * ny + 1, 0);
        g.cell_of.clear();
        for k in 0..n {
            let (cx, cy) = cell(self.x[k], self.y[k]);
            let c = (cy * nx + cx) as u32;
            g.cell_of.push(c);
            g.cell_start[c as usize + 1] += 1;
        }
        for c in 0..nx * ny {
            g.cell_start[c + 1] += g.cell_start[c];
        }
        g.items.clear();
        g.items.resize(n, 0);
        {
            // Counting sort; particles inside a cell stay in index order.
            g.fill.clear();
            g.fill.extend_from_slice(&g.cell_start[..nx * ny]);
            for k in 0..n {
                let c = g.cell_of[k] as usize;
                g.items[g.fill[c] as usize] = k as u32;
                g.fill[c] += 1;
            }
        }

        // Candidate pairs, generated in (i, j) order.
        g.new_pairs.clear();
        for i in 0..n {
            let (cx, cy) = cell(self.x[i], self.y[i]);
            g.near.clear();
            for yy in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                for xx in cx.saturating_sub(1)..=(cx + 1).min(nx - 1) {
                    let c = yy * nx + xx;
                    for &j in &g.items[g.cell_start[c] as usize..g.cell_start[c + 1] as usize] {
                        if (j as usize) <= i {
                            continue;
                        }
                        let j_ = j as usize;
                        if self.bodies.as_ref().is_some_and(|b| b.skips(i, j_)) {
                            continue;
                        }
                        let reach = self.radius[i] + self.radius[j_] + self.skin;
                        let dx = self.x[j_] - self.x[i];
                        let dy = self.y[j_] - self.y[i];
                        if dx * dx + dy * dy < reach * reach {
                            g.near.push(j);
                        }
                    }
                }
            }
            g.near.sort_unstable();
            for &j in &g.near {
                g.new_pairs.push([i as u32, j]);
            }
        }

        // Union with the intact bonds (they stay contacts whatever their gap).
        g.merged.clear();
        g.class.clear();
        g.flags.clear();
        g.bond_of.clear();
        g.hist.clear();
        let mut a = 0;
        let mut b = 0;
        let mut old = 0;
        let nb = self.bond_sorted.len();
        loop {
            while b < nb
                && (self.bond_state[self.bond_sorted[b] as usize] != BOND_INTACT
                    || super::is_rigid_bond(&self.bond_rigid, self.bond_sorted[b] as usize))
            {
                b += 1;
            }
            let pa = g.new_pairs.get(a).copied();
            let pb = if b < nb {
                Some(self.bond_pairs[self.bond_sorted[b] as usize])
            } else {
                None
            };
            let (pair, bond) = match (pa, pb) {
                (None, None) => break,
                (Some(p), None) => {
                    a += 1;
                    (p, NO_BOND)
                }
                (None, Some(p)) => {
                    b += 1;
                    (p, self.bond_sorted[b - 1])
                }
                (Some(p), Some(q)) => {
                    if p < q {
                        a += 1;
                        (p, NO_BOND)
                    } else if q < p {
                        b += 1;
                        (q, self.bond_sorted[b - 1])
                    } else {
                        a += 1;
                        b += 1;
                        (p, self.bond_sorted[b - 1])
                    }
                }
            };
            // Carry the history of the same pair from the old list.
            while old < self.pairs.len() && self.pairs[old] < pair {
                old += 1;
            }
            let hist = if old < self.pairs.len() && self.pairs[old] == pair {
                self.hist[old]
            } else {
                History::default()
            };
            let class = if bond != NO_BOND {
                self.bond_class[bond as usize] as u8
            } else if old < self.pairs.len() && self.pairs[old] == pair {
                self.class[old]
            } else {
                unbonded_class(&self.particle_class, pair)
            };
            g.merged.push(pair);
            g.class.push(class);
            g.flags.push(if bond != NO_BOND { FLAG_BONDED } else { 0 });
            g.bond_of.push(bond);
            g.hist.push(hist);
        }
        std::mem::swap(&mut self.pairs, &mut g.merged);
        std::mem::swap(&mut self.class, &mut g.class);
        std::mem::swap(&mut self.flags, &mut g.flags);
        std::mem::swap(&mut self.bond_of, &mut g.bond_of);
        std::mem::swap(&mut self.hist, &mut g.hist);
        for c in 0..self.pairs.len() {
            if self.bond_of[c] != NO_BOND {
                self.bond_contact[self.bond_of[c] as usize] = c as u32;
            }
        }

        // Platen contacts, (side, particle) order, history carried the same way.
        g.walls.clear();
        if self.platens.installed {
            for side in 0..2u8 {
                for k in 0..n {
                    let gap = super::platen_gap(&self.platens, side, self.y[k], self.radius[k]);
                    if gap >= self.skin + self.platen_cap {
                        continue;
                    }
                    let cap = super::cap_gap(&self.caps, side, k as u32);
                    if gap - cap < self.skin {
                        let fs = self
                            .walls
                            .binary_search_by_key(&(side, k as u32), |w| (w.side, w.particle))
                            .map_or(0.0, |i| self.walls[i].fs);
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
        self.index_contacts();
        self.x_ref.copy_from_slice(&self.x);
        self.y_ref.copy_from_slice(&self.y);
        self.max_disp = 0.0;
        self.platens.travel = 0.0;
        self.rebuilds += 1;
    }

    /// Derives everything the step reads from the contact and platen lists (contact runs,
    /// packed words, cross slots, CSR adjacency, buffer sizes); also used after a restore.
    pub(super) fn index_contacts(&mut self) {
        let n = self.x.len();
        // Contact runs per first particle, and the CSR adjacency of the j-side slots.
        let nc = self.pairs.len();
        self.contact_start.clear();
        self.contact_start.resize(n + 1, 0);
        for p in &self.pairs {
            self.contact_start[p[0] as usize + 1] += 1;
        }
        for k in 0..n {
            self.contact_start[k + 1] += self.contact_start[k];
        }
        // Packed hot words, and the cross slots: contacts whose j lies beyond i's chunk.
        self.cj.clear();
        self.cj.extend((0..nc).map(|c| {
            let bonded = if self.flags[c] & FLAG_BONDED != 0 {
                J_BONDED
            } else {
                0
            };
            self.pairs[c][1] | ((self.class[c] as u32) << J_CLASS_SHIFT) | bonded
        }));
        self.contact_strength.clear();
        if !self.bond_strength.is_empty() {
            let bs = &self.bond_strength;
            self.contact_strength
                .extend(self.bond_of.iter().map(|&b| match b {
                    NO_BOND => 1.0,
                    b => bs[b as usize],
                }));
        }
        let chunks = n.div_ceil(PARTICLE_CHUNK);
        self.cross_start.clear();
        let slot_j = &mut self.grid.near;
        slot_j.clear();
        for q in 0..chunks {
            self.cross_start.push(slot_j.len() as u32);
            let p0 = q * PARTICLE_CHUNK;
            let p1 = (p0 + PARTICLE_CHUNK).min(n);
            let (c0, c1) = (self.contact_start[p0], self.contact_start[p1]);
            for c in c0 as usize..c1 as usize {
                let j = self.pairs[c][1];
                if j as usize >= p1 {
                    slot_j.push(j);
                }
            }
        }
        self.cross_start.push(slot_j.len() as u32);
        let ns = slot_j.len();
        self.n_cross = ns;
        self.adj_start.clear();
        self.adj_start.resize(n + 1, 0);
        for &j in slot_j.iter() {
            self.adj_start[j as usize + 1] += 1;
        }
        for w in &self.walls {
            self.adj_start[w.particle as usize + 1] += 1;
        }
        for k in 0..n {
            self.adj_start[k + 1] += self.adj_start[k];
        }
        self.adj.clear();
        self.adj.resize(self.adj_start[n] as usize, 0);
        let fill = &mut self.grid.fill;
        fill.clear();
        fill.extend_from_slice(&self.adj_start[..n]);
        for (s, &j) in slot_j.iter().enumerate() {
            let k = j as usize;
            self.adj[fill[k] as usize] = s as u32;
            fill[k] += 1;
        }
        for (w, wc) in self.walls.iter().enumerate() {
            let k = wc.particle as usize;
            self.adj[fill[k] as usize] = (ns + w) as u32;
            fill[k] += 1;
        }
        self.out.clear();
        self.out.resize(ns + self.walls.len(), [0.0; 3]);

        self.index_subcycle();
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
