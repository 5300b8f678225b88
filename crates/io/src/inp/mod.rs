//! Abaqus / CalculiX input decks (`.inp`) ↔ [`Mesh`].
//!
//! ## What is read
//! `*NODE`, `*ELEMENT` (`TYPE=T3D2, B31, MASS, ROTARYI, SPRING1, SPRING2,
//! SPRINGA, DASHPOT1, DASHPOT2, DASHPOTA`; `ELSET=`), `*NSET`, `*ELSET`
//! (member lists, set names, `GENERATE`), `*MATERIAL` with `*ELASTIC`,
//! `*DENSITY`, `*DAMPING, ALPHA=, BETA=` (Rayleigh `D = αM + βK`, one pair
//! per model), `*SOLID SECTION` (bar area on the data line) for T3D2,
//! `*BEAM SECTION` (`SECTION=RECT, CIRC, PIPE`) and `*BEAM GENERAL SECTION`
//! (`SECTION=GENERAL`: `A, I11, I12 = 0, I22, J`; the shapes too) for B31
//! with the `n1` orientation line (default `(0, 0, −1)`) and `LUMPED=`,
//! `*MASS`, `*ROTARY INERTIA` (principal, global axes),
//! `*NONSTRUCTURAL MASS, UNITS=MASS PER LENGTH`, `*SPRING`, `*DASHPOT`,
//! `*BOUNDARY` (node or node set; first and last DOF; `ENCASTRE`,
//! `PINNED`). Keywords and names are case-insensitive, `**` starts a
//! comment, a keyword line or an element line ending in a comma continues
//! on the next line. Section shapes follow Abaqus
//! ([`sections`]): `I11` is about local 1 = `n1` = the mesh's
//! local y, so `Iy = I11`, `Iz = I22`.
//!
//! Steps, loads, output requests and thermal data do not change
//! `M, D, K`: they are skipped with a [`Warning`]. Any other keyword
//! (`*SHELL SECTION`, `*EQUATION`, `*TRANSFORM`, `*PART` …) would change
//! the physics if skipped and is an [`IoError::Unsupported`] naming the
//! keyword and the line. So is a parameter the reader does not read on a
//! keyword it does (`*ELASTIC, DEPENDENCIES=1`, `*DAMPING, GAMMA=3`, a
//! misspelt `ELEST=`): the message names it and the parameters read.
//!
//! Values are checked where they are written: Rayleigh `ALPHA`, `BETA`
//! must be non-negative, `E` and `G` positive and at most
//! [`MAX_MODULUS`](dashpot_fem::MAX_MODULUS) = 10³⁰ Pa; an element must be
//! longer than 10⁻¹² of its coordinates' magnitude (at least 1 m) and at
//! most [`MAX_ELEMENT_LENGTH`](dashpot_fem::MAX_ELEMENT_LENGTH) = 10¹⁰ m.
//! Every member of an `*NSET`/`*ELSET` (listed or `GENERATE`d) must be a
//! node/element the deck defines, anywhere in the deck (as in Abaqus
//! model data, a set may name items defined further down); the first
//! undefined one is an error at its data line, found without expanding
//! the range.
//!
//! ## What is written
//! A flat deck (no parts) CalculiX runs: nodes, one element set per
//! section (`DP_SEC<k>`), masses and springs as `MASS`/`ROTARYI`/
//! `SPRING1/2`/`DASHPOT1/2` elements, the user's sets, materials, sections
//! (a shaped beam section is written by its dimensions when they
//! reproduce `A, Iy, Iz, J` exactly, otherwise as a general section),
//! supports, and a `*FREQUENCY` step. The mass formulation is kept in a
//! comment directive `**dashpot: mass=lumped|consistent` (other tools
//! ignore it) and as `LUMPED=` on beam sections.
//!
//! ## The CalculiX flavour
//! [`InpFlavour::Calculix`] (`dashpot generate … --flavour calculix`)
//! writes what CalculiX 2.20 runs, which the Abaqus deck does not (2.20
//! rejects `PIPE`/`CIRC` on `B31`, has no `ROTARYI`, `DASHPOT1/2` or general
//! beam section, and silently ignores `SPRING1/2` in rotations):
//!
//! - each frame element becomes [`InpWriteOptions::calculix_beam_divisions`]
//!   `B32R` elements (new corner and mid-nodes numbered after the mesh's);
//!   pipes are `SECTION=PIPE`, a solid circle a pipe with no bore, a
//!   rectangle `RECT`, a general section with `Iy = Iz` the pipe with the
//!   same `A, I` (otherwise an export error);
//! - non-structural mass μ is folded into a section material of density
//!   `ρ + μ/A` (same mass per length; the section's own rotary inertia
//!   grows with it, where dashpot keeps μ on the axis);
//! - dashpots are `DASHPOTA` to a fixed helper node one metre along the
//!   direction (grounded), or between helper nodes tied by `*EQUATION`
//!   `u_p = u_b − u_a` (two-node, unless `b − a` is along the direction);
//! - rotary inertia `diag(Jx, Jy, Jz)` at a frame node with a point mass
//!   is carried by six satellite masses at ±d along the global axes on
//!   stiff (100 E), nearly massless `B32R` links, d chosen so they take
//!   half the point mass: the same mass and inertia in the rigid-link
//!   limit (a tip-inertia cantilever agrees with dashpot to 1.3 %, its
//!   torsion mode to 1.2e-4); inertia elsewhere is dropped with a note;
//! - a discrete spring or dashpot in a rotation is an export error;
//! - what is not carried exactly is returned as notes by
//!   [`write_inp_noted`] (and logged by [`write_inp`]).
//!
//! CalculiX expands each `B32R` into a quadratic 20-node brick, so its
//! frequencies converge to dashpot's Hermite frames from above as the
//! divisions grow: about +1.3 % on the small station's lowest ten flexible
//! modes with 4 divisions (tests/io_calculix.rs). A CalculiX-flavour deck is
//! for CalculiX only: dashpot does not read `B32R` back.
//!
//! Known differences in other tools (Abaqus flavour): CalculiX *expands* T3D2 and B31 into
//! 20-node solids (its trusses then have bending stiffness and its beams
//! shear), it ignores `*NONSTRUCTURAL MASS` and `*ROTARY INERTIA` with a
//! warning, it has no DASHPOT1/DASHPOT2 elements (a deck with discrete
//! dashpots runs in Abaqus but not in CalculiX 2.20), and Abaqus applies
//! `BETA` only to material stiffness, not to springs. Springs and point
//! masses are exact in both.
//!
//! ```
//! let deck = "*NODE\n1, 0, 0, 0\n2, 2, 0, 0\n*ELEMENT, TYPE=T3D2, ELSET=BAR\n1, 1, 2\n\
//!             *MATERIAL, NAME=STEEL\n*ELASTIC\n210e9, 0.3\n*DENSITY\n7850\n\
//!             *SOLID SECTION, ELSET=BAR, MATERIAL=STEEL\n1e-4\n*BOUNDARY\n1, 1, 3\n";
//! let (mesh, warnings) = dashpot_io::inp::parse_inp(deck, "bar.inp").unwrap();
//! assert!(warnings.is_empty());
//! assert_eq!(mesh.elements.len(), 1);
//! let text = dashpot_io::inp::write_inp(&mesh, &Default::default(), "bar.inp").unwrap();
//! let (again, _) = dashpot_io::inp::parse_inp(&text, "bar.inp").unwrap();
//! assert_eq!(again.sections, mesh.sections);
//! ```
use std::path::Path;

