//! The controller, a virtual second-order system, and the closed loop.
//!
//! Controller (Eq. 8–11, 21, 41), `nc` DOFs, `m` inputs (the plant's
//! sensors), `p` outputs (the plant's actuators):
//!
//! $$ M_c \ddot x_c + D_c \dot x_c + K_c x_c = B_c u_c, \qquad u_c = y = H_a \ddot x + H_v \dot x + H_d x $$
//! $$ u = H_{ac} \ddot x_c + H_{vc} \dot x_c + H_{dc} x_c - G y $$
//!
//! Closing the loop on `M x'' + D x' + K x = B u` gives (Eq. 12 with the
//! direct feedback `−G y` folded into the plant block; Eq. 7, 28, 46 are
//! special cases) `Mt xt'' + Dt xt' + Kt xt = 0`, `xt = [x; xc]`,
//!
//! $$ M_t = \begin{bmatrix} M + B G H_a & -B H_{ac} \\ -B_c H_a & M_c \end{bmatrix},\;
//!    D_t = \begin{bmatrix} D + B G H_v & -B H_{vc} \\ -B_c H_v & D_c \end{bmatrix},\;
//!    K_t = \begin{bmatrix} K + B G H_d & -B H_{dc} \\ -B_c H_d & K_c \end{bmatrix}. $$
//!
//! A passive (virtual mechanical) controller makes all three symmetric;
//! [`close_loop`] refuses one that does not, naming the entry.
//!
//! ```
//! use dashpot_control::{close_loop, Controller};
//! use dashpot_control::instrument::{instrument, Actuator, DofRef, Quantity, Sensor};
//! use dashpot_core::{sparse, sparse::Pattern, DofMap, SecondOrderSystem};
//! // Example 1 of the paper: m x'' + k x = u, a virtual mass mc on a spring kc
//! // with a dashpot dc to ground (Eq. 30–32)
//! let (m, k, mc, kc, dc) = (1.0, 4.0, 0.5, 10.0, 0.3);
//! let p = Pattern::from_entries(1, std::iter::empty());
//! let plant = SecondOrderSystem::new(
//!     DofMap::scalar_chain(1), p.assemble([(0, 0, m)]), p.zeros(), p.assemble([(0, 0, k)]));
//! let plant = instrument(
//!     &plant,
//!     &[Sensor::at("x", Quantity::Displacement, DofRef::label("x1"))],
//!     &[Actuator::at("f", DofRef::label("x1"))],
//! ).unwrap();
//! let one = |v: f64| sparse::from_triplets(1, 1, &[(0, 0, v)]);
//! let c = Controller {
//!     dofs: Controller::labels(1),
//!     Mc: one(mc), Dc: one(dc), Kc: one(kc), Bc: one(kc),
//!     Hac: one(0.0), Hvc: one(0.0), Hdc: one(kc), G: one(kc),
//! };
//! let cl = close_loop(&plant, &c).unwrap();
//! let kt = cl.K.to_dense();
//! assert_eq!((kt[(0, 0)], kt[(0, 1)], kt[(1, 0)], kt[(1, 1)]), (k + kc, -kc, -kc, kc));
//! assert_eq!(cl.dofs.label(1), "xc1");
//! ```
use dashpot_core::sparse::{self, SparseMat};
use dashpot_core::{Dof, DofMap, SecondOrderSystem};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};

use crate::error::{ControlError, Result};

/// Relative tolerance of the passivity (reciprocity) check in
/// [`close_loop`]: a coupling pair is accepted as symmetric when
/// `|A_ij − A_ji| <= COUPLING_SYMMETRY_TOL · max|A|` over the block, and is
/// then made exactly symmetric by averaging. Designs computed in floating
/// point (`Cb`, `Qb`, `Kc⁻¹ Bc`) are symmetric to rounding; a controller
/// that is not reciprocal misses by O(1).
pub const COUPLING_SYMMETRY_TOL: f64 = 1e-10;

/// A virtual second-order controller (Eq. 8–11, 21, 41):
/// `Mc xc'' + Dc xc' + Kc xc = Bc y`,
/// `u = Hac xc'' + Hvc xc' + Hdc xc − G y`.
///
/// Shapes: `Mc, Dc, Kc` are `nc × nc` (symmetric, both triangles stored),
/// `Bc` is `nc × m`, `Hac, Hvc, Hdc` are `p × nc`, `G` is `p × m`, where `m`
/// is the plant's number of sensors and `p` its number of actuators. A
/// static controller (direct velocity feedback, Eq. 3–7) has `nc = 0`.
#[derive(Clone, Debug)]
pub struct Controller {
    /// Controller DOF labels (`Dof::Internal` "xc1" …).
    pub dofs: DofMap,
    pub Mc: SparseMat,
    pub Dc: SparseMat,
    pub Kc: SparseMat,
    /// `nc × m`: how the sensor signals drive the controller.
    pub Bc: SparseMat,
    /// `p × nc`.
    pub Hac: SparseMat,
    /// `p × nc`.
    pub Hvc: SparseMat,
    /// `p × nc`.
    pub Hdc: SparseMat,
    /// `p × m`: direct feedback `u = … − G y`.
    pub G: SparseMat,
}

