//! The stability certificate of a closed loop `Mt xt'' + Dt xt' + Kt xt = 0`
//! (Eq. 12), from sparse LDLᵀ inertia only: no first-order form, no
//! eigen solve, no Riccati equation.
//!
//! **What is proved.** With `Mt, Dt, Kt` symmetric, the energy
//! `E = ½ ẋtᵀ Mt ẋt + ½ xtᵀ Kt xt` obeys `Ė = −ẋtᵀ Dt ẋt`. Hence
//!
//! * `Mt ≻ 0`, `Kt ⪰ 0`, `Dt ⪰ 0` ⇒ `E` never grows: **stable** (velocities
//!   and elastic deformation stay bounded; along the `r` zero modes of `Kt`
//!   — rigid-body modes the controller does not hold — displacement is not
//!   restored and drifts if that motion is undamped);
//! * additionally `Kt ≻ 0` and `Dt ≻ 0` (every velocity dissipates) ⇒
//!   **asymptotically stable** ("pervasive damping" argument);
//! * `Kt ≻ 0`, `Dt ⪰ 0` singular ⇒ asymptotically stable iff no
//!   eigenvector of `Kt φ = λ Mt φ` lies in the null space of `Dt`
//!   (observability of `(Dt, Mt⁻¹Kt)`). That needs the modes, so it is
//!   checked only for small closed loops (dense, `nt <=`
//!   [`CertifyParams::dense_limit`]); above that the verdict stays
//!   `stable` and says so.
//!
//! A matrix that is not positive (semi)definite, or a controller whose own
//! `Mc`, `Kc` are not positive definite or `Dc` not semidefinite (not a
//! passive virtual structure, Eq. 8–9, 25, 29), gives `not certified` with
//! the reason.
//!
//! **Inertia.** `Mt` is factored directly; all pivots clearly positive
//! means positive definite. A semidefinite `Kt` (or `Dt`) cannot be
//! factored reliably as it is, so its counts come from two shifted
//! factorizations on the same symbolic analysis: with reference `R = Mt`,
//! `negative = ν(A + σR)`, `zero = ν(A − σR) − ν(A + σR)`, where `ν` counts
//! negative pivots (Sylvester): "zero" means a generalized eigenvalue in
//! `(−σ, σ)`, with `σ_K = (2π f₀)²` for `Kt` and `σ_D` for `Dt`
//! ([`CertifyParams`]). For `Mt` the reference is its diagonal
//! `diag(max(|Mt_ii|, 1e-12·max_j Mt_jj))` and `σ = 1e-12`.
//!
//! **Rigid-body modes.** Computed rigid-body eigenvalues are zero only to
//! the rounding floor `ε·tr(Kt)/tr(Mt)`, which is not always well below
//! `σ_K`. When the plant's rigid-body motions are known (the geometry,
//! [`certify_with_rigid_body`]), those that are null vectors of `Kt` are
//! deflated exactly with the bordered inertia of [`crate::deflate`]:
//! `uncontrolled_rigid_body_modes` is their number, and the rest of `Kt`
//! is counted on their `Mt`-orthogonal complement, where no
//! rounding-level eigenvalue sits near the shift. Without them the
//! two-shift count is used, and when the floor is not
//! [`CertifyParams::floor_margin`] times below `σ_K` the reason says so;
//! negative pivots that may be rounding then give `not certified`
//! ("not decided"), never a guess. A shifted matrix that equals the
//! unshifted one in floating point (σ below the rounding of the
//! diagonal) is also `not certified`, or, with deflation, counted at the
//! raised shift `floor_margin · floor` when that leaves nothing undecided.
use std::time::Instant;

