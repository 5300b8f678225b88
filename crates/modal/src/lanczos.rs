//! Block thick-restart Lanczos for `OP = (K − σM)⁻¹ M` in the `M` inner
//! product, with full (classical Gram–Schmidt, twice) reorthogonalization
//! and locking of converged eigenpairs.
//!
//! After `j` block steps the basis `V` (`Vᵀ M V = I`) satisfies
//!
//! $$ \mathrm{OP}\, V_{[0,j)} = V_{[0,j)}\, T + V_{\text{last}}\, C, $$
//!
//! where `T = Vᵀ M OP V` is block tridiagonal (an arrowhead after a thick
//! restart) and `C` couples the last, unprocessed block. A Ritz pair
//! `(θ, V s)` of `T` has residual `‖OP y − θ y‖_M = ‖C s‖₂`; it is locked
//! (moved to the deflated set `Y`, against which every new vector is
//! orthogonalized) once `‖C s‖₂ ≤ tol·|θ|`. A thick restart keeps the best
//! unconverged Ritz vectors `V S` with `T = diag(θ)` and the coupling `C S`
//! (Wu & Simon 2000; the symmetric Krylov–Schur scheme).
//!
//! Blocks serve two purposes: a block of `b` vectors finds eigenvalues of
//! multiplicity up to `b` (the six rigid-body modes, exact pairs of a
//! symmetric structure) in one Krylov space, and one block triangular solve
//! reads the factor `L` once for `b` right-hand sides. Deflated block
//! columns (a Krylov space that became invariant) are replaced by fresh
//! random vectors `OP r` orthogonalized against everything, so the block
//! never shrinks until the whole space is exhausted.
//!
//! Cost per block step (what the layout is for): `M V` and `M Y` are kept
//! beside `V` and `Y`, so the `M` inner products with the basis are one
//! gemm `(MV)ᵀ W`, the update `W ← W − V H` another, and a step needs a
//! single sparse `M` product (of the orthogonalized block; its
//! normalized columns are the next step's operator input `M v`). That
//! product also sums the block's Gram matrix `Wᵀ M W` (the column norms of
//! the DGKS test and the first Gram matrix of the normalization, with no
//! pass of their own). The block is normalized by Cholesky–QR twice,
//! falling back to modified Gram–Schmidt with the deflation test when a
//! column is (nearly) dependent.
//!
//! Every vector entering the basis is an `OP` image, so for a singular `M`
//! the basis stays in `range(OP)`, where the `M` semi-inner product is an
//! inner product (for `K ⪰ 0` with no common null vector of `K` and `M`).
use std::time::Instant;

use faer::{Mat, MatRef};

use crate::dense::sym_eig;
use crate::error::{ModalError, Result};
use crate::kernels::{self, par_for, view, view_mut, Operand, SplitMix64};
use crate::operator::ShiftInvert;
use crate::progress::{ModalEvent, Sink};

/// A column is deflated when orthogonalization leaves less than this
/// fraction of its `M`-norm.
const DEFLATION: f64 = 1e-12;

/// With `far_check`, a negative σ closer to zero than this fraction of the
/// wanted eigenvalues is re-placed too.
const NEAR_SHIFT: f64 = 1e-3;

/// A full reorthogonalization pass is repeated when it leaves less than
/// this fraction of a column's `M`-norm (Daniel–Gragg–Kaufman–Stewart).
const DGKS: f64 = 0.5;

/// The Cholesky–QR fast path of the block normalization needs every
/// column to keep this fraction of its `M`-norm against the preceding
/// columns of its block (else modified Gram–Schmidt with the deflation
/// test runs).
const CHOLQR_MIN: f64 = 1e-3;

/// `R` upper triangular with `G = Rᵀ R` (`G` symmetrized), or `None` when
/// `G` is not numerically positive definite.
fn chol_upper(g: &Mat<f64>) -> Option<Mat<f64>> {
    let k = g.nrows();
    let gs = Mat::from_fn(k, k, |i, j| 0.5 * (g[(i, j)] + g[(j, i)]));
    let llt = gs.llt(faer::Side::Lower).ok()?;
    let r = llt.L().transpose().to_owned();
    (0..k).all(|c| r[(c, c)] > 0.0).then_some(r)
}

/// `R⁻¹` of a small upper-triangular `R` with a positive diagonal (back
/// substitution, column by column).
fn upper_inverse(r: &Mat<f64>) -> Mat<f64> {
    let k = r.nrows();
    let mut x = Mat::<f64>::zeros(k, k);
    for c in 0..k {
        for i in (0..=c).rev() {
            let rhs = if i == c { 1.0 } else { 0.0 };
            let s: f64 = (i + 1..=c).map(|l| r[(i, l)] * x[(l, c)]).sum();
            x[(i, c)] = (rhs - s) / r[(i, i)];
        }
    }
    x
}

