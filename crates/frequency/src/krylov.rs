//! Fast frequency response by **adaptive multipoint (rational) Krylov
//! projection** with a certified a-posteriori residual.
//!
//! **Status (2026-12-13): experimental.** On small models (the 94-DOF
//! tests, the 1,842-DOF small station) it agrees with the direct solve to
//! 1e-7 of the peak or better. On the 99,534-DOF medium station it hits
//! the point cap and gives a wrong result, slower than direct
//! (benches/results/frf.md). On the small station the residual stalls at
//! ~1e-4, even at an expansion point, so the basis loses part of
//! `P(jω_i)⁻¹B`. The status reports this (`PointLimit`); do not rely on it
//! at scale. The basis is not too small for the band: the medium station
//! has 169 modes below 10 Hz (Sturm counts) and the 100-point run keeps
//! r = 480 vectors, yet its residual is 4·10⁶ (2026-12-14), so the loss is
//! in how the basis is built or used, not in its size.
//!
//! What was measured (2026-12-14, session 7; scipy `splu` on the exported
//! K, M, D of the medium station, one unit load at node 4 uz or 9000 uy):
//!
//! - **The tolerance is below what double precision determines there.** A
//!   backward-stable direct solve has relative residual
//!   `‖P x − b‖/‖b‖` = 6·10⁻³ at 0.0433 Hz, 1·10⁻⁴ at 0.5 Hz and
//!   1.4·10⁻⁶ at 4 Hz; the rounding floor `ε‖|P||x|‖/‖b‖` is 2·10⁻²,
//!   3·10⁻⁴ and 4·10⁻⁶. The default `tol = 1e-6` is unreachable below
//!   about 4 Hz by any method, so the greedy loop keeps adding points until
//!   the cap. The greedy target should be `tol` plus this floor at every
//!   frequency, not only where the Gram estimate is within `φ` of `tol`.
//! - **The energy inner product cannot see the soft directions.** For the
//!   same responses `xᵀEx` is 1.9·10⁻² against a rounding of
//!   `ε |x|ᵀ|K||x|` = 2.3·10⁻⁴ at 0.0433 Hz: the `E`-inner products of the
//!   soft part carry about 1 % error, so the Gram–Schmidt and the drop test
//!   work on noise there. With a diagonal inner product
//!   (`diag K + σ diag M`, an experiment, not kept) nothing cancels, but
//!   the drop test in that norm discards the stiff parts the residual
//!   needs: the basis stops at r = 199 after 46 points and every later
//!   point is dropped whole, residual 2.0 at 0.0433 Hz (100× the floor).
//!   A relative drop tolerance of 10⁻⁸ cannot work on a model where
//!   `‖K‖‖x‖/‖b‖` reaches ~10¹⁴: a dropped 10⁻⁸ leaves a residual of ~10⁶.
//!
//! # The maths
//!
//! For `P(s) = s²M + sD + K` (real symmetric `M, D, K`) and a grid
//! `ω_1 … ω_F`, the response is `x(ω) = P(jω)⁻¹ B` (`n × p`, one column
//! per input) and `H(jω) = H_out(jω) x(ω)`.
//!
//! **Basis.** At each *expansion point* `ω_i` on the frequency axis one
//! complex-symmetric LDLᵀ of `P(jω_i)` ([`crate::csym`], one symbolic
//! analysis for all points) gives `X_i = P(jω_i)⁻¹ B` and, with
//! [`KrylovParams::moments`] `= 2`, the derivative direction
//! `X_i' = P(jω_i)⁻¹ P'(jω_i) X_i`, `P'(s) = 2sM + D`. Their real and
//! imaginary parts join a **real** basis `V` (and optional extra vectors,
//! e.g. the geometric rigid-body motions), orthonormalised in the energy
//! inner product of `E = K + σM` (`σ` = the lowest grid ω squared: SPD on a
//! free-floating structure; an `M` inner product would hide the stiff,
//! local part of the response to a point load, which the residual sees)
//! by blocked classical Gram–Schmidt done twice (`C = Vᵀ(EX)`,
//! `X ← X − VC`, then the block's own Gram matrix `XᵀEX = QΛQᵀ`,
//! `X ← XQΛ^{-1/2}` dropping `λ < drop_tol²`: all gemm). `V` real keeps
//! `M_r = VᵀMV`, `D_r = VᵀDV`, `K_r = VᵀKV` real symmetric, and the
//! reduced response is `y(ω) = (K_r − ω²M_r + jωD_r)⁻¹ VᵀB`,
//! `x̂ = V y`, one dense `r × r` complex LU per frequency
//! ([`crate::projected`]'s reduced-system code).
//!
//! **Exact at the points.** `X_i = Re X_i + j Im X_i ∈ span_ℂ V`, and the
//! Galerkin system `Vᵀ P(jω_i) V y = Vᵀ B` has the solution `y` with
//! `V y = X_i` (unique when `VᵀP(jω_i)V` is regular), so `x̂(ω_i) = x(ω_i)`:
//! the reduced model interpolates the response at `±jω_i` for any `D`.
//! With the derivative direction the first derivative is matched too
//! (Hermite interpolation); because the projection is one-sided on a
//! symmetric pencil, `Bᵀx̂` matches twice as many moments as `x̂`.
//!
//! **Residual (a-posteriori error).** With `W = [KV, MV, DV]` stored
//! (`n × 3r`, built once per basis vector by sparse products), the
//! residual of the reduced solution is a small linear combination:
//!
//! $$ r(\omega) = P(j\omega) V y - b = W z - b, \qquad
//!    z = [\,y;\; -\omega^2 y;\; j\omega y\,], $$
//!
//! so `‖r‖² = zᴴGz − 2 Re(zᴴWᵀb) + bᵀb` with the real Gram matrix
//! `G = WᵀW` and `Wᵀb` kept up to date as `V` grows (blocked, only the new
//! blocks are computed): per frequency it costs `O(r²p)` after the
//! reduced solve, nothing of size `n`. The **relative residual**
//! `η_i(ω) = ‖P(jω)x̂_i − b_i‖ / ‖b_i‖` is computed for every frequency
//! and input column `i`.
//!
//! Evaluating `‖r‖²` through `G` cancels (it cannot resolve `η` below
//! about `√ε`, and less near a lightly damped resonance, where
//! `‖KVy‖ ≈ Q‖b‖`). Its rounding error is estimated by the probabilistic
//! model of Higham & Mary (SISC 2019): each entry of `G` is a length-`n`
//! dot product with error `≈ √n ε ‖W_k‖‖W_l‖ ξ_kl` (independent `ξ` of
//! unit size), so `zᴴGz` is off by about `√n ε Σ_k |z_k|²‖W_k‖²`; with a
//! factor 16 (four standard deviations) and the `3r`-term sum added,
//! the floor on `η` is
//! `φ = (16 (√n + √(3r)) ε (Σ_k |z_k|²‖W_k‖² + ‖b‖²))^{1/2} / ‖b‖`
//! (a model, not a worst-case bound; the tests check it against explicit
//! residuals). Where `η + φ` exceeds the tolerance although `η − φ`
//! does not, the residual is **computed explicitly** (`x̂ = Vy`, one
//! sparse product with `P(jω)`) and that value is reported
//! ([`KrylovFrf::explicit`]); elsewhere the certificate is `η + φ ≤ tol`.
//! The explicit residual itself cannot go below the rounding of
//! `P(jω)x̂`, about `ε‖|P||x̂|‖/‖b‖` (large at low ω on a free-floating
//! structure, where `‖x̂‖ ∝ 1/ω²` while `K x̂` cancels): that floor is
//! computed with the explicit residual, and the certificate is
//! `η ≤ tol + floor` ([`KrylovFrf::floors`]).
//!
//! **What it bounds.** `x̂` is the exact response to the load `b + r`:
//! a backward-error statement, the computed FRF is the exact FRF of the
//! structure under an input perturbed by at most `η` in norm. Forward,
//! `x − x̂ = P⁻¹ r`, so `‖x − x̂‖/‖x‖ ≤ κ(P(jω)) η` and
//! `|H − Ĥ| ≤ ‖H_out P(jω)⁻¹‖ ‖r‖` per channel; near a resonance
//! `κ` is large, which is why the tolerance is tight by default.
//!
//! **Greedy adaptivity.** Start from [`KrylovParams::initial_points`]
//! points spread on the (log) grid; after each basis update evaluate `η`
//! on the whole grid and add the [`KrylovParams::points_per_step`]
//! frequencies of largest `η` (local maxima of the worst column, not yet
//! points) as new expansion points, factored in parallel, until every
//! certified residual is at most [`KrylovParams::tol`] or
//! [`KrylovParams::max_points`] points are used ([`KrylovStatus`]).
//!
//! Free-floating structures need nothing special: every point has
//! `ω_i > 0`, where `P(jω_i)` is regular, and the lowest point's `X_i`
//! carries the rigid-body response; the geometric rigid-body motions may
//! be added as extra basis vectors (the CLI does).
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::frf::{log_grid_hz, FrfParams, Input, Output, Quantity};
//! use dashpot_frequency::krylov::{krylov, KrylovParams};
//! // a free-free chain of four masses with springs and dashpots
//! let n = 4;
//! let p = Pattern::from_blocks(n, (0..n - 1).map(|i| [i, i + 1]).collect::<Vec<_>>().iter().map(|b| &b[..]));
//! let pair = |c: f64| (0..n - 1).flat_map(move |i| [(i, i, c), (i, i + 1, -c), (i + 1, i, -c), (i + 1, i + 1, c)]);
//! let m = p.assemble((0..n).map(|i| (i, i, 1.0 + i as f64)));
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(n), m, p.assemble(pair(0.02)), p.assemble(pair(3.0)));
//! let params = FrfParams {
//!     inputs: vec![Input::Dof(0)],
//!     outputs: vec![Output::Dof(3, Quantity::Displacement)],
//!     omegas: log_grid_hz(0.01, 1.0, 50),
//! };
//! let h = krylov(&sys, &params, &[], &KrylovParams::default()).unwrap();
//! assert!(h.info.max_residual <= 1e-6);
//! ```
use std::time::Instant;