use dashpot_core::factor::{Inertia, SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{self, SparseMat};
use dashpot_core::{CoreError, SecondOrderSystem};
use faer::{Mat, Side};
use serde::Serialize;

use crate::controller::{close_loop, Controller};
use crate::deflate;
use crate::dense;
use crate::error::{ControlError, Result};

/// Options of [`certify`].
#[derive(Clone, Debug)]
pub struct CertifyParams {
    /// A mode of `Kt φ = λ Mt φ` below this frequency (Hz) counts as a
    /// zero-stiffness (rigid-body) mode: `σ_K = (2π f₀)²`. Rigid-body
    /// modes are zero only up to rounding: on the ~1e5-DOF free-free
    /// `station_medium` the computed rigid rotations reach |λ| ≈ (2π·5 mHz)²
    /// (measured: ν(K + σM) is 3 at f₀ = 1 mHz, 0 at f₀ = 10 mHz, while its
    /// first flexible mode is above 30 mHz). The default 10 mHz (a period of
    /// 100 s) sits between. Consequences, stated in every reason: a
    /// flexible mode below f₀ is reported as rigid, and a negative
    /// eigenvalue in `(−σ_K, 0)` is not detected.
    pub zero_frequency_hz: f64,
    /// An eigenvalue of `Dt φ = μ Mt φ` (a decay rate, 1/s) below this
    /// counts as zero damping: `σ_D`.
    pub zero_decay_rate: f64,
    /// A direct LDLᵀ pivot `d` counts as clearly positive when
    /// `d > pivot_rel · max|d|`; a matrix with only such pivots is
    /// positive definite and needs no shifted factorizations.
    pub pivot_rel: f64,
    /// Largest closed loop for the dense observability check.
    pub dense_limit: usize,
    /// Row-relative residual below which a candidate rigid-body motion
    /// counts as a null vector of `Kt` (or `Dt`): the threshold on the
    /// row-scaled residual norm is `rigid_tol·√nt` ([`crate::deflate`]).
    /// Rounding gives at most ~1e-14 per row; a controller spring `k` to
    /// ground on a node whose structural row stiffness is `s` gives `k/s`.
    /// Directions that pass must also have Ritz values of `(Kt, Mt)`
    /// below `max(σ_K / floor_margin, 2·floor)` ([`crate::deflate::null_subspace`];
    /// a spring whose energy is below the rounding floor of the stored
    /// matrix cannot be resolved by any count).
    pub rigid_tol: f64,
    /// The rounding floor `ε·tr(A)/tr(Mt)` of a matrix's zero eigenvalues
    /// counts as "well below" the zero threshold σ when
    /// `floor·floor_margin <= σ`; otherwise the reason says so.
    pub floor_margin: f64,
}

impl Default for CertifyParams {
    fn default() -> Self {
        CertifyParams {
            zero_frequency_hz: 1e-2,
            zero_decay_rate: 1e-7,
            pivot_rel: 1e-12,
            dense_limit: 400,
            rigid_tol: 1e-12,
            floor_margin: 100.0,
        }
    }
}

impl CertifyParams {
    /// The bound on the Ritz value `|θ|` below which a candidate null
    /// vector passes [`crate::deflate::null_subspace`]:
    /// `max(σ / floor_margin, 2·floor)` for the zero threshold `σ` and the
    /// matrix's rounding `floor` ([`rounding_floor`]). Exact rigid motions
    /// of an assembled station have Ritz values up to ~0.5 floor (measured
    /// on station_medium: |θ| <= 8.5e-4, floor 1.6e-3).
    pub fn null_bound(&self, sigma: f64, floor: f64) -> f64 {
        (sigma / self.floor_margin).max(2.0 * floor)
    }

    /// The zero threshold `σ_K = (2π · zero_frequency_hz)²` of stiffness.
    pub fn stiffness_zero(&self) -> f64 {
        (2.0 * std::f64::consts::PI * self.zero_frequency_hz).powi(2)
    }
}

/// The rounding floor `ε · tr|A| / tr|R|` of the zero eigenvalues of
/// `A φ = θ R φ` as stored (`R` the mass, or the identity).
pub fn rounding_floor(a: &SparseMat, reference: &SparseMat) -> f64 {
    f64::EPSILON * trace(a) / trace(reference).max(f64::MIN_POSITIVE)
}

/// The candidate rigid-body motions that are null vectors of the stiffness
/// `k` (with mass `m`) by the test the certificate applies to `Kt`: row
/// residual below `rigid_tol·√n`, Ritz value below
/// [`CertifyParams::null_bound`] at `σ_K`. For callers that deflate the
/// same motions elsewhere (the damped modes, the report).
pub fn stiffness_null_space(
    k: &SparseMat,
    m: &SparseMat,
    candidates: &[Vec<f64>],
    params: &CertifyParams,
) -> Result<deflate::NullSubspace> {
    deflate::null_subspace(
        k,
        m,
        candidates,
        params.rigid_tol,
        params.null_bound(params.stiffness_zero(), rounding_floor(k, m)),
    )
}

/// An upper bound on the `count`-th lowest eigenvalue of `K φ = λ M φ`
/// from `count` mutually uncoupled DOFs (no stored entry of `K` or `M`
/// between any two of them) with `K_ii > 0` and `M_ii > 0`: on their span
/// the Rayleigh quotient is `Σ x_i² K_ii / Σ x_i² M_ii <= max K_ii/M_ii`,
/// so by the Courant–Fischer minimax principle at least `count`
/// eigenvalues lie at or below that maximum. The DOFs are picked greedily
/// by increasing `K_ii/M_ii` (the tightest bound this choice gives, not
/// the eigenvalue). `None` when fewer than `count` such DOFs exist. One
/// pass over the patterns and a sort: no factorization.
pub fn uncoupled_eigenvalue_bound(k: &SparseMat, m: &SparseMat, count: usize) -> Option<f64> {
    let n = k.nrows();
    if count == 0 || m.nrows() != n {
        return None;
    }
    let (dk, dm) = (sparse::diagonal(k), sparse::diagonal(m));
    let ratio = |i: usize| dk[i] / dm[i];
    let mut order: Vec<usize> = (0..n)
        .filter(|&i| dk[i] > 0.0 && dm[i] > 0.0 && ratio(i).is_finite())
        .collect();
    order.sort_by(|&a, &b| ratio(a).total_cmp(&ratio(b)));
    let mut picked = vec![false; n];
    let mut blocked = vec![false; n];
    let mut found = 0;
    for i in order {
        // either triangle may be stored: check i's column against the
        // picked DOFs, and block the rows of each picked column
        let coupled = [k, m].iter().any(|a| {
            a.symbolic()
                .row_idx_of_col_raw(i)
                .iter()
                .any(|&r| r != i && picked[r])
        });
        if blocked[i] || coupled {
            continue;
        }
        picked[i] = true;
        for a in [k, m] {
            for &r in a.symbolic().row_idx_of_col_raw(i) {
                blocked[r] = true;
            }
        }
        found += 1;
        if found == count {
            // ascending order: the last one picked has the largest ratio
            return Some(ratio(i));
        }
    }
    None
}

/// Sylvester counts of one matrix.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    pub positive: usize,
    pub zero: usize,
    pub negative: usize,
}

