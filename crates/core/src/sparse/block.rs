//! Products of a symmetric sparse matrix (both triangles stored) with a
//! block of vectors: one pass over the matrix for up to eight columns,
//! the block staged row-major so every entry reads its columns' values
//! from one cache line, and [`NodeRuns`]: the entries of a finite-element
//! matrix come in runs of a node's consecutive DOFs, read as one `u32`
//! row per run (the products are bound by memory bandwidth).
//!
//! Used by the Lanczos iteration (`M` products of its blocks, the
//! residuals `K Y` and `|K||Y|`) and by the damped-mode solver (the
//! `M`, `D` products of each step, the residuals of its modes).
use rayon::prelude::*;

use crate::sparse::SparseMat;
use crate::tall::{inner, par_for, view, PAR_MIN_ROWS};

/// `Y = A X` for a symmetric `A` stored with both triangles and a block `X`
/// of `b` columns (column-major, `n × b`). One pass over the entries of
/// `A` serves all `b` columns: `y_{j,c} = Σ_k A_{kj} x_{k,c}` (`A = Aᵀ`).
/// `X` is first staged row-major, so each entry of `A` reads `b`
/// contiguous values (one cache line for `b ≤ 8`) instead of `b` values
/// `n` apart. `scratch` is resized to `n b` values (the row-major staging
/// of `X`); each row of the result goes straight into the columns of `Y`.
pub fn sym_matmat(
    a: &(impl Operand + ?Sized),
    x: &[f64],
    y: &mut [f64],
    b: usize,
    scratch: &mut Vec<f64>,
) {
    if b == 1 && a.run_length() == 0 {
        crate::sparse::sym_matvec(a.matrix().as_ref(), x, y);
        return;
    }
    block_product::<false, false, false>(a, x, (y, &mut []), b, scratch);
}

/// [`sym_matmat`] that also returns the Gram matrix `G = Xᵀ Y = Xᵀ A X`
/// (`b × b`), summed row by row while each row of `Y` is in registers
/// (no second pass over `X` and `Y`). Blocks wider than the widest
/// kernel, and `b = 1`, form `G` with one more pass. `b` is
/// `x.len() / n`.
pub fn sym_matmat_gram(
    a: &(impl Operand + ?Sized),
    x: &[f64],
    y: &mut [f64],
    scratch: &mut Vec<f64>,
) -> Gram {
    let n = a.matrix().ncols();
    let b = x.len() / n.max(1);
    if b == 1 || b > MAX_WIDTH {
        sym_matmat(a, x, y, b, scratch);
        let mut g = faer::Mat::zeros(b, b);
        inner(view(x, n, b), view(y, n, b), g.as_mut(), par_for(n));
        return g;
    }
    block_product::<false, true, false>(a, x, (y, &mut []), b, scratch)
}

/// `Y = A X` and `Y_abs = |A| |X|` in one pass over `A` (the residual and
/// its rounding level); layout as [`sym_matmat`].
pub fn sym_and_abs_matmat(
    a: &(impl Operand + ?Sized),
    x: &[f64],
    (y, y_abs): (&mut [f64], &mut [f64]),
    b: usize,
    scratch: &mut Vec<f64>,
) {
    block_product::<false, false, true>(a, x, (y, y_abs), b, scratch);
}

/// A small dense Gram matrix.
pub type Gram = faer::Mat<f64>;

/// `Y = |A| |X|` (entrywise absolute values), the block form of the
/// rounding-level estimate `ε ‖|A||x|‖`; layout as [`sym_matmat`].
pub fn abs_matmat(
    a: &(impl Operand + ?Sized),
    x: &[f64],
    y: &mut [f64],
    b: usize,
    scratch: &mut Vec<f64>,
) {
    block_product::<true, false, false>(a, x, (y, &mut []), b, scratch);
}

