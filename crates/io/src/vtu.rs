//! VTK XML output (ParaView): the mesh as an `UnstructuredGrid` (`.vtu`)
//! with nodal vector fields, and `.pvd` collections of such files (a mode
//! sequence, a time history).
//!
//! Cells: every element is a `VTK_LINE` (type 3) between its two nodes;
//! every point mass is a `VTK_VERTEX` (type 1) at its node. Cell data
//! `element_id` (user number, or the mass's index for vertices), `kind`
//! (0 truss, 1 frame, 2 point mass) and `section`. Point data `node_id`
//! and every field passed in, as 3-component `Float64` vectors (use
//! ParaView's *Warp By Vector* on a mode shape).
//!
//! ```
//! use dashpot_fem::{Mesh, Node};
//! let mut mesh = Mesh::default();
//! mesh.nodes.push(Node { id: 1, x: [0.0, 0.0, 0.0] });
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("one.vtu");
//! dashpot_io::vtu::write_vtu_file(&mesh, &[("u", vec![[1.0, 0.0, 0.0]])], &path).unwrap();
//! assert!(std::fs::read_to_string(&path).unwrap().contains("NumberOfPoints=\"1\""));
//! ```
use std::io::Write;
use std::path::{Path, PathBuf};

use dashpot_core::atomic::write_atomic;
use dashpot_core::{Direction, DofMap};
use dashpot_fem::{ElementKind, Mesh};

use crate::error::IoError;

/// VTK cell type of a 2-node line.
pub const VTK_LINE: u8 = 3;
/// VTK cell type of a single point.
pub const VTK_VERTEX: u8 = 1;

/// Writes `mesh` with the nodal vector `point_fields` (one `[f64; 3]` per
/// node, in `mesh.nodes` order) as an ASCII VTK XML UnstructuredGrid.
/// A field of the wrong length is an error naming the field.
pub fn write_vtu_file(
    mesh: &Mesh,
    point_fields: &[(&str, Vec<[f64; 3]>)],
    path: &Path,
) -> Result<(), IoError> {
    check_point_fields(mesh, point_fields, path)?;
    write_atomic(path, |w| write_vtu(w, mesh, point_fields)).map_err(|e| IoError::io(path, e))
}

/// Refuses, naming the field and `path` (the file it is for), a point
/// field without one value per node.
pub fn check_point_fields(
    mesh: &Mesh,
    point_fields: &[(&str, Vec<[f64; 3]>)],
    path: &Path,
) -> Result<(), IoError> {
    let n = mesh.nodes.len();
    for (name, f) in point_fields {
        if f.len() != n {
            return Err(IoError::Export {
                path: path.display().to_string(),
                what: format!(
                    "point field '{name}': it has {} values for {n} nodes",
                    f.len()
                ),
            });
        }
    }
    Ok(())
}

