//! Natural frequencies against the analytic ones, with the error falling
//! as the mesh is refined: a fixed–free axial bar,
//! `ω_k = (2k − 1) π / (2L) · √(E/ρ)`, and a cantilever beam,
//! `ω_k = (β_k L)² √(E I / (ρ A L⁴))`, first three modes, consistent and
//! lumped mass. (Dense generalized eigen solve on small models.)
mod fem_common;

use dashpot_core::Direction;
use dashpot_fem::assembly::assemble;
use dashpot_fem::*;
use fem_common::{free_line, generalized_eigenvalues, A, E, I, RHO};

fn line(n: usize, l: f64, kind: ElementKind, mass: MassFormulation) -> Mesh {
    let mut mesh = free_line(n, l, kind, mass);
    mesh.supports.push(Support {
        node: 0,
        dirs: Direction::ALL.to_vec(),
    });
    mesh
}

/// Relative errors of the first three ω against `exact`.
fn errors(mesh: &Mesh, exact: [f64; 3]) -> [f64; 3] {
    let sys = assemble(mesh).unwrap();
    let ev = generalized_eigenvalues(&sys);
    std::array::from_fn(|k| (ev[k].sqrt() - exact[k]).abs() / exact[k])
}

fn assert_converges(errs: &[[f64; 3]], finest_tol: f64, what: &str) {
    for k in 0..3 {
        for w in errs.windows(2) {
            // halving h cuts the error by ~4 (O(h²)) for the bar, ~16 for
            // the Hermite beam: demand at least a factor 2.5
            assert!(
                w[1][k] < w[0][k] / 2.5,
                "{what} mode {}: errors {:?}",
                k + 1,
                errs
            );
        }
        assert!(
            errs.last().unwrap()[k] < finest_tol,
            "{what} mode {}: {:?}",
            k + 1,
            errs
        );
    }
}

#[test]
fn axial_bar_frequencies_converge_to_the_analytic_ones() {
    let l = 2.0;
    let c = (E / RHO).sqrt();
    let exact = [1.0, 3.0, 5.0].map(|m| m * std::f64::consts::PI / (2.0 * l) * c);
    for mass in [MassFormulation::Consistent, MassFormulation::Lumped] {
        let errs: Vec<[f64; 3]> = [8, 16, 32, 64]
            .iter()
            .map(|&n| {
                let mut mesh = line(n, l, ElementKind::Truss3d2, mass);
                // axial motion only: hold the transverse directions
                for i in 1..=n {
                    mesh.supports.push(Support {
                        node: i,
                        dirs: vec![Direction::Uy, Direction::Uz],
                    });
                }
                errors(&mesh, exact)
            })
            .collect();
        assert_converges(&errs, 2e-3, &format!("bar {mass:?}"));
    }
}

#[test]
fn cantilever_beam_frequencies_converge_to_the_analytic_ones() {
    let l: f64 = 3.0;
    let beta_l: [f64; 3] = [
        1.875_104_068_711_961,
        4.694_091_132_974_175,
        7.854_757_438_237_613,
    ];
    let exact = beta_l.map(|b| b * b * (E * I / (RHO * A * l.powi(4))).sqrt());
    let errs: Vec<[f64; 3]> = [3, 6, 12, 24]
        .iter()
        .map(|&n| {
            let mut mesh = line(n, l, ElementKind::Frame3d2, MassFormulation::Consistent);
            // bending in x–y only (uy, θz): hold ux, uz, θx, θy
            for i in 1..=n {
                mesh.supports.push(Support {
                    node: i,
                    dirs: vec![Direction::Ux, Direction::Uz, Direction::Rx, Direction::Ry],
                });
            }
            errors(&mesh, exact)
        })
        .collect();
    assert_converges(&errs, 1e-4, "cantilever consistent");
    // the consistent-mass Hermite element is an upper bound (Rayleigh–Ritz)
    let mesh = {
        let mut m = line(6, l, ElementKind::Frame3d2, MassFormulation::Consistent);
        for i in 1..=6 {
            m.supports.push(Support {
                node: i,
                dirs: vec![Direction::Ux, Direction::Uz, Direction::Rx, Direction::Ry],
            });
        }
        m
    };
    let ev = generalized_eigenvalues(&assemble(&mesh).unwrap());
    for k in 0..3 {
        assert!(
            ev[k].sqrt() >= exact[k] * (1.0 - 1e-12),
            "mode {} below the exact value",
            k + 1
        );
    }
}

#[test]
fn full_3d_cantilever_has_both_bending_planes_at_the_same_frequency() {
    // a round section (Iy = Iz): the unconstrained 3D frame's first two
    // modes are the two bending planes of mode 1
    let l: f64 = 3.0;
    let exact = 1.875_104_068_711_961f64.powi(2) * (E * I / (RHO * A * l.powi(4))).sqrt();
    let mesh = line(12, l, ElementKind::Frame3d2, MassFormulation::Consistent);
    let ev = generalized_eigenvalues(&assemble(&mesh).unwrap());
    for (k, lambda) in ev.iter().take(2).enumerate() {
        assert!(
            (lambda.sqrt() - exact).abs() < 1e-4 * exact,
            "mode {}: {} vs {exact}",
            k + 1,
            lambda.sqrt()
        );
    }
}
