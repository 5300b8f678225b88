//! Sparse storage and the kernels every analysis shares.
//!
//! Matrices are faer compressed-sparse-column matrices with `usize` indices.
//! Symmetric matrices (M, D, K, Mt, Dt, Kt) are stored with **both
//! triangles**: the symmetric product `y = A x` is then a dot product per
//! column (`A x = Aᵀ x`), which parallelises over columns with no write
//! conflicts ([`sym_matvec`]).
//!
//! Assembly is pattern first (STYLE.md): a [`Pattern`] is built once from the
//! DOF blocks that couple, then values for K, M and D are scattered into
//! copies of the same pattern, so `a M + b D + c K` is a sum of value arrays.
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat, Triplet};
use faer::Mat;
use rayon::prelude::*;

use crate::error::{CoreError, Result};

pub mod block;

/// The sparse matrix type used everywhere in dashpot.
pub type SparseMat = SparseColMat<usize, f64>;

/// Below this many columns a mat-vec runs sequentially: rayon's overhead
/// would dominate.
const PAR_MIN_COLS: usize = 4096;

/// A square sparsity pattern (sorted row indices per column, both triangles
/// for symmetric use) to which values are scattered many times.
#[derive(Clone, Debug)]
pub struct Pattern {
    symbolic: SymbolicSparseColMat<usize>,
}

impl Pattern {
    /// The pattern in which every listed block of DOFs is fully coupled
    /// (an element couples all its DOFs). Diagonal entries of all `n` DOFs
    /// are always present, so a DOF touched by nothing still has a slot.
    pub fn from_blocks<'a>(n: usize, blocks: impl Iterator<Item = &'a [usize]>) -> Pattern {
        let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
        for block in blocks {
            for &j in block {
                cols[j].extend_from_slice(block);
            }
        }
        Self::from_columns(cols)
    }

    /// The pattern from explicit `(row, col)` pairs (both triangles must be
    /// listed for a symmetric pattern); the diagonal is always included.
    pub fn from_entries(n: usize, entries: impl Iterator<Item = (usize, usize)>) -> Pattern {
        let mut cols: Vec<Vec<usize>> = (0..n).map(|j| vec![j]).collect();
        for (i, j) in entries {
            cols[j].push(i);
        }
        Self::from_columns(cols)
    }

    /// From per-column row lists (unsorted, duplicates allowed).
    pub fn from_columns(mut cols: Vec<Vec<usize>>) -> Pattern {
        let n = cols.len();
        cols.par_iter_mut().for_each(|c| {
            c.sort_unstable();
            c.dedup();
        });
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0usize);
        let nnz: usize = cols.iter().map(Vec::len).sum();
        let mut row_idx = Vec::with_capacity(nnz);
        for c in &cols {
            row_idx.extend_from_slice(c);
            col_ptr.push(row_idx.len());
        }
        Pattern {
            symbolic: SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx),
        }
    }

    /// Wraps an existing symbolic structure (sorted rows per column). For
    /// assemblers that build the column structure directly, e.g. from a
    /// node graph, faster than [`Pattern::from_columns`].
    pub fn from_symbolic(symbolic: SymbolicSparseColMat<usize>) -> Pattern {
        assert_eq!(symbolic.nrows(), symbolic.ncols(), "a pattern is square");
        Pattern { symbolic }
    }

    /// The pattern of an existing matrix.
    pub fn of(a: &SparseMat) -> Pattern {
        Pattern {
            symbolic: a.symbolic().to_owned().expect("pattern copy"),
        }
    }

    /// Number of rows (= columns).
    pub fn n(&self) -> usize {
        self.symbolic.nrows()
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.symbolic.row_idx().len()
    }

    /// The faer symbolic structure.
    pub fn symbolic(&self) -> &SymbolicSparseColMat<usize> {
        &self.symbolic
    }

    /// Position of entry `(row, col)` in the value array, if stored.
    #[inline]
    pub fn position(&self, row: usize, col: usize) -> Option<usize> {
        let start = self.symbolic.col_ptr()[col];
        let end = self.symbolic.col_ptr()[col + 1];
        self.symbolic.row_idx()[start..end]
            .binary_search(&row)
            .ok()
            .map(|k| start + k)
    }

    /// A matrix with this pattern and all values zero.
    pub fn zeros(&self) -> SparseMat {
        SparseColMat::new(self.symbolic.clone(), vec![0.0; self.nnz()])
    }

    /// A matrix with this pattern and the given values.
    pub fn with_values(&self, values: Vec<f64>) -> SparseMat {
        assert_eq!(values.len(), self.nnz(), "value array length");
        SparseColMat::new(self.symbolic.clone(), values)
    }

    /// Sums the triplets into a matrix with this pattern.
    ///
    /// # Panics
    /// If a triplet falls outside the pattern: that is a bug in the caller's
    /// pattern construction, not a user error.
    pub fn assemble(&self, triplets: impl IntoIterator<Item = (usize, usize, f64)>) -> SparseMat {
        let mut values = vec![0.0; self.nnz()];
        for (i, j, v) in triplets {
            let p = self
                .position(i, j)
                .unwrap_or_else(|| panic!("entry ({i}, {j}) is outside the assembled pattern"));
            values[p] += v;
        }
        self.with_values(values)
    }
}

