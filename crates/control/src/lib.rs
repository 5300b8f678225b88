//! # dashpot-control
//!
//! Virtual passive controllers for sparse second-order structures
//! `M x'' + D x' + K x = B u`, `y = Ha x'' + Hv x' + Hd x` (Eq. 1–2 of the
//! virtual-passive paper):
//!
//! * [`instrument`](mod@instrument): sensors and actuators on node DOFs or combinations → sparse `B`, `Ha`, `Hv`, `Hd`;
//! * [`placement`]: the conditions `Bᵀ = Cb Hv` (Eq. 5) and `Bᵀ = Qb Hd` (Eq. 15);
//! * [`design`]: matrix-form designs — direct velocity feedback (Eq. 3–7),
//!   displacement (Eq. 13–29), velocity-variant and acceleration (Eq. 41–47) dynamic controllers;
//! * [`network`]: the physical form — virtual masses, springs, dashpots;
//! * [`controller`]: the [`Controller`] type and [`close_loop`] (Eq. 12);
//! * [`certify`](mod@certify): the inertia-based stability certificate;
//! * [`deflate`]: exact deflation of known rigid-body motions from its counts;
//! * [`spec`]: the controller TOML spec.
#![allow(non_snake_case)]

pub mod certify;
pub mod controller;
pub mod deflate;
pub mod dense;
pub mod design;
pub mod error;
pub mod instrument;
pub mod network;
pub mod placement;
pub mod spec;

pub use certify::{
    certify, certify_design, certify_design_with_rigid_body, certify_with_rigid_body, Certificate,
    CertifyParams, Verdict,
};
pub use controller::{close_loop, Controller};
pub use error::{ControlError, Result};
pub use instrument::{instrument, Actuator, DofRef, Quantity, Sensor};