impl From<Inertia> for Counts {
    fn from(i: Inertia) -> Self {
        Counts {
            positive: i.positive,
            zero: i.zero,
            negative: i.negative,
        }
    }
}

/// The verdict.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Verdict {
    #[serde(rename = "asymptotically stable")]
    AsymptoticallyStable,
    #[serde(rename = "stable")]
    Stable,
    #[serde(rename = "not certified")]
    NotCertified,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::AsymptoticallyStable => "asymptotically stable",
            Verdict::Stable => "stable",
            Verdict::NotCertified => "not certified",
        })
    }
}

/// Which argument the verdict rests on.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Argument {
    /// `Mt ≻ 0, Kt ⪰ 0, Dt ⪰ 0`: energy non-increasing.
    Energy,
    /// `Mt ≻ 0, Kt ≻ 0, Dt ≻ 0`: energy strictly decreasing.
    PervasiveDamping,
    /// `Mt ≻ 0, Kt ≻ 0, Dt ⪰ 0` and a dense check that every mode is damped.
    Observability,
    /// No argument: a condition failed.
    None,
}

/// The certificate. Serializes to exactly the JSON of the issue:
/// `{"verdict", "reason", "mass", "stiffness", "damping",
/// "uncontrolled_rigid_body_modes", "controller_dof"}`.
#[derive(Clone, Debug, Serialize)]
pub struct Certificate {
    pub verdict: Verdict,
    pub reason: String,
    pub mass: Counts,
    pub stiffness: Counts,
    pub damping: Counts,
    pub uncontrolled_rigid_body_modes: usize,
    pub controller_dof: usize,
    #[serde(skip)]
    pub info: CertifyInfo,
}

/// How the certificate was obtained.
#[derive(Clone, Debug, Default)]
pub struct CertifyInfo {
    pub argument: Option<Argument>,
    /// Closed-loop DOFs.
    pub n: usize,
    /// Numeric LDLᵀ factorizations performed.
    pub factorizations: usize,
    /// Shifts used for the stiffness and damping counts (0 if unused).
    pub stiffness_shift: f64,
    pub damping_shift: f64,
    /// `ε·tr(Kt)/tr(Mt)` and `ε·tr(Dt)/tr(Mt)`: where the computed
    /// eigenvalues of exact null vectors sit (rounding floor).
    pub stiffness_floor: f64,
    pub damping_floor: f64,
    /// Rigid-body deflation of the `Kt` and `Dt` counts (`None`: no
    /// candidates were given).
    pub stiffness_deflation: Option<DeflationInfo>,
    pub damping_deflation: Option<DeflationInfo>,
    /// Wall time in the numeric factorizations and bordered solves.
    pub factor_seconds: f64,
    /// Wall time in seconds.
    pub seconds: f64,
}

/// How the candidate rigid-body motions were used for one matrix.
#[derive(Clone, Debug, Default)]
pub struct DeflationInfo {
    /// Linearly independent candidates.
    pub candidates: usize,
    /// Null vectors of the matrix among them, deflated exactly (0 when
    /// the two-shift count was used instead).
    pub deflated: usize,
    /// Row-scaled residual of every candidate direction, ascending.
    pub residuals: Vec<f64>,
    /// The residual accepted as a null vector.
    pub threshold: f64,
    /// Ritz values of `(A, Mt)` on the directions that passed the residual
    /// test (deflated when `|θ| <= max(σ / floor_margin, 2·floor)`).
    pub rayleigh: Vec<f64>,
    /// False when the bordered counts were inconsistent and the two-shift
    /// count was used.
    pub consistent: bool,
}

/// Counts of one matrix and the shift used, or why it could not be counted.
type OneCount = std::result::Result<(Counts, f64), String>;

fn nu(f: &SymmetricFactor) -> usize {
    f.pivots().iter().filter(|d| **d < 0.0).count()
}

struct Counter<'a> {
    sym: Option<SymbolicFactor>,
    pattern_of: &'a SparseMat,
    factorizations: usize,
    factor_seconds: f64,
}

