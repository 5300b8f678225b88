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

/// A shift-invert eigenpair whose relative residual exceeds this (two
/// digits inside the default gate of 1e-8) and ten times its rounding
/// floor sends the top of the spectrum to the direct form (see
/// [`finite_spectrum`]).
const DIRECT_TRIGGER: f64 = 1e-10;

/// Split points whose cost (the sum of squared [`Ritz::score`]s) is within
/// this much of the best split's are equally good (one pair at the
/// trigger's accuracy); among them the widest relative gap is taken.
const SPLIT_SLACK: f64 = 1.0;

/// Every finite eigenpair of `K φ = λ M φ`, ascending, from the dense
/// pencil at `sigma` (`K − σM` must be positive definite: Sturm count 0).
/// The vectors are `M`-normalised; `zero_level` holds each one's rounding
/// level `rigid_tol · ε ‖|K||φ|‖₂ / ‖Mφ‖₂` (as the Lanczos purification
/// sets it). `None` when `K − σM` is not numerically positive definite.
///
/// The shift-invert form is accurate at the bottom of the spectrum (the
/// zero modes, the first flexible ones) and loses relative accuracy at the
/// top: `λ = σ + 1/μ` with `μ` known to `ε μ_max`. When an eigenpair
/// misses [`DIRECT_TRIGGER`] and `M` is positive definite, the direct form
/// `L⁻¹ K L⁻ᵀ` (`M = L Lᵀ`), accurate to `ε λ_max` and so at the top, is
/// solved too, and the top of the spectrum is taken from it: from the
/// split whose sum of squared scores (zero modes aside) is within [`SPLIT_SLACK`]
/// of the least, at the widest relative gap among those (so no cluster is
/// cut between two bases). Both forms are norm-wise backward stable only:
/// on the small station (λ from 0.07 to 1.3·10¹⁰) the middle of the
/// spectrum keeps relative residuals up to ~2·10⁻⁹ in either form.
pub(crate) fn finite_spectrum(
    K: &SparseMat,
    M: &SparseMat,
    sigma: f64,
    rigid_tol: f64,
) -> Option<Locked> {
    let kd = dashpot_core::sparse::to_dense(K, DENSE_MAX).ok()?;
    let md = dashpot_core::sparse::to_dense(M, DENSE_MAX).ok()?;
    let inverted = shift_invert_form(K, M, &kd, &md, sigma, rigid_tol)?;
    if inverted.score.iter().all(|&x| x <= 1.0) {
        return Some(inverted.into_locked());
    }
    Some(
        match direct_form(K, M, &kd, &md, rigid_tol) {
            Some(direct) => splice(inverted, direct),
            None => inverted,
        }
        .into_locked(),
    )
}

/// `M u = μ (K − σM) u` (dense `kd`, `md`): the finite eigenpairs.
fn shift_invert_form(
    K: &SparseMat,
    M: &SparseMat,
    kd: &Mat<f64>,
    md: &Mat<f64>,
    sigma: f64,
    rigid_tol: f64,
) -> Option<Ritz> {
    let n = K.nrows();
    let shifted = Mat::from_fn(n, n, |i, j| kd[(i, j)] - sigma * md[(i, j)]);
    // μ ascending: the lowest λ has the largest μ
    let (mu, u) = sym_gen_eig(md, &shifted)?;
    drop(shifted);
    let mu_max = mu.iter().copied().fold(0.0, f64::max);
    if mu_max.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let keep: Vec<usize> = (0..n)
        .rev()
        .filter(|&j| mu[j] > INFINITE_TOL * mu_max)
        .collect();
    let mut vecs = Vec::with_capacity(n * keep.len());
    for &j in &keep {
        let s = 1.0 / mu[j].sqrt();
        vecs.extend((0..n).map(|i| u[(i, j)] * s));
    }
    Some(Ritz::new(K, M, vecs, rigid_tol))
}

