//! Virtual vibration absorber tuning (paper Example 1, Case 3)
//!
//! A one-DOF virtual controller — mass `mc`, spring `kc` to the plant
//! coordinate `x_b`, dashpot `dc` — is hung on a plant DOF. Two dashpot
//! topologies:
//!
//! - [`Topology::Grounded`]: the dashpot runs from `xc` to (virtual)
//!   ground, exactly Eq. 32 of the paper: `Mt = diag(m, mc)`,
//!   `Dt = diag(0, dc)`, `Kt = [[k + kc, −kc], [−kc, kc]]`; displacement
//!   sensing only. Seen from the plant it is the dynamic stiffness
//!   `Z(s) = kc (mc s² + dc s) / (mc s² + dc s + kc)`.
//! - [`Topology::Relative`]: the dashpot runs between `x_b` and `xc`
//!   (needs velocity sensing, end of Example 3): the classical tuned mass
//!   damper, `Dt = [[dc, −dc], [−dc, dc]]`,
//!   `Z(s) = mc s² (dc s + kc) / (mc s² + dc s + kc)`. On an undamped
//!   SDOF plant its optimum is Den Hartog's: `f = ω_a/ω_p = 1/(1+μ)`,
//!   `ζ = dc/(2 mc ω_p) = sqrt(3μ / (8(1+μ)³))` (damping referred to the
//!   primary frequency `ω_p = sqrt(k/m)`), peak
//!   `|X| k / F = sqrt(1 + 2/μ)` (`μ = mc/m`).
//!
//! Attaching the absorber is a rank-one update of the plant's dynamic
//! stiffness, so the closed-loop response follows from the plant's
//! receptances without re-solving the plant (Sherman–Morrison):
//!
//! $$ H^{cl}_{oi} = H_{oi} - \frac{H_{ob}\, Z\, H_{bi}}{1 + Z H_{bb}}. $$
//!
//! [`tune`] minimises `max_{ω ∈ band} |H^{cl}_{oi}(jω)|` over `(kc, dc)`
//! for a given mass budget `mc` (the peak always falls as `mc` grows, so
//! `mc` is a budget, not a free variable): Nelder–Mead on `(ln kc, ln dc)`
//! from a Den Hartog start, with each peak found on a log grid and refined
//! by golden-section search around every grid maximum.
//!
//! ```
//! use dashpot_frequency::absorber::{tune, Sdof, Topology, TuneParams};
//! let plant = Sdof { m: 1.0, k: 1.0, d: 0.0 };
//! let mu = 0.05;
//! let out = tune(&plant, &TuneParams { mass: mu, band: (0.5, 1.5), topology: Topology::Relative, ..Default::default() }).unwrap();
//! // Den Hartog's equal-peak height is a lower bound of every design's peak
//! assert!(out.peak >= (1.0 + 2.0 / mu).sqrt() * (1.0 - 1e-9));
//! assert!(out.peak < 1.01 * (1.0 + 2.0 / mu).sqrt());
//! ```
use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{self, Pattern};
use dashpot_core::{Dof, SecondOrderSystem};
use num_complex::Complex64 as c64;
use serde::Serialize;

use crate::error::{FrequencyError, Result};
use crate::frf::{Input, ModalFrf, Output, Quantity};
use crate::qep::QepResult;

/// Where the absorber's dashpot connects.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
pub enum Topology {
    /// `dc` from `xc` to ground (Eq. 32, displacement feedback only).
    Grounded,
    /// `dc` between the plant coordinate and `xc` (velocity sensing; the
    /// classical tuned mass damper).
    Relative,
}

/// A one-DOF virtual absorber.
#[derive(Copy, Clone, Debug, PartialEq, Serialize)]
pub struct Absorber {
    pub mc: f64,
    pub kc: f64,
    pub dc: f64,
    pub topology: Topology,
}

impl Absorber {
    /// Dynamic stiffness `Z(s)` it adds at its attachment (force on the
    /// plant `= −Z(s) x_b`); module docs for the formulas.
    pub fn impedance(&self, s: c64) -> c64 {
        let (m, k, d) = (self.mc, self.kc, self.dc);
        let den = s * s * m + s * d + k;
        match self.topology {
            Topology::Grounded => (s * s * m + s * d) * k / den,
            Topology::Relative => s * s * m * (s * d + k) / den,
        }
    }