impl Counter<'_> {
    fn factor(&mut self, a: &SparseMat) -> Result<std::result::Result<SymmetricFactor, CoreError>> {
        let t0 = Instant::now();
        let sym = if sparse::same_pattern(a, self.pattern_of) {
            if self.sym.is_none() {
                self.sym = Some(SymbolicFactor::analyze(self.pattern_of)?);
            }
            self.sym.clone().expect("analysed")
        } else {
            SymbolicFactor::analyze(a)?
        };
        self.factorizations += 1;
        let out = match SymmetricFactor::ldlt(&sym, a) {
            Ok(f) => Ok(Ok(f)),
            Err(e @ CoreError::ZeroPivot { .. }) => Ok(Err(e)),
            Err(e) => Err(e.into()),
        };
        self.factor_seconds += t0.elapsed().as_secs_f64();
        out
    }

    /// Counts of `a` relative to `r` (see the module docs). Returns the
    /// counts and the shift used (0 when the direct factorization was
    /// clearly definite).
    fn counts(
        &mut self,
        a: &SparseMat,
        r: &SparseMat,
        sigma: f64,
        pivot_rel: f64,
    ) -> Result<std::result::Result<(Counts, f64), CoreError>> {
        let n = a.nrows();
        if a.val().iter().all(|v| *v == 0.0) {
            return Ok(Ok((
                Counts {
                    positive: 0,
                    zero: n,
                    negative: 0,
                },
                0.0,
            )));
        }
        if let Ok(f) = self.factor(a)? {
            let max = f.pivots().iter().fold(0.0f64, |m, d| m.max(d.abs()));
            if f.pivots().iter().all(|d| *d > pivot_rel * max) {
                return Ok(Ok((
                    Counts {
                        positive: n,
                        zero: 0,
                        negative: 0,
                    },
                    0.0,
                )));
            }
        }
        let plus = sparse::linear_combination(&[(1.0, a), (sigma, r)]);
        let minus = sparse::linear_combination(&[(1.0, a), (-sigma, r)]);
        let neg_plus = match self.factor(&plus)? {
            Ok(f) => nu(&f),
            Err(e) => return Ok(Err(e)),
        };
        let neg_minus = match self.factor(&minus)? {
            Ok(f) => nu(&f),
            Err(e) => return Ok(Err(e)),
        };
        let zero = neg_minus.saturating_sub(neg_plus);
        Ok(Ok((
            Counts {
                positive: n - neg_minus.max(neg_plus),
                zero,
                negative: neg_plus,
            },
            sigma,
        )))
    }

    /// Counts of `a` relative to `mt` with the orthonormal null vectors
    /// `null` of `a` deflated exactly ([`crate::deflate`]): with `r`
    /// deflated vectors and `ν_b(s)` the bordered count at shift `s`,
    /// `negative = ν_b(−s) − r`, `zero = r + ν_b(s) − ν_b(−s)`. The shifts
    /// tried are `shifts` in order: the next one is used when `A ± s Mt` is
    /// singular to working precision (a shift below the rounding of `A`'s
    /// diagonal does not change it) or the two bordered counts are
    /// inconsistent (`ν_b(−s) < r` or `ν_b(s) < ν_b(−s)`, which exact
    /// arithmetic excludes). Returns the counts and the shift, or `None`.
    fn deflated_counts(
        &mut self,
        a: &SparseMat,
        mt: &SparseMat,
        null: &[Vec<f64>],
        shifts: &[f64],
    ) -> Result<Option<(Counts, f64)>> {
        let n = a.nrows();
        let r = null.len();
        let c = deflate::border(mt, null);
        'shift: for &sigma in shifts {
            let mut nu_b = [0usize; 2];
            for (k, s) in [-sigma, sigma].into_iter().enumerate() {
                let shifted = sparse::linear_combination(&[(1.0, a), (-s, mt)]);
                let Ok(mut f) = self.factor(&shifted)? else {
                    continue 'shift;
                };
                let t0 = Instant::now();
                nu_b[k] = deflate::bordered_negative_count(&mut f, &c)?;
                self.factor_seconds += t0.elapsed().as_secs_f64();
            }
            if nu_b[0] < r || nu_b[1] < nu_b[0] || nu_b[1] > n {
                continue;
            }
            let negative = nu_b[0] - r;
            let zero = r + nu_b[1] - nu_b[0];
            return Ok(Some((
                Counts {
                    positive: n - zero - negative,
                    zero,
                    negative,
                },
                sigma,
            )));
        }
        Ok(None)
    }
}

/// Eigenvalue check of a controller block: `Err(reason)` when it fails.
fn controller_checks(c: &Controller) -> Result<Option<String>> {
    if c.nc() == 0 {
        return Ok(None);
    }
    for (name, a, strict, why) in [
        ("Mc", &c.Mc, true, "every controller DOF needs a virtual mass"),
        ("Kc", &c.Kc, true, "the controller is not a passive virtual structure (Eq. 25, 29): a controller DOF without a restoring spring drifts, and a negative spring destabilises"),
        ("Dc", &c.Dc, false, "a negative virtual dashpot injects energy"),
    ] {
        let m = dense::to_mat(a)?;
        let ev = dense::sym_eigenvalues(&m)?;
        let max = ev.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let lo = ev.first().copied().unwrap_or(0.0);
        let bad = if strict { lo <= 1e-12 * max || max == 0.0 } else { lo < -1e-12 * max };
        if bad {
            return Ok(Some(format!(
                "{name} is not positive {} (smallest eigenvalue {lo:e}): {why}",
                if strict { "definite" } else { "semidefinite" }
            )));
        }
    }
    Ok(None)
}

