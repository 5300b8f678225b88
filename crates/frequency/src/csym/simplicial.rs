//! The **simplicial up-looking** kernel of the complex-symmetric LDLᵀ
//! (T. A. Davis' LDL, ACM TOMS 31, 2005): row `k` of `L` is the solution
//! of `L₁₁ D₁₁ l = a₁₂` on the reach of column `k` in the elimination
//! tree, `d_k = a_kk − lᵀD l`. Same ordering, guard and results (to
//! rounding) as the supernodal [`super::CsymLdlt`], which replaced it on
//! the FRF path; kept as the independent reference of the tests.
use std::sync::Arc;

use dashpot_core::factor::SymbolicFactor;
use dashpot_core::sparse::Pattern;
use faer::c64;

use super::TinyPivot;
use crate::error::Result;

const NONE: usize = usize::MAX;

/// The pattern-only part: AMD permutation, permuted upper triangle (with
/// a map back into the values of the original pattern), elimination tree
/// and column counts of `L`.
#[derive(Debug)]
pub struct SimplicialSymbolic {
    n: usize,
    /// `perm[k]`: original index of pivot `k`.
    perm: Vec<usize>,
    /// Upper triangle of `QPQᵀ` by columns: `up_ptr`, row indices, and for
    /// each entry its position in the original pattern's value array.
    up_ptr: Vec<usize>,
    up_row: Vec<usize>,
    up_src: Vec<usize>,
    /// Full column `k` of `QPQᵀ` (positions in the original values), for
    /// the pivot guard's column norms.
    col_src: Vec<usize>,
    col_ptr: Vec<usize>,
    parent: Vec<usize>,
    /// Column pointers of `L` (strictly lower part).
    l_ptr: Vec<usize>,
}

impl SimplicialSymbolic {
    /// AMD ordering (via [`SymbolicFactor::analyze`]) and the elimination
    /// structure of a symmetric pattern (both triangles stored).
    ///
    /// # Errors
    /// The ordering failing (core error).
    pub fn new(pattern: &Pattern) -> Result<Arc<SimplicialSymbolic>> {
        let n = pattern.n();
        let a = pattern.with_values(vec![1.0; pattern.nnz()]);
        let (perm, inv) = SymbolicFactor::analyze(&a)?.permutations();
        let sym = pattern.symbolic();
        // column k of QPQᵀ is column perm[k] of P with rows renumbered
        let mut up_ptr = Vec::with_capacity(n + 1);
        let mut col_ptr = Vec::with_capacity(n + 1);
        let (mut up_row, mut up_src, mut col_src) = (Vec::new(), Vec::new(), Vec::new());
        up_ptr.push(0);
        col_ptr.push(0);
        for (k, &j) in perm.iter().enumerate() {
            let start = sym.col_ptr()[j];
            for (off, &i) in sym.row_idx_of_col_raw(j).iter().enumerate() {
                let pi = inv[i];
                col_src.push(start + off);
                if pi <= k {
                    up_row.push(pi);
                    up_src.push(start + off);
                }
            }
            up_ptr.push(up_row.len());
            col_ptr.push(col_src.len());
        }
        // elimination tree and column counts (LDL's ldl_symbolic)
        let mut parent = vec![NONE; n];
        let mut flag = vec![NONE; n];
        let mut lnz = vec![0usize; n];
        for k in 0..n {
            flag[k] = k;
            for &row in &up_row[up_ptr[k]..up_ptr[k + 1]] {
                let mut i = row;
                while i < k && flag[i] != k {
                    if parent[i] == NONE {
                        parent[i] = k;
                    }
                    lnz[i] += 1;
                    flag[i] = k;
                    i = parent[i];
                }
            }
        }
        let mut l_ptr = Vec::with_capacity(n + 1);
        l_ptr.push(0);
        for k in 0..n {
            l_ptr.push(l_ptr[k] + lnz[k]);
        }
        Ok(Arc::new(SimplicialSymbolic {
            n,
            perm,
            up_ptr,
            up_row,
            up_src,
            col_src,
            col_ptr,
            parent,
            l_ptr,
        }))
    }

    /// Entries of `L` below the diagonal (the diagonal `D` not counted).
    pub fn nnz_l(&self) -> usize {
        self.l_ptr[self.n]
    }
}