/// Counters and timers accumulated over a whole modal solve.
#[derive(Clone, Debug, Default)]
pub(crate) struct Stats {
    pub solve_columns: usize,
    pub block_solves: usize,
    pub matvec_columns: usize,
    pub restarts: usize,
    pub solve_seconds: f64,
    pub orth_seconds: f64,
}

/// Converged, locked eigenpairs: `M`-orthonormal columns `Y` (`n × k`,
/// column-major) and their eigenvalues λ.
#[derive(Clone, Debug, Default)]
pub(crate) struct Locked {
    pub vecs: Vec<f64>,
    /// `M Y`, kept beside `Y` (same layout).
    pub mvecs: Vec<f64>,
    pub lambda: Vec<f64>,
    /// `|λ|` at or below this is rounding noise for that vector (set by
    /// the purification step; 0 until then).
    pub zero_level: Vec<f64>,
    /// `K Y` and `|K||Y|` (same layout as `vecs`), formed where the zero
    /// level is (purification, the dense path) and reused by the result's
    /// residuals; valid for vector `i` only where `has_k[i]`.
    pub kvecs: Vec<f64>,
    pub kabs: Vec<f64>,
    pub has_k: Vec<bool>,
}

impl Locked {
    pub fn len(&self) -> usize {
        self.lambda.len()
    }
}

/// Iteration options of one Lanczos run.
#[derive(Clone, Debug)]
pub(crate) struct LanczosConfig {
    pub block: usize,
    pub basis: usize,
    pub tol: f64,
    /// |λ| below this is a zero eigenvalue (the floor of the relative
    /// accuracy asked of λ).
    pub floor: f64,
    pub max_restarts: usize,
    /// An upper bound on `rank(M)` (the number of finite eigenvalues):
    /// `n` minus the zero diagonal entries of `M`. A run that runs out of
    /// new directions with fewer vectors (locked + basis) than this has
    /// lost them to rounding (deflation broke), not spanned the space.
    pub rank_bound: usize,
    /// Shift placement: after the first Rayleigh–Ritz, if σ < 0 lies
    /// further below the wanted eigenvalues than their own size
    /// (`|σ| > λ̃_want`, with `λ̃_want` the Ritz upper bound of the last
    /// wanted one: slow convergence), or so close to zero that
    /// `|σ| < NEAR_SHIFT · λ̃_want` (zero modes amplified over the wanted
    /// ones by more than 1/NEAR_SHIFT: accuracy and deflation suffer),
    /// stop and return the estimate instead of iterating on.
    pub far_check: bool,
    /// The basis size at which the `far_check` fires (its estimate is the
    /// Ritz bound of the `min(want, far_at)`-th eigenvalue; the driver
    /// refines it with Sturm counts).
    pub far_at: usize,
    /// Accept a collapsed space below the rank bound as invariant when
    /// the explicit residuals of its Ritz pairs pass (after retries: `M`
    /// may have null vectors its diagonal does not show). Otherwise it is
    /// a breakdown.
    pub accept_invariant: bool,
}

/// What one Lanczos run achieved.
#[derive(Clone, Debug, Default)]
pub(crate) struct SliceOutcome {
    /// The whole `M`-orthogonal complement of the locked set was spanned
    /// (locked + basis ≥ [`LanczosConfig::rank_bound`]): every finite
    /// eigenvalue not locked is beyond reach, and the Ritz pairs of the
    /// invariant basis were locked.
    pub exhausted: bool,
    /// No new direction could be found although locked + basis is below
    /// the rank bound: the Krylov space collapsed numerically (typically
    /// `OP` amplifying a few directions by ~1/ε). Nothing was locked in
    /// the final pass; the caller must retry or fail, never treat the
    /// locked set as complete.
    pub breakdown: Option<usize>,
    /// `far_check` fired: the Ritz upper bound `λ̃` of the last wanted
    /// eigenvalue at the first Rayleigh–Ritz; nothing was locked.
    pub reshift: Option<f64>,
}

