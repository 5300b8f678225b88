//! VTK's own reader opens what `dashpot modes --vtu` writes: every mode
//! shape `.vtu` listed by the `.pvd` collection is read with
//! `vtkXMLUnstructuredGridReader` (the VTK Python wheel, the reader
//! ParaView uses for `.vtu`) without a VTK error, and what it reads is
//! what dashpot wrote: the point count and coordinates are the mesh's
//! nodes, the cells are its elements (VTK_LINE with the element's two
//! nodes) and point masses (VTK_VERTEX), the array names are exactly
//! `node_id`, `mode_shape` (3 components) and `element_id`, `kind`,
//! `section`, and every value equals the one in the file's text (parsed
//! here independently with roxmltree; integers exactly, reals to 2 ulp —
//! VTK's ASCII parser is not correctly rounded).
//!
//! The VTK wheel has no `.pvd` reader (ParaView's `vtkPVDReader` is not
//! part of VTK), so the collection is parsed the way that reader does it:
//! `DataSet` entries with `timestep` and a `file` relative to the `.pvd`;
//! the test checks the timesteps are the mode numbers in order and that
//! every file resolves and opens.
//!
//! Skipped only when no python3 with `vtk` is found and
//! `DASHPOT_REQUIRE_EXTERNAL` is unset; fails when it is `1`.
mod cli_common;
mod io_common;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use dashpot_fem::spec::load_spec_file;
use io_common::{external_required, read, root};

fn python_with_vtk() -> Option<&'static str> {
    ["python3", "/usr/bin/python3", "python"]
        .into_iter()
        .find(|p| {
            Command::new(p)
                .args([
                    "-c",
                    "from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader",
                ])
                .output()
                .is_ok_and(|o| o.status.success())
        })
}

/// Reads the `.pvd` (argv[1]) and every `.vtu` it lists with VTK; prints
/// one JSON document with what VTK saw.
const SCRIPT: &str = r#"
import sys, os, json
import xml.etree.ElementTree as ET
from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader
from vtkmodules.vtkCommonCore import vtkCommand
from vtkmodules.util.numpy_support import vtk_to_numpy

pvd = sys.argv[1]
root = ET.parse(pvd).getroot()
assert root.get("type") == "Collection", root.get("type")
out = []
for ds in root.iter("DataSet"):
    path = os.path.join(os.path.dirname(pvd), ds.get("file"))
    errors = []
    reader = vtkXMLUnstructuredGridReader()
    reader.AddObserver(vtkCommand.ErrorEvent, lambda o, e: errors.append(e))
    reader.SetFileName(path)
    reader.Update()
    g = reader.GetOutput()
    def arrays(data):
        return {data.GetArrayName(i): {
                    "components": data.GetArray(i).GetNumberOfComponents(),
                    "values": vtk_to_numpy(data.GetArray(i)).ravel().tolist()}
                for i in range(data.GetNumberOfArrays())}
    cells = []
    for c in range(g.GetNumberOfCells()):
        cell = g.GetCell(c)
        ids = cell.GetPointIds()
        cells.append([g.GetCellType(c)] + [ids.GetId(k) for k in range(ids.GetNumberOfIds())])
    out.append({
        "timestep": float(ds.get("timestep")),
        "file": ds.get("file"),
        "error_code": reader.GetErrorCode(),
        "errors": len(errors),
        "points": g.GetNumberOfPoints(),
        "cells": g.GetNumberOfCells(),
        "coordinates": vtk_to_numpy(g.GetPoints().GetData()).ravel().tolist(),
        "cell_list": cells,
        "point_data": arrays(g.GetPointData()),
        "cell_data": arrays(g.GetCellData()),
    })
print(json.dumps(out))
"#;

/// The whitespace-separated values of the DataArray `name` in a `.vtu`'s
/// text, as dashpot wrote them.
fn written_array(vtu: &str, name: &str) -> Vec<f64> {
    let doc = roxmltree::Document::parse(vtu).expect("well-formed XML");
    let node = doc
        .descendants()
        .find(|n| n.has_tag_name("DataArray") && n.attribute("Name") == Some(name))
        .unwrap_or_else(|| panic!("no DataArray {name}"));
    node.text()
        .unwrap_or("")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect()
}

/// Equal to within 2 units in the last place: VTK's ASCII number parser
/// is not correctly rounded (measured: 1 ulp off on some mode-shape
/// values), so "the same value" is the same double up to its parser.
fn assert_close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (a, b)) in got.iter().zip(want).enumerate() {
        assert!(
            (a - b).abs() <= 2.0 * f64::EPSILON * b.abs(),
            "{what}[{i}]: VTK read {a:e}, the file says {b:e}"
        );
    }
}

