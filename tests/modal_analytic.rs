//! The modal solver on FE models with known answers: analytic axial-bar
//! and cantilever-beam frequencies (error falling under refinement, at
//! sizes where a dense solve would be slow), 0 rigid-body modes when
//! clamped and 6 free-free, and a truss with a missing brace reported as
//! a mechanism naming the nodes that move.
mod fem_common;

use dashpot_core::{Direction, Dof};
use dashpot_fem::assembly::assemble;
use dashpot_fem::*;
use dashpot_modal::{rigid_body_check, solve, ModalParams};
use fem_common::{aluminium, free_line, A, E, I, RHO};

const PI: f64 = std::f64::consts::PI;

fn clamp_first(mesh: &mut Mesh) {
    mesh.supports.push(Support {
        node: 0,
        dirs: Direction::ALL.to_vec(),
    });
}

fn hold(mesh: &mut Mesh, dirs: &[Direction]) {
    for i in 1..mesh.nodes.len() {
        mesh.supports.push(Support {
            node: i,
            dirs: dirs.to_vec(),
        });
    }
}

/// The first three ω of `mesh` by the sparse solver, with completeness.
fn omegas(mesh: &Mesh) -> [f64; 3] {
    let sys = assemble(mesh).unwrap();
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(3)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (3, 3));
    assert_eq!(r.rigid_body_modes, 0, "a clamped model has no zero mode");
    for m in &r.modes {
        assert!(m.residual <= 1e-8f64.max(10.0 * m.rounding_floor));
        assert!((m.generalized_mass - 1.0).abs() < 1e-10);
    }
    std::array::from_fn(|k| r.modes[k].omega_rad_s)
}

fn assert_converges(errs: &[[f64; 3]], order_factor: f64, finest: f64, what: &str) {
    for k in 0..3 {
        for w in errs.windows(2) {
            assert!(
                w[1][k] < w[0][k] / order_factor,
                "{what} mode {}: errors {errs:?}",
                k + 1
            );
        }
        assert!(errs.last().unwrap()[k] < finest, "{what}: {errs:?}");
    }
}

#[test]
fn axial_bar_frequencies_converge_to_the_analytic_ones() {
    // fixed–free bar: ω_k = (2k − 1) π / (2L) · √(E/ρ); consistent mass
    // is O(h²) from above, so halving h divides the error by ~4
    let l = 2.0;
    let c = (E / RHO).sqrt();
    let exact = [1.0, 3.0, 5.0].map(|m| m * PI / (2.0 * l) * c);
    let errs: Vec<[f64; 3]> = [25, 50, 100, 200]
        .iter()
        .map(|&n| {
            let mut mesh = free_line(n, l, ElementKind::Truss3d2, MassFormulation::Consistent);
            clamp_first(&mut mesh);
            hold(&mut mesh, &[Direction::Uy, Direction::Uz]);
            let w = omegas(&mesh);
            for k in 0..3 {
                assert!(w[k] >= exact[k] * (1.0 - 1e-12), "Rayleigh–Ritz bound");
            }
            std::array::from_fn(|k| (w[k] - exact[k]) / exact[k])
        })
        .collect();
    assert_converges(&errs, 3.5, 2e-4, "bar");
}

#[test]
fn cantilever_beam_frequencies_converge_to_the_analytic_ones() {
    // ω_k = (β_k L)² √(E I / (ρ A L⁴)); Hermite elements with consistent
    // mass converge as O(h⁴) from above
    let l: f64 = 3.0;
    let beta_l: [f64; 3] = [
        1.875_104_068_711_961,
        4.694_091_132_974_175,
        7.854_757_438_237_613,
    ];
    let exact = beta_l.map(|b| b * b * (E * I / (RHO * A * l.powi(4))).sqrt());
    let errs: Vec<[f64; 3]> = [4, 8, 16, 32]
        .iter()
        .map(|&n| {
            let mut mesh = free_line(n, l, ElementKind::Frame3d2, MassFormulation::Consistent);
            clamp_first(&mut mesh);
            // bending in x–y only (uy, θz)
            hold(
                &mut mesh,
                &[Direction::Ux, Direction::Uz, Direction::Rx, Direction::Ry],
            );
            let w = omegas(&mesh);
            std::array::from_fn(|k| (w[k] - exact[k]).abs() / exact[k])
        })
        .collect();
    assert_converges(&errs, 8.0, 1e-5, "cantilever");
}

#[test]
fn a_free_frame_has_six_rigid_body_modes_and_none_when_clamped() {
    let l: f64 = 3.0;
    let mut mesh = free_line(40, l, ElementKind::Frame3d2, MassFormulation::Consistent);
    let sys = assemble(&mesh).unwrap();
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(8)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (8, 8));
    assert_eq!(r.rigid_body_modes, 6);
    assert!(r.modes[..6].iter().all(|m| m.rigid_body));
    assert!(r.modes[6..].iter().all(|m| !m.rigid_body));
    // the first flexible pair: free–free bending, β L = 4.730041 in both
    // planes (round section)
    let w1 = 4.730_040_744_862_704f64.powi(2) * (E * I / (RHO * A * l.powi(4))).sqrt();
    for m in &r.modes[6..8] {
        assert!(
            (m.omega_rad_s - w1).abs() < 1e-5 * w1,
            "{} vs {w1}",
            m.omega_rad_s
        );
    }
    let rigid = rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let check = rigid_body_check(&sys.K, &sys.M, &r, &rigid, 4.0, 6);
    assert_eq!((check.expected, check.found), (6, 6));
    assert!(check.mechanisms.is_empty());

    clamp_first(&mut mesh);
    let sys = assemble(&mesh).unwrap();
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(6)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (6, 6));
    assert_eq!(r.rigid_body_modes, 0);
    let rigid = rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let check = rigid_body_check(&sys.K, &sys.M, &r, &rigid, 4.0, 6);
    assert_eq!((check.expected, check.found), (0, 0));
}