struct Work<'a> {
    n: usize,
    b: usize,
    M: &'a dyn Operand,
    /// The basis `V` (`n × cap`, column-major, `Vᵀ M V = I`).
    v: &'a mut [f64],
    /// `M V`, kept beside `V`: the `M` inner products with the basis are
    /// `(MV)ᵀ w` (no `M` product of `w` needed), and the last block's
    /// columns are the operator input `M v` of the next step.
    mv: &'a mut [f64],
    t: Mat<f64>,
    w: Vec<f64>,
    mw: Vec<f64>,
    scratch: Vec<f64>,
    /// Per column of `w`: the squared `M`-norm removed against `V` so far
    /// (the reference norm of the deflation test is
    /// `ν0² = ‖w_final‖²_M + removed`: `w` without its locked part).
    removed: Vec<f64>,
    nu0: Vec<f64>,
    /// `Wᵀ M W` of the first columns of `w`, from the `M` product that
    /// made `mw` (`None` once `w` has changed since).
    gram: Option<Mat<f64>>,
}

impl<'a> Work<'a> {
    /// `mw ← M w` for the first `bb` columns, and their Gram matrix
    /// `wᵀ M w` (in the same pass).
    fn m_times_w(&mut self, bb: usize, stats: &mut Stats) {
        let n = self.n;
        self.gram = Some(kernels::sym_matmat_gram(
            self.M,
            &self.w[..n * bb],
            &mut self.mw[..n * bb],
            &mut self.scratch,
        ));
        stats.matvec_columns += bb;
    }

    /// One classical Gram–Schmidt pass of `w` (first `bb` columns) against
    /// the locked `Y` and `V[from..nv)` in the `M` inner product: the
    /// coefficients are `(MY)ᵀ w` and `(MV)ᵀ w` (stored images, so no `M`
    /// product of `w`; `mw` is stale afterwards). The coefficients against
    /// `V` are added to `T[from..nv, col0..col0+bb)` when `col0` is given,
    /// and their squares to `removed`. Returns, per column, the squared
    /// norm of all coefficients of the pass (locked ones included).
    ///
    /// The locked part is left out of `removed` on purpose: the deflation
    /// test asks whether `w` depends on the Krylov basis `V`; `OP`
    /// amplifies the locked directions by their θ, so measured against
    /// the whole `‖OP v‖_M` a column with a usable new part could look
    /// deflated.
    ///
    /// Not cured by this: the same amplification of large-θ directions
    /// already in `V` (zero modes not yet locked). With σ at the rounding
    /// level of the zero modes (θ_rigid/θ_flexible ~ 10¹³) every `OP`
    /// image, random top-ups included, is zero-mode to within 10⁻¹² of its
    /// norm and no new direction survives. `run` reports that as a
    /// breakdown (fewer vectors than the rank bound), never as an
    /// exhausted space; the driver keeps the ratio moderate by placing σ
    /// from the Ritz estimate of the wanted eigenvalues (`far_check`).
    fn orth_pass(
        &mut self,
        locked: &Locked,
        from: usize,
        nv: usize,
        bb: usize,
        col0: Option<usize>,
        with_locked: bool,
    ) -> Vec<f64> {
        let n = self.n;
        self.gram = None;
        let par = par_for(n);
        let ny = if with_locked { locked.len() } else { 0 };
        let mut sq = vec![0.0; bb];
        if ny > 0 {
            let mut g = Mat::<f64>::zeros(ny, bb);
            kernels::inner(
                view(&locked.mvecs, n, ny),
                view(&self.w, n, bb),
                g.as_mut(),
                par,
            );
            kernels::subtract(
                view(&locked.vecs, n, ny),
                g.as_ref(),
                view_mut(&mut self.w, n, bb),
                par,
            );
            for (c, s) in sq.iter_mut().enumerate() {
                *s += (0..ny).map(|i| g[(i, c)] * g[(i, c)]).sum::<f64>();
            }
        }
        if nv > from {
            let k = nv - from;
            let v = MatRef::from_column_major_slice(&self.v[from * n..nv * n], n, k);
            let mv = MatRef::from_column_major_slice(&self.mv[from * n..nv * n], n, k);
            let mut h = Mat::<f64>::zeros(k, bb);
            kernels::inner(mv, view(&self.w, n, bb), h.as_mut(), par);
            kernels::subtract(v, h.as_ref(), view_mut(&mut self.w, n, bb), par);
            for c in 0..bb {
                let h2: f64 = (0..k).map(|i| h[(i, c)] * h[(i, c)]).sum();
                sq[c] += h2;
                self.removed[c] += h2;
                if let Some(c0) = col0 {
                    for i in 0..k {
                        self.t[(from + i, c0 + c)] += h[(i, c)];
                    }
                }
            }
        }
        sq
    }