    /// The assembled closed loop `(Mt, Dt, Kt)` with the absorber DOF
    /// appended as `Dof::Internal{"absorber"}` and coupled to plant DOF
    /// `at`. Inputs and outputs of the plant are kept (padded with a zero
    /// row/column). For cross-checks against the receptance formula and
    /// for damped-mode analysis of the treated structure.
    pub fn close_loop(&self, plant: &SecondOrderSystem, at: usize) -> Result<SecondOrderSystem> {
        let n = plant.n();
        if at >= n {
            return Err(FrequencyError::Selection {
                what: "attachment DOF".into(),
                index: at,
                available: n,
            });
        }
        let c = n; // absorber DOF
        let mut entries: Vec<(usize, usize)> = Vec::new();
        for a in [&plant.M, &plant.D, &plant.K] {
            entries.extend(sparse::entries(a).map(|(i, j, _)| (i, j)));
        }
        entries.extend([(at, c), (c, at), (c, c), (at, at)]);
        let pattern = Pattern::from_entries(n + 1, entries.into_iter());
        let lift = |a: &sparse::SparseMat, extra: &[(usize, usize, f64)]| {
            pattern.assemble(sparse::entries(a).chain(extra.iter().copied()))
        };
        let (m, k, d) = (self.mc, self.kc, self.dc);
        let M = lift(&plant.M, &[(c, c, m)]);
        let K = lift(
            &plant.K,
            &[(at, at, k), (at, c, -k), (c, at, -k), (c, c, k)],
        );
        let D = match self.topology {
            Topology::Grounded => lift(&plant.D, &[(c, c, d)]),
            Topology::Relative => lift(
                &plant.D,
                &[(at, at, d), (at, c, -d), (c, at, -d), (c, c, d)],
            ),
        };
        let mut dofs = plant.dofs.clone();
        dofs.push(Dof::Internal {
            label: "absorber".into(),
        });
        let pad_rows = |b: &sparse::SparseMat| {
            let t: Vec<_> = sparse::entries(b).collect();
            sparse::from_triplets(n + 1, b.ncols(), &t)
        };
        let pad_cols = |h: &sparse::SparseMat| {
            let t: Vec<_> = sparse::entries(h).collect();
            sparse::from_triplets(h.nrows(), n + 1, &t)
        };
        Ok(SecondOrderSystem {
            dofs,
            M,
            D,
            K,
            B: pad_rows(&plant.B),
            Ha: pad_cols(&plant.Ha),
            Hv: pad_cols(&plant.Hv),
            Hd: pad_cols(&plant.Hd),
            actuators: plant.actuators.clone(),
            sensors: plant.sensors.clone(),
        })
    }
}

/// The four plant receptances the closed-loop formula needs, at `s`:
/// `[H_bb, H_bi, H_ob, H_oi]` (b = attachment, i = excitation, o =
/// response).
pub trait Receptance {
    fn receptances(&self, s: c64) -> [c64; 4];
}

/// An SDOF plant `m x'' + d x' + k x = f`, attachment = excitation =
/// response (`H = 1/(m s² + d s + k)`).
#[derive(Copy, Clone, Debug)]
pub struct Sdof {
    pub m: f64,
    pub k: f64,
    pub d: f64,
}

impl Receptance for Sdof {
    fn receptances(&self, s: c64) -> [c64; 4] {
        let h = (s * s * self.m + s * self.d + self.k).inv();
        [h; 4]
    }
}

/// Receptances of a sparse plant from its damped modal model
/// ([`ModalFrf`], modal superposition with residual correction).
#[derive(Clone, Debug)]
pub struct ModalReceptance {
    model: ModalFrf,
}

impl ModalReceptance {
    /// Attachment DOF `at`, force on DOF `excite`, displacement of DOF
    /// `respond`, from the QEP modes of the plant.
    pub fn new(
        plant: &SecondOrderSystem,
        modes: &QepResult,
        at: usize,
        excite: usize,
        respond: usize,
    ) -> Result<ModalReceptance> {
        let model = ModalFrf::new(
            plant,
            modes,
            &[Input::Dof(at), Input::Dof(excite)],
            &[
                Output::Dof(at, Quantity::Displacement),
                Output::Dof(respond, Quantity::Displacement),
            ],
        )?;
        Ok(ModalReceptance { model })
    }
}

impl Receptance for ModalReceptance {
    fn receptances(&self, s: c64) -> [c64; 4] {
        let h = self.model.eval(s); // [[bb, bi], [ob, oi]]
        [h[0], h[1], h[2], h[3]]
    }
}

