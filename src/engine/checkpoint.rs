//! Saving and restoring the solver state bit for bit (`proto::EngineState`).
//!
//! Saved: every array a step reads from the previous one (positions, rotations, half-step
//! velocities, last unbalanced forces, inverse masses, Verlet reference positions, the sorted
//! contact list with classes, flags, bond links and shear / bond force history, the platen
//! contacts and the capped particles' reference gaps, bond states, platens, step, time, dt).
//! Not saved: what is derived from those (packed contact words, contact runs, cross slots,
//! CSR adjacency; rebuilt by `index_contacts`) or rewritten before it is read (cross and
//! platen slots, scratch), and what comes from the specimen and pipeline (masses, radii,
//! properties, domain). A restored
//! engine therefore takes exactly the steps the saved one would have taken.
use super::{
    Engine, EngineParams, FLAG_BONDED, History, NO_BOND, PlatenCap, Platens, WallContact, cap_gap,
};
use crate::contact::BondForces;
use crate::error::{Error, Result};
use crate::material::N_CLASSES;
use crate::proto;
use crate::specimen::Specimen;

fn bad(message: impl Into<String>) -> Error {
    Error::Other(format!(
        "saved solver state does not fit the specimen: {}",
        message.into()
    ))
}

impl Engine {
    /// The state a later [`Engine::restore`] continues from. Call between steps, after
    /// [`Engine::drain_breaks`] (undrained break events are not part of the state).
    pub fn save_state(&self) -> proto::EngineState {
        self.assert_contacts_here();
        let hist = |f: fn(&History) -> f64| self.hist.iter().map(f).collect::<Vec<f64>>();
        proto::EngineState {
            step: self.step,
            time: self.time,
            dt: self.dt,
            dt_critical: self.dt_critical,
            max_disp: self.max_disp,
            rebuilds: self.rebuilds,
            x: self.x.clone(),
            y: self.y.clone(),
            theta: self.theta.clone(),
            vx: self.vx.clone(),
            vy: self.vy.clone(),
            omega: self.omega.clone(),
            fx: self.fx.clone(),
            fy: self.fy.clone(),
            torque: self.torque.clone(),
            inv_mass: self.inv_mass.clone(),
            inv_inertia: self.inv_inertia.clone(),
            x_ref: self.x_ref.clone(),
            y_ref: self.y_ref.clone(),
            pair_i: self.pairs.iter().map(|p| p[0]).collect(),
            pair_j: self.pairs.iter().map(|p| p[1]).collect(),
            contact_class: self.class.clone(),
            contact_flags: self.flags.clone(),
            bond_of: self.bond_of.clone(),
            shear_force: hist(|h| h.fs),
            bond_normal: hist(|h| h.bond.fn_),
            bond_shear: hist(|h| h.bond.fs),
            bond_moment: hist(|h| h.bond.m),
            // Empty when no contact has a reference gap (the common case, and old files).
            reference_gap: if self.g0.iter().any(|&g| g != 0.0) {
                self.g0.clone()
            } else {
                Vec::new()
            },
            wall_particle: self.walls.iter().map(|w| w.particle).collect(),
            wall_side: self.walls.iter().map(|w| w.side).collect(),
            wall_shear: self.walls.iter().map(|w| w.fs).collect(),
            wall_normal: self.walls.iter().map(|w| w.fn_).collect(),
            bond_state: self.bond_state.clone(),
            platens_installed: self.platens.installed,
            platen_bottom: self.platens.bottom,
            platen_top: self.platens.top,
            platen_velocity: self.platens.velocity,
            platen_force_bottom: self.platens.force.0,
            platen_force_top: self.platens.force.1,
            platen_travel: self.platens.travel,
            cap_particle: self.caps.iter().map(|c| c.particle).collect(),
            cap_side: self.caps.iter().map(|c| c.side as u32).collect(),
            cap_gap: self.caps.iter().map(|c| c.gap).collect(),
            sides_installed: self.sides.is_some(),
            side_left: self.sides.map_or(0.0, |s| s.left),
            side_right: self.sides.map_or(0.0, |s| s.right),
            side_velocity: self.sides.map_or(0.0, |s| s.velocity),
            side_force_left: self.sides.map_or(0.0, |s| s.force.0),
            side_force_right: self.sides.map_or(0.0, |s| s.force.1),
            ..self.body_state()
        }
    }

    /// The rigid aggregates' part of the state (all empty when they are off).
    fn body_state(&self) -> proto::EngineState {
        let Some(bd) = &self.bodies else {
            return proto::EngineState::default();
        };
        let [x, y, theta, vx, vy, omega, fx, fy] = bd.state().map(|v| v.clone());
        proto::EngineState {
            body_x: x,
            body_y: y,
            body_theta: theta,
            body_vx: vx,
            body_vy: vy,
            body_omega: omega,
            body_fx: fx,
            body_fy: fy,
            ..proto::EngineState::default()
        }
    }

