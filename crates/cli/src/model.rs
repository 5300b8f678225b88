//! Loading a MODEL argument: a `.toml` generator spec or an `.inp` deck,
//! into a mesh and then an assembled second-order system.
use std::path::Path;

use anyhow::{bail, Context};
use dashpot_core::SecondOrderSystem;
use dashpot_fem::{MassFormulation, Mesh};

/// Reads a model file into a mesh, by extension.
pub fn load_mesh(path: &Path) -> anyhow::Result<Mesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "toml" => Ok(dashpot_fem::spec::load_spec_file(path)?),
        "inp" => Ok(dashpot_io::inp::read_inp_file(path)?),
        _ => bail!(
            "{}: unknown model format (expected a .toml generator spec or an .inp deck)",
            path.display()
        ),
    }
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
