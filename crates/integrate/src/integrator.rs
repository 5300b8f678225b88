//! The time integrator: any [`SecondOrderSystem`] (plant or assembled
//! closed loop), a block of load cases, one factorization per step size,
//! an energy audit every step.
//!
//! Per step (acceleration form, coefficients of [`crate::scheme`]):
//!
//! $$ S a_{n+1} = f_{n+1-\alpha_f} - \alpha_m M a_n
//!    - D\big[v_n + (1-\alpha_f) h (1-\gamma) a_n\big]
//!    - K\big[x_n + (1-\alpha_f) h v_n + (1-\alpha_f) h^2 (\tfrac12-\beta) a_n\big], $$
//!
//! then the Newmark updates of `x` and `v`. The right-hand side is one
//! fused pass over the sparse pattern for all load cases
//! (the crate's `kernel` module); the solve is one block solve against the LDLᵀ of
//! `S`; the updates are one elementwise pass. Nothing is allocated inside
//! [`Integrator::step`].
//!
//! **Energy audit.** With `v̄ = ⟨v⟩ = (v_n + v_{n+1})/2`,
//! `f̄ = ⟨f⟩ = (f_n + f_{n+1})/2` and `Δz = z_{n+1} − z_n`, the audit
//! accumulates `W_d += h v̄ᵀ D v̄` (physical dissipation, mid-step rule),
//! `W_in += h v̄ᵀ f̄` (input work) and the algorithmic (numerical)
//! dissipation `W_num`, and reports `T = ½ vᵀ M v`, `U = ½ xᵀ K x` and
//! the balance error `T + U + W_d + W_num − W_in − (T_0 + U_0)`, which is
//! zero to round-off for every scheme.
//!
//! Derivation. For symmetric `M, K`, exactly, `ΔT = v̄ᵀ M Δv` and
//! `ΔU = ⟨x⟩ᵀ K Δx`; the Newmark relations give
//! `Δv = h⟨a⟩ + h(γ−½)Δa` and `Δx = h v̄ + h²(β−γ/2)Δa`. The scheme's
//! equation `M a_{n+1−α_m} + D v_{n+1−α_f} + K x_{n+1−α_f} = f_{n+1−α_f}`
//! with `z_{n+1−α} = ⟨z⟩ + (½−α)Δz` is the mean equation plus a defect,
//!
//! $$ M\langle a\rangle + D\langle v\rangle + K\langle x\rangle - \langle f\rangle
//!    = -\big[(\tfrac12-\alpha_m) M\Delta a + (\tfrac12-\alpha_f)(D\Delta v + K\Delta x - \Delta f)\big], $$
//!
//! and multiplying by `h v̄` gives `ΔT + ΔU + h v̄ᵀ D v̄ − h v̄ᵀ f̄ + ΔW_num = 0` with
//!
//! $$ \Delta W_{num} = h\,\bar v^T\big[(1-\alpha_m-\gamma) M\Delta a + (\tfrac12-\alpha_f)(K\Delta x + D\Delta v - \Delta f)\big]
//!    - h^2(\beta-\tfrac\gamma2)\,\langle x\rangle^T K \Delta a . $$
//!
//! (The explicit scheme takes the damping force at the predicted velocity
//! `v_{n+1} − (h/2) a_{n+1}`, which adds `−(h²/2) v̄ᵀ D a_{n+1}`.) For
//! Newmark's average acceleration (`α_m = α_f = 0`, `β = ¼`, `γ = ½`) the
//! second term vanishes and the first is `−(h/2) v̄ᵀ (r_{n+1} − r_n)` with
//! `r = f − M a − D v − K x` the pointwise residual, which the scheme
//! makes zero at every step: `W_num = 0` and the audit skips that pass
//! (except on the first step of a singular-mass start, where `r_0 ≠ 0`).
//! `W_num` is therefore computed from the increments, not as the remainder
//! of the balance: the balance closing to round-off checks that every step
//! satisfied the α-weighted equation with the scheme's coefficients.
use std::time::Instant;

use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::{sparse, SecondOrderSystem, SparseMat};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{IntegrateError, Result};
use crate::explicit;
use crate::kernel::{FusedOperator, NumericalCoeffs, CHUNK};
use crate::load::{CompiledCase, LoadCase};
use crate::scheme::{Coefficients, Scheme};

