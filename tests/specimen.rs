//! Specimen generation: Walraven grading (Eq. 4), polygon edge and spacing rules (Eqs. 1-3),
//! non-overlapping packing, the ITZ layer rule (physics reference 8.2), determinism, the
//! protobuf round trip, and a clear error (not a hang) for an unreachable aggregate fraction.

use itzdem::config::{LoadedPipeline, Pipeline};
use itzdem::material::ContactClass;
use itzdem::specimen::aggregates::{self, edge_range, polygon_area};
use itzdem::specimen::grading::{ClassSampler, walraven_bracket, walraven_class_split};
use itzdem::specimen::phases::{assign_phases, classify, hilbert_index, itz_layers};
use itzdem::specimen::{self, Aggregate, Phase, io};
use itzdem::{Error, proto};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 40 x 60 mm specimen with coarse disks: a whole build takes well under a second.
fn tiny_pipeline(seed: u64, area_fraction: f64, max_attempts: u32) -> LoadedPipeline {
    let text = itzdem::config::SMALL_PIPELINE
        .replace("width_mm = 75.0", "width_mm = 40.0")
        .replace("height_mm = 150.0", "height_mm = 60.0")
        .replace("seed = 1", &format!("seed = {seed}"))
        .replace(
            "class_radius_mm = [[10.0, 15.0], [7.5, 10.0], [2.5, 7.5]]",
            "class_radius_mm = [[5.0, 7.0], [3.5, 5.0], [1.5, 3.5]]",
        )
        .replace(
            "area_fraction = 0.40",
            &format!("area_fraction = {area_fraction}"),
        )
        .replace(
            "max_attempts = 20000",
            &format!("max_attempts = {max_attempts}"),
        );
    LoadedPipeline::from_text(&text, "<tiny>").expect("tiny pipeline is valid")
}

#[test]
fn walraven_bracket_values_and_monotone() {
    // 1.065 - 0.053 - 0.012 - 0.0045 + 0.0025 = 0.998 at x = 1.
    assert!((walraven_bracket(1.0) - 0.998).abs() < 1e-12);
    assert_eq!(walraven_bracket(0.0), 0.0);
    let mut last = -1.0;
    for k in 0..=1000 {
        let v = walraven_bracket(k as f64 / 1000.0);
        assert!(v > last, "not increasing at x = {}", k as f64 / 1000.0);
        last = v;
    }
}

#[test]
fn walraven_class_split_matches_reference_numbers() {
    // Physics reference 6.1: D_max = 30 mm, classes 20-30 / 15-20 / 5-15 mm.
    let s = walraven_class_split(&[[20.0, 30.0], [15.0, 20.0], [5.0, 15.0]]);
    for (got, want) in s.iter().zip([0.249, 0.192, 0.559]) {
        assert!((got - want).abs() < 1.5e-3, "{s:?}");
    }
    let s = walraven_class_split(&[[20.0, 30.0], [10.0, 20.0], [5.0, 10.0]]);
    for (got, want) in s.iter().zip([0.249, 0.433, 0.319]) {
        assert!((got - want).abs() < 1.5e-3, "{s:?}");
    }
}

#[test]
fn class_sampler_reproduces_eq4_area_split() {
    // Sizes are drawn by number from dP/dD / D^2, so the *area* (~ D^2) below the class
    // mid-size must match Eq. 4's share of that sub-range.
    let (lo, hi, dmax) = (5.0, 15.0, 30.0);
    let s = ClassSampler::new(lo, hi, dmax);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut below, mut total) = (0.0, 0.0);
    for _ in 0..200_000 {
        let d = s.sample(&mut rng);
        assert!((lo..=hi).contains(&d));
        total += d * d;
        if d < 10.0 {
            below += d * d;
        }
    }
    let p = |d: f64| walraven_bracket(d / dmax);
    let want = (p(10.0) - p(lo)) / (p(hi) - p(lo));
    let got = below / total;
    assert!(
        (got - want).abs() < 0.005,
        "area share below 10 mm {got}, Eq. 4 {want}"
    );
}

