//! Most of the spectrum of a small model, densely.
//!
//! Shift-invert Lanczos is built for a few eigenvalues of a large pencil.
//! When a request covers most of the finite spectrum of a small model
//! (`dashpot modes small.toml --count 1000` on 1,002 DOF), its slices run
//! into the top of the spectrum, where `1/(λ − σ)` no longer separates the
//! eigenvalues, and it cannot finish. There the dense symmetric-definite
//! pencil is both cheaper and exact to rounding:
//!
//! `M u = μ (K − σM) u`,  `σ` below the spectrum (Sturm count 0), so
//! `K − σM` is positive definite; `λ = σ + 1/μ` for `μ > 0`, and `μ ≈ 0`
//! are the infinite eigenvalues of a singular `M` (massless DOFs), which
//! are dropped. The vectors `φ = u / √μ` are `M`-normalised
//! (`uᵀ(K − σM)u = 1` gives `φᵀMφ = 1`).
//!
//! The caller still proves the result complete with a sparse Sturm count
//! above the last eigenvalue it returns, and falls back to Lanczos when the
//! count disagrees. This is the only dense `n × n` in the crate, and it is
//! limited to [`DENSE_MAX`] unknowns.
use dashpot_core::SparseMat;
use faer::Mat;

use crate::dense::sym_gen_eig;
use crate::kernels;
use crate::lanczos::Locked;

/// Largest model solved densely (`n × n` doubles: 32 MB at 2,000).
pub(crate) const DENSE_MAX: usize = 2000;

/// A request is answered densely when it wants at least this fraction of
/// the finite spectrum (and `n ≤ DENSE_MAX`).
pub(crate) const DENSE_FRACTION: f64 = 0.5;

/// `μ ≤ INFINITE_TOL · μ_max` is an infinite eigenvalue (rounding of the
/// reduction is `≈ n ε μ_max`).
const INFINITE_TOL: f64 = 1e-12;