use dashpot_core::sparse::SparseMat;
use dashpot_core::{tall, SecondOrderSystem};
use faer::linalg::matmul::matmul;
use faer::sparse::linalg::matmul::sparse_dense_matmul;
use faer::{c64, Accum, Mat, MatRef, Par, Side};
use rayon::prelude::*;
use serde::Serialize;

use crate::csym::{CsymLdlt, CsymSymbolic};
use crate::error::{FrequencyError, Result};
use crate::frf::{check_omegas, selection, Frf, FrfInfo, FrfMethod, FrfParams, PIVOT_TOL};
use crate::pencil::Pencil;
use crate::projected::Reduced;

/// Options of [`krylov`].
#[derive(Clone, Debug)]
pub struct KrylovParams {
    /// Stop when every relative residual `‖P(jω)x̂ − b‖/‖b‖` on the grid
    /// is at most this.
    pub tol: f64,
    /// Expansion points to start with, spread evenly over the grid's
    /// indices (a log grid: evenly in log ω).
    pub initial_points: usize,
    /// Points added per greedy step at least (factored in parallel): a step
    /// adds `max(points_per_step, points so far / 2)`, so the number of
    /// steps (each re-evaluates the whole grid) grows only logarithmically.
    /// Not the thread count, so the result does not depend on the machine.
    pub points_per_step: usize,
    /// Cap on the number of expansion points.
    pub max_points: usize,
    /// 1: `P(jω_i)⁻¹B` per point; 2: also the derivative direction
    /// `P⁻¹P'P⁻¹B` (same factorization, twice the vectors per point).
    pub moments: usize,
    /// A candidate whose `E`-norm after orthogonalisation falls below this
    /// fraction of its norm is dependent and dropped (the block Gram
    /// eigenvalues resolve about `√ε`, so values below 1e-8 act as 1e-8).
    pub drop_tol: f64,
}

