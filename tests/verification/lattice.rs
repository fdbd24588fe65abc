//! Elastic constants of a regular hexagonal bonded patch under uniaxial compression.
//!
//! Closed form (plane, thickness t). In a triangular lattice of spacing l with normal springs
//! `k_n` and shear springs `k_s` at every nearest-neighbour contact, a homogeneous strain is an
//! equilibrium with zero particle rotation (the six shear forces on a particle cancel), so the
//! strain energy per unit area is `W = 1/(2 A_c) sum_{3 directions} [k_n (l n.e.n)^2 + k_s
//! (l t.e.n)^2]`, `A_c = sqrt(3)/2 l^2`. Matching `W = 1/2 lambda (tr e)^2 + mu e:e` gives
//! `lambda + mu = sqrt(3)/2 k_n / t` and `mu = sqrt(3)/4 (k_n + k_s) / t`, hence
//!
//! `E = 2 sqrt(3) k_n (k_n + k_s) / ((3 k_n + k_s) t)`, `nu = (k_n - k_s) / (3 k_n + k_s)`.
//!
//! Linear part and bond act in parallel: for equal disks `k_n = E* t + E_c t` and
//! `k_s = E* t / kappa* + E_c t / kappa`. (k_s = 0 gives the classic central-force values
//! E = 2 k_n/(sqrt(3) t), nu = 1/3.) The disks start overlapped so every linear contact stays
//! closed: the bonds install force-free, the patch relaxes to half the overlap, and the load
//! steps are small against it. E and nu are measured from the central half of the patch
//! (least-squares strains of the particle displacements) against the mean platen stress,
//! between the relaxed and the loaded equilibrium, on a 32 x 48 patch.
//!
//! Tolerances: with kappa = 4 (nu = 0.231) E and nu within 2 %. With the paper's kappa = 1.5
//! (nu = 0.0909) E within 2 % and nu within 0.01 absolute: the finite patch (free lateral
//! edges) lowers nu by 0.003-0.005 at every kappa (measured: kappa 0 -> 0.3289 vs 1/3,
//! kappa 1.5 -> 0.0856, kappa 4 -> 0.2277), which is 6 % of the small paper value. On 64 x 96
//! (ignored test) E is within 0.1 %.
use crate::common::{hex_patch, mortar, pipeline, rel};
use itzdem::engine::{Engine, EngineParams};

const R: f64 = 0.2e-3;

/// Damped steps until the kinetic energy has fallen below `tol` (J), at most `max` steps.
fn relax(e: &mut Engine, max: usize, tol: f64) {
    for k in 0..max {
        e.step().unwrap();
        if k % 100 == 99 && e.kinetic_energy() < tol {
            break;
        }
    }
}

