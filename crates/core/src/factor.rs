//! Sparse symmetric LDLᵀ with a fill-reducing ordering whose symbolic
//! analysis is computed once and reused for every numeric factorization
//! (every shift σ of `K − σM`, every step size of an integrator).
//!
//! The pivots `D` give the **Sylvester inertia** of the factored matrix:
//! the number of negative pivots of `LDLᵀ(K − σM)` is the number of
//! eigenvalues of `K φ = λ M φ` below σ (the Sturm count used to prove a
//! modal solve complete), and the signs of `LDLᵀ(Mt)`, `LDLᵀ(Kt)` certify
//! a closed loop.
//!
//! ```
//! use dashpot_core::{factor::{SymbolicFactor, SymmetricFactor}, sparse::Pattern};
//! let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! // [[1, 2], [2, 1]] has eigenvalues 3 and −1
//! let a = p.assemble([(0, 0, 1.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 1.0)]);
//! let sym = SymbolicFactor::analyze(&a).unwrap();
//! let f = SymmetricFactor::ldlt(&sym, &a).unwrap();
//! let inertia = f.inertia(0.0);
//! assert_eq!((inertia.positive, inertia.negative, inertia.zero), (1, 1, 0));
//! ```
mod split;
mod sweeps;

use std::sync::{Arc, OnceLock};

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::perm::PermRef;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, simplicial, supernodal, CholeskySymbolicParams, LdltRef,
    SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::{SupernodalThreshold, SymbolicSupernodalParams};
use faer::sparse::SparseColMatRef;
use faer::{Conj, MatMut, Par, Side};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{CoreError, Result};
use crate::sparse::SparseMat;

/// The reusable symbolic analysis (AMD ordering + elimination structure)
/// of a symmetric pattern.
#[derive(Clone, Debug)]
pub struct SymbolicFactor {
    inner: Arc<SymbolicCholesky<usize>>,
    /// The split of the supernodal tree for the parallel block solve,
    /// computed at the first solve that uses it.
    split: Arc<OnceLock<Option<split::TreeSplit>>>,
}

/// Counts of positive, negative and zero pivots (the Sylvester inertia).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Inertia {
    pub positive: usize,
    pub negative: usize,
    pub zero: usize,
}

impl SymbolicFactor {
    /// AMD-ordered symbolic Cholesky of the pattern of `a` (both triangles
    /// stored; the lower one is read). The ordering runs on the compressed
    /// graph when the pattern has groups of indistinguishable DOFs (the
    /// DOFs of a finite-element node, [`crate::ordering`]), else on the
    /// pattern as it is.
    pub fn analyze(a: &SparseMat) -> Result<SymbolicFactor> {
        let relax = SymbolicSupernodalParams::default().relax;
        Self::analyze_with(a, SupernodalThreshold::AUTO, relax)
    }

    /// [`analyze`](Self::analyze) with faer's supernodal structure whatever
    /// its flop heuristic says, on fundamental supernodes (no relaxation,
    /// so no explicit zeros below the diagonal blocks): a dense panel per
    /// supernode (the DOFs of a finite-element node share one), which the
    /// block solve sweeps with one update of each row below a supernode
    /// instead of one per column ([`SymmetricFactor::solve_block_in_place`]).
    /// Medium station (99,534 DOF): nnz(L) 1.53·10⁶ → 1.78·10⁶ (the
    /// diagonal blocks are stored square), three factorizations 0.18–0.20
    /// → 0.13 s, the Lanczos solves 0.19 → 0.16 s. faer's default
    /// relaxation stored 2.38·10⁶ entries and solved slower (0.24 s).
    pub fn analyze_supernodal(a: &SparseMat) -> Result<SymbolicFactor> {
        Self::analyze_with(a, SupernodalThreshold::FORCE_SUPERNODAL, None)
    }