impl Default for KrylovParams {
    fn default() -> Self {
        KrylovParams {
            tol: 1e-6,
            initial_points: 8,
            points_per_step: 4,
            max_points: 100,
            moments: 1,
            drop_tol: 1e-8,
        }
    }
}

/// Why the greedy loop stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum KrylovStatus {
    /// Every certified residual is at most the tolerance.
    Converged,
    /// [`KrylovParams::max_points`] reached first: the residuals are
    /// reported, but some exceed the tolerance.
    PointLimit,
}

/// One greedy step, as reported by [`krylov_with_progress`].
#[derive(Clone, Debug, Serialize)]
pub struct KrylovStep {
    /// Expansion points so far.
    pub points: usize,
    /// Basis dimension `r`.
    pub dimension: usize,
    /// Worst certified relative residual over the grid and the inputs.
    pub worst_residual: f64,
    /// Its ω (rad/s).
    pub worst_omega: f64,
    /// Frequencies whose residual was computed explicitly this step.
    pub explicit: usize,
}

/// What [`krylov`] did.
#[derive(Clone, Debug, Serialize)]
pub struct KrylovInfo {
    pub n: usize,
    pub status: KrylovStatus,
    pub tol: f64,
    /// The expansion points ω_i (rad/s), in the order they were added
    /// (a point is nudged by 1e-4 relative if its LDLᵀ pivot guard fails).
    pub points: Vec<f64>,
    /// Basis dimension `r`.
    pub dimension: usize,
    /// Candidate vectors offered / dropped as dependent.
    pub candidates: usize,
    pub dropped: usize,
    /// Worst relative residual over the grid and the inputs.
    pub max_residual: f64,
    /// Frequencies of the final grid whose residual is the explicit one.
    pub explicit_checks: usize,
    /// Largest rounding floor `φ` of the Gram evaluation on the final grid
    /// (over the frequencies not computed explicitly).
    pub max_gram_floor: f64,
    /// Entries of the complex-symmetric factor `L`.
    pub nnz_l: usize,
    pub steps: Vec<KrylovStep>,
    /// Seconds in factorizations and solves at the points, in building the
    /// basis (orthogonalisation, sparse products, Gram and reduced
    /// matrices), and in evaluating the grid (reduced solves, residuals).
    pub seconds_points: f64,
    pub seconds_basis: f64,
    pub seconds_grid: f64,
    pub seconds: f64,
}

/// The response with its certificate.
#[derive(Clone, Debug)]
pub struct KrylovFrf {
    /// The response (method [`FrfMethod::Projected`]: it is a Galerkin
    /// projection; [`FrfInfo::modes`] is the basis dimension).
    pub frf: Frf,
    /// `‖P(jω_f)x̂_i − b_i‖/‖b_i‖`, row-major `[frequency][input]`.
    pub residuals: Vec<f64>,
    /// Whether frequency `f`'s residuals are explicit (else Gram, within
    /// its floor).
    pub explicit: Vec<bool>,
    /// The rounding floor of each residual, `[frequency][input]`: `φ` of
    /// the Gram evaluation, or where explicit the rounding of `P(jω)x̂`
    /// itself, `4√m ε‖|P||x̂|‖/‖b‖` (`m` entries per column at most): the
    /// certificate is `residual ≤ tol + floor`.
    pub floors: Vec<f64>,
    pub info: KrylovInfo,
}

impl KrylovFrf {
    /// The relative residual of input `i` at frequency `f`.
    pub fn residual(&self, f: usize, i: usize) -> f64 {
        self.residuals[f * self.frf.inputs.len() + i]
    }
}

/// `AᵀB` for tall-skinny `A` (`n × k`), `B` (`n × c`).
fn inner(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut h = Mat::<f64>::zeros(a.ncols(), b.ncols());
    tall::inner(a, b, h.as_mut(), Par::rayon(0));
    h
}

/// `X ← X − V C` for tall-skinny `V`.
fn subtract(v: MatRef<'_, f64>, c: MatRef<'_, f64>, x: &mut Mat<f64>) {
    tall::subtract(v, c, x.as_mut(), Par::rayon(0));
}