    /// Orthogonalizes the `bb` columns of `w` (fresh `OP` images) against
    /// `Y` and `V[0..nv)`: a first classical Gram–Schmidt pass against `Y`
    /// and `V[local_from..nv)`, then one full pass against `Y` and
    /// `V[0..nv)` as the reorthogonalization, and a third (full) one only
    /// where the second still removed more than half of a column's norm
    /// (the Daniel–Gragg–Kaufman–Stewart criterion, "twice is enough").
    /// Ends with `mw = M w` (the one `M` product of a step) and the
    /// reference norms `ν0`.
    ///
    /// The norm before the second pass needs no `M` product: by
    /// Pythagoras (`V`, `Y` `M`-orthonormal) it is
    /// `‖w_after‖² + ‖h₂‖²`, a sum of positive terms.
    #[allow(clippy::too_many_arguments)]
    fn orthogonalize(
        &mut self,
        locked: &Locked,
        local_from: usize,
        nv: usize,
        bb: usize,
        col0: Option<usize>,
        stats: &mut Stats,
    ) {
        self.removed.clear();
        self.removed.resize(bb, 0.0);
        // the locked part of w = OP v is small (v ⟂_M Y and Y nearly
        // invariant): the full pass alone removes it, with the DGKS test
        // as the safeguard; a first pass against all of V runs only after
        // a restart (local_from = 0), where the arrowhead couples w to it
        self.orth_pass(locked, local_from, nv, bb, col0, local_from == 0);
        let h2 = self.orth_pass(locked, 0, nv, bb, col0, true);
        self.m_times_w(bb, stats);
        let after = self.col_norms(bb);
        if after
            .iter()
            .zip(&h2)
            .any(|(a, h)| a * a < DGKS * DGKS * (a * a + h))
        {
            self.orth_pass(locked, 0, nv, bb, col0, true);
            self.m_times_w(bb, stats);
        }
        let after = self.col_norms(bb);
        self.nu0 = after
            .iter()
            .zip(&self.removed)
            .map(|(a, r)| (a * a + r).sqrt())
            .collect();
    }

    /// `M`-normalizes the `bb` columns of `w` one by one (modified
    /// Gram–Schmidt, twice, against the columns this call has already
    /// accepted, starting after `acc0` accepted ones), appending the
    /// accepted ones to `V` at `start + acc` and their `M` images to `MV`.
    /// `mw` must hold `M w`. When `col0` is given the triangular factor
    /// goes to `T[start.., col0..]`. Returns the new accepted count.
    fn normalize(&mut self, start: usize, acc0: usize, bb: usize, col0: Option<usize>) -> usize {
        if let Some(acc) = self.normalize_block(start, acc0, bb, col0) {
            return acc;
        }
        let n = self.n;
        let mut acc = acc0;
        for c in 0..bb {
            let (wc, mwc) = (c * n..(c + 1) * n, c * n..(c + 1) * n);
            for _pass in 0..2 {
                for a in 0..acc {
                    let qa = (start + a) * n..(start + a + 1) * n;
                    let r = kernels::dot(&self.mv[qa.clone()], &self.w[wc.clone()]);
                    kernels::axpy(-r, &self.v[qa.clone()], &mut self.w[wc.clone()]);
                    kernels::axpy(-r, &self.mv[qa], &mut self.mw[mwc.clone()]);
                    if let Some(c0) = col0 {
                        self.t[(start + a, c0 + c)] += r;
                    }
                }
            }
            let nu2 = kernels::dot(&self.w[wc.clone()], &self.mw[mwc.clone()]);
            let nu = nu2.max(0.0).sqrt();
            if nu > DEFLATION * self.nu0[c] && nu > 0.0 {
                let dst = (start + acc) * n..(start + acc + 1) * n;
                for (d, s) in self.v[dst.clone()].iter_mut().zip(&self.w[wc.clone()]) {
                    *d = s / nu;
                }
                for (d, s) in self.mv[dst].iter_mut().zip(&self.mw[mwc.clone()]) {
                    *d = s / nu;
                }
                if let Some(c0) = col0 {
                    self.t[(start + acc, c0 + c)] = nu;
                }
                acc += 1;
            }
        }
        acc
    }

