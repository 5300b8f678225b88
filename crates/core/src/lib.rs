//! # dashpot-core
//!
//! The bottom of the dashpot stack: a sparse second-order system
//!
//! $$ M \ddot x + D \dot x + K x = B u, \qquad y = H_a \ddot x + H_v \dot x + H_d x $$
//!
//! (Eq. 1–2 of the virtual-passive paper), the map between degrees of freedom
//! and `(node, direction)` pairs, validation with errors that name the
//! offending DOFs, and the sparse kernels every analysis shares:
//! pattern-first assembly ([`sparse::Pattern`]), the parallel symmetric
//! mat-vec, and a symmetric LDLᵀ factorization whose symbolic analysis is
//! reused for every shift and that reports the Sylvester inertia
//! ([`factor::SymmetricFactor`]).
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! // a 2-DOF spring-mass chain: ground -k1- m1 -k2- m2
//! let (k1, k2, m1, m2) = (2.0, 1.0, 1.0, 3.0);
//! let pattern = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! let k = pattern.assemble([(0, 0, k1 + k2), (0, 1, -k2), (1, 0, -k2), (1, 1, k2)]);
//! let m = pattern.assemble([(0, 0, m1), (1, 1, m2)]);
//! let d = pattern.zeros();
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(2), m, d, k);
//! sys.validate().unwrap();
//! assert_eq!(sys.n(), 2);
//! ```
#![allow(non_snake_case)]

pub mod atomic;
pub mod cpu;
pub mod dof;
pub mod error;
pub mod factor;
pub mod ordering;
pub mod random;
pub mod sparse;
pub mod system;
pub mod tall;

pub use dof::{Direction, Dof, DofMap, NodeId};
pub use error::{CoreError, Result};
pub use sparse::{Pattern, SparseMat};
pub use system::{Channel, SecondOrderSystem};
