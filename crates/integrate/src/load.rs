//! Excitation: nodal forces and actuator commands with time functions,
//! and the initial state of each load case.
//!
//! A load case is `f(t) = Σ_i b_i g_i(t)` with sparse vectors `b_i`
//! (a unit vector on one DOF times a scale, or a column of `B` times a
//! scale for an actuator command `u_j(t)`, so that `f = B u`) and scalar
//! time functions `g_i`.
use serde::{Deserialize, Serialize};

use crate::error::{IntegrateError, Result};

/// A scalar function of time `g(t)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TimeFunction {
    /// `g = 1` for all `t`.
    Constant,
    /// Heaviside step `g = 1` for `t ≥ start`, else 0.
    Step {
        #[serde(default)]
        start: f64,
    },
    /// A half-sine pulse of unit area (impulse 1 N·s per unit scale) on
    /// `[start, start + duration]`:
    /// `g = π/(2T) · sin(π (t − start)/T)`. Use a duration of several steps
    /// so the pulse is resolved.
    Impulse {
        #[serde(default)]
        start: f64,
        duration: f64,
    },
    /// `g = sin(2π f t + φ)` (phase in radians), from `start` on.
    Harmonic {
        frequency: f64,
        #[serde(default)]
        phase: f64,
        #[serde(default)]
        start: f64,
    },
    /// Linear sine sweep from `f0` to `f1` Hz over `[start, start + duration]`:
    /// `g = sin(2π (f0 τ + (f1 − f0) τ²/(2T)))`, `τ = t − start`; zero outside.
    SineSweep {
        f0: f64,
        f1: f64,
        #[serde(default)]
        start: f64,
        duration: f64,
    },
    /// Linear interpolation in a table `(t_i, g_i)` with increasing `t_i`;
    /// zero before the first and after the last sample.
    Table { t: Vec<f64>, g: Vec<f64> },
}

impl TimeFunction {
    /// `g(t)`.
    pub fn eval(&self, t: f64) -> f64 {
        use std::f64::consts::PI;
        match self {
            TimeFunction::Constant => 1.0,
            TimeFunction::Step { start } => {
                if t >= *start {
                    1.0
                } else {
                    0.0
                }
            }
            TimeFunction::Impulse { start, duration } => {
                let tau = t - start;
                if tau < 0.0 || tau > *duration {
                    0.0
                } else {
                    PI / (2.0 * duration) * (PI * tau / duration).sin()
                }
            }
            TimeFunction::Harmonic {
                frequency,
                phase,
                start,
            } => {
                if t < *start {
                    0.0
                } else {
                    (2.0 * PI * frequency * t + phase).sin()
                }
            }
            TimeFunction::SineSweep {
                f0,
                f1,
                start,
                duration,
            } => {
                let tau = t - start;
                if tau < 0.0 || tau > *duration {
                    0.0
                } else {
                    (2.0 * PI * (f0 * tau + (f1 - f0) * tau * tau / (2.0 * duration))).sin()
                }
            }
            TimeFunction::Table { t: ts, g } => {
                if ts.is_empty() || t < ts[0] || t > ts[ts.len() - 1] {
                    return 0.0;
                }
                let k = ts.partition_point(|&s| s <= t);
                if k == 0 {
                    return g[0];
                }
                if k >= ts.len() {
                    return g[ts.len() - 1];
                }
                let (t0, t1) = (ts[k - 1], ts[k]);
                let w = (t - t0) / (t1 - t0);
                g[k - 1] * (1.0 - w) + g[k] * w
            }
        }
    }