/// `Y = A X` (`|A| |X|` with `ABS`), and with `GRAM` (and
/// `b ≤ MAX_WIDTH`) the Gram matrix `Xᵀ Y` of the staged rows (else an
/// empty matrix). With `PAIR`, also `Y_abs = |A| |X|` in the same pass
/// over `A` (`y_abs`: `n × b`; empty otherwise).
fn block_product<const ABS: bool, const GRAM: bool, const PAIR: bool>(
    a: &(impl Operand + ?Sized),
    x: &[f64],
    (y, y_abs): (&mut [f64], &mut [f64]),
    b: usize,
    scratch: &mut Vec<f64>,
) -> faer::Mat<f64> {
    let n = a.matrix().ncols();
    assert_eq!(x.len(), n * b);
    assert_eq!(y.len(), n * b);
    assert_eq!(y_abs.len(), if PAIR { n * b } else { 0 });
    if b == 0 {
        return faer::Mat::zeros(0, 0);
    }
    if b > MAX_WIDTH {
        assert!(!GRAM, "the Gram product needs b ≤ MAX_WIDTH");
        // wider blocks go in balanced column groups of at most MAX_WIDTH
        // (one more pass over A per group, but each with its row of
        // accumulators in registers: the run-time-width loop keeps them in
        // memory and was 3-5x slower per column at b = 21)
        let groups = b.div_ceil(MAX_WIDTH);
        let mut c0 = 0;
        for gi in 0..groups {
            let g = (b - c0).div_ceil(groups - gi);
            let cols = c0 * n..(c0 + g) * n;
            let ya = if PAIR {
                &mut y_abs[cols.clone()]
            } else {
                &mut [][..]
            };
            block_product::<ABS, false, PAIR>(a, &x[cols.clone()], (&mut y[cols], ya), g, scratch);
            c0 += g;
        }
        return faer::Mat::zeros(0, 0);
    }
    scratch.resize(n * b, 0.0);
    let xr = &mut scratch[..n * b];
    let m = a.matrix();
    let csc = Csc {
        cp: m.symbolic().col_ptr(),
        ri: m.symbolic().row_idx(),
        val: m.val(),
        starts: a.run_starts(),
    };
    let run = a.run_length();
    let rows = |(r0, r): (usize, &mut [f64])| {
        let i0 = r0 * STAGE_ROWS;
        for (i, row) in r.chunks_mut(b).enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                let xv = x[i0 + i + c * n];
                *v = if ABS { xv.abs() } else { xv };
            }
        }
    };
    let chunk = STAGE_ROWS * b;
    if n < PAR_MIN_ROWS {
        xr.chunks_mut(chunk).enumerate().for_each(rows);
    } else {
        xr.par_chunks_mut(chunk).enumerate().for_each(rows);
    }
    let xr = &*xr;
    // per task: its rows of A X (and of |A||X|), written straight into
    // the column-major outputs (one row piece of every column), and with
    // GRAM their part of Xᵀ A X
    let tasks = n.div_ceil(STAGE_ROWS);
    let out_parts = column_pieces(y, n, tasks);
    let abs_parts = if PAIR {
        column_pieces(y_abs, n, tasks)
    } else {
        (0..tasks).map(|_| Vec::new()).collect()
    };
    let prod = |(r0, (mut out, mut out_abs)): (usize, (Pieces<'_>, Pieces<'_>))| {
        let (out, out_abs) = (&mut out[..], &mut out_abs[..]);
        let j0 = r0 * STAGE_ROWS;
        macro_rules! widths {
            ($r:literal: $($w:literal)*) => {
                match b {
                    $($w => product_rows::<$w, $r, ABS, GRAM, PAIR>(csc, xr, out, out_abs, j0),)*
                    _ => unreachable!("b ≤ MAX_WIDTH"),
                }
            };
        }
        match run {
            6 => widths!(6: 1 2 3 4 5 6 7 8),
            3 => widths!(3: 1 2 3 4 5 6 7 8),
            _ => widths!(0: 1 2 3 4 5 6 7 8),
        }
    };
    let add = |mut p: [f64; MAX_WIDTH * MAX_WIDTH], q: [f64; MAX_WIDTH * MAX_WIDTH]| {
        for (u, v) in p.iter_mut().zip(q) {
            *u += v;
        }
        p
    };
    let zero = [0.0; MAX_WIDTH * MAX_WIDTH];
    let gram = if n < PAR_MIN_ROWS {
        out_parts
            .into_iter()
            .zip(abs_parts)
            .enumerate()
            .map(prod)
            .fold(zero, add)
    } else {
        // the tasks' parts summed in task order, as above: the same
        // rounding on every run (a parallel reduce associates them as the
        // threads happen to split the work)
        out_parts
            .into_par_iter()
            .zip(abs_parts)
            .enumerate()
            .map(prod)
            .collect::<Vec<_>>()
            .into_iter()
            .fold(zero, add)
    };
    if GRAM {
        faer::Mat::from_fn(b, b, |i, j| gram[i * b + j])
    } else {
        faer::Mat::zeros(0, 0)
    }
}

