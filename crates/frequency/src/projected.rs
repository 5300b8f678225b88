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
//! orthonormalised (two Gram–Schmidt passes) in the inner product of
//! `W = P(s₀)` — symmetric positive definite, and the modes are already
//! nearly orthogonal in it. The reduced system is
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
use dashpot_core::SecondOrderSystem;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};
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
    /// fraction of its norm before is linearly dependent and dropped.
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

/// `W`-orthonormal basis under construction (`W` SPD, applied as a
/// symmetric sparse matvec).
struct Basis<'a> {
    w: &'a SparseMat,
    v: Vec<Vec<f64>>,
    wv: Vec<Vec<f64>>,
    tol: f64,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Basis<'_> {
    /// Orthogonalises `x` against the basis twice and appends it unless
    /// it is dependent. Returns whether it was kept.
    fn push(&mut self, mut x: Vec<f64>) -> Result<bool> {
        let mut wx = vec![0.0; x.len()];
        sparse::sym_matvec(self.w.as_ref(), &x, &mut wx);
        let before = dot(&x, &wx);
        if before.is_nan() || before <= 0.0 {
            return Err(FrequencyError::Parameter {
                name: "expansion".into(),
                reason: format!(
                    "P(s0) = s0^2 M + s0 D + K is not positive definite on a basis vector (x^T P x = {before:e}); \
                     use s0 > 0 for a free-floating structure"
                ),
            });
        }
        for _pass in 0..2 {
            for (v, wv) in self.v.iter().zip(&self.wv) {
                let c = dot(wv, &x);
                x.iter_mut().zip(v).for_each(|(xi, vi)| *xi -= c * vi);
            }
        }
        sparse::sym_matvec(self.w.as_ref(), &x, &mut wx);
        let after = dot(&x, &wx);
        if after.is_nan() || after <= self.tol * self.tol * before {
            return Ok(false);
        }
        let inv = 1.0 / after.sqrt();
        x.iter_mut().for_each(|xi| *xi *= inv);
        wx.iter_mut().for_each(|xi| *xi *= inv);
        self.v.push(x);
        self.wv.push(wx);
        Ok(true)
    }
}

/// `Vᵀ A V` for any CSC `A` (`(Aᵀ v_i) · v_j`), parallel over `i`.
fn reduce(a: &SparseMat, v: &[Vec<f64>]) -> Mat<f64> {
    let r = v.len();
    let rows: Vec<Vec<f64>> = v
        .par_iter()
        .map(|vi| {
            let mut at = vec![0.0; a.ncols()];
            sparse::matvec_transpose(a.as_ref(), vi, &mut at);
            v.iter().map(|vj| dot(&at, vj)).collect()
        })
        .collect();
    Mat::from_fn(r, r, |i, j| rows[i][j])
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
        let w = Pencil::new(sys).real(s0);
        let mut basis = Basis {
            w: &w,
            v: Vec::new(),
            wv: Vec::new(),
            tol: params.drop_tol,
        };
        let mut modes_kept = 0;
        for m in modes {
            modes_kept += usize::from(basis.push(m.to_vec())?);
        }
        let mut dofs_kept = 0;
        for &d in &params.keep_dofs {
            if d >= n {
                return Err(FrequencyError::Selection {
                    what: "kept DOF".into(),
                    index: d,
                    available: n,
                });
            }
            let mut e = vec![0.0; n];
            e[d] = 1.0;
            dofs_kept += usize::from(basis.push(e)?);
        }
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
            for mut x in rhs {
                f.solve_vec(&mut x);
                if x.iter().any(|v| !v.is_finite()) {
                    return Err(FrequencyError::SingularShift {
                        shift: format!("s0 = {s0:e}"),
                        reason: "P(s0) is singular (a free-floating structure needs s0 > 0)".into(),
                    });
                }
                residual_kept += usize::from(basis.push(x)?);
            }
        }
        let v = basis.v;
        let r = v.len();
        let (mr, dr, kr) = (reduce(&sys.M, &v), reduce(&sys.D, &v), reduce(&sys.K, &v));
        let bin = Mat::from_fn(r, inputs.len(), |k, i| {
            (0..n).map(|d| v[k][d] * sel.bin[(d, i)]).sum()
        });
        let out = [0, 1, 2].map(|q| {
            Mat::from_fn(outputs.len(), r, |o, k| {
                sel.rows[o].iter().map(|&(d, c)| c[q] * v[k][d]).sum()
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
