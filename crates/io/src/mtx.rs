//! Matrix Market export of a [`SecondOrderSystem`] (and a reader for tests).
//!
//! [`write_system_dir`] writes, into one directory,
//!
//! | file | matrix | storage |
//! |------|--------|---------|
//! | `K.mtx`, `M.mtx`, `D.mtx` | stiffness, mass, damping (`n × n`) | `coordinate real symmetric` (one triangle) |
//! | `B.mtx` | input matrix (`n × p`) | `coordinate real general` |
//! | `Ha.mtx`, `Hv.mtx`, `Hd.mtx` | output matrices (`m × n`), only when `m > 0` | general |
//! | `dofs.csv` | `index,node,dir,label`: 0-based row of every DOF | text |
//! | `channels.csv` | `kind,index,label` of actuators (`B` columns) and sensors (`H` rows) | text |
//!
//! so that `scipy.io.mmread("K.mtx")` gives the same `K` of
//! `M x'' + D x' + K x = B u` (Eq. 1) and `x^T K x` can be compared across
//! tools. Files are written with sprs's Matrix Market writer, each through a
//! temporary name and a rename; a directory that did not exist is built
//! under a temporary name and renamed into place whole, so a failure never
//! leaves a half-written export.
//!
//! ```
//! use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
//! let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! let k = p.assemble([(0, 0, 3.0), (0, 1, -1.0), (1, 0, -1.0), (1, 1, 1.0)]);
//! let m = p.assemble([(0, 0, 1.0), (1, 1, 2.0)]);
//! let sys = SecondOrderSystem::new(DofMap::scalar_chain(2), m, p.zeros(), k);
//! let dir = tempfile::tempdir().unwrap();
//! let out = dir.path().join("chain");
//! dashpot_io::mtx::write_system_dir(&sys, &out).unwrap();
//! let k2 = dashpot_io::mtx::read_mtx(&out.join("K.mtx")).unwrap();
//! assert_eq!(k2.as_ref().get(1, 0).copied(), Some(-1.0));
//! ```
use std::io::Write;
use std::path::{Path, PathBuf};

use dashpot_core::atomic::{temp_path, write_atomic};
use dashpot_core::{sparse, Dof, SecondOrderSystem, SparseMat};
use sprs::io::SymmetryMode;
use sprs::TriMat;

use crate::error::IoError;

/// Writes `K, M, D, B` (and `Ha, Hv, Hd` when there are sensors), the DOF
/// map and the channel labels of `sys` into `dir` (see the module docs);
/// returns the paths of the files written, in that order.
pub fn write_system_dir(sys: &SecondOrderSystem, dir: &Path) -> Result<Vec<PathBuf>, IoError> {
    if dir.exists() && !dir.is_dir() {
        return Err(IoError::Export {
            path: dir.display().to_string(),
            what: "Matrix Market files into it: it exists and is not a directory".into(),
        });
    }
    // build the whole export beside the target, then move it into place
    // (into an existing directory too: a failure never leaves a mix of
    // new and old files)
    let mut written = Vec::new();
    crate::stage::write_dir(dir, &FILES, IoError::io, |staging| {
        written = write_files(sys, staging)?;
        Ok(())
    })?;
    Ok(written.into_iter().map(|f| dir.join(f)).collect())
}

/// Every file [`write_system_dir`] can write (the `H` matrices only with
/// sensors): those an earlier export left and this one does not write are
/// removed.
const FILES: [&str; 9] = [
    "K.mtx",
    "M.mtx",
    "D.mtx",
    "B.mtx",
    "Ha.mtx",
    "Hv.mtx",
    "Hd.mtx",
    "dofs.csv",
    "channels.csv",
];