/// `K u = λ M u` by `M = L Lᵀ` and `L⁻¹ K L⁻ᵀ`: every eigenpair, `None`
/// when `M` is not numerically positive definite (a singular `M` has
/// infinite eigenvalues, which only the shift-invert form separates).
fn direct_form(
    K: &SparseMat,
    M: &SparseMat,
    kd: &Mat<f64>,
    md: &Mat<f64>,
    rigid_tol: f64,
) -> Option<Ritz> {
    let n = K.nrows();
    let (_, u) = sym_gen_eig(kd, md)?;
    let mut vecs = Vec::with_capacity(n * n);
    for j in 0..n {
        vecs.extend((0..n).map(|i| u[(i, j)]));
    }
    Some(Ritz::new(K, M, vecs, rigid_tol))
}

/// Eigenvector approximations made `M`-normal against the sparse `M`,
/// with `λ` their Rayleigh quotients (`σ + 1/μ` carries the reduction's
/// absolute error, the quotient's error is of the order of the squared
/// residual), ascending, each with the score of its relative residual
/// `‖Kφ − λMφ‖ / (‖Kφ‖ + |λ|‖Mφ‖)` and its rounding level.
struct Ritz {
    n: usize,
    vecs: Vec<f64>,
    mvecs: Vec<f64>,
    /// `K φ` and `|K||φ|`, kept for the result's residuals.
    kvecs: Vec<f64>,
    kabs: Vec<f64>,
    lambda: Vec<f64>,
    /// The residual over `max(DIRECT_TRIGGER, 10 · rounding floor)` (0 for
    /// a zero mode): above 1, the pair is not accurate to well inside the
    /// solve's gate.
    score: Vec<f64>,
    zero_level: Vec<f64>,
}

impl Ritz {
    fn new(K: &SparseMat, M: &SparseMat, mut vecs: Vec<f64>, rigid_tol: f64) -> Ritz {
        let n = K.nrows();
        let scratch = &mut Vec::new();
        let k = vecs.len() / n;
        let mut mvecs = vec![0.0; n * k];
        let mut kvecs = vec![0.0; n * k];
        let mut abs_k = vec![0.0; n * k];
        let mut abs_m = vec![0.0; n * k];
        kernels::sym_and_abs_matmat(M, &vecs, (&mut mvecs, &mut abs_m), k, scratch);
        kernels::sym_and_abs_matmat(K, &vecs, (&mut kvecs, &mut abs_k), k, scratch);
        let mut lambda = Vec::with_capacity(k);
        let mut score = Vec::with_capacity(k);
        let mut zero_level = Vec::with_capacity(k);
        for c in 0..k {
            let col = c * n..(c + 1) * n;
            let g = kernels::dot(&vecs[col.clone()], &mvecs[col.clone()]);
            let l = kernels::dot(&vecs[col.clone()], &kvecs[col.clone()]) / g;
            let s = 1.0 / g.sqrt();
            for x in [&mut vecs, &mut mvecs, &mut kvecs, &mut abs_k, &mut abs_m] {
                kernels::scale(s, &mut x[col.clone()]);
            }
            let (kv, mv) = (&kvecs[col.clone()], &mvecs[col.clone()]);
            let (ak, am) = (&abs_k[col.clone()], &abs_m[col]);
            let level = kernels::zero_level(rigid_tol, ak, mv);
            let denom = kernels::norm2(kv) + l.abs() * kernels::norm2(mv);
            // the residual against the allowance the gate of the solve
            // gives it (max(tol, 10 floor)), at DIRECT_TRIGGER
            if l.abs() <= level {
                score.push(0.0);
            } else {
                let floor = kernels::rounding_floor(ak, am, l, denom);
                let r = kernels::residual_norm(kv, mv, l);
                score.push(r / denom / DIRECT_TRIGGER.max(10.0 * floor));
            }
            lambda.push(l);
            zero_level.push(level);
        }
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| lambda[a].total_cmp(&lambda[b]));
        let gather = |x: &[f64]| -> Vec<f64> {
            let mut y = Vec::with_capacity(n * k);
            for &c in &order {
                y.extend_from_slice(&x[c * n..(c + 1) * n]);
            }
            y
        };
        Ritz {
            n,
            vecs: gather(&vecs),
            mvecs: gather(&mvecs),
            kvecs: gather(&kvecs),
            kabs: gather(&abs_k),
            lambda: order.iter().map(|&c| lambda[c]).collect(),
            score: order.iter().map(|&c| score[c]).collect(),
            zero_level: order.iter().map(|&c| zero_level[c]).collect(),
        }
    }

    fn len(&self) -> usize {
        self.lambda.len()
    }

    fn into_locked(self) -> Locked {
        let k = self.lambda.len();
        Locked {
            vecs: self.vecs,
            mvecs: self.mvecs,
            lambda: self.lambda,
            zero_level: self.zero_level,
            kvecs: self.kvecs,
            kabs: self.kabs,
            has_k: vec![true; k],
        }
    }
}