impl Controller {
    /// `nc` controller DOF labels `xc1 … xc{nc}`.
    pub fn labels(nc: usize) -> DofMap {
        let mut d = DofMap::new();
        for i in 0..nc {
            d.push(Dof::Internal {
                label: format!("xc{}", i + 1),
            });
        }
        d
    }

    /// The static controller `u = −G y` (no controller DOFs).
    pub fn static_feedback(G: SparseMat) -> Controller {
        let (p, m) = (G.nrows(), G.ncols());
        Controller {
            dofs: DofMap::new(),
            Mc: sparse::empty(0, 0),
            Dc: sparse::empty(0, 0),
            Kc: sparse::empty(0, 0),
            Bc: sparse::empty(0, m),
            Hac: sparse::empty(p, 0),
            Hvc: sparse::empty(p, 0),
            Hdc: sparse::empty(p, 0),
            G,
        }
    }

    /// Number of controller DOFs.
    pub fn nc(&self) -> usize {
        self.Mc.nrows()
    }

    /// Number of controller inputs (plant sensors).
    pub fn m(&self) -> usize {
        self.G.ncols()
    }

    /// Number of controller outputs (plant actuators).
    pub fn p(&self) -> usize {
        self.G.nrows()
    }

    /// Checks every shape against `m` sensors and `p` actuators.
    pub fn check_shapes(&self, m: usize, p: usize) -> Result<()> {
        let nc = self.nc();
        let checks: [(&str, &SparseMat, usize, usize); 8] = [
            ("Mc", &self.Mc, nc, nc),
            ("Dc", &self.Dc, nc, nc),
            ("Kc", &self.Kc, nc, nc),
            ("Bc", &self.Bc, nc, m),
            ("Hac", &self.Hac, p, nc),
            ("Hvc", &self.Hvc, p, nc),
            ("Hdc", &self.Hdc, p, nc),
            ("G", &self.G, p, m),
        ];
        for (what, a, r, c) in checks {
            if a.nrows() != r || a.ncols() != c {
                return Err(ControlError::Dimension {
                    what: what.into(),
                    rows: a.nrows(),
                    cols: a.ncols(),
                    expected_rows: r,
                    expected_cols: c,
                });
            }
        }
        if self.dofs.len() != nc {
            return Err(ControlError::Dimension {
                what: "controller DOF labels".into(),
                rows: self.dofs.len(),
                cols: 1,
                expected_rows: nc,
                expected_cols: 1,
            });
        }
        for (name, a) in [
            ("Mc", &self.Mc),
            ("Dc", &self.Dc),
            ("Kc", &self.Kc),
            ("Bc", &self.Bc),
            ("Hac", &self.Hac),
            ("Hvc", &self.Hvc),
            ("Hdc", &self.Hdc),
            ("G", &self.G),
        ] {
            if let Some((i, j, v)) = sparse::first_non_finite(a) {
                return Err(ControlError::Design(format!(
                    "controller matrix {name} has a non-finite entry {v} at ({i}, {j})"
                )));
            }
        }
        Ok(())
    }
}