/// One task's row piece of every output column.
type Pieces<'a> = Vec<&'a mut [f64]>;

/// The columns of a column-major `y` (`n` rows) cut into the row pieces of
/// `tasks` tasks of [`STAGE_ROWS`] rows: per task, its piece of every
/// column.
fn column_pieces(y: &mut [f64], n: usize, tasks: usize) -> Vec<Pieces<'_>> {
    let mut per: Vec<Pieces<'_>> = (0..tasks).map(|_| Vec::new()).collect();
    for col in y.chunks_mut(n) {
        for (t, piece) in col.chunks_mut(STAGE_ROWS).enumerate() {
            per[t].push(piece);
        }
    }
    per
}

/// The widest block [`sym_matmat`] and [`abs_matmat`] run in one pass
/// (the widths with a compiled kernel).
const MAX_WIDTH: usize = 8;

/// Rows per parallel task of the block products (large tasks: few
/// synchronisations on a loaded machine).
const STAGE_ROWS: usize = 16384;

/// The compressed columns of a symmetric matrix (both triangles: column
/// `j` is also row `j`), and the first row of each run of its entries
/// when they come in runs ([`NodeRuns`]; empty otherwise).
#[derive(Clone, Copy)]
struct Csc<'a> {
    cp: &'a [usize],
    ri: &'a [usize],
    val: &'a [f64],
    starts: &'a [u32],
}

/// Rows `j0..` of `A X` (row-major `xr`, `B` columns) into the `B` column
/// pieces `out` (and, with `PAIR`, of `|A||X|` into `out_abs`); with
/// `GRAM`, returns `Σ_j x_jᵀ (A X)_j` over those rows (`B × B` row-major in
/// the first `B²` values), else zeros. With `R > 0` the entries of each
/// column come in runs of `R` consecutive rows, the `r`-th run (entries
/// `rR..rR + R`) starting at row `starts[r]`; with `R = 0` each entry's row
/// is read from `ri`.
#[inline]
fn product_rows<
    const B: usize,
    const R: usize,
    const ABS: bool,
    const GRAM: bool,
    const PAIR: bool,
>(
    a: Csc<'_>,
    xr: &[f64],
    out: &mut [&mut [f64]],
    out_abs: &mut [&mut [f64]],
    j0: usize,
) -> [f64; MAX_WIDTH * MAX_WIDTH] {
    let out: &mut [&mut [f64]; B] = out.try_into().expect("B output columns");
    let rows = out[0].len();
    let mut g = [[0.0f64; B]; B];
    for jj in 0..rows {
        let j = j0 + jj;
        let mut acc = [0.0f64; B];
        let mut acc_abs = [0.0f64; B];
        let mut add = |v: f64, xi: &[f64; B]| {
            let v = if ABS { v.abs() } else { v };
            for c in 0..B {
                acc[c] += v * xi[c];
            }
            if PAIR {
                for c in 0..B {
                    acc_abs[c] += v.abs() * xi[c].abs();
                }
            }
        };
        if R == 0 {
            for k in a.cp[j]..a.cp[j + 1] {
                let i = a.ri[k];
                add(
                    a.val[k],
                    xr[i * B..(i + 1) * B].try_into().expect("B values"),
                );
            }
        } else {
            // (R ≥ 1 here: the max only keeps the division visibly safe)
            let run = R.max(1);
            for r in a.cp[j] / run..a.cp[j + 1] / run {
                let i = a.starts[r] as usize;
                let vals: &[f64; R] = a.val[r * R..(r + 1) * R].try_into().expect("R values");
                let xs = &xr[i * B..(i + R) * B];
                for (t, &v) in vals.iter().enumerate() {
                    add(v, xs[t * B..(t + 1) * B].try_into().expect("B values"));
                }
            }
        }
        for c in 0..B {
            out[c][jj] = acc[c];
        }
        if PAIR {
            for c in 0..B {
                out_abs[c][jj] = acc_abs[c];
            }
        }
        if GRAM {
            let xj: &[f64; B] = xr[j * B..(j + 1) * B].try_into().expect("B values");
            for (gr, &xv) in g.iter_mut().zip(xj) {
                for c in 0..B {
                    gr[c] += xv * acc[c];
                }
            }
        }
    }
    let mut flat = [0.0; MAX_WIDTH * MAX_WIDTH];
    for (r, gr) in g.iter().enumerate() {
        flat[r * B..(r + 1) * B].copy_from_slice(gr);
    }
    flat
}