/// Below this many DOFs the factor solves run sequentially.
pub const SEQUENTIAL_BELOW: usize = 4096;

/// Integrator options.
#[derive(Clone, Debug)]
pub struct Params {
    pub scheme: Scheme,
    /// Step size `h` (s).
    pub dt: f64,
    /// Audit the energy every step (one extra fused pass per step).
    pub energy_audit: bool,
    /// Use rayon for the mat-vecs, updates and the factorization.
    pub parallel: bool,
    /// Named parts of `D` whose dissipation is reported separately (e.g.
    /// the controller dashpots of a closed loop); the rest of `D` is the
    /// remainder `dissipated − Σ parts`.
    pub damping_parts: Vec<DampingPart>,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            scheme: Scheme::AverageAcceleration,
            dt: 1e-3,
            energy_audit: true,
            parallel: true,
            damping_parts: Vec::new(),
        }
    }
}

/// A named symmetric part `D_i` of the damping matrix (`n × n`).
#[derive(Clone, Debug)]
pub struct DampingPart {
    pub name: String,
    pub matrix: SparseMat,
}

/// The energy account of one load case at the current time.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Energy {
    /// `½ vᵀ M v`.
    pub kinetic: f64,
    /// `½ xᵀ K x`.
    pub strain: f64,
    /// `∫ vᵀ D v dt` (mid-step rule).
    pub dissipated: f64,
    /// `∫ vᵀ D_i v dt` for each [`DampingPart`], in order.
    pub dissipated_parts: Vec<f64>,
    /// The scheme's algorithmic (numerical) dissipation `W_num` (see the
    /// module docs); zero for average acceleration, positive on the whole
    /// for HHT-α and generalised-α in undamped motion (it may oscillate
    /// step by step). With physical damping it also holds the difference
    /// between the scheme's `D v_{n+1−α_f}` and the mid-step rule of
    /// `dissipated`, which has no fixed sign (small: 1e-4 of the initial
    /// energy in the strongly damped closed-loop test).
    pub numerical: f64,
    /// `∫ vᵀ f dt` (mid-step rule), forces and actuator commands.
    pub input: f64,
    /// `T_0 + U_0`.
    pub initial: f64,
    /// `T + U + W_d + W_num − W_in − (T_0 + U_0)`.
    pub balance_error: f64,
}

impl Energy {
    /// `T + U`.
    pub fn mechanical(&self) -> f64 {
        self.kinetic + self.strain
    }
}

/// What the set-up cost and chose.
#[derive(Clone, Debug, Serialize)]
pub struct SetupInfo {
    pub n: usize,
    pub cases: usize,
    pub scheme: &'static str,
    pub dt: f64,
    /// Stored entries of the union pattern of M, D, K.
    pub nnz: usize,
    /// Stored entries of L (0 for the explicit scheme).
    pub nnz_l: usize,
    /// Seconds spent in symbolic + numeric factorization.
    pub factor_seconds: f64,
    /// Explicit scheme: the critical step `2/ω_max` and `ω_max`.
    pub dt_crit: Option<f64>,
    pub omega_max: Option<f64>,
    /// True if the initial acceleration used `S` because `M` is singular.
    pub singular_mass_start: bool,
}

/// `(row, col, value)` entries of a damping part.
type Triplets = Vec<(usize, usize, f64)>;
/// One chunk of `((x, v), a), (rhs, v̄)` in the update pass.
type UpdateChunk<'a> = (
    ((&'a mut [f64], &'a mut [f64]), &'a mut [f64]),
    (&'a [f64], &'a mut [f64]),
);

enum Solver {
    Factor(Box<SymmetricFactor>),
    Lumped(Vec<f64>),
}