    fn analyze_with(
        a: &SparseMat,
        threshold: SupernodalThreshold,
        relax: Option<&[(usize, f64)]>,
    ) -> Result<SymbolicFactor> {
        let n = a.nrows();
        let node_order = crate::ordering::compressed_amd(a.symbolic()).map(|fwd| {
            let mut inv = vec![0usize; n];
            for (k, &i) in fwd.iter().enumerate() {
                inv[i] = k;
            }
            (fwd, inv)
        });
        let ordering = match &node_order {
            Some((fwd, inv)) => SymmetricOrdering::Custom(PermRef::new_checked(fwd, inv, n)),
            None => SymmetricOrdering::Amd,
        };
        let inner = factorize_symbolic_cholesky(
            a.symbolic(),
            Side::Lower,
            ordering,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: threshold,
                supernodal_params: SymbolicSupernodalParams { relax },
                ..Default::default()
            },
        )
        .map_err(|e| CoreError::Factorization {
            what: "symbolic analysis".into(),
            reason: format!("{e:?}"),
        })?;
        Ok(SymbolicFactor {
            inner: Arc::new(inner),
            split: Arc::default(),
        })
    }

    /// Dimension.
    pub fn n(&self) -> usize {
        self.inner.nrows()
    }

    /// Stored entries of the factor L (supernodal blocks included).
    pub fn nnz_l(&self) -> usize {
        self.inner.len_val()
    }

    /// True if faer chose the supernodal (BLAS-3) path.
    /// The split of the supernodal elimination tree for `threads`
    /// parallel groups (`None` for a simplicial factor or a tree that does
    /// not split well).
    pub(crate) fn tree_split(&self, threads: usize) -> Option<split::TreeSplit> {
        let SymbolicCholeskyRaw::Supernodal(s) = self.inner.raw() else {
            return None;
        };
        let mut begin = s.supernode_begin().to_vec();
        begin.push(s.nrows());
        split::TreeSplit::new(&begin, |k| s.supernode(k).pattern(), threads)
    }

    pub fn is_supernodal(&self) -> bool {
        matches!(self.inner.raw(), SymbolicCholeskyRaw::Supernodal(_))
    }

    /// Floating-point operations of one numeric factorization,
    /// `Σ_j c_j²` over the column counts `c_j` of L (the usual estimate).
    pub fn flops(&self) -> f64 {
        match self.inner.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => s
                .col_ptr()
                .windows(2)
                .map(|w| {
                    let c = (w[1] - w[0]) as f64;
                    c * c
                })
                .sum(),
            SymbolicCholeskyRaw::Supernodal(s) => {
                let mut flops = 0.0;
                for k in 0..s.n_supernodes() {
                    let width = s.supernode_end()[k] - s.supernode_begin()[k];
                    let below = s.supernode(k).pattern().len();
                    for c in 0..width {
                        let count = (width - c + below) as f64;
                        flops += count * count;
                    }
                }
                flops
            }
        }
    }

    /// The fill-reducing permutation: `perm[i]` is the original index of
    /// the `i`-th pivot.
    pub fn permutation(&self) -> Vec<usize> {
        self.permutations().0
    }

    /// The fill-reducing permutation and its inverse: `perm[k]` is the
    /// original index of the `k`-th pivot, `inv[i]` the pivot of original
    /// index `i`.
    pub fn permutations(&self) -> (Vec<usize>, Vec<usize>) {
        match self.inner.perm() {
            Some(p) => {
                let (fwd, inv) = p.arrays();
                (fwd.to_vec(), inv.to_vec())
            }
            None => ((0..self.n()).collect(), (0..self.n()).collect()),
        }
    }
}

/// The parallel layout of a supernodal block solve
/// ([`SymmetricFactor::solve_split`]).
#[derive(Copy, Clone, Debug, PartialEq, Serialize)]
pub struct SolveSplit {
    /// Groups of subtrees of the elimination tree, one per thread.
    pub groups: usize,
    /// Pivots of the top of the tree (the ancestors of the subtrees),
    /// solved on one thread.
    pub top_pivots: usize,
    /// The modelled time (panel entries of the largest group plus the
    /// top) over that of one thread.
    pub modelled_ratio: f64,
}

/// A numeric LDLᵀ factorization, owning its values and solve workspace.
pub struct SymmetricFactor {
    symbolic: SymbolicFactor,
    values: Vec<f64>,
    pivots: Vec<f64>,
    par: Par,
    scratch: MemBuffer,
    scratch_cols: usize,
    /// The fill-reducing permutation and its inverse (cached by the
    /// block solve).
    perm: Vec<usize>,
    inv: Vec<usize>,
    /// Row-major staging of the block solve.
    rows: Vec<f64>,
}

