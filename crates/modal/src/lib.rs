//! # dashpot-modal
//!
//! The lowest (or a band of) eigenpairs of the generalized symmetric
//! problem
//!
//! $$ K \varphi = \lambda M \varphi, \qquad \lambda = \omega^2, \quad \varphi^\top M \varphi = 1, $$
//!
//! for large sparse `K ⪰ 0` (singular for a free-floating structure) and
//! `M ⪰ 0` (singular for lumped frames), by **block shift-invert Lanczos**
//! with thick restarts in the `M` inner product, and a **proof of
//! completeness** from the Sylvester inertia (Sturm count) of
//! `LDLᵀ(K − σM)` at a check point just above the highest mode returned.
//!
//! ```
//! use dashpot_core::sparse::Pattern;
//! use dashpot_modal::{solve, ModalParams};
//! // fixed–free chain of 50 unit springs and unit masses:
//! // λ_k = 4 sin²((2k − 1)π / (2(2n + 1)))
//! let n = 50;
//! let p = Pattern::from_entries(n, (0..n - 1).flat_map(|i| [(i, i + 1), (i + 1, i)]));
//! let mut t = Vec::new();
//! for i in 0..n {
//!     t.push((i, i, if i + 1 < n { 2.0 } else { 1.0 }));
//!     if i + 1 < n {
//!         t.push((i, i + 1, -1.0));
//!         t.push((i + 1, i, -1.0));
//!     }
//! }
//! let k = p.assemble(t);
//! let m = p.assemble((0..n).map(|i| (i, i, 1.0)));
//! let r = solve(&k, &m, &ModalParams::lowest(5)).unwrap();
//! assert_eq!((r.completeness.found, r.completeness.expected), (5, 5));
//! for (j, mode) in r.modes.iter().enumerate() {
//!     let x = (2 * j + 1) as f64 * std::f64::consts::PI / (2.0 * (2 * n + 1) as f64);
//!     assert!((mode.eigenvalue - 4.0 * x.sin().powi(2)).abs() < 1e-12);
//! }
//! ```
#![allow(non_snake_case)]

pub mod analysis;
mod dense;
pub mod error;
mod full;
pub mod kernels;
mod lanczos;
pub mod operator;
pub mod params;
pub mod progress;
mod solve;

pub use analysis::{
    participation, rigid_body_check, Mechanism, Participation, RigidBodyCheck, DIRECTIONS,
};
pub use error::{ModalError, Result};
pub use operator::{ShiftInvert, ShiftedPencil};
pub use params::{
    check_params, Completeness, Conditioning, ModalInfo, ModalParams, ModalResult, Mode,
    ParamError, ParamField, Timing,
};
pub use progress::{ModalEvent, Progress};
pub use solve::solve;