/// A read-only view of an integrator state, used by the output writers.
pub trait State {
    fn time(&self) -> f64;
    fn step_index(&self) -> usize;
    fn cases(&self) -> usize;
    fn n(&self) -> usize;
    fn x(&self, case: usize) -> &[f64];
    fn v(&self, case: usize) -> &[f64];
    fn a(&self, case: usize) -> &[f64];
    fn energy(&self, case: usize) -> &Energy;
    fn case_name(&self, case: usize) -> &str;
    /// The actuator forces `u` applied over the next step, when the state
    /// holds them as samples (the digital-controller form); `None` when
    /// `u` is a linear function of the state (the assembled closed loop).
    fn actuator_forces(&self, _case: usize) -> Option<&[f64]> {
        None
    }
    /// The controller states `x_c`, when the controller is integrated as
    /// its own system (the digital-controller form).
    fn controller_states(&self, _case: usize) -> Option<&[f64]> {
        None
    }
}

/// The time integrator (see the module docs).
pub struct Integrator {
    coeffs: Coefficients,
    h: f64,
    energy_audit: bool,
    parallel: bool,
    n: usize,
    k: usize,
    step: usize,
    time: f64,
    op: FusedOperator,
    solver: Solver,
    x: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    rhs: Vec<f64>,
    vbar: Vec<f64>,
    compiled: Vec<CompiledCase>,
    names: Vec<String>,
    external: Vec<Vec<(usize, f64)>>,
    parts: Vec<(String, Triplets)>,
    energy: Vec<Energy>,
    qf: Vec<[f64; 3]>,
    partials: Vec<f64>,
    /// Algorithmic-dissipation pass: its coefficients (None for average
    /// acceleration, where `W_num = 0`), `a_n` kept for `Δa`, scratch.
    numerical: Option<NumericalCoeffs>,
    /// The scheme's coefficients of that pass (also for average
    /// acceleration, which needs it once a held force changes).
    num_coeffs: NumericalCoeffs,
    /// A held force was set ([`Integrator::set_external`]): the
    /// numerical pass stays on (see there).
    held: bool,
    a_old: Vec<f64>,
    num_partials: Vec<f64>,
    num_out: Vec<f64>,
    info: SetupInfo,
}