    /// An engine for `specimen` and `p` in the saved state `s`. Errors (never panics) when `s`
    /// does not fit the specimen: array lengths, indices, order.
    pub fn restore(
        specimen: &Specimen,
        p: &EngineParams,
        s: &proto::EngineState,
    ) -> Result<Engine> {
        let mut e = Engine::new(specimen, p)?;
        let n = e.x.len();
        let nb = e.bond_state.len();
        check_lengths(s, n, nb)?;
        let pairs = saved_pairs(s, n, nb)?;
        e.caps = saved_caps(s, n)?;
        let walls = saved_walls(s, n, &e.caps)?;
        if !(s.dt > 0.0 && s.dt.is_finite()) {
            return Err(bad(format!("time step {}", s.dt)));
        }
        e.load_state(s, pairs, walls);
        e.load_bodies(s)?;
        e.index_contacts();
        Ok(e)
    }

    /// Takes over the checked state `s` with its contact pairs and platen contacts.
    fn load_state(
        &mut self,
        s: &proto::EngineState,
        pairs: Vec<[u32; 2]>,
        walls: Vec<WallContact>,
    ) {
        let e = self;
        let nc = pairs.len();
        e.x.clone_from(&s.x);
        e.y.clone_from(&s.y);
        e.theta.clone_from(&s.theta);
        e.vx.clone_from(&s.vx);
        e.vy.clone_from(&s.vy);
        e.omega.clone_from(&s.omega);
        e.fx.clone_from(&s.fx);
        e.fy.clone_from(&s.fy);
        e.torque.clone_from(&s.torque);
        e.inv_mass.clone_from(&s.inv_mass);
        e.inv_inertia.clone_from(&s.inv_inertia);
        e.x_ref.clone_from(&s.x_ref);
        e.y_ref.clone_from(&s.y_ref);
        e.pairs = pairs;
        e.class.clone_from(&s.contact_class);
        e.flags.clone_from(&s.contact_flags);
        e.bond_of.clone_from(&s.bond_of);
        e.hist = (0..nc)
            .map(|c| History {
                fs: s.shear_force[c],
                bond: BondForces {
                    fn_: s.bond_normal[c],
                    fs: s.bond_shear[c],
                    m: s.bond_moment[c],
                },
            })
            .collect();
        e.g0 = (0..nc)
            .map(|c| s.reference_gap.get(c).copied().unwrap_or(0.0))
            .collect();
        e.walls = walls;
        e.bond_state.clone_from(&s.bond_state);
        e.point_bonds(0..nc);
        e.platens = Platens {
            installed: s.platens_installed,
            bottom: s.platen_bottom,
            top: s.platen_top,
            velocity: s.platen_velocity,
            force: (s.platen_force_bottom, s.platen_force_top),
            travel: s.platen_travel,
        };
        e.sides = s.sides_installed.then_some(super::SideWalls {
            left: s.side_left,
            right: s.side_right,
            velocity: s.side_velocity,
            force: (s.side_force_left, s.side_force_right),
        });
        e.set_dt(s.dt);
        e.dt_critical = s.dt_critical;
        e.time = s.time;
        e.step = s.step;
        e.max_disp = s.max_disp;
        e.rebuilds = s.rebuilds;
    }

    /// The rigid aggregates' saved state; refused when the state has bodies and the engine
    /// none.
    fn load_bodies(&mut self, s: &proto::EngineState) -> Result<()> {
        let body = [
            &s.body_x[..],
            &s.body_y[..],
            &s.body_theta[..],
            &s.body_vx[..],
            &s.body_vy[..],
            &s.body_omega[..],
            &s.body_fx[..],
            &s.body_fy[..],
        ];
        match &mut self.bodies {
            Some(bd) => bd.set_state(body).map_err(bad),
            None if body.iter().any(|v| !v.is_empty()) => Err(bad(
                "the state has aggregate bodies, the pipeline has solver.rigid_aggregates off",
            )),
            None => Ok(()),
        }
    }
}