/// Writes the files into `dir`; returns their names (of [`FILES`]).
fn write_files(sys: &SecondOrderSystem, dir: &Path) -> Result<Vec<&'static str>, IoError> {
    let mut written = Vec::with_capacity(FILES.len());
    for (name, a) in [("K.mtx", &sys.K), ("M.mtx", &sys.M), ("D.mtx", &sys.D)] {
        write_mtx(a, &dir.join(name), true)?;
        written.push(name);
    }
    write_mtx(&sys.B, &dir.join("B.mtx"), false)?;
    written.push("B.mtx");
    if sys.m() > 0 {
        for (name, h) in [
            ("Ha.mtx", &sys.Ha),
            ("Hv.mtx", &sys.Hv),
            ("Hd.mtx", &sys.Hd),
        ] {
            write_mtx(h, &dir.join(name), false)?;
            written.push(name);
        }
    }
    let path = dir.join("dofs.csv");
    write_atomic(&path, |w| {
        writeln!(w, "index,node,dir,label")?;
        for (i, d) in sys.dofs.dofs().iter().enumerate() {
            match d {
                Dof::Node { node, dir } => {
                    writeln!(w, "{i},{node},{dir},{}", csv_field(&d.to_string()))?
                }
                Dof::Internal { label } => writeln!(w, "{i},,,{}", csv_field(label))?,
            }
        }
        Ok(())
    })
    .map_err(|e| IoError::io(&path, e))?;
    let path = dir.join("channels.csv");
    write_atomic(&path, |w| {
        writeln!(w, "kind,index,label")?;
        for (j, c) in sys.actuators.iter().enumerate() {
            writeln!(w, "actuator,{j},{}", csv_field(&c.label))?;
        }
        for (i, c) in sys.sensors.iter().enumerate() {
            writeln!(w, "sensor,{i},{}", csv_field(&c.label))?;
        }
        Ok(())
    })
    .map_err(|e| IoError::io(&path, e))?;
    written.extend(["dofs.csv", "channels.csv"]);
    Ok(written)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Writes one matrix in Matrix Market coordinate format, atomically.
/// `symmetric` stores one triangle with the `symmetric` header (the caller
/// guarantees `A = Aᵀ`, as `SecondOrderSystem::validate` checks); otherwise
/// every stored entry is written (`general`).
pub fn write_mtx(a: &SparseMat, path: &Path, symmetric: bool) -> Result<(), IoError> {
    let mut t = TriMat::with_capacity((a.nrows(), a.ncols()), a.val().len());
    for (i, j, v) in sparse::entries(a) {
        t.add_triplet(i, j, v);
    }
    let tmp: PathBuf = temp_path(path);
    let mode = if symmetric {
        SymmetryMode::Symmetric
    } else {
        SymmetryMode::General
    };
    let result = sprs::io::write_matrix_market_sym(&tmp, &t, mode)
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(IoError::io(path, e));
    }
    Ok(())
}