fn as_f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn vtk_reads_mode_shape_vtu_and_pvd_as_written() {
    let Some(py) = python_with_vtk() else {
        assert!(
            !external_required(),
            "python3 with vtk is required (DASHPOT_REQUIRE_EXTERNAL=1) but not found"
        );
        eprintln!(
            "SKIPPED: no python3 with vtk; set DASHPOT_REQUIRE_EXTERNAL=1 to make this a failure"
        );
        return;
    };
    let spec = root().join("models/station_small.toml");
    let mesh = load_spec_file(&spec).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let count = 8;
    cli_common::dashpot()
        .arg("modes")
        .arg(&spec)
        .args(["--count", &count.to_string(), "-q", "--vtu"])
        .arg(dir.path().join("shape.vtu"))
        .run()
        .ok();
    let pvd = dir.path().join("shape.pvd");
    let run = Command::new(py)
        .args(["-c", SCRIPT])
        .arg(&pvd)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "VTK script failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let seen: serde_json::Value = serde_json::from_slice(&run.stdout).unwrap();
    let seen = seen.as_array().unwrap();
    assert_eq!(seen.len(), count, "datasets in {}", pvd.display());

    let n = mesh.nodes.len();
    let ncells = mesh.elements.len() + mesh.point_masses.len();
    let coords: Vec<f64> = mesh.nodes.iter().flat_map(|p| p.x).collect();
    let ids: Vec<f64> = mesh.nodes.iter().map(|p| p.id as f64).collect();
    for (k, ds) in seen.iter().enumerate() {
        let file = ds["file"].as_str().unwrap();
        assert_eq!(
            file,
            format!("shape-{:03}.vtu", k + 1),
            "relative file name"
        );
        assert_eq!(ds["timestep"].as_f64().unwrap(), (k + 1) as f64, "{file}");
        assert_eq!(
            ds["error_code"].as_u64().unwrap(),
            0,
            "{file}: VTK error code"
        );
        assert_eq!(
            ds["errors"].as_u64().unwrap(),
            0,
            "{file}: VTK error events"
        );
        assert_eq!(ds["points"].as_u64().unwrap() as usize, n, "{file}: points");
        assert_eq!(
            ds["cells"].as_u64().unwrap() as usize,
            ncells,
            "{file}: cells"
        );
        // geometry and topology are the mesh's
        assert_close(
            &as_f64s(&ds["coordinates"]),
            &coords,
            &format!("{file}: coordinates"),
        );
        let cells = ds["cell_list"].as_array().unwrap();
        for (c, e) in mesh.elements.iter().enumerate() {
            let got: Vec<u64> = cells[c]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            assert_eq!(
                got,
                vec![3, e.nodes[0] as u64, e.nodes[1] as u64],
                "{file}: cell {c}"
            );
        }
        for (q, pm) in mesh.point_masses.iter().enumerate() {
            let got: Vec<u64> = cells[mesh.elements.len() + q]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect();
            assert_eq!(got, vec![1, pm.node as u64], "{file}: point mass {q}");
        }
        // array names exactly, values exactly as written
        let pd = ds["point_data"].as_object().unwrap();
        let cd = ds["cell_data"].as_object().unwrap();
        let names = |m: &serde_json::Map<String, serde_json::Value>| -> BTreeSet<String> {
            m.keys().cloned().collect()
        };
        assert_eq!(
            names(pd),
            ["mode_shape", "node_id"].map(String::from).into(),
            "{file}: point arrays"
        );
        assert_eq!(
            names(cd),
            ["element_id", "kind", "section"].map(String::from).into(),
            "{file}: cell arrays"
        );
        assert_eq!(pd["mode_shape"]["components"].as_u64().unwrap(), 3);
        assert_eq!(as_f64s(&pd["node_id"]["values"]), ids, "{file}: node_id");
        let text = read(&dir.path().join(Path::new(file)));
        let shape = as_f64s(&pd["mode_shape"]["values"]);
        assert_eq!(shape.len(), 3 * n);
        assert_close(
            &shape,
            &written_array(&text, "mode_shape"),
            &format!("{file}: mode_shape"),
        );
        assert!(
            shape.iter().any(|v| v.abs() > 0.0),
            "{file}: a mode shape is not zero"
        );
        for name in ["element_id", "kind", "section"] {
            assert_eq!(
                as_f64s(&cd[name]["values"]),
                written_array(&text, name),
                "{file}: {name}"
            );
        }
    }
    eprintln!(
        "VTK read {count} mode-shape .vtu files from {}: {n} points, {ncells} cells each, values as written (to 2 ulp)",
        pvd.display()
    );
}
