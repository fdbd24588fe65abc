//! The lanes loop against the scalar law, contact by contact: many random contact states
//! (bonded and unbonded, tension and compression, gap open and closed, breaking in tension
//! and in shear, zero shear, both rotation signs, several classes with their own constants,
//! per-bond strength factors, sliding at the friction limit), fed to every lanes build this
//! CPU runs and to the scalar loop ([`super::super::contact_pair`], i.e.
//! `contact::linear::update` and `contact::parallel_bond::update`). Forces, torques, cross
//! slots, new histories, bond flags and break records must agree bit for bit.
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::portable;
use crate::contact::BondForces;
use crate::engine::forces::{ClassConsts, Inputs, Outputs, chunk};
use crate::engine::integrate::StateView;
use crate::engine::{History, Isa, J_BONDED, J_CLASS_SHIFT, Kernel, PARTICLE_CHUNK, RawBreak};
use crate::material::{ContactProps, N_CLASSES};

/// One random contact set over a little more than two chunks of particles.
struct Case {
    x: Vec<f64>,
    y: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    w: Vec<f64>,
    r: Vec<f64>,
    contact_start: Vec<u32>,
    pairs: Vec<[u32; 2]>,
    cross_start: Vec<u32>,
    cj: Vec<u32>,
    hist: Vec<History>,
    g0: Vec<f64>,
    strength: Vec<f64>,
    classes: [ClassConsts; 8],
}

/// What a contact pass leaves: per particle force and torque, cross slots, histories, j
/// words and breaks, as bits.
#[derive(PartialEq, Debug)]
struct Pass {
    forces: Vec<[u64; 3]>,
    slots: Vec<[u64; 3]>,
    hist: Vec<[u64; 4]>,
    cj: Vec<u32>,
    breaks: Vec<(u32, bool, u64, u64, [u64; 3])>,
}

const R0: f64 = 1e-4;
/// Grid columns of the particle layout.
const COLS: usize = 48;

fn props(rng: &mut ChaCha8Rng, class: usize) -> ContactProps {
    ContactProps {
        linear_modulus: rng.random_range(1e9..3e10),
        // Class 1 has no linear shear stiffness (a zero ratio).
        linear_stiffness_ratio: if class == 1 {
            0.0
        } else {
            rng.random_range(1.0..3.0)
        },
        bond_modulus: rng.random_range(1e9..3e10),
        bond_stiffness_ratio: if class == 2 {
            0.0
        } else {
            rng.random_range(1.0..3.0)
        },
        // Class 3 slides at once (friction 0: the force is the zero limit with the trial's
        // sign).
        friction: if class == 3 {
            0.0
        } else {
            rng.random_range(0.1..0.9)
        },
        radius_multiplier: rng.random_range(0.5..1.0),
        tensile_strength: rng.random_range(1e6..1e7),
        cohesion: rng.random_range(1e6..2e7),
        tan_friction_angle: rng.random_range(0.0..1.2),
        moment_factor: rng.random_range(0.0..1.0),
    }
}

