//! Typed errors of the integrator. Every variant a user can cause names the
//! DOF, load case, actuator or file it is about.
use thiserror::Error;

/// Result alias for the integrate crate.
pub type Result<T, E = IntegrateError> = std::result::Result<T, E>;

/// What can go wrong while setting up or running a time integration.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum IntegrateError {
    /// The system failed validation or a factorization failed.
    #[error(transparent)]
    Core(#[from] dashpot_core::CoreError),
    /// The run was stopped by its progress callback (Ctrl-C) after
    /// `step` of `steps` steps; recorders were not finished.
    #[error("interrupted after step {step} of {steps}")]
    Interrupted { step: usize, steps: usize },
    /// A step size, duration or scheme parameter is out of range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    Parameter {
        name: &'static str,
        value: f64,
        reason: String,
    },
    /// The explicit central-difference step exceeds its stability limit
    /// `Δt_crit = 2/ω_max` (undamped).
    #[error(
        "central difference is unstable: dt = {dt:e} s exceeds the critical step {dt_crit:e} s \
         (omega_max = {omega_max:e} rad/s, estimated by {method}); use dt <= {dt_crit:e} or an implicit scheme"
    )]
    Unstable {
        dt: f64,
        dt_crit: f64,
        omega_max: f64,
        method: &'static str,
    },
    /// The explicit scheme needs a diagonal (lumped) mass matrix with a
    /// positive mass on every DOF.
    #[error(
        "central difference needs a lumped (diagonal) positive mass matrix: {reason} at DOF {dof}"
    )]
    NotLumped { dof: String, reason: &'static str },
    /// A load, initial condition or output refers to a DOF index that does
    /// not exist.
    #[error("{what}: DOF index {index} is out of range (the system has {n} DOFs)")]
    DofOutOfRange {
        what: String,
        index: usize,
        n: usize,
    },
    /// An actuator index beyond `B`'s columns.
    #[error("{what}: actuator index {index} is out of range (the system has {p} actuators)")]
    ActuatorOutOfRange {
        what: String,
        index: usize,
        p: usize,
    },
    /// A vector of the wrong length.
    #[error("{what} has length {len}, expected {expected}")]
    Length {
        what: String,
        len: usize,
        expected: usize,
    },
    /// A time table that is empty, not increasing or not finite.
    #[error("time table {what}: {reason}")]
    Table { what: String, reason: String },
    /// The response became non-finite (an unstable explicit run or a
    /// singular effective matrix).
    #[error("the response became non-finite at step {step} (t = {time:e} s) in load case {case}")]
    Diverged { step: usize, time: f64, case: usize },
    /// A mode could not be computed for "start in mode k".
    #[error("mode {k}: {reason}")]
    Mode { k: usize, reason: String },
    /// The controller used in digital form is not supported.
    #[error("digital controller: {0}")]
    Controller(String),
    /// Writing an output file failed.
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Writing the MCAP container failed.
    #[error("{path}: MCAP: {reason}")]
    Mcap { path: String, reason: String },
}
