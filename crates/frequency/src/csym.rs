//! Sparse **complex-symmetric** LDLᵀ without pivoting, for the dynamic
//! stiffness `P(jω) = K − ω²M + jωD` of a frequency response.
//!
//! `P(jω)` is complex symmetric (`Pᵀ = P`), not Hermitian, so neither the
//! real LDLᵀ of [`dashpot_core::factor`] nor faer's Hermitian `LDLᴴ`
//! applies. What structural codes do for steady-state dynamics is the
//! non-conjugating factorization
//!
//! $$ Q P Q^\top = L D L^\top, \qquad L \text{ unit lower triangular},\ D \text{ diagonal (complex)}, $$
//!
//! with `Q` the fill-reducing AMD permutation of the *real* pattern (the
//! same one the modal solver uses for `K − σM`). It needs no numerical
//! pivoting whenever every leading block of `QPQᵀ` is nonsingular, which is
//! the common case (`Re P = K − ω²M` is indefinite above the first
//! resonance, but `Im P = ωD` and the irregular spectrum keep the leading
//! minors away from zero); where it is not, the pivot guard detects it
//! (a pivot tiny relative to its column of `QPQᵀ`) and the caller falls
//! back to a pivoting LU for that frequency.
//!
//! Algorithm ([`supernodal`]): a left-looking **supernodal** LDLᵀ on
//! faer's supernodal symbolic structure — dense panels, descendant updates
//! by dense products, a blocked dense LDLᵀ of each panel. Every operation
//! is complex multiplication/addition — no conjugation — so the
//! factorization is exactly the symmetric (not Hermitian) one. Symbolic
//! work (ordering, supernodes, descendant lists, the scatter map of `P`'s
//! values into the panels) is done once by [`CsymSymbolic::new`];
//! [`CsymLdlt::factor_with_norms`] runs per frequency with no allocation
//! ([`CsymLdlt::factor`] allocates the guard's norm vector). The
//! simplicial up-looking kernel of the previous version is
//! `csym/simplicial.rs`, compiled for the tests only: their independent
//! reference.
//!
//! ```
//! use dashpot_core::sparse::Pattern;
//! use dashpot_frequency::csym::{CsymLdlt, CsymSymbolic};
//! use faer::c64;
//! // [[2, j], [j, 3]] is complex symmetric: solve it for b = [1, 0]
//! let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! let sym = CsymSymbolic::new(&p).unwrap();
//! let vals = [c64::new(2.0, 0.0), c64::new(0.0, 1.0), c64::new(0.0, 1.0), c64::new(3.0, 0.0)];
//! let mut f = CsymLdlt::new(&sym);
//! f.factor(&vals, 1e-12).unwrap();
//! let mut x = vec![c64::new(1.0, 0.0), c64::new(0.0, 0.0)];
//! f.solve_in_place(&mut x);
//! // det = 6 − j² = 7: x = [3, −j] / 7
//! assert!((x[0] - c64::new(3.0 / 7.0, 0.0)).norm() < 1e-15);
//! assert!((x[1] - c64::new(0.0, -1.0 / 7.0)).norm() < 1e-15);
//! ```
pub(crate) mod kernels;
#[cfg(test)]
mod simplicial;
pub mod supernodal;

pub use supernodal::{CsymLdlt, CsymSymbolic};

/// A pivot that failed the guard: `|d_k| ≤ tol · ‖column k‖₂`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TinyPivot {
    /// Original (unpermuted) DOF of the pivot.
    pub dof: usize,
    /// `|d_k| / ‖column k‖₂`.
    pub ratio: f64,
}
