//! Supernodal numeric kernel of the complex-symmetric LDLᵀ (see the
//! [parent module](super) for the mathematics and the pivot guard).
//!
//! The structure is faer's supernodal symbolic Cholesky of the real
//! pattern (AMD ordering, fundamental supernodes): supernode `s` owns the
//! pivot columns `[s₀, s₁)` and a sorted row pattern `R_s` below them; its
//! values are one dense column-major panel of `(s₁ − s₀ + |R_s|) × (s₁ − s₀)`.
//! The numeric factorization is **left-looking**: for each supernode,
//!
//! 1. the lower triangle of `QPQᵀ` is scattered into the panel through a
//!    precomputed index map (pattern first, values many times);
//! 2. every descendant `d` whose rows reach `[s₀, s₁)` subtracts
//!    `L_{*,d} D_d L_{[s₀,s₁),d}ᵀ` — a dense product (faer `matmul` with no
//!    conjugation on either side; a direct loop for small ones) scattered
//!    by relative row indices;
//! 3. the panel is factored in place by a dense LDLᵀ without pivoting
//!    (`L` below the diagonal, `D` on it): the diagonal block column by
//!    column, each pivot checked by the guard `|d_k| > tol ‖(QPQᵀ) e_k‖₂`,
//!    then the rows below by one triangular solve `L_bot = A_bot L_top⁻ᵀ D⁻¹`.
//!
//! The solve is the supernodal forward/backward substitution over the same
//! panels, up to 8 right-hand sides (`BLOCK`) per pass with their rows
//! interleaved; each row below a supernode is updated once, from all of
//! the supernode's columns. Everything is complex multiplication, never
//! conjugation. The multiply-adds (small descendant updates, the panel's
//! diagonal block, both substitutions) go through `csym/kernels.rs`:
//! AVX2/FMA on CPUs that have it, scalar code elsewhere.
use std::sync::Arc;

use dashpot_core::factor::SymbolicFactor;
use dashpot_core::sparse::Pattern;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::solve_unit_lower_triangular_in_place;
use faer::sparse::linalg::cholesky::simplicial::{
    prefactorize_symbolic_cholesky, prefactorize_symbolic_cholesky_scratch,
};
use faer::sparse::linalg::cholesky::supernodal::{
    factorize_supernodal_symbolic_cholesky, factorize_supernodal_symbolic_cholesky_scratch,
};
use faer::sparse::linalg::SymbolicSupernodalParams;
use faer::sparse::{FaerError, SymbolicSparseColMatRef};
use faer::{c64, Accum, MatMut, MatRef, Par};

#[cfg(target_arch = "x86_64")]
use super::kernels::Avx;
use super::kernels::{Kern, Scalar};
use super::TinyPivot;
use crate::error::{FrequencyError, Result};

/// Descendant updates with fewer complex multiply-adds than this are done
/// by a direct scatter loop instead of a dense product (faer's `matmul`
/// has a fixed cost that dominates tiny products).
const SMALL_UPDATE: usize = 4096;
const NONE: usize = usize::MAX;
/// Right-hand sides per pass of the block solve (one pass reads `L` once).
const BLOCK: usize = 8;

/// One descendant `d` of a supernode `s`: the rows of `R_d` from
/// `start` on are at or below `s₀`; the first `mid` of them lie in
/// `[s₀, s₁)`.
#[derive(Clone, Copy, Debug)]
struct Descendant {
    d: usize,
    start: usize,
    mid: usize,
}

/// One entry of the lower triangle of `QPQᵀ`: its position in P's values
/// and in its supernode's panel (8 bytes: the scatter map is streamed once
/// per factorization).
#[derive(Clone, Copy, Debug)]
struct Scatter {
    src: u32,
    dst: u32,
}

/// The pattern-only part of the supernodal complex-symmetric LDLᵀ.
#[derive(Debug)]
pub struct CsymSymbolic {
    n: usize,
    /// `perm[k]`: original index of pivot `k`.
    perm: Vec<usize>,
    /// Supernode `s` is pivots `begin[s]..begin[s + 1]`.
    begin: Vec<usize>,
    /// Row pattern below supernode `s`: `rows[row_ptr[s]..row_ptr[s + 1]]`
    /// (pivot numbering, increasing).
    row_ptr: Vec<usize>,
    rows: Vec<usize>,
    /// Panel of supernode `s`: `val_ptr[s]..val_ptr[s + 1]`, column major.
    val_ptr: Vec<usize>,
    /// Descendants of `s`: `desc[desc_ptr[s]..desc_ptr[s + 1]]`.
    desc_ptr: Vec<usize>,
    desc: Vec<Descendant>,
    /// `(source in P's values, destination in the panel)` for the lower
    /// triangle of `QPQᵀ`, grouped by supernode (`scatter_ptr`), sources
    /// increasing within a group (P's values are read in memory order).
    scatter_ptr: Vec<usize>,
    scatter: Vec<Scatter>,
    /// P's column pointers (both triangles) and `inv[j]`: the pivot of
    /// column `j`, for the guard's column norms.
    col_ptr: Vec<usize>,
    inv: Vec<usize>,
    /// Workspace sizes: the largest descendant product `m × mid` and the
    /// largest scaled block `mid × width`.
    max_update: usize,
    max_scaled: usize,
}

