//! What the engine's arrays hold, by part: the memory per particle a run needs, which sets how
//! large a specimen one machine (or one rank) can take.
use super::Engine;

/// Bytes the engine's arrays hold (their capacity, not their length), by part.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Memory {
    /// Per-particle state, properties and rebuild references.
    pub particles: u64,
    /// The contact list: pairs, classes, flags, bond ids, histories, reference gaps, the hot
    /// loop's packed words and strength factors, the per-particle runs.
    pub contacts: u64,
    /// Cross slots and platen contacts, the j-side adjacency, the fused pass's bookkeeping.
    pub slots: u64,
    /// The bonds in specimen order.
    pub bonds: u64,
    /// Reused buffers: the neighbour grid and each rebuild block's part of the new list
    /// (a second copy of the contact list), break buffers, the split's messages.
    pub scratch: u64,
}

impl Memory {
    pub fn total(&self) -> u64 {
        self.particles + self.contacts + self.slots + self.bonds + self.scratch
    }
}

/// Bytes `v` holds.
pub(super) fn held<T>(v: &Vec<T>) -> u64 {
    (v.capacity() * std::mem::size_of::<T>()) as u64
}

impl Engine {
    /// What this engine's arrays hold now (rigid bodies and the energy tracker, both off in
    /// the paper's pipelines, not counted).
    pub fn memory(&self) -> Memory {
        let particles = [
            &self.x,
            &self.y,
            &self.theta,
            &self.vx,
            &self.vy,
            &self.omega,
            &self.fx,
            &self.fy,
            &self.torque,
            &self.mass,
            &self.inv_mass,
            &self.inv_inertia,
            &self.radius,
            &self.x_ref,
            &self.y_ref,
        ]
        .iter()
        .map(|v| held(v))
        .sum::<u64>()
            + held(&self.particle_class);
        let contacts = held(&self.pairs)
            + held(&self.class)
            + held(&self.flags)
            + held(&self.bond_of)
            + held(&self.hist)
            + held(&self.g0)
            + held(&self.cj)
            + held(&self.contact_strength)
            + held(&self.contact_start);
        let slots = held(&self.cross_start)
            + held(&self.out)
            + held(&self.walls)
            + held(&self.adj_start)
            + held(&self.adj)
            + held(&self.slotted)
            + held(&self.deferred)
            + held(&self.deferred_done)
            + held(&self.chunk_done)
            + held(&self.caps)
            + held(&self.watched);
        let bonds = held(&self.bond_pairs)
            + held(&self.bond_class)
            + held(&self.bond_state)
            + held(&self.bond_strength)
            + held(&self.bond_contact)
            + held(&self.bond_sorted)
            + held(&self.bond_rigid);
        let scratch = self.grid.held()
            + self.break_bufs.iter().map(held).sum::<u64>()
            + held(&self.break_bufs)
            + held(&self.partials)
            + held(&self.pending)
            + self.split.as_ref().map_or(0, |s| s.held());
        Memory {
            particles,
            contacts,
            slots,
            bonds,
            scratch,
        }
    }
}
