//! The fused sparse kernels of the time loop.
//!
//! `M`, `D`, `K` are put on one (union) pattern once, so that one pass over
//! the index arrays evaluates
//!
//! $$ y = -\big[K (x + c_1 v + c_2 a) + D (v + c_3 a) + M (c_4 a)\big] $$
//!
//! for a block of load cases: the index arrays are read once per step for
//! all cases, the operands are formed on the fly (no predictor vectors are
//! stored), and every `y_j` is a dot product of column `j` (symmetric
//! storage, both triangles) so columns run in parallel without write
//! conflicts. Each entry is computed by the same code in the same order
//! whatever the thread count, so sequential and parallel runs agree bit for
//! bit; reductions use fixed chunks summed in chunk order for the same
//! reason.
use dashpot_core::sparse::{self, SparseMat};
use rayon::prelude::*;

/// Columns per parallel task.
pub(crate) const CHUNK: usize = 2048;

/// `M`, `D`, `K` on one pattern (CSC, both triangles).
#[derive(Clone, Debug)]
pub(crate) struct FusedOperator {
    pub n: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub m: Vec<f64>,
    /// `None` when `D = 0`.
    pub d: Option<Vec<f64>>,
    pub k: Vec<f64>,
    /// The union pattern as a matrix (values irrelevant), for factorization.
    pub pattern: SparseMat,
}

/// Scatters `a` into the value array of `pattern` (whose pattern contains
/// `a`'s).
fn scatter(pattern: &SparseMat, a: &SparseMat) -> Vec<f64> {
    let cp = pattern.symbolic().col_ptr();
    let ri = pattern.symbolic().row_idx();
    let mut out = vec![0.0; ri.len()];
    for (i, j, v) in sparse::entries(a) {
        let rows = &ri[cp[j]..cp[j + 1]];
        let p = rows
            .binary_search(&i)
            .expect("union pattern contains every entry");
        out[cp[j] + p] += v;
    }
    out
}

impl FusedOperator {
    pub fn new(M: &SparseMat, D: &SparseMat, K: &SparseMat) -> FusedOperator {
        let n = M.nrows();
        let d_zero = D.val().iter().all(|v| *v == 0.0);
        let pattern = if sparse::same_pattern(M, K) && (d_zero || sparse::same_pattern(M, D)) {
            M.clone()
        } else {
            // union pattern: sum with unit weights, then scatter each
            let mut terms: Vec<(f64, &SparseMat)> = vec![(1.0, M), (1.0, K)];
            if !d_zero {
                terms.push((1.0, D));
            }
            let u = sparse::linear_combination(&terms);
            // keep the diagonal (the factorization needs it)
            let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
            for (i, j, _) in sparse::entries(&u) {
                cols[j].push(i);
            }
            sparse::Pattern::from_columns(cols).zeros()
        };
        let m = scatter(&pattern, M);
        let k = scatter(&pattern, K);
        let d = (!d_zero).then(|| scatter(&pattern, D));
        FusedOperator {
            n,
            col_ptr: pattern.symbolic().col_ptr().to_vec(),
            row_idx: pattern.symbolic().row_idx().to_vec(),
            m,
            d,
            k,
            pattern,
        }
    }

    /// `a M + b D + c K` on the union pattern.
    pub fn combine(&self, a: f64, b: f64, c: f64) -> SparseMat {
        let vals: Vec<f64> = (0..self.k.len())
            .map(|p| a * self.m[p] + c * self.k[p] + self.d.as_ref().map_or(0.0, |d| b * d[p]))
            .collect();
        SparseMat::new(self.pattern.symbolic().to_owned().expect("pattern"), vals)
    }

    /// The diagonal of `M`.
    pub fn mass_diagonal(&self) -> Vec<f64> {
        (0..self.n)
            .map(|j| {
                let (s, e) = (self.col_ptr[j], self.col_ptr[j + 1]);
                let p = self.row_idx[s..e]
                    .binary_search(&j)
                    .expect("diagonal stored");
                self.m[s + p]
            })
            .collect()
    }

