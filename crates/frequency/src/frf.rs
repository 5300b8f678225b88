//! Frequency responses
//!
//! $$ H(j\omega) = H_{out}(j\omega)\,P(j\omega)^{-1} B_{in}, \qquad
//!    P(s) = s^2 M + s D + K,\quad H_{out}(s) = s^2 H_a + s H_v + H_d, $$
//!
//! between chosen inputs (actuator columns of `B`, or unit forces on DOFs)
//! and outputs (sensor rows of `Ha, Hv, Hd`, or a DOF's displacement,
//! velocity or acceleration), on a frequency grid.
//!
//! Methods:
//! - [`direct`]: one sparse factorization of `P(jω)` per frequency, one
//!   symbolic analysis for all, the frequencies in parallel over the rayon
//!   threads (each thread owns its numeric factor and workspace). The
//!   factorization is the complex-symmetric LDLᵀ of [`crate::csym`] on the
//!   AMD structure (`P(jω)` is complex symmetric, not Hermitian), guarded:
//!   a tiny pivot or a backward error above [`BACKWARD_TOL`] sends that
//!   frequency to faer's pivoting sparse LU (COLAMD), and it is counted;
//!   [`direct_with`] chooses the LU throughout;
//! - [`crate::projected::ProjectedFrf`]: the fast method — second-order
//!   Galerkin projection on the undamped modes (rigid-body modes included)
//!   plus residual correction vectors; works on free-floating structures
//!   and with any `D`;
//! - [`ModalFrf`]: damped modal superposition from the QEP modes
//!   ([`crate::qep`]) — the exact expansion of the resolvent of a symmetric
//!   quadratic pencil with semisimple eigenvalues,
//!   `P(s)⁻¹ = Σ_j φ_j φ_jᵀ / (a_j (s − λ_j))`, `a_j = φ_jᵀ(2λ_j M + D)φ_j`,
//!   over the kept modes and their conjugates, plus the residual (static)
//!   correction `R = P(σ)⁻¹ − Σ_kept φφᵀ/(a(σ − λ))` at the real shift σ of
//!   the modal solve (σ = 0 for a grounded structure: the classical static
//!   correction). Exact at `s = σ`. It needs `a ≠ 0`, so it fails on an
//!   undamped rigid-body mode (free-floating stations): use
//!   [`crate::projected`] there. Errors against [`direct`] are measured by
//!   [`compare`].
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::frf::{direct, FrfParams, Input, Output, Quantity};
//! // m x'' + d x' + k x = f: X/F = 1/(k − ω²m + jωd)
//! let p = Pattern::from_blocks(1, [[0usize]].iter().map(|b| &b[..]));
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(1),
//!     p.assemble([(0, 0, 1.0)]), p.assemble([(0, 0, 0.1)]), p.assemble([(0, 0, 4.0)]));
//! let params = FrfParams {
//!     inputs: vec![Input::Dof(0)],
//!     outputs: vec![Output::Dof(0, Quantity::Displacement)],
//!     omegas: vec![2.0],
//! };
//! let h = direct(&sys, &params).unwrap();
//! // at ω = 2: X/F = 1/(0.2 j) = −5 j
//! assert!((h.get(0, 0, 0).im + 5.0).abs() < 1e-12);
//! ```
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{self, SparseMat};
use dashpot_core::SecondOrderSystem;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, NumericLu, SymbolicLu};
use faer::sparse::SparseColMatRef;
use faer::{Conj, Mat, Par};
use num_complex::Complex64 as c64;
use rayon::prelude::*;
use serde::Serialize;

#[cfg(target_arch = "x86_64")]
use crate::csym::kernels::Avx;
use crate::csym::kernels::{Kern, Scalar};
use crate::csym::{CsymLdlt, CsymSymbolic};
use crate::error::{FrequencyError, Result};
use crate::pencil::Pencil;
use crate::qep::{ModeKind, QepResult};

/// An excitation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Input {
    /// Column `j` of `B` (actuator `j`).
    Actuator(usize),
    /// A unit force (or moment) on DOF `i`.
    Dof(usize),
}

/// Which kinematic quantity a DOF output reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Quantity {
    Displacement,
    Velocity,
    Acceleration,
}

/// A response.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Output {
    /// Sensor `i`: row `i` of `s²Ha + sHv + Hd`.
    Sensor(usize),
    /// A DOF's displacement (`1`), velocity (`s`) or acceleration (`s²`).
    Dof(usize, Quantity),
}

/// What to compute.
#[derive(Clone, Debug, Default)]
pub struct FrfParams {
    pub inputs: Vec<Input>,
    pub outputs: Vec<Output>,
    /// Circular frequencies ω (rad/s).
    pub omegas: Vec<f64>,
}

/// `count` circular frequencies, logarithmically spaced from `f_lo` to
/// `f_hi` Hz inclusive.
pub fn log_grid_hz(f_lo: f64, f_hi: f64, count: usize) -> Vec<f64> {
    let tau = 2.0 * std::f64::consts::PI;
    if count == 1 {
        return vec![tau * f_lo];
    }
    let (a, b) = (f_lo.ln(), f_hi.ln());
    (0..count)
        .map(|i| tau * (a + (b - a) * i as f64 / (count - 1) as f64).exp())
        .collect()
}