impl std::fmt::Debug for SymmetricFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SymmetricFactor")
            .field("n", &self.symbolic.n())
            .field("nnz_l", &self.symbolic.nnz_l())
            .finish()
    }
}

impl SymmetricFactor {
    /// Numeric LDLᵀ of `a` (symmetric, both triangles stored, same pattern
    /// as the one analysed). Parallel with all rayon threads.
    pub fn ldlt(symbolic: &SymbolicFactor, a: &SparseMat) -> Result<SymmetricFactor> {
        Self::ldlt_ref(symbolic, a.as_ref())
    }

    /// [`ldlt`](Self::ldlt) of a borrowed matrix (e.g. values computed
    /// into a buffer on a pattern kept elsewhere, without copying the
    /// pattern into an owned matrix first).
    pub fn ldlt_ref(
        symbolic: &SymbolicFactor,
        a: SparseColMatRef<'_, usize, f64>,
    ) -> Result<SymmetricFactor> {
        let mut f = SymmetricFactor {
            symbolic: symbolic.clone(),
            values: vec![0.0; symbolic.nnz_l()],
            pivots: vec![0.0; symbolic.n()],
            par: Par::rayon(0),
            scratch: MemBuffer::new(faer::dyn_stack::StackReq::empty()),
            scratch_cols: 0,
            perm: Vec::new(),
            inv: Vec::new(),
            rows: Vec::new(),
        };
        f.refactor_ref(a)?;
        Ok(f)
    }

    /// Selects sequential kernels (for reproducibility checks and for
    /// running many small factorizations in parallel from outside).
    pub fn sequential(mut self) -> Self {
        self.par = Par::Seq;
        self
    }

    /// Refactors with new values on the same pattern, reusing every
    /// allocation.
    pub fn refactor(&mut self, a: &SparseMat) -> Result<()> {
        self.refactor_ref(a.as_ref())
    }

    /// [`refactor`](Self::refactor) of a borrowed matrix.
    pub fn refactor_ref(&mut self, a: SparseColMatRef<'_, usize, f64>) -> Result<()> {
        let sym = &self.symbolic.inner;
        if a.nrows() != sym.nrows() || a.ncols() != sym.nrows() {
            return Err(CoreError::Dimension {
                what: "matrix to factor".into(),
                rows: a.nrows(),
                cols: a.ncols(),
                expected_rows: sym.nrows(),
                expected_cols: sym.nrows(),
            });
        }
        let req = sym.factorize_numeric_ldlt_scratch::<f64>(self.par, Default::default());
        let mut buf = MemBuffer::try_new(req)
            .map_err(|_| CoreError::Other("out of memory for factorization workspace".into()))?;
        let stack = MemStack::new(&mut buf);
        sym.factorize_numeric_ldlt(
            &mut self.values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            self.par,
            stack,
            Default::default(),
        )
        .map_err(|e| match e {
            faer::linalg::cholesky::ldlt::factor::LdltError::ZeroPivot { index } => {
                // faer's simplicial path can report index = n (1-based)
                let perm = self.symbolic.permutation();
                let k = index.min(perm.len().saturating_sub(1));
                CoreError::ZeroPivot {
                    pivot: k,
                    dof: perm.get(k).copied().unwrap_or(k),
                }
            }
        })?;
        self.extract_pivots();
        Ok(())
    }