/// `A X` for a sparse `A` (both triangles stored) and dense `X`.
fn spmm(a: &SparseMat, x: MatRef<'_, f64>) -> Mat<f64> {
    let mut y = Mat::<f64>::zeros(a.nrows(), x.ncols());
    sparse_dense_matmul(
        y.as_mut(),
        Accum::Replace,
        a.as_ref(),
        x,
        1.0,
        Par::rayon(0),
    );
    y
}

/// Column-major `n × r` view of a growing buffer.
fn view(buf: &[f64], n: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(buf, n, buf.len() / n.max(1))
}

/// Grows a symmetric `r × r` matrix to `(r + c) × (r + c)`, its new
/// columns `new` (`(r + c) × c`, rows over old and new indices).
fn grow_symmetric(a: &Mat<f64>, new: &Mat<f64>) -> Mat<f64> {
    let (r, c) = (a.nrows(), new.ncols());
    Mat::from_fn(r + c, r + c, |i, j| match (i < r, j < r) {
        (true, true) => a[(i, j)],
        (_, false) => new[(i, j - r)],
        (false, true) => new[(j, i - r)],
    })
}

/// The growing basis `V`, `W = [KV, MV, DV]`, the reduced system, the
/// Gram matrix `G = WᵀW` (index `3k + t`, `t` = K, M, D) and `Wᵀb`.
struct Basis<'a> {
    sys: &'a SecondOrderSystem,
    /// The inner product `E = K + σM` (SPD for `σ > 0`).
    e: &'a SparseMat,
    n: usize,
    v: Vec<f64>,
    w: [Vec<f64>; 3],
    red: Reduced,
    g: Mat<f64>,
    wb: Mat<f64>,
    /// `‖W_k‖` (square roots of `G`'s diagonal).
    wnorm: Vec<f64>,
    rows: &'a [Vec<(usize, [f64; 3])>],
    b: &'a Mat<f64>,
    drop_tol: f64,
    dropped: usize,
    offered: usize,
}

impl Basis<'_> {
    fn r(&self) -> usize {
        self.v.len() / self.n.max(1)
    }

    /// `E`-orthonormalises the columns of `x` (`E = K + σM`, module docs)
    /// against `V` and among themselves (blocked CGS, twice;
    /// rank-revealing on the block's Gram matrix) and appends the
    /// independent part. Every pass over an `n × r` matrix is one gemm
    /// with all the new columns.
    fn push(&mut self, mut x: Mat<f64>) -> Result<usize> {
        let (n, c0) = (self.n, x.ncols());
        self.offered += c0;
        if c0 == 0 {
            return Ok(0);
        }
        // unit E-norm first, so drop_tol is relative to each candidate
        let ex = spmm(self.e, x.as_ref());
        for j in 0..c0 {
            let nrm2: f64 = (0..n).map(|i| x[(i, j)] * ex[(i, j)]).sum();
            let s = if nrm2.is_finite() && nrm2 > 0.0 {
                1.0 / nrm2.sqrt()
            } else {
                0.0
            };
            for i in 0..n {
                x[(i, j)] *= s;
            }
        }
        for _pass in 0..2 {
            if x.ncols() == 0 {
                break;
            }
            let mut ex = spmm(self.e, x.as_ref());
            if self.r() > 0 {
                // C = Vᵀ E x; x ← x − V C (and E x alike, by E V = …
                // recomputed below instead)
                let coef = inner(view(&self.v, n), ex.as_ref());
                subtract(view(&self.v, n), coef.as_ref(), &mut x);
                ex = spmm(self.e, x.as_ref());
            }
            let mut gram = inner(x.as_ref(), ex.as_ref());
            let c = gram.ncols();
            for i in 0..c {
                for j in 0..i {
                    let s = 0.5 * (gram[(i, j)] + gram[(j, i)]);
                    gram[(i, j)] = s;
                    gram[(j, i)] = s;
                }
            }
            let eig =
                gram.self_adjoint_eigen(Side::Lower)
                    .map_err(|e| FrequencyError::Parameter {
                        name: "basis".into(),
                        reason: format!("eigendecomposition of a block Gram matrix failed: {e:?}"),
                    })?;
            let (u, s) = (eig.U(), eig.S().column_vector());
            let smax = (0..c).map(|k| s[k]).fold(0.0f64, f64::max);
            let keep: Vec<usize> = (0..c)
                .filter(|&k| {
                    s[k].is_finite() && s[k] > self.drop_tol * self.drop_tol && s[k] > 1e-14 * smax
                })
                .collect();
            let t = Mat::from_fn(c, keep.len(), |i, k| u[(i, keep[k])] / s[keep[k]].sqrt());
            let mut y = Mat::<f64>::zeros(n, keep.len());
            matmul(
                y.as_mut(),
                Accum::Replace,
                x.as_ref(),
                t.as_ref(),
                1.0,
                Par::rayon(0),
            );
            x = y;
        }
        let c = x.ncols();
        self.dropped += c0 - c;
        if c == 0 {
            return Ok(0);
        }
        let sys = self.sys;
        // [Kx, Mx, Dx] side by side (n × 3c)
        let mut wx = Mat::<f64>::zeros(n, 3 * c);
        for (t, a) in [&sys.K, &sys.M, &sys.D].into_iter().enumerate() {
            sparse_dense_matmul(
                wx.as_mut().subcols_mut(t * c, c),
                Accum::Replace,
                a.as_ref(),
                x.as_ref(),
                1.0,
                Par::rayon(0),
            );
        }
        let r = self.r();
        for j in 0..c {
            self.v.extend((0..n).map(|i| x[(i, j)]));
            for t in 0..3 {
                self.w[t].extend((0..n).map(|i| wx[(i, t * c + j)]));
            }
        }
        let rn = r + c;
        // reduced matrices: new columns V_allᵀ [Kx, Mx, Dx] (one pass)
        let vw = inner(view(&self.v, n), wx.as_ref());
        let cols = |t: usize| Mat::from_fn(rn, c, |k, l| vw[(k, t * c + l)]);
        let red = &mut self.red;
        red.kr = grow_symmetric(&red.kr, &cols(0));
        red.mr = grow_symmetric(&red.mr, &cols(1));
        red.dr = grow_symmetric(&red.dr, &cols(2));
        let xb = inner(x.as_ref(), self.b.as_ref());
        let p = self.b.ncols();
        red.bin = Mat::from_fn(rn, p, |k, i| {
            if k < r {
                red.bin[(k, i)]
            } else {
                xb[(k - r, i)]
            }
        });
        red.out = [0, 1, 2].map(|q| {
            Mat::from_fn(self.rows.len(), rn, |o, k| {
                if k < r {
                    red.out[q][(o, k)]
                } else {
                    self.rows[o]
                        .iter()
                        .map(|&(d, cf)| cf[q] * x[(d, k - r)])
                        .sum()
                }
            })
        });
        // Gram: new columns (3rn × 3c), one pass over each of KV, MV, DV
        let mut gnew = Mat::<f64>::zeros(3 * rn, 3 * c);
        for t1 in 0..3 {
            let blk = inner(view(&self.w[t1], n), wx.as_ref());
            for k in 0..rn {
                for t2 in 0..3 {
                    for l in 0..c {
                        gnew[(3 * k + t1, 3 * l + t2)] = blk[(k, t2 * c + l)];
                    }
                }
            }
        }
        self.g = grow_symmetric(&self.g, &gnew);
        let wbnew = inner(wx.as_ref(), self.b.as_ref());
        self.wb = Mat::from_fn(3 * rn, p, |k, i| {
            if k < 3 * r {
                self.wb[(k, i)]
            } else {
                let (l, t) = ((k - 3 * r) / 3, (k - 3 * r) % 3);
                wbnew[(t * c + l, i)]
            }
        });
        self.wnorm = (0..3 * rn)
            .map(|k| self.g[(k, k)].max(0.0).sqrt())
            .collect();
        Ok(c)
    }
}

