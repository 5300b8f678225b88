//! Params in, Info out: the request and the result of a modal solve.
use serde::Serialize;

use crate::progress::Progress;

/// What to compute and how. `Default` gives the 10 lowest modes.
#[derive(Clone, Debug)]
pub struct ModalParams {
    /// The `N` lowest eigenpairs above the lower bound (rigid-body modes
    /// included). `None` with `max_freq` set: every mode in the band.
    /// A cluster of (numerically) equal eigenvalues straddling `N` is
    /// returned whole, so the list can be longer than `N`.
    pub count: Option<usize>,
    /// Lower band edge in Hz (`λ = (2π f)²`); `None` = from the bottom of
    /// the spectrum (rigid-body modes included).
    pub min_freq: Option<f64>,
    /// Upper band edge in Hz: every eigenvalue up to it (at most `count`
    /// when both are given), by spectrum slicing.
    pub max_freq: Option<f64>,
    /// Initial shift σ in eigenvalue units (rad²/s²), below the spectrum.
    /// Default: the first `σ = −a · tr(K)/tr(M)`, `a = auto_shift · 100^j`,
    /// at which `LDLᵀ(K − σM)` shows no negative or zero pivot. Its Sturm
    /// count 0 is the lower end of the completeness proof.
    /// `tr(K)/tr(M)` only sets units (it grows under mesh refinement and
    /// with stiff, light rotational DOFs), so with [`refine_shift`] the
    /// Lanczos shift is then placed from the spectrum itself: see there.
    ///
    /// [`refine_shift`]: ModalParams::refine_shift
    pub shift: Option<f64>,
    /// Place the Lanczos shift from the spectrum (lowest-modes requests,
    /// σ < 0): after two block steps, if σ lies further below the wanted
    /// eigenvalues than their own size (`|σ| > λ̃`, `λ̃` a Ritz upper
    /// bound), or closer to zero than `λ̃/1000` (where the zero modes' `θ`
    /// dwarfs the wanted ones and rounding swamps them), the Ritz bound
    /// is turned into a proven one by Sturm counts: a few factorizations
    /// `LDLᵀ(K − τM)` until `count(τ) ≥ want` (guard included) with a
    /// count at most twice that. Then re-factor at `σ = −τ/10`, kept only
    /// if its Sturm count is still 0, so the proof's lower end is
    /// unchanged. This keeps `θ = 1/(λ − σ)` of the wanted modes well
    /// separated (Lanczos converges in few restarts) and the
    /// rigid-body/flexible ratio `θ_0/θ_1 ≈ 1 + λ₁/|σ|` moderate
    /// (deflation stays meaningful).
    pub refine_shift: bool,
    /// Relative size of the first automatic negative shift (raised ×100,
    /// up to 1e-6, while rounding makes `K − σM` look indefinite).
    pub auto_shift: f64,
    /// Ritz convergence: `‖OP y − θ y‖_M ≤ tol·|θ|`.
    pub tol: f64,
    /// Gate on the returned relative residual
    /// `‖Kφ − λMφ‖ / (‖Kφ‖ + |λ|‖Mφ‖)`, relaxed to 10× the mode's rounding
    /// floor where that is larger (see [`Mode::rounding_floor`]).
    pub residual_tol: f64,
    /// Lanczos block size (≥ the largest multiplicity found in one pass).
    pub block: usize,
    /// Basis size (columns) per restart cycle; default from the request.
    pub basis: Option<usize>,
    /// Restart budget per Lanczos run.
    pub max_restarts: usize,
    /// A mode is a zero (rigid-body or mechanism) mode when its eigenvalue
    /// is at the rounding level of its own vector:
    /// `|λ| ‖Mφ‖₂ ≤ rigid_tol · ε ‖|K||φ|‖₂` (scale-free: no absolute
    /// frequency threshold).
    pub rigid_tol: f64,
    /// Eigenvalues closer than `cluster_tol · |λ|` (and all zero modes)
    /// are one cluster: never split by a Sturm check point.
    pub cluster_tol: f64,
    /// Most eigenvalues found per shift before the shift moves up.
    pub slice_modes: usize,
    /// Seed of the random start blocks.
    pub seed: u64,
    /// Observer of the solve's progress; `None`: `tracing` log lines.
    pub progress: Option<Progress>,
}

impl Default for ModalParams {
    fn default() -> Self {
        ModalParams {
            count: None,
            min_freq: None,
            max_freq: None,
            shift: None,
            refine_shift: true,
            auto_shift: 1e-12,
            tol: 1e-10,
            residual_tol: 1e-8,
            block: 6,
            basis: None,
            max_restarts: 100,
            rigid_tol: 4.0,
            cluster_tol: 1e-6,
            slice_modes: 60,
            seed: 0x5eed,
            progress: None,
        }
    }
}