/// The attachment, input and output DOFs exist in an `n`-DOF plant.
fn check_dofs(n: usize, [at, excite, respond]: [usize; 3]) -> Result<()> {
    for (what, i) in [
        ("attachment DOF", at),
        ("input DOF", excite),
        ("output DOF", respond),
    ] {
        if i >= n {
            return Err(FrequencyError::Selection {
                what: what.into(),
                index: i,
                available: n,
            });
        }
    }
    Ok(())
}

/// Receptances of a sparse plant from its **undamped** modes
/// `K φ_j = ω_j² M φ_j`, `φ_jᵀ M φ_j = 1` (as `dashpot-modal` returns
/// them), rigid-body modes included:
///
/// $$ H_{xy}(s) = \sum_j \frac{\varphi_j(x)\,\varphi_j(y)}{s^2 + c_j s + \omega_j^2} + R_{xy},
///    \qquad c_j = \varphi_j^\top D \varphi_j, $$
///
/// with the residual (static) correction of the modes not computed,
/// `R = (K − σM)⁻¹ − Σ_j φ_j φ_jᵀ / (ω_j² − σ)` at a real `σ < ω_1²`
/// (one LDLᵀ, two solves), exact at `s² = −σ` for an undamped plant.
///
/// A rigid-body mode (`ω_j² ≈ 0`, clamped at 0) is the term
/// `φφᵀ/(s² + c s)`: finite at every `s = jω ≠ 0`, so free-floating plants
/// are fine here, unlike [`ModalReceptance`], whose damped modal expansion
/// ([`ModalFrf`]) rejects the defective `λ = 0` pair of an undamped
/// rigid-body mode.
///
/// Approximation: the modal damping matrix `ΦᵀDΦ` is taken diagonal
/// (exact for Rayleigh damping `D = αM + βK`; for other damping the
/// coupling terms are neglected) and the residual carries no damping.
/// The CLI measures the resulting error against a direct solve of the
/// assembled closed loop.
#[derive(Clone, Debug)]
pub struct UndampedModalReceptance {
    /// `(ω_j², c_j, [φ_bφ_b, φ_bφ_i, φ_oφ_b, φ_oφ_i])` per mode.
    terms: Vec<(f64, f64, [f64; 4])>,
    residual: [f64; 4],
    /// Shift (rad²/s²) at which the residual correction is exact.
    pub sigma: f64,
}

impl UndampedModalReceptance {
    /// `eigenvalues[j] = ω_j²` and M-normalised `vectors[j]` (length `n`);
    /// attachment `at`, unit force on `excite`, displacement of
    /// `respond`; `sigma` must lie below the lowest eigenvalue of the
    /// plant (e.g. `−ω_lo²` for a band starting at `ω_lo`), so that
    /// `K − σM` is positive definite.
    pub fn new(
        plant: &SecondOrderSystem,
        eigenvalues: &[f64],
        vectors: &[&[f64]],
        sigma: f64,
        [at, excite, respond]: [usize; 3],
    ) -> Result<UndampedModalReceptance> {
        plant.validate_structure()?;
        let n = plant.n();
        check_dofs(n, [at, excite, respond])?;
        if eigenvalues.len() != vectors.len() || vectors.iter().any(|v| v.len() != n) {
            return Err(FrequencyError::Parameter {
                name: "modes".into(),
                reason: format!(
                    "{} eigenvalues, {} vectors, vectors of length {} expected",
                    eigenvalues.len(),
                    vectors.len(),
                    n
                ),
            });
        }
        let lowest = eigenvalues.iter().copied().fold(f64::INFINITY, f64::min);
        if !(sigma.is_finite() && (eigenvalues.is_empty() || sigma < lowest.max(0.0))) {
            return Err(FrequencyError::Parameter {
                name: "sigma".into(),
                reason: format!("{sigma} is not below the lowest eigenvalue {lowest}"),
            });
        }
        let mut dphi = vec![0.0; n];
        let terms: Vec<(f64, f64, [f64; 4])> = eigenvalues
            .iter()
            .zip(vectors)
            .map(|(&lam, phi)| {
                dphi.iter_mut().for_each(|v| *v = 0.0);
                for (i, j, v) in sparse::entries(&plant.D) {
                    dphi[i] += v * phi[j];
                }
                let c: f64 = phi.iter().zip(&dphi).map(|(a, b)| a * b).sum();
                let (b, i, o) = (phi[at], phi[excite], phi[respond]);
                (lam.max(0.0), c.max(0.0), [b * b, b * i, o * b, o * i])
            })
            .collect();
        // R = (K − σM)⁻¹ [e_b e_i] at rows b, o, minus the kept modes' share
        let a = crate::pencil::Pencil::new(plant).combine(-sigma, 0.0, 1.0);
        let sym = SymbolicFactor::analyze(&a)?;
        let mut f = SymmetricFactor::ldlt(&sym, &a)?;
        let mut x = faer::Mat::<f64>::zeros(n, 2);
        x[(at, 0)] = 1.0;
        x[(excite, 1)] = 1.0;
        f.solve_in_place(x.as_mut());
        let mut residual = [x[(at, 0)], x[(at, 1)], x[(respond, 0)], x[(respond, 1)]];
        for (w2, _, p) in &terms {
            for (r, pk) in residual.iter_mut().zip(p) {
                *r -= pk / (w2 - sigma);
            }
        }
        Ok(UndampedModalReceptance {
            terms,
            residual,
            sigma,
        })
    }
}