#[test]
fn placed_aggregates_obey_edge_and_spacing_rules() {
    let lp = LoadedPipeline::load(None).unwrap();
    let cfg = &lp.pipeline.aggregates;
    let (w, h) = (
        lp.pipeline.specimen.width_mm * 1e-3,
        lp.pipeline.specimen.height_mm * 1e-3,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (aggs, report) = aggregates::generate(cfg, w, h, &mut rng).unwrap();
    assert!(aggs.len() > 10);
    let clear = cfg.boundary_clearance_mm * 1e-3;
    for a in &aggs {
        let r = a.radius;
        let (lmin, lmax) = edge_range(&a.vertices);
        assert!(lmin > cfg.alpha_min * r, "short edge {lmin} r {r}");
        assert!(lmax < cfg.alpha_max * r, "long edge {lmax} r {r}");
        let n = a.vertices.len() as u32;
        assert!((cfg.vertices[0]..=cfg.vertices[1]).contains(&n));
        assert!(polygon_area(&a.vertices) > 0.0, "counter-clockwise");
        for v in &a.vertices {
            let d = (v[0] - a.centre[0]).hypot(v[1] - a.centre[1]);
            assert!((d - r).abs() < 1e-12, "vertex off the circle");
        }
        assert!(a.centre[0] - r >= clear - 1e-12 && a.centre[0] + r <= w - clear + 1e-12);
        assert!(a.centre[1] - r >= clear - 1e-12 && a.centre[1] + r <= h - clear + 1e-12);
        let [lo, hi] = cfg.class_radius_mm[a.size_class as usize];
        assert!((lo * 1e-3..=hi * 1e-3).contains(&r));
    }
    for (i, a) in aggs.iter().enumerate() {
        for b in &aggs[i + 1..] {
            let d = (a.centre[0] - b.centre[0]).hypot(a.centre[1] - b.centre[1]);
            assert!(
                d > cfg.spacing_k * (a.radius + b.radius),
                "spacing violated"
            );
        }
    }
    // Largest first.
    assert!(aggs.windows(2).all(|p| p[0].radius >= p[1].radius));
    let total: f64 = report.iter().map(|c| c.area_fraction).sum();
    let polys: f64 = aggs.iter().map(|a| polygon_area(&a.vertices)).sum::<f64>() / (w * h);
    assert!((total - polys).abs() < 1e-12);
    assert!((total - cfg.area_fraction).abs() < 0.01, "fraction {total}");
}

#[test]
fn unreachable_fraction_is_an_error_not_a_hang() {
    let t = std::time::Instant::now();
    let lp = tiny_pipeline(1, 0.6, 300);
    match specimen::build(&lp) {
        Err(Error::Specimen(msg)) => {
            assert!(msg.contains("not reachable"), "{msg}");
            assert!(msg.contains("class 0") && msg.contains("class 2"), "{msg}");
        }
        other => panic!("expected a specimen error, got {other:?}"),
    }
    assert!(t.elapsed().as_secs_f64() < 10.0);
}

#[test]
fn tiny_build_is_fast_dense_and_overlap_free() {
    let t = std::time::Instant::now();
    let lp = tiny_pipeline(3, 0.35, 20_000);
    let (s, sum) = specimen::build(&lp).unwrap();
    let secs = t.elapsed().as_secs_f64();
    assert!(secs < 5.0, "tiny build took {secs} s");
    let p = &s.particles;
    let n = p.len();
    assert_eq!(sum.particles, n);
    assert!(
        sum.solid_fraction > 0.78,
        "solid fraction {}",
        sum.solid_fraction
    );
    let (rmin, rmax) = (4e-4, 5e-4);
    for i in 0..n {
        assert!(p.radius[i] >= rmin && p.radius[i] <= rmax);
        assert!(p.x[i] - p.radius[i] >= -1e-12 && p.x[i] + p.radius[i] <= s.width + 1e-12);
        assert!(p.y[i] - p.radius[i] >= -1e-12 && p.y[i] + p.radius[i] <= s.height + 1e-12);
    }
    // Brute force over all pairs: no overlap beyond 1e-9 of a radius.
    let mut worst = 0.0f64;
    for i in 0..n {
        for j in i + 1..n {
            let g = (p.x[i] - p.x[j]).hypot(p.y[i] - p.y[j]) - p.radius[i] - p.radius[j];
            worst = worst.max(-g / rmin);
        }
    }
    assert!(worst < 1e-9, "overlap {worst} R");
    assert!(sum.locked_in_stress_ratio < 1e-6);
    // Bonds: i < j, sorted, gap within tolerance, and every ITZ class present.
    let gap = lp.pipeline.particles.bond_gap_mm * 1e-3;
    let b = &s.bonds;
    for k in 0..b.len() {
        let (i, j) = (b.i[k] as usize, b.j[k] as usize);
        assert!(i < j);
        if k > 0 {
            assert!((b.i[k - 1], b.j[k - 1]) < (b.i[k], b.j[k]));
        }
        let g = (p.x[i] - p.x[j]).hypot(p.y[i] - p.y[j]) - p.radius[i] - p.radius[j];
        assert!(g <= gap);
    }
    for c in ContactClass::ALL {
        assert!(sum.bonds_by_phase.get(c) > 0, "no {} bonds", c.key());
    }
    assert!(sum.mean_coordination > 3.5);
    let json = serde_json::to_value(&sum).unwrap();
    for key in [
        "particles",
        "contacts",
        "bonds_by_phase",
        "aggregates_by_class",
        "aggregate_area_fraction",
        "solid_fraction",
        "mean_coordination",
        "mean_overlap_ratio",
        "locked_in_stress_ratio",
        "seed",
        "seconds",
    ] {
        assert!(json.get(key).is_some(), "specimen.json lacks {key}");
    }
}

#[test]
fn same_seed_gives_bit_identical_specimen() {
    let (a, _) = specimen::build(&tiny_pipeline(5, 0.3, 20_000)).unwrap();
    let (b, _) = specimen::build(&tiny_pipeline(5, 0.3, 20_000)).unwrap();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.particles.x), bits(&b.particles.x));
    assert_eq!(bits(&a.particles.y), bits(&b.particles.y));
    assert_eq!(bits(&a.particles.radius), bits(&b.particles.radius));
    assert_eq!(a, b);
    let (c, _) = specimen::build(&tiny_pipeline(6, 0.3, 20_000)).unwrap();
    assert_ne!(a.particles.x, c.particles.x, "another seed must differ");
}