    /// The fast path of [`normalize`](Self::normalize) for a block with
    /// no (near-)dependent column: Cholesky–QR twice in the `M` inner
    /// product, `G = Wᵀ M W = R₁ᵀ R₁`, `Q₁ = W R₁⁻¹`, then the same for
    /// `Q₁` (`R₂`), so `W = Q R` with `R = R₂ R₁` upper triangular (the
    /// factor MGS would give) and `M Q = (M W) R⁻¹`. `G` comes with the
    /// `M` product when current (else one pass), then three passes over
    /// the `n × bb` block instead of the `O(bb²)` level-1 passes of MGS.
    ///
    /// Taken only when every column keeps at least `CHOLQR_MIN` of its
    /// norm against the preceding ones (`R₁[c,c] ≥ CHOLQR_MIN ‖w_c‖_M`:
    /// `κ(W)` moderate, so one Cholesky–QR already orthogonalizes to
    /// `ε κ²` and the second to `ε`) and none is deflated
    /// (`R₁[c,c] > DEFLATION · ν0_c`); otherwise `None`, and the caller
    /// runs MGS with the deflation test on the untouched `w`, `mw`.
    fn normalize_block(
        &mut self,
        start: usize,
        acc0: usize,
        bb: usize,
        col0: Option<usize>,
    ) -> Option<usize> {
        let n = self.n;
        let par = par_for(n);
        let s = start + acc0;
        let gram = |x: &[f64], mx: &[f64]| {
            let mut g = Mat::<f64>::zeros(bb, bb);
            kernels::inner(view(x, n, bb), view(mx, n, bb), g.as_mut(), par);
            g
        };
        let g = match self.gram.take() {
            Some(g) => g,
            None => gram(&self.w, &self.mw),
        };
        let r1 = chol_upper(&g)?;
        for c in 0..bb {
            if !(r1[(c, c)] >= CHOLQR_MIN * g[(c, c)].max(0.0).sqrt()
                && r1[(c, c)] > DEFLATION * self.nu0[c])
            {
                return None;
            }
        }
        let r1i = upper_inverse(&r1);
        // G₂ = Q₁ᵀ M Q₁ chunk by chunk, Q₁ = W R₁⁻¹ never stored; w, mw
        // stay intact, so MGS can still take over
        let g2 = kernels::transformed_gram(
            view(&self.w, n, bb),
            view(&self.mw, n, bb),
            r1i.as_ref(),
            par,
        );
        let r2 = chol_upper(&g2)?;
        // Q = W R⁻¹, R⁻¹ = R₁⁻¹ R₂⁻¹: one pass writing V and M V
        let ri = &r1i * upper_inverse(&r2);
        let (vs, ve) = (s * n, (s + bb) * n);
        kernels::combine(
            view(&self.w, n, bb),
            ri.as_ref(),
            view_mut(&mut self.v[vs..ve], n, bb),
            par,
        );
        kernels::combine(
            view(&self.mw, n, bb),
            ri.as_ref(),
            view_mut(&mut self.mv[vs..ve], n, bb),
            par,
        );
        if let Some(c0) = col0 {
            let r = &r2 * &r1;
            for c in 0..bb {
                for a in 0..c {
                    self.t[(s + a, c0 + c)] += r[(a, c)];
                }
                self.t[(s + c, c0 + c)] = r[(c, c)];
            }
        }
        Some(acc0 + bb)
    }

    /// `‖w_c‖_M` of the first `bb` columns (needs `mw = M w`): from the
    /// Gram matrix of the `M` product when it is current.
    fn col_norms(&self, bb: usize) -> Vec<f64> {
        let n = self.n;
        if let Some(g) = &self.gram {
            return (0..bb).map(|c| g[(c, c)].max(0.0).sqrt()).collect();
        }
        (0..bb)
            .map(|c| {
                let r = c * n..(c + 1) * n;
                kernels::dot(&self.w[r.clone()], &self.mw[r])
                    .max(0.0)
                    .sqrt()
            })
            .collect()
    }

    /// Fills the block at `start + acc0 ..` up to `b` columns with fresh
    /// random vectors `OP r`, orthogonalized against `Y` and `V[0..start+acc0)`
    /// and normalized (no coupling in `T`). Returns the accepted count.
    #[allow(clippy::too_many_arguments)]
    fn top_up(
        &mut self,
        op: &mut ShiftInvert,
        locked: &Locked,
        start: usize,
        acc0: usize,
        rng: &mut SplitMix64,
        stats: &mut Stats,
    ) -> usize {
        let n = self.n;
        let k = self.b - acc0;
        if k == 0 {
            return acc0;
        }
        rng.fill(&mut self.w[..n * k]);
        self.m_times_w(k, stats);
        self.w[..n * k].copy_from_slice(&self.mw[..n * k]);
        let t = Instant::now();
        op.solve_block(&mut self.w, n, k);
        stats.solve_seconds += t.elapsed().as_secs_f64();
        stats.solve_columns += k;
        stats.block_solves += 1;
        let t = Instant::now();
        let nv = start + acc0;
        self.orthogonalize(locked, 0, nv, k, None, stats);
        let acc = self.normalize(start, acc0, k, None);
        stats.orth_seconds += t.elapsed().as_secs_f64();
        acc
    }

