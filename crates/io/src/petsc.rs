//! PETSc binary matrix files, so a model too large for one machine can be
//! solved by SLEPc across MPI ranks (`MatLoad` reads them).
//!
//! A PETSc binary matrix is big-endian:
//!
//! | field | type | count |
//! |-------|------|-------|
//! | `MAT_FILE_CLASSID` = 1211216 | int | 1 |
//! | rows, cols, total nonzeros `nz` | int | 3 |
//! | nonzeros of each row | int | rows |
//! | column index of each nonzero, row by row, ascending | int | nz |
//! | value of each nonzero, same order | float64 | nz |
//!
//! where `int` is 32-bit (PETSc's default) or 64-bit (a PETSc configured
//! `--with-64-bit-indices`), see [`IndexWidth`]. That is compressed sparse
//! *row* storage; dashpot stores compressed sparse columns, so the writer
//! traverses the transpose (for the symmetric K, M, D the two coincide; the
//! writer does not rely on it). Both triangles are written: SLEPc's
//! `MatLoad` into an AIJ matrix expects the full matrix.
//!
//! [`write_system_dir`] writes `K.petsc`, `M.petsc`, `D.petsc` (and
//! `B.petsc` when the system has inputs) of `M x'' + D x' + K x = B u`
//! (Eq. 1). The SLEPc generalized eigenproblem `K φ = λ M φ` on them:
//!
//! ```text
//! mpiexec -n 8 ./ex7 -f1 K.petsc -f2 M.petsc -eps_nev 20 \
//!     -st_type sinvert -eps_target -1e-3 -st_ksp_type preonly \
//!     -st_pc_type cholesky -st_pc_factor_mat_solver_type mumps
//! ```
//!
//! ```
//! use dashpot_core::sparse::Pattern;
//! let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
//! let k = p.assemble([(0, 0, 3.0), (0, 1, -1.0), (1, 0, -1.0), (1, 1, 1.0)]);
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("K.petsc");
//! dashpot_io::petsc::write_petsc_mat(&k, &path, Default::default()).unwrap();
//! let back = dashpot_io::petsc::read_petsc_mat(&path).unwrap();
//! assert_eq!(back.as_ref().get(1, 0).copied(), Some(-1.0));
//! ```
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use dashpot_core::atomic::write_atomic;
use dashpot_core::{SecondOrderSystem, SparseMat};
use thiserror::Error;

/// PETSc's class id of a binary matrix file.
pub const MAT_FILE_CLASSID: i32 = 1211216;

/// Errors writing or reading PETSc binary files.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PetscError {
    #[error("{path}: {source}", path = path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not a PETSc binary matrix, or truncated/inconsistent.
    #[error("{path}: not a valid PETSc binary matrix: {message}", path = path.display())]
    Format { path: PathBuf, message: String },
    /// A dimension or nonzero count does not fit 32-bit indices.
    #[error("{path}: {what} = {value} does not fit PETSc 32-bit indices; export with 64-bit indices (for a PETSc built --with-64-bit-indices)", path = path.display())]
    TooLarge {
        path: PathBuf,
        what: &'static str,
        value: usize,
    },
}

/// Width of PETSc's `PetscInt` in the file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum IndexWidth {
    /// 32-bit (PETSc's default build).
    #[default]
    I32,
    /// 64-bit (`--with-64-bit-indices`).
    I64,
}

/// Options of the PETSc writer.
#[derive(Clone, Copy, Debug, Default)]
pub struct PetscOptions {
    pub index_width: IndexWidth,
}

/// Compressed sparse rows of `a`: `(row_ptr, col_idx, values)`, columns
/// ascending within each row. O(nnz), from the CSC storage.
pub fn csr_of(a: &SparseMat) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let a = a.as_ref();
    let (nrows, ncols) = (a.nrows(), a.ncols());
    let col_ptr = a.col_ptr();
    let row_idx = a.row_idx();
    let vals = a.val();
    let nnz = row_idx.len();
    let mut row_ptr = vec![0usize; nrows + 1];
    for j in 0..ncols {
        for &i in &row_idx[col_ptr[j]..col_ptr[j + 1]] {
            row_ptr[i + 1] += 1;
        }
    }
    for i in 0..nrows {
        row_ptr[i + 1] += row_ptr[i];
    }
    let mut next = row_ptr.clone();
    let mut col = vec![0usize; nnz];
    let mut val = vec![0.0f64; nnz];
    for j in 0..ncols {
        for k in col_ptr[j]..col_ptr[j + 1] {
            let i = row_idx[k];
            col[next[i]] = j;
            val[next[i]] = vals[k];
            next[i] += 1;
        }
    }
    (row_ptr, col, val)
}