/// Which method produced a response.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum FrfMethod {
    Direct,
    Modal,
    /// Second-order Galerkin projection ([`crate::projected`]).
    Projected,
}

/// Counters and timings.
#[derive(Clone, Debug, Serialize)]
pub struct FrfInfo {
    pub method: FrfMethod,
    pub n: usize,
    pub frequencies: usize,
    pub inputs: usize,
    pub outputs: usize,
    /// Modes in the superposition (conjugates counted), modal method only;
    /// the dimension of the reduced system for the projected method.
    pub modes: usize,
    /// The factorization of the direct method (`None` otherwise).
    pub solver: Option<DirectSolver>,
    /// Entries of the complex-symmetric factor `L` (direct LDLᵀ only).
    pub nnz_l: usize,
    /// Frequencies factored by the pivoting LU (all of them for
    /// [`DirectSolver::Lu`]; the guarded fallbacks for LDLᵀ).
    pub lu_fallbacks: usize,
    pub threads: usize,
    pub seconds: f64,
    /// Direct method only, per frequency: the relative change of the
    /// responses under one step of iterative refinement,
    /// `max_oi |H_o δ_i| / |H_oi|` with `δ = P̂⁻¹(B − P X)` and `P̂` the
    /// factorization that solved the point (LDLᵀ, or the LU where it fell
    /// back) — the usual first-order estimate of the relative error of `H`
    /// at that point. Backward stability bounds the
    /// residual, not this: near a resonance narrower than the model's
    /// rounding (`2ζω² ≲ ε ‖K‖/‖M‖` on an ill-conditioned free-floating
    /// frame) the response is determined only to this many digits. The
    /// residual is formed in working precision, so the estimate cannot see
    /// an error below what that rounding resolves: on a 2 × 2 with
    /// κ ≈ 2·10¹⁰ whose point was off by 5·10⁻¹¹ it was 0. Read it as a
    /// flag for points that are clearly not determined, not as a bound.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub error_estimate: Vec<f64>,
}