/// Builds a general (rectangular) sparse matrix from triplets, summing
/// duplicates.
pub fn from_triplets(nrows: usize, ncols: usize, triplets: &[(usize, usize, f64)]) -> SparseMat {
    let t: Vec<Triplet<usize, usize, f64>> = triplets
        .iter()
        .map(|&(r, c, v)| Triplet::new(r, c, v))
        .collect();
    SparseColMat::try_new_from_triplets(nrows, ncols, &t).expect("triplets within bounds")
}

/// An `nrows x ncols` matrix with no entries.
pub fn empty(nrows: usize, ncols: usize) -> SparseMat {
    from_triplets(nrows, ncols, &[])
}

/// `y = A x` for a symmetric `A` stored with both triangles, parallel over
/// columns (each `y_j` is the dot product of column `j` with `x`).
pub fn sym_matvec(a: SparseColMatRef<'_, usize, f64>, x: &[f64], y: &mut [f64]) {
    let n = a.ncols();
    assert_eq!(x.len(), n);
    assert_eq!(y.len(), n);
    let col_ptr = a.symbolic().col_ptr();
    let row_idx = a.symbolic().row_idx();
    let val = a.val();
    let col = |j: usize| -> f64 {
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        let mut acc = 0.0;
        for k in s..e {
            acc += val[k] * x[row_idx[k]];
        }
        acc
    };
    if n < PAR_MIN_COLS {
        for (j, yj) in y.iter_mut().enumerate() {
            *yj = col(j);
        }
    } else {
        y.par_iter_mut()
            .with_min_len(1024)
            .enumerate()
            .for_each(|(j, yj)| *yj = col(j));
    }
}

/// `y = Aᵀ x` for any CSC matrix (a dot product per column), sequential.
pub fn matvec_transpose(a: SparseColMatRef<'_, usize, f64>, x: &[f64], y: &mut [f64]) {
    assert_eq!(x.len(), a.nrows());
    assert_eq!(y.len(), a.ncols());
    for (j, yj) in y.iter_mut().enumerate() {
        let rows = a.symbolic().row_idx_of_col_raw(j);
        let vals = a.val_of_col(j);
        *yj = rows.iter().zip(vals).map(|(i, v)| v * x[*i]).sum();
    }
}