    /// One block step: `W = OP V[j0..j1)` (the operator input
    /// `M V[j0..j1)` is `MV[j0..j1)`), orthogonalized against `Y` and
    /// `V[0..j1)` ([`orthogonalize`](Self::orthogonalize): the first pass
    /// only against the blocks `V[local_from..j1)` the recurrence couples
    /// `W` to — the previous and current block; after a thick restart,
    /// all of `V`, the arrowhead), normalized and appended at `j1`.
    /// Returns the number of columns appended (0 = exhausted).
    #[allow(clippy::too_many_arguments)]
    fn expand(
        &mut self,
        op: &mut ShiftInvert,
        locked: &Locked,
        j0: usize,
        j1: usize,
        local_from: usize,
        rng: &mut SplitMix64,
        stats: &mut Stats,
    ) -> usize {
        let n = self.n;
        let bb = j1 - j0;
        self.w[..n * bb].copy_from_slice(&self.mv[j0 * n..j1 * n]);
        let t = Instant::now();
        op.solve_block(&mut self.w, n, bb);
        stats.solve_seconds += t.elapsed().as_secs_f64();
        stats.solve_columns += bb;
        stats.block_solves += 1;
        let t = Instant::now();
        self.orthogonalize(locked, local_from, j1, bb, Some(j0), stats);
        let acc = self.normalize(j1, 0, bb, Some(j0));
        stats.orth_seconds += t.elapsed().as_secs_f64();
        if acc < self.b {
            self.top_up(op, locked, j1, acc, rng, stats)
        } else {
            acc
        }
    }
}

/// The large buffers of [`run`] (basis `V`, `M V`, restart scratch), kept
/// across the runs of one solve: every fresh allocation of these
/// `n × basis` arrays costs page faults and zeroing on first touch.
#[derive(Default)]
pub(crate) struct Buffers {
    v: Vec<f64>,
    mv: Vec<f64>,
}