/// The `.vtu` document of [`write_vtu_file`] into `w` (the fields checked
/// by [`check_point_fields`]): for a file that is one of several written
/// as one output (`dashpot_core::atomic::Staged`).
pub fn write_vtu(
    w: &mut impl Write,
    mesh: &Mesh,
    point_fields: &[(&str, Vec<[f64; 3]>)],
) -> std::io::Result<()> {
    let n = mesh.nodes.len();
    let ncells = mesh.elements.len() + mesh.point_masses.len();
    writeln!(w, r#"<?xml version="1.0"?>"#)?;
    writeln!(
        w,
        r#"<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">"#
    )?;
    writeln!(w, "<UnstructuredGrid>")?;
    writeln!(
        w,
        r#"<Piece NumberOfPoints="{n}" NumberOfCells="{ncells}">"#
    )?;
    writeln!(w, "<PointData>")?;
    writeln!(
        w,
        r#"<DataArray type="Int64" Name="node_id" format="ascii">"#
    )?;
    for node in &mesh.nodes {
        writeln!(w, "{}", node.id)?;
    }
    writeln!(w, "</DataArray>")?;
    for (name, f) in point_fields {
        writeln!(
            w,
            r#"<DataArray type="Float64" Name="{}" NumberOfComponents="3" format="ascii">"#,
            xml_escape(name)
        )?;
        for v in f {
            writeln!(w, "{:e} {:e} {:e}", v[0], v[1], v[2])?;
        }
        writeln!(w, "</DataArray>")?;
    }
    writeln!(w, "</PointData>")?;
    writeln!(w, "<CellData>")?;
    writeln!(
        w,
        r#"<DataArray type="Int64" Name="element_id" format="ascii">"#
    )?;
    for e in &mesh.elements {
        writeln!(w, "{}", e.id)?;
    }
    for k in 0..mesh.point_masses.len() {
        writeln!(w, "{k}")?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(w, r#"<DataArray type="Int32" Name="kind" format="ascii">"#)?;
    for e in &mesh.elements {
        let k = match e.kind {
            ElementKind::Truss3d2 => 0,
            ElementKind::Frame3d2 => 1,
        };
        writeln!(w, "{k}")?;
    }
    for _ in &mesh.point_masses {
        writeln!(w, "2")?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(
        w,
        r#"<DataArray type="Int32" Name="section" format="ascii">"#
    )?;
    for e in &mesh.elements {
        writeln!(w, "{}", e.section)?;
    }
    for _ in &mesh.point_masses {
        writeln!(w, "-1")?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(w, "</CellData>")?;
    writeln!(w, "<Points>")?;
    writeln!(
        w,
        r#"<DataArray type="Float64" Name="Points" NumberOfComponents="3" format="ascii">"#
    )?;
    for node in &mesh.nodes {
        writeln!(w, "{:e} {:e} {:e}", node.x[0], node.x[1], node.x[2])?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(w, "</Points>")?;
    writeln!(w, "<Cells>")?;
    writeln!(
        w,
        r#"<DataArray type="Int64" Name="connectivity" format="ascii">"#
    )?;
    for e in &mesh.elements {
        writeln!(w, "{} {}", e.nodes[0], e.nodes[1])?;
    }
    for pm in &mesh.point_masses {
        writeln!(w, "{}", pm.node)?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(
        w,
        r#"<DataArray type="Int64" Name="offsets" format="ascii">"#
    )?;
    let mut off = 0usize;
    for _ in &mesh.elements {
        off += 2;
        writeln!(w, "{off}")?;
    }
    for _ in &mesh.point_masses {
        off += 1;
        writeln!(w, "{off}")?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(w, r#"<DataArray type="UInt8" Name="types" format="ascii">"#)?;
    for _ in &mesh.elements {
        writeln!(w, "{VTK_LINE}")?;
    }
    for _ in &mesh.point_masses {
        writeln!(w, "{VTK_VERTEX}")?;
    }
    writeln!(w, "</DataArray>")?;
    writeln!(w, "</Cells>")?;
    writeln!(w, "</Piece>")?;
    writeln!(w, "</UnstructuredGrid>")?;
    writeln!(w, "</VTKFile>")?;
    Ok(())
}

/// Writes a ParaView collection (`.pvd`) listing `(index, file)` pairs, the
/// index being a time, a mode number or a frequency. Files inside the
/// `.pvd`'s folder are written relative to it, so the set can be moved.
pub fn write_pvd_file(entries: &[(f64, PathBuf)], path: &Path) -> Result<(), IoError> {
    write_atomic(path, |w| write_pvd(w, entries, path)).map_err(|e| IoError::io(path, e))
}

/// The `.pvd` document of [`write_pvd_file`] for the collection file
/// `path` (the entries' files are named relative to its folder) into `w`.
pub fn write_pvd(
    w: &mut impl Write,
    entries: &[(f64, PathBuf)],
    path: &Path,
) -> std::io::Result<()> {
    let base = path.parent().unwrap_or(Path::new(""));
    writeln!(w, r#"<?xml version="1.0"?>"#)?;
    writeln!(
        w,
        r#"<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">"#
    )?;
    writeln!(w, "<Collection>")?;
    for (t, file) in entries {
        let rel = file.strip_prefix(base).unwrap_or(file);
        writeln!(
            w,
            r#"<DataSet timestep="{t:e}" group="" part="0" file="{}"/>"#,
            xml_escape(&rel.to_string_lossy())
        )?;
    }
    writeln!(w, "</Collection>")?;
    writeln!(w, "</VTKFile>")?;
    Ok(())
}

/// The nodal translations `(ux, uy, uz)` of a DOF vector, one per node of
/// `mesh` in order: `u_n[d] = vector[dofs.index_of(n, d)]`, or 0 where the
/// DOF does not exist (fixed by a support, or an internal DOF elsewhere).
///
/// # Panics
/// If `vector.len() != dofs.len()` (a caller bug, not a user error).
pub fn nodal_field(mesh: &Mesh, dofs: &DofMap, vector: &[f64]) -> Vec<[f64; 3]> {
    assert_eq!(vector.len(), dofs.len(), "DOF vector length");
    mesh.nodes
        .iter()
        .map(|node| {
            let mut u = [0.0; 3];
            for (c, d) in [Direction::Ux, Direction::Uy, Direction::Uz]
                .into_iter()
                .enumerate()
            {
                if let Some(i) = dofs.index_of(node.id, d) {
                    u[c] = vector[i];
                }
            }
            u
        })
        .collect()
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::Dof;
    use dashpot_fem::{Element, Material, Node, PointMass, Section};

    fn mesh() -> Mesh {
        let mut m = Mesh::default();
        for (i, x) in [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.5]]
            .into_iter()
            .enumerate()
        {
            m.nodes.push(Node {
                id: 10 + i as u64,
                x,
            });
        }
        m.materials.push(Material {
            name: "al".into(),
            youngs_modulus: 70e9,
            poisson_ratio: 0.3,
            density: 2700.0,
        });
        m.sections.push(Section::Truss {
            material: 0,
            area: 1e-4,
            mass_per_length: 0.0,
        });
        m.elements.push(Element {
            id: 5,
            kind: ElementKind::Truss3d2,
            nodes: [0, 1],
            section: 0,
        });
        m.elements.push(Element {
            id: 6,
            kind: ElementKind::Truss3d2,
            nodes: [1, 2],
            section: 0,
        });
        m.point_masses.push(PointMass {
            node: 2,
            mass: 3.0,
            inertia: None,
        });
        m
    }

    /// Pulls the whitespace-separated numbers of the DataArray `name`.
    fn array(text: &str, name: &str) -> Vec<f64> {
        let key = format!("Name=\"{name}\"");
        let start = text.find(&key).unwrap();
        let body = &text[start..];
        let body = &body[body.find('>').unwrap() + 1..body.find("</DataArray>").unwrap()];
        body.split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect()
    }

    #[test]
    fn vtu_lists_points_lines_vertices_and_fields() {
        let m = mesh();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.vtu");
        let field = vec![[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [-1.5e-7, 0.25, 9.0]];
        write_vtu_file(&m, &[("mode", field.clone())], &p).unwrap();
        let t = std::fs::read_to_string(&p).unwrap();
        assert!(t.contains(r#"NumberOfPoints="3" NumberOfCells="3""#));
        assert_eq!(array(&t, "connectivity"), vec![0.0, 1.0, 1.0, 2.0, 2.0]);
        assert_eq!(array(&t, "offsets"), vec![2.0, 4.0, 5.0]);
        assert_eq!(array(&t, "types"), vec![3.0, 3.0, 1.0]);
        assert_eq!(array(&t, "node_id"), vec![10.0, 11.0, 12.0]);
        let pts = array(&t, "Points");
        assert_eq!(&pts[6..9], &[1.0, 2.0, 0.5]);
        let f = array(&t, "mode");
        assert_eq!(f, field.iter().flatten().copied().collect::<Vec<_>>());
        // well-formed: every opened DataArray is closed
        assert_eq!(
            t.matches("<DataArray").count(),
            t.matches("</DataArray>").count()
        );
    }

    #[test]
    fn vtu_rejects_a_field_of_the_wrong_length() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.vtu");
        let err = write_vtu_file(&mesh(), &[("short", vec![[0.0; 3]])], &p).unwrap_err();
        assert!(err.to_string().contains("short"), "{err}");
        assert!(!p.exists());
    }

    #[test]
    fn pvd_paths_are_relative_to_the_collection() {
        let dir = tempfile::tempdir().unwrap();
        let entries = vec![
            (1.0, dir.path().join("mode_1.vtu")),
            (2.0, PathBuf::from("/elsewhere/mode_2.vtu")),
        ];
        let p = dir.path().join("modes.pvd");
        write_pvd_file(&entries, &p).unwrap();
        let t = std::fs::read_to_string(&p).unwrap();
        assert!(
            t.contains(r#"timestep="1e0" group="" part="0" file="mode_1.vtu""#),
            "{t}"
        );
        assert!(t.contains(r#"file="/elsewhere/mode_2.vtu""#));
    }

    #[test]
    fn nodal_field_picks_translations_and_zero_fills() {
        let m = mesh();
        let mut dofs = DofMap::new();
        dofs.push(Dof::Node {
            node: 11,
            dir: Direction::Uy,
        });
        dofs.push(Dof::Node {
            node: 10,
            dir: Direction::Ux,
        });
        dofs.push(Dof::Node {
            node: 11,
            dir: Direction::Rz,
        });
        dofs.push(Dof::Internal {
            label: "xc1".into(),
        });
        dofs.push(Dof::Node {
            node: 12,
            dir: Direction::Uz,
        });
        let f = nodal_field(&m, &dofs, &[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(f, vec![[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 5.0]]);
    }
}