    fn extract_pivots(&mut self) {
        match self.symbolic.inner.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let l = simplicial::SimplicialLdltRef::new(s, &self.values);
                let cp = s.col_ptr();
                // the diagonal is the first stored entry of each column
                for (d, &start) in self.pivots.iter_mut().zip(&cp[..s.nrows()]) {
                    *d = l.values()[start];
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let l = supernodal::SupernodalLdltRef::new(s, &self.values);
                for k in 0..s.n_supernodes() {
                    let node = l.supernode(k);
                    let start = node.start();
                    let m = node.val();
                    for c in 0..m.ncols() {
                        self.pivots[start + c] = m[(c, c)];
                    }
                }
            }
        }
    }

    /// How the block solve runs in parallel: `None` on one thread (a
    /// simplicial or small factor, a `sequential()` one, one rayon thread,
    /// or an elimination tree that does not split).
    pub fn solve_split(&self) -> Option<SolveSplit> {
        self.split().map(|t| SolveSplit {
            groups: t.groups.len(),
            top_pivots: t.top_pivots.len(),
            modelled_ratio: t.makespan_ratio,
        })
    }

    /// The tree split the block solve uses, if any (computed, for the
    /// rayon thread count of the caller, on first use).
    fn split(&self) -> Option<&split::TreeSplit> {
        if matches!(self.par, Par::Seq)
            || self.symbolic.nnz_l() < SPLIT_MIN_NNZ
            || !self.symbolic.is_supernodal()
        {
            return None;
        }
        self.symbolic
            .split
            .get_or_init(|| self.symbolic.tree_split(rayon::current_num_threads()))
            .as_ref()
    }

    /// The pivots `D` in elimination order.
    pub fn pivots(&self) -> &[f64] {
        &self.pivots
    }

    /// The symbolic analysis this factor uses.
    pub fn symbolic(&self) -> &SymbolicFactor {
        &self.symbolic
    }

    /// Sylvester inertia. A pivot with `|d| <= rel_tol · max|d|` counts as
    /// zero.
    pub fn inertia(&self, rel_tol: f64) -> Inertia {
        let max = self.pivots.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let tol = rel_tol * max;
        let mut out = Inertia::default();
        for &d in &self.pivots {
            if d.abs() <= tol {
                out.zero += 1;
            } else if d > 0.0 {
                out.positive += 1;
            } else {
                out.negative += 1;
            }
        }
        out
    }

    /// Original DOF indices of the pivots that are negative or within
    /// `rel_tol` of zero (to name the offending DOFs of an indefinite
    /// matrix).
    pub fn nonpositive_pivot_dofs(&self, rel_tol: f64) -> Vec<usize> {
        let max = self.pivots.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let perm = self.symbolic.permutation();
        self.pivots
            .iter()
            .enumerate()
            .filter(|(_, d)| **d <= rel_tol * max)
            .map(|(i, _)| perm[i])
            .collect()
    }

    /// Solves `A X = B` in place for a block of right-hand sides (columns
    /// of `rhs`).
    pub fn solve_in_place(&mut self, rhs: MatMut<'_, f64>) {
        let k = rhs.ncols();
        if k != self.scratch_cols {
            let req = self
                .symbolic
                .inner
                .solve_in_place_scratch::<f64>(k, self.par);
            self.scratch = MemBuffer::new(req);
            self.scratch_cols = k;
        }
        let stack = MemStack::new(&mut self.scratch);
        LdltRef::new(&self.symbolic.inner, &self.values).solve_in_place_with_conj(
            Conj::No,
            rhs,
            self.par,
            stack,
        );
    }

    /// Solves `A X = B` in place for a block of `b` right-hand sides
    /// stored column-major in `rhs` (`n × b`), reading the factor once for
    /// all columns.
    ///
    /// On the simplicial path the block is staged row-major in pivot order,
    /// `x̂_{i,c} = B_{p(i),c}` (one gather that also applies the
    /// fill-reducing permutation), so every entry `l_{ij}` of L updates `b`
    /// contiguous values: the forward sweep `ŷ_i −= l_{ij} ŷ_j` (unit L),
    /// the scaling `ŷ_j /= d_j` and the backward sweep
    /// `x̂_j −= Σ_i l_{ij} x̂_i` each stream L once, instead of once per
    /// column (or per four columns) as the column-major solve does. The
    /// arithmetic per entry is the same substitution. A supernodal factor
    /// is staged the same way and swept panel by panel (`factor::sweeps`:
    /// each row below a supernode is updated, or read, once per supernode
    /// rather than once per column), in groups of at most 8 columns. From
    /// 2·10⁵ entries of L the sweeps run on the subtrees of a split of the
    /// elimination tree, one group per rayon thread ([`Self::solve_split`];
    /// not for a `sequential()` factor), and from 20,000 rows the
    /// permutations in and out run on all threads. The split solve sums
    /// the updates of the tree's top in another order than one thread, so
    /// the two agree to rounding, not bit for bit.
    pub fn solve_block_in_place(&mut self, rhs: &mut [f64], b: usize) {
        let n = self.symbolic.n();
        assert_eq!(rhs.len(), n * b, "rhs must be n × b");
        if b == 0 {
            return;
        }
        if b > sweeps::MAX_WIDTH && self.symbolic.is_supernodal() {
            // wider blocks in groups (the supernodal sweeps hold B
            // values per row in registers)
            let groups = b.div_ceil(sweeps::MAX_WIDTH);
            let mut c0 = 0;
            for g in 0..groups {
                let w = (b - c0).div_ceil(groups - g);
                self.solve_block_in_place(&mut rhs[c0 * n..(c0 + w) * n], w);
                c0 += w;
            }
            return;
        }
        if self.perm.len() != n {
            (self.perm, self.inv) = self.symbolic.permutations();
        }
        let par = !matches!(self.par, Par::Seq) && n >= PAR_PERMUTE_MIN;
        let mut x = std::mem::take(&mut self.rows);
        x.resize(n * b, 0.0);
        gather(&self.perm, rhs, &mut x, b, par);
        match self.symbolic.inner.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let (cp, ri, lv) = (s.col_ptr(), s.row_idx(), &self.values[..]);
                #[cfg(target_arch = "x86_64")]
                if crate::cpu::has_avx2_fma() {
                    // SAFETY: the CPU has the features
                    unsafe { block_ldlt_sweeps_avx(cp, ri, lv, &mut x, b) };
                } else {
                    block_ldlt_sweeps_any(cp, ri, lv, &mut x, b);
                }
                #[cfg(not(target_arch = "x86_64"))]
                block_ldlt_sweeps_any(cp, ri, lv, &mut x, b);
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let l = supernodal::SupernodalLdltRef::new(s, &self.values);
                sweeps::solve(l, &self.pivots, &mut x, b, self.split());
            }
        }
        scatter(&self.perm, &self.inv, &x, rhs, b, par);
        self.rows = x;
    }

    /// Solves `A x = b` in place for one vector.
    pub fn solve_vec(&mut self, x: &mut [f64]) {
        let n = x.len();
        self.solve_in_place(MatMut::from_column_major_slice_mut(x, n, 1));
    }
}

