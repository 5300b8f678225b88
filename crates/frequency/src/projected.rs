//! Fast frequency response by **second-order Galerkin projection**: modal
//! superposition with residual correction, keeping the coupling that a
//! non-proportional `D` puts between the modes, and valid for
//! free-floating structures (rigid-body modes) and any damping.
//!
//! # The maths
//!
//! Take a basis `V` (`n × r`, `r ≪ n`) of
//!
//! - the **undamped modes** `K φ_j = ω_j² M φ_j` of the structure (from
//!   `dashpot-modal`), rigid-body modes (`ω_j ≈ 0`) included, and
//! - optionally some **unit vectors** `e_d` ([`ProjectionParams::keep_dofs`]):
//!   the virtual DOFs of a controller, whose dashpots to virtual ground are
//!   far from proportional and whose motion no low undamped mode carries
//!   (on the test closed loop they take the error from 2.7e-2 to 9e-4);
//! - the **residual (static) correction vectors**
//!   `X = P(s₀)⁻¹ [B_in, H_outᵀ]`, `P(s₀) = s₀²M + s₀D + K`, at a real
//!   expansion point `s₀ ≥ 0` (`s₀² = −σ` for the modal solve's shift
//!   `σ ≤ 0`, so `P(s₀) = K − σM + s₀D`, which is positive definite even
//!   when `K` is singular). The output vectors are added only where the
//!   outputs differ from the inputs (duplicates are dropped by rank).
//!
//! orthonormalised in the inner product of `W = P(s₀)` — symmetric
//! positive definite, and the modes are already nearly orthogonal in it —
//! a block at a time (modes and kept DOFs, then the residual vectors):
//! block Gram–Schmidt with Cholesky-QR, twice, one sparse product `W X`
//! per block and dense tall-skinny products for the Gram matrices and
//! projections; a nearly dependent column is decided on the vector itself.
//! The reduced system is
//!
//! $$ M_r = V^\top M V,\quad D_r = V^\top D V,\quad K_r = V^\top K V,
//!    \qquad H(s) \approx H_{out}(s)\, V\,(s^2 M_r + s D_r + K_r)^{-1} V^\top B_{in}, $$
//!
//! one dense `r × r` complex solve per frequency. For proportional damping
//! and `V` = modes only this *is* classical modal superposition
//! `Σ φφᵀ/(ω_j² − ω² + 2jζ_jω_jω)`; with a non-proportional `D` (dashpots,
//! a controller) the full `D_r` keeps the modal coupling that diagonal
//! modal damping throws away. Adding `X` is the residual correction:
//!
//! - **Exact at `s₀`.** If `P(s₀)⁻¹B ∈ span V`, the Galerkin solution at
//!   `s = s₀` is the exact one (`x = V y` solves `Vᵀ P V y = Vᵀ B` uniquely),
//!   for any `D`; the truncated high modes' quasi-static share — which
//!   dominates away from resonance — is therefore in the basis, as in the
//!   classical static correction `K⁻¹B − Σ_kept φφᵀB/ω²` (`s₀ = 0`).
//! - **Rigid-body modes** are ordinary columns of `V`: at `ω > 0` the
//!   reduced `−ω²M_r + jωD_r + K_r` is regular even though `K_r` is
//!   singular. (Damped modal superposition, [`crate::frf::ModalFrf`],
//!   divides by `a = φᵀ(2λM + D)φ`, which vanishes for an undamped
//!   rigid-body mode: that is why it fails on free-floating stations.)
//! - **Error**: the projection is exact on `span V`; the error at ω comes
//!   from the truncated modes' dynamic amplification beyond their static
//!   share, `O(ω²/ω_{r+1}²)` relative to it. It is measured against the
//!   direct solve with [`crate::frf::compare`].
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::frf::{Input, Output, Quantity};
//! use dashpot_frequency::projected::{ProjectedFrf, ProjectionParams};
//! use faer::c64;
//! // two free masses joined by a spring and a dashpot, no modes supplied:
//! // the basis is the residual vector alone, exact at s0
//! let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! let m = p.assemble([(0, 0, 1.0), (1, 1, 2.0)]);
//! let d = p.assemble([(0, 0, 0.1), (0, 1, -0.1), (1, 0, -0.1), (1, 1, 0.1)]);
//! let k = p.assemble([(0, 0, 4.0), (0, 1, -4.0), (1, 0, -4.0), (1, 1, 4.0)]);
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(2), m, d, k);
//! let out = [Output::Dof(0, Quantity::Displacement)];
//! let model = ProjectedFrf::new(&sys, &[], &[Input::Dof(0)], &out,
//!     &ProjectionParams { expansion: 0.5, ..Default::default() }).unwrap();
//! // exact at s0 = 0.5: x0 = [P(0.5)^{-1}]_00
//! let (a, b, c) = (0.25 + 0.05 + 4.0, -0.05 - 4.0, 0.5 + 0.05 + 4.0);
//! let exact = c / (a * c - b * b);
//! assert!((model.eval(c64::new(0.5, 0.0)).unwrap()[0].re - exact).abs() < 1e-12);
//! ```
use std::time::Instant;

use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{self, SparseMat};
use dashpot_core::{tall, SecondOrderSystem};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat, MatMut, MatRef, Par};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{FrequencyError, Result};
use crate::frf::{check_omegas, selection, Frf, FrfInfo, FrfMethod, Input, Output};
use crate::pencil::Pencil;

