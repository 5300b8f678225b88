//! The digital-controller form: the plant and the controller are
//! integrated as two second-order systems that exchange samples,
//!
//! $$ M \ddot x + D \dot x + K x = B u_n, \qquad
//!    M_c \ddot x_c + D_c \dot x_c + K_c x_c = B_c y_n \quad (t_n \le t < t_{n+1}), $$
//! $$ y_n = H_v \dot x_n + H_d x_n, \qquad u_n = H_{vc} \dot x_{c,n} + H_{dc} x_{c,n} - G y_n $$
//!
//! (Eq. 8–11 with a zero-order hold and a one-sample delay, which is what a
//! sampled controller running at the integration rate does). It agrees with
//! the assembled closed loop `Mt, Dt, Kt` (Eq. 12) to first order in `h`.
//!
//! Restriction: displacement and velocity feedback only (`Ha = 0`,
//! `Hac = 0`); acceleration feedback changes the mass matrix (Eq. 46) and
//! is simulated in assembled form.
use dashpot_control::Controller;
use dashpot_core::{SecondOrderSystem, SparseMat};

use crate::error::{IntegrateError, Result};
use crate::integrator::{Energy, Integrator, Params, State};
use crate::kernel::RowMap;
use crate::load::LoadCase;
use crate::run::Stepper;

/// Plant and controller integrated side by side (see the module docs).
pub struct DigitalLoop {
    plant: Integrator,
    controller: Integrator,
    hv: RowMap,
    hd: RowMap,
    hvc: RowMap,
    hdc: RowMap,
    g: RowMap,
    bc: RowMap,
    b_cols: Vec<Vec<(usize, f64)>>,
    y: Vec<f64>,
    u: Vec<f64>,
    /// `u_n` of every case (`p · cases`, case-major), for the outputs.
    u_all: Vec<f64>,
    gy: Vec<f64>,
    uc: Vec<f64>,
    scratch: Vec<(usize, f64)>,
}

fn nonzero(a: &SparseMat) -> bool {
    a.val().iter().any(|v| *v != 0.0)
}

impl DigitalLoop {
    /// Sets up both integrators with the same scheme and step.
    pub fn new(
        plant: &SecondOrderSystem,
        ctrl: &Controller,
        params: &Params,
        cases: &[LoadCase],
    ) -> Result<DigitalLoop> {
        let (n, p, m) = (plant.n(), plant.p(), plant.m());
        let nc = ctrl.Mc.nrows();
        let dims = [
            ("Kc", &ctrl.Kc, nc, nc),
            ("Dc", &ctrl.Dc, nc, nc),
            ("Bc", &ctrl.Bc, nc, m),
            ("Hac", &ctrl.Hac, p, nc),
            ("Hvc", &ctrl.Hvc, p, nc),
            ("Hdc", &ctrl.Hdc, p, nc),
            ("G", &ctrl.G, p, m),
        ];
        for (name, a, r, c) in dims {
            if a.nrows() != r || a.ncols() != c {
                return Err(IntegrateError::Controller(format!(
                    "{name} is {}x{}, expected {r}x{c} (plant: {p} actuators, {m} sensors; controller: {nc} DOFs)",
                    a.nrows(),
                    a.ncols()
                )));
            }
        }
        if nonzero(&plant.Ha) || nonzero(&ctrl.Hac) {
            return Err(IntegrateError::Controller(
                "acceleration feedback (Ha or Hac non-zero) is only simulated in assembled form"
                    .into(),
            ));
        }
        let csys = SecondOrderSystem::new(
            ctrl.dofs.clone(),
            ctrl.Mc.clone(),
            ctrl.Dc.clone(),
            ctrl.Kc.clone(),
        );
        let ccases: Vec<LoadCase> = (0..cases.len().max(1))
            .map(|i| LoadCase::named(format!("controller{i}")))
            .collect();
        let cparams = Params {
            parallel: false,
            damping_parts: Vec::new(),
            ..params.clone()
        };
        let b_cols = (0..p)
            .map(|j| {
                plant
                    .B
                    .symbolic()
                    .row_idx_of_col_raw(j)
                    .iter()
                    .copied()
                    .zip(plant.B.val_of_col(j).iter().copied())
                    .collect()
            })
            .collect();
        let mut me = DigitalLoop {
            plant: Integrator::new(plant, params, cases)?,
            controller: Integrator::new(&csys, &cparams, &ccases)?,
            hv: RowMap::from_matrix(&plant.Hv),
            hd: RowMap::from_matrix(&plant.Hd),
            hvc: RowMap::from_matrix(&ctrl.Hvc),
            hdc: RowMap::from_matrix(&ctrl.Hdc),
            g: RowMap::from_matrix(&ctrl.G),
            bc: RowMap::from_matrix(&ctrl.Bc),
            b_cols,
            y: vec![0.0; m],
            u: vec![0.0; p],
            u_all: vec![0.0; p * cases.len().max(1)],
            gy: vec![0.0; p],
            uc: vec![0.0; nc],
            scratch: Vec::with_capacity(n.min(1 << 16)),
        };
        me.exchange();
        Ok(me)
    }