    /// True if `M` has no off-diagonal non-zero.
    pub fn mass_is_diagonal(&self) -> Option<usize> {
        for j in 0..self.n {
            for p in self.col_ptr[j]..self.col_ptr[j + 1] {
                if self.row_idx[p] != j && self.m[p] != 0.0 {
                    return Some(j);
                }
            }
        }
        None
    }

    /// Stored entries of the union pattern.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// `out = -[K(x + c1 v + c2 a) + D(v + c3 a) + M(c4 a)]` for `cases`
    /// column-major blocks of length `n`.
    #[allow(clippy::too_many_arguments)]
    pub fn step_residual(
        &self,
        x: &[f64],
        v: &[f64],
        a: &[f64],
        c: [f64; 4],
        cases: usize,
        out: &mut [f64],
        parallel: bool,
    ) {
        let n = self.n;
        let [c1, c2, c3, c4] = c;
        let col = |j: usize, out: &mut dyn FnMut(usize, f64)| {
            let (s, e) = (self.col_ptr[j], self.col_ptr[j + 1]);
            let rows = &self.row_idx[s..e];
            let kv = &self.k[s..e];
            let mv = &self.m[s..e];
            for case in 0..cases {
                let off = case * n;
                let (xc, vc, ac) = (&x[off..off + n], &v[off..off + n], &a[off..off + n]);
                let mut acc = 0.0;
                match &self.d {
                    Some(d) => {
                        let dv = &d[s..e];
                        if c4 != 0.0 {
                            for (q, &i) in rows.iter().enumerate() {
                                let (xi, vi, ai) = (xc[i], vc[i], ac[i]);
                                acc += kv[q] * (xi + c1 * vi + c2 * ai)
                                    + dv[q] * (vi + c3 * ai)
                                    + mv[q] * (c4 * ai);
                            }
                        } else {
                            for (q, &i) in rows.iter().enumerate() {
                                let (xi, vi, ai) = (xc[i], vc[i], ac[i]);
                                acc += kv[q] * (xi + c1 * vi + c2 * ai) + dv[q] * (vi + c3 * ai);
                            }
                        }
                    }
                    None => {
                        if c4 != 0.0 {
                            for (q, &i) in rows.iter().enumerate() {
                                let (xi, vi, ai) = (xc[i], vc[i], ac[i]);
                                acc += kv[q] * (xi + c1 * vi + c2 * ai) + mv[q] * (c4 * ai);
                            }
                        } else {
                            for (q, &i) in rows.iter().enumerate() {
                                acc += kv[q] * (xc[i] + c1 * vc[i] + c2 * ac[i]);
                            }
                        }
                    }
                }
                out(off + j, -acc);
            }
        };
        if parallel && n >= 2 * CHUNK {
            let ptr = SyncPtr(out.as_mut_ptr());
            let len = out.len();
            (0..n.div_ceil(CHUNK)).into_par_iter().for_each(|chunk| {
                let ptr = &ptr;
                let mut write = |idx: usize, val: f64| {
                    assert!(idx < len);
                    // SAFETY: index `case*n + j` is written only by the task
                    // owning column j, and idx < len was checked.
                    unsafe { *ptr.0.add(idx) = val };
                };
                for j in chunk * CHUNK..((chunk + 1) * CHUNK).min(n) {
                    col(j, &mut write);
                }
            });
        } else {
            let mut write = |idx: usize, val: f64| out[idx] = val;
            for j in 0..n {
                col(j, &mut write);
            }
        }
    }