/// Reads a Matrix Market coordinate file (general or symmetric; a symmetric
/// file is expanded to both triangles) into a [`SparseMat`], summing
/// duplicate entries.
pub fn read_mtx(path: &Path) -> Result<SparseMat, IoError> {
    let t: TriMat<f64> = sprs::io::read_matrix_market(path).map_err(|e| match e {
        sprs::io::IoError::Io(source) => IoError::io(path, source),
        other => IoError::MatrixMarket {
            path: path.display().to_string(),
            message: other.to_string(),
        },
    })?;
    let triplets: Vec<(usize, usize, f64)> =
        t.triplet_iter().map(|(v, (i, j))| (i, j, *v)).collect();
    Ok(sparse::from_triplets(t.rows(), t.cols(), &triplets))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dashpot_core::{sparse::Pattern, Channel, Direction, DofMap};

    /// A 3-DOF system with distinct values in every slot, one actuator and
    /// one sensor.
    fn system() -> SecondOrderSystem {
        let mut dofs = DofMap::new();
        dofs.push(Dof::Node {
            node: 7,
            dir: Direction::Ux,
        });
        dofs.push(Dof::Node {
            node: 7,
            dir: Direction::Rz,
        });
        dofs.push(Dof::Internal {
            label: "xc1".into(),
        });
        let p = Pattern::from_blocks(3, [[0usize, 1], [1, 2]].iter().map(|b| &b[..]));
        let k = p.assemble([
            (0, 0, 4.0e6),
            (0, 1, -1.25e6),
            (1, 0, -1.25e6),
            (1, 1, 3.0e6),
            (1, 2, -0.1),
            (2, 1, -0.1),
            (2, 2, 1.0 / 3.0),
        ]);
        let m = p.assemble([
            (0, 0, 2.0),
            (1, 1, 0.5),
            (2, 2, 1e-9),
            (0, 1, 0.1),
            (1, 0, 0.1),
        ]);
        let d = p.assemble([(2, 2, 7.0)]);
        let mut sys = SecondOrderSystem::new(dofs, m, d, k);
        sys.B = sparse::from_triplets(3, 1, &[(1, 0, 2.5)]);
        let h = sparse::from_triplets(1, 3, &[(0, 0, 1.0)]);
        sys.Ha = sparse::empty(1, 3);
        sys.Hv = sparse::empty(1, 3);
        sys.Hd = h;
        sys.actuators = vec![Channel::new("torque, root")];
        sys.sensors = vec![Channel::new("x7")];
        sys.validate_structure().unwrap();
        sys
    }

    fn assert_same(a: &SparseMat, b: &SparseMat) {
        assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
        let da = a.to_dense();
        let db = b.to_dense();
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                // the writer prints the shortest round-trip representation
                assert_eq!(da[(i, j)], db[(i, j)], "entry ({i}, {j})");
            }
        }
    }

    #[test]
    fn system_round_trips_bit_exactly() {
        let sys = system();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sys");
        let written = write_system_dir(&sys, &out).unwrap();
        // the paths returned are the files in the folder (this system has
        // sensors, so all of them)
        let mut listed: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        listed.sort();
        let mut returned = written.clone();
        returned.sort();
        assert_eq!(returned, listed);
        assert_eq!(written.len(), FILES.len());
        for (name, a) in [
            ("K", &sys.K),
            ("M", &sys.M),
            ("D", &sys.D),
            ("B", &sys.B),
            ("Hd", &sys.Hd),
        ] {
            let b = read_mtx(&out.join(format!("{name}.mtx"))).unwrap();
            assert_same(a, &b);
        }
        let k = std::fs::read_to_string(out.join("K.mtx")).unwrap();
        assert!(k.starts_with("%%MatrixMarket matrix coordinate real symmetric"));
        // one triangle only: 3 diagonal + 2 off-diagonal entries
        assert_eq!(
            k.lines()
                .find(|l| !l.starts_with('%'))
                .unwrap()
                .split_whitespace()
                .nth(2),
            Some("5")
        );
        let csv = std::fs::read_to_string(out.join("dofs.csv")).unwrap();
        assert_eq!(
            csv,
            "index,node,dir,label\n0,7,ux,node 7 ux\n1,7,rz,node 7 rz\n2,,,xc1\n"
        );
        let ch = std::fs::read_to_string(out.join("channels.csv")).unwrap();
        assert!(ch.contains("actuator,0,\"torque, root\""));
        // nothing temporary left behind
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn export_into_existing_directory_and_onto_a_file() {
        let sys = system();
        let dir = tempfile::tempdir().unwrap();
        write_system_dir(&sys, dir.path()).unwrap();
        assert!(dir.path().join("M.mtx").is_file());
        let file = dir.path().join("plain");
        std::fs::write(&file, "x").unwrap();
        let err = write_system_dir(&sys, &file).unwrap_err();
        assert!(err.to_string().contains("plain"), "{err}");
    }

    #[test]
    fn unreadable_matrix_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.mtx");
        std::fs::write(
            &p,
            "%%MatrixMarket matrix coordinate real general\n2 2 1\n1 x 3\n",
        )
        .unwrap();
        let err = read_mtx(&p).unwrap_err();
        assert!(matches!(err, IoError::MatrixMarket { .. }));
        assert!(err.to_string().contains("bad.mtx"));
        let err = read_mtx(&dir.path().join("missing.mtx")).unwrap_err();
        assert!(err.to_string().contains("missing.mtx"));
    }
}