    /// Checks durations, frequencies and tables; `what` names the load.
    pub fn validate(&self, what: &str) -> Result<()> {
        let bad = |name: &'static str, value: f64, reason: &str| IntegrateError::Parameter {
            name,
            value,
            reason: format!("{what}: {reason}"),
        };
        match self {
            TimeFunction::Impulse { duration, .. } | TimeFunction::SineSweep { duration, .. }
                if !(*duration > 0.0 && duration.is_finite()) =>
            {
                Err(bad("duration", *duration, "must be positive"))
            }
            TimeFunction::Harmonic { frequency, .. }
                if !(*frequency > 0.0 && frequency.is_finite()) =>
            {
                Err(bad(
                    "frequency",
                    *frequency,
                    "must be positive and finite (Hz)",
                ))
            }
            TimeFunction::Harmonic { phase, .. } if !phase.is_finite() => {
                Err(bad("phase", *phase, "must be finite (rad)"))
            }
            TimeFunction::SineSweep { f0, .. } if !(*f0 > 0.0 && f0.is_finite()) => {
                Err(bad("f0", *f0, "must be positive and finite (Hz)"))
            }
            TimeFunction::SineSweep { f1, .. } if !(*f1 > 0.0 && f1.is_finite()) => {
                Err(bad("f1", *f1, "must be positive and finite (Hz)"))
            }
            TimeFunction::Step { start }
            | TimeFunction::Impulse { start, .. }
            | TimeFunction::Harmonic { start, .. }
            | TimeFunction::SineSweep { start, .. }
                if !start.is_finite() =>
            {
                Err(bad("start", *start, "must be finite (s)"))
            }
            TimeFunction::Table { t, g } => {
                let err = |reason: String| IntegrateError::Table {
                    what: what.to_string(),
                    reason,
                };
                if t.len() != g.len() {
                    return Err(err(format!("{} times but {} values", t.len(), g.len())));
                }
                if t.is_empty() {
                    return Err(err("no samples".into()));
                }
                for (i, w) in t.windows(2).enumerate() {
                    if !(w[1] > w[0]) {
                        return Err(err(format!(
                            "times must increase: sample {} (t = {}) follows t = {}",
                            i + 2,
                            w[1],
                            w[0]
                        )));
                    }
                }
                if let Some(i) = t
                    .iter()
                    .zip(g)
                    .position(|(t, g)| !(t.is_finite() && g.is_finite()))
                {
                    return Err(err(format!(
                        "sample {} (t = {}, value = {}) is not finite",
                        i + 1,
                        t[i],
                        g[i]
                    )));
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// Parses a two-column CSV table `t, g` (comma, semicolon or
    /// whitespace separated; `#` comments and a non-numeric header line are
    /// skipped). Errors name `what` (the file) and the line.
    pub fn table_from_csv(text: &str, what: &str) -> Result<TimeFunction> {
        let mut t = Vec::new();
        let mut g = Vec::new();
        for (lineno, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let fields: Vec<&str> = line
                .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .collect();
            let parsed: Option<Vec<f64>> = fields.iter().map(|f| f.parse().ok()).collect();
            match parsed {
                Some(v) if v.len() == 2 && !v.iter().all(|x| x.is_finite()) => {
                    return Err(IntegrateError::Table {
                        what: format!("{what}:{}", lineno + 1),
                        reason: format!("`{line}`: time and value must be finite numbers"),
                    })
                }
                Some(v) if v.len() == 2 => {
                    t.push(v[0]);
                    g.push(v[1]);
                }
                None if t.is_empty() => continue, // header
                _ => {
                    return Err(IntegrateError::Table {
                        what: format!("{what}:{}", lineno + 1),
                        reason: format!("expected two numbers `t, value`, found `{line}`"),
                    })
                }
            }
        }
        let f = TimeFunction::Table { t, g };
        f.validate(what)?;
        Ok(f)
    }
}

/// A force `scale · g(t)` on one DOF (global index).
#[derive(Clone, Debug, PartialEq)]
pub struct NodalLoad {
    pub dof: usize,
    pub scale: f64,
    pub function: TimeFunction,
}

/// An actuator command `u_j(t) = scale · g(t)`, applied as `B e_j u_j`.
#[derive(Clone, Debug, PartialEq)]
pub struct ActuatorLoad {
    pub actuator: usize,
    pub scale: f64,
    pub function: TimeFunction,
}

/// One load case: the forces and the initial state `x(0)`, `ẋ(0)`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadCase {
    pub name: String,
    pub forces: Vec<NodalLoad>,
    pub actuators: Vec<ActuatorLoad>,
    /// Initial displacement (length n) or zero.
    pub x0: Option<Vec<f64>>,
    /// Initial velocity (length n) or zero.
    pub v0: Option<Vec<f64>>,
}

impl LoadCase {
    /// An empty (free, at rest) case.
    pub fn named(name: impl Into<String>) -> Self {
        LoadCase {
            name: name.into(),
            ..Default::default()
        }
    }
}

/// A load case compiled against a system: sparse vectors with functions.
#[derive(Clone, Debug)]
pub(crate) struct CompiledCase {
    pub terms: Vec<(Vec<(usize, f64)>, TimeFunction)>,
}

impl CompiledCase {
    pub fn compile(
        case: &LoadCase,
        index: usize,
        n: usize,
        B: &dashpot_core::SparseMat,
    ) -> Result<Self> {
        let mut terms = Vec::new();
        for (l, load) in case.forces.iter().enumerate() {
            let what = format!("load case {index} ({}) force {}", case.name, l + 1);
            if load.dof >= n {
                return Err(IntegrateError::DofOutOfRange {
                    what,
                    index: load.dof,
                    n,
                });
            }
            load.function.validate(&what)?;
            terms.push((vec![(load.dof, load.scale)], load.function.clone()));
        }
        for (l, act) in case.actuators.iter().enumerate() {
            let what = format!(
                "load case {index} ({}) actuator command {}",
                case.name,
                l + 1
            );
            if act.actuator >= B.ncols() {
                return Err(IntegrateError::ActuatorOutOfRange {
                    what,
                    index: act.actuator,
                    p: B.ncols(),
                });
            }
            act.function.validate(&what)?;
            let rows = B.symbolic().row_idx_of_col_raw(act.actuator);
            let vals = B.val_of_col(act.actuator);
            let entries = rows
                .iter()
                .zip(vals)
                .map(|(&i, &v)| (i, v * act.scale))
                .collect();
            terms.push((entries, act.function.clone()));
        }
        for (what, vec) in [("x0", &case.x0), ("v0", &case.v0)] {
            if let Some(v) = vec {
                if v.len() != n {
                    return Err(IntegrateError::Length {
                        what: format!("load case {index} ({}) {what}", case.name),
                        len: v.len(),
                        expected: n,
                    });
                }
            }
        }
        Ok(CompiledCase { terms })
    }

    /// `f += w · f(t)` into the column `f` (length n).
    pub fn add_force(&self, t: f64, w: f64, f: &mut [f64]) {
        for (entries, g) in &self.terms {
            let s = w * g.eval(t);
            if s != 0.0 {
                for &(i, c) in entries {
                    f[i] += c * s;
                }
            }
        }
    }

    /// `wᵀ (f(t0) + f(t1))/2`: the mid-step force against a velocity.
    pub fn power(&self, t0: f64, t1: f64, w: &[f64]) -> f64 {
        let mut p = 0.0;
        for (entries, g) in &self.terms {
            let s = 0.5 * (g.eval(t0) + g.eval(t1));
            if s != 0.0 {
                for &(i, c) in entries {
                    p += c * s * w[i];
                }
            }
        }
        p
    }

    /// `wᵀ (f(t1) − f(t0))`: the force change over a step against a
    /// velocity (the algorithmic-energy term of the α-weighted force).
    pub fn power_change(&self, t0: f64, t1: f64, w: &[f64]) -> f64 {
        let mut p = 0.0;
        for (entries, g) in &self.terms {
            let s = g.eval(t1) - g.eval(t0);
            if s != 0.0 {
                for &(i, c) in entries {
                    p += c * s * w[i];
                }
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The parameter a rejected function names.
    fn rejected(f: TimeFunction) -> &'static str {
        match f.validate("load 1") {
            Err(IntegrateError::Parameter { name, reason, .. }) => {
                assert!(reason.starts_with("load 1: "), "{reason}");
                name
            }
            other => panic!("{f:?}: expected a parameter error, got {other:?}"),
        }
    }

    #[test]
    fn harmonic_frequency_must_be_positive_and_finite() {
        let h = |frequency: f64| TimeFunction::Harmonic {
            frequency,
            phase: 0.0,
            start: 0.0,
        };
        for bad in [-1.0, -1e-9, 0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(rejected(h(bad)), "frequency", "frequency {bad}");
        }
        h(1e-6).validate("load 1").unwrap();
        h(50.0).validate("load 1").unwrap();
        let e = h(-2.0).validate("load 1").unwrap_err().to_string();
        assert!(
            e.contains("frequency = -2") && e.contains("positive"),
            "{e}"
        );
    }

    #[test]
    fn sweep_frequencies_phase_and_start_must_be_finite_and_in_range() {
        let s = |f0: f64, f1: f64| TimeFunction::SineSweep {
            f0,
            f1,
            start: 0.0,
            duration: 1.0,
        };
        s(0.5, 5.0).validate("load 1").unwrap();
        s(5.0, 0.5).validate("load 1").unwrap();
        for bad in [-1.0, 0.0, f64::NAN, f64::INFINITY] {
            assert_eq!(rejected(s(bad, 1.0)), "f0", "f0 {bad}");
            assert_eq!(rejected(s(1.0, bad)), "f1", "f1 {bad}");
        }
        let phase = TimeFunction::Harmonic {
            frequency: 1.0,
            phase: f64::NAN,
            start: 0.0,
        };
        assert_eq!(rejected(phase), "phase");
        for f in [
            TimeFunction::Step { start: f64::NAN },
            TimeFunction::Impulse {
                start: f64::INFINITY,
                duration: 1.0,
            },
            TimeFunction::Harmonic {
                frequency: 1.0,
                phase: 0.0,
                start: f64::NEG_INFINITY,
            },
        ] {
            assert_eq!(rejected(f), "start");
        }
        // a negative start is a function that began before the run
        TimeFunction::Step { start: -1.0 }
            .validate("load 1")
            .unwrap();
    }
}