fn max_abs(a: &SparseMat) -> f64 {
    a.val().iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// Checks `a ≈ aᵀ` (square) and returns the exactly symmetric `(a + aᵀ)/2`.
fn symmetrize(a: &SparseMat, matrix: &str, label: &dyn Fn(usize) -> String) -> Result<SparseMat> {
    let scale = max_abs(a);
    if let Some((i, j, aij, aji)) = sparse::max_asymmetry(a) {
        if (aij - aji).abs() > COUPLING_SYMMETRY_TOL * scale {
            return Err(ControlError::Asymmetric {
                matrix: matrix.into(),
                row: label(i),
                col: label(j),
                a: aij,
                b: aji,
            });
        }
        let t = sparse::transpose(a);
        return Ok(sparse::linear_combination(&[(0.5, a), (0.5, &t)]));
    }
    Ok(a.clone())
}

/// Checks `lower ≈ upperᵀ` (`upper` is `n × nc`, `lower` is `nc × n`) and
/// returns the exactly reciprocal pair `(U, Uᵀ)` with `U = (upper + lowerᵀ)/2`.
fn reciprocal(
    upper: &SparseMat,
    lower: &SparseMat,
    matrix: &str,
    plant_label: &dyn Fn(usize) -> String,
    ctrl_label: &dyn Fn(usize) -> String,
) -> Result<(SparseMat, SparseMat)> {
    let lt = sparse::transpose(lower);
    let scale = max_abs(upper).max(max_abs(lower));
    let diff = sparse::linear_combination(&[(1.0, upper), (-1.0, &lt)]);
    let mut worst: Option<(usize, usize, f64)> = None;
    for (i, j, v) in sparse::entries(&diff) {
        if worst.is_none_or(|w| v.abs() > w.2.abs()) {
            worst = Some((i, j, v));
        }
    }
    if let Some((i, j, v)) = worst {
        if v.abs() > COUPLING_SYMMETRY_TOL * scale {
            let get =
                |a: &SparseMat, r: usize, c: usize| a.as_ref().get(r, c).copied().unwrap_or(0.0);
            return Err(ControlError::Asymmetric {
                matrix: matrix.into(),
                row: plant_label(i),
                col: ctrl_label(j),
                a: get(upper, i, j),
                b: get(lower, j, i),
            });
        }
    }
    let u = sparse::linear_combination(&[(0.5, upper), (0.5, &lt)]);
    let l = sparse::transpose(&u);
    Ok((u, l))
}

fn neg(a: &SparseMat) -> SparseMat {
    sparse::linear_combination(&[(-1.0, a)])
}

/// The blocks of one closed-loop matrix: `[[plant + corr, upper], [lower, ctrl]]`.
struct Blocks<'a> {
    plant: &'a SparseMat,
    corr: SparseMat,
    upper: SparseMat,
    lower: SparseMat,
    ctrl: SparseMat,
}

fn col_rows(a: &SparseMat, j: usize) -> &[usize] {
    a.symbolic().row_idx_of_col_raw(j)
}