/// The first `s` eigenpairs of `low` (shift-invert) and the rest of
/// `high` (direct form, the whole spectrum), at the split `s` chosen as
/// described at [`finite_spectrum`]. The zero modes always come from
/// `low`.
fn splice(low: Ritz, high: Ritz) -> Ritz {
    let (n, kl, kh) = (low.n, low.len(), high.len());
    let z = low.score.iter().take_while(|&&r| r == 0.0).count();
    // the cost of a split at s ∈ z..=kl: the sum of squared scores of
    // low[z..s] and high[s..kh] (a few bad pairs weigh more than many
    // slightly worse ones, and every pair counts)
    let mut suffix = vec![0.0f64; kh + 1];
    for i in (0..kh).rev() {
        suffix[i] = suffix[i + 1] + high.score[i].powi(2);
    }
    let mut prefix = 0.0f64;
    let cost: Vec<f64> = (z..=kl)
        .map(|s| {
            let c = prefix + suffix[s];
            prefix += low.score.get(s).map_or(0.0, |x| x * x);
            c
        })
        .collect();
    let best = cost.iter().copied().fold(f64::INFINITY, f64::min);
    let gap = |s: usize| {
        if s == 0 || s >= kh {
            return f64::INFINITY;
        }
        let (a, b) = (low.lambda[s - 1], high.lambda[s]);
        (b - a) / a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
    };
    let s = (z..=kl)
        .filter(|&s| cost[s - z] <= best + SPLIT_SLACK)
        .max_by(|&a, &b| gap(a).total_cmp(&gap(b)))
        .unwrap_or(kl);
    tracing::debug!(
        "modal: dense pencil: {s} eigenpairs from the shift-invert form (worst score {:.1e}), {} from the direct form (worst {:.1e}); relative gap at the split {:.1e}",
        low.score[z..s].iter().copied().fold(0.0, f64::max),
        kh - s,
        high.score[s..].iter().copied().fold(0.0, f64::max),
        gap(s)
    );
    let cols = |a: &[f64], b: &[f64]| -> Vec<f64> {
        a[..s * n].iter().chain(&b[s * n..]).copied().collect()
    };
    let join = |a: &[f64], b: &[f64]| a[..s].iter().chain(&b[s..]).copied().collect();
    Ritz {
        n,
        vecs: cols(&low.vecs, &high.vecs),
        mvecs: cols(&low.mvecs, &high.mvecs),
        kvecs: cols(&low.kvecs, &high.kvecs),
        kabs: cols(&low.kabs, &high.kabs),
        lambda: join(&low.lambda, &high.lambda),
        score: join(&low.score, &high.score),
        zero_level: join(&low.zero_level, &high.zero_level),
    }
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

    /// A fixed–free chain of unit masses whose springs stiffen
    /// geometrically from 1 to `10^decades` along it: a spectrum over
    /// about `2·decades` orders of magnitude.
    fn graded_chain(n: usize, decades: f64) -> (SparseMat, SparseMat) {
        let k = |i: usize| 10f64.powf(decades * i as f64 / (n - 1) as f64);
        // spring i joins node i−1 (the support for i = 0) to node i
        let mut blocks: Vec<Vec<usize>> = (1..n).map(|i| vec![i - 1, i]).collect();
        blocks.push(vec![0]);
        let p = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
        let mut e = vec![(0, 0, k(0))];
        for i in 1..n {
            e.extend([
                (i - 1, i - 1, k(i)),
                (i, i, k(i)),
                (i - 1, i, -k(i)),
                (i, i - 1, -k(i)),
            ]);
        }
        (p.assemble(e), p.assemble((0..n).map(|i| (i, i, 1.0))))
    }

    /// `‖Kφ − λMφ‖ / (‖Kφ‖ + |λ|‖Mφ‖)` of every pair, over the gate's
    /// allowance `max(1e-8, 10 ε‖|K||φ| + |λ||M||φ|‖ / (‖Kφ‖ + |λ|‖Mφ‖))`
    /// when `gate`.
    fn residuals(k: &SparseMat, m: &SparseMat, l: &Locked, gate: bool) -> Vec<f64> {
        let n = k.nrows();
        let c = l.lambda.len();
        let (mut kp, mut ak, mut am) = (vec![0.0; n * c], vec![0.0; n * c], vec![0.0; n * c]);
        let scratch = &mut Vec::new();
        kernels::sym_matmat(k, &l.vecs, &mut kp, c, scratch);
        kernels::abs_matmat(k, &l.vecs, &mut ak, c, scratch);
        kernels::abs_matmat(m, &l.vecs, &mut am, c, scratch);
        (0..c)
            .map(|j| {
                let col = j * n..(j + 1) * n;
                let (kv, mv, lam) = (&kp[col.clone()], &l.mvecs[col.clone()], l.lambda[j]);
                let r: f64 = kv.iter().zip(mv).map(|(a, b)| (a - lam * b).powi(2)).sum();
                let d = kernels::norm2(kv) + lam.abs() * kernels::norm2(mv);
                let f: f64 = ak[col.clone()]
                    .iter()
                    .zip(&am[col])
                    .map(|(a, b)| (a + lam.abs() * b).powi(2))
                    .sum();
                let allowance = if gate {
                    1e-8f64.max(10.0 * f64::EPSILON * f.sqrt() / d)
                } else {
                    1.0
                };
                r.sqrt() / d / allowance
            })
            .collect()
    }

    #[test]
    fn the_top_of_a_wide_spectrum_comes_from_the_direct_form() {
        // springs from 1 to 10⁶ N/m: λ from ~10⁻⁴ to ~4·10⁶. The
        // shift-invert form alone leaves the top modes' residuals at
        // the level of ε μ_max (λ − σ)² / λ; the spliced set takes them
        // from the direct form, accurate there to rounding, and stays
        // M-orthonormal across the split
        let n = 300;
        let (k, m) = graded_chain(n, 6.0);
        let (kd, md) = (k.to_dense(), m.to_dense());
        let inverted = shift_invert_form(&k, &m, &kd, &md, 0.0, 1e3).unwrap();
        let l = finite_spectrum(&k, &m, 0.0, 1e3).unwrap();
        assert_eq!((inverted.len(), l.lambda.len()), (n, n));
        let top = |r: &[f64]| r[n - 10..].iter().copied().fold(0.0, f64::max);
        let r_inv = residuals(&k, &m, &inverted.into_locked(), false);
        let r = residuals(&k, &m, &l, false);
        assert!(
            top(&r_inv) > 1e-11,
            "shift-invert alone: {:.1e}",
            top(&r_inv)
        );
        assert!(top(&r) < 1e-13, "top residual {:.1e}", top(&r));
        // every pair passes the solve's gate
        let g = residuals(&k, &m, &l, true);
        assert!(
            g.iter().all(|&x| x <= 1.0),
            "{:?}",
            g.iter().copied().fold(0.0, f64::max)
        );
        assert!(l.lambda.windows(2).all(|w| w[0] <= w[1]));
        let mut worst = 0.0f64;
        for a in 0..n {
            for b in 0..n {
                let g = kernels::dot(&l.vecs[a * n..(a + 1) * n], &l.mvecs[b * n..(b + 1) * n]);
                worst = worst.max((g - if a == b { 1.0 } else { 0.0 }).abs());
            }
        }
        assert!(worst < 1e-10, "‖ΦᵀMΦ − I‖_max = {worst:.1e}");
    }

    #[test]
    fn a_shift_above_the_lowest_eigenvalue_is_refused() {
        let (k, m) = chain(4, &[1.0; 4]);
        // σ = 0.5 lies above the rigid mode: K − σM is indefinite
        assert!(finite_spectrum(&k, &m, 0.5, 1e3).is_none());
    }
}
