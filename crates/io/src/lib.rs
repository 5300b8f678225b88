//! # dashpot-io
//!
//! Model import and export, at the edges of the data flow (STYLE.md: spec
//! or deck → mesh → system → writers):
//!
//! - [`inp`]: Abaqus/CalculiX input decks (`.inp`) to and from a
//!   [`dashpot_fem::Mesh`];
//! - [`mtx`]: Matrix Market files of the assembled `K, M, D, B` of
//!   `M x'' + D x' + K x = B u` (Eq. 1);
//! - [`vtu`]: VTK XML unstructured grids and `.pvd` collections for
//!   ParaView (mode shapes, time histories).
//!
//! Writers never compute physics and always write atomically
//! ([`dashpot_core::atomic::write_atomic`]); readers return typed
//! [`IoError`]s naming file and line.
pub mod error;
pub mod inp;
pub mod mtx;
pub mod petsc;
pub mod stage;
pub mod vtu;

pub use error::{IoError, Warning};