/// Dense observability check: is every eigenvector of `Kt φ = λ Mt φ`
/// damped (`φᵀ Dt φ > 0`, clusters of equal λ checked as a subspace)?
/// Returns the frequency of an undamped mode, if any.
fn undamped_mode(closed: &SecondOrderSystem, limit: usize) -> Result<Option<f64>> {
    let m = sparse::to_dense(&closed.M, limit)?;
    let k = sparse::to_dense(&closed.K, limit)?;
    let d = sparse::to_dense(&closed.D, limit)?;
    let n = m.nrows();
    let llt = m
        .llt(Side::Lower)
        .map_err(|_| ControlError::Design("Mt not positive definite".into()))?;
    let l = llt.L().to_owned();
    // A = L⁻¹ K L⁻ᵀ, C = L⁻¹ D L⁻ᵀ
    let linv = {
        let mut id = Mat::<f64>::identity(n, n);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            l.as_ref(),
            id.as_mut(),
            faer::Par::Seq,
        );
        id
    };
    let a = dense::sym_part(&(&linv * &k * linv.transpose()));
    let c = dense::sym_part(&(&linv * &d * linv.transpose()));
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ControlError::Design(format!("eigen solve failed: {e:?}")))?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let lam_max = (0..n).fold(0.0f64, |mm, i| mm.max(s[i].abs()));
    let c_scale = dense::norm(&c).max(f64::MIN_POSITIVE);
    let mut start = 0;
    while start < n {
        let mut end = start + 1;
        while end < n && (s[end] - s[start]).abs() <= 1e-8 * lam_max.max(1e-300) {
            end += 1;
        }
        let phi = u.subcols(start, end - start).to_owned();
        let restricted = phi.transpose() * &c * &phi;
        let ev = dense::sym_eigenvalues(&restricted)?;
        if ev.first().copied().unwrap_or(0.0) <= 1e-10 * c_scale {
            return Ok(Some(s[start].max(0.0).sqrt()));
        }
        start = end;
    }
    Ok(None)
}

/// Certifies a closed loop (from [`close_loop`]); `controller` (when
/// given) is checked for passivity of its own blocks. No rigid-body
/// vectors are known: zero modes are counted by two shifted
/// factorizations (see [`certify_with_rigid_body`]).
pub fn certify(
    closed: &SecondOrderSystem,
    controller: Option<&Controller>,
    params: &CertifyParams,
) -> Result<Certificate> {
    certify_with_rigid_body(closed, controller, None, params)
}

/// `√floor / 2π`: the frequency (Hz) of an eigenvalue `floor`.
fn hz(lambda: f64) -> f64 {
    lambda.max(0.0).sqrt() / (2.0 * std::f64::consts::PI)
}

fn trace(a: &SparseMat) -> f64 {
    sparse::diagonal(a).iter().map(|v| v.abs()).sum()
}

