//! Rigid aggregates (`solver.rigid_aggregates`) against rigid-body mechanics.
//!
//! * A free disk strikes a rigid hexagonal cluster off-centre (no damping, no friction limit
//!   reached, frictionless-free linear contact). Total linear momentum `sum m v` is conserved
//!   to round-off (1e-12 relative); angular momentum about the origin, `sum m x x v + I w`
//!   (which for a rigid body equals `M X x V + I_b w`), within 1e-3 of the exchanged amount
//!   (leapfrog staggering); the members' mutual distances stay fixed to 1e-12 relative; and
//!   the cluster picks up the translation and spin the impulse gives it: `V = J / M`,
//!   `w = (r x J) / I_b` with `J` the momentum the disk lost, within 1e-6.
//! * Bonds and contacts inside a rigid cluster are never contacts, and the critical time step
//!   of a specimen whose aggregate bonds are 10x stiffer than its mortar bonds rises when the
//!   aggregate is rigid (the aggregate springs no longer count).
use crate::common::{hex_patch, pipeline, rel, specimen};
use itzdem::engine::{Engine, EngineParams};
use itzdem::material::ContactClass;
use itzdem::specimen::{Phase, Specimen};

const R: f64 = 0.2e-3;

/// A 5 x 5 hex patch made one aggregate (id 0), bonds aggregate-class.
fn cluster() -> Specimen {
    let mut s = hex_patch(5, 5, R, 2.0 * R);
    let n = s.particles.len();
    s.particles.phase = vec![Phase::Aggregate; n];
    s.particles.aggregate_id = vec![0; n];
    s.particles.itz_layer = vec![0; n];
    s.bonds.class = vec![ContactClass::Aggregate; s.bonds.len()];
    s
}

/// The cluster and, last, the striker: a mortar disk left of the cluster's third row (row 2:
/// y = 2 h, starting at x = 0), one radius above it, 0.1 R from contact (to be sent +x: an
/// off-centre blow). Returns the specimen and the striker's height.
fn struck_cluster() -> (Specimen, f64) {
    let mut s = cluster();
    let y_row2 = 2.0 * (2.0 * R) * 3f64.sqrt() / 2.0;
    let y0 = y_row2 + R;
    let xmin = s.particles.x.iter().cloned().fold(f64::MAX, f64::min);
    s.particles
        .x
        .push(xmin - ((2.1 * R).powi(2) - R * R).sqrt());
    s.particles.y.push(y0);
    s.particles.radius.push(R);
    s.particles.phase.push(Phase::Mortar);
    s.particles.itz_layer.push(4);
    s.particles.aggregate_id.push(-1);
    (s, y0)
}

/// Appends three mortar disks in a row along y = 0 from x = `x0`, bonded to each other and
/// (ITZ-1) the first to particle `anchor`.
fn append_mortar_row(s: &mut Specimen, anchor: usize, x0: f64) {
    let n0 = s.particles.len();
    let row: Vec<(f64, f64)> = (0..3).map(|k| (x0 + 2.0 * k as f64 * R, 0.0)).collect();
    let mut extra = specimen(&row, &[R, R, R], &[(0, 1), (1, 2)]);
    s.particles.x.append(&mut extra.particles.x);
    s.particles.y.append(&mut extra.particles.y);
    s.particles.radius.append(&mut extra.particles.radius);
    s.particles.phase.append(&mut extra.particles.phase);
    s.particles.itz_layer.append(&mut extra.particles.itz_layer);
    s.particles
        .aggregate_id
        .append(&mut extra.particles.aggregate_id);
    s.bonds.i.push(anchor as u32);
    s.bonds.j.push(n0 as u32);
    s.bonds.class.push(ContactClass::Itz1);
    for k in 0..2 {
        s.bonds.i.push((n0 + k) as u32);
        s.bonds.j.push((n0 + k + 1) as u32);
        s.bonds.class.push(ContactClass::Mortar);
    }
}

/// The test pipeline with real aggregate masses and aggregate bonds 10x stiffer than mortar.
fn stiff_aggregates() -> itzdem::config::Pipeline {
    let mut p = pipeline();
    p.solver.aggregate_mass_scaling = 1.0;
    p.materials.aggregate.bond_modulus_gpa = 10.0 * p.materials.mortar.bond_modulus_gpa;
    p.materials.aggregate.linear_modulus_gpa = None;
    p
}

fn momentum(e: &Engine) -> (f64, f64, f64) {
    let (mut px, mut py, mut l) = (0.0, 0.0, 0.0);
    for k in 0..e.num_particles() {
        let m = e.mass()[k];
        let r = e.radius()[k];
        px += m * e.vx()[k];
        py += m * e.vy()[k];
        l += m * (e.x()[k] * e.vy()[k] - e.y()[k] * e.vx()[k]) + 0.5 * m * r * r * e.omega()[k];
    }
    (px, py, l)
}

