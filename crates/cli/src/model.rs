//! Loading a MODEL argument: a `.toml` generator spec or an `.inp` deck,
//! into a mesh and then an assembled second-order system.
use std::path::Path;

use anyhow::{bail, Context};
use dashpot_core::{Direction, SecondOrderSystem};
use dashpot_fem::{MassFormulation, Mesh};

/// Reads a model file into a mesh, by extension.
pub fn load_mesh(path: &Path) -> anyhow::Result<Mesh> {
    // a folder got "unknown model format" (or, named `*.toml`, "cannot
    // read: Is a directory")
    if path.is_dir() {
        bail!(
            "{}: is a folder; MODEL is a file (a .toml generator spec or an .inp deck)",
            path.display()
        );
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mesh = match ext.as_str() {
        "toml" => dashpot_fem::spec::load_spec_file(path)?,
        "inp" => dashpot_io::inp::read_inp_file(path)?,
        _ => bail!(
            "{}: unknown model format (expected a .toml generator spec or an .inp deck)",
            path.display()
        ),
    };
    // before assembly, where a model too large for the machine would be
    // killed without a word; a numbering error is assembly's to report
    if let Ok(num) = dashpot_fem::assembly::DofNumbering::of(&mesh) {
        crate::memory::check(path, num.n);
    }
    Ok(mesh)
}

/// Reads and assembles a model; `mass` overrides the file's mass
/// formulation when given.
pub fn load_system(
    path: &Path,
    mass: Option<MassFormulation>,
) -> anyhow::Result<(Mesh, SecondOrderSystem)> {
    let mut mesh = load_mesh(path)?;
    if let Some(m) = mass {
        mesh.mass = m;
    }
    let sys = dashpot_fem::assembly::assemble(&mesh)
        .with_context(|| format!("{}: assembly failed", path.display()))?;
    Ok((mesh, sys))
}

/// The mesh's named node sets as user node numbers, the form controller
/// specs resolve their ports against.
pub fn node_sets(mesh: &Mesh) -> dashpot_control::spec::NodeSets {
    mesh.node_sets
        .iter()
        .map(|(name, idx)| {
            (
                name.clone(),
                idx.iter().map(|&i| mesh.nodes[i].id).collect(),
            )
        })
        .collect()
}

/// The node a user names on the command line (the `NODE` of `NODE:DIR`):
/// a node number, or the name of a node set that holds exactly one node
/// (the generator names e.g. `lab_end`, `hab_root`). A set of several
/// nodes is refused with their numbers listed, so the user can pick one.
pub fn resolve_node(mesh: &Mesh, text: &str) -> anyhow::Result<dashpot_core::NodeId> {
    let text = text.trim();
    if let Ok(id) = text.parse::<dashpot_core::NodeId>() {
        if mesh.node_index(id).is_none() {
            bail!("node {id} does not exist in the model");
        }
        return Ok(id);
    }
    match mesh.node_sets.get(text) {
        Some(idx) if idx.len() == 1 => Ok(mesh.nodes[idx[0]].id),
        Some(idx) => {
            let ids: Vec<String> = idx
                .iter()
                .take(12)
                .map(|&i| mesh.nodes[i].id.to_string())
                .collect();
            bail!(
                "node set '{text}' holds {} nodes ({}{}): name one node by its number",
                idx.len(),
                ids.join(", "),
                if idx.len() > ids.len() { ", …" } else { "" }
            )
        }
        None => {
            let sets: Vec<&str> = mesh.node_sets.keys().map(String::as_str).collect();
            bail!(
                "'{text}' is neither a node number nor a node set of the model{}",
                if sets.is_empty() {
                    " (it has no node sets)".to_string()
                } else {
                    format!(" (node sets: {})", sets.join(", "))
                }
            )
        }
    }
}

/// The DOF a user names as `NODE:DIR` (already split at the colon): the
/// node by [`resolve_node`], the direction, and its index in `sys`'s DOF
/// map; the error of a constrained or absent direction lists the node's
/// free DOFs.
pub fn node_dof(
    mesh: &Mesh,
    sys: &SecondOrderSystem,
    node: &str,
    dir: &str,
) -> anyhow::Result<(dashpot_core::NodeId, Direction, usize)> {
    let id = resolve_node(mesh, node)?;
    let dir = Direction::parse(dir)
        .with_context(|| format!("'{dir}' is not a direction (ux, uy, uz, rx, ry, rz)"))?;
    let Some(index) = sys.dofs.index_of(id, dir) else {
        let free: Vec<String> = sys
            .dofs
            .free_directions(id)
            .iter()
            .map(|d| d.to_string())
            .collect();
        bail!(
            "node {id} has no free {dir} DOF (constrained, or the element type has none; its free DOFs: {})",
            if free.is_empty() {
                "none".to_string()
            } else {
                free.join(", ")
            }
        );
    };
    Ok((id, dir, index))
}

/// `plant` instrumented for the controller spec at `controller` (ports
/// resolved against the mesh's node sets), the controller, and the closed
/// loop `(Mt, Dt, Kt)`; errors name the controller file and the `model`.
pub fn close_with_controller_file(
    mesh: &Mesh,
    plant: SecondOrderSystem,
    controller: &Path,
    model: &Path,
) -> anyhow::Result<(
    SecondOrderSystem,
    dashpot_control::Controller,
    SecondOrderSystem,
)> {
    let spec = dashpot_control::spec::load_controller_file(controller, &node_sets(mesh))?;
    let (plant, c) = spec.build(plant).with_context(|| {
        format!(
            "{}: controller does not fit {}",
            controller.display(),
            model.display()
        )
    })?;
    let closed = dashpot_control::close_loop(&plant, &c)
        .with_context(|| format!("{}: cannot close the loop", controller.display()))?;
    Ok((plant, c, closed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_node_set_names_its_node_and_a_number_names_itself() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/station_small.toml");
        let mesh = load_mesh(&root).unwrap();
        let lab_end = mesh.node_sets["lab_end"][0];
        let id = mesh.nodes[lab_end].id;
        assert_eq!(resolve_node(&mesh, "lab_end").unwrap(), id);
        assert_eq!(resolve_node(&mesh, &format!(" {id} ")).unwrap(), id);
        let two = &mesh.node_sets["wing1_tip"];
        let err = resolve_node(&mesh, "wing1_tip").unwrap_err().to_string();
        for &i in two {
            assert!(err.contains(&mesh.nodes[i].id.to_string()), "{err}");
        }
        let missing = mesh.nodes.iter().map(|n| n.id).max().unwrap() + 1;
        assert!(resolve_node(&mesh, &missing.to_string()).is_err());
    }
}