impl FrfInfo {
    /// The largest [`error_estimate`](Self::error_estimate) and its
    /// frequency index (`None` when there is none).
    pub fn worst_error_estimate(&self) -> Option<(usize, f64)> {
        self.error_estimate
            .iter()
            .copied()
            .enumerate()
            .filter(|(_, e)| e.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// A frequency response `H[f][o][i]`.
#[derive(Clone, Debug)]
pub struct Frf {
    pub omegas: Vec<f64>,
    pub inputs: Vec<Input>,
    pub outputs: Vec<Output>,
    /// Row-major `[frequency][output][input]`.
    pub values: Vec<c64>,
    pub info: FrfInfo,
}

impl Frf {
    /// `H_{oi}(jω_f)`.
    pub fn get(&self, f: usize, o: usize, i: usize) -> c64 {
        let (no, ni) = (self.outputs.len(), self.inputs.len());
        self.values[(f * no + o) * ni + i]
    }

    /// `|H_{oi}|` over the grid.
    pub fn magnitude(&self, o: usize, i: usize) -> Vec<f64> {
        (0..self.omegas.len())
            .map(|f| self.get(f, o, i).norm())
            .collect()
    }
}

/// The inputs as dense `n × p` columns and the outputs as sparse rows of
/// `(dof, [c_a, c_v, c_d])`: `y_o(s) = Σ (s² c_a + s c_v + c_d) x_dof`.
pub(crate) struct Selection {
    pub(crate) bin: Mat<f64>,
    pub(crate) rows: Vec<Vec<(usize, [f64; 3])>>,
}

pub(crate) fn selection(
    sys: &SecondOrderSystem,
    inputs: &[Input],
    outputs: &[Output],
) -> Result<Selection> {
    let n = sys.n();
    let mut bin = Mat::<f64>::zeros(n, inputs.len());
    for (c, inp) in inputs.iter().enumerate() {
        match *inp {
            Input::Actuator(j) => {
                if j >= sys.p() {
                    return Err(FrequencyError::Selection {
                        what: "actuator".into(),
                        index: j,
                        available: sys.p(),
                    });
                }
                for (i, v) in sys
                    .B
                    .symbolic()
                    .row_idx_of_col_raw(j)
                    .iter()
                    .zip(sys.B.val_of_col(j))
                {
                    bin[(*i, c)] += v;
                }
            }
            Input::Dof(i) => {
                if i >= n {
                    return Err(FrequencyError::Selection {
                        what: "input DOF".into(),
                        index: i,
                        available: n,
                    });
                }
                bin[(i, c)] = 1.0;
            }
        }
    }
    // sensor rows, gathered once from the transposes (CSC columns = rows)
    let needs_sensors = outputs.iter().any(|o| matches!(o, Output::Sensor(_)));
    let (hat, hvt, hdt) = if needs_sensors {
        (
            Some(sparse::transpose(&sys.Ha)),
            Some(sparse::transpose(&sys.Hv)),
            Some(sparse::transpose(&sys.Hd)),
        )
    } else {
        (None, None, None)
    };
    let mut rows = Vec::with_capacity(outputs.len());
    for out in outputs {
        match *out {
            Output::Sensor(s) => {
                if s >= sys.m() {
                    return Err(FrequencyError::Selection {
                        what: "sensor".into(),
                        index: s,
                        available: sys.m(),
                    });
                }
                let mut row: Vec<(usize, [f64; 3])> = Vec::new();
                for (slot, ht) in [&hat, &hvt, &hdt].into_iter().enumerate() {
                    let ht: &SparseMat = ht.as_ref().expect("transposes built");
                    for (i, v) in ht
                        .symbolic()
                        .row_idx_of_col_raw(s)
                        .iter()
                        .zip(ht.val_of_col(s))
                    {
                        match row.iter_mut().find(|(d, _)| d == i) {
                            Some((_, c)) => c[slot] += v,
                            None => {
                                let mut c = [0.0; 3];
                                c[slot] = *v;
                                row.push((*i, c));
                            }
                        }
                    }
                }
                rows.push(row);
            }
            Output::Dof(i, q) => {
                if i >= n {
                    return Err(FrequencyError::Selection {
                        what: "output DOF".into(),
                        index: i,
                        available: n,
                    });
                }
                let c = match q {
                    Quantity::Acceleration => [1.0, 0.0, 0.0],
                    Quantity::Velocity => [0.0, 1.0, 0.0],
                    Quantity::Displacement => [0.0, 0.0, 1.0],
                };
                rows.push(vec![(i, c)]);
            }
        }
    }
    Ok(Selection { bin, rows })
}

pub(crate) fn check_omegas(omegas: &[f64]) -> Result<()> {
    if let Some(w) = omegas.iter().find(|w| !w.is_finite()) {
        return Err(FrequencyError::Parameter {
            name: "omegas".into(),
            reason: format!("{w} is not finite"),
        });
    }
    Ok(())
}

/// The sparse factorization [`direct_with`] uses per frequency.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
pub enum DirectSolver {
    /// Complex-symmetric LDLᵀ on the AMD structure ([`crate::csym`]), with
    /// a pivoting LU for any frequency whose pivot guard or backward-error
    /// check fails (counted in [`FrfInfo::lu_fallbacks`]).
    #[default]
    Ldlt,
    /// faer's sparse LU with COLAMD ordering and partial pivoting, at
    /// every frequency.
    Lu,
}

/// A pivot of the complex-symmetric LDLᵀ below this fraction of its
/// column's 2-norm sends the frequency to the LU.
pub const PIVOT_TOL: f64 = 1e-12;
/// The LDLᵀ solution is accepted when its backward error
/// `‖P x − b‖∞ / (‖P‖∞ ‖x‖∞ + ‖b‖∞)` is at most this; otherwise the
/// frequency is redone by the LU.
pub const BACKWARD_TOL: f64 = 1e-10;

/// Direct frequency response with the default solver
/// ([`DirectSolver::Ldlt`]): see [`direct_with`].
///
/// # Errors
/// As [`direct_with`].
pub fn direct(sys: &SecondOrderSystem, params: &FrfParams) -> Result<Frf> {
    direct_with(sys, params, DirectSolver::Ldlt)
}

/// The pivoting LU of faer, built on first use (only when some frequency
/// needs it).
struct LuPath {
    symbolic: SymbolicLu<usize>,
    scratch: StackReq,
}

impl LuPath {
    fn new(pencil: &Pencil, ni: usize) -> Result<LuPath> {
        let symbolic: SymbolicLu<usize> =
            factorize_symbolic_lu(pencil.pattern().symbolic().as_ref(), Default::default())
                .map_err(|e| FrequencyError::Factorization {
                    at: "symbolic analysis".into(),
                    reason: format!("{e:?}"),
                })?;
        let scratch = StackReq::any_of(&[
            symbolic.factorize_numeric_lu_scratch::<c64>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<c64>(ni.max(1), Par::Seq),
        ]);
        Ok(LuPath { symbolic, scratch })
    }

    /// Factors `P` (values `vals`), solves for every column of `rhs` and
    /// does the same refinement step as the LDLᵀ path: `delta` (`n × ni`,
    /// column major) receives `P̂⁻¹(B − P X)`.
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        lu: &mut NumericLu<usize, c64>,
        buf: &mut Option<MemBuffer>,
        pattern: &dashpot_core::sparse::Pattern,
        vals: &[c64],
        rhs: &mut Mat<c64>,
        delta: &mut [c64],
        w: f64,
    ) -> Result<()> {
        let buf = buf.get_or_insert_with(|| MemBuffer::new(self.scratch));
        let a = SparseColMatRef::new(pattern.symbolic().as_ref(), vals);
        let lu_ref = self
            .symbolic
            .factorize_numeric_lu(lu, a, Par::Seq, MemStack::new(buf), Default::default())
            .map_err(|e| FrequencyError::Factorization {
                at: format!("omega = {w:e} rad/s"),
                reason: format!("{e:?}"),
            })?;
        let (n, ni) = (rhs.nrows(), rhs.ncols());
        for j in 0..ni {
            for i in 0..n {
                delta[j * n + i] = rhs[(i, j)];
            }
        }
        lu_ref.solve_in_place_with_conj(Conj::No, rhs.as_mut(), Par::Seq, MemStack::new(buf));
        let x: Vec<c64> = (0..ni).flat_map(|j| rhs.col(j).iter().copied()).collect();
        backward_error(ResidualPass {
            pattern,
            vals,
            x: &x,
            r: delta,
            ncols: ni,
            xi: &mut Vec::new(),
        });
        let mut r = Mat::<c64>::from_fn(n, ni, |i, j| delta[j * n + i]);
        lu_ref.solve_in_place_with_conj(Conj::No, r.as_mut(), Par::Seq, MemStack::new(buf));
        for j in 0..ni {
            for i in 0..n {
                delta[j * n + i] = r[(i, j)];
            }
        }
        Ok(())
    }
}

/// The operands of [`backward_error`]: `x` holds `ncols` columns (column
/// major, `n × ncols`); `r` holds `B` on entry and `B − P X` on exit; `xi`
/// is workspace (kept by the caller, so no frequency allocates it).
struct ResidualPass<'a> {
    pattern: &'a dashpot_core::sparse::Pattern,
    vals: &'a [c64],
    x: &'a [c64],
    r: &'a mut [c64],
    ncols: usize,
    xi: &'a mut Vec<c64>,
}

/// The largest over the columns `c` of
/// `max_i |(P X − B)_ic| / (‖P‖∞ ‖X_c‖∞ + ‖B_c‖∞)`, leaving `B − P X` in
/// `r`. One pass over `P` for all columns.
fn backward_error(pass: ResidualPass<'_>) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if let Some(k) = Avx::detect() {
        // SAFETY: `detect` found AVX2 and FMA
        return unsafe { backward_error_avx(k, pass) };
    }
    backward_error_with(Scalar, pass)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn backward_error_avx(k: Avx, pass: ResidualPass<'_>) -> f64 {
    backward_error_with(k, pass)
}

/// [`backward_error`]: `P` is symmetric, so row `i` of `P X` is column
/// `i` of `P` against the rows of `X` it names. `X` is first copied with
/// its rows interleaved (`R` columns per row, at most 8 per pass), so each
/// entry of `P` gathers one short contiguous row of `X` and each row of
/// `r` is written once.
#[inline(always)]
fn backward_error_with<K: Kern>(k: K, pass: ResidualPass<'_>) -> f64 {
    let ResidualPass {
        pattern,
        vals,
        x,
        r,
        ncols,
        xi,
    } = pass;
    let sym = pattern.symbolic();
    let n = pattern.n();
    let abs = |z: &c64| z.norm_sqr().sqrt();
    let inf = |v: &[c64]| v.iter().map(abs).fold(0.0, f64::max);
    let norm_b: Vec<f64> = r.chunks_exact(n).map(inf).collect();
    // ‖P‖∞ comes out of the first pass over P (symmetric: the column sums
    // are the row sums); with no columns it is not needed
    let mut norm_p = 0.0f64;
    let mut c0 = 0;
    while c0 < ncols {
        let cols = (ncols - c0).min(8);
        let norm = if c0 == 0 { Some(&mut norm_p) } else { None };
        match cols {
            1 => residual_rows::<1, K>(k, sym, vals, x, r, c0, xi, norm),
            2 => residual_rows::<2, K>(k, sym, vals, x, r, c0, xi, norm),
            3 => residual_rows::<3, K>(k, sym, vals, x, r, c0, xi, norm),
            4 => residual_rows::<4, K>(k, sym, vals, x, r, c0, xi, norm),
            5 => residual_rows::<5, K>(k, sym, vals, x, r, c0, xi, norm),
            6 => residual_rows::<6, K>(k, sym, vals, x, r, c0, xi, norm),
            7 => residual_rows::<7, K>(k, sym, vals, x, r, c0, xi, norm),
            _ => residual_rows::<8, K>(k, sym, vals, x, r, c0, xi, norm),
        }
        c0 += cols;
    }
    let mut worst = 0.0f64;
    for c in 0..ncols {
        let den = norm_p * inf(&x[c * n..(c + 1) * n]) + norm_b[c];
        let be = if den > 0.0 {
            inf(&r[c * n..(c + 1) * n]) / den
        } else {
            0.0
        };
        // NaN propagates (a NaN solution must fail the check)
        worst = if be.is_nan() { be } else { worst.max(be) };
        if worst.is_nan() {
            break;
        }
    }
    worst
}

/// `r_{:, c0..c0+R} −= P X_{:, c0..c0+R}` (column-major `x`, `r`), through
/// the interleaved copy `xi`; with `norm`, also `‖P‖∞` (the largest column
/// sum of moduli) in the same pass.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn residual_rows<const R: usize, K: Kern>(
    k: K,
    sym: &faer::sparse::SymbolicSparseColMat<usize>,
    vals: &[c64],
    x: &[c64],
    r: &mut [c64],
    c0: usize,
    xi: &mut Vec<c64>,
    norm: Option<&mut f64>,
) {
    let n = sym.nrows();
    // every entry is written below: a resize only on the first call
    xi.resize(n * R, c64::new(0.0, 0.0));
    for c in 0..R {
        for (i, v) in x[(c0 + c) * n..(c0 + c + 1) * n].iter().enumerate() {
            xi[i * R + c] = *v;
        }
    }
    let mut norm_p = 0.0f64;
    for (i, w) in sym.col_ptr().windows(2).enumerate() {
        let col = &vals[w[0]..w[1]];
        if norm.is_some() {
            norm_p = norm_p.max(k.abs_sum(col));
        }
        let rows = sym.row_idx()[w[0]..w[1]].iter().copied();
        let px = k.dot_rows::<R, _>(col, rows, xi);
        for c in 0..R {
            r[(c0 + c) * n + i] -= px[c];
        }
    }
    if let Some(out) = norm {
        *out = norm_p;
    }
}