impl Integrator {
    /// Sets up the integrator: checks the system and the loads, factorises
    /// `S` once (or checks the explicit stability limit), and computes the
    /// consistent initial acceleration `M a_0 = f(0) − D v_0 − K x_0`.
    pub fn new(sys: &SecondOrderSystem, params: &Params, cases: &[LoadCase]) -> Result<Integrator> {
        sys.validate_structure()?;
        let n = sys.n();
        let h = params.dt;
        if !(h > 0.0 && h.is_finite()) {
            return Err(IntegrateError::Parameter {
                name: "dt",
                value: h,
                reason: "the step size must be positive".into(),
            });
        }
        let default_case = [LoadCase::named("case0")];
        let cases = if cases.is_empty() {
            &default_case[..]
        } else {
            cases
        };
        let k = cases.len();
        let coeffs = params.scheme.coefficients()?;
        let compiled = cases
            .iter()
            .enumerate()
            .map(|(i, c)| CompiledCase::compile(c, i, n, &sys.B))
            .collect::<Result<Vec<_>>>()?;
        let op = FusedOperator::new(&sys.M, &sys.D, &sys.K);
        let t0 = Instant::now();
        let mut info = SetupInfo {
            n,
            cases: k,
            scheme: params.scheme.name(),
            dt: h,
            nnz: op.nnz(),
            nnz_l: 0,
            factor_seconds: 0.0,
            dt_crit: None,
            omega_max: None,
            singular_mass_start: false,
        };
        let mut parts = Vec::new();
        for p in &params.damping_parts {
            if p.matrix.nrows() != n || p.matrix.ncols() != n {
                return Err(IntegrateError::Length {
                    what: format!("damping part {}", p.name),
                    len: p.matrix.nrows(),
                    expected: n,
                });
            }
            parts.push((
                p.name.clone(),
                sparse::entries(&p.matrix).collect::<Vec<_>>(),
            ));
        }
        let (alpha_m, alpha_f, beta, gamma) =
            (coeffs.alpha_m, coeffs.alpha_f, coeffs.beta, coeffs.gamma);
        let mut mass_factor = None;
        let solver = if params.scheme.is_explicit() {
            let (omega, dt_crit) = explicit::check_stability(sys, &op, h)?;
            info.dt_crit = Some(dt_crit);
            info.omega_max = Some(omega);
            Solver::Lumped(op.mass_diagonal().iter().map(|m| 1.0 / m).collect())
        } else {
            let s = op.combine(
                1.0 - alpha_m,
                (1.0 - alpha_f) * gamma * h,
                (1.0 - alpha_f) * beta * h * h,
            );
            let sym = SymbolicFactor::analyze_supernodal(&s)?;
            let mut f = SymmetricFactor::ldlt(&sym, &s)?;
            // small systems: rayon's fork-join costs more than the solve
            if !params.parallel || n < SEQUENTIAL_BELOW {
                f = f.sequential();
            }
            info.nnz_l = sym.nnz_l();
            // the mass factor for a_0 reuses the symbolic analysis
            let m = op.combine(1.0, 0.0, 0.0);
            mass_factor = match SymmetricFactor::ldlt(&sym, &m) {
                Ok(mf) if mf.inertia(1e-13).zero == 0 && mf.inertia(1e-13).negative == 0 => {
                    Some(mf)
                }
                _ => None,
            };
            Solver::Factor(Box::new(f))
        };
        info.factor_seconds = t0.elapsed().as_secs_f64();
        let nk = n * k;
        let mut x = vec![0.0; nk];
        let mut v = vec![0.0; nk];
        for (c, case) in cases.iter().enumerate() {
            if let Some(x0) = &case.x0 {
                x[c * n..(c + 1) * n].copy_from_slice(x0);
            }
            if let Some(v0) = &case.v0 {
                v[c * n..(c + 1) * n].copy_from_slice(v0);
            }
        }
        let nchunks = n.div_ceil(CHUNK).max(1);
        let trapezoidal = alpha_m == 0.0 && alpha_f == 0.0 && beta == 0.25 && gamma == 0.5;
        let num_coeffs = NumericalCoeffs {
            h,
            c_m: 1.0 - alpha_m - gamma,
            c_f: 0.5 - alpha_f,
            b2: beta - 0.5 * gamma,
            one_minus_gamma: 1.0 - gamma,
            cd: if params.scheme.is_explicit() {
                1.0
            } else {
                0.0
            },
        };
        let needs_num = params.energy_audit && (!trapezoidal || mass_factor.is_none());
        let mut me = Integrator {
            coeffs,
            h,
            energy_audit: params.energy_audit,
            parallel: params.parallel,
            n,
            k,
            step: 0,
            time: 0.0,
            op,
            solver,
            a: vec![0.0; nk],
            rhs: vec![0.0; nk],
            vbar: v.clone(),
            x,
            v,
            compiled,
            names: cases.iter().map(|c| c.name.clone()).collect(),
            external: vec![Vec::new(); k],
            energy: vec![
                Energy {
                    dissipated_parts: vec![0.0; parts.len()],
                    ..Default::default()
                };
                k
            ],
            parts,
            qf: vec![[0.0; 3]; k],
            partials: vec![0.0; 3 * k * nchunks],
            numerical: (params.energy_audit && !trapezoidal).then_some(num_coeffs),
            num_coeffs,
            held: false,
            a_old: if needs_num { vec![0.0; nk] } else { Vec::new() },
            num_partials: if needs_num {
                vec![0.0; k * nchunks]
            } else {
                Vec::new()
            },
            num_out: vec![0.0; k],
            info,
        };
        me.initial_acceleration(mass_factor)?;
        if me.numerical.is_none() && needs_num {
            // average acceleration from a singular-mass start: r_0 ≠ 0,
            // the first step has W_num = (h/2) v̄ᵀ r_0 (cleared after it)
            me.numerical = Some(num_coeffs);
        }
        me.audit_quadratic();
        for e in &mut me.energy {
            e.initial = e.kinetic + e.strain;
        }
        Ok(me)
    }