/// Options of the projection.
#[derive(Clone, Debug)]
pub struct ProjectionParams {
    /// Real expansion point `s₀ ≥ 0` of the residual vectors (module docs);
    /// `sqrt(−σ)` for a modal solve at shift `σ < 0`.
    pub expansion: f64,
    /// Add the residual correction vectors `P(s₀)⁻¹[B_in, H_outᵀ]`
    /// (`false` leaves plain modal superposition with full `D_r`).
    pub residual_vectors: bool,
    /// DOFs kept exactly, as unit vectors `e_d` in the basis: the virtual
    /// DOFs of a controller, whose large virtual damping (a dashpot to
    /// virtual ground) the undamped modes do not represent.
    pub keep_dofs: Vec<usize>,
    /// A candidate whose `W`-norm after orthogonalisation falls below this
    /// fraction of its norm before is linearly dependent and dropped (so is
    /// one whose remainder is at the rounding level of its
    /// orthogonalisation, `16 ε √(Σ |W_ii| x_i²)` relative, if larger).
    pub drop_tol: f64,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        ProjectionParams {
            expansion: 0.0,
            residual_vectors: true,
            keep_dofs: Vec::new(),
            drop_tol: 1e-10,
        }
    }
}

/// What the projection built.
#[derive(Clone, Debug, Serialize)]
pub struct ProjectionInfo {
    pub n: usize,
    /// Mode vectors offered / kept in the basis.
    pub modes_offered: usize,
    pub modes_kept: usize,
    /// Unit vectors of [`ProjectionParams::keep_dofs`] kept.
    pub dofs_kept: usize,
    /// Residual correction vectors offered / kept.
    pub residual_offered: usize,
    pub residual_kept: usize,
    /// Dimension `r` of the reduced system.
    pub dimension: usize,
    /// The expansion point `s₀`.
    pub expansion: f64,
    /// Time to build the basis and the reduced matrices.
    pub seconds: f64,
}

/// A reduced second-order system `(M_r, D_r, K_r)` with projected inputs
/// and outputs, for any real basis `V` (shared by this module and
/// [`crate::krylov`]).
#[derive(Clone, Debug)]
pub(crate) struct Reduced {
    pub(crate) mr: Mat<f64>,
    pub(crate) dr: Mat<f64>,
    pub(crate) kr: Mat<f64>,
    /// `Vᵀ B_in` (`r × inputs`).
    pub(crate) bin: Mat<f64>,
    /// `[H_a V, H_v V, H_d V]` (`outputs × r` each).
    pub(crate) out: [Mat<f64>; 3],
}

impl Reduced {
    pub(crate) fn dimension(&self) -> usize {
        self.mr.nrows()
    }

    /// The reduced solution `y(s) = (s²M_r + sD_r + K_r)⁻¹ Vᵀ B_in`
    /// (`r × inputs`), one dense LU with partial pivoting.
    pub(crate) fn solve(&self, s: c64) -> Mat<c64> {
        let r = self.dimension();
        let s2 = s * s;
        let a = Mat::<c64>::from_fn(r, r, |i, j| {
            s2 * self.mr[(i, j)] + s * self.dr[(i, j)] + c64::new(self.kr[(i, j)], 0.0)
        });
        let mut y =
            Mat::<c64>::from_fn(r, self.bin.ncols(), |k, i| c64::new(self.bin[(k, i)], 0.0));
        if r > 0 {
            a.partial_piv_lu().solve_in_place(y.as_mut());
        }
        y
    }

    /// `H(s) = H_out(s) V y` (outputs × inputs, row-major) from a reduced
    /// solution `y` of [`Self::solve`].
    ///
    /// # Errors
    /// A non-finite value (the reduced pencil singular at `s`).
    pub(crate) fn output(&self, s: c64, y: &Mat<c64>) -> Result<Vec<c64>> {
        let (no, ni) = (self.out[0].nrows(), self.bin.ncols());
        let s2 = s * s;
        let mut h = vec![c64::new(0.0, 0.0); no * ni];
        for o in 0..no {
            for k in 0..self.dimension() {
                let c = s2 * self.out[0][(o, k)] + s * self.out[1][(o, k)] + self.out[2][(o, k)];
                for i in 0..ni {
                    h[o * ni + i] += c * y[(k, i)];
                }
            }
        }
        if h.iter().any(|z| !z.is_finite()) {
            return Err(FrequencyError::Factorization {
                at: format!("s = {s}"),
                reason: "the reduced s^2 Mr + s Dr + Kr is singular".into(),
            });
        }
        Ok(h)
    }
}

/// The reduced model `(M_r, D_r, K_r)` with projected inputs and outputs.
#[derive(Clone, Debug)]
pub struct ProjectedFrf {
    inputs: Vec<Input>,
    outputs: Vec<Output>,
    reduced: Reduced,
    pub info: ProjectionInfo,
}