/// As [`certify`], with candidate rigid-body motions of the plant (e.g.
/// `dashpot_fem::rigid::rigid_body_vectors(mesh, &plant.dofs)`; plant
/// length — the controller DOFs are filled in — or closed-loop length).
///
/// The candidates that are null vectors of `Kt` (to rounding; a
/// controller spring to ground breaks some, see [`crate::deflate`]) are
/// deflated exactly from the stiffness count by the bordered inertia
/// `ν([[Kt − sMt, MtN], [NᵀMt, 0]]) = ν(Zᵀ(Kt − sMt)Z) + r` at
/// `s = ±σ_K`: they are the uncontrolled rigid-body modes, and the
/// restriction of `Kt` to their `Mt`-orthogonal complement is counted with
/// no rounding-level eigenvalues in the way. The same is done for `Dt`
/// with the candidates that are null vectors of `Dt`. Without candidates
/// (or when none is a null vector) the two-shift count of the module docs
/// is used, and its rounding floor `ε·tr(Kt)/tr(Mt)` is compared with
/// `σ_K`: when the floor is not at least [`CertifyParams::floor_margin`]
/// times below, the reason says so, and negative counts that may be
/// rounding give `not certified` instead of a guess.
pub fn certify_with_rigid_body(
    closed: &SecondOrderSystem,
    controller: Option<&Controller>,
    rigid: Option<&[Vec<f64>]>,
    params: &CertifyParams,
) -> Result<Certificate> {
    let t0 = Instant::now();
    let n = closed.n();
    let nc = controller.map_or(0, Controller::nc);
    let mut counter = Counter {
        sym: None,
        pattern_of: &closed.M,
        factorizations: 0,
        factor_seconds: 0.0,
    };
    let identity = {
        let dm = sparse::diagonal(&closed.M);
        let s = dm.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
        let t: Vec<(usize, usize, f64)> = (0..n).map(|i| (i, i, s)).collect();
        sparse::from_triplets(n, n, &t)
    };
    // Mt: direct, shifted against its own diagonal (scale-invariant: a
    // mesh with tiny elements has rotary-inertia pivots many decades below
    // its translational ones) if not clearly definite
    let jacobi = {
        let dm = sparse::diagonal(&closed.M);
        let max = dm
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(f64::MIN_POSITIVE);
        let t: Vec<(usize, usize, f64)> = dm
            .iter()
            .enumerate()
            .map(|(i, v)| (i, i, v.abs().max(1e-12 * max)))
            .collect();
        sparse::from_triplets(n, n, &t)
    };
    let (mass, mass_singular) = match counter.counts(&closed.M, &jacobi, 1e-12, params.pivot_rel)? {
        Ok((c, _)) => (c, false),
        Err(_) => (Counts::default(), true),
    };
    let mass_pd = !mass_singular && mass.positive == n;
    let reference = if mass_pd { &closed.M } else { &identity };
    let stiffness_floor = rounding_floor(&closed.K, reference);
    let damping_floor = rounding_floor(&closed.D, reference);
    let sigma_k = params.stiffness_zero();
    let sigma_d = params.zero_decay_rate;
    let candidates = rigid.filter(|v| mass_pd && !v.is_empty());

    // one matrix: deflated count when null candidates exist, else two
    // shifts; `Err(what)` when a shifted matrix is singular to working
    // precision (the shift is below the rounding of its diagonal)
    let mut count = |a: &SparseMat,
                     sigma: f64,
                     floor: f64|
     -> Result<(OneCount, Option<DeflationInfo>)> {
        let nonzero = a.val().iter().any(|v| *v != 0.0);
        let mut info = None;
        if let Some(cands) = candidates.filter(|_| nonzero) {
            let ns = deflate::null_subspace(
                a,
                &closed.M,
                cands,
                params.rigid_tol,
                params.null_bound(sigma, floor),
            )?;
            let mut d = DeflationInfo {
                candidates: ns.candidates,
                deflated: ns.vectors.len(),
                residuals: ns.residuals.clone(),
                threshold: ns.threshold,
                rayleigh: ns.rayleigh.clone(),
                consistent: true,
            };
            if !ns.vectors.is_empty() {
                let raised = params.floor_margin * floor;
                let shifts: Vec<f64> = std::iter::once(sigma)
                    .chain((raised > sigma).then_some(raised))
                    .collect();
                if let Some((c, s)) = counter.deflated_counts(a, &closed.M, &ns.vectors, &shifts)? {
                    return Ok((Ok((c, s)), Some(d)));
                }
                d.consistent = false;
            }
            d.deflated = 0;
            info = Some(d);
        }
        let out = counter
            .counts(a, reference, sigma, params.pivot_rel)?
            .map_err(|e| format!("A ± {sigma:.1e}·Mt is singular to working precision ({e})"));
        Ok((out, info))
    };
    let (k_out, kdefl) = count(&closed.K, sigma_k, stiffness_floor)?;
    let (d_out, ddefl) = count(&closed.D, sigma_d, damping_floor)?;
    let singular = match (&k_out, &d_out) {
        (Err(e), _) => Some(format!("Kt: {}", e.replacen("A ±", "Kt ±", 1))),
        (_, Err(e)) => Some(format!("Dt: {}", e.replacen("A ±", "Dt ±", 1))),
        _ => None,
    };
    let (stiffness, ks) = k_out.unwrap_or((Counts::default(), sigma_k));
    let (damping, ds) = d_out.unwrap_or((Counts::default(), sigma_d));
    let deflated = |d: &Option<DeflationInfo>| d.as_ref().map_or(0, |d| d.deflated);
    let r_rigid = deflated(&kdefl);
    // zero modes of Kt that are not verified rigid-body motions
    let r_other = stiffness.zero - r_rigid.min(stiffness.zero);
    let r = if r_rigid > 0 { r_rigid } else { stiffness.zero };
    let k_floor_ok = stiffness_floor * params.floor_margin <= sigma_k || ks == 0.0;
    let d_floor_ok = damping_floor * params.floor_margin <= sigma_d || ds == 0.0;
    let ctrl_reason = match controller {
        Some(c) => controller_checks(c)?,
        None => None,
    };
    let floor_note = |what: &str, floor: String, sigma: String, defl: usize| {
        format!(
            "{what}'s rounding floor ε·tr({what})/tr(Mt) = {floor} is not {}x below the zero threshold {sigma}{}",
            params.floor_margin,
            if defl > 0 {
                "; the rigid-body modes are deflated exactly, but a flexible eigenvalue within the floor of the threshold may be miscounted"
            } else {
                ": zero and negative counts near the threshold may be rounding (give the rigid-body vectors, i.e. a model with geometry, or raise the threshold)"
            }
        )
    };
    let rad = |l: f64| format!("{l:.2e} rad²/s² (≈ (2π·{:.2e} Hz)²)", hz(l));
    let mut notes = Vec::new();
    // only when the count depended on the shift (not a clearly definite
    // direct factorization)
    if !k_floor_ok && ks > 0.0 {
        notes.push(floor_note(
            "Kt",
            rad(stiffness_floor),
            rad(sigma_k),
            r_rigid,
        ));
    }
    if !d_floor_ok && ds > 0.0 {
        notes.push(floor_note(
            "Dt",
            format!("{damping_floor:.2e} 1/s"),
            format!("{sigma_d:.2e} 1/s"),
            deflated(&ddefl),
        ));
    }
    for (what, used, sigma, unit) in [("Kt", ks, sigma_k, " rad²/s²"), ("Dt", ds, sigma_d, " 1/s")]
    {
        if used > sigma {
            notes.push(format!(
                "{what} ± {sigma:.2e}·Mt was singular or inconsistent to working precision, so the deflated count used the shift {used:.2e}{unit} (floor_margin × rounding floor): \"zero\" means a flexible eigenvalue within ±{used:.2e}{unit}"
            ));
        }
    }
    for (what, d) in [("Kt", &kdefl), ("Dt", &ddefl)] {
        if let Some(d) = d {
            if !d.consistent {
                notes.push(format!(
                    "the bordered inertia of {what} with its rigid-body null vectors was inconsistent (rounding); counted by two shifts instead"
                ));
            }
        }
    }
    let rigid_text = match &kdefl {
        Some(d) if d.deflated > 0 => format!(
            "{} of {} rigid-body motion(s) are null vectors of Kt and were deflated exactly{}{}",
            d.deflated,
            d.candidates,
            if d.candidates > d.deflated {
                format!(
                    " (the closed loop holds the other {})",
                    d.candidates - d.deflated
                )
            } else {
                String::new()
            },
            if r_other > 0 {
                format!(
                    "; {r_other} further zero-stiffness mode(s) below {} Hz (mechanisms or very soft modes)",
                    params.zero_frequency_hz
                )
            } else {
                String::new()
            }
        ),
        _ => format!(
            "{r} zero-stiffness (rigid-body) mode(s) below {} Hz",
            params.zero_frequency_hz
        ),
    };
    let (verdict, argument, reason) = if let Some(why) = ctrl_reason {
        (Verdict::NotCertified, Argument::None, why)
    } else if mass_singular {
        (
            Verdict::NotCertified,
            Argument::None,
            "Mt is not positive definite (singular to working precision)".into(),
        )
    } else if !mass_pd {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Mt is not positive definite ({} negative, {} zero eigenvalues)",
                mass.negative, mass.zero
            ),
        )
    } else if let Some(why) = singular {
        (
            Verdict::NotCertified,
            Argument::None,
            format!("{why}: the inertia cannot be counted at this threshold"),
        )
    } else if ks > sigma_k && r_other > 0 {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Kt has {r_other} eigenvalue(s) on the complement of its rigid-body modes within ±{ks:.1e}, a shift raised above the zero threshold by rounding: their sign is not decided"
            ),
        )
    } else if ds > sigma_d && damping.zero > deflated(&ddefl) {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Dt has {} eigenvalue(s) on the complement of its null vectors within ±{ds:.1e}, a shift raised above the zero threshold by rounding: their sign is not decided",
                damping.zero - deflated(&ddefl)
            ),
        )
    } else if stiffness.negative > 0 && !k_floor_ok {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Kt has {} negative pivot(s) at the shift −{ks:.1e}, but they may be rounding {}, not a static divergence: stability is not decided",
                stiffness.negative,
                if r_rigid == 0 {
                    "of rigid-body modes"
                } else {
                    "of flexible eigenvalues (the rigid-body modes are deflated, but the floor is not well below the shift)"
                }
            ),
        )
    } else if stiffness.negative > 0 {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Kt has {} negative eigenvalue(s) below −{ks:.1e}{}: the closed loop diverges statically",
                stiffness.negative,
                if r_rigid > 0 { " on the complement of its rigid-body modes" } else { "" }
            ),
        )
    } else if damping.negative > 0 && !d_floor_ok {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Dt has {} negative pivot(s) at the shift −{ds:.1e}, but they may be rounding of its null space, not energy injection: stability is not decided",
                damping.negative
            ),
        )
    } else if damping.negative > 0 {
        (
            Verdict::NotCertified,
            Argument::None,
            format!(
                "Dt has {} negative eigenvalue(s) below −{ds:.1e}: the loop injects energy",
                damping.negative
            ),
        )
    } else if stiffness.zero > 0 {
        (
            Verdict::Stable,
            Argument::Energy,
            format!(
                "Mt > 0, Kt >= 0, Dt >= 0: energy never grows; {rigid_text}; they are not held by the controller, so displacement along them is not restored{}",
                if damping.zero > 0 { " and may drift if undamped" } else { " (Dt > 0: the drift velocity decays)" }
            ),
        )
    } else if damping.zero == 0 {
        (
            Verdict::AsymptoticallyStable,
            Argument::PervasiveDamping,
            "Mt > 0, Kt > 0, Dt > 0: energy strictly decreases (pervasive damping)".into(),
        )
    } else if n <= params.dense_limit {
        match undamped_mode(closed, params.dense_limit)? {
            None => (
                Verdict::AsymptoticallyStable,
                Argument::Observability,
                format!(
                    "Mt > 0, Kt > 0, Dt >= 0 with {} zero eigenvalue(s); dense modal check: every mode of (Kt, Mt) is damped (no eigenvector in the null space of Dt)",
                    damping.zero
                ),
            ),
            Some(w) => (
                Verdict::Stable,
                Argument::Energy,
                format!(
                    "Mt > 0, Kt > 0, Dt >= 0: energy never grows, but the mode at {w:.6e} rad/s lies in the null space of Dt and stays undamped"
                ),
            ),
        }
    } else {
        (
            Verdict::Stable,
            Argument::Energy,
            format!(
                "Mt > 0, Kt > 0, Dt >= 0: energy never grows; Dt has {} zero eigenvalue(s) and the closed loop ({n} DOF) is above the dense observability limit ({}), so undamped motion is not excluded",
                damping.zero, params.dense_limit
            ),
        )
    };
    let reason = if notes.is_empty() {
        reason
    } else {
        format!("{reason}; note: {}", notes.join("; "))
    };
    Ok(Certificate {
        verdict,
        reason,
        mass,
        stiffness,
        damping,
        uncontrolled_rigid_body_modes: r,
        controller_dof: nc,
        info: CertifyInfo {
            argument: Some(argument),
            n,
            factorizations: counter.factorizations,
            stiffness_shift: ks,
            damping_shift: ds,
            stiffness_floor,
            damping_floor,
            stiffness_deflation: kdefl,
            damping_deflation: ddefl,
            factor_seconds: counter.factor_seconds,
            seconds: t0.elapsed().as_secs_f64(),
        },
    })
}