impl CsymSymbolic {
    /// AMD ordering and supernodal structure of a symmetric pattern (both
    /// triangles stored).
    ///
    /// # Errors
    /// The symbolic analysis failing (out of memory, index overflow).
    pub fn new(pattern: &Pattern) -> Result<Arc<CsymSymbolic>> {
        let n = pattern.n();
        if u32::try_from(pattern.nnz()).is_err() {
            return Err(FrequencyError::Factorization {
                at: "supernodal symbolic analysis".into(),
                reason: format!(
                    "{} stored entries exceed the 32-bit index of the scatter map",
                    pattern.nnz()
                ),
            });
        }
        let sym = pattern.symbolic();
        let (perm, inv) =
            SymbolicFactor::analyze(&pattern.with_values(vec![1.0; pattern.nnz()]))?.permutations();
        // upper triangle of QPQᵀ (sorted rows), then faer's elimination
        // tree, column counts and supernodal structure
        let mut up_ptr = Vec::with_capacity(n + 1);
        let mut up_row = Vec::with_capacity(pattern.nnz() / 2 + n);
        up_ptr.push(0);
        for &j in &perm {
            let s0 = up_row.len();
            up_row.extend(
                sym.row_idx_of_col_raw(j)
                    .iter()
                    .map(|&i| inv[i])
                    .filter(|&pi| pi <= inv[j]),
            );
            up_row[s0..].sort_unstable();
            up_ptr.push(up_row.len());
        }
        let upper = SymbolicSparseColMatRef::new_checked(n, n, &up_ptr, None, &up_row);
        let fail = |e: FaerError| FrequencyError::Factorization {
            at: "supernodal symbolic analysis".into(),
            reason: format!("{e:?}"),
        };
        let mut buf = MemBuffer::try_new(StackReq::any_of(&[
            prefactorize_symbolic_cholesky_scratch::<usize>(n, up_row.len()),
            factorize_supernodal_symbolic_cholesky_scratch::<usize>(n),
        ]))
        .map_err(|_| fail(FaerError::OutOfMemory))?;
        let mut etree = vec![0isize; n];
        let mut counts = vec![0usize; n];
        let etree =
            prefactorize_symbolic_cholesky(&mut etree, &mut counts, upper, MemStack::new(&mut buf));
        let sn = factorize_supernodal_symbolic_cholesky(
            upper,
            etree,
            &counts,
            MemStack::new(&mut buf),
            // fundamental supernodes only: on frame/shell station patterns
            // faer's default relaxation adds 21 % entries and 49 % flops to
            // L for no gain (medium station, end-to-end direct FRF 0.54 s
            // vs 0.63 s per frequency per thread, same run)
            SymbolicSupernodalParams { relax: None },
        )
        .map_err(fail)?;
        let ns = sn.n_supernodes();
        let mut begin: Vec<usize> = sn.supernode_begin().to_vec();
        begin.push(n);
        let mut row_ptr = Vec::with_capacity(ns + 1);
        let mut rows = Vec::new();
        let mut val_ptr = Vec::with_capacity(ns + 1);
        row_ptr.push(0);
        val_ptr.push(0);
        for s in 0..ns {
            rows.extend_from_slice(sn.supernode(s).pattern());
            row_ptr.push(rows.len());
            let (nc, np) = (begin[s + 1] - begin[s], row_ptr[s + 1] - row_ptr[s]);
            val_ptr.push(val_ptr[s] + (nc + np) * nc);
        }
        let mut sn_of = vec![0usize; n];
        for s in 0..ns {
            sn_of[begin[s]..begin[s + 1]].fill(s);
        }
        // descendants: runs of R_d that fall in one supernode
        let mut runs: Vec<(usize, Descendant)> = Vec::new();
        for d in 0..ns {
            let pat = &rows[row_ptr[d]..row_ptr[d + 1]];
            let mut i = 0;
            while i < pat.len() {
                let s = sn_of[pat[i]];
                let mut e = i + 1;
                while e < pat.len() && pat[e] < begin[s + 1] {
                    e += 1;
                }
                runs.push((
                    s,
                    Descendant {
                        d,
                        start: i,
                        mid: e - i,
                    },
                ));
                i = e;
            }
        }
        let mut desc_ptr = vec![0usize; ns + 1];
        for (s, _) in &runs {
            desc_ptr[s + 1] += 1;
        }
        for s in 0..ns {
            desc_ptr[s + 1] += desc_ptr[s];
        }
        let mut fill = desc_ptr.clone();
        let mut desc = vec![
            Descendant {
                d: 0,
                start: 0,
                mid: 0
            };
            runs.len()
        ];
        let (mut max_update, mut max_scaled) = (0usize, 0usize);
        for (s, r) in runs {
            let dn = begin[r.d + 1] - begin[r.d];
            let m = row_ptr[r.d + 1] - row_ptr[r.d] - r.start;
            max_update = max_update.max(m * r.mid);
            max_scaled = max_scaled.max(r.mid * dn);
            desc[fill[s]] = r;
            fill[s] += 1;
        }
        // scatter map of the lower triangle and the guard's column map
        let mut scatter_ptr = Vec::with_capacity(ns + 1);
        let mut scatter = Vec::with_capacity(pattern.nnz() / 2 + n);
        scatter_ptr.push(0);
        for s in 0..ns {
            let (s0, s1) = (begin[s], begin[s + 1]);
            let nr = s1 - s0 + row_ptr[s + 1] - row_ptr[s];
            let pat = &rows[row_ptr[s]..row_ptr[s + 1]];
            for (k, &j) in perm.iter().enumerate().take(s1).skip(s0) {
                let off = sym.col_ptr()[j];
                for (q, &i) in sym.row_idx_of_col_raw(j).iter().enumerate() {
                    let pi = inv[i];
                    if pi < k {
                        continue;
                    }
                    let local = if pi < s1 {
                        pi - s0
                    } else {
                        (s1 - s0)
                            + pat
                                .binary_search(&pi)
                                .expect("the symbolic pattern holds every entry of P")
                    };
                    let dst = (k - s0) * nr + local;
                    scatter.push(Scatter {
                        src: (off + q) as u32,
                        dst: u32::try_from(dst).map_err(|_| FrequencyError::Factorization {
                            at: "supernodal symbolic analysis".into(),
                            reason: format!("a panel of {nr} x {} entries is too large", s1 - s0),
                        })?,
                    });
                }
            }
            scatter[scatter_ptr[s]..].sort_unstable_by_key(|e| e.src);
            scatter_ptr.push(scatter.len());
        }
        Ok(Arc::new(CsymSymbolic {
            n,
            perm,
            begin,
            row_ptr,
            rows,
            val_ptr,
            desc_ptr,
            desc,
            scatter_ptr,
            scatter,
            col_ptr: sym.col_ptr().to_vec(),
            inv,
            max_update,
            max_scaled,
        }))
    }

