//! TOML generator specs: a `[chain]` (spring–mass chain, the paper's
//! Examples 1–4) or a `[station]` (parametric space station), plus the
//! model-wide `mass = "consistent" | "lumped"` and `[rayleigh]`.
//!
//! Every table denies unknown keys; every error is reported as
//! `FILE:LINE:COL: message` (the format of `models/README.md`, which
//! documents every key).
//!
//! ```
//! use dashpot_fem::spec::parse_spec;
//! let text = "[chain]\nmasses = [1.0]\n[[chain.link]]\na = 1\nk = 1.0\nkk = 2\n";
//! let err = parse_spec(text, "bad.toml").unwrap_err().to_string();
//! assert!(err.starts_with("bad.toml:6:1:"), "{err}");
//! assert!(err.contains("kk"), "{err}");
//! ```
use std::ops::Range;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::error::{FemError, Result};
use crate::generate;
use crate::mesh::{MassFormulation, Mesh, Rayleigh};

/// Reads and generates the mesh of a spec file (`origin` in messages is
/// the path as given).
pub fn load_spec_file(path: &Path) -> Result<Mesh> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| FemError::Io {
        file: file.clone(),
        source,
    })?;
    parse_spec(&text, &file)
}

/// Parses spec `text` and generates its mesh; `origin` (a file name)
/// prefixes every error message.
pub fn parse_spec(text: &str, origin: &str) -> Result<Mesh> {
    let spec = read_keys(text, origin)?;
    let ctx = Ctx { file: origin, text };
    let mut mesh = match (&spec.station, &spec.chain) {
        (Some(s), None) => generate::station::generate(&ctx, s)?,
        (None, Some(c)) => generate::chain::generate(&ctx, c)?,
        (Some(_), Some(_)) => {
            return Err(ctx.err(
                0..0,
                "a spec has either a [station] or a [chain] table, not both",
            ))
        }
        (None, None) => return Err(ctx.err(0..0, "a spec needs a [station] or a [chain] table")),
    };
    mesh.mass = spec.mass.unwrap_or_default();
    if let Some(r) = &spec.rayleigh {
        let alpha = ctx.nonneg(&r.alpha, "rayleigh.alpha")?;
        let beta = ctx.nonneg(&r.beta, "rayleigh.beta")?;
        mesh.rayleigh = Some(Rayleigh { alpha, beta });
    }
    Ok(mesh)
}

/// Checks spec `text` against the spec's keys and value types only, as
/// [`parse_spec`] reads them, without generating the mesh (for a batch
/// that checks its sweep keys before running every case).
pub fn check_keys(text: &str, origin: &str) -> Result<()> {
    read_keys(text, origin).map(|_| ())
}

/// The spec's tables as written, an error at the offending key's line.
fn read_keys(text: &str, origin: &str) -> Result<SpecFile> {
    toml::from_str(text).map_err(|e| {
        let offset = e.span().map(|s| s.start).unwrap_or(0);
        FemError::spec_at(origin, text, offset, e.message().trim().to_string())
    })
}

/// Error context: the file name and text, to turn spans into lines.
pub(crate) struct Ctx<'a> {
    pub file: &'a str,
    pub text: &'a str,
}

impl Ctx<'_> {
    pub fn err(&self, span: Range<usize>, message: impl Into<String>) -> FemError {
        FemError::spec_at(self.file, self.text, span.start, message)
    }

    /// The value, if finite and `> 0`.
    pub fn pos(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x > 0.0 && x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(v.span(), format!("{key} = {x} must be positive (a zero or negative size would give zero-length members)")))
        }
    }

    /// The value, if finite and `>= 0`.
    pub fn nonneg(&self, v: &Spanned<f64>, key: &str) -> Result<f64> {
        let x = *v.get_ref();
        if x >= 0.0 && x.is_finite() {
            Ok(x)
        } else {
            Err(self.err(v.span(), format!("{key} = {x} must be non-negative")))
        }
    }

    /// The count, if `>= 1`.
    pub fn count(&self, v: &Spanned<usize>, key: &str) -> Result<usize> {
        let x = *v.get_ref();
        if x >= 1 {
            Ok(x)
        } else {
            Err(self.err(v.span(), format!("{key} = {x} must be at least 1")))
        }
    }
}

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// `"consistent"` (default) or `"lumped"`.
    pub mass: Option<MassFormulation>,
    pub rayleigh: Option<RayleighSpec>,
    pub station: Option<StationSpec>,
    pub chain: Option<ChainSpec>,
}