/// Writes `a` as a PETSc binary matrix to `path` (atomically).
pub fn write_petsc_mat(a: &SparseMat, path: &Path, opts: PetscOptions) -> Result<(), PetscError> {
    let (nrows, ncols) = (a.nrows(), a.ncols());
    let nnz = a.as_ref().row_idx().len();
    if opts.index_width == IndexWidth::I32 {
        for (what, value) in [("rows", nrows), ("columns", ncols), ("nonzeros", nnz)] {
            if value > i32::MAX as usize {
                return Err(PetscError::TooLarge {
                    path: path.to_path_buf(),
                    what,
                    value,
                });
            }
        }
    }
    let (row_ptr, col, val) = csr_of(a);
    let put = |w: &mut BufWriter<std::fs::File>, x: usize| -> std::io::Result<()> {
        match opts.index_width {
            IndexWidth::I32 => w.write_all(&(x as i32).to_be_bytes()),
            IndexWidth::I64 => w.write_all(&(x as i64).to_be_bytes()),
        }
    };
    write_atomic(path, |w| {
        put(w, MAT_FILE_CLASSID as usize)?;
        put(w, nrows)?;
        put(w, ncols)?;
        put(w, nnz)?;
        for i in 0..nrows {
            put(w, row_ptr[i + 1] - row_ptr[i])?;
        }
        for &j in &col {
            put(w, j)?;
        }
        for &v in &val {
            w.write_all(&v.to_be_bytes())?;
        }
        Ok(())
    })
    .map_err(|e| PetscError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Reads a PETSc binary matrix (32- or 64-bit indices, detected from the
/// header) into dashpot's CSC storage, checking every count and index.
pub fn read_petsc_mat(path: &Path) -> Result<SparseMat, PetscError> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| PetscError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
    let bad = |m: String| PetscError::Format {
        path: path.to_path_buf(),
        message: m,
    };
    let width = if bytes.len() >= 4
        && i32::from_be_bytes(bytes[0..4].try_into().unwrap()) == MAT_FILE_CLASSID
    {
        4
    } else if bytes.len() >= 8
        && i64::from_be_bytes(bytes[0..8].try_into().unwrap()) == MAT_FILE_CLASSID as i64
    {
        8
    } else {
        return Err(bad("no MAT_FILE_CLASSID 1211216 at the start".into()));
    };
    let mut pos = width;
    let mut int = |what: &str| -> Result<i64, PetscError> {
        if pos + width > bytes.len() {
            return Err(bad(format!("truncated in {what}")));
        }
        let v = if width == 4 {
            i32::from_be_bytes(bytes[pos..pos + 4].try_into().unwrap()) as i64
        } else {
            i64::from_be_bytes(bytes[pos..pos + 8].try_into().unwrap())
        };
        pos += width;
        Ok(v)
    };
    let nrows = int("header")?;
    let ncols = int("header")?;
    let nnz = int("header")?;
    if nrows < 0 || ncols < 0 || nnz < 0 {
        return Err(bad(format!("negative size {nrows} × {ncols}, nz {nnz}")));
    }
    let (nrows, ncols, nnz) = (nrows as usize, ncols as usize, nnz as usize);
    let expected = width * (4 + nrows + nnz) + 8 * nnz;
    if bytes.len() != expected {
        return Err(bad(format!(
            "{} bytes, expected {expected} for {nrows} × {ncols} with {nnz} nonzeros",
            bytes.len()
        )));
    }
    let mut lens = Vec::with_capacity(nrows);
    for _ in 0..nrows {
        let l = int("row lengths")?;
        if l < 0 {
            return Err(bad("negative row length".into()));
        }
        lens.push(l as usize);
    }
    if lens.iter().sum::<usize>() != nnz {
        return Err(bad("row lengths do not add up to nz".into()));
    }
    let mut cols = Vec::with_capacity(nnz);
    for _ in 0..nnz {
        let c = int("column indices")?;
        if c < 0 || c as usize >= ncols {
            return Err(bad(format!("column index {c} out of range 0..{ncols}")));
        }
        cols.push(c as usize);
    }
    let mut triplets = Vec::with_capacity(nnz);
    let mut k = 0;
    for (i, &l) in lens.iter().enumerate() {
        if cols[k..k + l].windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(format!(
                "row {i}: column indices not strictly ascending"
            )));
        }
        for _ in 0..l {
            let p = pos + 8 * k;
            let v = f64::from_be_bytes(bytes[p..p + 8].try_into().unwrap());
            triplets.push((i, cols[k], v));
            k += 1;
        }
    }
    Ok(dashpot_core::sparse::from_triplets(nrows, ncols, &triplets))
}

/// Writes `K.petsc`, `M.petsc`, `D.petsc` and, when `p > 0`, `B.petsc` of
/// `sys` into `dir` (created if missing). Returns the files written.
pub fn write_system_dir(
    sys: &SecondOrderSystem,
    dir: &Path,
    opts: PetscOptions,
) -> Result<Vec<PathBuf>, PetscError> {
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| PetscError::Io {
            path: parent.to_path_buf(),
            source: e,
        })?;
    }
    let mut mats: Vec<(&str, &SparseMat)> = vec![("K", &sys.K), ("M", &sys.M), ("D", &sys.D)];
    if sys.p() > 0 {
        mats.push(("B", &sys.B));
    }
    // all files into a staging directory, moved into place only when every
    // one is complete (a too-large index or a full disk leaves nothing)
    let io_err = |p: &Path, e| PetscError::Io {
        path: p.to_path_buf(),
        source: e,
    };
    // an earlier export's B.petsc (a model with actuators) must not stay
    // beside the K, M, D of one without
    let family = ["K.petsc", "M.petsc", "D.petsc", "B.petsc"];
    crate::stage::write_dir(dir, &family, io_err, |staging| {
        for (name, a) in &mats {
            write_petsc_mat(a, &staging.join(format!("{name}.petsc")), opts)?;
        }
        Ok(())
    })?;
    Ok(mats
        .iter()
        .map(|(name, _)| dir.join(format!("{name}.petsc")))
        .collect())
}