/// `y += alpha A x` for any CSC matrix, sequential (scatter by columns).
pub fn matvec_add(a: SparseColMatRef<'_, usize, f64>, alpha: f64, x: &[f64], y: &mut [f64]) {
    assert_eq!(x.len(), a.ncols());
    assert_eq!(y.len(), a.nrows());
    for (j, &xj) in x.iter().enumerate() {
        if xj == 0.0 {
            continue;
        }
        let rows = a.symbolic().row_idx_of_col_raw(j);
        let vals = a.val_of_col(j);
        for (i, v) in rows.iter().zip(vals) {
            y[*i] += alpha * v * xj;
        }
    }
}

/// True if both matrices have the same shape and the same stored pattern.
pub fn same_pattern(a: &SparseMat, b: &SparseMat) -> bool {
    a.nrows() == b.nrows()
        && a.ncols() == b.ncols()
        && a.symbolic().col_ptr() == b.symbolic().col_ptr()
        && a.symbolic().row_idx() == b.symbolic().row_idx()
}

/// `Σ c_k A_k`. When all matrices share one pattern (the assembled case)
/// this is a sum of value arrays; otherwise a general sparse sum on the
/// union pattern.
pub fn linear_combination(terms: &[(f64, &SparseMat)]) -> SparseMat {
    assert!(!terms.is_empty(), "linear_combination of nothing");
    let first = terms[0].1;
    if terms.iter().all(|(_, a)| same_pattern(first, a)) {
        let nnz = first.val().len();
        let mut values = vec![0.0; nnz];
        for (c, a) in terms {
            if *c == 0.0 {
                continue;
            }
            values
                .par_iter_mut()
                .with_min_len(1 << 14)
                .zip(a.val().par_iter())
                .for_each(|(v, x)| *v += c * x);
        }
        return SparseColMat::new(first.symbolic().to_owned().expect("pattern copy"), values);
    }
    let (nr, nc) = (first.nrows(), first.ncols());
    let mut t = Vec::new();
    for (c, a) in terms {
        assert_eq!(
            (a.nrows(), a.ncols()),
            (nr, nc),
            "shapes in linear_combination"
        );
        for j in 0..nc {
            for (i, v) in a
                .symbolic()
                .row_idx_of_col_raw(j)
                .iter()
                .zip(a.val_of_col(j))
            {
                t.push((*i, j, c * v));
            }
        }
    }
    from_triplets(nr, nc, &t)
}

/// Iterates the stored entries `(row, col, value)` of a CSC matrix.
pub fn entries(a: &SparseMat) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    (0..a.ncols()).flat_map(move |j| {
        a.symbolic()
            .row_idx_of_col_raw(j)
            .iter()
            .zip(a.val_of_col(j))
            .map(move |(i, v)| (*i, j, *v))
    })
}

/// The first stored entry (column-major) that is not finite, if any: one
/// parallel pass over the values, and the entry is looked up only when
/// there is one.
pub fn first_non_finite(a: &SparseMat) -> Option<(usize, usize, f64)> {
    let finite = a
        .val()
        .par_iter()
        .with_min_len(1 << 14)
        .all(|v| v.is_finite());
    if finite {
        return None;
    }
    entries(a).find(|&(_, _, v)| !v.is_finite())
}

/// The diagonal of a square matrix.
pub fn diagonal(a: &SparseMat) -> Vec<f64> {
    // column j holds the diagonal entry (j, j): summed column by column
    // (duplicates in stored order), on all threads
    let sym = a.symbolic();
    (0..a.nrows().min(a.ncols()))
        .into_par_iter()
        .with_min_len(4096)
        .map(|j| {
            sym.row_idx_of_col_raw(j)
                .iter()
                .zip(a.val_of_col(j))
                .filter(|(&i, _)| i == j)
                .map(|(_, &v)| v)
                .sum()
        })
        .collect()
}

