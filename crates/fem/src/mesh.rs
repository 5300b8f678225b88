//! The mesh: nodes, elements, materials, sections, lumped items and
//! supports. This is the data every reader produces (`.toml` generator,
//! `.inp` deck) and every writer consumes (`.inp`, `.vtu`); assembly turns
//! it into matrices. It holds no matrices itself.
use std::collections::BTreeMap;

use dashpot_core::{Direction, NodeId};
use serde::{Deserialize, Serialize};

/// The largest Young's (or shear) modulus a reader accepts, in Pa: far
/// above any real material (diamond ≈ 1.2·10¹² Pa), far enough below
/// `f64::MAX` that `E A`, `E I / L³` and their sums in `K` stay finite.
pub const MAX_MODULUS: f64 = 1.0e30;

/// The longest element the assembly accepts, in m. A frame's bending
/// stiffness is `E I / L³`; beyond about 10¹⁰ m it underflows against the
/// axial term of the same matrix and the factorisation fails with a
/// message that names no element.
pub const MAX_ELEMENT_LENGTH: f64 = 1.0e10;

/// `|v|` without overflow or underflow of the squares (scaled by the
/// largest component): finite for every finite `v`, `+∞` only when the
/// true norm exceeds `f64::MAX`.
pub fn scaled_norm(v: [f64; 3]) -> f64 {
    let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * v.iter().map(|x| (x / m) * (x / m)).sum::<f64>().sqrt()
}

/// A node: user number and coordinates (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub id: NodeId,
    pub x: [f64; 3],
}

/// Linear elastic isotropic material (SI units: Pa, kg/m³).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    pub name: String,
    /// Young's modulus E.
    pub youngs_modulus: f64,
    /// Poisson's ratio ν (G = E / (2 (1 + ν))).
    pub poisson_ratio: f64,
    /// Density ρ.
    pub density: f64,
}

impl Material {
    /// Shear modulus G = E / (2 (1 + ν)).
    pub fn shear_modulus(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }
}

/// How a beam section's properties were given (kept so an `.inp` export can
/// write the section back the way it was read; the matrices only use the
/// derived `A, Iy, Iz, J`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum BeamShape {
    /// `*BEAM GENERAL SECTION` or a generator spec: properties given directly.
    General,
    /// Solid rectangle `a × b` (local 1 and 2 directions).
    Rect { a: f64, b: f64 },
    /// Solid circle of radius `r`.
    Circ { r: f64 },
    /// Thin-walled pipe: outer radius `r`, wall thickness `t`.
    Pipe { r: f64, t: f64 },
}

/// A cross-section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Section {
    /// Truss bar: axial only.
    Truss {
        material: usize,
        area: f64,
        /// Non-structural mass per unit length (kg/m), e.g. cable harness.
        mass_per_length: f64,
    },
    /// Euler–Bernoulli frame (6 DOF per node).
    Beam {
        material: usize,
        area: f64,
        /// Second moment about the local y (1) axis.
        iy: f64,
        /// Second moment about the local z (2) axis.
        iz: f64,
        /// Torsion constant.
        j: f64,
        /// Approximate direction of the local y (Abaqus n1) axis, in
        /// global coordinates; must not be parallel to the element axis.
        orientation: [f64; 3],
        /// Non-structural mass per unit length (kg/m): module contents,
        /// blanket mass on an array mast.
        mass_per_length: f64,
        shape: BeamShape,
    },
}

impl Section {
    /// The material index.
    pub fn material(&self) -> usize {
        match self {
            Section::Truss { material, .. } | Section::Beam { material, .. } => *material,
        }
    }
}

/// Element topology.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ElementKind {
    /// 2-node 3D truss bar (Abaqus T3D2): 3 translational DOF per node.
    Truss3d2,
    /// 2-node 3D Euler–Bernoulli frame (Abaqus B31 with shear neglected):
    /// 6 DOF per node.
    Frame3d2,
}

/// An element: user number, topology, node indices (into `Mesh::nodes`)
/// and section index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Element {
    pub id: u64,
    pub kind: ElementKind,
    pub nodes: [usize; 2],
    pub section: usize,
}

/// A point mass at a node, with optional rotary inertia about the global
/// axes (kg, kg·m²).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointMass {
    pub node: usize,
    pub mass: f64,
    pub inertia: Option<[f64; 3]>,
}

/// A discrete spring and/or dashpot acting on one DOF direction: from node
/// `a` to ground (`b = None`) or between nodes `a` and `b` (same direction
/// at both ends).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Discrete {
    pub a: usize,
    pub b: Option<usize>,
    pub dir: Direction,
    /// Spring stiffness (N/m or N·m/rad).
    pub stiffness: f64,
    /// Dashpot coefficient (N·s/m or N·m·s/rad).
    pub damping: f64,
}

/// Fixed DOFs of a node (removed from the DOF numbering).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Support {
    pub node: usize,
    pub dirs: Vec<Direction>,
}

/// Consistent or lumped element mass, chosen per model.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MassFormulation {
    #[default]
    Consistent,
    Lumped,
}

/// Rayleigh damping `D = α M + β K` (added to discrete dashpots).
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rayleigh {
    pub alpha: f64,
    pub beta: f64,
}

/// A complete structural model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    pub nodes: Vec<Node>,
    pub elements: Vec<Element>,
    pub materials: Vec<Material>,
    pub sections: Vec<Section>,
    pub point_masses: Vec<PointMass>,
    pub discretes: Vec<Discrete>,
    pub supports: Vec<Support>,
    /// Named node sets (indices into `nodes`), e.g. actuator locations.
    pub node_sets: BTreeMap<String, Vec<usize>>,
    /// Named element sets (indices into `elements`).
    pub element_sets: BTreeMap<String, Vec<usize>>,
    pub mass: MassFormulation,
    pub rayleigh: Option<Rayleigh>,
}

impl Mesh {
    /// Index of the node with user number `id`.
    pub fn node_index(&self, id: NodeId) -> Option<usize> {
        // meshes are usually numbered 1..n in order; fall back to a scan
        let guess = id.checked_sub(1).map(|g| g as usize);
        if let Some(g) = guess {
            if self.nodes.get(g).is_some_and(|n| n.id == id) {
                return Some(g);
            }
        }
        self.nodes.iter().position(|n| n.id == id)
    }
}
