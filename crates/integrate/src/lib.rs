//! # dashpot-integrate
//!
//! Time integration of a sparse second-order system
//! `M ẍ + D ẋ + K x = f(t)` (Eq. 1 of the paper; the plant alone or the
//! assembled closed loop `Mt, Dt, Kt` of Eq. 12), with
//!
//! * Newmark (average and linear acceleration), HHT-α and generalised-α
//!   ([`scheme`]), whose effective matrix
//!   `S = (1−α_m) M + (1−α_f) γ h D + (1−α_f) β h² K` is factorised once
//!   per step size, and the explicit central difference for lumped mass
//!   with its stability limit checked ([`explicit`]);
//! * a block of load cases solved against one factorization, rayon
//!   mat-vecs that give the same bits sequentially and in parallel
//!   (the crate's `kernel` module);
//! * an energy audit every step ([`integrator::Energy`]);
//! * the digital-controller form, the controller integrated as its own
//!   second-order system fed by `y` and producing `u` ([`digital`]);
//! * "start in mode k" by subspace iteration ([`modes`]);
//! * MCAP (Foxglove) and CSV output ([`output`]).
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_integrate::{Integrator, LoadCase, Params, Scheme, State};
//! // undamped SDOF, m = 1, k = (2π)²: period 1 s; start at x = 1
//! let p = Pattern::from_blocks(1, std::iter::empty());
//! let w2 = (2.0 * std::f64::consts::PI).powi(2);
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(1),
//!     p.assemble([(0, 0, 1.0)]), p.zeros(), p.assemble([(0, 0, w2)]));
//! let case = LoadCase { x0: Some(vec![1.0]), ..LoadCase::named("free") };
//! let params = Params { scheme: Scheme::AverageAcceleration, dt: 1e-3, ..Default::default() };
//! let mut integ = Integrator::new(&sys, &params, &[case]).unwrap();
//! for _ in 0..1000 { integ.step().unwrap(); }
//! assert!((integ.x(0)[0] - 1.0).abs() < 1e-4);           // one period later
//! assert!(integ.energy(0).balance_error.abs() < 1e-10);  // exact energy balance
//! ```
#![allow(non_snake_case)]
// `!(x > 0.0)` deliberately rejects NaN as well as non-positive values
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod digital;
pub mod error;
pub mod explicit;
pub mod integrator;
pub(crate) mod kernel;
pub mod load;
pub mod modes;
pub mod output;
pub mod run;
pub mod scheme;

pub use digital::DigitalLoop;
pub use error::{IntegrateError, Result};
pub use integrator::{DampingPart, Energy, Integrator, Params, SetupInfo, State};
pub use load::{ActuatorLoad, LoadCase, NodalLoad, TimeFunction};
pub use output::{OutputGroup, Recorder, SceneGeometry, SceneInfo};
pub use run::{run, RunInfo};
pub use scheme::{Coefficients, Scheme};