/// From this many rows the block solve permutes its right-hand sides in
/// and out on all threads (random reads of the columns, latency-bound).
const PAR_PERMUTE_MIN: usize = 20_000;

/// Rows per task of the parallel permutations.
const PERMUTE_ROWS: usize = 8192;

/// `x` (row-major, `b` values per row, pivot order) ← `rhs` (column-major
/// `n × b`, original order): `x[i] = rhs[perm[i]]`.
fn gather(perm: &[usize], rhs: &[f64], x: &mut [f64], b: usize, par: bool) {
    let n = perm.len();
    let rows = |(k, xc): (usize, &mut [f64])| {
        for (ii, row) in xc.chunks_exact_mut(b).enumerate() {
            let p = perm[k * PERMUTE_ROWS + ii];
            for (c, v) in row.iter_mut().enumerate() {
                *v = rhs[p + c * n];
            }
        }
    };
    if par {
        x.par_chunks_mut(PERMUTE_ROWS * b)
            .enumerate()
            .for_each(rows);
    } else {
        x.chunks_mut(PERMUTE_ROWS * b).enumerate().for_each(rows);
    }
}

/// `rhs` ← `x`, the inverse of [`gather`]: `rhs[j] = x[inv[j]]`, each
/// task writing a range of rows of every column (in parallel), or
/// `rhs[perm[i]] = x[i]` (on one thread, reading `x` in order).
fn scatter(perm: &[usize], inv: &[usize], x: &[f64], rhs: &mut [f64], b: usize, par: bool) {
    let n = perm.len();
    if !par {
        for (i, &p) in perm.iter().enumerate() {
            for c in 0..b {
                rhs[p + c * n] = x[i * b + c];
            }
        }
        return;
    }
    // per task, its row range of each of the b columns
    let mut tasks: Vec<Vec<&mut [f64]>> =
        (0..n.div_ceil(PERMUTE_ROWS)).map(|_| Vec::new()).collect();
    for col in rhs.chunks_mut(n) {
        for (t, part) in tasks.iter_mut().zip(col.chunks_mut(PERMUTE_ROWS)) {
            t.push(part);
        }
    }
    tasks.into_par_iter().enumerate().for_each(|(k, mut cols)| {
        let j0 = k * PERMUTE_ROWS;
        for jj in 0..cols[0].len() {
            let row = &x[inv[j0 + jj] * b..][..b];
            for (col, &v) in cols.iter_mut().zip(row) {
                col[jj] = v;
            }
        }
    });
}

