//! The shift-invert operator `OP = (K − σM)⁻¹ M` (Spectra's
//! `SymShiftInvert` / `SymGEigsShiftInvertOp` idea): a small type that owns
//! the LDLᵀ factorization of `K − σM`, applies `OP` to blocks of vectors and
//! maps its eigenvalues back, `λ = σ + 1/θ`.
//!
//! The pattern of `K − σM` is the union of the patterns of `K` and `M`
//! (equal for assembled consistent mass; a lumped `M` is diagonal); it and
//! its symbolic analysis (AMD ordering on the node graph, supernodal
//! structure: `SymbolicFactor::analyze_supernodal`) are built once by
//! [`ShiftedPencil`] and reused for every shift.
//!
//! Eigenvalues: `OP φ = θ φ` with `θ = 1/(λ − σ)`, and `OP` is symmetric in
//! the `M` inner product. Infinite eigenvalues of a singular `M` map to
//! `θ = 0` and drop out. The negative pivots of `LDLᵀ(K − σM)` count the
//! finite eigenvalues below σ (Sylvester's law of inertia).
use std::time::Instant;

use dashpot_core::factor::{Inertia, SymbolicFactor, SymmetricFactor};
use dashpot_core::{CoreError, Pattern, SparseMat};
use faer::sparse::SparseColMatRef;

use crate::error::Result;

/// `K`, `M`, the union pattern of `K − σM`, where each of their entries
/// lands in it (nothing when the patterns are equal, the assembled case),
/// and the reusable symbolic factorization.
pub struct ShiftedPencil<'a> {
    pub K: &'a SparseMat,
    pub M: &'a SparseMat,
    pattern: Pattern,
    /// Positions of K's and M's entries in `pattern`; `None`: the three
    /// patterns are equal and position `p` is entry `p`.
    positions: Option<(Vec<usize>, Vec<usize>)>,
    symbolic: SymbolicFactor,
    /// Seconds spent on the ordering / symbolic analysis.
    pub ordering_seconds: f64,
}

impl<'a> ShiftedPencil<'a> {
    /// Builds the union pattern and its AMD symbolic analysis.
    pub fn new(K: &'a SparseMat, M: &'a SparseMat) -> Result<Self> {
        let n = K.nrows();
        for (what, a) in [("K", K), ("M", M)] {
            if a.nrows() != n || a.ncols() != n {
                return Err(CoreError::Dimension {
                    what: what.into(),
                    rows: a.nrows(),
                    cols: a.ncols(),
                    expected_rows: n,
                    expected_cols: n,
                }
                .into());
            }
        }
        let same = dashpot_core::sparse::same_pattern(K, M);
        let (pattern, positions) = if same {
            (Pattern::of(K), None)
        } else {
            let cols: Vec<Vec<usize>> = (0..n)
                .map(|j| {
                    let mut c = K.symbolic().row_idx_of_col_raw(j).to_vec();
                    c.extend_from_slice(M.symbolic().row_idx_of_col_raw(j));
                    c.push(j);
                    c
                })
                .collect();
            let pattern = Pattern::from_columns(cols);
            let positions = |a: &SparseMat| -> Vec<usize> {
                let mut pos = Vec::with_capacity(a.val().len());
                for j in 0..n {
                    for &i in a.symbolic().row_idx_of_col_raw(j) {
                        pos.push(pattern.position(i, j).expect("union pattern"));
                    }
                }
                pos
            };
            let both = (positions(K), positions(M));
            (pattern, Some(both))
        };
        let t = Instant::now();
        let symbolic = SymbolicFactor::analyze_supernodal(&pattern.zeros())?;
        let ordering_seconds = t.elapsed().as_secs_f64();
        Ok(ShiftedPencil {
            K,
            M,
            pattern,
            positions,
            symbolic,
            ordering_seconds,
        })
    }

    /// Dimension.
    pub fn n(&self) -> usize {
        self.K.nrows()
    }

    /// The symbolic factorization shared by every shift.
    pub fn symbolic(&self) -> &SymbolicFactor {
        &self.symbolic
    }

    /// The values of `K − σM` on the union pattern.
    pub fn shifted_values(&self, sigma: f64) -> Vec<f64> {
        match &self.positions {
            None => self
                .K
                .val()
                .iter()
                .zip(self.M.val())
                .map(|(k, m)| k - sigma * m)
                .collect(),
            Some((k_pos, m_pos)) => {
                let mut values = vec![0.0; self.pattern.nnz()];
                for (p, v) in k_pos.iter().zip(self.K.val()) {
                    values[*p] += v;
                }
                for (p, v) in m_pos.iter().zip(self.M.val()) {
                    values[*p] -= sigma * v;
                }
                values
            }
        }
    }

    /// Factors `K − σM`. An exact zero pivot (σ on an eigenvalue, or a
    /// singular leading minor) is cured by nudging σ by a relative
    /// `1e-9` at most three times; the shift actually used is returned in
    /// the operator.
    pub fn factor(&self, sigma: f64) -> Result<ShiftInvert> {
        let mut s = sigma;
        let mut last = None;
        for attempt in 0..4 {
            let t = Instant::now();
            let values = self.shifted_values(s);
            let a = SparseColMatRef::new(self.pattern.symbolic().as_ref(), &values);
            match SymmetricFactor::ldlt_ref(&self.symbolic, a) {
                Ok(factor) => {
                    let inertia = factor.inertia(0.0);
                    return Ok(ShiftInvert {
                        sigma: s,
                        factor,
                        inertia,
                        factor_seconds: t.elapsed().as_secs_f64(),
                    });
                }
                Err(e @ CoreError::ZeroPivot { .. }) => {
                    tracing::debug!("zero pivot at σ = {s:e} (attempt {attempt}); nudging");
                    last = Some(e);
                    let nudge = 1e-9 * s.abs().max(1e-300) * (1.0 + attempt as f64);
                    s -= nudge;
                }
                Err(e) => return Err(e.into()),
            }
        }
        Err(last.expect("at least one attempt").into())
    }
}

/// `OP = (K − σM)⁻¹ M` with its factorization.
pub struct ShiftInvert {
    sigma: f64,
    factor: SymmetricFactor,
    inertia: Inertia,
    /// Seconds the numeric factorization took.
    pub factor_seconds: f64,
}

impl ShiftInvert {
    /// The shift σ.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Sturm count: the number of finite eigenvalues of `K φ = λ M φ`
    /// strictly below σ (negative pivots of `LDLᵀ(K − σM)`).
    pub fn count_below(&self) -> usize {
        self.inertia.negative
    }

    /// The full inertia of `K − σM`.
    pub fn inertia(&self) -> Inertia {
        self.inertia
    }

    /// Solves `(K − σM) X = B` in place for a block (`n × cols`,
    /// column-major). `OP x` is this solve applied to `M x`.
    /// One read of the factor serves all columns
    /// ([`SymmetricFactor::solve_block_in_place`]).
    pub fn solve_block(&mut self, rhs: &mut [f64], n: usize, cols: usize) {
        self.factor.solve_block_in_place(&mut rhs[..n * cols], cols);
    }

    /// `λ = σ + 1/θ`.
    pub fn eigenvalue(&self, theta: f64) -> f64 {
        self.sigma + 1.0 / theta
    }
}