/// Every per-particle array has `n` entries, the bond states `nb`, and every per-contact
/// array as many as `pair_i` (the reference gaps may be empty).
fn check_lengths(s: &proto::EngineState, n: usize, nb: usize) -> Result<()> {
    let per_particle = [
        ("x", s.x.len()),
        ("y", s.y.len()),
        ("theta", s.theta.len()),
        ("vx", s.vx.len()),
        ("vy", s.vy.len()),
        ("omega", s.omega.len()),
        ("fx", s.fx.len()),
        ("fy", s.fy.len()),
        ("torque", s.torque.len()),
        ("inv_mass", s.inv_mass.len()),
        ("inv_inertia", s.inv_inertia.len()),
        ("x_ref", s.x_ref.len()),
        ("y_ref", s.y_ref.len()),
    ];
    for (name, len) in per_particle {
        if len != n {
            return Err(bad(format!(
                "`{name}` has {len} entries, the specimen {n} particles"
            )));
        }
    }
    if s.bond_state.len() != nb {
        return Err(bad(format!(
            "{} bond states, the specimen has {nb} bonds",
            s.bond_state.len()
        )));
    }
    let nc = s.pair_i.len();
    for (name, len) in [
        ("pair_j", s.pair_j.len()),
        ("contact_class", s.contact_class.len()),
        ("contact_flags", s.contact_flags.len()),
        ("bond_of", s.bond_of.len()),
        ("shear_force", s.shear_force.len()),
        ("bond_normal", s.bond_normal.len()),
        ("bond_shear", s.bond_shear.len()),
        ("bond_moment", s.bond_moment.len()),
    ] {
        if len != nc {
            return Err(bad(format!("`{name}` has {len} entries, pair_i {nc}")));
        }
    }
    if !s.reference_gap.is_empty() && s.reference_gap.len() != nc {
        return Err(bad(format!(
            "`reference_gap` has {} entries, pair_i {nc}",
            s.reference_gap.len()
        )));
    }
    Ok(())
}

/// The saved contact pairs, each (i < j) of existing particles, sorted, with a class, flags
/// and bond in range.
fn saved_pairs(s: &proto::EngineState, n: usize, nb: usize) -> Result<Vec<[u32; 2]>> {
    let nc = s.pair_i.len();
    let mut pairs = Vec::with_capacity(nc);
    for c in 0..nc {
        let pair = [s.pair_i[c], s.pair_j[c]];
        let sorted = pairs.last().is_none_or(|last: &[u32; 2]| *last < pair);
        if pair[0] >= pair[1] || pair[1] as usize >= n || !sorted {
            return Err(bad(format!(
                "contact {c} joins {} and {} ({n} particles, sorted pairs required)",
                pair[0], pair[1]
            )));
        }
        let bond = s.bond_of[c];
        if s.contact_class[c] as usize >= N_CLASSES
            || (bond != NO_BOND && bond as usize >= nb)
            || (s.contact_flags[c] & FLAG_BONDED != 0 && bond == NO_BOND)
        {
            return Err(bad(format!(
                "contact {c}: class, flags or bond out of range"
            )));
        }
        pairs.push(pair);
    }
    Ok(pairs)
}

/// The saved capped particles, sorted by (side, particle), with finite gaps.
fn saved_caps(s: &proto::EngineState, n: usize) -> Result<Vec<PlatenCap>> {
    let ncap = s.cap_particle.len();
    if s.cap_side.len() != ncap || s.cap_gap.len() != ncap {
        return Err(bad("platen cap arrays differ in length"));
    }
    let mut caps: Vec<PlatenCap> = Vec::with_capacity(ncap);
    for k in 0..ncap {
        let cap = PlatenCap {
            side: s.cap_side[k].min(255) as u8,
            particle: s.cap_particle[k],
            gap: s.cap_gap[k],
        };
        let sorted = caps
            .last()
            .is_none_or(|l| (l.side, l.particle) < (cap.side, cap.particle));
        if cap.particle as usize >= n || cap.side > 1 || !sorted || !cap.gap.is_finite() {
            return Err(bad(format!("platen cap {k} out of range or order")));
        }
        caps.push(cap);
    }
    Ok(caps)
}

/// The saved platen contacts, sorted by (side, particle), with the reference gaps of the
/// capped particles `caps`.
fn saved_walls(s: &proto::EngineState, n: usize, caps: &[PlatenCap]) -> Result<Vec<WallContact>> {
    let nw = s.wall_particle.len();
    if s.wall_side.len() != nw || s.wall_shear.len() != nw || s.wall_normal.len() != nw {
        return Err(bad("platen contact arrays differ in length"));
    }
    let mut walls: Vec<WallContact> = Vec::with_capacity(nw);
    for w in 0..nw {
        let wc = WallContact {
            particle: s.wall_particle[w],
            side: s.wall_side[w],
            fs: s.wall_shear[w],
            fn_: s.wall_normal[w],
            cap: cap_gap(caps, s.wall_side[w], s.wall_particle[w]),
        };
        let sorted = walls
            .last()
            .is_none_or(|l| (l.side, l.particle) < (wc.side, wc.particle));
        let max_side = if s.sides_installed { 3 } else { 1 };
        if wc.particle as usize >= n || wc.side > max_side || !sorted {
            return Err(bad(format!("platen contact {w} out of range or order")));
        }
        walls.push(wc);
    }
    Ok(walls)
}
