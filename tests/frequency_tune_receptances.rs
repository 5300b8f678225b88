//! The receptance models `dashpot tune` tunes on, against the direct
//! sparse FRF `P(jω)⁻¹` (`frf::direct`), on a free-floating grid (three
//! rigid-body modes, so `λ = 0` is a defective eigenvalue of the damped
//! pencil):
//! - `DenseReceptance` (Hessenberg form of the first-order system) is
//!   exact: 1e-10 with non-proportional damping;
//! - `UndampedModalReceptance` with every mode is exact for Rayleigh
//!   damping (1e-9), and with half the modes its residual correction keeps
//!   it within 1e-2 of the peak in a band well below the truncation;
//! - `dense_undamped_modes`: `Kφ = λMφ`, `ΦᵀMΦ = I`, three zero modes.
mod frequency_common;

use dashpot_core::SecondOrderSystem;
use dashpot_frequency::absorber::{
    dense_undamped_modes, DenseReceptance, Receptance, UndampedModalReceptance,
};
use dashpot_frequency::frf::{direct, FrfParams, Input, Output, Quantity};
use faer::c64;
use frequency_common::{grid, Damping};

/// `[bb, bi, ob, oi]` by the direct solver at each ω.
fn direct_receptances(
    sys: &SecondOrderSystem,
    [b, i, o]: [usize; 3],
    omegas: &[f64],
) -> Vec<[c64; 4]> {
    let h = direct(
        sys,
        &FrfParams {
            inputs: vec![Input::Dof(b), Input::Dof(i)],
            outputs: vec![
                Output::Dof(b, Quantity::Displacement),
                Output::Dof(o, Quantity::Displacement),
            ],
            omegas: omegas.to_vec(),
        },
    )
    .unwrap();
    (0..omegas.len())
        .map(|f| {
            [
                h.get(f, 0, 0),
                h.get(f, 0, 1),
                h.get(f, 1, 0),
                h.get(f, 1, 1),
            ]
        })
        .collect()
}

/// `max_ω |model − direct|` relative to `max_ω |direct|`, worst of the
/// four entries (cross receptances pass through zero, so a pointwise
/// relative error says nothing there).
fn worst(model: &dyn Receptance, want: &[[c64; 4]], omegas: &[f64]) -> f64 {
    (0..4)
        .map(|k| {
            let peak = want.iter().map(|r| r[k].norm()).fold(0.0, f64::max);
            omegas
                .iter()
                .zip(want)
                .map(|(w, r)| (model.receptances(c64::new(0.0, *w))[k] - r[k]).norm())
                .fold(0.0, f64::max)
                / peak
        })
        .fold(0.0, f64::max)
}

#[test]
fn dense_modes_are_eigenpairs_with_three_rigid_body_modes() {
    let sys = grid(3, 2, Damping::None, false, 5);
    let (lam, phi) = dense_undamped_modes(&sys, 32).unwrap();
    let n = sys.n();
    assert_eq!(lam.len(), n);
    let top = lam[n - 1];
    assert_eq!(
        lam.iter().filter(|l| l.abs() <= 1e-10 * top).count(),
        3,
        "{lam:?}"
    );
    let k = dashpot_core::sparse::to_dense(&sys.K, 32).unwrap();
    let m = dashpot_core::sparse::to_dense(&sys.M, 32).unwrap();
    for a in 0..n {
        for b in 0..n {
            let mab: f64 = (0..n)
                .map(|i| {
                    (0..n)
                        .map(|j| phi[a][i] * m[(i, j)] * phi[b][j])
                        .sum::<f64>()
                })
                .sum();
            assert!(
                (mab - f64::from(u8::from(a == b))).abs() < 1e-10,
                "M-orthonormality {a} {b}: {mab}"
            );
        }
        let r: f64 = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| (k[(i, j)] - lam[a] * m[(i, j)]) * phi[a][j])
                    .sum::<f64>()
                    .powi(2)
            })
            .sum::<f64>()
            .sqrt();
        assert!(r < 1e-10 * top, "mode {a}: residual {r}");
    }
}

#[test]
fn dense_receptance_is_exact_with_non_proportional_damping() {
    let sys = grid(4, 3, Damping::Discrete(0.0, 1e-3), false, 9);
    let dofs = [2 * 11, 5, 2 * 11 + 1];
    let omegas: Vec<f64> = (1..40).map(|i| 2.0 * i as f64).collect();
    let want = direct_receptances(&sys, dofs, &omegas);
    let exact = DenseReceptance::new(&sys, dofs, 32).unwrap();
    let e = worst(&exact, &want, &omegas);
    assert!(e < 1e-10, "dense receptance vs direct: {e}");
    // a model above the dense limit is refused, not silently densified
    assert!(DenseReceptance::new(&sys, dofs, 10).is_err());
}

#[test]
fn undamped_modal_receptance_exact_with_all_modes_and_converging_when_truncated() {
    let sys = grid(4, 3, Damping::Rayleigh(0.0, 1e-3), false, 13);
    let dofs = [2 * 11, 5, 2 * 11 + 1];
    let (lam, phi) = dense_undamped_modes(&sys, 32).unwrap();
    let w_flex = lam[3].sqrt();
    let omegas: Vec<f64> = (0..30).map(|i| w_flex * (0.5 + 0.03 * i as f64)).collect();
    let want = direct_receptances(&sys, dofs, &omegas);
    let sigma = -(0.5 * w_flex).powi(2);
    let vecs: Vec<&[f64]> = phi.iter().map(|v| &v[..]).collect();
    // every mode: the modal sum is the resolvent (Rayleigh damping)
    let all = UndampedModalReceptance::new(&sys, &lam, &vecs, sigma, dofs).unwrap();
    let e_all = worst(&all, &want, &omegas);
    assert!(e_all < 1e-9, "all modes: {e_all}");
    // half the modes, band below the truncation: the residual correction
    // carries the rest
    let h = sys.n() / 2;
    assert!(lam[h - 1].sqrt() > 1.5 * omegas[omegas.len() - 1]);
    let half = UndampedModalReceptance::new(&sys, &lam[..h], &vecs[..h], sigma, dofs).unwrap();
    let e_half = worst(&half, &want, &omegas);
    assert!(e_half < 1e-2, "half the modes: {e_half}");
    // a shift above the lowest eigenvalue is refused
    assert!(UndampedModalReceptance::new(&sys, &lam, &vecs, 1.0, dofs).is_err());
    eprintln!("all modes {e_all:.2e}, half {e_half:.2e}");
}