/// Rounding margin of a Gram-matrix pivot (columns of unit `W`-norm).
/// A pivot `d_j` of the block Cholesky is the squared `W`-norm of column
/// `j` after orthogonalisation, computed from inner products: its
/// absolute error is a few `c·ε` (far below this margin), so a pivot
/// farther than this from `tol²` decides keep/drop as the vector itself
/// would, and a kept pivot `≥ GRAM_MARGIN` bounds the block's condition
/// (`κ² ≤ c / GRAM_MARGIN`): Cholesky-QR loses at most `ε κ² ≈ 10⁻⁷` of
/// orthogonality, which the second pass restores to `ε`. A pivot within
/// the margin (a nearly dependent column) is decided on the vector.
const GRAM_MARGIN: f64 = 1e-8;

/// Largest `‖T‖₁` (column sums of `|T|`) for which `W X T` is formed as
/// `(W X) T` instead of re-applying `W`: the rounding error of the stored
/// `W X` is carried into `W X T` amplified by at most `‖T‖₁`, so up to
/// this factor the update is as accurate as a fresh product.
const UPDATE_AMPLIFICATION: f64 = 4.0;

/// A column (unit `W`-norm) is also dropped when its `W`-norm after
/// orthogonalisation is below `ROUNDING_FLOOR · ε √(Σ |W_ii| x_i²)`: the
/// `W`-norm of the rounding `≈ ε |x_i|` that subtracting its projection
/// leaves when the projection is most of it. What remains below that is
/// rounding, not a direction: a residual vector `P(s₀)⁻¹b` of a
/// free-floating station is mostly rigid-body motion of size `1/s₀²`, and
/// a copy of one (an output at an input DOF) leaves `≈ 2·10⁻¹⁰` of noise
/// on the medium station, at the plain `tol = 10⁻¹⁰`.
const ROUNDING_FLOOR: f64 = 16.0;

/// Column-major `n × (len / n)` view of a growing buffer.
fn view(buf: &[f64], n: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(buf, n, buf.len() / n.max(1))
}

/// `Y = Aᵀ X` (`= A X` for the symmetric `W`, `M`, `D`, `K`, stored with
/// both triangles) for a CSC `A` and a dense block `X` (`n × b`): one pass
/// over `A` for all `b` columns, `y_{j,·} = Σ_k A_{kj} x_{k,·}`, with `X` staged row-major so
/// each entry of `A` updates `b` contiguous values; output row chunks in
/// parallel. (faer's sparse × dense product runs one column at a time,
/// sequentially.)
fn sym_spmm(a: &SparseMat, x: MatRef<'_, f64>, mut y: MatMut<'_, f64>) {
    let (n, b) = (x.nrows(), x.ncols());
    assert_eq!((a.nrows(), a.ncols()), (n, n));
    assert_eq!((y.nrows(), y.ncols()), (n, b));
    if b == 0 || n == 0 {
        return;
    }
    let mut xr = vec![0.0; n * b];
    xr.par_chunks_mut(tall::ROW_CHUNK * b)
        .enumerate()
        .for_each(|(c, rows)| {
            let i0 = c * tall::ROW_CHUNK;
            for k in 0..b {
                for (i, row) in rows.chunks_mut(b).enumerate() {
                    row[k] = x[(i0 + i, k)];
                }
            }
        });
    let (cp, ri, val) = (a.symbolic().col_ptr(), a.symbolic().row_idx(), a.val());
    tall::row_chunks(y.as_mut())
        .into_par_iter()
        .enumerate()
        .for_each(|(c, mut yc)| {
            let j0 = c * tall::ROW_CHUNK;
            let mut acc = vec![0.0; b];
            for jl in 0..yc.nrows() {
                let j = j0 + jl;
                acc.iter_mut().for_each(|v| *v = 0.0);
                for p in cp[j]..cp[j + 1] {
                    let (av, row) = (val[p], &xr[ri[p] * b..(ri[p] + 1) * b]);
                    acc.iter_mut().zip(row).for_each(|(o, xv)| *o += av * xv);
                }
                for (k, v) in acc.iter().enumerate() {
                    yc[(jl, k)] = *v;
                }
            }
        });
}

/// `AᵀB` for tall-skinny `A`, `B`.
fn inner(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut h = Mat::<f64>::zeros(a.ncols(), b.ncols());
    tall::inner(a, b, h.as_mut(), Par::rayon(0));
    h
}

/// `X S` for tall-skinny `X`.
fn times(x: MatRef<'_, f64>, s: MatRef<'_, f64>) -> Mat<f64> {
    let mut y = Mat::<f64>::zeros(x.nrows(), s.ncols());
    tall::combine(x, s, y.as_mut(), Par::rayon(0));
    y
}

/// The verdict on one column of a block Cholesky-QR.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Pivot {
    Keep,
    Drop,
    /// Within [`GRAM_MARGIN`] of the drop threshold: decide on the vector.
    Unsure,
}