    fn initial_acceleration(&mut self, mass_factor: Option<SymmetricFactor>) -> Result<()> {
        let (n, k) = (self.n, self.k);
        self.op.step_residual(
            &self.x,
            &self.v,
            &self.a,
            [0.0; 4],
            k,
            &mut self.rhs,
            self.parallel,
        );
        for c in 0..k {
            self.compiled[c].add_force(0.0, 1.0, &mut self.rhs[c * n..(c + 1) * n]);
        }
        match (&mut self.solver, mass_factor) {
            (Solver::Lumped(inv), _) => {
                for (i, r) in self.rhs.iter_mut().enumerate() {
                    *r *= inv[i % n];
                }
            }
            (Solver::Factor(_), Some(mut mf)) => {
                if !self.parallel || n < SEQUENTIAL_BELOW {
                    mf = mf.sequential();
                }
                mf.solve_block_in_place(&mut self.rhs, k);
            }
            (Solver::Factor(f), None) => {
                // singular M (massless DOFs): the regularised start S a0 = r
                self.info.singular_mass_start = true;
                tracing::warn!(
                    "mass matrix is singular: initial acceleration from the effective matrix"
                );
                f.solve_block_in_place(&mut self.rhs, k);
            }
        }
        self.a.copy_from_slice(&self.rhs);
        Ok(())
    }

    fn audit_quadratic(&mut self) {
        self.op.quadratic_forms(
            &self.x,
            &self.v,
            &self.vbar,
            self.k,
            &mut self.partials,
            &mut self.qf,
            self.parallel,
        );
        for (e, q) in self.energy.iter_mut().zip(&self.qf) {
            e.kinetic = 0.5 * q[0];
            e.strain = 0.5 * q[1];
        }
    }

    /// Replaces the force held constant over the next steps on case `case`
    /// (a zero-order hold: the digital controller's `B u`). Entries are
    /// `(dof, force)`; the storage is reused.
    ///
    /// The force jumps at the sample: the step's equation holds with the
    /// new force, the one before with the old, so the pointwise residual
    /// `r_n` of the new force is not zero and average acceleration's
    /// `W_num = −(h/2) v̄ᵀ (r_{n+1} − r_n)` is not either. The audit then
    /// computes `W_num` for it too (the sampling's energy exchange), so
    /// the balance still closes to round-off.
    pub fn set_external(&mut self, case: usize, entries: impl IntoIterator<Item = (usize, f64)>) {
        let e = &mut self.external[case];
        e.clear();
        e.extend(entries);
        if self.energy_audit && !self.held {
            self.held = true;
            if self.numerical.is_none() {
                self.numerical = Some(self.num_coeffs);
                let nk = self.n * self.k;
                self.a_old.resize(nk, 0.0);
                self.num_partials
                    .resize(self.k * self.n.div_ceil(CHUNK).max(1), 0.0);
            }
        }
    }

