//! Damped modes: the quadratic eigenvalue problem (QEP)
//!
//! $$ P(\lambda)\,\varphi = (\lambda^2 M + \lambda D + K)\,\varphi = 0 $$
//!
//! of a plant or of a closed loop `(Mt, Dt, Kt)` (Eq. 12), for the
//! eigenvalues nearest a real shift σ — by default the lowest frequencies.
//!
//! # Method
//! TOAR (two-level orthogonal Arnoldi; Lu, Su & Bai, SIMAX 2016) on the
//! shift-inverted first companion linearization. With the scaling
//! `λ = γ μ` (γ ≈ the lowest |λ|, so the two halves of the linearized
//! vectors are balanced) the linearization is `A z = μ B z`,
//! `A = [[0, I], [−K, −γD]]`, `B = [[I, 0], [0, γ²M]]`, `z = [φ; μφ]`, and
//! the shift-invert operator `S = (A − σ̃B)⁻¹B`, `σ̃ = σ/γ`, applied to
//! `[a; b]` is
//!
//! $$ x = -P(\sigma)^{-1}\big(\gamma M(\gamma b + \sigma a) + \gamma D a\big), \qquad
//!    S\begin{bmatrix}a\\ b\end{bmatrix} = \begin{bmatrix}x\\ a + \tilde\sigma x\end{bmatrix}, $$
//!
//! so each step costs one solve with the **n×n** `P(σ) = σ²M + σD + K`;
//! nothing of size 2n is ever factored. Its eigenvalues are
//! `θ = 1/(μ − σ̃)`, largest `|θ|` = nearest σ. The Krylov basis is stored
//! in second-order form `V = [Q U₁; Q U₂]` with one orthonormal `n × r`
//! basis `Q` (`r ≤ k + 1`) and small coefficient blocks `U₁, U₂`: memory is
//! `n·k`, not `2n·k`. Restarts are Krylov–Schur (complex Schur form of the
//! projected matrix, wanted Ritz values moved first, a real basis of the
//! kept invariant subspace, then `Q` recompressed by an SVD of the
//! coefficients).
//!
//! # Why a real shift
//! For real σ, `P(σ)` is real symmetric: core's LDLᵀ with the AMD analysis
//! of the union pattern of `M, D, K` factors it (the same symbolic analysis
//! also serves the Sturm count of the completeness check), the whole
//! Krylov process runs in real arithmetic, and the eigenvalues nearest σ in
//! the complex plane are, for a lightly damped structure and σ at or below
//! the bottom of the spectrum, the lowest frequencies — which is what a
//! control engineer asks for. Targets high in the spectrum would want a
//! complex shift (a complex LU); that is not implemented.
//!
//! # What is claimed (completeness)
//! The QEP has no Sturm count. The result states (i) the Krylov evidence:
//! the wanted Ritz values, the ones of largest `|θ|`, converged with
//! residual `‖S z − θ z‖ ≤ tol·|θ|`, so every eigenvalue with
//! `|λ − σ| < ρ` is expected among them (ρ = largest `|λ − σ|` reported;
//! evidence, not proof), and (ii) an independent cross-check: the Sturm
//! count of `K − r²M` (number of undamped frequencies below `r`) against
//! the number of QEP eigenvalues with `|λ| < r` found, at an `r ≤ ρ − |σ|`
//! (so that the disk `|λ| < r` lies inside the searched one) placed in a
//! gap of the converged magnitudes. For proportional
//! (Rayleigh) damping `|λ| = ω` exactly and the two counts agree (×2 for
//! the conjugate pairs); for light non-proportional damping they agree
//! away from clusters; overdamped modes can break it (documented in the
//! statement).
//!
//! # Rigid-body motions ([`QepParams::rigid_body`])
//! A free-floating structure has `K R = 0` for its rigid motions `R`, but
//! the assembled `K` holds them only to rounding: the linearization then
//! has a (nearly defective) cluster of eigenvalues around 0 that double
//! precision does not resolve — Ritz values scatter to ~1e-2 rad/s on the
//! medium station, with either sign of the real part. Given `R` (the
//! geometry's motions, extended over the controller DOFs and accepted as
//! rounding-level null vectors of `Kt` by `dashpot_control::deflate`), the
//! solver deflates them exactly:
//!
//! - `[R; 0]` is an exact invariant subspace of the linearization
//!   (`λ = 0`, `P(0) R = K R = 0`) whatever `D` is. `R` (Euclidean
//!   orthonormalised) becomes the first columns of `Q`, and every Krylov
//!   vector is kept orthogonal to `[R; 0]` (its top coefficients on `R` are
//!   zero): the iteration runs with `(I − VVᵀ) S` on `V^⊥`, whose
//!   eigenvalues are **exactly** those of `S` without the deflated ones
//!   (Schur deflation of an invariant subspace; no approximation).
//! - When `D R ⊂ span(M R)` (`D = αM + βK`, or no damping on the rigid
//!   motions; tested as ‖(I − Π_{MR}) D R‖ ≤ 1000 ε ‖D‖‖R‖, the
//!   rounding level of `D R`), `[0; R]` is in
//!   the invariant subspace too and is deflated as well; the projected
//!   QEP on `span(R)`, `λ² I + λ C = 0` with `C = L⁻¹RᵀDRL⁻ᵀ`,
//!   `RᵀMR = LLᵀ`, gives both rigid poles of each motion, **exactly**:
//!   `λ = 0` and `λ = −c_i` (`λ = 0` twice, reported once, for a free
//!   undamped motion; `λ = −α` for Rayleigh damping).
//! - When `D` couples them (a dashpot to ground: `D R ⊄ span(M R)`), only
//!   `λ = 0` (one per motion, exact) is deflated and reported from
//!   `span(R)`. The damped partners are genuine eigenvalues of the deflated
//!   operator, computed by the Krylov iteration like any other mode (no
//!   approximation either) and labelled rigid body when real with more
//!   than half their `M`-norm in `span(R)` ([`DampedMode::rigid_fraction`]).
//!   The Galerkin value `−c_i` of the projected problem would only be an
//!   approximation here, so it is not used.
//! - The eigenvectors of the deflated operator lack their `span(R)` part:
//!   `φ = φ_⊥ + R a`, with `a` the exact minimiser of
//!   `‖P(λ)(φ_⊥ + R a)‖₂` (an r-column least-squares problem). The
//!   reported residuals are those of the full QEP.
//!
//! What rests on `R`: `K R` is zero only to rounding (reported as
//! [`RigidDeflation::stiffness_residual`]); deflating `R` is exact for a
//! `K` perturbed at that level. Without `R` the rigid cluster is solved
//! like the rest and its modes carry large [`DampedMode::error_estimate`]s.
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::qep::{damped_modes, QepParams};
//! // m x'' + d x' + k x = 0 with m = 1, d = 0.2, k = 4: λ = −0.1 ± i sqrt(3.99)
//! let p = Pattern::from_blocks(1, [[0usize]].iter().map(|b| &b[..]));
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(1),
//!     p.assemble([(0, 0, 1.0)]), p.assemble([(0, 0, 0.2)]), p.assemble([(0, 0, 4.0)]));
//! let out = damped_modes(&sys, &QepParams { n_modes: 1, ..Default::default() }).unwrap();
//! let l = out.modes[0].lambda;
//! assert!((l.re + 0.1).abs() < 1e-12 && (l.im - 3.99f64.sqrt()).abs() < 1e-12);
//! assert!((out.modes[0].damping_ratio - 0.05).abs() < 1e-12);
//! ```
use std::time::Instant;

use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::block::{sym_matmat, NodeRuns, Operand};
use dashpot_core::sparse::sym_matvec;
use dashpot_core::tall::{inner, par_for, view};
use dashpot_core::{CoreError, SecondOrderSystem};
use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, Par};
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as c64;
use serde::Serialize;

use crate::dense;
use crate::error::{FrequencyError, Result};
use crate::pencil::Pencil;

/// Parameters of [`damped_modes`].
#[derive(Clone, Debug)]
pub struct QepParams {
    /// Number of modes wanted: an oscillatory mode is a conjugate pair
    /// `λ, λ̄` (reported once, `Im λ > 0`), an overdamped real eigenvalue
    /// counts as one mode.
    pub n_modes: usize,
    /// Real shift σ (rad/s). `None`: σ = 0 when `K` factors as
    /// nonsingular, otherwise a positive σ at the bottom of the wanted band
    /// placed by undamped Sturm counts (`place_shift`; `P(σ)` is then
    /// positive definite for `M > 0`, `D, K ≥ 0`; rigid-body modes are
    /// found as |λ| ≈ 0).
    pub shift: Option<f64>,
    /// Eigenvalue scaling γ (rad/s). `None`: estimated by two steps of
    /// inverse iteration (≈ the lowest |λ|).
    pub scale: Option<f64>,
    /// Convergence: Ritz residual `‖S z − θ z‖ ≤ tol · |θ|`.
    pub tol: f64,
    /// Largest Krylov dimension; `None`: `2·nev + max(nev, 20)` with nev
    /// the number of eigenvalues wanted (2 per mode).
    pub max_dim: Option<usize>,
    /// Restarts before giving up (the result then says `MaxRestarts`).
    pub max_restarts: usize,
    /// Seed of the deterministic start vector.
    pub seed: u64,
    /// Run the undamped Sturm-count cross-check (one more LDLᵀ).
    pub sturm_check: bool,
    /// Known exact null vectors of `K` (length n, any scaling), e.g. the
    /// geometry's rigid-body motions extended over the controller DOFs and
    /// accepted by `dashpot_control::deflate::null_subspace`. They are
    /// deflated exactly (see the module docs, *Rigid-body motions*); empty:
    /// no deflation.
    pub rigid_body: Vec<Vec<f64>>,
}

impl Default for QepParams {
    fn default() -> Self {
        QepParams {
            n_modes: 20,
            shift: None,
            scale: None,
            tol: 1e-12,
            max_dim: None,
            max_restarts: 200,
            seed: 0x5eed_da5b_0a7d,
            sturm_check: true,
            rigid_body: Vec::new(),
        }
    }
}

/// How an eigenvalue sits in the complex plane.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum ModeKind {
    /// `λ = −ζω ± iω√(1−ζ²)`, reported with `Im λ > 0`.
    Oscillatory,
    /// A real eigenvalue (overdamped, or a damped rigid-body mode).
    Real,
}

/// One damped mode `(λ, φ)` with `P(λ) φ ≈ 0`.
#[derive(Clone, Debug, Serialize)]
pub struct DampedMode {
    /// The eigenvalue (rad/s), `Im λ ≥ 0`.
    #[serde(skip)]
    pub lambda: c64,
    /// `Re λ`.
    pub real: f64,
    /// `Im λ`.
    pub imag: f64,
    /// `ω = |λ|` (rad/s), the undamped-equivalent natural frequency.
    pub omega: f64,
    /// `ω / 2π` (Hz).
    pub frequency_hz: f64,
    /// `ζ = −Re λ / |λ|`.
    pub damping_ratio: f64,
    pub kind: ModeKind,
    /// The eigenvector, unit 2-norm, largest entry real positive.
    #[serde(skip)]
    pub vector: Vec<c64>,
    /// Backward error `‖P(λ)φ‖ / ((|λ|²‖M‖ + |λ|‖D‖ + ‖K‖)‖φ‖)`, with the
    /// norms replaced by lower bounds (largest column 2-norms), so this is
    /// an upper bound of the spectral-norm backward error.
    pub backward_error: f64,
    /// `‖P(λ)φ‖₂` for the unit `φ`.
    pub residual_norm: f64,
    /// Error estimate of λ (rad/s): `|λ − θ⁻¹-Ritz value|`, the distance
    /// between the two estimates one computed pair gives — the Ritz value
    /// of the Krylov method and the root of the two-sided Rayleigh
    /// functional `φᵀP(λ)φ = 0` of its vector (the reported λ; second-order
    /// accurate in the vector error). It is an estimate, not a bound. When
    /// `|λ|` is not larger than it (rigid-body clusters of a stiff
    /// free-floating model, where residuals cannot drop below about
    /// `ε‖K‖`), the mode is not resolved from `λ = 0` in double precision.
    pub error_estimate: f64,
    /// Ritz residual of the linearized problem relative to `|θ|`.
    pub ritz_residual: f64,
    /// `a = φᵀ(2λM + D)φ` (no conjugation): the modal normalisation of the
    /// expansion `P(s)⁻¹ = Σ φφᵀ / (a (s − λ))` over all eigenvalues.
    #[serde(skip)]
    pub modal_a: c64,
    /// A rigid-body pole from the deflated subspace `span(R)`
    /// ([`QepParams::rigid_body`]), or a real mode whose vector lies mostly
    /// (`rigid_fraction > 1/2`) in it (the damped partner of a rigid motion
    /// held by a dashpot to ground).
    pub rigid_body: bool,
    /// `‖Π φ‖²_M / ‖φ‖²_M` with `Π` the `M`-orthogonal projector onto
    /// `span(R)`: the share of the mode's kinetic-energy norm in the rigid
    /// motions (0 without deflation).
    pub rigid_fraction: f64,
}