/// A symmetric sparse matrix (both triangles stored) as the block
/// products read it: a plain [`SparseMat`], or one prepared with
/// [`NodeRuns`].
pub trait Operand: Sync {
    /// The matrix.
    fn matrix(&self) -> &SparseMat;
    /// `R` when the entries of every column come in runs of `R`
    /// consecutive rows, else 0.
    fn run_length(&self) -> usize {
        0
    }
    /// The first row of each run (empty when [`run_length`](Self::run_length) is 0).
    fn run_starts(&self) -> &[u32] {
        &[]
    }
}

impl Operand for SparseMat {
    fn matrix(&self) -> &SparseMat {
        self
    }
}

/// A matrix whose entries come in runs of consecutive rows, the DOFs of a
/// node (6 for a frame, 3 for a truss, in the assembled DOF order): the
/// block products then read one `u32` row per run instead of a `usize`
/// per entry (8 + 4/R bytes per entry instead of 16: the products are
/// bound by memory bandwidth). Built once per solve; where the structure
/// is absent (a lumped mass, a constrained DOF in the middle of a node)
/// it is the plain matrix.
pub struct NodeRuns<'a> {
    a: &'a SparseMat,
    run: usize,
    starts: Vec<u32>,
}

/// The run lengths [`NodeRuns`] looks for, longest first (those with a
/// compiled kernel).
const RUN_LENGTHS: [usize; 2] = [6, 3];

impl<'a> NodeRuns<'a> {
    /// Finds the longest run length of `RUN_LENGTHS` the whole matrix
    /// has (one pass over its row indices per length tried, on all
    /// threads), or none. A run need not start at a multiple of its
    /// length: it is `R` consecutive rows of one column.
    pub fn new(a: &'a SparseMat) -> Self {
        let n = a.ncols();
        let (cp, ri) = (a.symbolic().col_ptr(), a.symbolic().row_idx());
        for r in RUN_LENGTHS {
            // runs within columns: every column's entries a multiple of r
            if u32::try_from(n).is_err() || cp.iter().any(|&p| p % r != 0) {
                continue;
            }
            let nnz = cp[n];
            let runs = &ri[..nnz];
            let ok = runs
                .par_chunks(r)
                .all(|run| run.iter().enumerate().all(|(t, &i)| i == run[0] + t));
            if ok {
                let starts = runs.par_chunks(r).map(|run| run[0] as u32).collect();
                return NodeRuns { a, run: r, starts };
            }
        }
        NodeRuns {
            a,
            run: 0,
            starts: Vec::new(),
        }
    }
}