/// Least-squares slope of `u` against `x`.
fn slope(x: &[f64], u: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let mu = u.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(u).map(|(a, b)| (a - mx) * (b - mu)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

/// Runs the uniaxial test on a `cols` x `rows` patch; returns measured and lattice (E, nu).
fn measure(cols: usize, rows: usize, kappa: f64) -> ((f64, f64), (f64, f64)) {
    let mut p = pipeline();
    p.materials.mortar.stiffness_ratio = kappa;
    p.materials.aggregate.stiffness_ratio = kappa;
    p.solver.aggregate_mass_scaling = 1.0;
    p.solver.damping = 0.7;
    let m = mortar(&p);
    // Small enough that the relaxed bond tension (k_n overlap / 2) stays far below sigma_c A.
    let overlap = 5e-7;
    let s = hex_patch(cols, rows, R, 2.0 * R - overlap);
    let mut e = Engine::new(&s, &EngineParams::from_pipeline(&p)).unwrap();
    relax(&mut e, 20_000, 1e-20);
    let x0 = e.x().to_vec();
    let y0 = e.y().to_vec();
    let spacing = x0[cols / 2 + 1] - x0[cols / 2];
    assert!(
        rel(spacing, 2.0 * R - 0.5 * overlap) < 1e-5,
        "relaxed spacing {spacing}"
    );

    e.install_platens();
    let (b0, t0) = e.platen_positions();
    let strain = 2e-5;
    let steps = 4000;
    e.set_platen_velocity(0.5 * strain * (t0 - b0) / (steps as f64 * e.dt()));
    for _ in 0..steps {
        e.step().unwrap();
    }
    e.set_platen_velocity(0.0);
    relax(&mut e, 100_000, 1e-26);
    let (fb, ft) = e.platen_forces();
    assert!(
        rel(fb, ft) < 1e-3,
        "platen forces {fb} {ft} not in equilibrium"
    );
    let sigma = 0.5 * (fb + ft) / (cols as f64 * spacing);

    // Central half of the patch.
    let (xc, yc) = (
        x0.iter().sum::<f64>() / x0.len() as f64,
        y0.iter().sum::<f64>() / y0.len() as f64,
    );
    let (w, h) = (cols as f64 * spacing, (t0 - b0));
    let inner: Vec<usize> = (0..x0.len())
        .filter(|&k| (x0[k] - xc).abs() < 0.25 * w && (y0[k] - yc).abs() < 0.25 * h)
        .collect();
    let pick = |v: &[f64]| inner.iter().map(|&k| v[k]).collect::<Vec<_>>();
    let ux: Vec<f64> = inner.iter().map(|&k| e.x()[k] - x0[k]).collect();
    let uy: Vec<f64> = inner.iter().map(|&k| e.y()[k] - y0[k]).collect();
    let exx = slope(&pick(&x0), &ux);
    let eyy = slope(&pick(&y0), &uy);

    let kn = m.linear_modulus + m.bond_modulus;
    let ks = m.linear_modulus / m.linear_stiffness_ratio + m.bond_modulus / m.bond_stiffness_ratio;
    let e_lattice = 2.0 * 3f64.sqrt() * kn * (kn + ks) / (3.0 * kn + ks);
    let nu_lattice = (kn - ks) / (3.0 * kn + ks);
    let e_meas = -sigma / eyy;
    let nu_meas = -exx / eyy;
    assert!(eyy < 0.0 && exx > 0.0);
    assert!(eyy < 0.0 && exx > 0.0);
    ((e_meas, nu_meas), (e_lattice, nu_lattice))
}

#[test]
fn hexagonal_patch_matches_lattice_young_modulus_and_poisson_ratio() {
    // kappa = 4: nu = 0.231, large enough for a relative check.
    let ((e, nu), (e_lat, nu_lat)) = measure(32, 48, 4.0);
    assert!(rel(e, e_lat) < 0.02, "E {e:.4e} vs {e_lat:.4e}");
    assert!(rel(nu, nu_lat) < 0.02, "nu {nu:.4} vs {nu_lat:.4}");
}

#[test]
fn hexagonal_patch_with_paper_stiffness_ratio() {
    // kappa = 1.5 (paper): nu = 0.091 is small, so it is checked in absolute terms; the
    // finite patch lowers it by about 0.005 at every kappa (free edges).
    let ((e, nu), (e_lat, nu_lat)) = measure(32, 48, 1.5);
    assert!(rel(e, e_lat) < 0.02, "E {e:.4e} vs {e_lat:.4e}");
    assert!((nu - nu_lat).abs() < 0.01, "nu {nu:.4} vs {nu_lat:.4}");
}

#[test]
#[ignore]
fn large_hexagonal_patch_converges_to_lattice_modulus() {
    let ((e, nu), (e_lat, nu_lat)) = measure(64, 96, 1.5);
    assert!(rel(e, e_lat) < 0.005, "E {e:.4e} vs {e_lat:.4e}");
    assert!((nu - nu_lat).abs() < 0.01, "nu {nu:.4} vs {nu_lat:.4}");
}