/// Direct frequency response: one sparse factorization of
/// `P(jω) = K − ω²M + jωD` per frequency, its symbolic analysis shared,
/// frequencies in parallel over the rayon threads (each thread owns its
/// numeric factor and workspace).
///
/// With [`DirectSolver::Ldlt`] every frequency is first factored by the
/// complex-symmetric LDLᵀ ([`crate::csym`]); a frequency whose pivot guard
/// ([`PIVOT_TOL`]) or backward-error check ([`BACKWARD_TOL`]) fails is
/// redone by the pivoting LU, and counted.
///
/// # Errors
/// Bad input/output indices, non-finite frequencies, or a singular
/// `P(jω)` (an undamped resonance exactly on the grid) named by its ω.
pub fn direct_with(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    solver: DirectSolver,
) -> Result<Frf> {
    direct_with_progress(sys, params, solver, &|_, _| {})
}

/// [`direct_with`], calling `progress(done, total)` as each frequency is
/// finished (from the worker threads, in no particular order; `done`
/// counts up to `total`): for a progress bar on long grids.
///
/// # Errors
/// As [`direct_with`].
pub fn direct_with_progress(
    sys: &SecondOrderSystem,
    params: &FrfParams,
    solver: DirectSolver,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Frf> {
    sys.validate_structure()?;
    check_omegas(&params.omegas)?;
    let t0 = Instant::now();
    let sel = selection(sys, &params.inputs, &params.outputs)?;
    let pencil = Pencil::new(sys);
    let (n, ni, no) = (sys.n(), params.inputs.len(), params.outputs.len());
    let nnz = pencil.pattern().nnz();
    let csym = match solver {
        DirectSolver::Ldlt => Some(CsymSymbolic::new(pencil.pattern())?),
        DirectSolver::Lu => None,
    };
    let lu_path: OnceLock<Result<LuPath>> = OnceLock::new();
    if solver == DirectSolver::Lu {
        lu_path.get_or_init(|| LuPath::new(&pencil, ni));
    }
    let fallbacks = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let total = params.omegas.len();
    // counts a frequency as done when its closure returns, by any path
    struct Tick<'a>(&'a AtomicUsize, &'a (dyn Fn(usize, usize) + Sync), usize);
    impl Drop for Tick<'_> {
        fn drop(&mut self) {
            (self.1)(self.0.fetch_add(1, Ordering::Relaxed) + 1, self.2);
        }
    }
    // the error estimate is H_out δ with δ = P̂⁻¹(B − P X), one refinement
    // step. With Y = P̂⁻¹ H_outᵀ (P̂ = LDLᵀ is symmetric) it is also
    // Yᵀ(B − P X): solving for [B, H_outᵀ] in one block pass reads L once
    // instead of twice, when there are no more outputs than inputs
    let adjoint = no <= ni;
    let nb = if adjoint { ni + no } else { ni };
    let per_freq: Vec<Result<(Vec<c64>, f64)>> = params
        .omegas
        .par_iter()
        .map_init(
            || {
                (
                    csym.as_ref().map(CsymLdlt::new),
                    NumericLu::<usize, c64>::new(),
                    None::<MemBuffer>,
                    vec![c64::new(0.0, 0.0); nnz],
                    Mat::<c64>::zeros(n, ni),
                    vec![c64::new(0.0, 0.0); n * nb],
                    vec![c64::new(0.0, 0.0); n * ni],
                    vec![0.0f64; n],
                    Vec::<c64>::new(),
                )
            },
            |(ldlt, lu, buf, vals, rhs, xb, res, norms, xi), &w| {
                let _tick = Tick(&finished, progress, total);
                let s = c64::new(0.0, w);
                let (s2, s1) = (s * s, s);
                let coef = |c: &[f64; 3]| s2 * c[0] + s1 * c[1] + c64::new(c[2], 0.0);
                pencil.complex_values_and_norms_into(s, vals, norms);
                let b = |i: usize, j: usize| c64::new(sel.bin[(i, j)], 0.0);
                let mut out = vec![c64::new(0.0, 0.0); no * ni];
                let mut change = vec![c64::new(0.0, 0.0); no * ni];
                let mut done = false;
                if let Some(f) = ldlt.as_mut() {
                    // all inputs (and with `adjoint` the output rows) in one
                    // block solve fused with the factorization, all inputs
                    // in one residual pass
                    for j in 0..ni {
                        for i in 0..n {
                            xb[j * n + i] = b(i, j);
                        }
                    }
                    res.copy_from_slice(&xb[..n * ni]);
                    if adjoint {
                        xb[n * ni..].fill(c64::new(0.0, 0.0));
                        for (o, row) in sel.rows.iter().enumerate() {
                            for (d, c) in row {
                                xb[(ni + o) * n + d] += coef(c);
                            }
                        }
                    }
                    if f.factor_and_solve(vals, norms, PIVOT_TOL, xb, nb).is_ok() {
                        let be = backward_error(ResidualPass {
                            pattern: pencil.pattern(),
                            vals,
                            x: &xb[..n * ni],
                            r: res,
                            ncols: ni,
                            xi,
                        });
                        if !be.is_nan() && be <= BACKWARD_TOL {
                            done = true;
                            if adjoint {
                                // res = B − PX on exit: change = Yᵀ res
                                for o in 0..no {
                                    let y = &xb[(ni + o) * n..(ni + o + 1) * n];
                                    for i in 0..ni {
                                        change[o * ni + i] = y
                                            .iter()
                                            .zip(&res[i * n..(i + 1) * n])
                                            .map(|(a, b)| *a * *b)
                                            .sum();
                                    }
                                }
                            } else {
                                // one refinement step: δ = P̂⁻¹ res
                                f.solve_block_in_place(res, ni);
                            }
                        }
                    }
                    if !done {
                        fallbacks.fetch_add(1, Ordering::Relaxed);
                    }
                }
                // the LU path and the LDLᵀ path without `adjoint` leave the
                // refinement step δ in res
                let delta_in_res = !done || !adjoint;
                if !done {
                    let path = lu_path.get_or_init(|| LuPath::new(&pencil, ni));
                    let path = path.as_ref().map_err(|e| FrequencyError::Factorization {
                        at: "symbolic analysis".into(),
                        reason: e.to_string(),
                    })?;
                    for j in 0..ni {
                        for i in 0..n {
                            rhs[(i, j)] = b(i, j);
                        }
                    }
                    path.solve(lu, buf, pencil.pattern(), vals, rhs, res, w)?;
                }
                // the solution: the LDLᵀ's in xb, the LU's in rhs
                let x = |d: usize, i: usize| if done { xb[i * n + d] } else { rhs[(d, i)] };
                for (o, row) in sel.rows.iter().enumerate() {
                    for (d, c) in row {
                        let k = coef(c);
                        for i in 0..ni {
                            out[o * ni + i] += k * x(*d, i);
                            if delta_in_res {
                                change[o * ni + i] += k * res[i * n + d];
                            }
                        }
                    }
                }
                let estimate = out
                    .iter()
                    .zip(&change)
                    .map(|(h, dh)| {
                        if h.norm() > 0.0 {
                            dh.norm() / h.norm()
                        } else if dh.norm() > 0.0 {
                            f64::INFINITY
                        } else {
                            0.0
                        }
                    })
                    .fold(0.0, f64::max);
                if out.iter().any(|z| !z.is_finite()) {
                    return Err(FrequencyError::Factorization {
                        at: format!("omega = {w:e} rad/s"),
                        reason:
                            "P(j omega) is numerically singular (undamped resonance on the grid?)"
                                .into(),
                    });
                }
                Ok((out, estimate))
            },
        )
        .collect();
    let mut values = Vec::with_capacity(params.omegas.len() * no * ni);
    let mut error_estimate = Vec::with_capacity(params.omegas.len());
    for r in per_freq {
        let (v, e) = r?;
        values.extend(v);
        error_estimate.push(e);
    }
    Ok(Frf {
        omegas: params.omegas.clone(),
        inputs: params.inputs.clone(),
        outputs: params.outputs.clone(),
        values,
        info: FrfInfo {
            method: FrfMethod::Direct,
            n,
            frequencies: params.omegas.len(),
            inputs: ni,
            outputs: no,
            modes: 0,
            solver: Some(solver),
            nnz_l: csym.as_ref().map_or(0, |c| c.nnz_l()),
            lu_fallbacks: match solver {
                DirectSolver::Ldlt => fallbacks.load(Ordering::Relaxed),
                DirectSolver::Lu => params.omegas.len(),
            },
            threads: rayon::current_num_threads(),
            seconds: t0.elapsed().as_secs_f64(),
            error_estimate,
        },
    })
}

