//! The matrix polynomial `P(s) = s² M + s D + K` of a second-order system,
//! on one sparsity pattern (the union of the patterns of `M`, `D`, `K`) so
//! that every real or complex evaluation reuses one symbolic analysis
//! (STYLE.md: pattern first, values many times).
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::pencil::Pencil;
//! let p = Pattern::from_blocks(1, [[0usize]].iter().map(|b| &b[..]));
//! let sys = SecondOrderSystem::new(
//!     DofMap::scalar_chain(1),
//!     p.assemble([(0, 0, 2.0)]),
//!     p.assemble([(0, 0, 0.5)]),
//!     p.assemble([(0, 0, 8.0)]),
//! );
//! let pencil = Pencil::new(&sys);
//! // P(-1) = 2 - 0.5 + 8
//! assert_eq!(pencil.real(-1.0).val()[0], 9.5);
//! ```
use dashpot_core::sparse::{self, Pattern, SparseMat};
use dashpot_core::SecondOrderSystem;
use faer::c64;
use faer::sparse::SparseColMat;

/// `M`, `D`, `K` scattered onto their union pattern, with the norms used
/// for backward errors.
#[derive(Clone, Debug)]
pub struct Pencil {
    pattern: Pattern,
    m: Vec<f64>,
    d: Vec<f64>,
    k: Vec<f64>,
    /// Lower bounds of the spectral norms: the largest column 2-norm
    /// (`‖A e_j‖₂ ≤ ‖A‖₂`).
    pub norm_m: f64,
    pub norm_d: f64,
    pub norm_k: f64,
}

/// Largest column 2-norm of a CSC matrix: a lower bound of `‖A‖₂`, within
/// a factor `sqrt(max entries per column)` of it.
pub fn max_column_norm(a: &SparseMat) -> f64 {
    (0..a.ncols())
        .map(|j| a.val_of_col(j).iter().map(|v| v * v).sum::<f64>().sqrt())
        .fold(0.0, f64::max)
}

impl Pencil {
    /// Scatters the system matrices onto their union pattern.
    pub fn new(sys: &SecondOrderSystem) -> Pencil {
        let n = sys.n();
        let shared = sparse::same_pattern(&sys.M, &sys.K) && sparse::same_pattern(&sys.M, &sys.D);
        let pattern = if shared {
            Pattern::of(&sys.K)
        } else {
            Pattern::from_entries(
                n,
                [&sys.M, &sys.D, &sys.K]
                    .into_iter()
                    .flat_map(|a| sparse::entries(a).map(|(i, j, _)| (i, j))),
            )
        };
        let scatter = |a: &SparseMat| {
            if shared {
                // the union is the one pattern all three have: their
                // values as they are, no look-up per entry
                return a.val().to_vec();
            }
            let mut v = vec![0.0; pattern.nnz()];
            for (i, j, x) in sparse::entries(a) {
                v[pattern
                    .position(i, j)
                    .expect("union pattern holds every entry")] += x;
            }
            v
        };
        Pencil {
            m: scatter(&sys.M),
            d: scatter(&sys.D),
            k: scatter(&sys.K),
            norm_m: max_column_norm(&sys.M),
            norm_d: max_column_norm(&sys.D),
            norm_k: max_column_norm(&sys.K),
            pattern,
        }
    }

    /// Dimension `n`.
    pub fn n(&self) -> usize {
        self.pattern.n()
    }

    /// The union pattern.
    pub fn pattern(&self) -> &Pattern {
        &self.pattern
    }

    /// `a M + b D + c K` on the union pattern.
    pub fn combine(&self, a: f64, b: f64, c: f64) -> SparseMat {
        let v = self
            .m
            .iter()
            .zip(&self.d)
            .zip(&self.k)
            .map(|((m, d), k)| a * m + b * d + c * k)
            .collect();
        self.pattern.with_values(v)
    }

    /// `P(σ) = σ² M + σ D + K` for real σ (real symmetric).
    pub fn real(&self, sigma: f64) -> SparseMat {
        self.combine(sigma * sigma, sigma, 1.0)
    }

    /// Writes the values of `P(s) = s² M + s D + K` (complex symmetric, not
    /// Hermitian) for complex `s` into `out` (length `nnz`).
    pub fn complex_values_into(&self, s: c64, out: &mut [c64]) {
        let s2 = s * s;
        for (o, ((m, d), k)) in out.iter_mut().zip(self.m.iter().zip(&self.d).zip(&self.k)) {
            *o = s2 * *m + s * *d + c64::new(*k, 0.0);
        }
    }

    /// [`Self::complex_values_into`], and `norms[j] = ‖P(s) e_j‖₂²` of
    /// every column in the same pass (what
    /// [`crate::csym::CsymLdlt::factor_with_norms`]'s pivot guard needs,
    /// without a second read of the values).
    pub fn complex_values_and_norms_into(&self, s: c64, out: &mut [c64], norms: &mut [f64]) {
        let s2 = s * s;
        for (j, w) in self.pattern.symbolic().col_ptr().windows(2).enumerate() {
            let mut sum = 0.0;
            let (m, d, k) = (
                &self.m[w[0]..w[1]],
                &self.d[w[0]..w[1]],
                &self.k[w[0]..w[1]],
            );
            for (o, ((m, d), k)) in out[w[0]..w[1]].iter_mut().zip(m.iter().zip(d).zip(k)) {
                *o = s2 * *m + s * *d + c64::new(*k, 0.0);
                sum += o.norm_sqr();
            }
            norms[j] = sum;
        }
    }

    /// `P(s)` as a complex sparse matrix.
    pub fn complex(&self, s: c64) -> SparseColMat<usize, c64> {
        let mut v = vec![c64::new(0.0, 0.0); self.pattern.nnz()];
        self.complex_values_into(s, &mut v);
        SparseColMat::new(self.pattern.symbolic().clone(), v)
    }

    /// The denominator of the backward error of an eigenpair,
    /// `|λ|² ‖M‖ + |λ| ‖D‖ + ‖K‖` (norms: [`max_column_norm`]).
    pub fn scale_at(&self, lambda_abs: f64) -> f64 {
        lambda_abs * lambda_abs * self.norm_m + lambda_abs * self.norm_d + self.norm_k
    }
}
