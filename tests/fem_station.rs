//! The generated space station: a free-free station has exactly six zero
//! eigenvalues (dense generalized eigen solve on a small one) and its
//! assembled stiffness annihilates the six rigid-body vectors; the mass in
//! M equals the analytic sum `Σ ρAL + Σ μL + Σ m_point`; the bundled specs
//! load and have the DOF counts their headers promise; supports remove the
//! rigid-body modes.
mod fem_common;

use dashpot_core::{sparse, Direction};
use dashpot_fem::assembly::assemble;
use dashpot_fem::rigid::rigid_body_vectors;
use dashpot_fem::spec::{load_spec_file, parse_spec};
use dashpot_fem::summary::{mass_properties, ModelSummary};
use dashpot_fem::*;
use fem_common::generalized_eigenvalues;

const TINY: &str = r#"
[station]
bays = 3
bay_length = 4.0
width = 3.0
refine = 2

[[station.module]]
bay = 2
side = "-z"
length = 8.0
radius = 2.0
thickness = 0.004
contents_mass = 5000.0
segments = 3

[[station.wing]]
end = "a"
side = "+y"
length = 12.0
panels = 3
blanket_mass = 200.0

[[station.wing]]
end = "b"
side = "-z"
length = 12.0
panels = 3
blanket_mass = 200.0

[[station.radiator]]
bay = 3
side = "+z"
length = 5.0
panels = 2
panel_mass = 100.0

[[station.docking]]
at = "module1_end"
mass = 9000.0
inertia = [1.0e4, 2.0e4, 2.0e4]
"#;

#[test]
fn free_free_station_has_exactly_six_zero_eigenvalues() {
    let mesh = parse_spec(TINY, "tiny.toml").unwrap();
    let sys = assemble(&mesh).unwrap();
    assert!(
        sys.n() <= 1500,
        "dense check needs a small model, got {}",
        sys.n()
    );
    sys.validate().unwrap();
    let ev = generalized_eigenvalues(&sys);
    let top = *ev.last().unwrap();
    // rigid modes sit at rounding level (~1e-17 |λ_max| here); the first
    // flexible mode (~0.3 Hz) is ~5e-10 |λ_max|: the line is drawn at
    // 1e-13 |λ_max| and the gap must be three decades on each side
    let zero = 1e-13 * top;
    let nzero = ev.iter().filter(|l| l.abs() <= zero).count();
    assert_eq!(nzero, 6, "eigenvalues: {:?} … (λmax {top:e})", &ev[..10]);
    assert!(
        ev[5].abs() < 1e-3 * zero && ev[6] > 1e3 * zero,
        "no gap: λ6 = {:e}, λ7 = {:e}",
        ev[5],
        ev[6]
    );
    assert!(ev[6] > 0.0 && ev.iter().all(|l| *l > -zero));
}