/// `[rayleigh]`: `D = α M + β K`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RayleighSpec {
    #[serde(default = "zero")]
    pub alpha: Spanned<f64>,
    #[serde(default = "zero")]
    pub beta: Spanned<f64>,
}

fn zero() -> Spanned<f64> {
    Spanned::new(0..0, 0.0)
}

/// `[chain]`: masses `m_i` (node `i`, 1-based, DOF ux) and links.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// Masses in kg; mass `i` is node `i` at `x = (i − 1) · spacing`.
    pub masses: Spanned<Vec<Spanned<f64>>>,
    /// Node spacing along x (m), for drawings and exports only.
    pub spacing: Option<Spanned<f64>>,
    /// Springs / dashpots.
    #[serde(default)]
    pub link: Vec<LinkSpec>,
}

/// `[[chain.link]]`: a spring `k` and/or dashpot `c` from mass `a` to mass
/// `b`, or to ground when `b` is absent.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    pub a: Spanned<usize>,
    pub b: Option<Spanned<usize>>,
    #[serde(default = "zero")]
    pub k: Spanned<f64>,
    #[serde(default = "zero")]
    pub c: Spanned<f64>,
}

/// A circular tube `[..tube]` (thin or thick walled pipe).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TubeSpec {
    /// Outer radius (m).
    pub radius: Spanned<f64>,
    /// Wall thickness (m), at most the radius.
    pub thickness: Spanned<f64>,
}

/// `[station.material]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    pub youngs_modulus: Spanned<f64>,
    pub poisson_ratio: Spanned<f64>,
    pub density: Spanned<f64>,
}

/// `[station]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationSpec {
    /// Backbone bays along x.
    pub bays: Spanned<usize>,
    /// Bay length (m).
    pub bay_length: Spanned<f64>,
    /// Side of the square backbone section (m).
    pub width: Spanned<f64>,
    /// Frame elements per member (default 1).
    pub refine: Option<Spanned<usize>>,
    /// Longest frame element (m): a member of length `L` is split into
    /// `max(refine, ⌈L / element_size⌉)` elements, so short members (struts,
    /// module segments) are not cut into needlessly short elements.
    pub element_size: Option<Spanned<f64>>,
    pub material: Option<MaterialSpec>,
    /// Backbone member tube (default r = 0.1 m, t = 4 mm).
    pub backbone_tube: Option<TubeSpec>,
    #[serde(default)]
    pub module: Vec<ModuleSpec>,
    #[serde(default)]
    pub wing: Vec<WingSpec>,
    #[serde(default)]
    pub radiator: Vec<RadiatorSpec>,
    #[serde(default)]
    pub docking: Vec<DockingSpec>,
    #[serde(default)]
    pub support: Vec<SupportSpec>,
}

/// `[[station.module]]`: a pressurised module, a beam along the outward
/// normal of a backbone face, hung from the face by four struts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuleSpec {
    pub name: Option<Spanned<String>>,
    /// Bay (1..=bays) whose face carries the module.
    pub bay: Spanned<usize>,
    /// Face: "+y", "-y", "+z", "-z".
    pub side: Spanned<String>,
    pub length: Spanned<f64>,
    pub radius: Spanned<f64>,
    pub thickness: Spanned<f64>,
    /// Contents mass (kg), spread uniformly along the module.
    pub contents_mass: Option<Spanned<f64>>,
    /// Members along the module (default 4), each refined.
    pub segments: Option<Spanned<usize>>,
    /// Distance of the module root from the face (default 1 m).
    pub standoff: Option<Spanned<f64>>,
}