/// Why the iteration stopped.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum QepStatus {
    /// All wanted eigenvalues converged.
    Converged,
    /// The Krylov space became invariant: every Ritz value is exact; fewer
    /// modes than asked exist or are reachable from the start vector.
    Exhausted,
    /// The restart budget ran out; the modes reported are the converged
    /// ones.
    MaxRestarts,
}

/// The completeness statement of a run.
#[derive(Clone, Debug, Serialize)]
pub struct Completeness {
    /// Largest `|λ − σ|` among the reported modes: the Krylov search disk.
    pub search_radius: f64,
    /// Frequency cut `r` (rad/s) of the cross-check.
    pub cut: f64,
    /// QEP eigenvalues with `|λ| < r` found (conjugates counted).
    pub eigenvalues_below: usize,
    /// Sturm count: eigenvalues of `K φ = ω² M φ` with `ω < r` (negative
    /// pivots of `LDLᵀ(K − r²M)`); `None` when the check was not run or
    /// `K − r²M` could not be factored.
    pub undamped_below: Option<usize>,
    /// The real ones among `eigenvalues_below` (overdamped modes and
    /// rigid-body pairs).
    pub real_below: usize,
    /// With `C = eigenvalues_below − real_below`:
    /// `C/2 ≤ undamped_below ≤ C/2 + real_below` (for proportional damping
    /// each overdamped pair straddles the circle `|λ| = ω`; with no real
    /// eigenvalue inside, `eigenvalues_below == 2 · undamped_below`).
    pub consistent: Option<bool>,
    /// What is claimed, in words.
    pub statement: String,
}

/// Counters and timings of a run.
#[derive(Clone, Debug, Serialize)]
pub struct QepInfo {
    pub status: QepStatus,
    pub n: usize,
    pub requested_modes: usize,
    /// Eigenvalues (conjugates counted) that met the tolerance.
    pub converged_eigenvalues: usize,
    pub shift: f64,
    pub scale: f64,
    pub restarts: usize,
    /// Arnoldi steps = applications of the shift-invert operator (one
    /// n×n solve each).
    pub operator_applications: usize,
    /// Largest rank of the second-order basis `Q`.
    pub max_rank: usize,
    pub max_dim: usize,
    /// Entries of the LDLᵀ factor of `P(σ)`.
    pub factor_nnz: usize,
    pub factor_seconds: f64,
    pub iteration_seconds: f64,
    /// Part of `iteration_seconds` in the n×n solves (with the M, D
    /// products of the operator).
    pub solve_seconds: f64,
    /// Part of `iteration_seconds` expanding the current vector from `Q`
    /// and orthogonalising against `Q` (n × r).
    pub orthogonalization_seconds: f64,
    /// Part of `iteration_seconds` in the projected (Krylov-size) dense
    /// problems: Schur forms, reordering, Ritz residuals.
    pub projected_seconds: f64,
    /// Part of `iteration_seconds` recompressing `Q` at restarts.
    pub restart_seconds: f64,
    /// Time for the mode vectors, residuals and completeness check.
    pub postprocess_seconds: f64,
    pub completeness: Completeness,
    /// What the rigid-body deflation did (`None`: no vectors given).
    pub deflation: Option<RigidDeflation>,
}

/// The exact deflation of known rigid-body motions (module docs).
#[derive(Clone, Debug, Serialize)]
pub struct RigidDeflation {
    /// Independent motions deflated (rank of [`QepParams::rigid_body`]).
    pub motions: usize,
    /// `‖K R‖_F / (‖K‖ ‖R‖_F)` of the orthonormalised vectors (rounding
    /// level for true null vectors).
    pub stiffness_residual: f64,
    /// `‖(I − Π_{MR}) D R‖_F / (‖D‖ ‖R‖_F)`: how far `D R` is from
    /// `span(M R)` (0 for Rayleigh damping `αM + βK`).
    pub coupling: f64,
    /// `coupling > 1000 ε`: `D` couples the rigid motions to the elastic
    /// ones (e.g. a dashpot to ground), so only `λ = 0` (eigenvectors
    /// `[R; 0]`) is deflated and the damped partners are computed by the
    /// Krylov iteration; otherwise both rigid eigenvalues of each motion
    /// come from the projected problem on `span(R)`.
    pub coupled: bool,
    /// Rigid-body poles reported (entries of [`QepResult::modes`]).
    pub poles: usize,
}

/// Modes (sorted by ω) and what was done to get them.
#[derive(Clone, Debug, Serialize)]
pub struct QepResult {
    pub modes: Vec<DampedMode>,
    pub info: QepInfo,
}

/// The shift-invert operator of the scaled linearization, owning the LDLᵀ
/// of `P(σ)` (module docs for the formula).
struct ShiftInvert<'a> {
    ops: &'a Operands<'a>,
    factor: SymmetricFactor,
    sigma: f64,
    gamma: f64,
    tmp: Vec<f64>,
    tmp2: Vec<f64>,
    scratch: Vec<f64>,
}

impl ShiftInvert<'_> {
    /// `x = −P(σ)⁻¹(γ M(γ b + σ a) + γ D a)`.
    fn apply(&mut self, a: &[f64], b: &[f64], x: &mut [f64]) {
        let (g, s) = (self.gamma, self.sigma);
        for ((t, ai), bi) in self.tmp.iter_mut().zip(a).zip(b) {
            *t = g * bi + s * ai;
        }
        sym_matmat(&self.ops.m, &self.tmp, x, 1, &mut self.scratch);
        sym_matmat(&self.ops.d, a, &mut self.tmp2, 1, &mut self.scratch);
        for (xi, di) in x.iter_mut().zip(&self.tmp2) {
            *xi = -g * (*xi + di);
        }
        self.factor.solve_block_in_place(x, 1);
    }
}

/// `M`, `D`, `K` as the block products read them: with their node runs
/// (one `u32` row per run of a node's DOFs instead of a `usize` per
/// entry; the products of every step and of the residuals are bound by
/// memory bandwidth), found once per solve.
struct Operands<'a> {
    m: NodeRuns<'a>,
    d: NodeRuns<'a>,
    k: NodeRuns<'a>,
}

impl<'a> Operands<'a> {
    fn new(sys: &'a SecondOrderSystem) -> Self {
        Operands {
            m: NodeRuns::new(&sys.M),
            d: NodeRuns::new(&sys.D),
            k: NodeRuns::new(&sys.K),
        }
    }
}