impl Case {
    fn new(seed: u64, scatter: bool) -> Case {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 2 * PARTICLE_CHUNK + 300;
        let dt = 1e-7;
        let class_props: Vec<ContactProps> = (0..N_CLASSES).map(|c| props(&mut rng, c)).collect();
        let classes = std::array::from_fn(|c| {
            let p = class_props[c % N_CLASSES];
            let inv = |k: f64| if k > 0.0 { 1.0 / k } else { 0.0 };
            ClassConsts {
                props: p,
                inv_kappa: [inv(p.linear_stiffness_ratio), inv(p.bond_stiffness_ratio)],
                dt: if c == 7 { dt / 3.0 } else { dt },
            }
        });
        // A jittered grid of spacing 2 R0, radii 0.8-1.2 R0: neighbours overlap or not.
        let mut c = Case {
            x: vec![],
            y: vec![],
            vx: vec![],
            vy: vec![],
            w: vec![],
            r: vec![],
            contact_start: vec![0],
            pairs: vec![],
            cross_start: vec![0],
            cj: vec![],
            hist: vec![],
            g0: vec![],
            strength: vec![],
            classes,
        };
        for i in 0..n {
            c.x.push((i % COLS) as f64 * 2.0 * R0 + rng.random_range(-0.2..0.2) * R0);
            c.y.push((i / COLS) as f64 * 2.0 * R0 + rng.random_range(-0.2..0.2) * R0);
            c.r.push(rng.random_range(0.8..1.2) * R0);
            // One particle in eight at rest (no shear increment from it).
            let moving = rng.random_bool(0.875);
            let v = if moving { 1e-1 } else { 0.0 };
            c.vx.push(rng.random_range(-1.0..1.0) * v);
            c.vy.push(rng.random_range(-1.0..1.0) * v);
            c.w.push(rng.random_range(-1.0..1.0) * v / R0);
        }
        for i in 0..n {
            let mut js: Vec<usize> = [1, COLS - 1, COLS, COLS + 1]
                .iter()
                .map(|d| i + d)
                .filter(|_| rng.random_bool(0.8))
                .collect();
            // Now and then a far partner (open unless bonded), often in a later chunk.
            if rng.random_bool(0.1) {
                js.push(i + rng.random_range(1..3 * PARTICLE_CHUNK));
            }
            js.retain(|&j| j < n);
            js.sort_unstable();
            js.dedup();
            for j in js {
                let (xi, yi, xj, yj) = (c.x[i], c.y[i], c.x[j], c.y[j]);
                let (dx, dy) = (xj - xi, yj - yi);
                let gap = (dx * dx + dy * dy).sqrt() - c.r[i] - c.r[j];
                let bonded = rng.random_bool(0.6);
                let class = rng.random_range(0..16u32);
                c.pairs.push([i as u32, j as u32]);
                c.cj.push(j as u32 | (class << J_CLASS_SHIFT) | if bonded { J_BONDED } else { 0 });
                // The reference gap: mostly 0, else so that the linear part's own gap is a
                // small one of either sign.
                c.g0.push(if rng.random_bool(0.7) {
                    0.0
                } else {
                    gap - rng.random_range(-0.05..0.05) * R0
                });
                c.strength.push(if scatter {
                    rng.random_range(0.5..1.5)
                } else {
                    1.0
                });
                // Bond forces about their strength limits (either side, either sign), so
                // that some break in tension and some in shear.
                let p = &classes[class as usize & 7].props;
                let area = 2.0 * p.radius_multiplier * R0;
                let fs_scale = match rng.random_range(0..4) {
                    // Far beyond any friction limit: slides.
                    0 => 1e9,
                    1 => 0.0,
                    _ => 1e3,
                };
                c.hist.push(History {
                    fs: rng.random_range(-1.0..1.0) * fs_scale,
                    bond: if bonded {
                        BondForces {
                            fn_: rng.random_range(-1.5..1.5) * p.tensile_strength * area,
                            fs: rng.random_range(-1.5..1.5) * p.cohesion * area,
                            m: rng.random_range(-0.5..0.5) * p.tensile_strength * area * R0,
                        }
                    } else {
                        BondForces::default()
                    },
                });
            }
            c.contact_start.push(c.pairs.len() as u32);
        }
        if !scatter {
            c.strength.clear();
        }
        for q in 0..n.div_ceil(PARTICLE_CHUNK) {
            let p1 = ((q + 1) * PARTICLE_CHUNK).min(n);
            let (a, b) = (
                c.contact_start[q * PARTICLE_CHUNK] as usize,
                c.contact_start[p1] as usize,
            );
            let cross = c.pairs[a..b].iter().filter(|[_, j]| *j as usize >= p1);
            c.cross_start.push(c.cross_start[q] + cross.count() as u32);
        }
        c
    }