/// One term of the modal sum, projected on the chosen inputs/outputs.
#[derive(Clone, Debug)]
struct ModalTerm {
    lambda: c64,
    /// `[Ha φ, Hv φ, Hd φ]` per output (selected rows), divided by `a`.
    out: Vec<[c64; 3]>,
    /// `φᵀ B_in`.
    inp: Vec<c64>,
}

/// A damped modal model of the response between fixed inputs and outputs,
/// cheap to evaluate at any `s` (module docs for the formula).
#[derive(Clone, Debug)]
pub struct ModalFrf {
    inputs: Vec<Input>,
    outputs: Vec<Output>,
    terms: Vec<ModalTerm>,
    /// `[Ha R B, Hv R B, Hd R B]`, each `outputs × inputs` row-major.
    residual: [Vec<f64>; 3],
    /// Shift at which the residual correction is exact.
    pub sigma: f64,
}

impl ModalFrf {
    /// Builds the modal model from the modes of [`crate::qep::damped_modes`]
    /// (each oscillatory mode brings its conjugate) and one LDLᵀ of
    /// `P(σ)` for the residual correction (σ = the shift of the modal
    /// solve).
    ///
    /// Requires semisimple eigenvalues (no undamped rigid-body modes,
    /// where `a = 0`): modes with `|a|` at rounding level are rejected.
    pub fn new(
        sys: &SecondOrderSystem,
        modes: &QepResult,
        inputs: &[Input],
        outputs: &[Output],
    ) -> Result<ModalFrf> {
        sys.validate_structure()?;
        let sel = selection(sys, inputs, outputs)?;
        let (n, ni, no) = (sys.n(), inputs.len(), outputs.len());
        let sigma = modes.info.shift;
        let mut terms = Vec::new();
        for m in &modes.modes {
            let scale = (m.lambda.norm() * crate::pencil::max_column_norm(&sys.M)
                + crate::pencil::max_column_norm(&sys.D))
            .max(f64::MIN_POSITIVE);
            if m.modal_a.norm() <= 1e-10 * scale {
                return Err(FrequencyError::Parameter {
                    name: "modes".into(),
                    reason: format!(
                        "mode at lambda = {} has a = phi^T(2 lambda M + D) phi ~ 0 (defective, e.g. an undamped rigid-body mode); \
                         modal superposition needs semisimple eigenvalues",
                        m.lambda
                    ),
                });
            }
            let mk = |phi: &dyn Fn(usize) -> c64, lambda: c64, a: c64| {
                let out = sel
                    .rows
                    .iter()
                    .map(|row| {
                        let mut c = [c64::new(0.0, 0.0); 3];
                        for &(d, w) in row {
                            for q in 0..3 {
                                c[q] += phi(d) * w[q];
                            }
                        }
                        [c[0] / a, c[1] / a, c[2] / a]
                    })
                    .collect();
                let inp = (0..ni)
                    .map(|i| (0..n).map(|d| phi(d) * sel.bin[(d, i)]).sum())
                    .collect();
                ModalTerm { lambda, out, inp }
            };
            terms.push(mk(&|d| m.vector[d], m.lambda, m.modal_a));
            if m.kind == ModeKind::Oscillatory {
                terms.push(mk(
                    &|d| m.vector[d].conj(),
                    m.lambda.conj(),
                    m.modal_a.conj(),
                ));
            }
        }
        // residual X_R = P(σ)⁻¹ B − Σ φ (φᵀB) / (a (σ − λ))  (real)
        let pencil = Pencil::new(sys);
        let p_sigma = pencil.real(sigma);
        let sym = SymbolicFactor::analyze(&p_sigma)?;
        let mut f = SymmetricFactor::ldlt(&sym, &p_sigma)?;
        let mut xr = sel.bin.clone();
        f.solve_in_place(xr.as_mut());
        let mut residual = [vec![0.0; no * ni], vec![0.0; no * ni], vec![0.0; no * ni]];
        for (o, row) in sel.rows.iter().enumerate() {
            for &(d, w) in row {
                for i in 0..ni {
                    for q in 0..3 {
                        residual[q][o * ni + i] += w[q] * xr[(d, i)];
                    }
                }
            }
        }
        // subtract the kept modes' share at σ, projected (out already / a)
        for t in &terms {
            let den = c64::new(sigma, 0.0) - t.lambda;
            for o in 0..no {
                for i in 0..ni {
                    for (q, res) in residual.iter_mut().enumerate() {
                        res[o * ni + i] -= (t.out[o][q] * t.inp[i] / den).re;
                    }
                }
            }
        }
        Ok(ModalFrf {
            inputs: inputs.to_vec(),
            outputs: outputs.to_vec(),
            terms,
            residual,
            sigma,
        })
    }