/// Deterministic pseudo-random numbers in (−0.5, 0.5) (start vectors).
pub(crate) fn pseudo_random(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Factors `P(σ)`, mapping a singular matrix to a typed error.
fn factor_at(pencil: &Pencil, sym: &SymbolicFactor, sigma: f64) -> Result<SymmetricFactor> {
    match SymmetricFactor::ldlt(sym, &pencil.real(sigma)) {
        Ok(f) => Ok(f),
        Err(CoreError::ZeroPivot { dof, .. }) => Err(FrequencyError::SingularShift {
            shift: format!("{sigma:e}"),
            reason: format!("zero pivot at DOF index {dof}"),
        }),
        Err(e) => Err(e.into()),
    }
}

/// Smallest over largest pivot magnitude.
fn pivot_ratio(f: &SymmetricFactor) -> f64 {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for d in f.pivots() {
        lo = lo.min(d.abs());
        hi = hi.max(d.abs());
    }
    if hi == 0.0 {
        0.0
    } else {
        lo / hi
    }
}

/// `‖P(λ)φ‖₂` for complex λ and φ with six real sparse products.
pub fn qep_residual(sys: &SecondOrderSystem, lambda: c64, phi: &[c64]) -> f64 {
    Products::of(sys, phi).residual(lambda)
}

/// `Mφ, Dφ, Kφ` of a complex `φ` and the unconjugated quadratic forms
/// `φᵀMφ, φᵀDφ, φᵀKφ`.
struct Products {
    av: [Vec<c64>; 3],
    quad: [c64; 3],
}

/// Vectors per pass of [`Products::of_many`]: their real and imaginary
/// parts are the eight columns the block product takes in one pass.
const PRODUCT_VECTORS: usize = 4;

impl Products {
    fn of(sys: &SecondOrderSystem, phi: &[c64]) -> Products {
        let ops: [&dyn Operand; 3] = [&sys.M, &sys.D, &sys.K];
        Self::of_many(ops, &[phi]).pop().expect("one vector")
    }

    /// [`Products`] of each vector of `phis` (all of length `n`), from
    /// one pass over each of `M`, `D`, `K` for every [`PRODUCT_VECTORS`]
    /// of them (the real and imaginary parts as the columns of a block).
    fn of_many(ops: [&dyn Operand; 3], phis: &[&[c64]]) -> Vec<Products> {
        let mut out = Vec::with_capacity(phis.len());
        let mut scratch = Vec::new();
        for group in phis.chunks(PRODUCT_VECTORS) {
            let n = group[0].len();
            let cols = 2 * group.len();
            let mut x = vec![0.0; n * cols];
            for (v, phi) in group.iter().enumerate() {
                let (re, im) = x[2 * v * n..(2 * v + 2) * n].split_at_mut(n);
                for ((r, i), z) in re.iter_mut().zip(im.iter_mut()).zip(phi.iter()) {
                    (*r, *i) = (z.re, z.im);
                }
            }
            let mut y = vec![0.0; n * cols];
            let mut parts: Vec<[(Vec<c64>, c64); 3]> = Vec::with_capacity(group.len());
            parts.resize_with(group.len(), Default::default);
            for (a, op) in ops.iter().enumerate() {
                sym_matmat(*op, &x, &mut y, cols, &mut scratch);
                for (v, phi) in group.iter().enumerate() {
                    let (yr, yi) = y[2 * v * n..(2 * v + 2) * n].split_at(n);
                    let av: Vec<c64> = yr.iter().zip(yi).map(|(r, i)| c64::new(*r, *i)).collect();
                    let q = av.iter().zip(phi.iter()).map(|(a, p)| a * p).sum();
                    parts[v][a] = (av, q);
                }
            }
            out.extend(
                parts
                    .into_iter()
                    .map(|[(m, qm), (d, qd), (k, qk)]| Products {
                        av: [m, d, k],
                        quad: [qm, qd, qk],
                    }),
            );
        }
        out
    }

    /// `‖(λ²M + λD + K)φ‖₂`.
    fn residual(&self, lambda: c64) -> f64 {
        let l2 = lambda * lambda;
        let [m, d, k] = &self.av;
        m.iter()
            .zip(d)
            .zip(k)
            .map(|((m, d), k)| (l2 * m + lambda * d + k).norm_sqr())
            .sum::<f64>()
            .sqrt()
    }

    /// `φᵀP′(λ)φ = 2λ φᵀMφ + φᵀDφ`.
    fn derivative(&self, lambda: c64) -> c64 {
        lambda * 2.0 * self.quad[0] + self.quad[1]
    }

    /// The root nearest `lambda` of the two-sided Rayleigh functional
    /// `φᵀP(ρ)φ = ρ² φᵀMφ + ρ φᵀDφ + φᵀKφ = 0` (stationary at an
    /// eigenvector: its error is second order in the vector's), restricted
    /// to real roots when `real`. `None` when there is no such root.
    fn rayleigh_functional(&self, lambda: c64, real: bool) -> Option<c64> {
        let [a, b, c] = self.quad;
        if a.norm() == 0.0 {
            return None;
        }
        let disc = (b * b - a * c * 4.0).sqrt();
        let roots = [(-b + disc) / (a * 2.0), (-b - disc) / (a * 2.0)];
        roots
            .into_iter()
            .filter(|r| r.re.is_finite() && r.im.is_finite())
            .filter(|r| !real || r.im.abs() <= REAL_TOL * r.norm().max(f64::MIN_POSITIVE))
            .min_by(|x, y| (x - lambda).norm().total_cmp(&(y - lambda).norm()))
    }
}

/// The TOAR basis and projected matrix.
struct Toar {
    n: usize,
    q: Mat<f64>,
    r: usize,
    u1: DMatrix<f64>,
    u2: DMatrix<f64>,
    g: DMatrix<f64>,
    k: usize,
    kmax: usize,
    max_rank: usize,
    /// `[a; b]`, the expanded current basis vector (2n).
    a: Vec<f64>,
    x: Vec<f64>,
    solve_seconds: f64,
    orth_seconds: f64,
    /// The first `locked` columns of `Q` are the deflated rigid motions
    /// `R` (Euclidean orthonormal): every basis vector is kept orthogonal
    /// to `[R; 0]` (its top coefficients on them are zero), and to
    /// `[0; R]` too when `lock_bottom`.
    locked: usize,
    lock_bottom: bool,
    /// `a` already holds `[Q U₁[:, k]; Q U₂[:, k]]`, the expansion of the
    /// current Krylov vector (formed by the last step's final
    /// Gram–Schmidt pass), so the next step needs no pass over `Q` of its
    /// own; cleared by a restart.
    expanded: bool,
    /// The last step's first Gram–Schmidt pass was its last (the DGKS
    /// test passed at once).
    first_pass_last: bool,
}

/// The second-level (coefficient) orthogonalization of a new Krylov
/// vector, formed before the final Gram–Schmidt pass over `Q` knows the
/// norm α of the new column of `Q`: the coefficients `t₁, t₂` on the old
/// columns of `Q` (the new column's are α and σ̃α, untouched by it: the
/// new row of `U` is zero), their squared norm before it, and its
/// coefficients `h` on the earlier Krylov vectors.
struct Level2 {
    t1: Vec<f64>,
    t2: Vec<f64>,
    before2: f64,
    h: Vec<f64>,
}

enum Step {
    Ok,
    Invariant,
}

impl Toar {
    /// A basis with the start vector (made orthogonal to the locked
    /// vectors `rigid`, orthonormal) as its first Krylov vector.
    fn new(n: usize, kmax: usize, start: &[f64], rigid: &[Vec<f64>], lock_bottom: bool) -> Toar {
        let locked = rigid.len();
        let rmax = kmax + 2 + locked;
        let mut q = Mat::<f64>::zeros(n, rmax);
        for (j, v) in rigid.iter().enumerate() {
            q.col_as_slice_mut(j).copy_from_slice(v);
        }
        let mut x = start.to_vec();
        for _ in 0..2 {
            for v in rigid {
                let c: f64 = v.iter().zip(&x).map(|(a, b)| a * b).sum();
                for (xi, vi) in x.iter_mut().zip(v) {
                    *xi -= c * vi;
                }
            }
        }
        let nrm = norm(&x);
        for (qi, s) in q.col_as_slice_mut(locked).iter_mut().zip(&x) {
            *qi = s / nrm;
        }
        let mut u1 = DMatrix::zeros(rmax, kmax + 1);
        u1[(locked, 0)] = 1.0;
        Toar {
            locked,
            lock_bottom,
            n,
            q,
            r: locked + 1,
            u1,
            u2: DMatrix::zeros(rmax, kmax + 1),
            g: DMatrix::zeros(kmax + 1, kmax),
            k: 0,
            kmax,
            max_rank: 1,
            a: vec![0.0; 2 * n],
            x: vec![0.0; n],
            solve_seconds: 0.0,
            orth_seconds: 0.0,
            expanded: false,
            first_pass_last: false,
        }
    }

    fn par(&self) -> Par {
        if self.n >= 4096 {
            Par::rayon(0)
        } else {
            Par::Seq
        }
    }

    /// The first `r` columns of `Q` as slices.
    fn columns(&self, r: usize) -> Vec<&[f64]> {
        (0..r)
            .map(|j| {
                self.q
                    .col(j)
                    .try_as_col_major()
                    .expect("contiguous column")
                    .as_slice()
            })
            .collect()
    }

    /// `[a, b] = Q[:, :r] [c1, c2]` in one pass over `Q` (the step is
    /// memory-bound: `Q` is `n × r`), by row blocks in parallel: each block
    /// of `a` and `b` stays in cache while the columns of `Q` stream by.
    fn expand2(&self, c1: &[f64], c2: &[f64], ab: &mut [f64]) {
        use rayon::prelude::*;
        let (n, r) = (self.n, self.r);
        let (a, b) = ab.split_at_mut(n);
        const BLOCK: usize = 2048;
        let q = self.q.as_ref();
        let work = |(blk, (ab_a, ab_b)): (usize, (&mut [f64], &mut [f64]))| {
            let start = blk * BLOCK;
            ab_a.fill(0.0);
            ab_b.fill(0.0);
            for j in 0..r {
                let col = &q
                    .col(j)
                    .try_as_col_major()
                    .expect("contiguous column")
                    .as_slice()[start..start + ab_a.len()];
                let (x, y) = (c1[j], c2[j]);
                for ((ai, bi), qi) in ab_a.iter_mut().zip(ab_b.iter_mut()).zip(col) {
                    *ai += x * qi;
                    *bi += y * qi;
                }
            }
        };
        if n >= 4096 {
            a.par_chunks_mut(BLOCK)
                .zip(b.par_chunks_mut(BLOCK))
                .enumerate()
                .for_each(work);
        } else {
            a.chunks_mut(BLOCK)
                .zip(b.chunks_mut(BLOCK))
                .enumerate()
                .for_each(work);
        }
    }

    /// [`Level2`] of the new vector whose coefficients on the first `r`
    /// columns of `Q` are `s` (the Gram–Schmidt sums), for the current
    /// vector's bottom coefficients `c1`: top `s`, bottom `c1 + σ̃ s`, made
    /// orthogonal to the exactly invariant `[R; 0]` (and `[0; R]`) by
    /// zeroing their coefficients on the locked columns, then to the
    /// Krylov vectors `0..=k` (classical Gram–Schmidt, twice).
    fn level2(&self, s: &[f64], c1: &[f64], sigma_s: f64) -> Level2 {
        let (r, k) = (s.len(), self.k);
        let mut t1 = DVector::from_column_slice(s);
        let mut t2 = DVector::from_fn(r, |i, _| c1[i] + sigma_s * s[i]);
        for i in 0..self.locked {
            t1[i] = 0.0;
            if self.lock_bottom {
                t2[i] = 0.0;
            }
        }
        let before2 = t1.norm_squared() + t2.norm_squared();
        let mut h = DVector::<f64>::zeros(k + 1);
        let u1 = self.u1.view((0, 0), (r, k + 1));
        let u2 = self.u2.view((0, 0), (r, k + 1));
        for _ in 0..2 {
            let c = u1.transpose() * &t1 + u2.transpose() * &t2;
            t1 -= u1 * &c;
            t2 -= u2 * &c;
            h += c;
        }
        Level2 {
            t1: t1.as_slice().to_vec(),
            t2: t2.as_slice().to_vec(),
            before2,
            h: h.as_slice().to_vec(),
        }
    }

    /// One Arnoldi step: appends basis vector `k + 1`.
    fn step(&mut self, op: &mut ShiftInvert<'_>, sigma_s: f64) -> Step {
        let (n, r, k) = (self.n, self.r, self.k);
        let c1: Vec<f64> = (0..r).map(|i| self.u1[(i, k)]).collect();
        let mut ab = std::mem::take(&mut self.a);
        let mut x = std::mem::take(&mut self.x);
        let te = Instant::now();
        if !std::mem::take(&mut self.expanded) {
            let c2: Vec<f64> = (0..r).map(|i| self.u2[(i, k)]).collect();
            self.expand2(&c1, &c2, &mut ab);
        }
        let t0 = Instant::now();
        self.orth_seconds += (t0 - te).as_secs_f64();
        {
            let (a, b) = ab.split_at(n);
            op.apply(a, b, &mut x);
        }
        let t1 = Instant::now();
        self.solve_seconds += (t1 - t0).as_secs_f64();
        // orthogonalise x against Q: classical Gram–Schmidt, repeated
        // when the norm drops below 1/√2 of what it was (DGKS criterion).
        // Q is read once for the first projection, then once per pass:
        // each pass's update is fused with the next pass's projection,
        // discarded when no pass follows, and, in a pass expected to be
        // the last, with the expansion of the next Krylov vector (`Level2`:
        // its coefficients on the old columns of Q are known before the
        // pass), which the next step then needs no pass of its own for.
        // Medium station, 77 steps of two passes each: the expansion adds
        // 0.7 ms to a 2.5 ms pass, a separate expansion took 2.5 ms; so it
        // is formed in the first pass only when the last step's first pass
        // was its last
        let cols = self.columns(r);
        let par = n >= 4096;
        let mut s = vec![0.0; r];
        let (mut c, x2) = project(&cols, &x, par);
        let x_norm = x2.sqrt();
        let (mut before, mut alpha) = (x_norm, x_norm);
        let mut l2 = None;
        for pass in 0..3 {
            for (si, ci) in s.iter_mut().zip(&c) {
                *si += ci;
            }
            let speculate = pass > 0 || self.first_pass_last;
            let next_l2 = speculate.then(|| self.level2(&s, &c1, sigma_s));
            let (a, b) = ab.split_at_mut(n);
            let (next, a2) = update_project(&cols, &c, &mut x, (next_l2.as_ref(), a, b), par);
            l2 = next_l2;
            alpha = a2.sqrt();
            if alpha > std::f64::consts::FRAC_1_SQRT_2 * before {
                self.first_pass_last = pass == 0;
                break;
            }
            before = alpha;
            c = next;
        }
        // the final pass formed no expansion (the first, against the
        // prediction): the coefficients now, the next step expands
        let expanded_here = l2.is_some();
        let l2 = l2.unwrap_or_else(|| self.level2(&s, &c1, sigma_s));
        // the new column of Q, and its coefficient α in the new vector
        let new_col = alpha > 1e-13 * x_norm && r < self.q.ncols();
        let a_r = if new_col { alpha } else { 0.0 };
        if new_col {
            for (qi, xi) in self.q.col_as_slice_mut(r).iter_mut().zip(&x) {
                *qi = xi / alpha;
            }
            for j in 0..=self.kmax {
                self.u1[(r, j)] = 0.0;
                self.u2[(r, j)] = 0.0;
            }
        }
        let r_new = r + usize::from(new_col);
        self.r = r_new;
        self.max_rank = self.max_rank.max(r_new);
        let tail2 = a_r * a_r * (1.0 + sigma_s * sigma_s);
        let tn0 = (l2.before2 + tail2).sqrt();
        let beta = (l2.t1.iter().chain(&l2.t2).map(|t| t * t).sum::<f64>() + tail2).sqrt();
        for (i, &hi) in l2.h.iter().enumerate() {
            self.g[(i, k)] = hi;
        }
        self.g[(k + 1, k)] = beta;
        self.k = k + 1;
        if beta <= 1e-14 * tn0 {
            self.a = ab;
            self.x = x;
            self.orth_seconds += t1.elapsed().as_secs_f64();
            return Step::Invariant;
        }
        for i in 0..r {
            self.u1[(i, k + 1)] = l2.t1[i] / beta;
            self.u2[(i, k + 1)] = l2.t2[i] / beta;
        }
        if new_col {
            self.u1[(r, k + 1)] = a_r / beta;
            self.u2[(r, k + 1)] = sigma_s * a_r / beta;
        }
        // the next vector [Q U₁[:, k+1]; Q U₂[:, k+1]]: the final pass
        // left Q t₁, Q t₂ (old columns) in `ab`; the new column adds
        // α q_r = x (top) and σ̃ x (bottom)
        if expanded_here {
            finish_expansion(&mut ab, &x, new_col, sigma_s, beta, par);
            self.expanded = true;
        }
        self.a = ab;
        self.x = x;
        self.orth_seconds += t1.elapsed().as_secs_f64();
        Step::Ok
    }

    /// Krylov–Schur restart keeping the invariant subspace of `G_k` with
    /// real basis `w` (k × p), then recompressing `Q`.
    fn restart(&mut self, w: &DMatrix<f64>) {
        let (k, r, p) = (self.k, self.r, w.ncols());
        let gk = self.g.view((0, 0), (k, k)).into_owned();
        let grow = self.g.view((k, 0), (1, k)).into_owned();
        let t = w.transpose() * &gk * w;
        let b = &grow * w;
        let u1k = self.u1.view((0, 0), (r, k)).into_owned();
        let u2k = self.u2.view((0, 0), (r, k)).into_owned();
        let mut c = DMatrix::<f64>::zeros(r, 2 * (p + 1));
        let u1w = &u1k * w;
        let u2w = &u2k * w;
        for j in 0..p {
            for i in 0..r {
                c[(i, j)] = u1w[(i, j)];
                c[(i, p + 1 + j)] = u2w[(i, j)];
            }
        }
        for i in 0..r {
            c[(i, p)] = self.u1[(i, k)];
            c[(i, 2 * p + 1)] = self.u2[(i, k)];
        }
        // the locked columns of Q stay; the others are recompressed:
        // Q[:, l..] ← Q[:, l..] X with X an orthonormal basis of the range
        // of the coefficient rows l..r
        let l = self.locked;
        let c_free = c.rows(l, r - l).into_owned();
        let x = dense::orthonormal_range(&c_free, 1e-14);
        let rn = l + x.ncols();
        let mut coeffs = DMatrix::<f64>::zeros(rn, c.ncols());
        coeffs.rows_mut(0, l).copy_from(&c.rows(0, l));
        coeffs
            .rows_mut(l, rn - l)
            .copy_from(&(x.transpose() * &c_free));
        let xf = Mat::<f64>::from_fn(r - l, rn - l, |i, j| x[(i, j)]);
        let block = 2048;
        let mut tmp = Mat::<f64>::zeros(block, rn - l);
        let mut start = 0;
        while start < self.n {
            let len = block.min(self.n - start);
            let src = self.q.as_ref().submatrix(start, l, len, r - l);
            let mut dst = tmp.as_mut().subrows_mut(0, len);
            matmul(
                dst.rb_mut(),
                Accum::Replace,
                src,
                xf.as_ref(),
                1.0,
                Par::Seq,
            );
            self.q
                .as_mut()
                .submatrix_mut(start, l, len, rn - l)
                .copy_from(dst.rb());
            start += len;
        }
        self.u1.fill(0.0);
        self.u2.fill(0.0);
        for j in 0..=p {
            for i in 0..rn {
                self.u1[(i, j)] = coeffs[(i, j)];
                self.u2[(i, j)] = coeffs[(i, p + 1 + j)];
            }
        }
        self.g.fill(0.0);
        for i in 0..p {
            for j in 0..p {
                self.g[(i, j)] = t[(i, j)];
            }
            self.g[(p, i)] = b[(0, i)];
        }
        self.k = p;
        self.r = rn;
        self.expanded = false;
    }
}

/// Rows per cache block of [`project`] and [`update_project`]: a block of
/// `Q` (`r` columns of 1024 rows: 0.7 MB at `r` = 90) stays in L2 between
/// the update of `x` and its projection.
const ORTH_ROWS: usize = 1024;

/// Rows per parallel task of the Gram–Schmidt kernels.
const ORTH_TASK_ROWS: usize = 16 * ORTH_ROWS;

/// `xᵀ y`, eight partial sums (vectorised; a fixed order, so the same
/// bits on every run).
fn dot8(x: &[f64], y: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (xc, yc) = (x.chunks_exact(8), y.chunks_exact(8));
    let tail: f64 = xc
        .remainder()
        .iter()
        .zip(yc.remainder())
        .map(|(a, b)| a * b)
        .sum();
    for (a, b) in xc.zip(yc) {
        for l in 0..8 {
            acc[l] += a[l] * b[l];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// Sums the `len`-value results of the row tasks in task order (the same
/// bits whatever the thread count).
fn sum_parts(parts: Vec<Vec<f64>>, len: usize) -> Vec<f64> {
    parts.into_iter().fold(vec![0.0; len], |mut acc, p| {
        acc.iter_mut().zip(p).for_each(|(a, v)| *a += v);
        acc
    })
}

/// The smallest number of row tasks one thread takes: all of them unless
/// `par`.
fn min_tasks(par: bool) -> usize {
    if par {
        1
    } else {
        usize::MAX
    }
}

/// `(Qᵀ x, ‖x‖²)` for the columns `q` of `Q`.
fn project(q: &[&[f64]], x: &[f64], par: bool) -> (Vec<f64>, f64) {
    use rayon::prelude::*;
    let r = q.len();
    let parts = x
        .par_chunks(ORTH_TASK_ROWS)
        .with_min_len(min_tasks(par))
        .enumerate()
        .map(|(t, xt)| {
            let start = t * ORTH_TASK_ROWS;
            let mut part = vec![0.0; r + 1];
            for (b, xb) in xt.chunks(ORTH_ROWS).enumerate() {
                let s0 = start + b * ORTH_ROWS;
                for (p, qj) in part.iter_mut().zip(q) {
                    *p += dot8(&qj[s0..s0 + xb.len()], xb);
                }
                part[r] += dot8(xb, xb);
            }
            part
        })
        .collect();
    let mut h = sum_parts(parts, r + 1);
    let x2 = h.pop().expect("norm");
    (h, x2)
}

/// `x ← x − Q c`, and `(Qᵀ x, ‖x‖²)` of the updated `x` from the same pass
/// over `Q`: each row block of `Q` is read from memory for the update and
/// again from cache for the projection (one read of `Q` for what two
/// Gram–Schmidt passes would read twice). The same read also forms
/// `a = Q t₁`, `b = Q t₂` of the coefficients `l2` the new Krylov vector
/// has on these columns should this pass be the last ([`Level2`]).
fn update_project(
    q: &[&[f64]],
    c: &[f64],
    x: &mut [f64],
    (l2, a, b): (Option<&Level2>, &mut [f64], &mut [f64]),
    par: bool,
) -> (Vec<f64>, f64) {
    use rayon::prelude::*;
    let r = q.len();
    let parts = x
        .par_chunks_mut(ORTH_TASK_ROWS)
        .zip(a.par_chunks_mut(ORTH_TASK_ROWS))
        .zip(b.par_chunks_mut(ORTH_TASK_ROWS))
        .with_min_len(min_tasks(par))
        .enumerate()
        .map(|(t, ((xt, at), bt))| {
            let start = t * ORTH_TASK_ROWS;
            let mut part = vec![0.0; r + 1];
            let blocks = xt
                .chunks_mut(ORTH_ROWS)
                .zip(at.chunks_mut(ORTH_ROWS))
                .zip(bt.chunks_mut(ORTH_ROWS));
            for (blk, ((xb, ab), bb)) in blocks.enumerate() {
                let (s0, len) = (start + blk * ORTH_ROWS, xb.len());
                match l2 {
                    Some(l2) => {
                        update_block::<true>(q, (s0, len), c, (&l2.t1, &l2.t2), (xb, ab, bb))
                    }
                    None => update_block::<false>(q, (s0, len), c, (&[], &[]), (xb, ab, bb)),
                }
                for (p, qj) in part.iter_mut().zip(q) {
                    *p += dot8(&qj[s0..s0 + len], xb);
                }
                part[r] += dot8(xb, xb);
            }
            part
        })
        .collect();
    let mut h = sum_parts(parts, r + 1);
    let x2 = h.pop().expect("norm");
    (h, x2)
}

/// One row block of [`update_project`]: `x -= Q c` on rows
/// `s0..s0 + len`, and with `EXPAND` also `a = Q e₁`, `b = Q e₂` from the
/// same read of each column of `Q` (without it `e₁`, `e₂`, `a`, `b` are
/// not touched).
fn update_block<const EXPAND: bool>(
    q: &[&[f64]],
    (s0, len): (usize, usize),
    c: &[f64],
    (e1, e2): (&[f64], &[f64]),
    (xb, ab, bb): (&mut [f64], &mut [f64], &mut [f64]),
) {
    let r = q.len();
    let col = |j: usize| &q[j][s0..s0 + len];
    if EXPAND {
        ab.fill(0.0);
        bb.fill(0.0);
    }
    let mut j = 0;
    while j + 4 <= r {
        let (q0, q1, q2, q3) = (col(j), col(j + 1), col(j + 2), col(j + 3));
        let (c0, c1, c2, c3) = (c[j], c[j + 1], c[j + 2], c[j + 3]);
        if EXPAND {
            let (f0, f1, f2, f3) = (e1[j], e1[j + 1], e1[j + 2], e1[j + 3]);
            let (g0, g1, g2, g3) = (e2[j], e2[j + 1], e2[j + 2], e2[j + 3]);
            for i in 0..len {
                let (v0, v1, v2, v3) = (q0[i], q1[i], q2[i], q3[i]);
                xb[i] -= c0 * v0 + c1 * v1 + c2 * v2 + c3 * v3;
                ab[i] += f0 * v0 + f1 * v1 + f2 * v2 + f3 * v3;
                bb[i] += g0 * v0 + g1 * v1 + g2 * v2 + g3 * v3;
            }
        } else {
            for i in 0..len {
                xb[i] -= c0 * q0[i] + c1 * q1[i] + c2 * q2[i] + c3 * q3[i];
            }
        }
        j += 4;
    }
    for jj in j..r {
        let qj = col(jj);
        let cj = c[jj];
        if EXPAND {
            let (fj, gj) = (e1[jj], e2[jj]);
            for (((xi, ai), bi), qi) in xb.iter_mut().zip(ab.iter_mut()).zip(bb.iter_mut()).zip(qj)
            {
                *xi -= cj * qi;
                *ai += fj * qi;
                *bi += gj * qi;
            }
        } else {
            for (xi, qi) in xb.iter_mut().zip(qj) {
                *xi -= cj * qi;
            }
        }
    }
}

/// `[a; b] ← ([a; b] + [x; σ̃ x]) / β` (the new column's part, when there
/// is one), or `[a; b] / β`: the next Krylov vector expanded.
fn finish_expansion(ab: &mut [f64], x: &[f64], new_col: bool, sigma_s: f64, beta: f64, par: bool) {
    use rayon::prelude::*;
    let n = x.len();
    let (a, b) = ab.split_at_mut(n);
    let inv = 1.0 / beta;
    a.par_chunks_mut(ORTH_TASK_ROWS)
        .zip(b.par_chunks_mut(ORTH_TASK_ROWS))
        .zip(x.par_chunks(ORTH_TASK_ROWS))
        .with_min_len(min_tasks(par))
        .for_each(|((at, bt), xt)| {
            if new_col {
                for ((ai, bi), xi) in at.iter_mut().zip(bt.iter_mut()).zip(xt) {
                    *ai = (*ai + xi) * inv;
                    *bi = (*bi + sigma_s * xi) * inv;
                }
            } else {
                at.iter_mut().chain(bt.iter_mut()).for_each(|v| *v *= inv);
            }
        });
}

/// Ritz values of the projected matrix, sorted by decreasing `|θ|`.
struct Ritz {
    z: DMatrix<c64>,
    t: DMatrix<c64>,
    /// Schur positions in order of decreasing |θ|.
    order: Vec<usize>,
    /// `|gᵀ y| / |θ|` per Schur position.
    residual: Vec<f64>,
}

fn ritz(toar: &Toar) -> Ritz {
    let k = toar.k;
    let gk = toar.g.view((0, 0), (k, k)).into_owned();
    let (z, t) = dense::complex_schur(&gk);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| t[(b, b)].norm().total_cmp(&t[(a, a)].norm()));
    let g = toar.g.view((k, 0), (1, k)).map(|v| c64::new(v, 0.0));
    let residual = (0..k)
        .map(|i| {
            let y = &z * dense::triangular_eigenvector(&t, i);
            let rho = (&g * &y)[(0, 0)].norm();
            rho / t[(i, i)].norm().max(f64::MIN_POSITIVE)
        })
        .collect();
    Ritz {
        z,
        t,
        order,
        residual,
    }
}

/// Tolerance under which a Ritz value counts as real.
const REAL_TOL: f64 = 1e-9;

/// How many of the sorted Ritz values make up `n_modes` modes without
/// splitting a conjugate pair, capped at `cap`, and whether that many
/// modes were reached.
fn wanted_count(ritz: &Ritz, n_modes: usize, cap: usize) -> (usize, bool) {
    let theta = |p: usize| ritz.t[(ritz.order[p], ritz.order[p])];
    let len = ritz.order.len().min(cap);
    let mut modes2 = 0; // twice the mode count
    let mut count = 0;
    while count < len && modes2 < 2 * n_modes {
        let th = theta(count);
        modes2 += if th.im.abs() <= REAL_TOL * th.norm() {
            2
        } else {
            1
        };
        count += 1;
    }
    (extend_pair(ritz, count, len), modes2 >= 2 * n_modes)
}

/// Extends `count` by one when the next Ritz value is the conjugate of the
/// last kept one.
fn extend_pair(ritz: &Ritz, count: usize, len: usize) -> usize {
    if count == 0 || count >= len {
        return count;
    }
    let o = &ritz.order;
    let last = ritz.t[(o[count - 1], o[count - 1])];
    if last.im.abs() <= REAL_TOL * last.norm() {
        return count;
    }
    // is the conjugate of `last` already among the kept ones?
    let paired = (0..count - 1).any(|p| {
        let v = ritz.t[(o[p], o[p])];
        (v - last.conj()).norm() <= 1e-8 * last.norm()
    });
    if paired {
        count
    } else {
        count + 1
    }
}

/// Computes the damped modes nearest the shift (module docs).
///
/// # Errors
/// Structural validation errors of the system, a singular `P(σ)` at a
/// user-given shift, or invalid parameters.
pub fn damped_modes(sys: &SecondOrderSystem, params: &QepParams) -> Result<QepResult> {
    sys.validate_structure()?;
    let n = sys.n();
    if params.n_modes == 0 {
        return Err(FrequencyError::Parameter {
            name: "n_modes".into(),
            reason: "at least one mode must be asked for".into(),
        });
    }
    if !(params.tol > 0.0 && params.tol < 1.0) {
        return Err(FrequencyError::Parameter {
            name: "tol".into(),
            reason: format!("{} is not in (0, 1)", params.tol),
        });
    }
    let t0 = Instant::now();
    let pencil = Pencil::new(sys);
    let operands = Operands::new(sys);
    let mut rigid = Rigid::prepare(sys, &operands, &pencil, &params.rigid_body)?;
    // fundamental supernodes: the block sweeps of core's solve, on the
    // subtrees of the elimination tree in parallel (medium station, idle
    // machine, alternating runs: the 91 solves 0.90 -> 0.75 s against
    // the relaxed analysis with faer's sequential solve)
    let sym = SymbolicFactor::analyze_supernodal(&pencil.real(0.0))?;
    let (sigma, factor) = match params.shift {
        Some(s) if !s.is_finite() => {
            return Err(FrequencyError::Parameter {
                name: "shift".into(),
                reason: format!("{s} is not finite"),
            })
        }
        Some(s) => (s, factor_at(&pencil, &sym, s)?),
        // given rigid motions make K singular: no factorization at 0
        None => match (rigid.len() == 0)
            .then(|| factor_at(&pencil, &sym, 0.0))
            .and_then(|f| f.ok().filter(|f| pivot_ratio(f) > 1e-14))
        {
            Some(f) => (0.0, f),
            None => {
                let s = place_shift(sys, &pencil, &sym, params.n_modes);
                (s, factor_at(&pencil, &sym, s)?)
            }
        },
    };
    let factor_seconds = t0.elapsed().as_secs_f64();
    let mut op = ShiftInvert {
        ops: &operands,
        factor,
        sigma,
        gamma: 1.0,
        tmp: vec![0.0; n],
        tmp2: vec![0.0; n],
        scratch: Vec::new(),
    };
    let gamma = match params.scale {
        Some(g) if g > 0.0 && g.is_finite() => g,
        Some(g) => {
            return Err(FrequencyError::Parameter {
                name: "scale".into(),
                reason: format!("{g} is not a positive number"),
            })
        }
        None => estimate_scale(&mut op, sys, params.seed, &rigid.r),
    };
    op.gamma = gamma;
    let sigma_s = sigma / gamma;
    tracing::info!(
        "qep: {n} DOF, shift sigma = {sigma:.4e} rad/s, scale gamma = {gamma:.4e} rad/s, \
         P(sigma) factored in {factor_seconds:.2} s (nnz(L) = {})",
        sym.nnz_l()
    );

    // rigid-body poles from span(R); the Krylov iteration looks for the
    // remaining modes
    let rigid_zero = 1e3 * f64::EPSILON * pencil.norm_d / pencil.norm_m.max(f64::MIN_POSITIVE);
    let rigid_poles = rigid.poles(rigid_zero);
    rigid.info.poles = rigid_poles.len();
    let krylov_modes = params.n_modes.saturating_sub(rigid_poles.len()).max(1);

    let t1 = Instant::now();
    let n_eig_max = 2 * n;
    let nev = (2 * krylov_modes).min(n_eig_max);
    let kmax = params
        .max_dim
        .unwrap_or(2 * nev + nev.max(20))
        .max(nev + 2)
        .min(n_eig_max);
    let start = pseudo_random(n, params.seed);
    let mut toar = Toar::new(n, kmax, &start, &rigid.r, !rigid.info.coupled);
    let mut restarts = 0;
    let mut applications = 0;
    let mut projected_seconds = 0.0;
    let mut restart_seconds = 0.0;
    let check_every = (nev / 4).max(1);
    let status;
    let final_ritz;
    let mut final_count;
    loop {
        let invariant = matches!(toar.step(&mut op, sigma_s), Step::Invariant);
        applications += 1;
        let full = toar.k == kmax;
        if !(invariant || full || (toar.k >= nev && toar.k.is_multiple_of(check_every))) {
            continue;
        }
        let tp = Instant::now();
        let rz = ritz(&toar);
        let (count, enough) = wanted_count(&rz, krylov_modes, toar.k);
        let converged = (0..count).all(|p| rz.residual[rz.order[p]] <= params.tol);
        projected_seconds += tp.elapsed().as_secs_f64();
        tracing::debug!(
            "qep: k = {}, rank {}, restart {restarts}: {} of {count} wanted Ritz values converged",
            toar.k,
            toar.r,
            (0..count)
                .filter(|&p| rz.residual[rz.order[p]] <= params.tol)
                .count()
        );
        if invariant {
            status = QepStatus::Exhausted;
            final_count = count;
            final_ritz = rz;
            break;
        }
        if converged && enough {
            status = QepStatus::Converged;
            final_count = count;
            final_ritz = rz;
            break;
        }
        if full {
            if restarts >= params.max_restarts {
                status = QepStatus::MaxRestarts;
                final_count = (0..count)
                    .take_while(|&p| rz.residual[rz.order[p]] <= params.tol)
                    .count();
                final_ritz = rz;
                break;
            }
            // keep the wanted ones and half of the rest
            let keep = extend_pair(&rz, count + (kmax - count) / 2, kmax).min(kmax - 1);
            let mut rz = rz;
            let mut select = vec![false; kmax];
            for p in 0..keep {
                select[rz.order[p]] = true;
            }
            let tp = Instant::now();
            dense::reorder(&mut rz.t, &mut rz.z, &select);
            let wc = rz.z.columns(0, keep).into_owned();
            let w = dense::real_basis(&wc, 1e-8);
            projected_seconds += tp.elapsed().as_secs_f64();
            let tr = Instant::now();
            toar.restart(&w);
            restart_seconds += tr.elapsed().as_secs_f64();
            restarts += 1;
        }
    }
    if status == QepStatus::Exhausted {
        final_count = final_ritz.order.len();
    }
    let iteration_seconds = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();

    // --- candidate pairs from the converged Ritz values (Im λ ≥ 0)
    let rz = &final_ritz;
    let k = toar.k;
    let r = toar.r;
    let u1 = toar.u1.view((0, 0), (r, k)).map(|v| c64::new(v, 0.0));
    let mut cands: Vec<Candidate> = Vec::new();
    let mut converged_eigenvalues = 0;
    for p in 0..final_count {
        let i = rz.order[p];
        let theta = rz.t[(i, i)];
        if status != QepStatus::Exhausted && rz.residual[i] > params.tol {
            continue;
        }
        converged_eigenvalues += 1;
        let mu = c64::new(sigma_s, 0.0) + theta.inv();
        let is_real = theta.im.abs() <= REAL_TOL * theta.norm();
        if !is_real && mu.im < 0.0 {
            continue; // the conjugate is reported
        }
        let lambda = if is_real {
            c64::new(gamma * mu.re, 0.0)
        } else {
            mu * gamma
        };
        let y = &rz.z * dense::triangular_eigenvector(&rz.t, i);
        cands.push(Candidate {
            lambda,
            is_real,
            coef: &u1 * &y,
            ritz_residual: rz.residual[i],
        });
    }
    let vectors = candidate_vectors(&toar, &cands);
    let ops: [&dyn Operand; 3] = [&operands.m, &operands.d, &operands.k];
    let mut modes = Vec::new();
    // in groups (one pass over M, D, K per group for all its products;
    // the products of a group are held until its modes are made)
    let groups = cands
        .chunks(PRODUCT_VECTORS)
        .zip(vectors.chunks(PRODUCT_VECTORS));
    let mut group_products = groups.map(|(cands, vectors)| {
        let mut vectors = vectors.to_vec();
        if rigid.len() > 0 {
            let refs: Vec<&[c64]> = vectors.iter().map(|v| &v[..]).collect();
            let deflated = Products::of_many(ops, &refs);
            for ((cand, v), p) in cands.iter().zip(&mut vectors).zip(&deflated) {
                rigid.complete(p, cand.lambda, v);
            }
        }
        for (cand, v) in cands.iter().zip(&mut vectors) {
            normalise(v, cand.is_real);
        }
        let refs: Vec<&[c64]> = vectors.iter().map(|v| &v[..]).collect();
        let products = Products::of_many(ops, &refs);
        vectors.into_iter().zip(products).collect::<Vec<_>>()
    });
    let mut pending = Vec::new().into_iter();
    for cand in &cands {
        let (vector, products) = match pending.next() {
            Some(vp) => vp,
            None => {
                pending = group_products
                    .next()
                    .expect("a group per candidate")
                    .into_iter();
                pending.next().expect("a vector per candidate")
            }
        };
        let (lambda, is_real) = (cand.lambda, cand.is_real);
        // the Ritz value and the Rayleigh functional of the Ritz vector: two
        // estimates of λ from one pair; the functional is reported, their
        // difference is the error estimate (large where the pair is not
        // resolved in double precision, e.g. rigid-body clusters)
        let ritz_lambda = lambda;
        let lambda = match products.rayleigh_functional(lambda, is_real) {
            Some(l) if is_real => c64::new(l.re, 0.0),
            Some(l) if l.im >= 0.0 => l,
            Some(l) => l.conj(),
            None => lambda,
        };
        let error_estimate = (lambda - ritz_lambda).norm();
        let residual_norm = products.residual(lambda);
        let a = products.derivative(lambda);
        let omega = lambda.norm();
        let rigid_fraction = rigid.fraction(&vector, &products.av[0]);
        modes.push(DampedMode {
            rigid_body: is_real && rigid_fraction > 0.5,
            rigid_fraction,
            lambda,
            real: lambda.re,
            imag: lambda.im,
            omega,
            frequency_hz: omega / (2.0 * std::f64::consts::PI),
            // `+ 0.0`: an undamped mode (Re λ = 0) has ζ = 0, not −0
            damping_ratio: if omega > 0.0 {
                -lambda.re / omega + 0.0
            } else {
                0.0
            },
            kind: if is_real {
                ModeKind::Real
            } else {
                ModeKind::Oscillatory
            },
            vector,
            backward_error: residual_norm / pencil.scale_at(omega).max(f64::MIN_POSITIVE),
            residual_norm,
            error_estimate,
            ritz_residual: cand.ritz_residual,
            modal_a: a,
        });
    }
    // the rigid-body poles of span(R)
    let pole_vectors: Vec<Vec<c64>> = rigid_poles
        .iter()
        .map(|(_, v)| {
            let mut vector: Vec<c64> = v.iter().map(|x| c64::new(*x, 0.0)).collect();
            normalise(&mut vector, true);
            vector
        })
        .collect();
    let refs: Vec<&[c64]> = pole_vectors.iter().map(|v| &v[..]).collect();
    let pole_products = Products::of_many(ops, &refs);
    for (((lambda, _), vector), products) in rigid_poles.iter().zip(pole_vectors).zip(pole_products)
    {
        let lambda = c64::new(*lambda, 0.0);
        let residual_norm = products.residual(lambda);
        let omega = lambda.norm();
        modes.push(DampedMode {
            lambda,
            real: lambda.re,
            imag: 0.0,
            omega,
            frequency_hz: omega / (2.0 * std::f64::consts::PI),
            damping_ratio: if omega > 0.0 { 1.0 } else { 0.0 },
            kind: ModeKind::Real,
            backward_error: residual_norm / pencil.scale_at(omega).max(f64::MIN_POSITIVE),
            residual_norm,
            error_estimate: 0.0,
            ritz_residual: 0.0,
            modal_a: products.derivative(lambda),
            rigid_body: true,
            rigid_fraction: rigid.fraction(&vector, &products.av[0]),
            vector,
        });
    }
    modes.sort_by(|a, b| a.omega.total_cmp(&b.omega));
    modes.truncate(params.n_modes);

    // --- completeness
    // (|λ|, λ real) of every converged eigenvalue, conjugates included
    let mut all_converged: Vec<(f64, bool)> = rz
        .order
        .iter()
        .filter(|&&i| rz.residual[i] <= params.tol || status == QepStatus::Exhausted)
        .map(|&i| {
            let theta = rz.t[(i, i)];
            let lambda = (c64::new(sigma_s, 0.0) + theta.inv()).norm() * gamma;
            (lambda, theta.im.abs() <= REAL_TOL * theta.norm())
        })
        .collect();
    // the deflated eigenvalues: λ = 0 once per motion, and when decoupled
    // its partner (−c_i, or the second λ = 0) too
    for (lambda, _) in &rigid_poles {
        all_converged.push((lambda.abs(), true));
    }
    if !rigid.info.coupled {
        let partners = rigid_poles.iter().filter(|(l, _)| *l != 0.0).count();
        all_converged.extend(std::iter::repeat_n((0.0, true), rigid.len() - partners));
    }
    let search_radius = modes
        .iter()
        .map(|m| (m.lambda - sigma).norm())
        .fold(0.0, f64::max);
    let magnitudes: Vec<f64> = all_converged.iter().map(|&(w, _)| w).collect();
    let cut = cross_check_cut(&magnitudes, search_radius - sigma.abs());
    let eigenvalues_below = magnitudes.iter().filter(|&&w| w < cut).count();
    let real_below = all_converged
        .iter()
        .filter(|&&(w, real)| real && w < cut)
        .count();
    let undamped_below = if params.sturm_check && cut > 0.0 {
        match SymmetricFactor::ldlt(&sym, &pencil.combine(-cut * cut, 0.0, 1.0)) {
            Ok(f) => Some(f.inertia(0.0).negative),
            Err(_) => None,
        }
    } else {
        None
    };
    let counts = CrossCheck {
        below: eigenvalues_below,
        real: real_below,
    };
    let consistent = undamped_below.map(|u| counts.admits(u));
    let mut statement = completeness_statement(
        status,
        modes.len(),
        sigma,
        search_radius,
        params.tol,
        cut,
        counts,
        undamped_below,
    );
    if rigid.len() > 0 {
        let d = &rigid.info;
        statement.push_str(&format!(
            " {} rigid-body motions were deflated exactly (||K R|| / (||K|| ||R||) = {:.1e}): \
             lambda = 0 for each{}.",
            d.motions,
            d.stiffness_residual,
            if d.coupled {
                format!(
                    "; D couples them to the elastic modes (||(I - P_MR) D R|| / (||D|| ||R||) = {:.1e}), \
                     so their damped partners come from the Krylov iteration on the deflated operator",
                    d.coupling
                )
            } else {
                " and its partner -c from the projected problem on span(R) (D R lies in span(M R))".into()
            }
        ));
    }
    tracing::info!(
        "qep: {status:?}, {} modes, {applications} solves, {restarts} restarts, rank {}; \
         iteration {iteration_seconds:.2} s (solves {:.2}, orthogonalization {:.2}, projected {:.2}, \
         restart {:.2}), postprocess {:.2} s",
        modes.len(),
        toar.max_rank,
        toar.solve_seconds,
        toar.orth_seconds,
        projected_seconds,
        restart_seconds,
        t2.elapsed().as_secs_f64()
    );
    Ok(QepResult {
        info: QepInfo {
            status,
            n,
            requested_modes: params.n_modes,
            converged_eigenvalues,
            shift: sigma,
            scale: gamma,
            restarts,
            operator_applications: applications,
            max_rank: toar.max_rank,
            max_dim: kmax,
            factor_nnz: sym.nnz_l(),
            factor_seconds,
            iteration_seconds,
            solve_seconds: toar.solve_seconds,
            orthogonalization_seconds: toar.orth_seconds,
            projected_seconds,
            restart_seconds,
            postprocess_seconds: t2.elapsed().as_secs_f64(),
            completeness: Completeness {
                search_radius,
                cut,
                eigenvalues_below,
                real_below,
                undamped_below,
                consistent,
                statement,
            },
            deflation: (rigid.len() > 0).then(|| rigid.info.clone()),
        },
        modes,
    })
}

/// The QEP eigenvalues found inside the cross-check's disk `|λ| < r`.
///
/// For proportional damping every undamped mode `ω` gives one pair with
/// `λ₁λ₂ = ω²`: a conjugate pair on the circle `|λ| = ω` (underdamped), or
/// two real ones on either side of it, `|λ₁| ≤ ω ≤ |λ₂|` (overdamped, and
/// a rigid motion's `0` and `−c`). With `C` complex eigenvalues (conjugates
/// counted) and `R` real ones inside the disk, the `u` undamped frequencies
/// below `r` therefore satisfy `C/2 ≤ u ≤ C/2 + R`: each underdamped mode
/// below `r` puts its pair inside, an overdamped one below `r` one or two
/// real eigenvalues, and an overdamped one above `r` at most its smaller
/// one. With no real eigenvalue inside this is the equality `2u = C`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct CrossCheck {
    /// Eigenvalues with `|λ| < r`, conjugates counted (`C + R`).
    below: usize,
    /// The real ones among them (`R`).
    real: usize,
}

impl CrossCheck {
    /// `C/2 ≤ u ≤ C/2 + R` (exact for proportional damping).
    fn admits(self, undamped: usize) -> bool {
        let complex = self.below - self.real;
        2 * undamped >= complex && 2 * undamped <= complex + 2 * self.real
    }
}

#[allow(clippy::too_many_arguments)]
fn completeness_statement(
    status: QepStatus,
    found: usize,
    sigma: f64,
    radius: f64,
    tol: f64,
    cut: f64,
    counts: CrossCheck,
    undamped: Option<usize>,
) -> String {
    let (modes, are) = if found == 1 {
        ("mode", "is")
    } else {
        ("modes", "are")
    };
    let mut s = match status {
        QepStatus::Converged => format!(
            "TOAR shift-invert at sigma = {sigma:.6e} rad/s: the {found} {modes} nearest sigma converged \
             (Ritz residual <= {tol:.0e} |theta|); every eigenvalue with |lambda - sigma| < {radius:.6e} rad/s \
             is expected among them (Krylov evidence; the quadratic eigenproblem has no Sturm count)."
        ),
        QepStatus::Exhausted => format!(
            "The Krylov space became invariant: the {found} {modes} reported {are} exact up to rounding; \
             no further eigenvalues are reachable from the start vector."
        ),
        QepStatus::MaxRestarts => format!(
            "NOT CONVERGED: restart budget exhausted; only the {found} converged {modes} {are} reported and \
             no completeness is claimed."
        ),
    };
    match undamped {
        Some(u) => {
            let ok = counts.admits(u);
            let below = counts.below;
            let expect = if counts.real == 0 {
                format!("expect {}", 2 * u)
            } else {
                let complex = below - counts.real;
                format!(
                    "{} of them real; an overdamped or rigid-body pair puts one or two real eigenvalues inside, \
                     so expect {} <= {u} <= {}",
                    counts.real,
                    complex / 2,
                    complex / 2 + counts.real
                )
            };
            s.push_str(&format!(
                " Cross-check at r = {cut:.6e} rad/s (the disk |lambda| < r lies inside the searched one): \
                 Sturm count of K - r^2 M gives {u} undamped frequencies below r; {below} QEP eigenvalues with |lambda| < r were found ({expect}): {}. \
                 Exact for proportional damping; approximate for non-proportional damping.",
                if ok { "consistent" } else { "INCONSISTENT" }
            ));
        }
        None => s.push_str(" No undamped Sturm cross-check was run."),
    }
    s
}

/// The radius `r` of the undamped Sturm cross-check.
///
/// The Krylov evidence covers the disk `|λ − σ| < ρ`; the disk `|λ| < r`
/// lies inside it exactly when `r ≤ r_max = ρ − |σ|`, so only there is
/// "every QEP eigenvalue with `|λ| < r` was found" a consequence of that
/// evidence (a cut beyond `r_max` counts eigenvalues near the imaginary
/// axis that were never searched for, and reads as a spurious mismatch).
/// Within `[0, r_max]` the cut is put in the middle of a gap of the
/// converged magnitudes — `√(a b)` for the last one `a` strictly inside
/// (the mode that defines `ρ` is on the boundary) and the next one `b`,
/// capped at `r_max` — so that no eigenvalue sits on the circle, where the
/// damped `|λ|` and the undamped `ω` of one mode could fall on different
/// sides. Returns 0 (no check) when the searched disk does not contain the
/// origin.
fn cross_check_cut(converged: &[f64], r_max: f64) -> f64 {
    if r_max <= 0.0 || !r_max.is_finite() {
        return 0.0;
    }
    // the mode that defines ρ sits on the boundary (to rounding): look
    // for the gap strictly inside
    let inside = r_max * (1.0 - 1e-6);
    let a = converged
        .iter()
        .copied()
        .filter(|&w| w < inside)
        .fold(0.0, f64::max);
    let hi = converged
        .iter()
        .copied()
        .filter(|&w| w > a * (1.0 + 1e-9) && w > 0.0)
        .fold(r_max, f64::min);
    if a > 0.0 {
        (a * hi).sqrt()
    } else {
        0.5 * hi
    }
}

/// A converged Ritz pair of the linearization, `Im λ ≥ 0`: its eigenvalue
/// and the coefficients `c` of the top block, `φ ≈ Q c`.
struct Candidate {
    lambda: c64,
    is_real: bool,
    coef: DVector<c64>,
    ritz_residual: f64,
}

/// The top-block vectors `φ = Q c` of all candidates, in one pass over
/// `Q` (a matrix product with the stacked real and imaginary parts).
fn candidate_vectors(toar: &Toar, cands: &[Candidate]) -> Vec<Vec<c64>> {
    let (n, r, m) = (toar.n, toar.r, cands.len());
    let mut c = Mat::<f64>::zeros(r, 2 * m);
    for (j, cand) in cands.iter().enumerate() {
        for i in 0..r {
            c[(i, 2 * j)] = cand.coef[i].re;
            c[(i, 2 * j + 1)] = cand.coef[i].im;
        }
    }
    let mut v = Mat::<f64>::zeros(n, 2 * m);
    matmul(
        v.as_mut(),
        Accum::Replace,
        toar.q.as_ref().subcols(0, r),
        c.as_ref(),
        1.0,
        toar.par(),
    );
    (0..m)
        .map(|j| {
            let (re, im) = (v.col_as_slice(2 * j), v.col_as_slice(2 * j + 1));
            re.iter().zip(im).map(|(a, b)| c64::new(*a, *b)).collect()
        })
        .collect()
}

/// Unit 2-norm, largest entry real positive (real modes: a real vector).
fn normalise(v: &mut [c64], real: bool) {
    let (imax, _) = v.iter().enumerate().fold((0, 0.0), |(bi, bv), (i, z)| {
        if z.norm() > bv {
            (i, z.norm())
        } else {
            (bi, bv)
        }
    });
    let phase = if v[imax].norm() > 0.0 {
        v[imax].conj() / v[imax].norm()
    } else {
        c64::new(1.0, 0.0)
    };
    for z in v.iter_mut() {
        *z *= phase;
        if real {
            z.im = 0.0;
        }
    }
    let nrm = v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    if nrm > 0.0 {
        for z in v.iter_mut() {
            *z /= nrm;
        }
    }
}

/// `sqrt(median_i K_ii / M_ii)` over the DOFs with both positive (0 when
/// there are none): a typical element frequency.
fn typical_frequency(sys: &SecondOrderSystem) -> f64 {
    let kd = dashpot_core::sparse::diagonal(&sys.K);
    let md = dashpot_core::sparse::diagonal(&sys.M);
    let mut r: Vec<f64> = kd
        .iter()
        .zip(&md)
        .filter(|(k, m)| **k > 0.0 && **m > 0.0)
        .map(|(k, m)| k / m)
        .collect();
    if r.is_empty() {
        return 0.0;
    }
    r.sort_by(f64::total_cmp);
    r[r.len() / 2].sqrt()
}

/// The positive shift used when `K` is singular (free-floating
/// structure): at the bottom of the wanted band, found with undamped Sturm
/// counts.
///
/// Starting from `r = 10⁻³ sqrt(median_i K_ii/M_ii)` (a typical element
/// frequency scaled down), `r` is divided by 10 until the Sturm count of
/// `K − r²M` (undamped frequencies below `r`) is at most `n_modes`, but
/// not below `sqrt(ε) sqrt(median_i K_ii/M_ii)`; σ = r. Then σ lies below (or within a decade of) the
/// `n_modes`-th frequency: the shift-inverted images `1/(λ − σ)` of the
/// wanted eigenvalues are as well separated as the `|λ|` themselves. Too
/// high a σ (the element-scale value, 80 rad/s on the medium station,
/// against wanted modes of 0.3–2 rad/s) makes all images nearly equal and
/// the iteration stalls; too low a σ lets the (possibly defective, when
/// `Dφ = 0`) rigid-body eigenvalue `1/(0 − σ)` swamp the basis and costs
/// accuracy.
fn place_shift(
    sys: &SecondOrderSystem,
    pencil: &Pencil,
    sym: &SymbolicFactor,
    n_modes: usize,
) -> f64 {
    let typical = typical_frequency(sys);
    let floor = f64::EPSILON.sqrt() * typical;
    let mut r = 1e-3 * typical;
    if !(r > 0.0 && r.is_finite()) {
        return 1e-3;
    }
    for _ in 0..12 {
        let count = SymmetricFactor::ldlt(sym, &pencil.combine(-r * r, 0.0, 1.0))
            .map(|f| f.inertia(0.0).negative)
            .ok();
        tracing::debug!("qep: shift placement: {count:?} undamped frequencies below {r:.4e} rad/s");
        if count.is_some_and(|c| c <= n_modes) || r / 10.0 < floor {
            break;
        }
        r /= 10.0;
    }
    r.max(floor)
}

/// γ from two steps of inverse iteration `x ← P(σ)⁻¹ M x` (with the given
/// rigid motions projected out): `γ = max(sqrt(xᵀKx / xᵀMx), σ, γ₀)`.
///
/// The floor `γ₀ = 10⁻³ sqrt(median_i K_ii/M_ii)` serves a free-floating
/// structure whose rigid motions are *not* given: there the inverse
/// iteration converges to them (`xᵀKx ≈ 0`) and σ is tiny, and a γ far
/// below the wanted `|λ|` unbalances the two halves `[φ; (λ/γ) φ]` of the
/// linearized vectors. With the motions given and deflated the iteration
/// converges to the lowest flexible modes, and `γ₀ = 0`: a γ far *above*
/// the wanted `|λ|` costs accuracy too. Medium station (wanted
/// `|λ|` 0.27–1.8 rad/s): with γ = γ₀ = 80 rad/s the four lowest
/// flexible frequencies were off the undamped ones by up to 2.5·10⁻³,
/// their error estimates up to 8·10⁻⁴ rad/s, and a change in the rounding
/// of the Gram–Schmidt sums moved the lowest by 5 %; with γ = σ =
/// 0.80 rad/s they agree with the undamped ones to 2·10⁻⁴ and with each
/// other across that change to 10⁻⁴ (error estimates ≤ 3·10⁻⁴ rad/s).
fn estimate_scale(
    op: &mut ShiftInvert<'_>,
    sys: &SecondOrderSystem,
    seed: u64,
    rigid: &[Vec<f64>],
) -> f64 {
    let n = sys.n();
    let mut x = pseudo_random(n, seed ^ 0x9e37_79b9);
    let mut y = vec![0.0; n];
    for _ in 0..2 {
        sym_matvec(sys.M.as_ref(), &x, &mut y);
        op.factor.solve_block_in_place(&mut y, 1);
        for v in rigid {
            let c = dot(v, &y);
            y.iter_mut().zip(v).for_each(|(yi, vi)| *yi -= c * vi);
        }
        let nrm = norm(&y).max(f64::MIN_POSITIVE);
        for (xi, yi) in x.iter_mut().zip(&y) {
            *xi = yi / nrm;
        }
    }
    sym_matvec(sys.K.as_ref(), &x, &mut y);
    let xkx: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
    sym_matvec(sys.M.as_ref(), &x, &mut y);
    let xmx: f64 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
    let g2 = if xmx > 0.0 { (xkx / xmx).max(0.0) } else { 0.0 };
    let floor = if rigid.is_empty() {
        typical_frequency(sys) * 1e-3
    } else {
        0.0
    };
    let g = g2.max(op.sigma * op.sigma).sqrt().max(floor);
    if g > 0.0 && g.is_finite() {
        g
    } else {
        1.0
    }
}

/// Known rigid-body motions prepared for deflation (module docs,
/// *Rigid-body motions*).
struct Rigid {
    /// Euclidean-orthonormal basis `R` of the given vectors.
    r: Vec<Vec<f64>>,
    /// `M R`, `D R`, `K R`, column by column.
    mr: Vec<Vec<f64>>,
    dr: Vec<Vec<f64>>,
    kr: Vec<Vec<f64>>,
    /// Gram matrix of `[M R, D R, K R]` (3r × 3r).
    gram: DMatrix<f64>,
    /// Cholesky factor `L` of `Rᵀ M R = L Lᵀ`.
    l: DMatrix<f64>,
    info: RigidDeflation,
}

/// Relative distance `‖(I − Π_{MR}) D R‖_F / (‖D‖ ‖R‖_F)` of `D R` from
/// `span(M R)` above which the rigid motions count as coupled to the
/// elastic ones: the rounding level of `D R` (1000 ε). The measure is
/// relative to `‖D‖`, which the stiffest elements dominate (`βK`), so a
/// physically strong coupling can be small in it: 9e-12 for the bundled
/// medium station's 200 N s/m dashpots to ground against `‖D‖ ≈ 1e10`.
/// Only rounding-level values mean `D R ⊂ span(M R)`.
const COUPLING_TOL: f64 = 1e3 * f64::EPSILON;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Rigid {
    fn none() -> Rigid {
        Rigid {
            r: Vec::new(),
            mr: Vec::new(),
            dr: Vec::new(),
            kr: Vec::new(),
            gram: DMatrix::zeros(0, 0),
            l: DMatrix::zeros(0, 0),
            info: RigidDeflation {
                motions: 0,
                stiffness_residual: 0.0,
                coupling: 0.0,
                coupled: false,
                poles: 0,
            },
        }
    }

    fn prepare(
        sys: &SecondOrderSystem,
        ops: &Operands<'_>,
        pencil: &Pencil,
        given: &[Vec<f64>],
    ) -> Result<Rigid> {
        let n = sys.n();
        if given.is_empty() {
            return Ok(Rigid::none());
        }
        if let Some((i, v)) = given.iter().enumerate().find(|(_, v)| v.len() != n) {
            return Err(FrequencyError::Parameter {
                name: "rigid_body".into(),
                reason: format!("vector {i} has length {}, the system has {n} DOF", v.len()),
            });
        }
        // Gram–Schmidt twice; dependent vectors are dropped
        let mut r: Vec<Vec<f64>> = Vec::new();
        for v in given {
            let mut x = v.clone();
            let n0 = norm(&x);
            for _ in 0..2 {
                for q in &r {
                    let c = dot(q, &x);
                    for (xi, qi) in x.iter_mut().zip(q) {
                        *xi -= c * qi;
                    }
                }
            }
            let nx = norm(&x);
            if n0 > 0.0 && nx > 1e-8 * n0 {
                x.iter_mut().for_each(|xi| *xi /= nx);
                r.push(x);
            }
        }
        // M R, D R, K R as the column blocks of one n × 3q buffer (a
        // block product each), then their Gram matrix and Rᵀ M R as tall
        // inner products
        let q = r.len();
        let rb: Vec<f64> = r.concat();
        let mut images = vec![0.0; 3 * q * n];
        let mut scratch = Vec::new();
        for (a, op) in [&ops.m, &ops.d, &ops.k].into_iter().enumerate() {
            sym_matmat(
                op,
                &rb,
                &mut images[a * q * n..(a + 1) * q * n],
                q,
                &mut scratch,
            );
        }
        let par = par_for(n);
        let mut g = Mat::<f64>::zeros(3 * q, 3 * q);
        inner(
            view(&images, n, 3 * q),
            view(&images, n, 3 * q),
            g.as_mut(),
            par,
        );
        let gram = DMatrix::from_fn(3 * q, 3 * q, |i, j| g[(i, j)]);
        let mut h = Mat::<f64>::zeros(q, q);
        inner(view(&rb, n, q), view(&images, n, q), h.as_mut(), par);
        let rtmr = DMatrix::from_fn(q, q, |i, j| h[(i, j)]);
        let cols = |a: usize| -> Vec<Vec<f64>> {
            images[a * q * n..(a + 1) * q * n]
                .chunks(n)
                .map(<[f64]>::to_vec)
                .collect()
        };
        let (mr, dr, kr) = (cols(0), cols(1), cols(2));
        let l = rtmr
            .clone()
            .cholesky()
            .ok_or_else(|| FrequencyError::Parameter {
                name: "rigid_body".into(),
                reason: "Rᵀ M R is not positive definite".into(),
            })?
            .l();
        // coupling: D R minus its least-squares fit in span(M R)
        let wmm = gram.view((0, 0), (q, q)).into_owned();
        let wmd = gram.view((0, q), (q, q)).into_owned();
        let wdd = gram.view((q, q), (q, q)).into_owned();
        let fit = wmm
            .clone()
            .lu()
            .solve(&wmd)
            .unwrap_or_else(|| DMatrix::zeros(q, q));
        // ‖DR − MR F‖² = tr(Wdd) − 2 tr(Fᵀ Wmd) + tr(Fᵀ Wmm F)
        let e2 = wdd.trace() - 2.0 * (fit.transpose() * &wmd).trace()
            + (fit.transpose() * &wmm * &fit).trace();
        let rn = (q as f64).sqrt();
        let coupling = e2.max(0.0).sqrt() / (pencil.norm_d * rn).max(f64::MIN_POSITIVE);
        let coupling = if pencil.norm_d == 0.0 { 0.0 } else { coupling };
        let kres = gram.view((2 * q, 2 * q), (q, q)).trace().max(0.0).sqrt()
            / (pencil.norm_k * rn).max(f64::MIN_POSITIVE);
        Ok(Rigid {
            info: RigidDeflation {
                motions: q,
                stiffness_residual: kres,
                coupling,
                coupled: coupling > COUPLING_TOL,
                poles: 0,
            },
            r,
            mr,
            dr,
            kr,
            gram,
            l,
        })
    }

    fn len(&self) -> usize {
        self.r.len()
    }

    /// The rigid-body poles from the projected QEP on `span(R)`:
    /// `λ²I + λC = 0`, `C = L⁻¹ RᵀDR L⁻ᵀ` (with `K R = 0`), eigenvectors
    /// `R L⁻ᵀ y`: `λ = 0` for every motion (exact, `P(0) R = K R = 0`) and,
    /// when `D` does not couple, `λ = −c_i` (exact too: `D R = M R C`);
    /// `c_i` below `zero` is a double `λ = 0`, reported once.
    /// Returns `(λ, vector)` pairs.
    fn poles(&self, zero: f64) -> Vec<(f64, Vec<f64>)> {
        let q = self.len();
        if q == 0 {
            return Vec::new();
        }
        let rtdr = DMatrix::from_fn(q, q, |i, j| dot(&self.r[i], &self.dr[j]));
        let linv = self
            .l
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::identity(q, q));
        let c = &linv * rtdr * linv.transpose();
        let c = (&c + c.transpose()) * 0.5;
        let eig = c.symmetric_eigen();
        let coef = linv.transpose() * &eig.eigenvectors; // R-coefficients
        let mut out = Vec::new();
        for i in 0..q {
            let mut v = vec![0.0; self.r[0].len()];
            for (j, rj) in self.r.iter().enumerate() {
                let a = coef[(j, i)];
                v.iter_mut().zip(rj).for_each(|(vi, x)| *vi += a * x);
            }
            let ci = eig.eigenvalues[i];
            out.push((0.0, v.clone()));
            if !self.info.coupled && ci.abs() > zero {
                out.push((-ci, v));
            }
        }
        out
    }

    /// Adds the `span(R)` component of an eigenvector whose Krylov part
    /// `phi` is orthogonal to `R`: `a = argmin ‖P(λ)(φ + R a)‖₂` (normal
    /// equations with the Gram matrix of `[MR, DR, KR]`; exact for the
    /// exact `λ` and Krylov part, see the module docs).
    fn complete(&self, p: &Products, lambda: c64, phi: &mut [c64]) {
        let q = self.len();
        if q == 0 {
            return;
        }
        let l2 = lambda * lambda;
        let coef = [l2, lambda, c64::new(1.0, 0.0)];
        let b: Vec<c64> = (0..phi.len())
            .map(|i| -(l2 * p.av[0][i] + lambda * p.av[1][i] + p.av[2][i]))
            .collect();
        let blocks = [&self.mr, &self.dr, &self.kr];
        let mut gg = DMatrix::<c64>::zeros(q, q);
        let mut rhs = DVector::<c64>::zeros(q);
        for j in 0..q {
            for k in 0..q {
                let mut acc = c64::new(0.0, 0.0);
                for a in 0..3 {
                    for bb in 0..3 {
                        acc += coef[a].conj() * coef[bb] * self.gram[(a * q + j, bb * q + k)];
                    }
                }
                gg[(j, k)] = acc;
            }
            for a in 0..3 {
                let col = &blocks[a][j];
                let s: c64 = col.iter().zip(&b).map(|(x, y)| y * *x).sum();
                rhs[j] += coef[a].conj() * s;
            }
        }
        if let Some(a) = gg.lu().solve(&rhs) {
            for (j, rj) in self.r.iter().enumerate() {
                for (pi, x) in phi.iter_mut().zip(rj) {
                    *pi += a[j] * *x;
                }
            }
        }
    }

    /// `‖Π φ‖²_M / ‖φ‖²_M`, `Π` the `M`-orthogonal projector on `span(R)`
    /// (`Mφ` given).
    fn fraction(&self, phi: &[c64], m_phi: &[c64]) -> f64 {
        let q = self.len();
        if q == 0 {
            return 0.0;
        }
        let den: f64 = phi.iter().zip(m_phi).map(|(a, b)| (a.conj() * b).re).sum();
        let w = DVector::<c64>::from_fn(q, |j, _| {
            self.mr[j].iter().zip(phi).map(|(x, p)| p * *x).sum()
        });
        let lc = self.l.map(|x| c64::new(x, 0.0));
        let y = lc
            .solve_lower_triangular(&w)
            .unwrap_or_else(|| DVector::zeros(q));
        if den > 0.0 {
            (y.norm_squared() / den).min(1.0)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::{sparse::Pattern, DofMap};

    /// A spring–mass chain fixed at one end, `n` DOFs, with consistent-
    /// mass coupling and Rayleigh damping plus a grounded dashpot.
    fn chain(n: usize) -> SecondOrderSystem {
        let blocks: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
        let p = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
        let element = |a: f64, b: f64| {
            let mut t = vec![(0, 0, a)];
            for (i, bl) in blocks.iter().enumerate() {
                let s = 1.0 + 0.1 * (i % 7) as f64;
                let (j, l) = (bl[0], bl[1]);
                t.extend([(j, j, s * a), (l, l, s * a), (j, l, s * b), (l, j, s * b)]);
            }
            t
        };
        let k = p.assemble(element(1.0, -1.0));
        let m = p.assemble(element(1.0 / 3.0, 1.0 / 6.0));
        let mut d_triplets = element(0.01, -0.01);
        d_triplets.push((n / 2, n / 2, 0.3));
        let d = p.assemble(d_triplets);
        SecondOrderSystem::new(DofMap::scalar_chain(n), m, d, k)
    }

    /// The expansion a step leaves for the next one (formed inside its
    /// last Gram–Schmidt pass, when that pass was expected to be the last)
    /// is `[Q U₁[:, k]; Q U₂[:, k]]` as `expand2` computes it from
    /// scratch, with a locked column and through a restart; sequential
    /// (n < 4096) and parallel.
    #[test]
    fn each_step_leaves_the_next_krylov_vector_expanded() {
        for n in [300, 5000] {
            let sys = chain(n);
            let pencil = Pencil::new(&sys);
            let operands = Operands::new(&sys);
            let sym = SymbolicFactor::analyze_supernodal(&pencil.real(0.0)).expect("analysis");
            let sigma = 0.05;
            let mut op = ShiftInvert {
                ops: &operands,
                factor: factor_at(&pencil, &sym, sigma).expect("factor"),
                sigma,
                gamma: 0.2,
                tmp: vec![0.0; n],
                tmp2: vec![0.0; n],
                scratch: Vec::new(),
            };
            let sigma_s = sigma / op.gamma;
            // one locked column (any unit vector: the identity checked here
            // does not need it invariant)
            let lock = vec![1.0 / (n as f64).sqrt(); n];
            let kmax = 24;
            let mut toar = Toar::new(n, kmax, &pseudo_random(n, 7), &[lock], true);
            let mut fresh = vec![0.0; 2 * n];
            let (mut checked, mut unexpanded) = (0, 0);
            for step in 0..40 {
                if toar.k == kmax {
                    let w = DMatrix::<f64>::from_fn(kmax, 8, |i, j| if i == j { 1.0 } else { 0.0 });
                    toar.restart(&w);
                    assert!(!toar.expanded, "a restart drops the expansion");
                }
                if !matches!(toar.step(&mut op, sigma_s), Step::Ok) {
                    break;
                }
                if !toar.expanded {
                    // the first pass was the last, against the prediction
                    unexpanded += 1;
                    continue;
                }
                let (r, k) = (toar.r, toar.k);
                let c1: Vec<f64> = (0..r).map(|i| toar.u1[(i, k)]).collect();
                let c2: Vec<f64> = (0..r).map(|i| toar.u2[(i, k)]).collect();
                toar.expand2(&c1, &c2, &mut fresh);
                let scale = fresh.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let err = fresh
                    .iter()
                    .zip(&toar.a)
                    .fold(0.0f64, |m, (f, a)| m.max((f - a).abs()));
                assert!(
                    err <= 1e-13 * scale,
                    "n = {n}, step {step}: {err:e} of {scale:e}"
                );
                checked += 1;
            }
            assert!(
                checked >= 30 && checked + unexpanded >= 38,
                "n = {n}: {checked} steps checked, {unexpanded} not expanded"
            );
        }
    }

    #[test]
    fn the_cross_check_is_the_exact_count_without_real_eigenvalues() {
        let c = CrossCheck { below: 8, real: 0 };
        assert!(c.admits(4));
        assert!(!c.admits(3));
        assert!(!c.admits(5));
    }

    #[test]
    fn real_eigenvalues_widen_the_count_to_its_proportional_damping_bounds() {
        // 2 conjugate pairs and 3 real eigenvalues inside: u from 2 to 5
        let c = CrossCheck { below: 7, real: 3 };
        assert!(!c.admits(1));
        for u in 2..=5 {
            assert!(c.admits(u), "u = {u}");
        }
        assert!(!c.admits(6));
        // six rigid motions: six zeros, three partners −c inside the disk
        // and three outside (the station with its controller, --count 10)
        assert!(CrossCheck { below: 9, real: 9 }.admits(6));
    }
}