/// Cholesky `G = L Lᵀ` of the kept columns of a symmetric `c × c` Gram
/// matrix, in column order: column `j`'s pivot
/// `d_j = G_jj − Σ_{k kept, k<j} L_jk²` is its squared norm after
/// orthogonalisation against the kept columns before it; it is kept when
/// `d_j > tol_j² + GRAM_MARGIN`, dropped when `d_j < tol_j² − GRAM_MARGIN`,
/// and the factorization stops at the first [`Pivot::Unsure`] column.
/// Returns the verdicts (up to and including the stop) and `T = L⁻ᵀ` as a
/// `c × kept` matrix (zero rows for dropped and unprocessed columns), so
/// that `X T` are the orthonormalised kept columns.
fn cholesky_in_order(g: &Mat<f64>, tol2: &[f64]) -> (Vec<Pivot>, Mat<f64>) {
    let c = g.nrows();
    let mut l = Mat::<f64>::zeros(c, c);
    let mut verdict = Vec::with_capacity(c);
    let mut kept: Vec<usize> = Vec::new();
    for j in 0..c {
        let d = g[(j, j)] - kept.iter().map(|&k| l[(j, k)] * l[(j, k)]).sum::<f64>();
        let v = if d > tol2[j] + GRAM_MARGIN {
            Pivot::Keep
        } else if d < tol2[j] - GRAM_MARGIN {
            Pivot::Drop
        } else {
            Pivot::Unsure
        };
        verdict.push(v);
        match v {
            Pivot::Unsure => break,
            Pivot::Drop => continue,
            Pivot::Keep => {}
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in j + 1..c {
            let s = g[(i, j)] - kept.iter().map(|&k| l[(i, k)] * l[(j, k)]).sum::<f64>();
            l[(i, j)] = s / ljj;
        }
        kept.push(j);
    }
    // T = L_kk^{-T} (upper triangular in the kept indices), by columns:
    // L_kkᵀ T = I, back substitution
    let k = kept.len();
    let mut t = Mat::<f64>::zeros(c, k);
    for col in 0..k {
        for a in (0..=col).rev() {
            let ja = kept[a];
            let rhs = if a == col { 1.0 } else { 0.0 };
            let s: f64 = (a + 1..=col)
                .map(|b| l[(kept[b], ja)] * t[(kept[b], col)])
                .sum();
            t[(ja, col)] = (rhs - s) / l[(ja, ja)];
        }
    }
    (verdict, t)
}

/// Largest column sum of `|T|`.
fn norm1(t: &Mat<f64>) -> f64 {
    (0..t.ncols())
        .map(|j| (0..t.nrows()).map(|i| t[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Symmetrises a square matrix in place (`(A + Aᵀ)/2`).
fn symmetrise(a: &mut Mat<f64>) {
    for j in 0..a.ncols() {
        for i in 0..j {
            let s = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = s;
            a[(j, i)] = s;
        }
    }
}

/// `W`-orthonormal basis under construction (`W` SPD): `V` and `W V`
/// stored column-major, grown a block at a time.
struct Basis<'a> {
    w: &'a SparseMat,
    n: usize,
    v: Vec<f64>,
    wv: Vec<f64>,
    tol: f64,
    /// `|W_ii|`, for the rounding level of a subtraction ([`ROUNDING_FLOOR`]).
    wdiag: Vec<f64>,
}

impl Basis<'_> {
    fn new(w: &SparseMat, tol: f64) -> Basis<'_> {
        Basis {
            w,
            n: w.nrows(),
            v: Vec::new(),
            wv: Vec::new(),
            tol,
            wdiag: sparse::diagonal(w).iter().map(|d| d.abs()).collect(),
        }
    }

    fn r(&self) -> usize {
        self.v.len() / self.n.max(1)
    }

    /// `X ← X − V C`, `W X ← W X − (W V) C` with `C = (W V)ᵀ X = Vᵀ W X`:
    /// one classical Gram–Schmidt pass against the basis. `W X` is
    /// updated algebraically; that is sound in the second pass, where `X`
    /// is already orthogonal to `V` to rounding and `C` is of rounding
    /// size (the first pass applies `W` afresh after it, [`Self::push`]).
    fn project_out(&self, x: &mut Mat<f64>, wx: &mut Mat<f64>) {
        if self.r() == 0 || x.ncols() == 0 {
            return;
        }
        let (v, wv) = (view(&self.v, self.n), view(&self.wv, self.n));
        let c = inner(wv, x.as_ref());
        tall::subtract(v, c.as_ref(), x.as_mut(), Par::rayon(0));
        tall::subtract(wv, c.as_ref(), wx.as_mut(), Par::rayon(0));
    }

    fn append(&mut self, y: MatRef<'_, f64>, wy: MatRef<'_, f64>) {
        for j in 0..y.ncols() {
            self.v.extend(y.col(j).iter());
            self.wv.extend(wy.col(j).iter());
        }
    }

    /// `X T` and `W X T`: the latter as `(W X) T` while `‖T‖₁` is small
    /// enough ([`UPDATE_AMPLIFICATION`]), else `W` is applied again.
    fn transform(&self, x: &Mat<f64>, wx: &Mat<f64>, t: &Mat<f64>) -> (Mat<f64>, Mat<f64>) {
        let y = times(x.as_ref(), t.as_ref());
        let wy = if norm1(t) <= UPDATE_AMPLIFICATION {
            times(wx.as_ref(), t.as_ref())
        } else {
            let mut wy = Mat::<f64>::zeros(self.n, y.ncols());
            sym_spmm(self.w, y.as_ref(), wy.as_mut());
            wy
        };
        (y, wy)
    }

    /// `W`-orthonormalises the columns of `x` in order against the basis
    /// and appends the independent ones: column `j` is dropped when its
    /// `W`-norm after orthogonalisation against the basis and the kept
    /// columns before it is at most `tol ×` its norm before. Returns the
    /// verdict per column.
    ///
    /// Blocked Gram–Schmidt with Cholesky-QR, twice (BCGS2): one sparse
    /// product `W X` for the whole block, Gram and projections as dense
    /// tall-skinny products. A column whose Gram pivot cannot decide
    /// (within [`GRAM_MARGIN`] of `tol²`) is orthogonalised on its own
    /// ([`Self::push_one`]), and the columns after it as a new block.
    ///
    /// # Errors
    /// `W` not positive on a column (`xᵀ W x ≤ 0`).
    fn push(&mut self, mut x: Mat<f64>) -> Result<Vec<bool>> {
        let (n, c0) = (self.n, x.ncols());
        let mut wx = Mat::<f64>::zeros(n, c0);
        sym_spmm(self.w, x.as_ref(), wx.as_mut());
        // unit W-norm first, so the threshold is tol relative to `before`
        for j in 0..c0 {
            let before: f64 = x
                .col(j)
                .iter()
                .zip(wx.col(j).iter())
                .map(|(a, b)| a * b)
                .sum();
            if before.is_nan() || before <= 0.0 {
                return Err(FrequencyError::Parameter {
                    name: "expansion".into(),
                    reason: format!(
                        "P(s0) = s0^2 M + s0 D + K is not positive definite on a basis vector (x^T P x = {before:e}); \
                         use s0 > 0 for a free-floating structure"
                    ),
                });
            }
            let s = 1.0 / before.sqrt();
            x.col_mut(j).iter_mut().for_each(|v| *v *= s);
            wx.col_mut(j).iter_mut().for_each(|v| *v *= s);
        }
        // the drop threshold per column: tol, or the rounding level of
        // orthogonalising it, ε √(Σ |W_ii| x_i²), if that is larger
        let tol2: Vec<f64> = (0..c0)
            .map(|j| {
                let e: f64 = x
                    .col(j)
                    .iter()
                    .zip(&self.wdiag)
                    .map(|(v, d)| d * v * v)
                    .sum();
                let floor = ROUNDING_FLOOR * f64::EPSILON * e.sqrt();
                self.tol.max(floor).powi(2)
            })
            .collect();
        let mut kept = Vec::with_capacity(c0);
        let mut start = 0;
        while start < c0 {
            let cols = c0 - start;
            let mut xb = x.as_ref().subcols(start, cols).to_owned();
            let mut wxb = wx.as_ref().subcols(start, cols).to_owned();
            // pass 1: against the basis, then Cholesky-QR of the block.
            // The projection can remove most of a column (a residual
            // vector is mostly modes), and `W X` carries the rounding of
            // the whole column (`ε |W||x|`, large on rigid-body modes at a
            // small s0): `W` is applied afresh to what is left, so the
            // Gram pivots are accurate relative to it (today's per-vector
            // semantics)
            if self.r() > 0 {
                self.project_out(&mut xb, &mut wxb);
                sym_spmm(self.w, xb.as_ref(), wxb.as_mut());
            }
            let mut g = inner(xb.as_ref(), wxb.as_ref());
            symmetrise(&mut g);
            let (verdict, t) = cholesky_in_order(&g, &tol2[start..]);
            let (mut y, mut wy) = self.transform(&xb, &wxb, &t);
            // pass 2: again against the basis, and a (near-identity)
            // Cholesky-QR of the result
            self.project_out(&mut y, &mut wy);
            let mut g2 = inner(y.as_ref(), wy.as_ref());
            symmetrise(&mut g2);
            let (v2, t2) = cholesky_in_order(&g2, &vec![0.0; g2.nrows()]);
            let done = verdict.iter().filter(|v| **v != Pivot::Unsure).count();
            if v2.iter().all(|v| *v == Pivot::Keep) && (0..g2.nrows()).all(|k| g2[(k, k)] > 0.5) {
                let (y, wy) = self.transform(&y, &wy, &t2);
                self.append(y.as_ref(), wy.as_ref());
                kept.extend(verdict[..done].iter().map(|v| *v == Pivot::Keep));
            } else {
                // pass 1 left the block far from orthonormal (cannot happen
                // with pivots above GRAM_MARGIN; kept as a safe path)
                for j in 0..done {
                    let x = xb.col(j).iter().copied().collect();
                    kept.push(self.push_one(x, tol2[start + j]));
                }
            }
            if done < cols {
                let x = xb.col(done).iter().copied().collect();
                kept.push(self.push_one(x, tol2[start + done]));
            }
            start += done + 1;
        }
        Ok(kept)
    }

    /// One column of unit `W`-norm (possibly already partly
    /// orthogonalised), decided on the vector itself: two Gram–Schmidt
    /// passes, then `W x` applied afresh for its norm `after`; dropped when
    /// `after² ≤ tol2`.
    fn push_one(&mut self, mut x: Vec<f64>, tol2: f64) -> bool {
        let n = self.n;
        for _pass in 0..2 {
            if self.r() == 0 {
                break;
            }
            let xm = MatMut::from_column_major_slice_mut(&mut x, n, 1);
            let c = inner(view(&self.wv, n), xm.as_ref());
            tall::subtract(view(&self.v, n), c.as_ref(), xm, Par::rayon(0));
        }
        let mut wx = vec![0.0; n];
        sparse::sym_matvec(self.w.as_ref(), &x, &mut wx);
        let after: f64 = x.iter().zip(&wx).map(|(a, b)| a * b).sum();
        if after.is_nan() || after <= tol2 {
            return false;
        }
        let inv = 1.0 / after.sqrt();
        self.v.extend(x.iter().map(|v| v * inv));
        self.wv.extend(wx.iter().map(|v| v * inv));
        true
    }
}

/// `Vᵀ A V` for any square sparse `A`: one block product `Aᵀ V` and one
/// tall-skinny `(Aᵀ V)ᵀ V = Vᵀ A V` (`av` is the `n × r` scratch).
fn reduce(a: &SparseMat, v: MatRef<'_, f64>, av: &mut Mat<f64>) -> Mat<f64> {
    sym_spmm(a, v, av.as_mut());
    inner(av.as_ref(), v)
}

impl ProjectedFrf {
    /// Builds the basis (module docs) from `modes` (any vectors; the
    /// undamped modes of `(K, M)`, rigid-body modes included) and the
    /// residual vectors at `params.expansion`, and the reduced matrices.
    ///
    /// # Errors
    /// Bad channels, a mode of the wrong length, or `P(s₀)` singular or
    /// not positive definite (for instance `s₀ = 0` on a free-floating
    /// structure).
    pub fn new(
        sys: &SecondOrderSystem,
        modes: &[&[f64]],
        inputs: &[Input],
        outputs: &[Output],
        params: &ProjectionParams,
    ) -> Result<ProjectedFrf> {
        sys.validate_structure()?;
        let t0 = Instant::now();
        let n = sys.n();
        let sel = selection(sys, inputs, outputs)?;
        let s0 = params.expansion;
        if !s0.is_finite() || s0 < 0.0 {
            return Err(FrequencyError::Parameter {
                name: "expansion".into(),
                reason: format!("s0 = {s0} must be finite and >= 0"),
            });
        }
        if let Some((j, m)) = modes.iter().enumerate().find(|(_, m)| m.len() != n) {
            return Err(FrequencyError::Parameter {
                name: "modes".into(),
                reason: format!("mode {j} has {} entries, the system {n}", m.len()),
            });
        }
        if let Some(&d) = params.keep_dofs.iter().find(|&&d| d >= n) {
            return Err(FrequencyError::Selection {
                what: "kept DOF".into(),
                index: d,
                available: n,
            });
        }
        let w = Pencil::new(sys).real(s0);
        let mut basis = Basis::new(&w, params.drop_tol);
        // one block: the modes, then the kept DOFs' unit vectors
        let nm = modes.len();
        let first = Mat::from_fn(n, nm + params.keep_dofs.len(), |i, j| {
            if j < nm {
                modes[j][i]
            } else {
                f64::from(u8::from(params.keep_dofs[j - nm] == i))
            }
        });
        let kept = basis.push(first)?;
        let modes_kept = kept[..nm].iter().filter(|k| **k).count();
        let dofs_kept = kept[nm..].iter().filter(|k| **k).count();
        // residual vectors: P(s0)^{-1} [B_in, output coefficient vectors]
        let mut rhs: Vec<Vec<f64>> = (0..inputs.len())
            .map(|i| (0..n).map(|d| sel.bin[(d, i)]).collect())
            .collect();
        for row in &sel.rows {
            for q in 0..3 {
                if row.iter().any(|(_, c)| c[q] != 0.0) {
                    let mut x = vec![0.0; n];
                    for &(d, c) in row {
                        x[d] += c[q];
                    }
                    rhs.push(x);
                }
            }
        }
        let residual_offered = if params.residual_vectors {
            rhs.len()
        } else {
            0
        };
        let mut residual_kept = 0;
        if params.residual_vectors && !rhs.is_empty() {
            let sym = SymbolicFactor::analyze(&w)?;
            let mut f =
                SymmetricFactor::ldlt(&sym, &w).map_err(|e| FrequencyError::SingularShift {
                    shift: format!("s0 = {s0:e}"),
                    reason: format!("{e} (a free-floating structure needs s0 > 0)"),
                })?;
            // W = P(s0) must be positive definite: no pivot ≤ 1e-13 · max
            if let Some(&dof) = f.nonpositive_pivot_dofs(1e-13).first() {
                return Err(FrequencyError::SingularShift {
                    shift: format!("s0 = {s0:e}"),
                    reason: format!(
                        "P(s0) is singular or indefinite (pivot of DOF {dof}); \
                         a free-floating structure needs s0 > 0"
                    ),
                });
            }
            let nr = rhs.len();
            let mut x: Vec<f64> = rhs.concat();
            f.solve_block_in_place(&mut x, nr);
            if x.iter().any(|v| !v.is_finite()) {
                return Err(FrequencyError::SingularShift {
                    shift: format!("s0 = {s0:e}"),
                    reason: "P(s0) is singular (a free-floating structure needs s0 > 0)".into(),
                });
            }
            let x = Mat::from_fn(n, nr, |i, j| x[i + j * n]);
            residual_kept = basis.push(x)?.iter().filter(|k| **k).count();
        }
        let r = basis.r();
        let v = std::mem::take(&mut basis.v);
        drop(basis);
        let v = view(&v, n);
        let mut av = Mat::<f64>::zeros(n, r);
        let (mr, dr, kr) = (
            reduce(&sys.M, v, &mut av),
            reduce(&sys.D, v, &mut av),
            reduce(&sys.K, v, &mut av),
        );
        drop(av);
        let bin = inner(v, sel.bin.as_ref());
        let out = [0, 1, 2].map(|q| {
            Mat::from_fn(outputs.len(), r, |o, k| {
                sel.rows[o].iter().map(|&(d, c)| c[q] * v[(d, k)]).sum()
            })
        });
        Ok(ProjectedFrf {
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            reduced: Reduced {
                mr,
                dr,
                kr,
                bin,
                out,
            },
            info: ProjectionInfo {
                n,
                modes_offered: modes.len(),
                modes_kept,
                dofs_kept,
                residual_offered,
                residual_kept,
                dimension: r,
                expansion: s0,
                seconds: t0.elapsed().as_secs_f64(),
            },
        })
    }

    /// Dimension `r` of the reduced system.
    pub fn dimension(&self) -> usize {
        self.info.dimension
    }

    /// `H(s)` (outputs × inputs, row-major) at any complex `s`.
    ///
    /// # Errors
    /// The reduced `s²M_r + sD_r + K_r` singular at `s` (an undamped
    /// reduced resonance exactly at `s`).
    pub fn eval(&self, s: c64) -> Result<Vec<c64>> {
        let y = self.reduced.solve(s);
        self.reduced.output(s, &y)
    }

    /// The response on a grid of ω (rad/s), frequencies in parallel.
    ///
    /// # Errors
    /// Non-finite frequencies; as [`Self::eval`].
    pub fn response(&self, omegas: &[f64]) -> Result<Frf> {
        check_omegas(omegas)?;
        let t0 = Instant::now();
        let per: Vec<Result<Vec<c64>>> = omegas
            .par_iter()
            .map(|&w| self.eval(c64::new(0.0, w)))
            .collect();
        let mut values = Vec::with_capacity(omegas.len() * self.outputs.len() * self.inputs.len());
        for h in per {
            values.extend(h?);
        }
        Ok(Frf {
            omegas: omegas.to_vec(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            values,
            info: FrfInfo {
                method: FrfMethod::Projected,
                n: self.info.n,
                frequencies: omegas.len(),
                inputs: self.inputs.len(),
                outputs: self.outputs.len(),
                modes: self.dimension(),
                solver: None,
                nnz_l: 0,
                lu_fallbacks: 0,
                threads: rayon::current_num_threads(),
                seconds: t0.elapsed().as_secs_f64() + self.info.seconds,
                error_estimate: Vec::new(),
            },
        })
    }
}

/// The expansion point `s₀` for a basis of undamped modes computed at the
/// shift `σ` (`K − σM` factored, `σ ≤ 0` for the lowest modes):
/// `s₀ = sqrt(−σ)`, so that `P(s₀) = K − σM + s₀D` (module docs). When
/// that is not usable — `σ ≥ 0`, or so close to 0 that the rigid-body
/// components of `P(s₀)⁻¹B` (of size `1/s₀²`) would swamp the flexible
/// ones (`s₀ < 10⁻²ω₁`) — half the first flexible frequency `ω₁` (rad/s)
/// is taken instead; any `s₀` below the band's resonances gives the same
/// quasi-static correction to first order.
pub fn expansion_point(shift: f64, first_flexible_omega: f64) -> f64 {
    let s = (-shift).max(0.0).sqrt();
    if first_flexible_omega > 0.0 && s < 1e-2 * first_flexible_omega {
        0.5 * first_flexible_omega
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::sparse::Pattern;

    /// Deterministic entries in [-1, 1).
    fn noise(seed: u64) -> impl FnMut() -> f64 {
        let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        move || {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    /// A symmetric positive definite band matrix (bandwidth 3, diagonally
    /// dominant), scaled by `scale`, shifted by `seed`.
    fn banded(n: usize, seed: u64, scale: f64) -> SparseMat {
        let mut rnd = noise(seed);
        let mut t = Vec::new();
        for j in 0..n {
            t.push((j, j, scale * (8.0 + rnd())));
            for o in 1..4 {
                if j + o < n {
                    let v = scale * rnd();
                    t.push((j, j + o, v));
                    t.push((j + o, j, v));
                }
            }
        }
        let p = Pattern::from_entries(n, t.iter().map(|&(i, j, _)| (i, j)));
        p.assemble(t)
    }

    /// `Vᵀ A V` entry by entry with the sequential matvec.
    fn dense_reduced(a: &SparseMat, v: MatRef<'_, f64>) -> Mat<f64> {
        let (n, r) = (v.nrows(), v.ncols());
        let cols: Vec<Vec<f64>> = (0..r)
            .map(|j| {
                let x: Vec<f64> = v.col(j).iter().copied().collect();
                let mut y = vec![0.0; n];
                sparse::matvec_add(a.as_ref(), 1.0, &x, &mut y);
                y
            })
            .collect();
        Mat::from_fn(r, r, |i, j| {
            v.col(i).iter().zip(&cols[j]).map(|(a, b)| a * b).sum()
        })
    }

    fn max_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
        let mut m = 0.0f64;
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                m = m.max((a[(i, j)] - b[(i, j)]).abs());
            }
        }
        m
    }

    /// On an ill-conditioned `W` (stiff springs, a rigid-body mode, small
    /// s0) a vector that is mostly the rigid-body mode, offered twice in a
    /// block after the mode: the copy is dropped (its Gram pivot is
    /// formed from `W` applied to what the projection left).
    #[test]
    fn copies_of_a_mostly_rigid_vector_are_dropped() {
        let n = 2 * tall::ROW_CHUNK + 31;
        let (k, s02) = (1e8, 1e-2);
        let mut t = Vec::new();
        for j in 0..n {
            t.push((j, j, s02));
            if j + 1 < n {
                t.extend([(j, j, k), (j + 1, j + 1, k), (j, j + 1, -k), (j + 1, j, -k)]);
            }
        }
        let p = Pattern::from_entries(n, t.iter().map(|&(i, j, _)| (i, j)));
        let w = p.assemble(t);
        let mut basis = Basis::new(&w, 1e-10);
        let mut rnd = noise(3);
        let mut first = Mat::from_fn(n, 2, |_, _| rnd());
        first.col_mut(0).iter_mut().for_each(|v| *v = 1.0);
        assert_eq!(basis.push(first).unwrap(), [true, true]);
        let mut z = noise(5);
        let extra: Vec<f64> = (0..n).map(|_| 1e-3 * z()).collect();
        let x = Mat::from_fn(n, 3, |i, j| match j {
            2 => z(),
            _ => 1e3 + extra[i],
        });
        assert_eq!(basis.push(x).unwrap(), [true, false, true]);
        let v = view(&basis.v, n);
        let g = dense_reduced(&w, v);
        let e = max_diff(&g, &Mat::identity(5, 5));
        // the reference products themselves carry ε |W||V| ≈ 1e-8 here
        assert!(e < 1e-6, "|VᵀWV − I| = {e:e}");
    }

    #[test]
    fn block_product_equals_matvecs() {
        for n in [50usize, 2 * tall::ROW_CHUNK + 31] {
            let a = banded(n, 3, 1.0);
            let mut rnd = noise(n as u64);
            for b in [1usize, 5, 13] {
                let x = Mat::from_fn(n, b, |_, _| rnd());
                let mut y = Mat::<f64>::zeros(n, b);
                sym_spmm(&a, x.as_ref(), y.as_mut());
                for c in 0..b {
                    let xc: Vec<f64> = x.col(c).iter().copied().collect();
                    let mut yc = vec![0.0; n];
                    sparse::sym_matvec(a.as_ref(), &xc, &mut yc);
                    for (i, v) in yc.iter().enumerate() {
                        assert!((y[(i, c)] - v).abs() <= 1e-13 * (1.0 + v.abs()));
                    }
                }
            }
        }
    }

    /// The blocked basis is `W`-orthonormal to rounding, drops exactly the
    /// dependent columns (a copy, a combination, a zero), keeps a nearly
    /// dependent one above `tol` (decided on the vector), and its reduced
    /// matrices equal the dense `Vᵀ A V`.
    #[test]
    fn blocked_basis_is_orthonormal_and_drops_dependent_vectors() {
        let n = 2 * tall::ROW_CHUNK + 31;
        let w = banded(n, 1, 1.0);
        let mut rnd = noise(7);
        let c = 9;
        let mut x = Mat::from_fn(n, c, |_, _| rnd());
        for i in 0..n {
            x[(i, 3)] = x[(i, 1)]; // a copy
            x[(i, 5)] = 2.0 * x[(i, 0)] - x[(i, 2)]; // a combination
        }
        // column 6: nearly dependent, 1e-6 away from column 4 (kept: the
        // Gram pivot cannot decide, the vector does)
        let mut z = noise(11);
        for i in 0..n {
            x[(i, 6)] = x[(i, 4)] + 1e-6 * z();
        }
        let mut basis = Basis::new(&w, 1e-10);
        let kept = basis.push(x.clone()).unwrap();
        assert_eq!(
            kept,
            [true, true, true, false, true, false, true, true, true]
        );
        // a second block against the first: one new vector, one in the span
        let mut y = Mat::from_fn(n, 2, |_, _| rnd());
        for i in 0..n {
            y[(i, 1)] = x[(i, 7)] - 3.0 * x[(i, 8)];
        }
        assert_eq!(basis.push(y).unwrap(), [true, false]);
        let r = basis.r();
        assert_eq!(r, 8);
        let v = view(&basis.v, n);
        let g = dense_reduced(&w, v);
        let e = max_diff(&g, &Mat::identity(r, r));
        assert!(e < 1e-12, "|VᵀWV − I| = {e:e}");
        // the stored W V is W V
        let wv = view(&basis.wv, n);
        let mut fresh = Mat::<f64>::zeros(n, r);
        sym_spmm(&w, v, fresh.as_mut());
        let e = max_diff(&fresh, &wv.to_owned());
        assert!(e < 1e-12, "|stored WV − WV| = {e:e}");
        // reduced matrices of another (non-symmetric) matrix
        let mut a = banded(n, 5, 3.0);
        a.val_mut()[1] += 0.5;
        let mut av = Mat::<f64>::zeros(n, r);
        let red = reduce(&a, v, &mut av);
        let e = max_diff(&red, &dense_reduced(&a, v));
        assert!(e < 1e-12, "|reduce − dense VᵀAV| = {e:e}");
    }
}