impl Operand for NodeRuns<'_> {
    fn matrix(&self) -> &SparseMat {
        self.a
    }
    fn run_length(&self) -> usize {
        self.run
    }
    fn run_starts(&self) -> &[u32] {
        &self.starts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;
    use crate::sparse::Pattern;

    /// A symmetric banded matrix with mixed signs (both triangles stored).
    fn banded(n: usize) -> SparseMat {
        let mut blocks = Vec::new();
        let mut t = Vec::new();
        let mut rng = SplitMix64::new(7);
        for i in 0..n {
            t.push((i, i, 3.0 + rng.next_f64()));
            for d in [1usize, 7, 50] {
                if i + d < n {
                    let v = rng.next_f64();
                    blocks.push([i, i + d]);
                    t.push((i, i + d, v));
                    t.push((i + d, i, v));
                }
            }
        }
        Pattern::from_blocks(n, blocks.iter().map(|b| &b[..])).assemble(t)
    }

    fn abs_of(a: &SparseMat) -> SparseMat {
        let n = a.nrows();
        let mut t = Vec::new();
        for j in 0..n {
            for (&i, v) in a
                .symbolic()
                .row_idx_of_col_raw(j)
                .iter()
                .zip(a.val_of_col(j))
            {
                t.push((i, j, v.abs()));
            }
        }
        Pattern::of(a).assemble(t)
    }

    #[test]
    fn block_products_equal_column_by_column_products() {
        // below and above the parallel threshold
        for n in [300usize, 3 * STAGE_ROWS + 17] {
            let a = banded(n);
            let abs_a = abs_of(&a);
            let mut rng = SplitMix64::new(n as u64);
            let mut scratch = Vec::new();
            for b in [1usize, 2, 3, 6, 8, 11] {
                let mut x = vec![0.0; n * b];
                rng.fill(&mut x);
                let (mut y, mut ya) = (vec![0.0; n * b], vec![0.0; n * b]);
                sym_matmat(&a, &x, &mut y, b, &mut scratch);
                abs_matmat(&a, &x, &mut ya, b, &mut scratch);
                for c in 0..b {
                    let col = c * n..(c + 1) * n;
                    let xa: Vec<f64> = x[col.clone()].iter().map(|v| v.abs()).collect();
                    let (mut r, mut ra) = (vec![0.0; n], vec![0.0; n]);
                    crate::sparse::sym_matvec(a.as_ref(), &x[col.clone()], &mut r);
                    crate::sparse::sym_matvec(abs_a.as_ref(), &xa, &mut ra);
                    for ((p, q), (pa, qa)) in
                        y[col.clone()].iter().zip(&r).zip(ya[col].iter().zip(&ra))
                    {
                        assert!((p - q).abs() <= 1e-13 * (1.0 + q.abs()), "n={n} b={b}");
                        assert!((pa - qa).abs() <= 1e-13 * (1.0 + qa.abs()), "n={n} b={b}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_fused_gram_matrix_is_x_transpose_a_x() {
        // below and above the parallel threshold; widths with a fused
        // kernel and the two that form G with a second pass
        for n in [300usize, 3 * STAGE_ROWS + 17] {
            let a = banded(n);
            let mut rng = SplitMix64::new(3 + n as u64);
            let mut scratch = Vec::new();
            for b in [1usize, 2, 5, 6, 8, 11] {
                let mut x = vec![0.0; n * b];
                rng.fill(&mut x);
                let (mut y, mut y2) = (vec![0.0; n * b], vec![0.0; n * b]);
                let g = sym_matmat_gram(&a, &x, &mut y, &mut scratch);
                sym_matmat(&a, &x, &mut y2, b, &mut scratch);
                assert_eq!(y, y2, "the product itself is unchanged, n={n} b={b}");
                for i in 0..b {
                    for j in 0..b {
                        let col = |c: usize| c * n..(c + 1) * n;
                        let want: f64 = x[col(i)].iter().zip(&y2[col(j)]).map(|(p, q)| p * q).sum();
                        let scale: f64 = x[col(i)]
                            .iter()
                            .zip(&y2[col(j)])
                            .map(|(p, q)| (p * q).abs())
                            .sum();
                        assert!(
                            (g[(i, j)] - want).abs() <= 1e-13 * scale,
                            "n={n} b={b} G[{i},{j}] = {} vs {want}",
                            g[(i, j)]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_paired_product_is_the_product_and_the_absolute_product() {
        for n in [300usize, 3 * STAGE_ROWS + 17] {
            let a = banded(n);
            let mut rng = SplitMix64::new(11 + n as u64);
            let mut scratch = Vec::new();
            for b in [1usize, 3, 8, 11] {
                let mut x = vec![0.0; n * b];
                rng.fill(&mut x);
                let (mut y, mut ya) = (vec![0.0; n * b], vec![0.0; n * b]);
                sym_and_abs_matmat(&a, &x, (&mut y, &mut ya), b, &mut scratch);
                let (mut y1, mut ya1) = (vec![0.0; n * b], vec![0.0; n * b]);
                block_product::<false, false, false>(&a, &x, (&mut y1, &mut []), b, &mut scratch);
                abs_matmat(&a, &x, &mut ya1, b, &mut scratch);
                // the same products summed in the same order
                assert_eq!(y, y1, "n={n} b={b}");
                assert_eq!(ya, ya1, "n={n} b={b}");
            }
        }
    }

    /// A symmetric matrix of `nodes` nodes with `r` DOFs each, node `i`
    /// coupled to `i + d` for `d` in 1, 3, 40 (full `r × r` blocks, the
    /// pattern an element assembly gives), random values.
    fn node_blocked(nodes: usize, r: usize) -> SparseMat {
        let n = nodes * r;
        let dofs = |i: usize| (i * r..(i + 1) * r).collect::<Vec<_>>();
        let mut blocks = Vec::new();
        for i in 0..nodes {
            for d in [1usize, 3, 40] {
                if i + d < nodes {
                    blocks.push([dofs(i), dofs(i + d)].concat());
                }
            }
        }
        let pattern = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
        let mut rng = SplitMix64::new(nodes as u64 + r as u64);
        let mut t = Vec::new();
        let probe = pattern.assemble(std::iter::empty());
        for j in 0..n {
            for &i in probe.symbolic().row_idx_of_col_raw(j) {
                if i <= j {
                    let v = rng.next_f64() - 0.5 + if i == j { 4.0 } else { 0.0 };
                    t.push((i, j, v));
                    if i != j {
                        t.push((j, i, v));
                    }
                }
            }
        }
        pattern.assemble(t)
    }

    #[test]
    fn node_runs_are_found_where_every_column_has_them() {
        // frames (6 DOFs a node) and trusses (3)
        assert_eq!(NodeRuns::new(&node_blocked(50, 6)).run_length(), 6);
        assert_eq!(NodeRuns::new(&node_blocked(50, 3)).run_length(), 3);
        // 2-DOF nodes: runs of 2 only (no kernel; the columns' entry
        // counts are not multiples of 3 or 6)
        assert_eq!(NodeRuns::new(&node_blocked(51, 2)).run_length(), 0);
        // a node of 6 DOFs with a DOF removed (a support): not aligned
        let a = node_blocked(50, 6);
        let n = a.nrows();
        let keep: Vec<usize> = (0..n).filter(|&i| i != 13).collect();
        let mut t = Vec::new();
        for (jn, &j) in keep.iter().enumerate() {
            for (&i, &v) in a
                .symbolic()
                .row_idx_of_col_raw(j)
                .iter()
                .zip(a.val_of_col(j))
            {
                if let Ok(inew) = keep.binary_search(&i) {
                    t.push((inew, jn, v));
                }
            }
        }
        let cols: Vec<Vec<usize>> = (0..keep.len())
            .map(|jn| {
                let mut rows: Vec<usize> = t.iter().filter(|e| e.1 == jn).map(|e| e.0).collect();
                rows.sort_unstable();
                rows
            })
            .collect();
        let reduced = Pattern::from_columns(cols).assemble(t);
        assert_eq!(NodeRuns::new(&reduced).run_length(), 0);
        // 6-DOF nodes numbered from DOF 3 on (a cyclic shift by 3): the
        // node of DOFs n-3..n and 0..3 breaks the runs of 6 in its
        // columns, runs of 3 remain
        let shift = |i: usize| (i + 3) % n;
        let mut t = Vec::new();
        let mut cols = vec![Vec::new(); n];
        for j in 0..n {
            for (&i, &v) in a
                .symbolic()
                .row_idx_of_col_raw(j)
                .iter()
                .zip(a.val_of_col(j))
            {
                t.push((shift(i), shift(j), v));
                cols[shift(j)].push(shift(i));
            }
        }
        let shifted = Pattern::from_columns(cols).assemble(t);
        let runs = NodeRuns::new(&shifted);
        assert_eq!(runs.run_length(), 3);
        let x: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let (mut y0, mut y1) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
        let x2 = [x.clone(), x.iter().map(|v| v * v).collect()].concat();
        let mut scratch = Vec::new();
        sym_matmat(&shifted, &x2, &mut y0, 2, &mut scratch);
        sym_matmat(&runs, &x2, &mut y1, 2, &mut scratch);
        assert_eq!(y0, y1);
        // a lumped (diagonal) mass
        let diag = Pattern::from_blocks(12, std::iter::empty())
            .assemble((0..12).map(|i| (i, i, 1.0 + i as f64)));
        assert_eq!(NodeRuns::new(&diag).run_length(), 0);
    }

    #[test]
    fn products_read_by_node_runs_equal_the_entry_by_entry_products() {
        // below and above the parallel threshold, both run lengths
        for (nodes, r) in [(60usize, 6usize), (50, 3), (3 * STAGE_ROWS / 6 + 5, 6)] {
            let a = node_blocked(nodes, r);
            let runs = NodeRuns::new(&a);
            assert_eq!(runs.run_length(), r);
            let n = a.nrows();
            let mut rng = SplitMix64::new(nodes as u64);
            let mut scratch = Vec::new();
            for b in [1usize, 2, 3, 5, 6, 8, 11] {
                let mut x = vec![0.0; n * b];
                rng.fill(&mut x);
                let zeros = || vec![0.0; n * b];
                let (mut y0, mut y1) = (zeros(), zeros());
                sym_matmat(&a, &x, &mut y0, b, &mut scratch);
                sym_matmat(&runs, &x, &mut y1, b, &mut scratch);
                // the same terms summed in the same order
                assert_eq!(y0, y1, "A X, n={n} r={r} b={b}");
                let (mut a0, mut a1) = (zeros(), zeros());
                abs_matmat(&a, &x, &mut a0, b, &mut scratch);
                abs_matmat(&runs, &x, &mut a1, b, &mut scratch);
                assert_eq!(a0, a1, "|A||X|, n={n} r={r} b={b}");
                let (mut p0, mut p1) = (zeros(), zeros());
                sym_and_abs_matmat(&a, &x, (&mut y0, &mut p0), b, &mut scratch);
                sym_and_abs_matmat(&runs, &x, (&mut y1, &mut p1), b, &mut scratch);
                assert_eq!((&y0, &p0), (&y1, &p1), "pair, n={n} r={r} b={b}");
                let g0 = sym_matmat_gram(&a, &x, &mut y0, &mut scratch);
                let g1 = sym_matmat_gram(&runs, &x, &mut y1, &mut scratch);
                assert_eq!(y0, y1, "gram product, n={n} r={r} b={b}");
                // G is summed over the rows' tasks in a parallel reduction
                // whose order may change from call to call
                let scale: f64 = x.iter().zip(&y0).map(|(p, q)| (p * q).abs()).sum();
                for i in 0..b {
                    for j in 0..b {
                        assert!(
                            (g0[(i, j)] - g1[(i, j)]).abs() <= 1e-14 * scale,
                            "G, n={n} r={r} b={b}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn the_block_products_gram_matrix_does_not_depend_on_the_thread_count() {
        // summed over the row tasks in task order: the same bits on 1 to 4
        // threads, so a solve repeats bit for bit
        let nodes = 12 * STAGE_ROWS / 6 + 7;
        let a = node_blocked(nodes, 6);
        let n = a.nrows();
        let b = 6;
        let mut rng = SplitMix64::new(42);
        let mut x = vec![0.0; n * b];
        rng.fill(&mut x);
        let sums = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut y = vec![0.0; n * b];
                let g = sym_matmat_gram(&NodeRuns::new(&a), &x, &mut y, &mut Vec::new());
                let bits: Vec<u64> = (0..b)
                    .flat_map(|i| (0..b).map(move |j| (i, j)))
                    .map(|(i, j)| g[(i, j)].to_bits())
                    .collect();
                (bits, y)
            })
        };
        let one = sums(1);
        for threads in 2..=4 {
            assert_eq!(sums(threads), one, "{threads} threads");
        }
    }
}