/// Runs block thick-restart Lanczos at the shift of `op` until `want` more
/// eigenpairs with the largest `θ > 0` (the eigenvalues just above σ) are
/// locked, or the space is exhausted.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run(
    op: &mut ShiftInvert,
    M: &dyn Operand,
    locked: &mut Locked,
    want: usize,
    cfg: &LanczosConfig,
    rng: &mut SplitMix64,
    stats: &mut Stats,
    sink: &Sink,
    bufs: &mut Buffers,
) -> Result<SliceOutcome> {
    let n = M.matrix().nrows();
    let b = cfg.block.max(1);
    let m = cfg.basis.max(want + 2 * b).max(3 * b);
    let cap = m + 2 * b;
    for (buf, len) in [(&mut bufs.v, n * cap), (&mut bufs.mv, n * cap)] {
        if buf.len() < len {
            // a fresh zeroed allocation (pages mapped on first touch: the
            // unused tail of the capacity costs no memory), not a resize
            // that writes every value
            *buf = vec![0.0; len];
        }
    }
    let mut work = Work {
        n,
        b,
        M,
        v: &mut bufs.v[..n * cap],
        mv: &mut bufs.mv[..n * cap],
        t: Mat::zeros(cap, cap),
        w: vec![0.0; n * b],
        mw: vec![0.0; n * b],
        scratch: Vec::new(),
        removed: Vec::new(),
        nu0: Vec::new(),
        gram: None,
    };
    // the locked vectors of this run are appended to `locked`: room for
    // all of them now, not a reallocation (and copy of every earlier
    // locked vector) each time some converge
    locked.vecs.reserve(n * want);
    locked.mvecs.reserve(n * want);
    let par = par_for(n);
    let mut converged = 0;
    let mut nt = 0;
    let mut cols = work.top_up(op, locked, 0, 0, rng, stats);
    let mut exhausted = cols == 0;
    let mut restarts_here = 0;
    let mut far_pending = cfg.far_check;
    let mut local_from = 0;
    loop {
        while nt < m && !exhausted {
            let (j0, j1) = (nt, cols);
            let added = work.expand(op, locked, j0, j1, local_from, rng, stats);
            local_from = j0;
            nt = j1;
            cols = j1 + added;
            exhausted = added == 0;
            // shift placement, as soon as the basis holds `far_at` vectors
            // (Ritz values bound the eigenvalues from above, θ̃_k ≤ θ_k, so
            // λ̃ ≥ λ_k for k = min(want, nt): the driver turns it into a
            // Sturm-proven bound of λ_want), or when the space is spanned
            // before that (a model smaller than far_at: without this a
            // σ at the zero modes' rounding level would stay, and the
            // flexible Ritz pairs of the exhausted space drown in the
            // rounding of the amplified zero modes)
            if far_pending && nt > 0 && (nt >= cfg.far_at.min(want + b) || exhausted) {
                far_pending = false;
                let tm = Mat::from_fn(nt, nt, |i, j| work.t[(i, j)]);
                let (theta, _) = sym_eig(&tm);
                // the want-th largest θ; a θ ≤ 0 there is rounding from
                // amplified zero modes (σ at their rounding level): then
                // the smallest positive one above it
                let th = theta[nt.saturating_sub(want)..]
                    .iter()
                    .copied()
                    .find(|&t| t > 0.0)
                    .unwrap_or(0.0);
                if th > 0.0 && op.sigma() < 0.0 {
                    let est = op.eigenvalue(th);
                    let dist = -op.sigma();
                    if est > 0.0 && (dist > est || dist < NEAR_SHIFT * est) {
                        return Ok(SliceOutcome {
                            reshift: Some(est),
                            ..Default::default()
                        });
                    }
                }
            }
        }
        // Rayleigh–Ritz on T[0..nt, 0..nt]
        let tm = Mat::from_fn(nt, nt, |i, j| work.t[(i, j)]);
        let (theta, u) = sym_eig(&tm);
        let bl = cols - nt;
        // residual of each Ritz pair: ‖C s‖ with C = T[nt..cols, 0..nt]
        let resid: Vec<f64> = (0..nt)
            .map(|i| {
                (0..bl)
                    .map(|r| {
                        let s: f64 = (0..nt).map(|k| work.t[(nt + r, k)] * u[(k, i)]).sum();
                        s * s
                    })
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let order: Vec<usize> = (0..nt).rev().collect(); // θ descending
        let t_rem = want - converged;
        // ‖OP y − θy‖_M ≤ tol·θ bounds the error of λ relative to |λ − σ|;
        // relative to |λ| it needs the factor |λ|/|λ − σ| (λ ≪ |σ|)
        let sigma = op.sigma();
        let bound = |i: usize| {
            let th = theta[i].abs().max(f64::MIN_POSITIVE);
            let lam = sigma + 1.0 / theta[i];
            cfg.tol * th * (lam.abs().max(cfg.floor) * th).min(1.0)
        };
        if exhausted && locked.len() + nt < cfg.rank_bound {
            // no new direction although fewer vectors than the finite
            // spectrum are spanned: a genuinely invariant space (then its
            // Ritz pairs have small *explicit* residuals) or a numerical
            // collapse (then they do not, and nothing is locked)
            let cand: Vec<usize> = order
                .iter()
                .copied()
                .take(t_rem.min(nt))
                .filter(|&i| theta[i] > 0.0)
                .collect();
            let ok = cfg.accept_invariant
                && !cand.is_empty()
                && explicit_residuals(op, M, work.v, nt, &u, &cand, &theta, stats)
                    .iter()
                    .zip(&cand)
                    .all(|(&r, &i)| r <= bound(i));
            if !ok {
                tracing::debug!(
                    "Lanczos σ = {:.4e}: no new direction after {} vectors (rank bound {}): breakdown",
                    op.sigma(),
                    locked.len() + nt,
                    cfg.rank_bound
                );
                return Ok(SliceOutcome {
                    breakdown: Some(locked.len() + nt),
                    ..Default::default()
                });
            }
        }
        let mut lock = Vec::new();
        for &i in order.iter().take(t_rem.min(nt)) {
            if theta[i] > 0.0 && (exhausted || resid[i] <= bound(i)) {
                lock.push(i);
            }
        }
        let max_res = order
            .iter()
            .take(t_rem.min(nt))
            .map(|&i| resid[i] / bound(i) * cfg.tol)
            .fold(0.0f64, f64::max);
        tracing::debug!(
            "Lanczos σ = {:.4e}: basis {nt}, locked {} + {} of {want}, worst wanted residual {max_res:.2e}",
            op.sigma(),
            converged,
            lock.len()
        );
        sink.emit(&ModalEvent::Iteration {
            sigma: op.sigma(),
            basis: nt,
            converged: converged + lock.len(),
            wanted: want,
            locked_total: locked.len() + lock.len(),
            worst_residual: max_res,
        });
        if !lock.is_empty() {
            let t = Instant::now();
            let s = Mat::from_fn(nt, lock.len(), |k, c| u[(k, lock[c])]);
            let old = locked.len();
            // fresh memory: its first touch on all threads
            kernels::par_grow(&mut locked.vecs, n * (old + lock.len()));
            kernels::par_grow(&mut locked.mvecs, n * (old + lock.len()));
            kernels::combine(
                view(work.v, n, nt),
                s.as_ref(),
                view_mut(&mut locked.vecs[n * old..], n, lock.len()),
                par,
            );
            kernels::combine(
                view(work.mv, n, nt),
                s.as_ref(),
                view_mut(&mut locked.mvecs[n * old..], n, lock.len()),
                par,
            );
            for &i in &lock {
                locked.lambda.push(op.eigenvalue(theta[i]));
                locked.zero_level.push(0.0);
            }
            stats.orth_seconds += t.elapsed().as_secs_f64();
            converged += lock.len();
        }
        if converged >= want || exhausted {
            return Ok(SliceOutcome {
                exhausted,
                ..Default::default()
            });
        }
        restarts_here += 1;
        stats.restarts += 1;
        if restarts_here > cfg.max_restarts {
            return Err(ModalError::NoConvergence {
                converged,
                wanted: want,
                restarts: restarts_here - 1,
                sigma: op.sigma(),
            });
        }
        // thick restart: keep the best unconverged Ritz vectors
        let t_rem = want - converged;
        let keep_idx: Vec<usize> = order
            .iter()
            .copied()
            .filter(|i| !lock.contains(i))
            .collect();
        let p = keep_idx
            .len()
            .min((t_rem + b).max(m / 2))
            .min(m.saturating_sub(bl + b).max(1));
        let keep = &keep_idx[..p];
        let t = Instant::now();
        let s = Mat::from_fn(nt, p, |k, c| u[(k, keep[c])]);
        // V ← [V S, V_last] and the same for MV (MV S = M (V S))
        for basis in [&mut work.v, &mut work.mv] {
            kernels::combine_in_place(view_mut(basis, n, nt), s.as_ref(), par);
            basis.copy_within(nt * n..cols * n, p * n);
        }
        // coupling of the last block to the kept vectors: C S
        let cs = Mat::from_fn(bl, p, |r, c| {
            (0..nt)
                .map(|k| work.t[(nt + r, k)] * s[(k, c)])
                .sum::<f64>()
        });
        work.t.fill(0.0);
        for (c, &i) in keep.iter().enumerate() {
            work.t[(c, c)] = theta[i];
            for r in 0..bl {
                work.t[(p + r, c)] = cs[(r, c)];
            }
        }
        stats.orth_seconds += t.elapsed().as_secs_f64();
        nt = p;
        cols = p + bl;
        local_from = 0; // the arrowhead couples the next block to all kept vectors
    }
}

/// `‖OP y − θ y‖_M` of the Ritz pairs `(θ_i, V u_i)`, `i ∈ idx`, computed
/// explicitly (one block solve), for the rare case where the recurrence's
/// own residual (the coupling block) is not available.
#[allow(clippy::too_many_arguments)]
fn explicit_residuals(
    op: &mut ShiftInvert,
    M: &dyn Operand,
    v: &[f64],
    nt: usize,
    u: &Mat<f64>,
    idx: &[usize],
    theta: &[f64],
    stats: &mut Stats,
) -> Vec<f64> {
    let n = M.matrix().nrows();
    let k = idx.len();
    let par = par_for(n);
    let s = Mat::from_fn(nt, k, |r, c| u[(r, idx[c])]);
    let mut y = vec![0.0; n * k];
    kernels::combine(view(v, n, nt), s.as_ref(), view_mut(&mut y, n, k), par);
    let mut w = vec![0.0; n * k];
    let mut scratch = Vec::new();
    kernels::sym_matmat(M, &y, &mut w, k, &mut scratch);
    stats.matvec_columns += k;
    op.solve_block(&mut w, n, k);
    stats.solve_columns += k;
    stats.block_solves += 1;
    for (c, &i) in idx.iter().enumerate() {
        kernels::axpy(
            -theta[i],
            &y[c * n..(c + 1) * n],
            &mut w[c * n..(c + 1) * n],
        );
    }
    let mut mw = vec![0.0; n * k];
    kernels::sym_matmat(M, &w, &mut mw, k, &mut scratch);
    stats.matvec_columns += k;
    (0..k)
        .map(|c| {
            kernels::dot(&w[c * n..(c + 1) * n], &mw[c * n..(c + 1) * n])
                .max(0.0)
                .sqrt()
        })
        .collect()
}