/// Every finite eigenpair of `K φ = λ M φ`, ascending, from the dense
/// pencil at `sigma` (`K − σM` must be positive definite: Sturm count 0).
/// The vectors are `M`-normalised; `zero_level` holds each one's rounding
/// level `rigid_tol · ε ‖|K||φ|‖₂ / ‖Mφ‖₂` (as the Lanczos purification
/// sets it). `None` when `K − σM` is not numerically positive definite.
pub(crate) fn finite_spectrum(
    K: &SparseMat,
    M: &SparseMat,
    sigma: f64,
    rigid_tol: f64,
) -> Option<Locked> {
    let n = K.nrows();
    let kd = dashpot_core::sparse::to_dense(K, DENSE_MAX).ok()?;
    let md = dashpot_core::sparse::to_dense(M, DENSE_MAX).ok()?;
    let shifted = Mat::from_fn(n, n, |i, j| kd[(i, j)] - sigma * md[(i, j)]);
    // μ ascending: the lowest λ has the largest μ
    let (mu, u) = sym_gen_eig(&md, &shifted)?;
    let mu_max = mu.iter().copied().fold(0.0, f64::max);
    if mu_max.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let keep: Vec<usize> = (0..n)
        .rev()
        .filter(|&j| mu[j] > INFINITE_TOL * mu_max)
        .collect();
    let k = keep.len();
    let mut vecs = Vec::with_capacity(n * k);
    for &j in &keep {
        let s = 1.0 / mu[j].sqrt();
        vecs.extend((0..n).map(|i| u[(i, j)] * s));
    }
    // M-normalise against the sparse M itself and take λ as the Rayleigh
    // quotient: σ + 1/μ carries the reduction's absolute error ε μ_max,
    // relatively large for the highest modes (small μ), while the
    // quotient's error is of the order of the squared residual
    let mut scratch = Vec::new();
    let mut mvecs = vec![0.0; n * k];
    let mut kvecs = vec![0.0; n * k];
    kernels::sym_matmat(M, &vecs, &mut mvecs, k, &mut scratch);
    kernels::sym_matmat(K, &vecs, &mut kvecs, k, &mut scratch);
    let mut lambda = Vec::with_capacity(k);
    for c in 0..k {
        let col = c * n..(c + 1) * n;
        let g = kernels::dot(&vecs[col.clone()], &mvecs[col.clone()]);
        lambda.push(kernels::dot(&vecs[col.clone()], &kvecs[col.clone()]) / g);
        let s = 1.0 / g.sqrt();
        kernels::scale(s, &mut vecs[col.clone()]);
        kernels::scale(s, &mut mvecs[col]);
    }
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| lambda[a].total_cmp(&lambda[b]));
    let mut locked = Locked {
        vecs: Vec::with_capacity(n * k),
        mvecs: Vec::with_capacity(n * k),
        ..Default::default()
    };
    for &c in &order {
        locked.vecs.extend_from_slice(&vecs[c * n..(c + 1) * n]);
        locked.mvecs.extend_from_slice(&mvecs[c * n..(c + 1) * n]);
        locked.lambda.push(lambda[c]);
    }
    let mut abs_k = kvecs;
    kernels::abs_matmat(K, &locked.vecs, &mut abs_k, k, &mut scratch);
    locked.zero_level = (0..k)
        .map(|c| {
            let col = c * n..(c + 1) * n;
            rigid_tol * f64::EPSILON * kernels::norm2(&abs_k[col.clone()])
                / kernels::norm2(&locked.mvecs[col])
        })
        .collect();
    Some(locked)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::sparse::Pattern;

    /// A free-free chain of `n` unit springs with masses `m_i`, one of
    /// them zero (a massless node: one infinite eigenvalue).
    fn chain(n: usize, masses: &[f64]) -> (SparseMat, SparseMat) {
        let blocks: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        let p = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
        let k = p.assemble(
            blocks
                .iter()
                .flat_map(|&[a, b]| [(a, a, 1.0), (b, b, 1.0), (a, b, -1.0), (b, a, -1.0)]),
        );
        let m = p.assemble((0..n).map(|i| (i, i, masses[i])));
        (k, m)
    }

    #[test]
    fn the_finite_spectrum_of_a_chain_with_a_massless_node() {
        // masses 1, 0, 1: the massless middle node makes the chain a
        // single spring of stiffness 1/2 between two unit masses:
        // λ = 0 (rigid) and λ = 2 · (1/2) = 1; the third is infinite
        let (k, m) = chain(3, &[1.0, 0.0, 1.0]);
        let l = finite_spectrum(&k, &m, -0.5, 1e3).unwrap();
        assert_eq!(l.lambda.len(), 2);
        assert!(l.lambda[0].abs() < 1e-14, "{:?}", l.lambda);
        assert!((l.lambda[1] - 1.0).abs() < 1e-14, "{:?}", l.lambda);
        // M-normalised, M-orthogonal, and K φ = λ M φ
        let n = 3;
        let mut kp = vec![0.0; n * 2];
        let mut scratch = Vec::new();
        kernels::sym_matmat(&k, &l.vecs, &mut kp, 2, &mut scratch);
        for a in 0..2 {
            for b in 0..2 {
                let g = kernels::dot(&l.vecs[a * n..(a + 1) * n], &l.mvecs[b * n..(b + 1) * n]);
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-14, "φ{a}ᵀMφ{b} = {g}");
            }
            let r: f64 = (0..n)
                .map(|i| (kp[a * n + i] - l.lambda[a] * l.mvecs[a * n + i]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(r < 1e-14, "residual {r}");
        }
        // the rigid mode is at its rounding level, the flexible one is not
        assert!(l.lambda[0].abs() <= l.zero_level[0]);
        assert!(l.lambda[1].abs() > l.zero_level[1]);
    }

    #[test]
    fn a_shift_above_the_lowest_eigenvalue_is_refused() {
        let (k, m) = chain(4, &[1.0; 4]);
        // σ = 0.5 lies above the rigid mode: K − σM is indefinite
        assert!(finite_spectrum(&k, &m, 0.5, 1e3).is_none());
    }
}
