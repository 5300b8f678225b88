//! A model's vital statistics: what `dashpot info` prints and the report
//! quotes.
use dashpot_core::{sparse, SecondOrderSystem};
use serde::Serialize;

use crate::element;
use crate::mesh::{ElementKind, MassFormulation, Mesh};
use crate::rigid::rigid_body_vectors;

/// Counts, mass properties and supports of an assembled model.
#[derive(Clone, Debug, Serialize)]
pub struct ModelSummary {
    pub nodes: usize,
    pub truss_elements: usize,
    pub frame_elements: usize,
    pub point_masses: usize,
    pub springs_dashpots: usize,
    /// Springs/dashpots to ground (`b = None`) with a non-zero stiffness
    /// or damping.
    pub grounded_springs: usize,
    pub dofs: usize,
    /// Stored entries of the shared M/D/K pattern (both triangles).
    pub nnz: usize,
    pub mass_formulation: MassFormulation,
    /// Analytic total mass `Σ (ρA + μ) L + Σ m_point` (kg), from the mesh.
    pub total_mass: f64,
    /// Centre of that mass (m).
    pub centre_of_mass: [f64; 3],
    /// Rigid translational mass seen by the assembled M along x, y, z,
    /// `T_aᵀ M T_a` (equals `total_mass` for a free structure; smaller
    /// when supports remove DOFs carrying mass).
    pub assembled_mass: [f64; 3],
    /// Nodes and DOFs the supports remove (a support on a direction no
    /// element acts on removes none).
    pub supported_nodes: usize,
    pub constrained_dofs: usize,
    /// Named node sets and their sizes.
    pub node_sets: Vec<(String, usize)>,
}

impl ModelSummary {
    /// Summarises `mesh` and its assembly `sys`.
    pub fn of(mesh: &Mesh, sys: &SecondOrderSystem) -> ModelSummary {
        let (total_mass, centre_of_mass) = mass_properties(mesh);
        let r = rigid_body_vectors(mesh, &sys.dofs);
        let mut assembled_mass = [0.0; 3];
        let mut mr = vec![0.0; sys.n()];
        for a in 0..3 {
            sparse::sym_matvec(sys.M.as_ref(), &r[a], &mut mr);
            assembled_mass[a] = r[a].iter().zip(&mr).map(|(x, y)| x * y).sum();
        }
        let count = |k| mesh.elements.iter().filter(|e| e.kind == k).count();
        // a support counts where it removes a DOF: one on a direction no
        // element acts on (a truss node's rotation, the directions a deck
        // fixes beside a one-direction spring) removes nothing
        let acting = crate::assembly::acting_directions(mesh);
        let mut fixed: Vec<(usize, usize)> = mesh
            .supports
            .iter()
            .flat_map(|s| s.dirs.iter().map(move |d| (s.node, d.component())))
            .filter(|&(node, c)| acting[node] & (1 << c) != 0)
            .collect();
        fixed.sort_unstable();
        fixed.dedup();
        let mut supported: Vec<usize> = fixed.iter().map(|&(node, _)| node).collect();
        supported.dedup();
        ModelSummary {
            nodes: mesh.nodes.len(),
            truss_elements: count(ElementKind::Truss3d2),
            frame_elements: count(ElementKind::Frame3d2),
            point_masses: mesh.point_masses.len(),
            springs_dashpots: mesh.discretes.len(),
            // a link of k = 0 and c = 0 (a sweep's zero end) holds nothing
            grounded_springs: mesh
                .discretes
                .iter()
                .filter(|d| d.b.is_none() && (d.stiffness != 0.0 || d.damping != 0.0))
                .count(),
            dofs: sys.n(),
            nnz: sys.K.val().len(),
            mass_formulation: mesh.mass,
            total_mass,
            centre_of_mass,
            assembled_mass,
            supported_nodes: supported.len(),
            constrained_dofs: fixed.len(),
            node_sets: mesh
                .node_sets
                .iter()
                .map(|(k, v)| (k.clone(), v.len()))
                .collect(),
        }
    }
}

/// Total mass `Σ (ρA + μ) L + Σ m_point` and its centre (element mass at
/// the element midpoint). Skips items with undefined references.
pub fn mass_properties(mesh: &Mesh) -> (f64, [f64; 3]) {
    let mut total = 0.0;
    let mut moment = [0.0; 3];
    for e in &mesh.elements {
        let (Some(a), Some(b)) = (mesh.nodes.get(e.nodes[0]), mesh.nodes.get(e.nodes[1])) else {
            continue;
        };
        let Some(sec) = mesh.sections.get(e.section) else {
            continue;
        };
        let Some(mat) = mesh.materials.get(sec.material()) else {
            continue;
        };
        let (area, mu) = match sec {
            crate::mesh::Section::Truss {
                area,
                mass_per_length,
                ..
            }
            | crate::mesh::Section::Beam {
                area,
                mass_per_length,
                ..
            } => (*area, *mass_per_length),
        };
        let m = (mat.density * area + mu) * element::length(a.x, b.x);
        total += m;
        for c in 0..3 {
            moment[c] += m * 0.5 * (a.x[c] + b.x[c]);
        }
    }
    for p in &mesh.point_masses {
        let Some(n) = mesh.nodes.get(p.node) else {
            continue;
        };
        total += p.mass;
        for c in 0..3 {
            moment[c] += p.mass * n.x[c];
        }
    }
    let centre = if total > 0.0 {
        moment.map(|m| m / total)
    } else {
        [0.0; 3]
    };
    (total, centre)
}

impl std::fmt::Display for ModelSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "nodes            {}", self.nodes)?;
        writeln!(
            f,
            "elements         {} ({} frame, {} truss)",
            self.truss_elements + self.frame_elements,
            self.frame_elements,
            self.truss_elements
        )?;
        writeln!(f, "point masses     {}", self.point_masses)?;
        writeln!(f, "springs/dashpots {}", self.springs_dashpots)?;
        writeln!(f, "DOF              {}", self.dofs)?;
        writeln!(f, "nnz (M, D, K)    {}", self.nnz)?;
        writeln!(f, "mass matrix      {:?}", self.mass_formulation)?;
        writeln!(f, "total mass       {:.6e} kg", self.total_mass)?;
        writeln!(
            f,
            "centre of mass   ({:.4}, {:.4}, {:.4}) m",
            self.centre_of_mass[0], self.centre_of_mass[1], self.centre_of_mass[2]
        )?;
        writeln!(
            f,
            "rigid mass in M  ({:.6e}, {:.6e}, {:.6e}) kg",
            self.assembled_mass[0], self.assembled_mass[1], self.assembled_mass[2]
        )?;
        if self.supported_nodes == 0 && self.grounded_springs == 0 {
            writeln!(f, "supports         none (free-free)")?;
        } else if self.supported_nodes == 0 {
            writeln!(
                f,
                "supports         none ({} springs/dashpots to ground)",
                self.grounded_springs
            )?;
        } else {
            writeln!(
                f,
                "supports         {} nodes, {} DOF removed",
                self.supported_nodes, self.constrained_dofs
            )?;
        }
        if !self.node_sets.is_empty() {
            let list: Vec<String> = self
                .node_sets
                .iter()
                .map(|(k, n)| format!("{k} ({n})"))
                .collect();
            writeln!(f, "node sets        {}", list.join(", "))?;
        }
        Ok(())
    }
}