    /// Dimension.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of supernodes.
    pub fn supernodes(&self) -> usize {
        self.begin.len() - 1
    }

    /// Entries of `L` stored below the diagonal (the diagonal `D` not
    /// counted; the explicit zeros of relaxed supernodes are).
    pub fn nnz_l(&self) -> usize {
        (0..self.supernodes())
            .map(|s| {
                let nc = self.begin[s + 1] - self.begin[s];
                let np = self.row_ptr[s + 1] - self.row_ptr[s];
                nc * (nc - 1) / 2 + nc * np
            })
            .sum()
    }

    /// `Σ_j c_j²` over the (stored) column counts of `L`: complex
    /// multiply-adds of one factorization, the usual estimate.
    pub fn flops(&self) -> f64 {
        let mut f = 0.0;
        for s in 0..self.supernodes() {
            let nc = self.begin[s + 1] - self.begin[s];
            let np = self.row_ptr[s + 1] - self.row_ptr[s];
            for j in 0..nc {
                f += ((nc - 1 - j + np) as f64).powi(2);
            }
        }
        f
    }

    fn panel_shape(&self, s: usize) -> (usize, usize) {
        let nc = self.begin[s + 1] - self.begin[s];
        (nc + self.row_ptr[s + 1] - self.row_ptr[s], nc)
    }

    fn pattern(&self, s: usize) -> &[usize] {
        &self.rows[self.row_ptr[s]..self.row_ptr[s + 1]]
    }
}

/// The numeric factorization with its workspace (one per thread; reused
/// for every frequency without allocation).
#[derive(Debug)]
pub struct CsymLdlt {
    sym: Arc<CsymSymbolic>,
    l: Vec<c64>,
    d: Vec<c64>,
    /// Squared guard norms `‖(QPQᵀ) e_k‖₂²` of the current values.
    col_norm: Vec<f64>,
    /// Global pivot index → row of the current panel (or `NONE`).
    local: Vec<usize>,
    /// Panel-relative rows of the current descendant's rows.
    rel: Vec<usize>,
    update: Vec<c64>,
    scaled: Vec<c64>,
    /// Interleaved rows of the block solve (`n × min(ncols, BLOCK)`).
    block: Vec<c64>,
}

impl CsymLdlt {
    /// Allocates the factor and workspace for `sym`.
    pub fn new(sym: &Arc<CsymSymbolic>) -> CsymLdlt {
        let z = c64::new(0.0, 0.0);
        let n = sym.n;
        CsymLdlt {
            sym: Arc::clone(sym),
            l: vec![z; sym.val_ptr[sym.supernodes()]],
            d: vec![z; n],
            col_norm: vec![0.0; n],
            local: vec![NONE; n],
            rel: vec![0; n],
            update: vec![z; sym.max_update],
            scaled: vec![z; sym.max_scaled],
            block: Vec::new(),
        }
    }

    /// Factors `QPQᵀ = LDLᵀ` from the values `vals` of `P` on the pattern
    /// given to [`CsymSymbolic::new`].
    ///
    /// # Errors
    /// The first pivot with `|d_k| ≤ tol · ‖(QPQᵀ) e_k‖₂` (including an
    /// exact zero or a non-finite value).
    pub fn factor(&mut self, vals: &[c64], tol: f64) -> Result<(), TinyPivot> {
        let s_ = &*self.sym;
        // squared guard norms: P's columns (both triangles stored) in one
        // streaming pass
        let norms: Vec<f64> = s_
            .col_ptr
            .windows(2)
            .map(|w| vals[w[0]..w[1]].iter().map(|v| v.norm_sqr()).sum())
            .collect();
        self.factor_with_norms(vals, &norms, tol)
    }

    /// [`Self::factor`] with the squared column norms `norms[j] =
    /// ‖P e_j‖₂²` (original numbering) already computed, e.g. by
    /// [`crate::pencil::Pencil::complex_values_and_norms_into`].
    ///
    /// # Errors
    /// As [`Self::factor`].
    ///
    /// # Panics
    /// `norms.len() != n`.
    pub fn factor_with_norms(
        &mut self,
        vals: &[c64],
        norms: &[f64],
        tol: f64,
    ) -> Result<(), TinyPivot> {
        self.set_norms(norms);
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = Avx::detect() {
            // SAFETY: `detect` found AVX2 and FMA
            return unsafe { self.factor_avx(k, vals, tol) };
        }
        self.factor_with(Scalar, vals, tol)
    }