impl Receptance for UndampedModalReceptance {
    fn receptances(&self, s: c64) -> [c64; 4] {
        let mut h = self.residual.map(|r| c64::new(r, 0.0));
        for (w2, c, p) in &self.terms {
            let inv = (s * s + s * *c + *w2).inv();
            for (hk, pk) in h.iter_mut().zip(p) {
                *hk += inv * *pk;
            }
        }
        h
    }
}

/// Exact receptances of a small plant (`M` positive definite), by the
/// classical Hessenberg method: the first-order form
/// `z' = A z + u f`, `z = [x; x']`,
/// `A = [[0, I], [−M⁻¹K, −M⁻¹D]]`, is reduced once to
/// `A = Q Hs Qᵀ` (`Hs` upper Hessenberg), and each
/// `H_xy(s) = c_xᵀ Q (sI − Hs)⁻¹ Qᵀ u_y` costs one `O(n²)` Hessenberg
/// elimination. No eigen-decomposition: defective eigenvalues (undamped
/// rigid-body modes) are no problem. Dense `2n × 2n`: for models of a
/// few tens of DOF only (the constructor refuses `n > max_dof`).
#[derive(Clone, Debug)]
pub struct DenseReceptance {
    hs: nalgebra::DMatrix<f64>,
    /// `Qᵀ u` for the forces on `at` and `excite`.
    u: [nalgebra::DVector<f64>; 2],
    /// `Qᵀ c` for the displacements of `at` and `respond`.
    c: [nalgebra::DVector<f64>; 2],
    scratch: std::cell::RefCell<Vec<c64>>,
}

impl DenseReceptance {
    /// Attachment `at`, unit force on `excite`, displacement of `respond`.
    pub fn new(
        plant: &SecondOrderSystem,
        [at, excite, respond]: [usize; 3],
        max_dof: usize,
    ) -> Result<DenseReceptance> {
        plant.validate_structure()?;
        let n = plant.n();
        check_dofs(n, [at, excite, respond])?;
        let [d, k] = [&plant.D, &plant.K].map(|a| dense(a, max_dof));
        let chol = mass_cholesky(plant, max_dof)?;
        let (mk, md) = (chol.solve(&k?), chol.solve(&d?));
        let nn = 2 * n;
        let a = nalgebra::DMatrix::from_fn(nn, nn, |i, j| match (i < n, j < n) {
            (true, true) => 0.0,
            (true, false) => f64::from(u8::from(j - n == i)),
            (false, true) => -mk[(i - n, j)],
            (false, false) => -md[(i - n, j - n)],
        });
        let (q, hs) = nalgebra::linalg::Hessenberg::new(a).unpack();
        let unit = |i: usize| {
            let mut e = nalgebra::DVector::zeros(n);
            e[i] = 1.0;
            e
        };
        let force = |i: usize| {
            let mi = chol.solve(&unit(i));
            let mut z = nalgebra::DVector::zeros(nn);
            z.rows_mut(n, n).copy_from(&mi);
            q.tr_mul(&z)
        };
        let disp = |i: usize| q.row(i).transpose();
        Ok(DenseReceptance {
            u: [force(at), force(excite)],
            c: [disp(at), disp(respond)],
            scratch: std::cell::RefCell::new(vec![c64::new(0.0, 0.0); nn * (nn + 2)]),
            hs,
        })
    }
}