/// A supernodal block solve runs on the subtrees of a [`split::TreeSplit`]
/// in parallel from this many stored entries of `L` (below, one thread:
/// the fork and join would cost more than the sweeps).
const SPLIT_MIN_NNZ: usize = 200_000;

/// [`block_ldlt_sweeps_any`] compiled for AVX2/FMA CPUs: the same loops,
/// the compiler's vectorization of the `B`-wide row updates then uses
/// 256-bit registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_ldlt_sweeps_avx(cp: &[usize], ri: &[usize], lv: &[f64], x: &mut [f64], b: usize) {
    block_ldlt_sweeps_any(cp, ri, lv, x, b);
}

/// [`block_ldlt_sweeps`] for any block width (a fixed-width instance for
/// `b ≤ 8`).
#[inline(always)]
fn block_ldlt_sweeps_any(cp: &[usize], ri: &[usize], lv: &[f64], x: &mut [f64], b: usize) {
    match b {
        1 => block_ldlt_sweeps::<1>(cp, ri, lv, x),
        2 => block_ldlt_sweeps::<2>(cp, ri, lv, x),
        3 => block_ldlt_sweeps::<3>(cp, ri, lv, x),
        4 => block_ldlt_sweeps::<4>(cp, ri, lv, x),
        5 => block_ldlt_sweeps::<5>(cp, ri, lv, x),
        6 => block_ldlt_sweeps::<6>(cp, ri, lv, x),
        7 => block_ldlt_sweeps::<7>(cp, ri, lv, x),
        8 => block_ldlt_sweeps::<8>(cp, ri, lv, x),
        _ => block_ldlt_sweeps_dyn(cp, ri, lv, x, b),
    }
}

/// `x ← L⁻ᵀ D⁻¹ L⁻¹ x` for a simplicial LDLᵀ factor in compressed columns
/// (`d_j` stored first in column `j`, then the entries of the unit lower
/// L) and a row-major block `x` of `B` columns in pivot order.
#[inline(always)]
fn block_ldlt_sweeps<const B: usize>(cp: &[usize], ri: &[usize], lv: &[f64], x: &mut [f64]) {
    let n = cp.len() - 1;
    for j in 0..n {
        let xj: [f64; B] = x[j * B..(j + 1) * B].try_into().expect("B values");
        for k in cp[j] + 1..cp[j + 1] {
            let (i, l) = (ri[k], lv[k]);
            let xi = &mut x[i * B..(i + 1) * B];
            for c in 0..B {
                xi[c] -= l * xj[c];
            }
        }
    }
    for j in (0..n).rev() {
        let d = 1.0 / lv[cp[j]];
        let mut acc = [0.0f64; B];
        for k in cp[j] + 1..cp[j + 1] {
            let (i, l) = (ri[k], lv[k]);
            let xi = &x[i * B..(i + 1) * B];
            for c in 0..B {
                acc[c] += l * xi[c];
            }
        }
        let xj = &mut x[j * B..(j + 1) * B];
        for c in 0..B {
            xj[c] = xj[c] * d - acc[c];
        }
    }
}

/// [`block_ldlt_sweeps`] for a block width known only at run time.
#[inline(always)]
fn block_ldlt_sweeps_dyn(cp: &[usize], ri: &[usize], lv: &[f64], x: &mut [f64], b: usize) {
    let n = cp.len() - 1;
    let mut tmp = vec![0.0f64; b];
    for j in 0..n {
        tmp.copy_from_slice(&x[j * b..(j + 1) * b]);
        for k in cp[j] + 1..cp[j + 1] {
            let (i, l) = (ri[k], lv[k]);
            for (xi, xj) in x[i * b..(i + 1) * b].iter_mut().zip(&tmp) {
                *xi -= l * xj;
            }
        }
    }
    for j in (0..n).rev() {
        let d = 1.0 / lv[cp[j]];
        tmp.fill(0.0);
        for k in cp[j] + 1..cp[j + 1] {
            let (i, l) = (ri[k], lv[k]);
            for (a, xi) in tmp.iter_mut().zip(&x[i * b..(i + 1) * b]) {
                *a += l * xi;
            }
        }
        for (xj, a) in x[j * b..(j + 1) * b].iter_mut().zip(&tmp) {
            *xj = *xj * d - a;
        }
    }
}
