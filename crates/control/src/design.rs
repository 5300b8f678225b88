//! Controller designs in **matrix form**: the user gives the controller
//! mass, damping and stiffness `Mc, Dc, Kc` and, for each feedback kind,
//! the controller output matrix (`Hdc`, `Hvc`, `Hac`) or its `B̄` form; the
//! rest (`Bc`, `G`) follows from the placement condition so that the
//! closed loop is symmetric and positive semidefinite.
//!
//! For a feedback kind with sensor matrix `H` (`Hd`, `Hv`, `Ha`),
//! controller block `C` (`Kc`, `Dc`, `Mc`) and output matrix `Hc`
//! (`Hdc`, `Hvc`, `Hac`), with `Bᵀ = Q H` ([`placement`](crate::placement)):
//!
//! * `Bc = Hcᵀ Q` (Eq. 17, makes `B Hc = Hᵀ Bcᵀ`, i.e. the coupling symmetric),
//! * `B̄ = C⁻¹ Bc` (Eq. 26, 43), `G = Hc B̄` (Eq. 27, 44),
//! * the closed-loop block is (Eq. 28, 46)
//!   `[[X + Hᵀ B̄ᵀ C B̄ H, −Hᵀ B̄ᵀ C], [−C B̄ H, C]]` with `X` = `K`, `D` or `M`,
//!   whose quadratic form is `xᵀ X x + (B̄ H x − xc)ᵀ C (B̄ H x − xc)` (Eq. 29).
//!
//! Given `B̄` instead of `Hc`: `Bc = C B̄` and `Hc` solves `Qᵀ Hc = Bcᵀ`
//! (least squares, refused unless exact: `C B̄` must lie in the row space of `Q`).
//!
//! A direct symmetric positive semidefinite gain `S` (`p × p`) adds
//! `G += S Q`, i.e. `B S Bᵀ` to the plant block: for velocity sensors with
//! `S = L Lᵀ` and no controller DOFs this is direct velocity feedback,
//! `G = L Lᵀ Cb` (Eq. 6–7). The displacement kind is design (ii), the
//! velocity kind with `Hvc` is design (iii) (dashpots between plant and
//! controller DOFs), the acceleration kind is design (iv); any subset may
//! be combined in one controller (their sensors are distinct rows of `y`).
use dashpot_core::SecondOrderSystem;
use faer::Mat;

use crate::controller::Controller;
use crate::dense;
use crate::error::{ControlError, Result};
use crate::instrument::Quantity;
use crate::placement::{collocated_sensor, equation, placement_unchecked, PLACEMENT_TOL};

/// How a controller block couples to the plant for one feedback kind.
#[derive(Clone, Debug, Default)]
pub enum Coupling {
    /// No coupling of this kind.
    #[default]
    None,
    /// The controller output matrix `Hc` (`p × nc`): `Hdc`, `Hvc` or `Hac`.
    Output(Mat<f64>),
    /// The `B̄` form (`nc × m`, Eq. 26 / 43).
    Bbar(Mat<f64>),
}

/// One feedback kind of a [`MatrixDesign`].
#[derive(Clone, Debug, Default)]
pub struct Part {
    pub coupling: Coupling,
    /// Direct gain `S` (`p × p`, symmetric PSD): `G += S Q`.
    pub direct: Option<Mat<f64>>,
}

impl Part {
    fn is_empty(&self) -> bool {
        matches!(self.coupling, Coupling::None) && self.direct.is_none()
    }
}

/// A controller in matrix form (see the module docs).
#[derive(Clone, Debug)]
pub struct MatrixDesign {
    pub Mc: Mat<f64>,
    pub Dc: Mat<f64>,
    pub Kc: Mat<f64>,
    /// Displacement feedback, design (ii), Eq. 13–29 (`C = Kc`).
    pub displacement: Part,
    /// Velocity feedback: direct (design (i), Eq. 3–7) and/or dynamic
    /// through dashpots to controller DOFs (design (iii), `C = Dc`).
    pub velocity: Part,
    /// Acceleration feedback, design (iv), Eq. 41–47 (`C = Mc`).
    pub acceleration: Part,
}

impl MatrixDesign {
    /// A design with `nc` controller DOFs and zero matrices.
    pub fn new(nc: usize) -> Self {
        MatrixDesign {
            Mc: Mat::zeros(nc, nc),
            Dc: Mat::zeros(nc, nc),
            Kc: Mat::zeros(nc, nc),
            displacement: Part::default(),
            velocity: Part::default(),
            acceleration: Part::default(),
        }
    }
}

/// Contribution of one kind: `(Hc, Bc, G)`.
struct PartOut {
    hc: Mat<f64>,
    bc: Mat<f64>,
    g: Mat<f64>,
}

fn check_psd(s: &Mat<f64>, what: &str) -> Result<()> {
    let asym = (0..s.nrows())
        .flat_map(|i| (0..s.ncols()).map(move |j| (i, j)))
        .fold(0.0f64, |m, (i, j)| m.max((s[(i, j)] - s[(j, i)]).abs()));
    let scale = dense::norm(s).max(f64::MIN_POSITIVE);
    if asym > 1e-12 * scale {
        return Err(ControlError::Design(format!(
            "{what} must be symmetric (asymmetry {asym:e})"
        )));
    }
    let ev = dense::sym_eigenvalues(s)?;
    if let Some(&lo) = ev.first() {
        if lo < -1e-12 * scale {
            return Err(ControlError::NotPositive {
                matrix: what.into(),
                what: "semidefinite",
                detail: format!("smallest eigenvalue {lo:e}"),
            });
        }
    }
    Ok(())
}