    /// Advances every load case by one step `h`.
    pub fn step(&mut self) -> Result<()> {
        let Coefficients {
            alpha_m,
            alpha_f,
            beta,
            gamma,
        } = self.coeffs;
        let (n, k, h) = (self.n, self.k, self.h);
        let (t0, t1) = (self.time, self.time + h);
        let c = [
            (1.0 - alpha_f) * h,
            (1.0 - alpha_f) * h * h * (0.5 - beta),
            (1.0 - alpha_f) * h * (1.0 - gamma),
            alpha_m,
        ];
        self.op.step_residual(
            &self.x,
            &self.v,
            &self.a,
            c,
            k,
            &mut self.rhs,
            self.parallel,
        );
        for case in 0..k {
            let col = &mut self.rhs[case * n..(case + 1) * n];
            self.compiled[case].add_force(t1, 1.0 - alpha_f, col);
            if alpha_f != 0.0 {
                self.compiled[case].add_force(t0, alpha_f, col);
            }
            for &(i, f) in &self.external[case] {
                col[i] += f;
            }
        }
        if self.numerical.is_some() {
            self.a_old.copy_from_slice(&self.a);
        }
        match &mut self.solver {
            Solver::Factor(f) => f.solve_block_in_place(&mut self.rhs, k),
            Solver::Lumped(inv) => {
                for c in 0..k {
                    for (r, m) in self.rhs[c * n..(c + 1) * n].iter_mut().zip(inv.iter()) {
                        *r *= m;
                    }
                }
            }
        }
        let (cxa, cxb, cva, cvb) = (
            h * h * (0.5 - beta),
            h * h * beta,
            h * (1.0 - gamma),
            h * gamma,
        );
        let update = |(((x, v), a), (r, w)): UpdateChunk<'_>| {
            for q in 0..x.len() {
                let (ao, an, vo) = (a[q], r[q], v[q]);
                x[q] += h * vo + cxa * ao + cxb * an;
                let vn = vo + cva * ao + cvb * an;
                v[q] = vn;
                w[q] = 0.5 * (vo + vn);
                a[q] = an;
            }
        };
        if self.parallel && n * k >= 2 * CHUNK {
            self.x
                .par_chunks_mut(CHUNK)
                .zip(self.v.par_chunks_mut(CHUNK))
                .zip(self.a.par_chunks_mut(CHUNK))
                .zip(
                    self.rhs
                        .par_chunks(CHUNK)
                        .zip(self.vbar.par_chunks_mut(CHUNK)),
                )
                .for_each(update);
        } else {
            self.x
                .chunks_mut(CHUNK)
                .zip(self.v.chunks_mut(CHUNK))
                .zip(self.a.chunks_mut(CHUNK))
                .zip(self.rhs.chunks(CHUNK).zip(self.vbar.chunks_mut(CHUNK)))
                .for_each(update);
        }
        self.time = t1;
        self.step += 1;
        if self.energy_audit {
            self.audit_quadratic();
            let num = self.numerical;
            if let Some(c) = num {
                self.op.numerical_forms(
                    &self.x,
                    &self.vbar,
                    &self.a,
                    &self.a_old,
                    c,
                    k,
                    &mut self.num_partials,
                    &mut self.num_out,
                    self.parallel,
                );
                if alpha_m == 0.0 && alpha_f == 0.0 && beta == 0.25 && gamma == 0.5 && !self.held {
                    // the singular-mass start's one step is done
                    self.numerical = None;
                }
            }
            for case in 0..k {
                let w = &self.vbar[case * n..(case + 1) * n];
                let mut input = self.compiled[case].power(t0, t1, w);
                for &(i, f) in &self.external[case] {
                    input += f * w[i];
                }
                let e = &mut self.energy[case];
                e.dissipated += h * self.qf[case][2];
                e.input += h * input;
                if let Some(c) = num {
                    // the held external force does not change within a step
                    let df = self.compiled[case].power_change(t0, t1, w);
                    e.numerical += h * (self.num_out[case] - c.c_f * df);
                }
                for (p, (_, entries)) in self.parts.iter().enumerate() {
                    let q: f64 = entries.iter().map(|&(i, j, d)| w[i] * d * w[j]).sum();
                    e.dissipated_parts[p] += h * q;
                }
                e.balance_error =
                    e.kinetic + e.strain + e.dissipated + e.numerical - e.input - e.initial;
                if !(e.kinetic + e.strain).is_finite() {
                    return Err(IntegrateError::Diverged {
                        step: self.step,
                        time: t1,
                        case,
                    });
                }
            }
        } else if self.step.is_multiple_of(64) {
            if let Some(q) = self.x.iter().position(|z| !z.is_finite()) {
                return Err(IntegrateError::Diverged {
                    step: self.step,
                    time: t1,
                    case: q / n,
                });
            }
        }
        Ok(())
    }

    /// What the set-up did.
    pub fn info(&self) -> &SetupInfo {
        &self.info
    }

    /// The step size.
    pub fn dt(&self) -> f64 {
        self.h
    }

    /// Names of the damping parts, in the order of `Energy::dissipated_parts`.
    pub fn damping_part_names(&self) -> Vec<String> {
        self.parts.iter().map(|(n, _)| n.clone()).collect()
    }

    /// True when the energy is audited every step.
    pub fn audits_energy(&self) -> bool {
        self.energy_audit
    }
}

impl State for Integrator {
    fn time(&self) -> f64 {
        self.time
    }
    fn step_index(&self) -> usize {
        self.step
    }
    fn cases(&self) -> usize {
        self.k
    }
    fn n(&self) -> usize {
        self.n
    }
    fn x(&self, case: usize) -> &[f64] {
        &self.x[case * self.n..(case + 1) * self.n]
    }
    fn v(&self, case: usize) -> &[f64] {
        &self.v[case * self.n..(case + 1) * self.n]
    }
    fn a(&self, case: usize) -> &[f64] {
        &self.a[case * self.n..(case + 1) * self.n]
    }
    fn energy(&self, case: usize) -> &Energy {
        &self.energy[case]
    }
    fn case_name(&self, case: usize) -> &str {
        &self.names[case]
    }
}