    /// The contact pass over every chunk in the build `isa` (`lanes`: the lanes loop, else the
    /// scalar one), or with `direct` running each chunk through it instead.
    fn run(
        &self,
        isa: Isa,
        lanes: bool,
        prefetch: bool,
        direct: Option<fn(&Inputs, usize, Outputs)>,
    ) -> Pass {
        let n = self.x.len();
        let tables = super::Tables::of(&self.classes);
        let inp = Inputs {
            state: StateView::of_slices(&self.x, &self.y, &self.vx, &self.vy, &self.w),
            r: &self.r,
            contact_start: &self.contact_start,
            cbase: 0,
            pairs: &self.pairs,
            cross_start: &self.cross_start,
            classes: &self.classes,
            tables: &tables,
            strength: &self.strength,
            g0: &self.g0,
            isa,
            lanes,
            prefetch,
        };
        let n_chunks = n.div_ceil(PARTICLE_CHUNK);
        let (mut fx, mut fy, mut tq) = (vec![f64::NAN; n], vec![f64::NAN; n], vec![f64::NAN; n]);
        let mut hist = self.hist.clone();
        let mut cj = self.cj.clone();
        let mut out = vec![[f64::NAN; 3]; *self.cross_start.last().unwrap() as usize];
        let mut breaks = vec![Vec::new(); n_chunks];
        for q in 0..n_chunks {
            let p0 = q * PARTICLE_CHUNK;
            let c0 = self.contact_start[p0] as usize;
            let (s0, s1) = (
                self.cross_start[q] as usize,
                self.cross_start[q + 1] as usize,
            );
            let o = Outputs {
                fx: &mut fx[p0..],
                fy: &mut fy[p0..],
                tq: &mut tq[p0..],
                hist: &mut hist[c0..],
                cj: &mut cj[c0..],
                out: &mut out[s0..s1],
                breaks: &mut breaks[q..q + 1],
                partials: &mut [],
            };
            match direct {
                Some(f) => f(&inp, q, o),
                None => chunk(&inp, q, o),
            }
        }
        let bits3 = |v: [f64; 3]| v.map(f64::to_bits);
        Pass {
            forces: (0..n).map(|p| bits3([fx[p], fy[p], tq[p]])).collect(),
            slots: out.into_iter().map(bits3).collect(),
            hist: hist
                .iter()
                .map(|h| [h.fs, h.bond.fn_, h.bond.fs, h.bond.m].map(f64::to_bits))
                .collect(),
            cj,
            breaks: breaks
                .iter()
                .flatten()
                .map(|b: &RawBreak| {
                    (
                        b.contact,
                        b.failure.mode == crate::contact::FailureMode::Tensile,
                        b.failure.sigma.to_bits(),
                        b.failure.tau.to_bits(),
                        b.at.map(f64::to_bits),
                    )
                })
                .collect(),
        }
    }
}

/// The first difference of two results, for the failure message.
fn first_difference(a: &Pass, b: &Pass) -> String {
    macro_rules! check {
        ($f:ident) => {
            if let Some(k) = (0..a.$f.len().max(b.$f.len())).find(|&k| a.$f.get(k) != b.$f.get(k)) {
                return format!(
                    "{} {k}: {:?} against {:?}",
                    stringify!($f),
                    a.$f.get(k),
                    b.$f.get(k)
                );
            }
        };
    }
    check!(forces);
    check!(slots);
    check!(hist);
    check!(cj);
    check!(breaks);
    "none".into()
}

#[test]
fn every_lanes_build_gives_the_scalar_laws_bits() {
    let mut ran = std::collections::BTreeSet::new();
    let (mut tensile, mut shear, mut open, mut closed, mut contacts) = (0, 0, 0, 0, 0);
    for seed in 0..6 {
        let case = Case::new(seed, seed % 2 == 1);
        let scalar = case.run(Isa::Portable, false, seed % 3 == 0, None);
        ran.insert("scalar");
        contacts += case.pairs.len();
        tensile += scalar.breaks.iter().filter(|b| b.1).count();
        shear += scalar.breaks.iter().filter(|b| !b.1).count();
        for (c, &[i, j]) in case.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let (dx, dy) = (case.x[j] - case.x[i], case.y[j] - case.y[i]);
            let lgap = (dx * dx + dy * dy).sqrt() - case.r[i] - case.r[j] - case.g0[c];
            if lgap >= 0.0 {
                open += 1;
            } else {
                closed += 1;
            }
        }
        let mut check = |name: &'static str, got: Pass| {
            assert!(
                got == scalar,
                "{name}, seed {seed}: differs from the scalar law at {}",
                first_difference(&got, &scalar)
            );
            ran.insert(name);
        };
        for kernel in [
            Kernel::LanesAvx512,
            Kernel::LanesAvx2,
            Kernel::LanesPortable,
        ] {
            if kernel.runs_here() {
                assert!(kernel.lanes());
                check(kernel.name(), case.run(kernel.isa(), true, true, None));
            }
        }
        // The portable core at the AVX-512 width: the batching and tails of eight lanes on
        // any machine.
        check(
            "lanes-portable-8",
            case.run(Isa::Portable, true, false, Some(portable::chunk_n::<8>)),
        );
    }
    println!(
        "ran: {ran:?}; {contacts} contacts, {open} open, {closed} closed, {tensile} tensile and {shear} shear breaks"
    );
    assert!(
        tensile > 100 && shear > 100,
        "{tensile} tensile, {shear} shear breaks"
    );
    assert!(open > 1000 && closed > 1000, "{open} open, {closed} closed");
    for must in ["scalar", "lanes-portable", "lanes-portable-8"] {
        assert!(ran.contains(must), "{must} did not run: {ran:?}");
    }
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx2") {
            assert!(ran.contains("lanes-avx2"), "the CPU has AVX2: {ran:?}");
        }
        if is_x86_feature_detected!("avx512f") {
            assert!(ran.contains("lanes-avx512"), "the CPU has AVX-512: {ran:?}");
        }
    }
}