impl Receptance for DenseReceptance {
    fn receptances(&self, s: c64) -> [c64; 4] {
        let nn = self.hs.nrows();
        let w = nn + 2; // row-major rows: [sI − Hs | u_b u_i]
        let mut buf = self.scratch.borrow_mut();
        let a = &mut buf[..];
        for i in 0..nn {
            for j in 0..nn {
                // Hs below its subdiagonal is rounding from the reduction
                let h = if j + 1 >= i { self.hs[(i, j)] } else { 0.0 };
                a[i * w + j] = if i == j { s - h } else { c64::new(-h, 0.0) };
            }
            a[i * w + nn] = c64::new(self.u[0][i], 0.0);
            a[i * w + nn + 1] = c64::new(self.u[1][i], 0.0);
        }
        // Gaussian elimination of an upper Hessenberg matrix: one
        // subdiagonal entry per column, adjacent-row partial pivoting
        for k in 0..nn.saturating_sub(1) {
            if a[(k + 1) * w + k].norm() > a[k * w + k].norm() {
                for j in k..w {
                    a.swap(k * w + j, (k + 1) * w + j);
                }
            }
            let l = a[(k + 1) * w + k] / a[k * w + k];
            if l != c64::new(0.0, 0.0) {
                for j in k + 1..w {
                    let t = a[k * w + j];
                    a[(k + 1) * w + j] -= l * t;
                }
            }
        }
        // back substitution, two right-hand sides (columns nn, nn + 1)
        for r in [nn, nn + 1] {
            for i in (0..nn).rev() {
                let mut v = a[i * w + r];
                for j in i + 1..nn {
                    v -= a[i * w + j] * a[j * w + r];
                }
                a[i * w + r] = v / a[i * w + i];
            }
        }
        let dot = |c: &nalgebra::DVector<f64>, r: usize| -> c64 {
            (0..nn).map(|i| a[i * w + r] * c[i]).sum()
        };
        [
            dot(&self.c[0], nn),
            dot(&self.c[0], nn + 1),
            dot(&self.c[1], nn),
            dot(&self.c[1], nn + 1),
        ]
    }
}

/// A small sparse matrix as a dense nalgebra matrix (refused above
/// `max_dof`).
fn dense(a: &sparse::SparseMat, max_dof: usize) -> Result<nalgebra::DMatrix<f64>> {
    let d = sparse::to_dense(a, max_dof)?;
    Ok(nalgebra::DMatrix::from_fn(d.nrows(), d.ncols(), |i, j| {
        d[(i, j)]
    }))
}

/// `M = L Lᵀ` of a small plant, or an error naming the massless DOFs'
/// problem.
fn mass_cholesky(
    plant: &SecondOrderSystem,
    max_dof: usize,
) -> Result<nalgebra::Cholesky<f64, nalgebra::Dyn>> {
    dense(&plant.M, max_dof)?
        .cholesky()
        .ok_or_else(|| FrequencyError::Parameter {
            name: "M".into(),
            reason: "the mass matrix is not positive definite (massless DOFs): \
                     the dense path needs M > 0"
                .into(),
        })
}

/// All undamped modes `K φ = ω² M φ` of a small plant (`M > 0`, at most
/// `max_dof` DOF), by Cholesky `M = L Lᵀ` and the symmetric eigenproblem
/// of `L⁻¹ K L⁻ᵀ`: eigenvalues ascending and M-normalised vectors
/// `φ = L⁻ᵀ q`. Rigid-body eigenvalues come out at rounding level
/// (`|λ| ≲ ε λ_max`).
pub fn dense_undamped_modes(
    plant: &SecondOrderSystem,
    max_dof: usize,
) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    let chol = mass_cholesky(plant, max_dof)?;
    let l = chol.l();
    let k = dense(&plant.K, max_dof)?;
    // C = L⁻¹ K L⁻ᵀ
    let x = l.solve_lower_triangular(&k).expect("L is nonsingular");
    let c = l
        .solve_lower_triangular(&x.transpose())
        .expect("L is nonsingular");
    let c = (&c + c.transpose()) * 0.5;
    let eig = nalgebra::SymmetricEigen::new(c);
    let phi = l
        .transpose()
        .solve_upper_triangular(&eig.eigenvectors)
        .expect("L is nonsingular");
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    Ok((
        order.iter().map(|&j| eig.eigenvalues[j]).collect(),
        order
            .iter()
            .map(|&j| phi.column(j).iter().copied().collect())
            .collect(),
    ))
}