impl ModalParams {
    /// The `count` lowest modes.
    pub fn lowest(count: usize) -> Self {
        ModalParams {
            count: Some(count),
            ..Default::default()
        }
    }
}

/// A field of [`ModalParams`] that [`check_params`] refused.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamField {
    /// [`ModalParams::count`].
    Count,
    /// [`ModalParams::min_freq`].
    MinFreq,
    /// [`ModalParams::max_freq`].
    MaxFreq,
    /// `min_freq` and `max_freq` together (an empty band).
    Band,
    /// [`ModalParams::tol`].
    Tol,
    /// [`ModalParams::block`].
    Block,
    /// [`ModalParams::slice_modes`].
    SliceModes,
    /// [`ModalParams::shift`].
    Shift,
}

impl ParamField {
    /// The field's name in messages (`min-freq`, `block`).
    pub fn name(self) -> &'static str {
        match self {
            ParamField::Count => "count",
            ParamField::MinFreq => "min-freq",
            ParamField::MaxFreq => "max-freq",
            ParamField::Band => "min-freq/max-freq",
            ParamField::Tol => "tol",
            ParamField::Block => "block",
            ParamField::SliceModes => "slice_modes",
            ParamField::Shift => "shift",
        }
    }
}

/// What [`check_params`] found wrong with a request: the field, its
/// value(s) as the solver names them, and the reason, which names
/// neither, so that a caller with its own names for the fields (the CLI's
/// options) can say `--count 0: ask for at least 1 mode`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{shown}: {reason}")]
pub struct ParamError {
    pub field: ParamField,
    /// The field and its value: `count 0`, `min-freq 1 Hz, max-freq 0.5 Hz`.
    pub shown: String,
    /// Why it is refused: `ask for at least 1 mode`.
    pub reason: String,
}

/// Refuses a request the solver cannot serve, naming the field
/// ([`ParamError::field`]): a count of 0, a band edge that is negative or
/// not finite, an empty band, a tolerance outside (0, 1e-2), a block size
/// or slice size of 0, a shift that is not finite. [`crate::solve`] calls
/// it first; a caller may call it before assembling a model.
pub fn check_params(p: &ModalParams) -> Result<(), ParamError> {
    let bad = |field: ParamField, value: String, reason: &str| {
        Err(ParamError {
            field,
            shown: format!("{} {value}", field.name()),
            reason: reason.to_string(),
        })
    };
    if p.count == Some(0) {
        return bad(ParamField::Count, "0".into(), "ask for at least 1 mode");
    }
    for (field, f) in [
        (ParamField::MinFreq, p.min_freq),
        (ParamField::MaxFreq, p.max_freq),
    ] {
        if let Some(f) = f.filter(|f| !(f.is_finite() && *f >= 0.0)) {
            return bad(field, f.to_string(), "must be a finite frequency ≥ 0 Hz");
        }
    }
    if let (Some(lo), Some(hi)) = (p.min_freq, p.max_freq) {
        if hi <= lo {
            return Err(ParamError {
                field: ParamField::Band,
                shown: format!("min-freq {lo} Hz, max-freq {hi} Hz"),
                reason: "empty band; need min-freq < max-freq (Hz)".into(),
            });
        }
    }
    if !(p.tol > 0.0 && p.tol < 1e-2) {
        return bad(ParamField::Tol, p.tol.to_string(), "must be in (0, 1e-2)");
    }
    if p.block == 0 {
        return bad(
            ParamField::Block,
            "0".into(),
            "the block size must be at least 1",
        );
    }
    if p.slice_modes == 0 {
        return bad(ParamField::SliceModes, "0".into(), "must be at least 1");
    }
    if let Some(s) = p.shift.filter(|s| !s.is_finite()) {
        return bad(ParamField::Shift, s.to_string(), "must be finite");
    }
    Ok(())
}

/// One eigenpair `K φ = λ M φ`, `φᵀ M φ = 1`.
#[derive(Clone, Debug, Serialize)]
pub struct Mode {
    /// 1-based, in ascending eigenvalue order.
    pub index: usize,
    /// λ = ω² (rad²/s²).
    pub eigenvalue: f64,
    /// ω = √max(λ, 0) (rad/s).
    pub omega_rad_s: f64,
    /// f = ω / 2π (Hz).
    pub frequency_hz: f64,
    /// |λ| below the rigid-body tolerance.
    pub rigid_body: bool,
    /// φᵀ M φ (1 up to rounding: the vectors are M-normalised).
    pub generalized_mass: f64,
    /// ‖Kφ − λMφ‖₂ / (‖Kφ‖₂ + |λ|‖Mφ‖₂); for a rigid-body mode (where that
    /// ratio is 0/0 in exact arithmetic) the backward error
    /// ‖Kφ − λMφ‖₂ / ((‖K‖₁ + |λ|‖M‖₁)‖φ‖₂).
    pub residual: f64,
    /// The rounding level of `residual` in double precision,
    /// `ε‖|K||φ| + |λ||M||φ|‖₂ / (‖Kφ‖₂ + |λ|‖Mφ‖₂)`: no double-precision φ
    /// can have a smaller residual, whatever the solver. For low modes of
    /// stiff models it can exceed `residual_tol`; the gate is then
    /// `residual ≤ 10 · rounding_floor`.
    pub rounding_floor: f64,
    /// The M-normalised mode shape φ.
    #[serde(skip)]
    pub vector: Vec<f64>,
}