#[test]
fn struck_rigid_cluster_conserves_momentum_and_stays_rigid() {
    let mut p = pipeline();
    p.solver.rigid_aggregates = true;
    p.solver.aggregate_mass_scaling = 1.0;
    let (s, y0) = struck_cluster();
    let n0 = s.particles.len() - 1;
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    assert_eq!(e.num_rigid_bodies(), 1);
    assert_eq!(e.num_contacts(), 0, "no contact inside the rigid cluster");
    let striker = n0;
    let v0 = 0.5;
    e.set_velocity(striker, v0, 0.0, 0.0);

    let m_body: f64 = (0..n0).map(|k| e.mass()[k]).sum();
    let cx: f64 = (0..n0).map(|k| e.mass()[k] * e.x()[k]).sum::<f64>() / m_body;
    let cy: f64 = (0..n0).map(|k| e.mass()[k] * e.y()[k]).sum::<f64>() / m_body;
    let i_body: f64 = (0..n0)
        .map(|k| {
            let m = e.mass()[k];
            m * (0.5 * R * R + (e.x()[k] - cx).powi(2) + (e.y()[k] - cy).powi(2))
        })
        .sum();
    let dist = |e: &Engine, a: usize, b: usize| (e.x()[a] - e.x()[b]).hypot(e.y()[a] - e.y()[b]);
    let d0: Vec<f64> = (1..n0).map(|k| dist(&e, 0, k)).collect();
    let (px0, py0, l0) = momentum(&e);
    let mut touched = false;
    for _ in 0..40_000 {
        e.step().unwrap();
        touched |= e.num_contacts() > 0;
        // Separated again: the striker moves away or has slowed and the gap is open.
        if touched && e.vx()[striker] < 0.9 * v0 && e.num_contacts() == 0 {
            break;
        }
    }
    assert!(touched, "the striker must reach the cluster");
    let (px, py, l) = momentum(&e);
    let m_s = e.mass()[striker];
    assert!(rel(px, px0) < 1e-12, "px {px} vs {px0}");
    assert!((py - py0).abs() < 1e-12 * px0.abs(), "py {py} vs {py0}");
    let exchanged = (m_s * e.vx()[striker] - m_s * v0).abs() * (y0 - cy).abs();
    assert!(
        (l - l0).abs() < 1e-3 * exchanged.max(1e-30),
        "angular momentum {l} vs {l0} (exchanged {exchanged})"
    );
    for k in 1..n0 {
        assert!(
            rel(dist(&e, 0, k), d0[k - 1]) < 1e-12,
            "member {k} moved in the body"
        );
    }
    // Impulse balance: what the striker lost, the body gained, with the spin about its centroid.
    let jx = m_s * (v0 - e.vx()[striker]);
    let jy = -m_s * e.vy()[striker];
    let body_vx: f64 = (0..n0).map(|k| e.mass()[k] * e.vx()[k]).sum::<f64>() / m_body;
    let body_vy: f64 = (0..n0).map(|k| e.mass()[k] * e.vy()[k]).sum::<f64>() / m_body;
    assert!(
        rel(body_vx, jx / m_body) < 1e-9,
        "V {body_vx} vs J/M {}",
        jx / m_body
    );
    assert!((body_vy - jy / m_body).abs() < 1e-9 * (jx / m_body).abs());
    let w = e.omega()[0];
    assert!(
        w != 0.0 && (0..n0).all(|k| e.omega()[k] == w),
        "one spin for all members"
    );
    // Angular momentum the body took about its own centroid (striker's loss about it,
    // corrected for the centroid's motion) over its inertia.
    let l_body = l
        - m_s * (e.x()[striker] * e.vy()[striker] - e.y()[striker] * e.vx()[striker])
        - 0.5 * m_s * R * R * e.omega()[striker];
    let bx: f64 = (0..n0).map(|k| e.mass()[k] * e.x()[k]).sum::<f64>() / m_body;
    let by: f64 = (0..n0).map(|k| e.mass()[k] * e.y()[k]).sum::<f64>() / m_body;
    let l_spin = l_body - m_body * (bx * body_vy - by * body_vx);
    assert!(
        rel(w, l_spin / i_body) < 1e-6,
        "w {w} vs L/I {}",
        l_spin / i_body
    );
}

#[test]
fn rigid_aggregates_drop_their_springs_from_the_time_step() {
    // A row of mortar disks bonded to a rigid cluster; aggregate bonds 10x stiffer.
    let mut s = cluster();
    let xmax = s.particles.x.iter().cloned().fold(f64::MIN, f64::max);
    // Bottom-right cluster disk (index 4, at y = 0) to the first row disk.
    append_mortar_row(&mut s, 4, xmax + 2.0 * R);
    let n_row = 3;
    let mut p = stiff_aggregates();
    let deformable = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    p.solver.rigid_aggregates = true;
    let rigid = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    assert_eq!(
        rigid.num_contacts(),
        n_row,
        "only the ITZ and mortar bonds are contacts"
    );
    assert!(
        rigid.critical_dt() > 2.0 * deformable.critical_dt(),
        "rigid {} vs deformable {}",
        rigid.critical_dt(),
        deformable.critical_dt()
    );
    assert!(rigid.bond_states().iter().all(|&b| b == 3));
}