/// Den Hartog's optimum of a relative-dashpot absorber of mass ratio
/// `μ = mc/m` on an undamped SDOF primary `(m, k)`, `ω_p = sqrt(k/m)`
/// (fixed-point theory).
#[derive(Copy, Clone, Debug, PartialEq, Serialize)]
pub struct DenHartog {
    pub mass_ratio: f64,
    /// `f = ω_a/ω_p = 1/(1+μ)`, `ω_a = sqrt(kc/mc)`.
    pub frequency_ratio: f64,
    /// `ζ = dc/(2 mc ω_p) = sqrt(3μ/(8(1+μ)³))`.
    pub damping_ratio: f64,
    /// `|X| k / F = sqrt(1 + 2/μ)` at the two equal fixed points.
    pub peak_ratio: f64,
}

impl DenHartog {
    pub fn new(mu: f64) -> DenHartog {
        DenHartog {
            mass_ratio: mu,
            frequency_ratio: 1.0 / (1.0 + mu),
            damping_ratio: (3.0 * mu / (8.0 * (1.0 + mu).powi(3))).sqrt(),
            peak_ratio: (1.0 + 2.0 / mu).sqrt(),
        }
    }

    /// The absorber of mass `mc` on a primary of frequency `omega_p`:
    /// `kc = mc (f ω_p)²`, `dc = 2 ζ mc ω_p`.
    pub fn absorber(&self, mc: f64, omega_p: f64, topology: Topology) -> Absorber {
        Absorber {
            mc,
            kc: mc * (self.frequency_ratio * omega_p).powi(2),
            dc: 2.0 * self.damping_ratio * mc * omega_p,
            topology,
        }
    }
}

/// `|H^cl_oi(jω)|` with the absorber attached (module docs).
pub fn closed_loop_magnitude(plant: &dyn Receptance, absorber: &Absorber, omega: f64) -> f64 {
    let s = c64::new(0.0, omega);
    let [bb, bi, ob, oi] = plant.receptances(s);
    let z = absorber.impedance(s);
    (oi - ob * z * bi / (c64::new(1.0, 0.0) + z * bb)).norm()
}

/// Parameters of [`tune`].
#[derive(Clone, Debug)]
pub struct TuneParams {
    /// Absorber mass budget `mc`.
    pub mass: f64,
    /// Band `(ω_lo, ω_hi)` (rad/s) over which the peak is minimised.
    pub band: (f64, f64),
    pub topology: Topology,
    /// Points of the log grid on which peaks are located before
    /// golden-section refinement.
    pub grid: usize,
    /// Start `(kc, dc)`; `None`: Den Hartog's values for the effective
    /// mass and frequency of the dominant peak in the band.
    pub initial: Option<(f64, f64)>,
    /// Nelder–Mead budget (objective evaluations).
    pub max_evaluations: usize,
    /// Stop when the simplex spans less than this in `ln kc`, `ln dc`.
    pub tol: f64,
}

impl Default for TuneParams {
    fn default() -> Self {
        TuneParams {
            mass: 0.05,
            band: (0.1, 10.0),
            topology: Topology::Relative,
            grid: 800,
            initial: None,
            max_evaluations: 2000,
            tol: 1e-9,
        }
    }
}

/// The tuned absorber and its performance.
#[derive(Clone, Debug, Serialize)]
pub struct TuneResult {
    pub absorber: Absorber,
    /// `max_band |H^cl|` of the tuned design.
    pub peak: f64,
    /// Where that peak is (rad/s).
    pub peak_omega: f64,
    /// `max_band |H|` without absorber.
    pub untreated_peak: f64,
    /// The start design and its peak.
    pub initial: Absorber,
    pub initial_peak: f64,
    pub evaluations: usize,
    /// True if the simplex shrank below `tol` within the budget.
    pub converged: bool,
}