/// Largest `|A_ij - A_ji|` with its position, or `None` when exactly
/// symmetric. The position is the lower-triangle one (`i > j`), the first
/// in column-major order among equal largest differences. Each stored
/// entry's mirror is found by binary search in its column (sorted rows,
/// as assembled), in parallel over columns, with no copy of `A`; a matrix
/// with unsorted columns takes the transpose-and-subtract route.
pub fn max_asymmetry(a: &SparseMat) -> Option<(usize, usize, f64, f64)> {
    let sym = a.symbolic();
    let n = a.ncols();
    let rows_of = |j: usize| sym.row_idx_of_col_raw(j);
    let sorted = a.nrows() == n
        && (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .all(|j| rows_of(j).windows(2).all(|w| w[0] < w[1]));
    let get = |r: usize, c: usize| a.as_ref().get(r, c).copied().unwrap_or(0.0);
    if !sorted {
        return max_asymmetry_by_transpose(a);
    }
    // (|difference|, column, row) of the lower position, larger first
    // then the earlier position
    type Worst = Option<(f64, usize, usize)>;
    let better = |x: Worst, y: Worst| match (x, y) {
        (None, o) | (o, None) => o,
        (Some(p), Some(q)) => {
            if q.0 > p.0 || (q.0 == p.0 && (q.1, q.2) < (p.1, p.2)) {
                Some(q)
            } else {
                Some(p)
            }
        }
    };
    // the usual case first: every lower entry (i > j) has its mirror and
    // the two triangles hold as many entries, so no upper entry lacks
    // one, and each pair is seen once, from its lower entry: half the
    // searches of the general pass below
    type Lower = (Worst, bool, usize, usize);
    let lower = |j: usize| -> Lower {
        let (mut worst, mut mirrored, mut below, mut above): Lower = (None, true, 0, 0);
        for (&i, &v) in rows_of(j).iter().zip(a.val_of_col(j)) {
            if i < j {
                above += 1;
            } else if i > j {
                below += 1;
                let mirror = match rows_of(i).binary_search(&j) {
                    Ok(p) => a.val_of_col(i)[p],
                    Err(_) => {
                        mirrored = false;
                        0.0
                    }
                };
                let d = (v - mirror).abs();
                if d != 0.0 {
                    worst = better(worst, Some((d, j, i)));
                }
            }
        }
        (worst, mirrored, below, above)
    };
    let (worst, mirrored, below, above) = (0..n).into_par_iter().map(lower).reduce(
        || (None, true, 0, 0),
        |x, y| (better(x.0, y.0), x.1 && y.1, x.2 + y.2, x.3 + y.3),
    );
    if mirrored && below == above {
        return worst.map(|(_, j, i)| (i, j, get(i, j), get(j, i)));
    }
    let column = |j: usize| -> Worst {
        let mut worst: Worst = None;
        for (&i, &v) in rows_of(j).iter().zip(a.val_of_col(j)) {
            if i == j {
                continue;
            }
            let found = rows_of(i).binary_search(&j);
            if i < j && found.is_ok() {
                continue; // the pair is counted from column i (row j > i)
            }
            // a mirror-less entry is seen from its own column only, so
            // every pair counts once
            let mirror = found.map_or(0.0, |p| a.val_of_col(i)[p]);
            let d = (v - mirror).abs();
            if d != 0.0 {
                worst = better(worst, Some((d, i.min(j), i.max(j))));
            }
        }
        worst
    };
    let worst = (0..n).into_par_iter().map(column).reduce(|| None, better);
    worst.map(|(_, j, i)| (i, j, get(i, j), get(j, i)))
}

/// [`max_asymmetry`] through `A − Aᵀ` (any column order).
fn max_asymmetry_by_transpose(a: &SparseMat) -> Option<(usize, usize, f64, f64)> {
    let t = a.as_ref().transpose().to_col_major().expect("transpose");
    let diff = linear_combination(&[(1.0, a), (-1.0, &t)]);
    let mut worst: Option<(usize, usize, f64)> = None;
    for (i, j, v) in entries(&diff) {
        if v != 0.0 && worst.is_none_or(|w| v.abs() > w.2.abs()) {
            worst = Some((i, j, v));
        }
    }
    worst.map(|(i, j, _)| {
        let get = |r: usize, c: usize| a.as_ref().get(r, c).copied().unwrap_or(0.0);
        (i, j, get(i, j), get(j, i))
    })
}

/// Dense copy for small problems and tests. Refuses above `limit` rows: a
/// dense matrix on a scaling path is a bug.
pub fn to_dense(a: &SparseMat, limit: usize) -> Result<Mat<f64>> {
    if a.nrows() > limit || a.ncols() > limit {
        return Err(CoreError::Other(format!(
            "refusing a dense {}x{} copy (limit {limit})",
            a.nrows(),
            a.ncols()
        )));
    }
    Ok(a.to_dense())
}

/// `Aᵀ` as a CSC matrix.
pub fn transpose(a: &SparseMat) -> SparseMat {
    a.as_ref().transpose().to_col_major().expect("transpose")
}

/// Sparse product `A B`.
pub fn matmul(a: &SparseMat, b: &SparseMat) -> SparseMat {
    assert_eq!(a.ncols(), b.nrows(), "matmul shapes");
    let mut t = Vec::new();
    for j in 0..b.ncols() {
        let mut acc = std::collections::BTreeMap::<usize, f64>::new();
        for (k, bv) in b
            .symbolic()
            .row_idx_of_col_raw(j)
            .iter()
            .zip(b.val_of_col(j))
        {
            let k = *k;
            for (i, av) in a
                .symbolic()
                .row_idx_of_col_raw(k)
                .iter()
                .zip(a.val_of_col(k))
            {
                *acc.entry(*i).or_insert(0.0) += av * bv;
            }
        }
        t.extend(acc.into_iter().map(|(i, v)| (i, j, v)));
    }
    from_triplets(a.nrows(), b.ncols(), &t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_non_finite_entry_is_found_in_column_major_order() {
        // long enough for the parallel pass, short ones too
        for n in [5usize, 70_000] {
            let mut t: Vec<(usize, usize, f64)> = (0..n).map(|i| (i, i, 1.0)).collect();
            assert_eq!(first_non_finite(&from_triplets(n, n, &t)), None);
            t.push((n - 1, 2, f64::INFINITY));
            t.push((1, 3, f64::NAN));
            let (i, j, v) = first_non_finite(&from_triplets(n, n, &t)).unwrap();
            assert_eq!((i, j), (n - 1, 2), "n {n}");
            assert_eq!(v, f64::INFINITY);
        }
    }

    /// The mirror-search asymmetry check against `A − Aᵀ`, on random
    /// patterns with mirror-less entries on both sides of the diagonal,
    /// symmetric patterns with asymmetric values, exact ties between
    /// pairs, and exactly symmetric matrices.
    #[test]
    fn max_asymmetry_equals_the_transpose_route() {
        let mut z: u64 = 0x2545_F491_4F6C_DD1D;
        let mut next = |m: u64| {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            z % m
        };
        for case in 0..80 {
            let n = 1 + next(40) as usize;
            let mut t = Vec::new();
            for _ in 0..next(4 * n as u64) {
                let (i, j) = (next(n as u64) as usize, next(n as u64) as usize);
                // a few distinct magnitudes, so ties occur
                let v = (1 + next(3)) as f64;
                t.push((i, j, v));
                match case % 4 {
                    0 => t.push((j, i, v)),                 // symmetric
                    1 if next(2) == 0 => t.push((j, i, v)), // some mirrors
                    // a symmetric pattern, values off by 0 or 1 (the
                    // first pass of max_asymmetry alone decides these)
                    3 => t.push((j, i, v + next(2) as f64)),
                    _ => {} // none
                }
            }
            let a = from_triplets(n, n, &t);
            assert_eq!(
                max_asymmetry(&a),
                max_asymmetry_by_transpose(&a),
                "case {case}, n {n}"
            );
            if case % 4 == 0 {
                assert_eq!(max_asymmetry(&a), None, "case {case} is symmetric");
            }
        }
    }
}