/// A unit cube truss: 12 edges and one diagonal per face (18 bars on 24
/// DOFs: statically determinate, rigid). `skip_face` drops the diagonal of
/// the face x = 1 (nodes 1, 3, 5, 7 with node index bit 0 = x), which
/// then shears freely: one mechanism.
fn cube(skip_face: bool) -> Mesh {
    let mut mesh = Mesh {
        mass: MassFormulation::Lumped,
        ..Mesh::default()
    };
    for i in 0..8usize {
        mesh.nodes.push(Node {
            id: i as u64 + 1,
            x: [(i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64],
        });
    }
    mesh.materials.push(aluminium());
    mesh.sections.push(Section::Truss {
        material: 0,
        area: A,
        mass_per_length: 0.0,
    });
    let mut bars = Vec::new();
    for i in 0..8usize {
        for b in 0..3 {
            if i & (1 << b) == 0 {
                bars.push([i, i | (1 << b)]);
            }
        }
    }
    // one diagonal per face: faces x = 0/1 (bits y, z), y = 0/1, z = 0/1
    bars.push([0, 6]);
    if !skip_face {
        bars.push([1, 7]);
    }
    bars.push([0, 5]);
    bars.push([2, 7]);
    bars.push([0, 3]);
    bars.push([4, 7]);
    for (k, nodes) in bars.into_iter().enumerate() {
        mesh.elements.push(Element {
            id: k as u64 + 1,
            kind: ElementKind::Truss3d2,
            nodes,
            section: 0,
        });
    }
    mesh
}

#[test]
fn a_missing_brace_is_reported_as_a_mechanism_naming_its_nodes() {
    // the braced cube: exactly the six rigid-body modes
    let mesh = cube(false);
    let sys = assemble(&mesh).unwrap();
    // The old failure (mode 7 residual 1.6e-6 > 1e-8): the automatic shift
    // −1e-12·tr K/tr M lies ~10¹¹ below λ₇, so OP = (K − σM)⁻¹M amplifies
    // the zero modes by R = (λ₇ − σ)/|σ| ≈ 10¹¹ over the flexible ones;
    // rounding in every OP image (relative ε in the zero-mode directions)
    // then contaminates the flexible Ritz vectors at ε·R ≈ 10⁻⁵, far above
    // what the 1e-8 gate allows. Without shift placement the residual gate
    // still refuses that answer; with it (the default) σ moves to −λ̃/10 of
    // the wanted eigenvalues (R ≈ 10) and the strict gate holds.
    let fixed = ModalParams {
        refine_shift: false,
        ..ModalParams::lowest(8)
    };
    match solve(&sys.K, &sys.M, &fixed) {
        Ok(r) => assert!(r
            .modes
            .iter()
            .all(|m| m.residual <= 1e-8f64.max(10.0 * m.rounding_floor))),
        Err(e) => eprintln!("without shift placement: {e}"),
    }
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(8)).unwrap();
    assert!(r.info.reshifts >= 1, "shifts {:?}", r.info.shifts);
    assert!(
        r.modes.iter().all(|m| m.residual <= 1e-8),
        "the strict gate holds"
    );
    assert_eq!((r.completeness.found, r.completeness.expected), (8, 8));
    assert_eq!(r.rigid_body_modes, 6);
    let rigid = rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let check = rigid_body_check(&sys.K, &sys.M, &r, &rigid, 4.0, 6);
    assert_eq!((check.expected, check.found), (6, 6));
    assert!(check.mechanisms.is_empty());

    // without the x = 1 face diagonal: a seventh zero mode
    let mesh = cube(true);
    let sys = assemble(&mesh).unwrap();
    let r = solve(&sys.K, &sys.M, &ModalParams::lowest(8)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (8, 8));
    assert_eq!(r.rigid_body_modes, 7);
    let rigid = rigid::rigid_body_vectors(&mesh, &sys.dofs);
    let check = rigid_body_check(&sys.K, &sys.M, &r, &rigid, 4.0, 4);
    assert_eq!((check.expected, check.found), (6, 7));
    assert_eq!(check.mechanisms.len(), 1);
    let mech = &check.mechanisms[0];
    assert!(!mech.dofs.is_empty());
    assert!((mech.dofs[0].1.abs() - 1.0).abs() < 1e-12, "scaled to ±1");
    // every DOF named moves on the unbraced face x = 1 (odd node index,
    // i.e. even user id: ids are index + 1)
    for &(dof, amp) in &mech.dofs {
        match sys.dofs.dof(dof) {
            Dof::Node { node, .. } => assert!(
                (node - 1) % 2 == 1 && amp.abs() > 1e-3,
                "DOF {} (node {node}, amplitude {amp}) is not on the unbraced face",
                sys.dofs.label(dof)
            ),
            other => panic!("unexpected DOF {other:?}"),
        }
    }
}