    /// Number of terms (conjugates counted).
    pub fn n_terms(&self) -> usize {
        self.terms.len()
    }

    /// `H(s)` (outputs × inputs, row-major) at any complex `s`.
    pub fn eval(&self, s: c64) -> Vec<c64> {
        let (no, ni) = (self.outputs.len(), self.inputs.len());
        let (s2, s1) = (s * s, s);
        let mut h = vec![c64::new(0.0, 0.0); no * ni];
        for (idx, v) in h.iter_mut().enumerate() {
            *v = s2 * self.residual[0][idx] + s1 * self.residual[1][idx] + self.residual[2][idx];
        }
        for t in &self.terms {
            let inv = (s - t.lambda).inv();
            for o in 0..no {
                let c = (s2 * t.out[o][0] + s1 * t.out[o][1] + t.out[o][2]) * inv;
                for i in 0..ni {
                    h[o * ni + i] += c * t.inp[i];
                }
            }
        }
        h
    }

    /// The response on a grid of ω (rad/s).
    pub fn response(&self, omegas: &[f64]) -> Result<Frf> {
        check_omegas(omegas)?;
        let t0 = Instant::now();
        let values = omegas
            .iter()
            .flat_map(|&w| self.eval(c64::new(0.0, w)))
            .collect();
        Ok(Frf {
            omegas: omegas.to_vec(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            values,
            info: FrfInfo {
                method: FrfMethod::Modal,
                n: 0,
                frequencies: omegas.len(),
                inputs: self.inputs.len(),
                outputs: self.outputs.len(),
                modes: self.terms.len(),
                solver: None,
                nnz_l: 0,
                lu_fallbacks: 0,
                threads: 1,
                seconds: t0.elapsed().as_secs_f64(),
                error_estimate: Vec::new(),
            },
        })
    }
}

/// The difference between two responses on the same grid (e.g. modal
/// against direct).
#[derive(Clone, Debug, Serialize)]
pub struct FrfComparison {
    /// `max_f |H₁ − H₂| / max_f |H₂|`, worst over input/output pairs.
    pub max_relative_to_peak: f64,
    /// `max_f |H₁ − H₂| / |H₂|` (pointwise relative, worst).
    pub max_pointwise_relative: f64,
    /// ω (rad/s) of the worst pointwise error.
    pub worst_omega: f64,
}

/// Compares `approx` with `reference` (same grid and channels).
pub fn compare(approx: &Frf, reference: &Frf) -> Result<FrfComparison> {
    if approx.omegas != reference.omegas
        || approx.inputs != reference.inputs
        || approx.outputs != reference.outputs
    {
        return Err(FrequencyError::Parameter {
            name: "compare".into(),
            reason: "the two responses have different grids or channels".into(),
        });
    }
    let (no, ni) = (reference.outputs.len(), reference.inputs.len());
    let mut out = FrfComparison {
        max_relative_to_peak: 0.0,
        max_pointwise_relative: 0.0,
        worst_omega: f64::NAN,
    };
    for o in 0..no {
        for i in 0..ni {
            let peak = reference.magnitude(o, i).into_iter().fold(0.0, f64::max);
            for f in 0..reference.omegas.len() {
                let (a, r) = (approx.get(f, o, i), reference.get(f, o, i));
                let d = (a - r).norm();
                if peak > 0.0 {
                    out.max_relative_to_peak = out.max_relative_to_peak.max(d / peak);
                }
                if r.norm() > 0.0 && d / r.norm() > out.max_pointwise_relative {
                    out.max_pointwise_relative = d / r.norm();
                    out.worst_omega = reference.omegas[f];
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::sparse::Pattern;

    /// The AVX2 instance of the residual pass, where the CPU has it.
    fn simd_backward_error(pass: ResidualPass<'_>) -> Option<f64> {
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = Avx::detect() {
            // SAFETY: `detect` found the features
            return Some(unsafe { backward_error_avx(k, pass) });
        }
        let _ = pass;
        None
    }

    /// The residual pass against its definition, computed densely: both
    /// kernel paths, 1 to 10 columns (one and two passes of the
    /// interleaved block).
    #[test]
    fn backward_error_matches_its_definition() {
        let n = 7;
        // both triangles of a symmetric pattern with a full first row
        let entries: Vec<(usize, usize)> = (0..n)
            .flat_map(|i| [(i, i), (0, i), (i, 0), (i, (i + 2) % n), ((i + 2) % n, i)])
            .collect();
        let p = Pattern::from_entries(n, entries.into_iter());
        let sym = p.symbolic();
        // symmetric values: v_ij from the unordered pair
        let mut vals = vec![c64::new(0.0, 0.0); p.nnz()];
        for j in 0..n {
            let range = sym.col_ptr()[j]..sym.col_ptr()[j + 1];
            for (v, &i) in vals[range.clone()].iter_mut().zip(&sym.row_idx()[range]) {
                let (a, b) = (i.min(j) as f64, i.max(j) as f64);
                *v = c64::new((1.0 + a * 0.7 + b * 0.3).sin(), (a - 2.0 * b).cos());
            }
        }
        let dense = |i: usize, j: usize| p.position(i, j).map_or(c64::new(0.0, 0.0), |q| vals[q]);
        let norm_p = (0..n)
            .map(|i| (0..n).map(|j| dense(i, j).norm()).sum::<f64>())
            .fold(0.0, f64::max);
        for ncols in 1..=10 {
            let x: Vec<c64> = (0..n * ncols)
                .map(|t| c64::new((t as f64 * 0.37).cos(), (t as f64 * 0.11).sin()))
                .collect();
            let b: Vec<c64> = (0..n * ncols)
                .map(|t| c64::new((t as f64 * 0.53).sin(), 0.25))
                .collect();
            let mut want = b.clone();
            let mut worst = 0.0f64;
            for c in 0..ncols {
                for i in 0..n {
                    for j in 0..n {
                        want[c * n + i] -= dense(i, j) * x[c * n + j];
                    }
                }
                let inf = |v: &[c64]| v.iter().map(|z| z.norm()).fold(0.0, f64::max);
                let col = c * n..(c + 1) * n;
                let be = inf(&want[col.clone()]) / (norm_p * inf(&x[col.clone()]) + inf(&b[col]));
                worst = worst.max(be);
            }
            let mut runs = vec![];
            for simd in [false, true] {
                let (mut r, mut xi) = (b.clone(), Vec::new());
                let pass = ResidualPass {
                    pattern: &p,
                    vals: &vals,
                    x: &x,
                    r: &mut r,
                    ncols,
                    xi: &mut xi,
                };
                let be = if simd {
                    simd_backward_error(pass)
                } else {
                    Some(backward_error_with(Scalar, pass))
                };
                if let Some(be) = be {
                    runs.push((be, r));
                }
            }
            assert!(!runs.is_empty());
            for (be, r) in runs {
                assert!(
                    (be - worst).abs() <= 1e-13 * worst,
                    "{ncols} columns: {be} vs {worst}"
                );
                let diff = r
                    .iter()
                    .zip(&want)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                assert!(diff < 1e-13, "{ncols} columns: residual off by {diff}");
            }
        }
    }
}
