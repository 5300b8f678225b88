//! The run driver: steps, records every `every` steps, reports progress,
//! and returns what it measured (Params in, Info out).
use std::ops::ControlFlow;
use std::time::Instant;

use serde::Serialize;

use crate::error::{IntegrateError, Result};
use crate::integrator::{Integrator, State};
use crate::output::Recorder;

/// Something that advances in time and exposes a state.
pub trait Stepper: State {
    fn step(&mut self) -> Result<()>;
}

impl Stepper for Integrator {
    fn step(&mut self) -> Result<()> {
        Integrator::step(self)
    }
}

/// What a run did and measured.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunInfo {
    pub steps: usize,
    pub simulated_time: f64,
    /// Wall time in the steps alone (recording excluded).
    pub step_seconds: f64,
    /// Wall time in the recorders.
    pub record_seconds: f64,
    pub seconds_per_step: f64,
    /// `n · cases · steps / step_seconds`.
    pub dof_steps_per_second: f64,
    pub records: usize,
    /// Largest `|balance error|` over cases at the recorded steps.
    pub max_balance_error: f64,
    /// Largest value of the balance error `T + U + W_d + W_num − W_in − E_0`
    /// at the recorded steps (positive means energy was created).
    pub max_energy_gain: f64,
}

/// Runs `steps` steps, recording at t = 0 and every `every` steps (and at
/// the last step); `progress(done, total)` is called after every step (it
/// should be cheap: a progress bar position, a throttled log line). When
/// it returns `Break` (an interrupt) the run stops with
/// [`IntegrateError::Interrupted`] and no recorder is finished, so their
/// temporary files are removed when they are dropped.
pub fn run(
    s: &mut dyn Stepper,
    steps: usize,
    every: usize,
    recorders: &mut [&mut dyn Recorder],
    progress: &mut dyn FnMut(usize, usize) -> ControlFlow<()>,
) -> Result<RunInfo> {
    let every = every.max(1);
    let mut info = RunInfo::default();
    let record =
        |s: &dyn State, info: &mut RunInfo, recorders: &mut [&mut dyn Recorder]| -> Result<()> {
            let t0 = Instant::now();
            for r in recorders.iter_mut() {
                r.record(s)?;
            }
            for c in 0..s.cases() {
                let e = s.energy(c);
                info.max_balance_error = info.max_balance_error.max(e.balance_error.abs());
                info.max_energy_gain = info.max_energy_gain.max(e.balance_error);
            }
            info.records += 1;
            info.record_seconds += t0.elapsed().as_secs_f64();
            Ok(())
        };
    record(&*s, &mut info, recorders)?;
    for i in 1..=steps {
        let t0 = Instant::now();
        s.step()?;
        info.step_seconds += t0.elapsed().as_secs_f64();
        if i.is_multiple_of(every) || i == steps {
            record(&*s, &mut info, recorders)?;
        }
        if progress(i, steps).is_break() {
            return Err(IntegrateError::Interrupted { step: i, steps });
        }
    }
    for r in recorders.iter_mut() {
        r.finish()?;
    }
    info.steps = steps;
    info.simulated_time = s.time();
    info.seconds_per_step = info.step_seconds / steps.max(1) as f64;
    info.dof_steps_per_second = (s.n() * s.cases() * steps) as f64 / info.step_seconds.max(1e-300);
    Ok(info)
}