    /// Per case: `[vᵀ M v, xᵀ K x, wᵀ D w]` (the kinetic and strain energies
    /// times two, and the dissipation rate at the mid-step velocity `w`).
    /// `partials` is caller-owned scratch of length
    /// `3 · cases · ⌈n / CHUNK⌉`; the sums are taken in chunk order, so the
    /// result does not depend on the thread count.
    #[allow(clippy::too_many_arguments)]
    pub fn quadratic_forms(
        &self,
        x: &[f64],
        v: &[f64],
        w: &[f64],
        cases: usize,
        partials: &mut [f64],
        out: &mut [[f64; 3]],
        parallel: bool,
    ) {
        let n = self.n;
        let nchunks = n.div_ceil(CHUNK).max(1);
        debug_assert_eq!(partials.len(), 3 * cases * nchunks);
        let chunk_sum = |chunk: usize, p: &mut [f64]| {
            p.iter_mut().for_each(|z| *z = 0.0);
            for j in chunk * CHUNK..((chunk + 1) * CHUNK).min(n) {
                let (s, e) = (self.col_ptr[j], self.col_ptr[j + 1]);
                let rows = &self.row_idx[s..e];
                for case in 0..cases {
                    let off = case * n;
                    let (xc, vc, wc) = (&x[off..off + n], &v[off..off + n], &w[off..off + n]);
                    let (mut mm, mut kk, mut dd) = (0.0, 0.0, 0.0);
                    for (q, &i) in rows.iter().enumerate() {
                        mm += self.m[s + q] * vc[i];
                        kk += self.k[s + q] * xc[i];
                    }
                    if let Some(d) = &self.d {
                        for (q, &i) in rows.iter().enumerate() {
                            dd += d[s + q] * wc[i];
                        }
                    }
                    p[3 * case] += vc[j] * mm;
                    p[3 * case + 1] += xc[j] * kk;
                    p[3 * case + 2] += wc[j] * dd;
                }
            }
        };
        let width = 3 * cases;
        if parallel && n >= 2 * CHUNK {
            partials
                .par_chunks_mut(width)
                .enumerate()
                .for_each(|(chunk, p)| chunk_sum(chunk, p));
        } else {
            for (chunk, p) in partials.chunks_mut(width).enumerate() {
                chunk_sum(chunk, p);
            }
        }
        for (case, o) in out.iter_mut().enumerate().take(cases) {
            *o = [0.0; 3];
            for p in partials.chunks(width) {
                for r in 0..3 {
                    o[r] += p[3 * case + r];
                }
            }
        }
    }
}

/// Coefficients of the algorithmic-dissipation pass
/// ([`FusedOperator::numerical_forms`]).
#[derive(Copy, Clone, Debug)]
pub(crate) struct NumericalCoeffs {
    pub h: f64,
    /// `1 − α_m − γ` (weight of `w̄ᵀ M Δa`).
    pub c_m: f64,
    /// `½ − α_f` (weight of `w̄ᵀ K Δx`, `w̄ᵀ D Δv`).
    pub c_f: f64,
    /// `β − γ/2` (in `Δx = h v̄ + h² (β − γ/2) Δa`).
    pub b2: f64,
    /// `1 − γ` (in `Δv = h (a_{n+1} − (1 − γ) Δa)`).
    pub one_minus_gamma: f64,
    /// 1 for the explicit scheme, whose damping force is taken at the
    /// predicted velocity `v_{n+1} − (h/2) a_{n+1}`; 0 otherwise.
    pub cd: f64,
}