/// One grid frequency's reduced solution and residual estimate.
struct Eval {
    y: Mat<c64>,
    /// Relative residual per input (Gram evaluation, or explicit).
    eta: Vec<f64>,
    /// Rounding floor of the Gram evaluation per input.
    floor: Vec<f64>,
    explicit: bool,
}

/// `y` and the Gram residual at ω (module docs).
fn evaluate(basis: &Basis<'_>, w: f64, bnorm: &[f64], gamma: f64) -> Eval {
    let s = c64::new(0.0, w);
    let y = basis.red.solve(s);
    let (r, p) = (y.nrows(), y.ncols());
    // Z = [Re z | Im z] (3r × 2p), z = [y; −ω²y; jωy] interleaved per k
    let z = Mat::<f64>::from_fn(3 * r, 2 * p, |kt, col| {
        let (k, t) = (kt / 3, kt % 3);
        let yi = y[(k, col % p)];
        let zc = match t {
            0 => yi,
            1 => yi * (-w * w),
            _ => yi * s,
        };
        if col < p {
            zc.re
        } else {
            zc.im
        }
    });
    let mut gz = Mat::<f64>::zeros(3 * r, 2 * p);
    matmul(
        gz.as_mut(),
        Accum::Replace,
        basis.g.as_ref(),
        z.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut eta = vec![0.0; p];
    let mut floor = vec![0.0; p];
    for i in 0..p {
        let bb = bnorm[i] * bnorm[i];
        let (mut quad, mut cross, mut sz) = (0.0, 0.0, bb);
        for k in 0..3 * r {
            quad += z[(k, i)] * gz[(k, i)] + z[(k, i + p)] * gz[(k, i + p)];
            cross += z[(k, i)] * basis.wb[(k, i)];
            sz += (z[(k, i)].powi(2) + z[(k, i + p)].powi(2)) * basis.wnorm[k].powi(2);
        }
        if bnorm[i] > 0.0 {
            let rr = quad - 2.0 * cross + bb;
            eta[i] = rr.max(0.0).sqrt() / bnorm[i];
            floor[i] = (gamma * sz).sqrt() / bnorm[i];
            if !eta[i].is_finite() {
                eta[i] = f64::INFINITY;
            }
        }
    }
    Eval {
        y,
        eta,
        floor,
        explicit: false,
    }
}

/// The explicit relative residuals `‖P(jω)Vy − b‖/‖b‖` (one sparse
/// product with `P(jω)`) and their own rounding floor
/// `4√m ε ‖ |P| |x̂| ‖ / ‖b‖` (`m` = most entries in a column).
fn explicit_residual(
    basis: &Basis<'_>,
    pencil: &Pencil,
    w: f64,
    y: &Mat<c64>,
    bnorm: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let (n, p) = (basis.n, y.ncols());
    let yy = Mat::<f64>::from_fn(y.nrows(), 2 * p, |k, c| {
        if c < p {
            y[(k, c)].re
        } else {
            y[(k, c - p)].im
        }
    });
    let mut x = Mat::<f64>::zeros(n, 2 * p);
    matmul(
        x.as_mut(),
        Accum::Replace,
        view(&basis.v, n),
        yy.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut vals = vec![c64::new(0.0, 0.0); pencil.pattern().nnz()];
    pencil.complex_values_into(c64::new(0.0, w), &mut vals);
    let sym = pencil.pattern().symbolic();
    let m = (0..n)
        .map(|j| sym.col_ptr()[j + 1] - sym.col_ptr()[j])
        .max()
        .unwrap_or(1) as f64;
    (0..p)
        .map(|i| {
            let mut res: Vec<c64> = (0..n).map(|d| c64::new(-basis.b[(d, i)], 0.0)).collect();
            let mut abs: Vec<f64> = (0..n).map(|d| basis.b[(d, i)].abs()).collect();
            for j in 0..n {
                let xj = c64::new(x[(j, i)], x[(j, i + p)]);
                let (s, e) = (sym.col_ptr()[j], sym.col_ptr()[j + 1]);
                for (&row, v) in sym.row_idx()[s..e].iter().zip(&vals[s..e]) {
                    res[row] += *v * xj;
                    abs[row] += v.norm() * xj.norm();
                }
            }
            if bnorm[i] > 0.0 {
                let a = abs.iter().map(|z| z * z).sum::<f64>().sqrt();
                (
                    res.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt() / bnorm[i],
                    4.0 * m.sqrt() * f64::EPSILON * a / bnorm[i],
                )
            } else {
                (0.0, 0.0)
            }
        })
        .unzip()
}

/// `P(jω)⁻¹B` (and the derivative direction) at one point, as real
/// candidate columns `[Re X, Im X(, Re X', Im X')]`; the ω actually used.
fn point_vectors(
    sys: &SecondOrderSystem,
    pencil: &Pencil,
    sym: &std::sync::Arc<CsymSymbolic>,
    b: &Mat<f64>,
    w0: f64,
    w_scale: f64,
    moments: usize,
) -> Result<(f64, Mat<f64>)> {
    let (n, p) = (b.nrows(), b.ncols());
    let mut f = CsymLdlt::new(sym);
    let mut vals = vec![c64::new(0.0, 0.0); pencil.pattern().nnz()];
    let mut norms = vec![0.0f64; n];
    let mut used = None;
    for k in 0..3 {
        let w = w0 * (1.0 + 1e-4 * k as f64) + 1e-4 * k as f64 * w_scale;
        pencil.complex_values_and_norms_into(c64::new(0.0, w), &mut vals, &mut norms);
        if f.factor_with_norms(&vals, &norms, PIVOT_TOL).is_ok() {
            used = Some(w);
            break;
        }
    }
    let w = used.ok_or_else(|| FrequencyError::Factorization {
        at: format!("expansion point omega = {w0:e} rad/s"),
        reason: "the complex-symmetric LDLᵀ pivot guard failed at this point and two nudged ones"
            .into(),
    })?;
    let mut out = Mat::<f64>::zeros(n, 2 * p * moments);
    let mut col = vec![c64::new(0.0, 0.0); n];
    let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
    let (mut t1, mut t2) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..p {
        for d in 0..n {
            col[d] = c64::new(b[(d, i)], 0.0);
        }
        for m in 0..moments {
            if m > 0 {
                // P'(jω) x = (2jωM + D)(xr + j xi)
                for d in 0..n {
                    re[d] = col[d].re;
                    im[d] = col[d].im;
                }
                dashpot_core::sparse::sym_matvec(sys.D.as_ref(), &re, &mut t1);
                dashpot_core::sparse::sym_matvec(sys.M.as_ref(), &im, &mut t2);
                let mut rhs: Vec<c64> = (0..n)
                    .map(|d| c64::new(t1[d] - 2.0 * w * t2[d], 0.0))
                    .collect();
                dashpot_core::sparse::sym_matvec(sys.M.as_ref(), &re, &mut t1);
                dashpot_core::sparse::sym_matvec(sys.D.as_ref(), &im, &mut t2);
                for d in 0..n {
                    rhs[d].im = 2.0 * w * t1[d] + t2[d];
                }
                col.copy_from_slice(&rhs);
            }
            f.solve_in_place(&mut col);
            if col.iter().any(|z| !z.is_finite()) {
                return Err(FrequencyError::Factorization {
                    at: format!("expansion point omega = {w:e} rad/s"),
                    reason: "P(j omega) is numerically singular".into(),
                });
            }
            let base = 2 * (m * p + i);
            for d in 0..n {
                out[(d, base)] = col[d].re;
                out[(d, base + 1)] = col[d].im;
            }
        }
    }
    Ok((w, out))
}

/// Picks up to `k` new expansion points: grid indices with the largest
/// worst-column residual above `tol` that are local maxima and not yet
/// points (the argmax if none is a local maximum).
fn pick(rho: &[f64], tol: f64, taken: &[usize], k: usize) -> Vec<usize> {
    let fcount = rho.len();
    let mut cand: Vec<usize> = (0..fcount)
        .filter(|&f| rho[f] > tol && !taken.contains(&f))
        .filter(|&f| (f == 0 || rho[f] >= rho[f - 1]) && (f + 1 == fcount || rho[f] >= rho[f + 1]))
        .collect();
    if cand.is_empty() {
        cand = (0..fcount)
            .filter(|&f| rho[f] > tol && !taken.contains(&f))
            .collect();
    }
    cand.sort_by(|&a, &b| rho[b].total_cmp(&rho[a]));
    cand.truncate(k);
    cand
}

/// Adaptive multipoint Krylov frequency response (module docs), with the
/// optional `extra` basis vectors (e.g. geometric rigid-body motions).
///
/// # Errors
/// Bad channels or frequencies, an extra vector of the wrong length, or a
/// point whose `P(jω)` cannot be factored (an undamped resonance exactly
/// there, after two nudges).
pub fn krylov(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    extra: &[&[f64]],
    kp: &KrylovParams,
) -> Result<KrylovFrf> {
    krylov_with_progress(sys, params, extra, kp, |_| {})
}

/// [`krylov`], calling `progress` after every greedy step.
///
/// # Errors
/// As [`krylov`].
pub fn krylov_with_progress(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    extra: &[&[f64]],
    kp: &KrylovParams,
    mut progress: impl FnMut(&KrylovStep),
) -> Result<KrylovFrf> {
    sys.validate_structure()?;
    check_omegas(&params.omegas)?;
    let bad = |name: &str, reason: String| FrequencyError::Parameter {
        name: name.into(),
        reason,
    };
    if !(kp.tol > 0.0 && kp.tol.is_finite()) {
        return Err(bad("tol", format!("{} must be finite and > 0", kp.tol)));
    }
    if !(1..=2).contains(&kp.moments) {
        return Err(bad("moments", format!("{} must be 1 or 2", kp.moments)));
    }
    if kp.max_points == 0 || kp.points_per_step == 0 {
        return Err(bad(
            "max_points",
            "max_points and points_per_step must be >= 1".into(),
        ));
    }
    if params.omegas.is_empty() {
        return Err(bad("omegas", "the grid is empty".into()));
    }
    let t0 = Instant::now();
    let n = sys.n();
    if let Some((j, v)) = extra.iter().enumerate().find(|(_, v)| v.len() != n) {
        return Err(bad(
            "extra",
            format!("vector {j} has {} entries, the system {n}", v.len()),
        ));
    }
    let sel = selection(sys, &params.inputs, &params.outputs)?;
    let (ni, no) = (params.inputs.len(), params.outputs.len());
    let bnorm: Vec<f64> = (0..ni)
        .map(|i| (0..n).map(|d| sel.bin[(d, i)].powi(2)).sum::<f64>().sqrt())
        .collect();
    let pencil = Pencil::new(sys);
    let sym = CsymSymbolic::new(pencil.pattern())?;
    // E = K + σM with σ = (lowest positive grid ω)²: SPD on a
    // free-floating structure, and it weights the stiff (local) parts of
    // the response that the residual sees and an M-norm would hide
    let w_lo = params
        .omegas
        .iter()
        .copied()
        .filter(|w| *w > 0.0)
        .fold(f64::INFINITY, f64::min);
    let sigma = if w_lo.is_finite() { w_lo * w_lo } else { 1.0 };
    let e = pencil.combine(sigma, 0.0, 1.0);
    let mut basis = Basis {
        sys,
        e: &e,
        n,
        v: Vec::new(),
        w: [Vec::new(), Vec::new(), Vec::new()],
        red: Reduced {
            mr: Mat::new(),
            dr: Mat::new(),
            kr: Mat::new(),
            bin: Mat::zeros(0, ni),
            out: [Mat::zeros(no, 0), Mat::zeros(no, 0), Mat::zeros(no, 0)],
        },
        g: Mat::new(),
        wb: Mat::zeros(0, ni),
        wnorm: Vec::new(),
        rows: &sel.rows,
        b: &sel.bin,
        drop_tol: kp.drop_tol,
        dropped: 0,
        offered: 0,
    };
    let (mut t_points, mut t_basis, mut t_grid) = (0.0, 0.0, 0.0);
    if !extra.is_empty() {
        let t = Instant::now();
        let x = Mat::from_fn(n, extra.len(), |d, j| extra[j][d]);
        basis.push(x)?;
        t_basis += t.elapsed().as_secs_f64();
    }
    let fcount = params.omegas.len();
    let w_scale = params.omegas.iter().fold(0.0f64, |a, w| a.max(w.abs()));
    let k0 = kp.initial_points.clamp(1, fcount.min(kp.max_points));
    let mut next: Vec<usize> = if k0 == 1 {
        vec![fcount / 2]
    } else {
        (0..k0)
            .map(|i| (i * (fcount - 1) + (k0 - 1) / 2) / (k0 - 1))
            .collect()
    };
    next.dedup();
    let mut taken: Vec<usize> = Vec::new();
    let mut points: Vec<f64> = Vec::new();
    let mut steps = Vec::new();
    let mut evals: Vec<Eval>;
    // 16 = (4σ)² of the probabilistic rounding model (module docs)
    let gamma_of = |r: usize| 16.0 * ((n as f64).sqrt() + (3.0 * r as f64).sqrt()) * f64::EPSILON;
    let status = loop {
        // factor the new points in parallel, then grow the basis
        let t = Instant::now();
        let vecs: Vec<Result<(f64, Mat<f64>)>> = next
            .par_iter()
            .map(|&f| {
                point_vectors(
                    sys,
                    &pencil,
                    &sym,
                    &sel.bin,
                    params.omegas[f],
                    w_scale,
                    kp.moments,
                )
            })
            .collect();
        t_points += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut cols: Vec<Mat<f64>> = Vec::new();
        for (res, &f) in vecs.into_iter().zip(&next) {
            let (w, x) = res?;
            points.push(w);
            taken.push(f);
            cols.push(x);
        }
        let c: usize = cols.iter().map(|x| x.ncols()).sum();
        let x = Mat::from_fn(n, c, |d, j| {
            let mut j = j;
            for blk in &cols {
                if j < blk.ncols() {
                    return blk[(d, j)];
                }
                j -= blk.ncols();
            }
            unreachable!()
        });
        drop(cols);
        basis.push(x)?;
        t_basis += t.elapsed().as_secs_f64();
        // evaluate the whole grid
        let t = Instant::now();
        let gamma = gamma_of(basis.r());
        evals = params
            .omegas
            .par_iter()
            .map(|&w| evaluate(&basis, w, &bnorm, gamma))
            .collect();
        // explicit residuals where the Gram value cannot decide (once no
        // frequency is certainly above the tolerance)
        let above = |e: &Eval, i: usize| e.eta[i] - e.floor[i] > kp.tol;
        let unsure: Vec<usize> = (0..fcount)
            .filter(|&f| {
                let e = &evals[f];
                (0..ni).any(|i| e.eta[i] + e.floor[i] > kp.tol && !above(e, i))
            })
            .collect();
        let any_above = evals.iter().any(|e| (0..ni).any(|i| above(e, i)));
        if !any_above && !unsure.is_empty() {
            let exact: Vec<(Vec<f64>, Vec<f64>)> = unsure
                .par_iter()
                .map(|&f| explicit_residual(&basis, &pencil, params.omegas[f], &evals[f].y, &bnorm))
                .collect();
            for (&f, (eta, floor)) in unsure.iter().zip(exact) {
                evals[f].eta = eta;
                evals[f].floor = floor;
                evals[f].explicit = true;
            }
        }
        t_grid += t.elapsed().as_secs_f64();
        // worst residual per frequency; a Gram value within its floor of
        // the tolerance does not count as above it
        let rho: Vec<f64> = evals
            .iter()
            .map(|e| {
                (0..ni).fold(0.0f64, |a, i| {
                    // within its floor of the tolerance: not above it
                    let v = if above(e, i) {
                        e.eta[i]
                    } else {
                        e.eta[i].min(kp.tol)
                    };
                    a.max(v)
                })
            })
            .collect();
        let (fw, worst) =
            rho.iter().enumerate().fold(
                (0, 0.0f64),
                |(bf, bv), (f, &v)| if v > bv { (f, v) } else { (bf, bv) },
            );
        let step = KrylovStep {
            points: points.len(),
            dimension: basis.r(),
            worst_residual: worst,
            worst_omega: params.omegas[fw],
            explicit: evals.iter().filter(|e| e.explicit).count(),
        };
        tracing::debug!(
            "krylov: {} points, r = {}, worst residual {:.3e} at {:.5} Hz ({} explicit)",
            step.points,
            step.dimension,
            step.worst_residual,
            step.worst_omega / (2.0 * std::f64::consts::PI),
            step.explicit
        );
        progress(&step);
        steps.push(step);
        if worst <= kp.tol {
            break KrylovStatus::Converged;
        }
        let room = kp.max_points - points.len();
        let k = kp.points_per_step.max(points.len() / 2).min(room);
        next = pick(&rho, kp.tol, &taken, k);
        if next.is_empty() {
            break KrylovStatus::PointLimit;
        }
    };
    // the response from the final reduced solutions
    let mut values = Vec::with_capacity(fcount * no * ni);
    for (e, &w) in evals.iter().zip(&params.omegas) {
        values.extend(basis.red.output(c64::new(0.0, w), &e.y)?);
    }
    let residuals: Vec<f64> = evals.iter().flat_map(|e| e.eta.iter().copied()).collect();
    let max_residual = residuals.iter().fold(0.0f64, |a, &x| a.max(x));
    let floors: Vec<f64> = evals.iter().flat_map(|e| e.floor.iter().copied()).collect();
    let max_gram_floor = evals
        .iter()
        .filter(|e| !e.explicit)
        .flat_map(|e| e.floor.iter().copied())
        .fold(0.0f64, f64::max);
    let seconds = t0.elapsed().as_secs_f64();
    let r = basis.r();
    Ok(KrylovFrf {
        frf: Frf {
            omegas: params.omegas.clone(),
            inputs: params.inputs.clone(),
            outputs: params.outputs.clone(),
            values,
            info: FrfInfo {
                method: FrfMethod::Projected,
                n,
                frequencies: fcount,
                inputs: ni,
                outputs: no,
                modes: r,
                solver: None,
                nnz_l: sym.nnz_l(),
                lu_fallbacks: 0,
                threads: rayon::current_num_threads(),
                seconds,
                error_estimate: Vec::new(),
            },
        },
        residuals,
        explicit: evals.iter().map(|e| e.explicit).collect(),
        floors,
        info: KrylovInfo {
            n,
            status,
            tol: kp.tol,
            points,
            dimension: r,
            candidates: basis.offered,
            dropped: basis.dropped,
            max_residual,
            explicit_checks: evals.iter().filter(|e| e.explicit).count(),
            max_gram_floor,
            nnz_l: sym.nnz_l(),
            steps,
            seconds_points: t_points,
            seconds_basis: t_basis,
            seconds_grid: t_grid,
            seconds,
        },
    })
}