/// Assembles the three closed-loop matrices on ONE shared pattern (the
/// union of their block patterns), so that `a Mt + b Dt + c Kt` is a sum of
/// value arrays downstream. `O(nnz)`; plant columns untouched by the
/// controller are copied.
fn assemble_closed(n: usize, nc: usize, blocks: &[Blocks<'_>; 3]) -> [SparseMat; 3] {
    let nt = n + nc;
    let plants_share = sparse::same_pattern(blocks[0].plant, blocks[1].plant)
        && sparse::same_pattern(blocks[0].plant, blocks[2].plant);
    let touched = |j: usize| {
        blocks
            .iter()
            .any(|b| !col_rows(&b.corr, j).is_empty() || !col_rows(&b.lower, j).is_empty())
    };
    let mut col_ptr = Vec::with_capacity(nt + 1);
    col_ptr.push(0usize);
    let nnz_guess = blocks[0].plant.val().len() + 64 * nc.max(1);
    let mut row_idx: Vec<usize> = Vec::with_capacity(nnz_guess);
    // fast[j]: column j of the result equals column j of every plant matrix
    let mut fast = vec![false; n];
    let mut scratch: Vec<usize> = Vec::new();
    for (j, is_fast) in fast.iter_mut().enumerate() {
        if plants_share && !touched(j) && col_rows(blocks[0].plant, j).binary_search(&j).is_ok() {
            row_idx.extend_from_slice(col_rows(blocks[0].plant, j));
            *is_fast = true;
        } else {
            scratch.clear();
            scratch.push(j);
            for b in blocks {
                scratch.extend_from_slice(col_rows(b.plant, j));
                scratch.extend_from_slice(col_rows(&b.corr, j));
                scratch.extend(col_rows(&b.lower, j).iter().map(|r| r + n));
            }
            scratch.sort_unstable();
            scratch.dedup();
            row_idx.extend_from_slice(&scratch);
        }
        col_ptr.push(row_idx.len());
    }
    for c in 0..nc {
        scratch.clear();
        scratch.push(n + c);
        for b in blocks {
            scratch.extend_from_slice(col_rows(&b.upper, c));
            scratch.extend(col_rows(&b.ctrl, c).iter().map(|r| r + n));
        }
        scratch.sort_unstable();
        scratch.dedup();
        row_idx.extend_from_slice(&scratch);
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(nt, nt, col_ptr, None, row_idx);
    let values = |b: &Blocks<'_>| -> Vec<f64> {
        let cp = symbolic.col_ptr();
        let ri = symbolic.row_idx();
        let mut v = vec![0.0; ri.len()];
        let add = |col: usize, rows: &[usize], vals: &[f64], off: usize, v: &mut [f64]| {
            let (s, e) = (cp[col], cp[col + 1]);
            let slice = &ri[s..e];
            for (r, x) in rows.iter().zip(vals) {
                let k = slice
                    .binary_search(&(r + off))
                    .expect("entry inside the union pattern");
                v[s + k] += x;
            }
        };
        for j in 0..n {
            if fast[j] {
                let (s, e) = (cp[j], cp[j + 1]);
                v[s..e].copy_from_slice(b.plant.val_of_col(j));
            } else {
                add(j, col_rows(b.plant, j), b.plant.val_of_col(j), 0, &mut v);
                add(j, col_rows(&b.corr, j), b.corr.val_of_col(j), 0, &mut v);
                add(j, col_rows(&b.lower, j), b.lower.val_of_col(j), n, &mut v);
            }
        }
        for c in 0..nc {
            add(
                n + c,
                col_rows(&b.upper, c),
                b.upper.val_of_col(c),
                0,
                &mut v,
            );
            add(n + c, col_rows(&b.ctrl, c), b.ctrl.val_of_col(c), n, &mut v);
        }
        v
    };
    let vm = values(&blocks[0]);
    let vd = values(&blocks[1]);
    let vk = values(&blocks[2]);
    [
        SparseColMat::new(symbolic.clone(), vm),
        SparseColMat::new(symbolic.clone(), vd),
        SparseColMat::new(symbolic, vk),
    ]
}

/// Pads `a` (`r × c`) with zero rows and/or columns to `rows × cols`.
fn pad(a: &SparseMat, rows: usize, cols: usize) -> SparseMat {
    let t: Vec<(usize, usize, f64)> = sparse::entries(a).collect();
    sparse::from_triplets(rows, cols, &t)
}

/// The closed loop of `plant` (instrumented: `B`, `Ha`, `Hv`, `Hd` set) and
/// controller `c` (see the module docs for the block formulas).
///
/// The result is a [`SecondOrderSystem`] on `xt = [x; xc]` whose DOF map is
/// the plant's followed by the controller's labels. `Mt`, `Dt`, `Kt` share
/// one sparsity pattern and are exactly symmetric when the plant's are: the
/// controller contributions `B G H`, the coupling pairs `(−B Hc, −Bc H)` and
/// `Mc, Dc, Kc` are checked to be symmetric to [`COUPLING_SYMMETRY_TOL`]
/// (else [`ControlError::Asymmetric`] naming the entry — the controller is
/// not passive) and then averaged to exact symmetry.
///
/// Inputs and outputs of the closed loop: `[B; 0]` (external forces where
/// the actuators act, `B (u + w)`) and the plant's sensors `[H, 0]`, with
/// the plant's labels.
///
/// Cost: `O(nnz(M + D + K) + n)` plus the small products; no dense
/// plant-sized matrix is formed.
pub fn close_loop(plant: &SecondOrderSystem, c: &Controller) -> Result<SecondOrderSystem> {
    let (n, m, p) = (plant.n(), plant.m(), plant.p());
    plant.validate_structure()?;
    c.check_shapes(m, p)?;
    let nc = c.nc();
    for d in c.dofs.dofs() {
        if plant.dofs.index(d).is_some() {
            return Err(ControlError::DuplicateLabel(d.to_string()));
        }
    }
    let dofs = plant.dofs.concat(&c.dofs);
    let plant_label = |i: usize| plant.dofs.label(i);
    let ctrl_label = |i: usize| c.dofs.label(i);
    let bg = sparse::matmul(&plant.B, &c.G); // n × m
    let mut blocks = Vec::with_capacity(3);
    for (name, a, h, hc, cc) in [
        ("Mt", &plant.M, &plant.Ha, &c.Hac, &c.Mc),
        ("Dt", &plant.D, &plant.Hv, &c.Hvc, &c.Dc),
        ("Kt", &plant.K, &plant.Hd, &c.Hdc, &c.Kc),
    ] {
        let corr = symmetrize(&sparse::matmul(&bg, h), name, &plant_label)?;
        let upper = neg(&sparse::matmul(&plant.B, hc)); // n × nc
        let lower = neg(&sparse::matmul(&c.Bc, h)); // nc × n
        let (upper, lower) = reciprocal(&upper, &lower, name, &plant_label, &ctrl_label)?;
        let cname = format!("{}c", &name[..1]);
        let ctrl = symmetrize(cc, &cname, &ctrl_label)?;
        blocks.push(Blocks {
            plant: a,
            corr,
            upper,
            lower,
            ctrl,
        });
    }
    let blocks: [Blocks<'_>; 3] = blocks.try_into().ok().expect("three blocks");
    let [Mt, Dt, Kt] = assemble_closed(n, nc, &blocks);
    let nt = n + nc;
    Ok(SecondOrderSystem {
        dofs,
        M: Mt,
        D: Dt,
        K: Kt,
        B: pad(&plant.B, nt, p),
        Ha: pad(&plant.Ha, m, nt),
        Hv: pad(&plant.Hv, m, nt),
        Hd: pad(&plant.Hd, m, nt),
        actuators: plant.actuators.clone(),
        sensors: plant.sensors.clone(),
    })
}