/// A certificate for a design that could not even be closed: a
/// non-reciprocal coupling or a violated placement condition.
pub fn not_certified(reason: String, controller_dof: usize) -> Certificate {
    Certificate {
        verdict: Verdict::NotCertified,
        reason,
        mass: Counts::default(),
        stiffness: Counts::default(),
        damping: Counts::default(),
        uncontrolled_rigid_body_modes: 0,
        controller_dof,
        info: CertifyInfo {
            argument: Some(Argument::None),
            ..Default::default()
        },
    }
}

/// Closes the loop and certifies it; a controller that is not passive
/// (asymmetric coupling, violated placement) is `not certified` with the
/// error as reason instead of an error. Other errors (dimensions, unknown
/// DOFs) are returned.
pub fn certify_design(
    plant: &SecondOrderSystem,
    controller: &Controller,
    params: &CertifyParams,
) -> Result<(Certificate, Option<SecondOrderSystem>)> {
    certify_design_with_rigid_body(plant, controller, None, params)
}

/// As [`certify_design`], with the plant's candidate rigid-body motions
/// (plant length) deflated as in [`certify_with_rigid_body`].
pub fn certify_design_with_rigid_body(
    plant: &SecondOrderSystem,
    controller: &Controller,
    rigid: Option<&[Vec<f64>]>,
    params: &CertifyParams,
) -> Result<(Certificate, Option<SecondOrderSystem>)> {
    match close_loop(plant, controller) {
        Ok(closed) => {
            let c = certify_with_rigid_body(&closed, Some(controller), rigid, params)?;
            Ok((c, Some(closed)))
        }
        Err(e @ (ControlError::Asymmetric { .. } | ControlError::Placement { .. })) => Ok((
            not_certified(format!("not passive: {e}"), controller.nc()),
            None,
        )),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A free-free chain of 5 unit masses and unit springs, `K` stored
    /// full or as its lower triangle: eigenvalues `2 − 2cos(jπ/5)`.
    fn chain(lower: bool) -> (SparseMat, SparseMat) {
        let n = 5;
        let mut t = Vec::new();
        for i in 0..n - 1 {
            t.push((i, i, 1.0));
            t.push((i + 1, i + 1, 1.0));
            t.push((i + 1, i, -1.0));
            if !lower {
                t.push((i, i + 1, -1.0));
            }
        }
        let m: Vec<_> = (0..n).map(|i| (i, i, 1.0)).collect();
        (
            sparse::from_triplets(n, n, &t),
            sparse::from_triplets(n, n, &m),
        )
    }

    #[test]
    fn the_uncoupled_bound_is_above_the_eigenvalue_it_bounds() {
        let exact: Vec<f64> = (0..5)
            .map(|j| 2.0 - 2.0 * (j as f64 * std::f64::consts::PI / 5.0).cos())
            .collect();
        for lower in [false, true] {
            let (k, m) = chain(lower);
            // ends (K_ii/M_ii = 1) first, then the middle mass (2); the
            // neighbours of a picked DOF are coupled to it
            let got: Vec<Option<f64>> = (1..=4)
                .map(|c| uncoupled_eigenvalue_bound(&k, &m, c))
                .collect();
            assert_eq!(
                got,
                [Some(1.0), Some(1.0), Some(2.0), None],
                "lower {lower}"
            );
            for (c, b) in got.iter().enumerate() {
                if let Some(b) = b {
                    assert!(
                        *b >= exact[c],
                        "λ_{} = {} above its bound {b}",
                        c + 1,
                        exact[c]
                    );
                }
            }
        }
        let (k, m) = chain(false);
        assert_eq!(uncoupled_eigenvalue_bound(&k, &m, 0), None);
        // a massless or stiffness-free DOF gives no bound
        let zero = sparse::from_triplets(5, 5, &[]);
        assert_eq!(uncoupled_eigenvalue_bound(&k, &zero, 1), None);
        assert_eq!(uncoupled_eigenvalue_bound(&zero, &m, 1), None);
    }
}