/// The Sturm-count proof: `LDLᵀ(K − σM)` at σ = `below_eigenvalue` (and
/// at the lower bound) has exactly `expected` negative pivots more than at
/// the lower bound, and `found` eigenvalues were returned in between.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Completeness {
    pub below_eigenvalue: f64,
    /// The lower bound σ₀ of the counted interval (the initial shift).
    pub above_eigenvalue: f64,
    pub expected: usize,
    pub found: usize,
}

/// Where the time went (seconds).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timing {
    pub ordering: f64,
    pub factorization: f64,
    pub solves: f64,
    pub orthogonalization: f64,
    pub total: f64,
}

/// Counters of a modal solve.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ModalInfo {
    pub dof: usize,
    /// Numeric factorizations of `K − σM` (shifts + Sturm checks).
    pub factorizations: usize,
    /// Right-hand sides solved (columns).
    pub solves: usize,
    /// Block triangular solves (one read of L each).
    pub block_solves: usize,
    /// `M` products (columns).
    pub matvecs: usize,
    /// Thick restarts.
    pub restarts: usize,
    /// Lanczos runs (initial + re-searches after a Sturm mismatch).
    pub lanczos_runs: usize,
    /// Sturm checks that found missing eigenvalues and restarted the search.
    pub sturm_retries: usize,
    pub block: usize,
    pub basis: usize,
    /// Every shift factored, in order.
    pub shifts: Vec<f64>,
    /// Entries of L and flops of one factorization.
    pub nnz_l: usize,
    pub flops: f64,
    /// tr(K)/tr(M): the scale of the rigid-body tolerance.
    pub spectrum_scale: f64,
    /// Lanczos shifts moved closer to the wanted eigenvalues (see
    /// [`ModalParams::refine_shift`]).
    pub reshifts: usize,
    /// Lanczos runs whose Krylov space collapsed numerically and were
    /// retried with a fresh block and a larger basis.
    pub breakdowns: usize,
    /// Upper bound on the number of finite eigenvalues (`n` minus the zero
    /// diagonal entries of `M`).
    pub rank_bound: usize,
    /// The pencil was solved densely instead of by Lanczos: a small model
    /// (≤ 2,000 DOF) with at least half of its finite spectrum requested
    /// (completeness is proven by the same Sturm count). Its time is
    /// counted as orthogonalization.
    pub dense: bool,
    /// Rounding level of the zero modes against the first flexible
    /// eigenvalue (`None` without both).
    pub conditioning: Option<Conditioning>,
    pub time: Timing,
}

/// How well double precision separates the zero (rigid-body) modes from
/// the first flexible one.
///
/// A zero eigenvalue of `K φ = λ M φ` is computed only to its rounding
/// level: for an `M`-normalised zero mode `φ`, `|λ| ≲ ε ‖|K||φ|‖₂ /
/// ‖Mφ‖₂` (the size of `Kφ` that rounding in `K` alone can produce, over
/// the mass it acts on). When that floor reaches the first flexible
/// eigenvalue, rigid-body and flexible modes cannot be told apart; the
/// model (not the solver) is ill-conditioned: typically very short, stiff
/// elements next to long ones, or light, stiff rotational DOFs.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Conditioning {
    /// `max ε ‖|K||φ|‖₂ / ‖Mφ‖₂` over the zero modes found.
    pub rounding_floor: f64,
    /// The largest `|λ|` among the zero modes found (what rounding did).
    pub largest_zero_eigenvalue: f64,
    /// The first flexible eigenvalue found.
    pub first_flexible_eigenvalue: f64,
    /// `first_flexible_eigenvalue / rounding_floor`.
    pub ratio: f64,
    /// `ratio < 10`: the warning of an ill-conditioned model.
    pub ill_conditioned: bool,
}

/// Eigenpairs sorted by eigenvalue, the rigid-body count and the proof of
/// completeness.
#[derive(Clone, Debug, Serialize)]
pub struct ModalResult {
    pub modes: Vec<Mode>,
    pub rigid_body_modes: usize,
    pub completeness: Completeness,
    pub info: ModalInfo,
}