#[test]
fn save_load_round_trip_and_rejects_bad_messages() {
    let (s, _) = specimen::build(&tiny_pipeline(2, 0.3, 20_000)).unwrap();
    let dir = std::env::temp_dir().join(format!("itzdem-specimen-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("specimen.pb.zst");
    io::save(&s, &path).unwrap();
    let back = io::load(&path).unwrap();
    assert_eq!(s, back);
    std::fs::remove_dir_all(&dir).unwrap();

    let pipeline = Pipeline::from_toml(&s.pipeline_toml, "<t>").unwrap();
    let props = itzdem::material::class_properties(&pipeline);
    let m = io::to_proto(&s, &props);
    assert_eq!(m.bond_tensile.len(), s.bonds.len());
    let k = s
        .bonds
        .class
        .iter()
        .position(|&c| c == ContactClass::Itz1)
        .unwrap();
    assert!((f64::from(m.bond_tensile[k]) - 0.8 * 20e6).abs() < 1.0);
    let broken: [fn(&mut proto::Specimen); 6] = [
        |m| m.bond_j[0] = u32::MAX,
        |m| {
            m.y.pop();
        },
        |m| m.radius[3] = -1.0,
        |m| m.bond_class[0] = 9,
        |m| m.phase[0] = 2,
        |m| m.aggregate_id[0] = 10_000,
    ];
    for f in broken {
        let mut bad = m.clone();
        f(&mut bad);
        assert!(matches!(io::from_proto(&bad), Err(Error::Specimen(_))));
    }
}

/// A hand-built bond graph (physics reference 8.2):
///
/// ```text
///   agg A: 0, 1        mortar chain 1 - 2 - 3 - 4 - 5 - 6, branches 1 - 7 - 2, 3 - 8
///   agg B: 9 bonded to 0 (two different aggregates)
/// ```
#[test]
fn reused_specimen_names_the_recipe_parts_that_differ() {
    let lp = tiny_pipeline(5, 0.3, 20_000);
    let (s, _) = specimen::build(&lp).unwrap();
    let same = lp.pipeline.clone();
    assert!(io::recipe_differences(&s, &same).is_empty());
    // Materials, ITZ and loading are the run's to choose.
    let mut p = same.clone();
    p.materials.mortar.tensile_strength_mpa *= 0.5;
    p.experiment.platen_velocity_m_s *= 0.5;
    p.itz.preset = itzdem::config::ItzPreset::Linear;
    assert!(io::recipe_differences(&s, &p).is_empty());
    let mut p = same.clone();
    p.seed += 1;
    p.particles.radius_min_mm *= 0.9;
    assert_eq!(io::recipe_differences(&s, &p), ["seed", "[particles]"]);
    let mut p = same;
    p.specimen.width_mm += 1.0;
    p.aggregates.area_fraction = 0.35;
    assert_eq!(
        io::recipe_differences(&s, &p),
        ["[specimen]", "[aggregates]"]
    );
}

#[test]
fn itz_layers_and_classes_follow_the_layer_sum_rule() {
    let phase = [
        Phase::Aggregate,
        Phase::Aggregate,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Mortar,
        Phase::Aggregate,
    ];
    let agg_id = [0, 0, -1, -1, -1, -1, -1, -1, -1, 1];
    let pairs: [(u32, u32); 10] = [
        (0, 1),
        (0, 9),
        (1, 2),
        (1, 7),
        (2, 3),
        (2, 7),
        (3, 4),
        (3, 8),
        (4, 5),
        (5, 6),
    ];
    let (bi, bj): (Vec<u32>, Vec<u32>) = pairs.iter().copied().unzip();
    let layer = itz_layers(10, &bi, &bj, &phase);
    assert_eq!(
        layer,
        vec![0, 0, 1, 2, 3, 4, 4, 1, 3]
            .into_iter()
            .chain([0])
            .collect::<Vec<u8>>()
    );
    let b = classify(bi, bj, &layer, &agg_id);
    type C = ContactClass;
    assert_eq!(
        b.class,
        vec![
            C::Aggregate,
            C::Itz1,
            C::Itz1,
            C::Itz1,
            C::Itz3,
            C::Itz2,
            C::Itz5,
            C::Itz5,
            C::Mortar,
            C::Mortar
        ]
    );
    // (2,2) is ITZ 4; (3,3) is already bulk mortar.
    assert_eq!(C::from_layer_sum(2, 2), C::Itz4);
    assert_eq!(C::from_layer_sum(3, 3), C::Mortar);

    // Phase from polygons: centre inside the square is aggregate.
    let square = Aggregate {
        id: 0,
        size_class: 0,
        centre: [0.5, 0.5],
        radius: 0.5f64.hypot(0.5),
        vertices: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
    };
    let (ph, id) = assign_phases(&[0.5, 0.9, 1.1], &[0.5, 0.1, 0.5], &[square], 2.0, 2.0).unwrap();
    assert_eq!(ph, vec![Phase::Aggregate, Phase::Aggregate, Phase::Mortar]);
    assert_eq!(id, vec![0, 0, -1]);
}

#[test]
fn hilbert_curve_steps_to_a_neighbour_cell() {
    let order = 4;
    let n = 1u32 << order;
    let mut cells: Vec<(u64, u32, u32)> = (0..n)
        .flat_map(|x| (0..n).map(move |y| (hilbert_index(order, x, y), x, y)))
        .collect();
    cells.sort();
    for (k, c) in cells.iter().enumerate() {
        assert_eq!(c.0, k as u64, "indices are a permutation");
    }
    for w in cells.windows(2) {
        let d = w[0].1.abs_diff(w[1].1) + w[0].2.abs_diff(w[1].2);
        assert_eq!(d, 1, "consecutive Hilbert cells must be adjacent");
    }
}