/// The numeric factorization with its workspace (one per thread; reused
/// for every frequency without allocation).
#[derive(Debug)]
pub struct SimplicialLdlt {
    sym: Arc<SimplicialSymbolic>,
    l_row: Vec<usize>,
    l_val: Vec<c64>,
    d: Vec<c64>,
    y: Vec<c64>,
    pattern: Vec<usize>,
    flag: Vec<usize>,
    lnz: Vec<usize>,
    work: Vec<c64>,
}

impl SimplicialLdlt {
    /// Allocates the factor and workspace for `sym`.
    pub fn new(sym: &Arc<SimplicialSymbolic>) -> SimplicialLdlt {
        let (n, nnz) = (sym.n, sym.nnz_l());
        let z = c64::new(0.0, 0.0);
        SimplicialLdlt {
            sym: Arc::clone(sym),
            l_row: vec![0; nnz],
            l_val: vec![z; nnz],
            d: vec![z; n],
            y: vec![z; n],
            pattern: vec![0; n],
            flag: vec![NONE; n],
            lnz: vec![0; n],
            work: vec![z; n],
        }
    }

    /// Factors `QPQᵀ = LDLᵀ` from the values `vals` of `P` on the pattern
    /// given to [`SimplicialSymbolic::new`].
    ///
    /// # Errors
    /// The first pivot with `|d_k| ≤ tol · ‖(QPQᵀ) e_k‖₂` (including an
    /// exact zero or a non-finite value): the factorization is not to be
    /// trusted; fall back to a pivoting solver.
    pub fn factor(&mut self, vals: &[c64], tol: f64) -> Result<(), TinyPivot> {
        let s = &*self.sym;
        let n = s.n;
        let z = c64::new(0.0, 0.0);
        for k in 0..n {
            // scatter the upper part of column k; collect the reach of its
            // rows in the elimination tree, topologically ordered
            self.y[k] = z;
            let mut top = n;
            self.flag[k] = k;
            self.lnz[k] = 0;
            for p in s.up_ptr[k]..s.up_ptr[k + 1] {
                let mut i = s.up_row[p];
                self.y[i] += vals[s.up_src[p]];
                let mut len = 0;
                while self.flag[i] != k {
                    self.pattern[len] = i;
                    len += 1;
                    self.flag[i] = k;
                    i = s.parent[i];
                }
                while len > 0 {
                    top -= 1;
                    len -= 1;
                    self.pattern[top] = self.pattern[len];
                }
            }
            // sparse triangular solve for row k of L, and d_k
            let mut dk = self.y[k];
            self.y[k] = z;
            for &i in &self.pattern[top..n] {
                let yi = self.y[i];
                self.y[i] = z;
                let (p0, p1) = (s.l_ptr[i], s.l_ptr[i] + self.lnz[i]);
                for p in p0..p1 {
                    let r = self.l_row[p];
                    self.y[r] -= self.l_val[p] * yi;
                }
                let lki = yi / self.d[i];
                dk -= lki * yi;
                self.l_row[p1] = k;
                self.l_val[p1] = lki;
                self.lnz[i] += 1;
            }
            let col: f64 = s.col_src[s.col_ptr[k]..s.col_ptr[k + 1]]
                .iter()
                .map(|&q| vals[q].norm_sqr())
                .sum::<f64>()
                .sqrt();
            let ratio = dk.norm() / col;
            if ratio.is_nan() || ratio <= tol || !dk.is_finite() {
                return Err(TinyPivot {
                    dof: s.perm[k],
                    ratio,
                });
            }
            self.d[k] = dk;
        }
        Ok(())
    }

    /// Solves `P x = b` in place (after a successful [`Self::factor`]).
    pub fn solve_in_place(&mut self, x: &mut [c64]) {
        let s = &*self.sym;
        let w = &mut self.work;
        for (k, &i) in s.perm.iter().enumerate() {
            w[k] = x[i];
        }
        for j in 0..s.n {
            let wj = w[j];
            for p in s.l_ptr[j]..s.l_ptr[j + 1] {
                w[self.l_row[p]] -= self.l_val[p] * wj;
            }
        }
        for (wj, dj) in w.iter_mut().zip(&self.d) {
            *wj /= *dj;
        }
        for j in (0..s.n).rev() {
            let mut acc = w[j];
            for p in s.l_ptr[j]..s.l_ptr[j + 1] {
                acc -= self.l_val[p] * w[self.l_row[p]];
            }
            w[j] = acc;
        }
        for (k, &i) in s.perm.iter().enumerate() {
            x[i] = w[k];
        }
    }

    /// The pivots `D` (in pivot order).
    pub fn pivots(&self) -> &[c64] {
        &self.d
    }
}