/// `max_{ω∈band} f(ω)` and its location: log grid, then golden-section
/// search in the bracket of every grid local maximum. A NaN value counts
/// as `+∞`: a response that is not a number (the absorber's products
/// under- or overflowing) is the worst case, never skipped, so a
/// minimiser of the peak cannot mistake an undefined design for a good one.
pub fn band_peak(f: &dyn Fn(f64) -> f64, band: (f64, f64), grid: usize) -> (f64, f64) {
    let f = &|w: f64| {
        let v = f(w);
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    };
    let (lo, hi) = band;
    let g = grid.max(3);
    let w: Vec<f64> = (0..g)
        .map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (g - 1) as f64).exp())
        .collect();
    let v: Vec<f64> = w.iter().map(|&x| f(x)).collect();
    let mut best = (f64::NEG_INFINITY, lo);
    for i in 0..g {
        let left = if i > 0 { v[i - 1] } else { f64::NEG_INFINITY };
        let right = if i + 1 < g {
            v[i + 1]
        } else {
            f64::NEG_INFINITY
        };
        if v[i] >= left && v[i] >= right {
            let (a, b) = (w[i.saturating_sub(1)], w[(i + 1).min(g - 1)]);
            let (x, fx) = golden_max(f, a, b, w[i], v[i]);
            if fx > best.0 {
                best = (fx, x);
            }
        }
    }
    best
}

/// Golden-section maximisation on `[a, b]` (in ln ω), keeping the best
/// point seen (the grid point `x0` included).
fn golden_max(f: &dyn Fn(f64) -> f64, a: f64, b: f64, x0: f64, f0: f64) -> (f64, f64) {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (a.ln(), b.ln());
    let mut best = (x0, f0);
    let mut c = b - r * (b - a);
    let mut d = a + r * (b - a);
    let (mut fc, mut fd) = (f(c.exp()), f(d.exp()));
    for _ in 0..80 {
        if (b - a).abs() < 1e-13 * (1.0 + a.abs()) {
            break;
        }
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - r * (b - a);
            fc = f(c.exp());
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + r * (b - a);
            fd = f(d.exp());
        }
    }
    for (x, fx) in [(c, fc), (d, fd)] {
        if fx > best.1 {
            best = (x.exp(), fx);
        }
    }
    best
}

/// Den Hartog's start: `μ = mc/m_eff`, `f = 1/(1+μ)`,
/// `ζ = sqrt(3μ/(8(1+μ)³))`, `kc = mc (f ω_p)²`, `dc = 2ζ mc ω_p`, with
/// `ω_p` the dominant peak of `|H_bb|` in the band and `m_eff` from
/// `Re(1/H_bb(ω_p/2)) ≈ m_eff (ω_p² − ω_p²/4)`.
pub fn den_hartog_start(
    plant: &dyn Receptance,
    mass: f64,
    band: (f64, f64),
    grid: usize,
) -> (f64, f64) {
    let hbb = |w: f64| plant.receptances(c64::new(0.0, w))[0].norm();
    let (_, wp) = band_peak(&hbb, band, grid);
    let w1 = 0.5 * wp;
    let inv = plant.receptances(c64::new(0.0, w1))[0].inv().re;
    let m_eff = (inv / (wp * wp - w1 * w1)).abs().max(f64::MIN_POSITIVE);
    let a = DenHartog::new(mass / m_eff).absorber(mass, wp, Topology::Relative);
    (a.kc, a.dc)
}

/// Tunes `(kc, dc)` of an absorber of mass `params.mass` to minimise the
/// peak closed-loop receptance over the band (module docs).
pub fn tune(plant: &dyn Receptance, params: &TuneParams) -> Result<TuneResult> {
    let (lo, hi) = params.band;
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Err(FrequencyError::Parameter {
            name: "band".into(),
            reason: format!("({lo}, {hi}) is not 0 < lo < hi"),
        });
    }
    if !(params.mass > 0.0 && params.mass.is_finite()) {
        return Err(FrequencyError::Parameter {
            name: "mass".into(),
            reason: format!("{} is not a positive mass", params.mass),
        });
    }
    let (k0, d0) = params
        .initial
        .unwrap_or_else(|| den_hartog_start(plant, params.mass, params.band, params.grid));
    let make = |x: &[f64; 2]| Absorber {
        mc: params.mass,
        kc: x[0].exp(),
        dc: x[1].exp(),
        topology: params.topology,
    };
    let peak_of = |a: &Absorber| {
        band_peak(
            &|w| closed_loop_magnitude(plant, a, w),
            params.band,
            params.grid,
        )
    };
    let mut evals = 0usize;
    let mut objective = |x: &[f64; 2]| {
        evals += 1;
        peak_of(&make(x)).0
    };
    let x0 = [k0.ln(), d0.ln()];
    let (xbest, _fbest, converged) =
        nelder_mead(&mut objective, x0, 0.1, params.tol, params.max_evaluations);
    let absorber = make(&xbest);
    let (peak, peak_omega) = peak_of(&absorber);
    if !peak.is_finite() {
        return Err(FrequencyError::Parameter {
            name: "mass".into(),
            reason: format!(
                "mc = {:e} kg: the closed-loop receptance of every design tried is not finite \
                 (best kc = {:e} N/m, dc = {:e} N s/m; the absorber's products under- or \
                 overflow in double precision); give a mass nearer the structure's",
                absorber.mc, absorber.kc, absorber.dc
            ),
        });
    }
    let initial = make(&x0);
    let (initial_peak, _) = peak_of(&initial);
    let untreated = band_peak(
        &|w| plant.receptances(c64::new(0.0, w))[3].norm(),
        params.band,
        params.grid,
    )
    .0;
    Ok(TuneResult {
        absorber,
        peak,
        peak_omega,
        untreated_peak: untreated,
        initial,
        initial_peak,
        evaluations: evals,
        converged,
    })
}