#[test]
fn stiffness_annihilates_the_rigid_body_vectors_and_mass_is_the_analytic_sum() {
    for mass in [MassFormulation::Consistent, MassFormulation::Lumped] {
        let mut mesh = parse_spec(TINY, "tiny.toml").unwrap();
        mesh.mass = mass;
        let sys = assemble(&mesh).unwrap();
        let r = rigid_body_vectors(&mesh, &sys.dofs);
        let kmax = sys.K.val().iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut y = vec![0.0; sys.n()];
        for (a, v) in r.iter().enumerate() {
            sparse::sym_matvec(sys.K.as_ref(), v, &mut y);
            let vmax = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let worst = y.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(worst <= 1e-12 * kmax * vmax, "mode {a}: |K r| = {worst:e}");
        }
        // analytic mass, computed here from the spec's numbers
        let pipe = |r: f64, t: f64| std::f64::consts::PI * (r * r - (r - t) * (r - t));
        let rho = 2700.0;
        let mut structural = 0.0;
        for e in &mesh.elements {
            let (a, b) = (mesh.nodes[e.nodes[0]].x, mesh.nodes[e.nodes[1]].x);
            let l = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            let Section::Beam {
                shape: BeamShape::Pipe { r, t },
                ..
            } = mesh.sections[e.section]
            else {
                panic!("station members are pipes")
            };
            structural += rho * pipe(r, t) * l;
        }
        let expected = structural + 5000.0 + 2.0 * 200.0 + 100.0 + 9000.0;
        let summary = ModelSummary::of(&mesh, &sys);
        assert!(
            (summary.total_mass - expected).abs() <= 1e-10 * expected,
            "{} vs {expected}",
            summary.total_mass
        );
        for a in 0..3 {
            let m = summary.assembled_mass[a];
            assert!(
                (m - expected).abs() <= 1e-10 * expected,
                "{mass:?} rigid mass {a}: {m} vs {expected}"
            );
        }
        // rotary inertia: rᵀ M r about x includes the docking inertia
        sparse::sym_matvec(sys.M.as_ref(), &r[3], &mut y);
        let jx: f64 = r[3].iter().zip(&y).map(|(a, b)| a * b).sum();
        assert!(jx > 1.0e4);
    }
}

#[test]
fn refinement_keeps_geometry_and_mass_and_scales_dofs() {
    let base = parse_spec(TINY, "tiny.toml").unwrap();
    let fine = parse_spec(&TINY.replace("refine = 2", "refine = 5"), "tiny5.toml").unwrap();
    let (m0, c0) = mass_properties(&base);
    let (m1, c1) = mass_properties(&fine);
    assert!((m0 - m1).abs() <= 1e-10 * m0);
    for k in 0..3 {
        assert!((c0[k] - c1[k]).abs() < 1e-9);
    }
    // extra nodes per member = refine − 1
    let members = base.elements.len() / 2;
    assert_eq!(fine.nodes.len() - base.nodes.len(), members * 3);
    // node sets point at the same places
    for (name, set) in &base.node_sets {
        let other = &fine.node_sets[name];
        for (a, b) in set.iter().zip(other) {
            assert_eq!(base.nodes[*a].x, fine.nodes[*b].x, "node set {name}");
        }
    }
}

