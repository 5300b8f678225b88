//! The second-order system `M x'' + D x' + K x = B u`,
//! `y = Ha x'' + Hv x' + Hd x` (Eq. 1–2), plant or closed loop alike.
use rayon::prelude::*;
use serde::Serialize;

use crate::dof::DofMap;
use crate::error::{CoreError, Result};
use crate::factor::{SymbolicFactor, SymmetricFactor};
use crate::sparse::{self, SparseMat};

/// A labelled input (actuator) or output (sensor) channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Channel {
    /// What the user calls it (`"wing1_root_uz"`).
    pub label: String,
}

impl Channel {
    pub fn new(label: impl Into<String>) -> Self {
        Channel {
            label: label.into(),
        }
    }
}

/// A sparse second-order system. `M`, `D`, `K` are symmetric with both
/// triangles stored, and share one pattern when assembled from elements.
/// `B` is `n × p`; `Ha`, `Hv`, `Hd` are `m × n`.
#[derive(Clone, Debug)]
pub struct SecondOrderSystem {
    pub dofs: DofMap,
    pub M: SparseMat,
    pub D: SparseMat,
    pub K: SparseMat,
    pub B: SparseMat,
    pub Ha: SparseMat,
    pub Hv: SparseMat,
    pub Hd: SparseMat,
    pub actuators: Vec<Channel>,
    pub sensors: Vec<Channel>,
}

/// Relative tolerance for the symmetry check: `|A_ij − A_ji| <= tol · max|A|`.
pub const SYMMETRY_TOL: f64 = 1e-12;

impl SecondOrderSystem {
    /// A system with no inputs or outputs.
    pub fn new(dofs: DofMap, M: SparseMat, D: SparseMat, K: SparseMat) -> Self {
        let n = M.nrows();
        SecondOrderSystem {
            dofs,
            M,
            D,
            K,
            B: sparse::empty(n, 0),
            Ha: sparse::empty(0, n),
            Hv: sparse::empty(0, n),
            Hd: sparse::empty(0, n),
            actuators: Vec::new(),
            sensors: Vec::new(),
        }
    }

    /// Number of DOFs.
    pub fn n(&self) -> usize {
        self.M.nrows()
    }

    /// Number of actuators `p`.
    pub fn p(&self) -> usize {
        self.B.ncols()
    }

    /// Number of sensors `m`.
    pub fn m(&self) -> usize {
        self.Hd.nrows()
    }

    /// `a M + b D + c K` (the effective matrix of an integrator, `K − σM`
    /// of a shift-invert solve, `P(σ)` of a quadratic eigenproblem).
    pub fn combine(&self, a: f64, b: f64, c: f64) -> SparseMat {
        sparse::linear_combination(&[(a, &self.M), (b, &self.D), (c, &self.K)])
    }

    /// Checks everything that can be checked without a factorization:
    /// dimensions, finiteness, symmetry, diagonal mass signs.
    pub fn validate_structure(&self) -> Result<()> {
        let n = self.n();
        let dim = |what: &str, a: &SparseMat, r: usize, c: usize| -> Result<()> {
            if a.nrows() != r || a.ncols() != c {
                return Err(CoreError::Dimension {
                    what: what.into(),
                    rows: a.nrows(),
                    cols: a.ncols(),
                    expected_rows: r,
                    expected_cols: c,
                });
            }
            Ok(())
        };
        if self.dofs.len() != n {
            return Err(CoreError::Dimension {
                what: "DOF map".into(),
                rows: self.dofs.len(),
                cols: 1,
                expected_rows: n,
                expected_cols: 1,
            });
        }
        dim("M", &self.M, n, n)?;
        dim("D", &self.D, n, n)?;
        dim("K", &self.K, n, n)?;
        let p = self.p();
        let m = self.m();
        dim("B", &self.B, n, p)?;
        dim("Ha", &self.Ha, m, n)?;
        dim("Hv", &self.Hv, m, n)?;
        dim("Hd", &self.Hd, m, n)?;
        if self.actuators.len() != p {
            return Err(CoreError::Dimension {
                what: "actuator labels".into(),
                rows: self.actuators.len(),
                cols: 1,
                expected_rows: p,
                expected_cols: 1,
            });
        }
        if self.sensors.len() != m {
            return Err(CoreError::Dimension {
                what: "sensor labels".into(),
                rows: self.sensors.len(),
                cols: 1,
                expected_rows: m,
                expected_cols: 1,
            });
        }
        let sensor_label = |i: usize| self.sensors[i].label.clone();
        let actuator_label = |j: usize| self.actuators[j].label.clone();
        let dof_label = |i: usize| self.dofs.label(i);
        for (name, a) in [("M", &self.M), ("D", &self.D), ("K", &self.K)] {
            if let Some((i, j, v)) = sparse::first_non_finite(a) {
                return Err(CoreError::NonFinite {
                    matrix: name.into(),
                    row: dof_label(i),
                    col: dof_label(j),
                    value: v,
                });
            }
            let scale = a
                .val()
                .par_iter()
                .with_min_len(1 << 14)
                .map(|v| v.abs())
                .reduce(|| 0.0, f64::max);
            if let Some((i, j, aij, aji)) = sparse::max_asymmetry(a) {
                if (aij - aji).abs() > SYMMETRY_TOL * scale {
                    return Err(CoreError::Asymmetric {
                        matrix: name.into(),
                        row: dof_label(i),
                        col: dof_label(j),
                        a: aij,
                        b: aji,
                    });
                }
            }
        }
        if let Some((i, j, v)) = sparse::first_non_finite(&self.B) {
            return Err(CoreError::NonFinite {
                matrix: "B".into(),
                row: dof_label(i),
                col: actuator_label(j),
                value: v,
            });
        }
        for (name, h) in [("Ha", &self.Ha), ("Hv", &self.Hv), ("Hd", &self.Hd)] {
            if let Some((i, j, v)) = sparse::first_non_finite(h) {
                return Err(CoreError::NonFinite {
                    matrix: name.into(),
                    row: sensor_label(i),
                    col: dof_label(j),
                    value: v,
                });
            }
        }
        for (i, d) in sparse::diagonal(&self.M).into_iter().enumerate() {
            if d < 0.0 {
                return Err(CoreError::NegativeMass {
                    dof: dof_label(i),
                    value: d,
                });
            }
        }
        Ok(())
    }

    /// [`validate_structure`](Self::validate_structure) plus a sparse LDLᵀ of
    /// `M` proving it positive definite. A singular `M` (massless rotations
    /// of a lumped frame) fails here; analyses that accept it call
    /// `validate_structure` only.
    pub fn validate(&self) -> Result<()> {
        self.validate_structure()?;
        let sym = SymbolicFactor::analyze(&self.M)?;
        let f = match SymmetricFactor::ldlt(&sym, &self.M) {
            Ok(f) => f,
            Err(CoreError::ZeroPivot { dof, .. }) => {
                return Err(CoreError::IndefiniteMass {
                    dof: self.dofs.label(dof),
                    negative: 0,
                    zero: 1,
                })
            }
            Err(e) => return Err(e),
        };
        let inertia = f.inertia(1e-13);
        if inertia.negative > 0 || inertia.zero > 0 {
            let bad = f.nonpositive_pivot_dofs(1e-13);
            return Err(CoreError::IndefiniteMass {
                dof: bad.first().map(|&i| self.dofs.label(i)).unwrap_or_default(),
                negative: inertia.negative,
                zero: inertia.zero,
            });
        }
        Ok(())
    }
}