use dashpot_core::atomic::write_atomic;
use dashpot_fem::Mesh;

use crate::error::{IoError, Warning};

mod parse;
mod read;
pub mod sections;
mod write;

pub use write::{write_inp, write_inp_noted, InpFlavour, InpWriteOptions};

/// Parses deck text; `origin` names it in errors and warnings.
pub fn parse_inp(text: &str, origin: &str) -> Result<(Mesh, Vec<Warning>), IoError> {
    read::parse(text, origin)
}

/// Reads a deck file. Warnings (skipped harmless keywords) are logged with
/// `tracing::warn!`; use [`parse_inp`] to get them as values.
pub fn read_inp_file(path: &Path) -> Result<Mesh, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let origin = path.display().to_string();
    let text = deck_text(bytes, &origin)?;
    let (mesh, warnings) = parse_inp(&text, &origin)?;
    for w in &warnings {
        tracing::warn!("{w}");
    }
    Ok(mesh)
}

/// A deck's bytes as text; bytes that are not UTF-8 (a Latin-1 `é` or `Ø`
/// in a comment) are an error at their line and column.
fn deck_text(bytes: Vec<u8>, origin: &str) -> Result<String, IoError> {
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let before = &bytes[..at];
        let line = 1 + before.iter().filter(|&&b| b == b'\n').count();
        let column = 1 + before.iter().rev().take_while(|&&b| b != b'\n').count();
        IoError::Parse {
            file: origin.to_string(),
            line,
            message: format!(
                "byte 0x{:02X} at column {column} is not UTF-8 text (save the deck as ASCII or UTF-8)",
                bytes[at]
            ),
        }
    })
}

/// Writes `mesh` as a deck with default options, atomically.
pub fn write_inp_file(mesh: &Mesh, path: &Path) -> Result<(), IoError> {
    write_inp_file_with(mesh, path, &InpWriteOptions::default())
}

/// Writes `mesh` as a deck, atomically: nothing is left at `path` when a
/// mesh item cannot be expressed.
pub fn write_inp_file_with(
    mesh: &Mesh,
    path: &Path,
    opts: &InpWriteOptions,
) -> Result<(), IoError> {
    let text = write_inp(mesh, opts, &path.display().to_string())?;
    write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
        .map_err(|e| IoError::io(path, e))
}

#[cfg(test)]
mod tests;