/// `[[station.wing]]`: a solar-array wing, a ladder of two masts with
/// rungs, rooted at the two corners of a backbone end face.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WingSpec {
    pub name: Option<Spanned<String>>,
    /// Backbone end: "a" (x = −L/2) or "b" (x = +L/2).
    pub end: Spanned<String>,
    pub side: Spanned<String>,
    pub length: Spanned<f64>,
    /// Ladder panels along the span (default 6).
    pub panels: Option<Spanned<usize>>,
    /// Blanket mass (kg), spread on the two masts.
    pub blanket_mass: Option<Spanned<f64>>,
    /// Mast tube (default r = 0.06 m, t = 2 mm).
    pub mast: Option<TubeSpec>,
}

/// `[[station.radiator]]`: a radiator panel, a ladder rooted at one
/// corner of a face at both ends of a bay.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadiatorSpec {
    pub name: Option<Spanned<String>>,
    pub bay: Spanned<usize>,
    pub side: Spanned<String>,
    pub length: Spanned<f64>,
    pub panels: Option<Spanned<usize>>,
    /// Panel mass (kg), spread on the two masts.
    pub panel_mass: Option<Spanned<f64>>,
    pub mast: Option<TubeSpec>,
}

/// `[[station.docking]]`: a docked vehicle, a point mass (and optional
/// rotary inertia) shared equally by the nodes of a node set.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DockingSpec {
    pub at: Spanned<String>,
    pub mass: Spanned<f64>,
    /// Rotary inertia about global x, y, z through the node (kg·m²).
    pub inertia: Option<Spanned<[f64; 3]>>,
}

/// `[[station.support]]`: fixes directions of every node of a node set.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupportSpec {
    pub at: Spanned<String>,
    /// Directions ("ux" … "rz"); default all six.
    pub dirs: Option<Vec<Spanned<String>>>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::line_col;

    #[test]
    fn integers_are_accepted_where_reals_are_expected() {
        let mesh = parse_spec(
            "[station]\nbays = 2\nbay_length = 5\nwidth = 4\n[[station.docking]]\nat = \"backbone_end_b\"\nmass = 400\n",
            "int.toml",
        )
        .unwrap();
        assert_eq!(mesh.nodes[4].x[0] - mesh.nodes[0].x[0], 5.0);
        assert_eq!(mesh.point_masses.len(), 4);
        assert!(mesh.point_masses.iter().all(|p| p.mass == 100.0));
        let chain = parse_spec(
            "[chain]\nmasses = [1, 2]\n[[chain.link]]\na = 1\nb = 2\nk = 3\n",
            "c.toml",
        )
        .unwrap();
        assert_eq!(chain.point_masses[1].mass, 2.0);
        assert_eq!(chain.discretes[0].stiffness, 3.0);
    }

    #[test]
    fn line_and_column_are_one_based_and_count_characters() {
        let text = "ab\nçd = 1\n";
        assert_eq!(line_col(text, 0), (1, 1));
        assert_eq!(line_col(text, 3), (2, 1));
        // 'ç' is two bytes; 'd' is the second character
        assert_eq!(line_col(text, 5), (2, 2));
    }

    #[test]
    fn model_wide_keys_are_applied() {
        let mesh = parse_spec(
            "mass = \"lumped\"\n[rayleigh]\nalpha = 0.5\n[chain]\nmasses = [1.0]\n[[chain.link]]\na = 1\nk = 1.0\n",
            "m.toml",
        )
        .unwrap();
        assert_eq!(mesh.mass, MassFormulation::Lumped);
        assert_eq!(
            mesh.rayleigh,
            Some(Rayleigh {
                alpha: 0.5,
                beta: 0.0
            })
        );
        let err = parse_spec(
            "[rayleigh]\nalpha = -1.0\n[chain]\nmasses = [1.0]\n[[chain.link]]\na = 1\n",
            "r.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(err.starts_with("r.toml:2:9:"), "{err}");
    }
}