    /// Samples `y_n`, computes `u_n` and the controller input `Bc y_n`,
    /// and holds them on both integrators.
    fn exchange(&mut self) {
        for case in 0..self.plant.cases() {
            self.y.iter_mut().for_each(|z| *z = 0.0);
            self.hv.apply_add(self.plant.v(case), &mut self.y);
            self.hd.apply_add(self.plant.x(case), &mut self.y);
            self.u.iter_mut().for_each(|z| *z = 0.0);
            self.hvc.apply_add(self.controller.v(case), &mut self.u);
            self.hdc.apply_add(self.controller.x(case), &mut self.u);
            self.gy.iter_mut().for_each(|z| *z = 0.0);
            self.g.apply_add(&self.y, &mut self.gy);
            for (u, gy) in self.u.iter_mut().zip(&self.gy) {
                *u -= gy;
            }
            let p = self.u.len();
            self.u_all[case * p..(case + 1) * p].copy_from_slice(&self.u);
            self.scratch.clear();
            for (j, &uj) in self.u.iter().enumerate() {
                self.scratch
                    .extend(self.b_cols[j].iter().map(|&(i, b)| (i, b * uj)));
            }
            self.plant.set_external(case, self.scratch.iter().copied());
            self.uc.iter_mut().for_each(|z| *z = 0.0);
            self.bc.apply_add(&self.y, &mut self.uc);
            self.controller
                .set_external(case, self.uc.iter().copied().enumerate());
        }
    }

    /// Advances plant and controller by one step and samples again.
    pub fn step(&mut self) -> Result<()> {
        self.plant.step()?;
        self.controller.step()?;
        self.exchange();
        Ok(())
    }

    /// The plant integrator.
    pub fn plant(&self) -> &Integrator {
        &self.plant
    }

    /// The controller integrator.
    pub fn controller(&self) -> &Integrator {
        &self.controller
    }

    /// The actuator forces `u_n` held over the next step, of load case
    /// `case`.
    pub fn u(&self, case: usize) -> &[f64] {
        let p = self.u.len();
        &self.u_all[case * p..(case + 1) * p]
    }
}

impl State for DigitalLoop {
    fn time(&self) -> f64 {
        self.plant.time()
    }
    fn step_index(&self) -> usize {
        self.plant.step_index()
    }
    fn cases(&self) -> usize {
        self.plant.cases()
    }
    fn n(&self) -> usize {
        self.plant.n()
    }
    fn x(&self, case: usize) -> &[f64] {
        self.plant.x(case)
    }
    fn v(&self, case: usize) -> &[f64] {
        self.plant.v(case)
    }
    fn a(&self, case: usize) -> &[f64] {
        self.plant.a(case)
    }
    fn energy(&self, case: usize) -> &Energy {
        self.plant.energy(case)
    }
    fn case_name(&self, case: usize) -> &str {
        self.plant.case_name(case)
    }
    fn actuator_forces(&self, case: usize) -> Option<&[f64]> {
        Some(self.u(case))
    }
    fn controller_states(&self, case: usize) -> Option<&[f64]> {
        Some(self.controller.x(case))
    }
}

impl Stepper for DigitalLoop {
    fn step(&mut self) -> Result<()> {
        DigitalLoop::step(self)
    }
}