fn part(
    plant: &SecondOrderSystem,
    kind: Quantity,
    c: &Mat<f64>,
    cname: &str,
    part: &Part,
) -> Result<PartOut> {
    let (m, p, nc) = (plant.m(), plant.p(), c.nrows());
    let mut out = PartOut {
        hc: Mat::zeros(p, nc),
        bc: Mat::zeros(nc, m),
        g: Mat::zeros(p, m),
    };
    if part.is_empty() {
        return Ok(out);
    }
    let pl = placement_unchecked(plant, kind)?;
    let q = pl.Q.clone();
    let shape = |what: &str, a: &Mat<f64>, r: usize, cc: usize| -> Result<()> {
        if a.nrows() != r || a.ncols() != cc {
            return Err(ControlError::Dimension {
                what: what.into(),
                rows: a.nrows(),
                cols: a.ncols(),
                expected_rows: r,
                expected_cols: cc,
            });
        }
        Ok(())
    };
    match &part.coupling {
        Coupling::None => {}
        Coupling::Output(hc) => {
            shape(&format!("H{}c", kind_letter(kind)), hc, p, nc)?;
            let bc = hc.transpose() * &q; // Eq. 17
            let bbar = dense::spd_solve(c, &bc, cname)?; // Eq. 26 / 43
            out.g = hc * &bbar; // Eq. 27 / 44
            out.bc = bc;
            out.hc = hc.clone();
        }
        Coupling::Bbar(bbar) => {
            shape(&format!("Bbar ({})", kind.name()), bbar, nc, m)?;
            let bc = c * bbar;
            // Qᵀ Hc = Bcᵀ in the least-squares sense: Hc = (Q Qᵀ)⁺ Q Bcᵀ
            let (qqinv, _) = dense::pinv_psd(&(&q * q.transpose()), 1e-12)?;
            let hc = &qqinv * &q * bc.transpose();
            let resid = dense::norm(&(q.transpose() * &hc - bc.transpose()));
            if resid > 1e-8 * dense::norm(&bc).max(f64::MIN_POSITIVE) {
                return Err(ControlError::Design(format!(
                    "Bbar ({}) is not realisable by the actuators: {cname} Bbar must lie in the row space of Q (Eq. 17; relative residual {:.2e})",
                    kind.name(),
                    resid / dense::norm(&bc)
                )));
            }
            out.g = &hc * bbar;
            out.bc = bc;
            out.hc = hc;
        }
    }
    if let Some(s) = &part.direct {
        shape(&format!("direct {} gain", kind.name()), s, p, p)?;
        check_psd(s, &format!("direct {} gain", kind.name()))?;
        out.g += s * &q;
    }
    // Eq. 5 / 15 must hold for every actuator this part drives
    for j in 0..p {
        let used = (0..nc).any(|k| out.hc[(j, k)] != 0.0)
            || part
                .direct
                .as_ref()
                .is_some_and(|s| (0..p).any(|k| s[(j, k)] != 0.0));
        if used && pl.residuals[j] > PLACEMENT_TOL {
            return Err(ControlError::Placement {
                equation: equation(kind),
                kind: kind.name(),
                actuator: plant.actuators[j].label.clone(),
                residual: pl.residuals[j],
                suggestion: Some(collocated_sensor(plant, j)),
            });
        }
    }
    Ok(out)
}

fn kind_letter(kind: Quantity) -> &'static str {
    match kind {
        Quantity::Displacement => "d",
        Quantity::Velocity => "v",
        Quantity::Acceleration => "a",
    }
}

/// The controller of a matrix-form design on an instrumented plant (see
/// the module docs for the formulas). Placement violations and
/// non-realisable `B̄` are errors naming the actuator or the condition.
pub fn design(plant: &SecondOrderSystem, d: &MatrixDesign) -> Result<Controller> {
    let nc = d.Mc.nrows();
    for (name, a) in [("Mc", &d.Mc), ("Dc", &d.Dc), ("Kc", &d.Kc)] {
        if a.nrows() != nc || a.ncols() != nc {
            return Err(ControlError::Dimension {
                what: name.into(),
                rows: a.nrows(),
                cols: a.ncols(),
                expected_rows: nc,
                expected_cols: nc,
            });
        }
    }
    let dp = part(plant, Quantity::Displacement, &d.Kc, "Kc", &d.displacement)?;
    let vp = part(plant, Quantity::Velocity, &d.Dc, "Dc", &d.velocity)?;
    let ap = part(plant, Quantity::Acceleration, &d.Mc, "Mc", &d.acceleration)?;
    Ok(Controller {
        dofs: Controller::labels(nc),
        Mc: dense::to_sparse(&d.Mc),
        Dc: dense::to_sparse(&d.Dc),
        Kc: dense::to_sparse(&d.Kc),
        Bc: dense::to_sparse(&(&dp.bc + &vp.bc + &ap.bc)),
        Hac: dense::to_sparse(&ap.hc),
        Hvc: dense::to_sparse(&vp.hc),
        Hdc: dense::to_sparse(&dp.hc),
        G: dense::to_sparse(&(&dp.g + &vp.g + &ap.g)),
    })
}

/// Direct velocity feedback (design (i), Eq. 3–7): `u = −G y`,
/// `G = L Lᵀ Cb` with `Bᵀ = Cb Hv` (Eq. 5); closed loop
/// `M x'' + (D + B L Lᵀ Bᵀ) x' + K x = 0`.
pub fn direct_velocity_feedback(plant: &SecondOrderSystem, L: &Mat<f64>) -> Result<Controller> {
    let mut d = MatrixDesign::new(0);
    d.velocity.direct = Some(L * L.transpose());
    design(plant, &d)
}