    /// The guard's squared column norms (original numbering) into pivot
    /// order.
    ///
    /// # Panics
    /// `norms.len() != n`.
    fn set_norms(&mut self, norms: &[f64]) {
        assert_eq!(norms.len(), self.sym.n, "one norm per column");
        for (j, &v) in norms.iter().enumerate() {
            self.col_norm[self.sym.inv[j]] = v;
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn factor_avx(&mut self, k: Avx, vals: &[c64], tol: f64) -> Result<(), TinyPivot> {
        self.factor_with(k, vals, tol)
    }

    /// The numeric factorization, the guard norms in `col_norm` (pivot
    /// order).
    #[inline(always)]
    fn factor_with<K: Kern>(&mut self, k: K, vals: &[c64], tol: f64) -> Result<(), TinyPivot> {
        self.factor_then(k, vals, tol, |_, _, _| {})
    }

    /// [`Self::factor_with`], calling `after(sym, s, panel)` as soon as
    /// supernode `s` is factored (its panel still in cache).
    #[inline(always)]
    fn factor_then<K: Kern, F: FnMut(&CsymSymbolic, usize, &[c64])>(
        &mut self,
        k: K,
        vals: &[c64],
        tol: f64,
        mut after: F,
    ) -> Result<(), TinyPivot> {
        let s_ = &*self.sym;
        let z = c64::new(0.0, 0.0);
        for s in 0..s_.supernodes() {
            let (s0, s1) = (s_.begin[s], s_.begin[s + 1]);
            let (nr, nc) = s_.panel_shape(s);
            let pat = s_.pattern(s);
            for (r, &i) in pat.iter().enumerate() {
                self.local[i] = nc + r;
            }
            let (head, tail) = self.l.split_at_mut(s_.val_ptr[s]);
            let panel = &mut tail[..nr * nc];
            panel.fill(z);
            // P's values of the next supernode lie elsewhere (the AMD order
            // jumps through P's storage): ask for them now, so they arrive
            // while this supernode's updates run
            #[cfg(target_arch = "x86_64")]
            if s + 2 < s_.scatter_ptr.len() {
                let next = &s_.scatter[s_.scatter_ptr[s + 1]..s_.scatter_ptr[s + 2]];
                for e in next.iter().step_by(4) {
                    // SAFETY: a prefetch is a hint, it reads nothing and
                    // cannot fault (the address is formed without `add`)
                    unsafe {
                        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
                        _mm_prefetch::<_MM_HINT_T0>(
                            vals.as_ptr().wrapping_add(e.src as usize).cast(),
                        );
                    }
                }
            }
            for e in &s_.scatter[s_.scatter_ptr[s]..s_.scatter_ptr[s + 1]] {
                panel[e.dst as usize] += vals[e.src as usize];
            }
            for dsc in &s_.desc[s_.desc_ptr[s]..s_.desc_ptr[s + 1]] {
                update_from(
                    k,
                    s_,
                    head,
                    panel,
                    (s0, nr),
                    dsc,
                    &self.local,
                    &mut self.rel,
                    &mut self.update,
                    &mut self.scaled,
                );
            }
            factor_panel(k, panel, nr, nc, &self.col_norm[s0..s1], tol).map_err(|(j, ratio)| {
                TinyPivot {
                    dof: s_.perm[s0 + j],
                    ratio,
                }
            })?;
            for j in 0..nc {
                self.d[s0 + j] = panel[j * nr + j];
            }
            for &i in pat {
                self.local[i] = NONE;
            }
            after(s_, s, panel);
        }
        Ok(())
    }

    /// Factors (as [`Self::factor_with_norms`]) and solves `P X = B` for
    /// the `ncols` columns of `x` (column major, `n × ncols`) in one go: each
    /// supernode's forward substitution runs right after the supernode is
    /// factored, while its panel is in cache, so the solve reads `L` once
    /// (the backward sweep) instead of twice. More than 8 columns: factor,
    /// then [`Self::solve_block_in_place`]. On an error `x` is unspecified.
    ///
    /// # Errors
    /// As [`Self::factor`].
    ///
    /// # Panics
    /// `norms.len() != n` or `x.len() != n · ncols`.
    pub fn factor_and_solve(
        &mut self,
        vals: &[c64],
        norms: &[f64],
        tol: f64,
        x: &mut [c64],
        ncols: usize,
    ) -> Result<(), TinyPivot> {
        let n = self.sym.n;
        assert_eq!(x.len(), n * ncols, "right-hand sides must be n x ncols");
        if ncols == 0 || ncols > BLOCK {
            self.factor_with_norms(vals, norms, tol)?;
            self.solve_block_in_place(x, ncols);
            return Ok(());
        }
        self.set_norms(norms);
        match ncols {
            1 => self.factor_solve::<1>(vals, tol, x),
            2 => self.factor_solve::<2>(vals, tol, x),
            3 => self.factor_solve::<3>(vals, tol, x),
            4 => self.factor_solve::<4>(vals, tol, x),
            5 => self.factor_solve::<5>(vals, tol, x),
            6 => self.factor_solve::<6>(vals, tol, x),
            7 => self.factor_solve::<7>(vals, tol, x),
            _ => self.factor_solve::<8>(vals, tol, x),
        }
    }

    fn factor_solve<const R: usize>(
        &mut self,
        vals: &[c64],
        tol: f64,
        x: &mut [c64],
    ) -> Result<(), TinyPivot> {
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = Avx::detect() {
            // SAFETY: `detect` found AVX2 and FMA
            return unsafe { self.factor_solve_avx::<R>(k, vals, tol, x) };
        }
        self.factor_solve_with::<R, _>(Scalar, vals, tol, x)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn factor_solve_avx<const R: usize>(
        &mut self,
        k: Avx,
        vals: &[c64],
        tol: f64,
        x: &mut [c64],
    ) -> Result<(), TinyPivot> {
        self.factor_solve_with::<R, _>(k, vals, tol, x)
    }

    #[inline(always)]
    fn factor_solve_with<const R: usize, K: Kern>(
        &mut self,
        k: K,
        vals: &[c64],
        tol: f64,
        x: &mut [c64],
    ) -> Result<(), TinyPivot> {
        let mut w = std::mem::take(&mut self.block);
        if w.len() < self.sym.n * R {
            w.resize(self.sym.n * R, c64::new(0.0, 0.0));
        }
        gather::<R>(&self.sym, x, &mut w);
        let done = self.factor_then(k, vals, tol, |s_, s, panel| {
            forward_supernode::<R, K>(k, s_, s, panel, &mut w);
        });
        if done.is_ok() {
            backward_scatter::<R, K>(k, &self.sym, &self.l, &self.d, &mut w, x);
        }
        self.block = w;
        done
    }

    /// Solves `P x = b` in place (after a successful [`Self::factor`]).
    pub fn solve_in_place(&mut self, x: &mut [c64]) {
        self.solve_block_in_place(x, 1);
    }

    /// Solves `P X = B` in place for `ncols` right-hand sides stored
    /// column major in `x` (`n × ncols`), reading the factor once for all
    /// of them (after a successful [`Self::factor`]). Its workspace grows
    /// on the first call with more columns than before and is reused.
    ///
    /// # Panics
    /// `x.len() != n · ncols`.
    pub fn solve_block_in_place(&mut self, x: &mut [c64], ncols: usize) {
        let n = self.sym.n;
        assert_eq!(x.len(), n * ncols, "right-hand sides must be n x ncols");
        if self.block.len() < n * ncols.min(BLOCK) {
            self.block.resize(n * ncols.min(BLOCK), c64::new(0.0, 0.0));
        }
        let mut c0 = 0;
        while c0 < ncols {
            let r = (ncols - c0).min(BLOCK);
            let xs = &mut x[c0 * n..(c0 + r) * n];
            match r {
                1 => self.solve_chunk::<1>(xs),
                2 => self.solve_chunk::<2>(xs),
                3 => self.solve_chunk::<3>(xs),
                4 => self.solve_chunk::<4>(xs),
                5 => self.solve_chunk::<5>(xs),
                6 => self.solve_chunk::<6>(xs),
                7 => self.solve_chunk::<7>(xs),
                _ => self.solve_chunk::<8>(xs),
            }
            c0 += r;
        }
    }

    /// [`Self::solve_block_in_place`] for `R` columns, the rows of the
    /// permuted right-hand sides interleaved (`w[k·R + c]`).
    fn solve_chunk<const R: usize>(&mut self, x: &mut [c64]) {
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = Avx::detect() {
            // SAFETY: `detect` found AVX2 and FMA
            return unsafe { self.solve_chunk_avx::<R>(k, x) };
        }
        self.solve_chunk_with::<R, _>(Scalar, x)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_chunk_avx<const R: usize>(&mut self, k: Avx, x: &mut [c64]) {
        self.solve_chunk_with::<R, _>(k, x)
    }

    #[inline(always)]
    fn solve_chunk_with<const R: usize, K: Kern>(&mut self, k: K, x: &mut [c64]) {
        let s_ = &*self.sym;
        let w = &mut self.block[..s_.n * R];
        gather::<R>(s_, x, w);
        for s in 0..s_.supernodes() {
            let (nr, nc) = s_.panel_shape(s);
            let panel = &self.l[s_.val_ptr[s]..s_.val_ptr[s] + nr * nc];
            forward_supernode::<R, K>(k, s_, s, panel, w);
        }
        backward_scatter::<R, K>(k, s_, &self.l, &self.d, w, x);
    }

    /// The pivots `D` (in pivot order).
    pub fn pivots(&self) -> &[c64] {
        &self.d
    }
}

/// `w[q·R + c] = x[c·n + perm[q]]`: the `R` right-hand sides, permuted
/// and with their rows interleaved.
#[inline(always)]
fn gather<const R: usize>(s_: &CsymSymbolic, x: &[c64], w: &mut [c64]) {
    let n = s_.n;
    for (q, &i) in s_.perm.iter().enumerate() {
        for c in 0..R {
            w[q * R + c] = x[c * n + i];
        }
    }
}

/// The forward substitution of supernode `s` (unit `L`) on the interleaved
/// block `w`: its diagonal block column by column, then every row below it
/// once.
#[inline(always)]
fn forward_supernode<const R: usize, K: Kern>(
    k: K,
    s_: &CsymSymbolic,
    s: usize,
    panel: &[c64],
    w: &mut [c64],
) {
    let s0 = s_.begin[s];
    let (nr, nc) = s_.panel_shape(s);
    for j in 0..nc {
        let col = &panel[j * nr..(j + 1) * nr];
        let wj: [c64; R] = w[(s0 + j) * R..(s0 + j + 1) * R]
            .try_into()
            .expect("R entries");
        k.sub_rows(&col[j + 1..nc], s0 + j + 1..s0 + nc, w, wj);
    }
    if nr > nc {
        k.sub_panel::<R, _>(&panel[nc..], nr, nc, s_.pattern(s).iter().copied(), s0, w);
    }
}

/// After the forward substitution: `w ← D⁻¹ w`, the backward substitution
/// (`Lᵀ`), and `x[c·n + perm[q]] = w[q·R + c]`.
#[inline(always)]
fn backward_scatter<const R: usize, K: Kern>(
    k: K,
    s_: &CsymSymbolic,
    l: &[c64],
    d: &[c64],
    w: &mut [c64],
    x: &mut [c64],
) {
    let n = s_.n;
    for (o, dj) in w[..n * R].chunks_exact_mut(R).zip(d) {
        for v in o {
            *v /= *dj;
        }
    }
    for s in (0..s_.supernodes()).rev() {
        let s0 = s_.begin[s];
        let (nr, nc) = s_.panel_shape(s);
        let pat = s_.pattern(s);
        let panel = &l[s_.val_ptr[s]..s_.val_ptr[s] + nr * nc];
        for j in (0..nc).rev() {
            let col = &panel[j * nr..(j + 1) * nr];
            let below = k.dot_rows::<R, _>(&col[nc..], pat.iter().copied(), w);
            let inside = k.dot_rows::<R, _>(&col[j + 1..nc], s0 + j + 1..s0 + nc, w);
            let o = &mut w[(s0 + j) * R..(s0 + j + 1) * R];
            for c in 0..R {
                o[c] -= below[c] + inside[c];
            }
        }
    }
    for (q, &i) in s_.perm.iter().enumerate() {
        for c in 0..R {
            x[c * n + i] = w[q * R + c];
        }
    }
}

/// Subtracts descendant `dsc`'s contribution `L_{*,d} D_d L_{[s₀,s₁),d}ᵀ`
/// from the panel of supernode `s` (`(s0, nr)`: first pivot and rows).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn update_from<K: Kern>(
    k: K,
    s_: &CsymSymbolic,
    head: &[c64],
    panel: &mut [c64],
    (s0, nr): (usize, usize),
    dsc: &Descendant,
    local: &[usize],
    rel: &mut [usize],
    update: &mut [c64],
    scaled: &mut [c64],
) {
    let d = dsc.d;
    let (dnr, dnc) = s_.panel_shape(d);
    let ld = &head[s_.val_ptr[d]..s_.val_ptr[d] + dnr * dnc];
    let dpat = &s_.pattern(d)[dsc.start..];
    let (m, mid) = (dpat.len(), dsc.mid);
    let row0 = dnc + dsc.start;
    for (o, (r, &i)) in rel[..m].iter_mut().zip(dpat.iter().enumerate()) {
        *o = if r < mid { i - s0 } else { local[i] };
    }
    // scaled[q, c] = L[row0 + c, q] d_q  (dnc × mid, column major: the
    // coefficients of update column c are contiguous)
    for q in 0..dnc {
        let dq = ld[q * dnr + q];
        let src = &ld[q * dnr + row0..q * dnr + row0 + mid];
        for (c, v) in src.iter().enumerate() {
            scaled[c * dnc + q] = *v * dq;
        }
    }
    // update[r, c] = Σ_k L[row0 + r, k] scaled[c, k] for r ≥ c (m × mid)
    if m * mid * dnc < SMALL_UPDATE {
        for c in 0..mid {
            k.combine(
                &mut update[c * m + c..(c + 1) * m],
                &ld[row0 + c..],
                dnr,
                &scaled[c * dnc..(c + 1) * dnc],
            );
        }
    } else {
        let lhs = MatRef::from_column_major_slice_with_stride(&ld[row0..], m, dnc, dnr);
        let rhs = MatRef::from_column_major_slice(&scaled[..mid * dnc], dnc, mid);
        let t = MatMut::from_column_major_slice_mut(&mut update[..m * mid], m, mid);
        matmul(t, Accum::Replace, lhs, rhs, c64::new(1.0, 0.0), Par::Seq);
    }
    for c in 0..mid {
        let col = &mut panel[rel[c] * nr..(rel[c] + 1) * nr];
        let t = &update[c * m..(c + 1) * m];
        for r in c..m {
            col[rel[r]] -= t[r];
        }
    }
}

/// Dense LDLᵀ without pivoting of an `nr × nc` column-major panel in
/// place (lower part read and written; `D` left on the diagonal): the
/// `nc × nc` diagonal block by a right-looking column loop (guarded), then
/// the rows below by `L_bot = A_bot L_top⁻ᵀ D⁻¹`, one dense triangular
/// solve (faer, no conjugation) and a column scaling. Returns the first
/// pivot failing the guard and its ratio.
#[inline(always)]
fn factor_panel<K: Kern>(
    kern: K,
    p: &mut [c64],
    nr: usize,
    nc: usize,
    col_norm: &[f64],
    tol: f64,
) -> Result<(), (usize, f64)> {
    let one = c64::new(1.0, 0.0);
    for j in 0..nc {
        let dj = p[j * nr + j];
        let ratio = (dj.norm_sqr() / col_norm[j]).sqrt();
        if ratio.is_nan() || ratio <= tol || !dj.is_finite() {
            return Err((j, ratio));
        }
        let inv = one / dj;
        let (left, right) = p.split_at_mut((j + 1) * nr);
        let cj = &mut left[j * nr..];
        for k in j + 1..nc {
            let f = cj[k] * inv;
            let ck = &mut right[(k - j - 1) * nr..(k - j) * nr];
            kern.axpy(&mut ck[k..nc], -f, &cj[k..nc]);
        }
        for v in &mut cj[j + 1..nc] {
            *v *= inv;
        }
    }
    if nr > nc {
        let mut m = MatMut::from_column_major_slice_mut(p, nr, nc);
        let (top, bot) = m.as_mut().split_at_row_mut(nc);
        solve_unit_lower_triangular_in_place(top.as_ref(), bot.transpose_mut(), Par::Seq);
        let (top, mut bot) = m.split_at_row_mut(nc);
        for j in 0..nc {
            let inv = one / top[(j, j)];
            for v in bot.as_mut().col_mut(j).iter_mut() {
                *v *= inv;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::simplicial::{SimplicialLdlt, SimplicialSymbolic};
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A 3-D grid of `g³` nodes with 3 DOFs each, every pair of
    /// neighbouring nodes coupled (an FE-like pattern with several levels
    /// of nested-dissection separators, so both update paths run).
    fn grid(g: usize) -> (Pattern, Vec<[usize; 6]>) {
        let id = |x: usize, y: usize, z: usize| (x * g + y) * g + z;
        let mut elems = Vec::new();
        for x in 0..g {
            for y in 0..g {
                for z in 0..g {
                    for (dx, dy, dz) in [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0)] {
                        if x + dx < g && y + dy < g && z + dz < g {
                            let (a, b) = (id(x, y, z), id(x + dx, y + dy, z + dz));
                            elems.push([3 * a, 3 * a + 1, 3 * a + 2, 3 * b, 3 * b + 1, 3 * b + 2]);
                        }
                    }
                }
            }
        }
        let p = Pattern::from_blocks(3 * g * g * g, elems.iter().map(|e| &e[..]));
        (p, elems)
    }

    /// Deterministic pseudo-random number in [-1, 1).
    fn hash(i: usize, j: usize, salt: usize) -> f64 {
        let mut h = (i.min(j) as u64) << 32
            ^ (i.max(j) as u64)
            ^ (salt as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        h ^= h >> 33;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
        (h % 2_000_001) as f64 / 1_000_000.0 - 1.0
    }

    /// Complex-symmetric values `A + jB` on `p`: `A` symmetric indefinite,
    /// `B` symmetric and diagonally dominant with `damping` on the
    /// diagonal (so every leading block is nonsingular when `damping > 0`).
    fn values(p: &Pattern, damping: f64) -> Vec<c64> {
        let sym = p.symbolic();
        let mut v = vec![c64::new(0.0, 0.0); p.nnz()];
        for j in 0..p.n() {
            let r = sym.col_ptr()[j]..sym.col_ptr()[j + 1];
            let mut row_sum = 0.0;
            for q in r.clone() {
                let i = sym.row_idx()[q];
                if i != j {
                    let b = 0.1 * hash(i, j, 2);
                    v[q] = c64::new(hash(i, j, 1), b);
                    row_sum += b.abs();
                }
            }
            let q = p.position(j, j).unwrap();
            v[q] = c64::new(3.0 * hash(j, j, 3), damping * (row_sum + 0.1));
        }
        v
    }

    fn dense(p: &Pattern, v: &[c64]) -> DMatrix<c64> {
        let sym = p.symbolic();
        let mut a = DMatrix::zeros(p.n(), p.n());
        for j in 0..p.n() {
            for q in sym.col_ptr()[j]..sym.col_ptr()[j + 1] {
                a[(sym.row_idx()[q], j)] = v[q];
            }
        }
        a
    }

    fn rel(a: &[c64], b: &[c64]) -> f64 {
        let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).norm_sqr()).sum();
        let n: f64 = b.iter().map(|y| y.norm_sqr()).sum();
        (d / n).sqrt()
    }

    /// The portable kernels and (where the CPU has them) the AVX2 ones
    /// give the same factor and block solve, for 1 to 11 right-hand sides
    /// (every chunk width up to [`BLOCK`], then a second pass).
    #[test]
    fn scalar_and_simd_paths_agree() {
        let (p, _) = grid(6);
        let n = p.n();
        let sym = CsymSymbolic::new(&p).unwrap();
        let vals = values(&p, 1.0);
        let mut f = CsymLdlt::new(&sym);
        f.factor(&vals, 1e-12).unwrap();
        let mut g = CsymLdlt::new(&sym);
        g.factor(&vals, 1e-12).unwrap();
        // g: recomputed with the scalar kernels (the guard norms are left
        // in place by the first factorization)
        g.factor_with(Scalar, &vals, 1e-12).unwrap();
        assert!(rel(&f.l, &g.l) < 1e-13, "L differs by {}", rel(&f.l, &g.l));
        assert!(rel(f.pivots(), g.pivots()) < 1e-13);
        let a = dense(&p, &vals);
        for ncols in 1..=11 {
            let b: Vec<c64> = (0..n * ncols)
                .map(|i| c64::new(hash(i, 2, 7), hash(i, 3, 8)))
                .collect();
            let mut x = b.clone();
            f.solve_block_in_place(&mut x, ncols);
            let mut y = b.clone();
            g.block.resize(n, c64::new(0.0, 0.0));
            for c in 0..ncols {
                g.solve_chunk_with::<1, _>(Scalar, &mut y[c * n..(c + 1) * n]);
            }
            assert!(rel(&x, &y) < 1e-12, "{ncols} columns: {}", rel(&x, &y));
            // and each column solves P x = b
            for c in 0..ncols {
                let xc = DVector::from_vec(x[c * n..(c + 1) * n].to_vec());
                let r = &a * &xc - DVector::from_vec(b[c * n..(c + 1) * n].to_vec());
                let be = r.norm() / (a.norm() * xc.norm());
                assert!(
                    be < 1e-14,
                    "{ncols} columns, column {c}: backward error {be}"
                );
            }
        }
    }

    /// The fused factorization and solve gives the factor and solutions of
    /// the separate calls, 1 to 11 columns (the fused path up to 8, the
    /// separate one beyond), and reports a failing pivot the same way.
    #[test]
    fn factor_and_solve_matches_factor_then_solve() {
        let (p, _) = grid(6);
        let n = p.n();
        let sym = CsymSymbolic::new(&p).unwrap();
        let vals = values(&p, 1.0);
        let norms: Vec<f64> = (0..n)
            .map(|j| {
                let r = p.symbolic().col_ptr()[j]..p.symbolic().col_ptr()[j + 1];
                vals[r].iter().map(|v| v.norm_sqr()).sum()
            })
            .collect();
        let mut f = CsymLdlt::new(&sym);
        f.factor(&vals, 1e-12).unwrap();
        for ncols in 1..=11 {
            let b: Vec<c64> = (0..n * ncols)
                .map(|i| c64::new(hash(i, 4, 9), hash(i, 5, 10)))
                .collect();
            let mut x = b.clone();
            f.solve_block_in_place(&mut x, ncols);
            let mut g = CsymLdlt::new(&sym);
            let mut y = b.clone();
            g.factor_and_solve(&vals, &norms, 1e-12, &mut y, ncols)
                .unwrap();
            assert!(rel(&f.l, &g.l) < 1e-15, "{ncols} columns: L differs");
            assert!(rel(&x, &y) < 1e-13, "{ncols} columns: {}", rel(&x, &y));
        }
        // a zero pivot is reported as by `factor`
        let mut bad = vals.clone();
        let k0 = sym.perm[0];
        bad[p.position(k0, k0).expect("a diagonal entry")] = c64::new(0.0, 0.0);
        let mut g = CsymLdlt::new(&sym);
        let mut y = vec![c64::new(1.0, 0.0); n];
        let e = g
            .factor_and_solve(&bad, &norms, 1e-12, &mut y, 1)
            .unwrap_err();
        assert_eq!(e.dof, k0);
        assert_eq!(f.factor(&bad, 1e-12).unwrap_err().dof, k0);
    }

    #[test]
    fn supernodal_agrees_with_dense_and_simplicial() {
        let (p, _) = grid(7);
        let n = p.n();
        let sym = CsymSymbolic::new(&p).unwrap();
        // the structure exercises many supernodes, wide panels (blocked
        // factorization) and both descendant-update paths
        assert!(sym.supernodes() > 20);
        let widest = (0..sym.supernodes())
            .map(|s| sym.panel_shape(s).1)
            .max()
            .unwrap();
        assert!(widest >= 12, "widest supernode {widest}");
        let big = (0..sym.supernodes())
            .flat_map(|s| sym.desc[sym.desc_ptr[s]..sym.desc_ptr[s + 1]].iter())
            .any(|d| {
                let (dnr, dnc) = sym.panel_shape(d.d);
                (dnr - dnc - d.start) * d.mid * dnc >= SMALL_UPDATE
            });
        assert!(big, "no descendant product took the matmul path");
        let simp = SimplicialSymbolic::new(&p).unwrap();
        let vals = values(&p, 1.0);
        let mut f = CsymLdlt::new(&sym);
        f.factor(&vals, 1e-12).unwrap();
        let mut g = SimplicialLdlt::new(&simp);
        g.factor(&vals, 1e-12).unwrap();
        // same ordering, so the same D to rounding
        assert!(
            rel(f.pivots(), g.pivots()) < 1e-12,
            "{}",
            rel(f.pivots(), g.pivots())
        );
        let b: Vec<c64> = (0..n)
            .map(|i| c64::new(hash(i, 0, 4), hash(i, 1, 5)))
            .collect();
        let mut x = b.clone();
        f.solve_in_place(&mut x);
        let mut y = b.clone();
        g.solve_in_place(&mut y);
        let a = dense(&p, &vals);
        let xd = a.clone().lu().solve(&DVector::from_vec(b.clone())).unwrap();
        assert!(
            rel(&x, xd.as_slice()) < 1e-10,
            "vs dense {}",
            rel(&x, xd.as_slice())
        );
        assert!(rel(&x, &y) < 1e-10, "vs simplicial {}", rel(&x, &y));
        // backward error ‖P x − b‖ / (‖P‖ ‖x‖)
        let r = &a * DVector::from_vec(x.clone()) - DVector::from_vec(b.clone());
        let be = r.norm() / (a.norm() * DVector::from_vec(x).norm());
        assert!(be < 1e-14, "backward error {be}");
        // refactoring other values reuses the structure (values many times)
        let vals2: Vec<c64> = vals.iter().map(|v| v * c64::new(0.5, 0.25)).collect();
        f.factor(&vals2, 1e-12).unwrap();
        let mut x2 = b.clone();
        f.solve_in_place(&mut x2);
        let x2d = dense(&p, &vals2).lu().solve(&DVector::from_vec(b)).unwrap();
        assert!(rel(&x2, x2d.as_slice()) < 1e-10);
    }

    #[test]
    fn guard_names_the_singular_pivot() {
        // P = A + jB with B = 0 and A with a zero leading minor: a 2×2
        // block [[0, 1], [1, 0]] coupled into a chain; the LDLᵀ without
        // pivoting must stop at the zero pivot and name its DOF
        let (p, _) = grid(3);
        let sym = CsymSymbolic::new(&p).unwrap();
        let mut vals = values(&p, 1.0);
        // make the first pivot's column zero except its off-diagonal
        // entries: d = 0 exactly at the first pivot of the ordering
        let k0 = sym.perm[0];
        vals[p.position(k0, k0).unwrap()] = c64::new(0.0, 0.0);
        let mut f = CsymLdlt::new(&sym);
        let err = f.factor(&vals, 1e-12).unwrap_err();
        assert_eq!(err.dof, k0);
        assert_eq!(err.ratio, 0.0);
        // the simplicial kernel agrees on the guard
        let simp = SimplicialSymbolic::new(&p).unwrap();
        let mut g = SimplicialLdlt::new(&simp);
        assert_eq!(g.factor(&vals, 1e-12).unwrap_err(), err);
        // a pivot inside a wide panel (the dense kernel's guard): d_k =
        // a_kk − (terms of the leading block), so subtracting d_k from
        // a_kk makes pivot k vanish to rounding while the pivots before it
        // are unchanged
        let vals = values(&p, 1.0);
        f.factor(&vals, 1e-12).unwrap();
        let s = (0..sym.supernodes())
            .max_by_key(|&s| sym.panel_shape(s).1)
            .unwrap();
        let k = sym.begin[s] + sym.panel_shape(s).1 / 2;
        let dk = f.pivots()[k];
        let mut bad = vals.clone();
        bad[p.position(sym.perm[k], sym.perm[k]).unwrap()] -= dk;
        let err = f.factor(&bad, 1e-12).unwrap_err();
        assert_eq!(err.dof, sym.perm[k]);
        assert!(err.ratio < 1e-12, "{}", err.ratio);
        let e2 = g.factor(&bad, 1e-12).unwrap_err();
        assert_eq!(e2.dof, err.dof);
        // and the untouched matrix passes the guard again
        f.factor(&vals, 1e-12).unwrap();
    }
}
