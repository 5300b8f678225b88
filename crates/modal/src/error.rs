//! Typed errors of the modal solver.
use thiserror::Error;

use dashpot_core::CoreError;

/// Result alias for the modal crate.
pub type Result<T, E = ModalError> = std::result::Result<T, E>;

/// What can go wrong in a modal solve.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ModalError {
    /// A factorization, dimension or structure error from the core crate.
    #[error(transparent)]
    Core(#[from] CoreError),
    /// The request itself is inconsistent (a count of 0, an empty band,
    /// …): [`crate::params::check_params`], with the field it refused.
    #[error("invalid modal request: {0}")]
    Request(#[from] crate::params::ParamError),
    /// The request cannot be served for this model (a shift above the
    /// spectrum), or an internal inconsistency.
    #[error("invalid modal request: {0}")]
    Params(String),
    /// `M` has no mass at all.
    #[error("the mass matrix is zero: no finite eigenvalues")]
    NoMass,
    /// `K` has eigenvalues below every negative shift tried: the structure
    /// is unstable (negative stiffness), not merely free-floating.
    #[error("{count} eigenvalue(s) of K φ = λ M φ lie below the shift σ = {sigma:e}: K is indefinite (negative stiffness)")]
    NegativeEigenvalues { count: usize, sigma: f64 },
    /// Lanczos did not converge the wanted eigenpairs within the restart
    /// budget.
    #[error("Lanczos did not converge: {converged} of {wanted} eigenpairs after {restarts} restarts at σ = {sigma:e}")]
    NoConvergence {
        converged: usize,
        wanted: usize,
        restarts: usize,
        sigma: f64,
    },
    /// The Sturm count keeps disagreeing with the eigenvalues found: never
    /// returned as a silently short list.
    #[error("incomplete modal solve: the Sturm count proves {expected} eigenvalue(s) in ({lower:e}, {upper:e}) but only {found} were found")]
    Incomplete {
        expected: usize,
        found: usize,
        lower: f64,
        upper: f64,
    },
    /// More eigenvalues were found than the Sturm count allows (a spurious
    /// copy): a numerical failure, reported instead of returned.
    #[error("inconsistent modal solve: {found} eigenvalue(s) found in ({lower:e}, {upper:e}) but the Sturm count is {expected}")]
    Inconsistent {
        expected: usize,
        found: usize,
        lower: f64,
        upper: f64,
    },
    /// The Lanczos space collapsed numerically (no new direction although
    /// far fewer vectors than the finite spectrum were spanned) even after
    /// retries with fresh blocks and larger bases: the eigenpairs found
    /// are not returned as a complete list.
    #[error("incomplete modal solve: Lanczos at σ = {sigma:e} found no new direction after {spanned} vector(s) (the finite spectrum has up to {rank_bound}); {found} of {wanted} eigenpairs found (the shift is probably at the rounding level of the zero modes)")]
    Breakdown {
        sigma: f64,
        spanned: usize,
        rank_bound: usize,
        found: usize,
        wanted: usize,
    },
    /// Every direction was spanned but the Sturm count does not prove that
    /// the finite spectrum holds no more eigenvalues than were found.
    #[error("incomplete modal solve: {found} eigenvalue(s) found below {upper:e} and no more could be generated, but the Sturm count there is {count} of at most {rank_bound} finite eigenvalues (requested {wanted})")]
    Unproven {
        found: usize,
        wanted: usize,
        upper: f64,
        count: usize,
        rank_bound: usize,
    },
    /// A returned eigenpair fails the residual gate.
    #[error("mode {mode} (λ = {eigenvalue:e}) has relative residual {residual:e} > {tol:e} (and above 10× its rounding floor)")]
    Residual {
        mode: usize,
        eigenvalue: f64,
        residual: f64,
        tol: f64,
    },
}