/// Nelder–Mead minimisation in two variables (standard coefficients).
/// Returns the best point, its value and whether the simplex converged.
fn nelder_mead(
    f: &mut dyn FnMut(&[f64; 2]) -> f64,
    x0: [f64; 2],
    step: f64,
    tol: f64,
    budget: usize,
) -> ([f64; 2], f64, bool) {
    let mut s = [x0, [x0[0] + step, x0[1]], [x0[0], x0[1] + step]];
    let mut v = [f(&s[0]), f(&s[1]), f(&s[2])];
    let mut used = 3;
    let lerp =
        |a: &[f64; 2], b: &[f64; 2], t: f64| [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
    loop {
        let mut idx = [0, 1, 2];
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        s = [s[idx[0]], s[idx[1]], s[idx[2]]];
        v = [v[idx[0]], v[idx[1]], v[idx[2]]];
        let size = (1..3)
            .map(|i| (s[i][0] - s[0][0]).abs().max((s[i][1] - s[0][1]).abs()))
            .fold(0.0, f64::max);
        if size < tol {
            return (s[0], v[0], true);
        }
        if used >= budget {
            return (s[0], v[0], false);
        }
        let c = lerp(&s[0], &s[1], 0.5);
        let xr = lerp(&c, &s[2], -1.0);
        let fr = f(&xr);
        used += 1;
        if fr < v[0] {
            let xe = lerp(&c, &s[2], -2.0);
            let fe = f(&xe);
            used += 1;
            if fe < fr {
                s[2] = xe;
                v[2] = fe;
            } else {
                s[2] = xr;
                v[2] = fr;
            }
        } else if fr < v[1] {
            s[2] = xr;
            v[2] = fr;
        } else {
            let (xc, fc) = if fr < v[2] {
                let x = lerp(&c, &xr, 0.5);
                (x, f(&x))
            } else {
                let x = lerp(&c, &s[2], 0.5);
                (x, f(&x))
            };
            used += 1;
            if fc < v[2].min(fr) {
                s[2] = xc;
                v[2] = fc;
            } else {
                for i in 1..3 {
                    s[i] = lerp(&s[0], &s[i], 0.5);
                    v[i] = f(&s[i]);
                    used += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::band_peak;

    #[test]
    fn a_nan_in_the_band_is_the_worst_peak_not_a_skipped_one() {
        // a resonance-like bump of height 2 at ω = 1, and NaN above ω = 3
        let bump = |w: f64| 2.0 / (1.0 + 10.0 * (w - 1.0).powi(2));
        let (peak, at) = band_peak(&bump, (0.1, 2.0), 200);
        assert!(
            (peak - 2.0).abs() < 1e-12 && (at - 1.0).abs() < 1e-6,
            "{peak} at {at}"
        );
        let nan_above = |w: f64| if w > 3.0 { f64::NAN } else { bump(w) };
        assert_eq!(band_peak(&nan_above, (0.1, 10.0), 200).0, f64::INFINITY);
        // all NaN: was -inf, the "best" value a minimiser could find
        assert_eq!(band_peak(&|_| f64::NAN, (0.1, 10.0), 200).0, f64::INFINITY);
    }
}