#[test]
fn element_size_bounds_every_element_and_keeps_geometry_and_mass() {
    let h = 0.7;
    let base = parse_spec(TINY, "tiny.toml").unwrap();
    let sized = parse_spec(
        &TINY.replace("refine = 2", &format!("refine = 2\nelement_size = {h}")),
        "sized.toml",
    )
    .unwrap();
    let len = |m: &Mesh, e: &Element| {
        let (a, b) = (m.nodes[e.nodes[0]].x, m.nodes[e.nodes[1]].x);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    // every element at most h long, and the total member length unchanged
    let total = |m: &Mesh| m.elements.iter().map(|e| len(m, e)).sum::<f64>();
    assert!(sized
        .elements
        .iter()
        .all(|e| len(&sized, e) <= h * (1.0 + 1e-12)));
    assert!((total(&base) - total(&sized)).abs() <= 1e-9 * total(&base));
    // a member of length L got max(2, ceil(L/h)) elements: base elements
    // come in pairs (refine = 2) of equal length L/2
    let expected: usize = base
        .elements
        .chunks(2)
        .map(|pair| 2usize.max((2.0 * len(&base, &pair[0]) / h - 1e-9).ceil() as usize))
        .sum();
    assert_eq!(sized.elements.len(), expected);
    assert!(sized.elements.len() > base.elements.len());
    let (m0, c0) = mass_properties(&base);
    let (m1, c1) = mass_properties(&sized);
    assert!((m0 - m1).abs() <= 1e-10 * m0);
    for k in 0..3 {
        assert!((c0[k] - c1[k]).abs() < 1e-9);
    }
}

#[test]
fn supports_remove_the_rigid_body_modes() {
    let text = format!("{TINY}\n[[station.support]]\nat = \"backbone_end_a\"\n");
    let mesh = parse_spec(&text, "held.toml").unwrap();
    let sys = assemble(&mesh).unwrap();
    let free = assemble(&parse_spec(TINY, "tiny.toml").unwrap()).unwrap();
    assert_eq!(free.n() - sys.n(), 4 * 6);
    let ev = generalized_eigenvalues(&sys);
    let top = *ev.last().unwrap();
    assert!(
        ev[0] > 1e-10 * top,
        "a clamped station has no zero eigenvalue: {:?}",
        &ev[..3]
    );
    // a partial support removes only the listed direction
    let text = format!("{TINY}\n[[station.support]]\nat = \"backbone_end_a\"\ndirs = [\"ux\"]\n");
    let sys = assemble(&parse_spec(&text, "ux.toml").unwrap()).unwrap();
    assert!(sys.dofs.index_of(1, Direction::Ux).is_none());
}

fn bundled(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

#[test]
fn bundled_small_station_and_paper_plants_load() {
    let mesh = load_spec_file(&bundled("station_small.toml")).unwrap();
    let sys = assemble(&mesh).unwrap();
    assert!(
        (1500..2500).contains(&sys.n()),
        "station_small has {} DOF",
        sys.n()
    );
    for set in [
        "backbone_end_a",
        "backbone_end_b",
        "backbone_mid",
        "wing1_root",
        "wing1_tip",
        "lab_end",
        "radiator1_tip",
    ] {
        assert!(mesh.node_sets.contains_key(set), "{set}");
    }
    for (file, n, k) in [
        ("paper_example1.toml", 1, vec![1.0]),
        ("paper_example2.toml", 2, vec![2.0, -1.0, -1.0, 1.0]),
        ("paper_example3.toml", 2, vec![2.0, -1.0, -1.0, 1.0]),
        ("paper_example4.toml", 1, vec![1.0]),
    ] {
        let mesh = load_spec_file(&bundled(file)).unwrap();
        let sys = assemble(&mesh).unwrap();
        assert_eq!(sys.n(), n, "{file}");
        assert_eq!(sys.K.val(), &k[..], "{file}");
        assert!(sys.M.val().iter().all(|m| *m == 0.0 || *m == 1.0));
    }
}

#[test]
fn bundled_medium_and_large_station_specs_generate_their_dof_counts() {
    // mesh generation only (assembly of these is measured in the bench)
    let medium = load_spec_file(&bundled("station_medium.toml")).unwrap();
    let num = dashpot_fem::assembly::DofNumbering::of(&medium).unwrap();
    assert!((90_000..110_000).contains(&num.n), "medium: {}", num.n);
    let large = load_spec_file(&bundled("station_large.toml")).unwrap();
    let num = dashpot_fem::assembly::DofNumbering::of(&large).unwrap();
    assert!((950_000..1_050_000).contains(&num.n), "large: {}", num.n);
}

/// A chain link to ground with `k = 0` and `c = 0` (the zero end of a
/// sweep) holds nothing: `info` called the free chain "supports none (1
/// springs/dashpots to ground)".
#[test]
fn a_ground_link_of_zero_stiffness_and_damping_is_no_support() {
    let spec = |k: f64| {
        format!(
            "[chain]\nmasses = [1.0, 2.0]\n[[chain.link]]\na = 1\nb = 2\nk = 5.0\n\
             [[chain.link]]\na = 2\nk = {k:?}\nc = 0.0\n"
        )
    };
    for (k, grounded) in [(0.0, 0), (3.0, 1)] {
        let mesh = parse_spec(&spec(k), "chain.toml").unwrap();
        let sys = assemble(&mesh).unwrap();
        let s = ModelSummary::of(&mesh, &sys);
        assert_eq!(s.springs_dashpots, 2, "k = {k}");
        assert_eq!(s.grounded_springs, grounded, "k = {k}");
    }
}