impl FusedOperator {
    /// Per case, the matrix part of the algorithmic energy of one step
    /// (see [`crate::integrator`]):
    ///
    /// $$ \sum_j \bar v_j \big[c_m (M\Delta a)_j + c_f (K\Delta x)_j + (D\Delta v')_j\big]
    ///    - h b_2 \langle x\rangle_j (K\Delta a)_j, $$
    ///
    /// with `Δa = a − a_old`, `Δx = h v̄ + h² b_2 Δa`, `⟨x⟩ = x − Δx/2`,
    /// `Δv = h(a − (1−γ)Δa)`, `Δv' = c_f Δv − cd (h/2) a`, all formed on
    /// the fly from the stored `x`, `v̄`, `a` and `a_old`. Same
    /// chunk-ordered reduction as [`Self::quadratic_forms`]; `partials`
    /// has length `cases · ⌈n / CHUNK⌉`.
    #[allow(clippy::too_many_arguments)]
    pub fn numerical_forms(
        &self,
        x: &[f64],
        w: &[f64],
        a: &[f64],
        a_old: &[f64],
        c: NumericalCoeffs,
        cases: usize,
        partials: &mut [f64],
        out: &mut [f64],
        parallel: bool,
    ) {
        let n = self.n;
        let NumericalCoeffs {
            h,
            c_m,
            c_f,
            b2,
            one_minus_gamma,
            cd,
        } = c;
        let chunk_sum = |chunk: usize, p: &mut [f64]| {
            p.iter_mut().for_each(|z| *z = 0.0);
            for j in chunk * CHUNK..((chunk + 1) * CHUNK).min(n) {
                let (s, e) = (self.col_ptr[j], self.col_ptr[j + 1]);
                let rows = &self.row_idx[s..e];
                for (case, pc) in p.iter_mut().enumerate().take(cases) {
                    let off = case * n;
                    let (xc, wc, ac, oc) = (
                        &x[off..off + n],
                        &w[off..off + n],
                        &a[off..off + n],
                        &a_old[off..off + n],
                    );
                    let (mut acc_a, mut acc_b) = (0.0, 0.0);
                    for (q, &i) in rows.iter().enumerate() {
                        let da = ac[i] - oc[i];
                        let dx = h * wc[i] + h * h * b2 * da;
                        let kq = self.k[s + q];
                        acc_a += c_m * self.m[s + q] * da + c_f * kq * dx;
                        acc_b += kq * da;
                    }
                    if let Some(d) = &self.d {
                        for (q, &i) in rows.iter().enumerate() {
                            let da = ac[i] - oc[i];
                            let dv = h * (ac[i] - one_minus_gamma * da);
                            acc_a += d[s + q] * (c_f * dv - cd * 0.5 * h * ac[i]);
                        }
                    }
                    let da = ac[j] - oc[j];
                    let xm = xc[j] - 0.5 * (h * wc[j] + h * h * b2 * da);
                    *pc += wc[j] * acc_a - h * b2 * xm * acc_b;
                }
            }
        };
        if parallel && n >= 2 * CHUNK {
            partials
                .par_chunks_mut(cases)
                .enumerate()
                .for_each(|(chunk, p)| chunk_sum(chunk, p));
        } else {
            for (chunk, p) in partials.chunks_mut(cases).enumerate() {
                chunk_sum(chunk, p);
            }
        }
        for (case, o) in out.iter_mut().enumerate().take(cases) {
            *o = partials.chunks(cases).map(|p| p[case]).sum();
        }
    }
}

struct SyncPtr(*mut f64);
// SAFETY: used only for disjoint writes (see `step_residual`).
unsafe impl Sync for SyncPtr {}
unsafe impl Send for SyncPtr {}

/// `y = Aᵀ x` restricted to a small output map, `O(nnz)`: the rows of the
/// output matrix stored as columns of its transpose.
#[derive(Clone, Debug)]
pub(crate) struct RowMap {
    pub col_ptr: Vec<usize>,
    pub idx: Vec<usize>,
    pub val: Vec<f64>,
}

impl RowMap {
    /// From an `m × n` CSC matrix.
    pub fn from_matrix(h: &SparseMat) -> RowMap {
        let t = sparse::transpose(h);
        RowMap {
            col_ptr: t.symbolic().col_ptr().to_vec(),
            idx: t.symbolic().row_idx().to_vec(),
            val: t.val().to_vec(),
        }
    }

    /// `y_r += Σ_k val · x[idx]` over row `r`.
    pub fn apply_add(&self, x: &[f64], y: &mut [f64]) {
        for (r, yr) in y.iter_mut().enumerate() {
            let (s, e) = (self.col_ptr[r], self.col_ptr[r + 1]);
            *yr += self.idx[s..e]
                .iter()
                .zip(&self.val[s..e])
                .map(|(&i, &v)| v * x[i])
                .sum::<f64>();
        }
    }
}
