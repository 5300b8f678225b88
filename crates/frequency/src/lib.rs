//! # dashpot-frequency
//!
//! Frequency-domain analyses of a sparse second-order system
//! `M x'' + D x' + K x = B u`, `y = Ha x'' + Hv x' + Hd x` (Eq. 1–2), plant
//! or closed loop `(Mt, Dt, Kt)` (Eq. 12):
//!
//! - [`qep`]: damped modes `(λ²M + λD + K)φ = 0` nearest a real shift by
//!   TOAR shift-invert in second-order form (one n×n LDLᵀ of
//!   `P(σ) = σ²M + σD + K`, never a 2n×2n factorization);
//! - [`frf`]: frequency responses `H(jω) = Hout(jω) P(jω)⁻¹ Bin` on a grid,
//!   by direct complex-symmetric sparse LDLᵀ ([`csym`], LU fallback; one
//!   symbolic analysis, parallel over frequencies), by second-order
//!   Galerkin projection on modes plus residual vectors ([`projected`],
//!   free-floating structures included), by adaptive multipoint Krylov
//!   projection with a certified residual ([`krylov`]), or by damped modal superposition
//!   with a static residual correction;
//! - [`absorber`]: tuning of a one-DOF virtual vibration absorber (paper
//!   Example 1, Case 3) to minimise the peak receptance over a band.
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! use dashpot_frequency::qep::{damped_modes, QepParams};
//! let p = Pattern::from_blocks(1, [[0usize]].iter().map(|b| &b[..]));
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(1),
//!     p.assemble([(0, 0, 2.0)]), p.assemble([(0, 0, 0.0)]), p.assemble([(0, 0, 8.0)]));
//! let modes = damped_modes(&sys, &QepParams { n_modes: 1, ..Default::default() }).unwrap();
//! assert!((modes.modes[0].omega - 2.0).abs() < 1e-12); // sqrt(k/m)
//! ```
#![allow(non_snake_case)]

pub mod absorber;
pub mod csym;
pub mod dense;
pub mod error;
pub mod frf;
pub mod krylov;
pub mod pencil;
pub mod projected;
pub mod qep;

pub use error::{FrequencyError, Result};
pub use qep::{
    damped_modes, Completeness, DampedMode, ModeKind, QepInfo, QepParams, QepResult, QepStatus,
};
