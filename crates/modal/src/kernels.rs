//! Block kernels used by the Lanczos iteration: the symmetric sparse
//! product with a block of vectors (one pass over `M` for all columns),
//! dense tall-skinny products through faer's gemm, and a small
//! deterministic random generator for start vectors.
use dashpot_core::SparseMat;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Below this many rows the block product runs sequentially.
const PAR_MIN_ROWS: usize = 4096;

/// `Y = A X` for a symmetric `A` stored with both triangles and a block `X`
/// of `b` columns (column-major, `n × b`). One pass over the entries of
/// `A` serves all `b` columns: `y_{j,c} = Σ_k A_{kj} x_{k,c}` (`A = Aᵀ`).
/// `X` is first staged row-major, so each entry of `A` reads `b`
/// contiguous values (one cache line for `b ≤ 8`) instead of `b` values
/// `n` apart. `scratch` is resized to `2 n b` values (row-major staging of
/// `X` and of the result for the parallel pass).
pub fn sym_matmat(a: &SparseMat, x: &[f64], y: &mut [f64], b: usize, scratch: &mut Vec<f64>) {
    let n = a.ncols();
    assert_eq!(x.len(), n * b);
    assert_eq!(y.len(), n * b);
    if b == 1 {
        dashpot_core::sparse::sym_matvec(a.as_ref(), x, y);
        return;
    }
    scratch.resize(2 * n * b, 0.0);
    let (xr, out_r) = scratch.split_at_mut(n * b);
    let col_ptr = a.symbolic().col_ptr();
    let row_idx = a.symbolic().row_idx();
    let val = a.val();
    let stage = |(i, r): (usize, &mut [f64])| {
        for (c, v) in r.iter_mut().enumerate() {
            *v = x[i + c * n];
        }
    };
    let xr_ref: &[f64];
    if n < PAR_MIN_ROWS {
        xr.chunks_mut(b).enumerate().for_each(stage);
        xr_ref = xr;
        let row = |j: usize, out: &mut [f64]| {
            out.fill(0.0);
            for k in col_ptr[j]..col_ptr[j + 1] {
                let (i, v) = (row_idx[k], val[k]);
                for (o, xv) in out.iter_mut().zip(&xr_ref[i * b..(i + 1) * b]) {
                    *o += v * xv;
                }
            }
        };
        for (j, out) in out_r.chunks_mut(b).enumerate() {
            row(j, out);
        }
    } else {
        xr.par_chunks_mut(b)
            .with_min_len(4096)
            .enumerate()
            .for_each(stage);
        xr_ref = xr;
        let row = |j: usize, out: &mut [f64]| {
            out.fill(0.0);
            for k in col_ptr[j]..col_ptr[j + 1] {
                let (i, v) = (row_idx[k], val[k]);
                for (o, xv) in out.iter_mut().zip(&xr_ref[i * b..(i + 1) * b]) {
                    *o += v * xv;
                }
            }
        };
        out_r
            .par_chunks_mut(b)
            .with_min_len(512)
            .enumerate()
            .for_each(|(j, out)| row(j, out));
    }
    // transpose the row-major staging into the column-major result
    let out_r = &*out_r;
    y.par_chunks_mut(n).enumerate().for_each(|(c, yc)| {
        for (j, v) in yc.iter_mut().enumerate() {
            *v = out_r[j * b + c];
        }
    });
}

/// Column-major view of the first `cols` columns of an `n`-row buffer.
#[inline]
pub fn view(buf: &[f64], n: usize, cols: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(&buf[..n * cols], n, cols)
}

/// Mutable column-major view.
#[inline]
pub fn view_mut(buf: &mut [f64], n: usize, cols: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(&mut buf[..n * cols], n, cols)
}

/// The parallelism used for tall-skinny dense products: rayon for long
/// vectors, sequential for small ones.
pub fn par_for(n: usize) -> Par {
    if n >= PAR_MIN_ROWS {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}

/// Rows per chunk of the tall-skinny products (a chunk of `V` stays in
/// cache while it is used).
const ROW_CHUNK: usize = 8192;

/// `H = Vᵀ W` (`V: n × k`, `W: n × b`, `H: k × b`) for tall-skinny
/// operands: rows are split into chunks, each chunk does a sequential gemm
/// into its own `k × b` partial sum, and the partial sums are added (no
/// spin-synchronised parallel gemm on a tiny output).
pub fn inner(v: MatRef<'_, f64>, w: MatRef<'_, f64>, mut h: MatMut<'_, f64>, par: Par) {
    let (n, k, b) = (v.nrows(), v.ncols(), w.ncols());
    if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
        matmul(h.as_mut(), Accum::Replace, v.transpose(), w, 1.0, Par::Seq);
        return;
    }
    let chunks = n.div_ceil(ROW_CHUNK);
    let sum = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let r0 = c * ROW_CHUNK;
            let rows = ROW_CHUNK.min(n - r0);
            let mut part = faer::Mat::<f64>::zeros(k, b);
            matmul(
                part.as_mut(),
                Accum::Replace,
                v.subrows(r0, rows).transpose(),
                w.subrows(r0, rows),
                1.0,
                Par::Seq,
            );
            part
        })
        .reduce(
            || faer::Mat::<f64>::zeros(k, b),
            |mut a, p| {
                a += &p;
                a
            },
        );
    h.copy_from(&sum);
}

/// `W ← W − V H` for tall-skinny `V`, `W`: independent row chunks, each a
/// sequential gemm.
pub fn subtract(v: MatRef<'_, f64>, h: MatRef<'_, f64>, w: MatMut<'_, f64>, par: Par) {
    let n = v.nrows();
    if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
        matmul(w, Accum::Add, v, h, -1.0, Par::Seq);
        return;
    }
    // column-major W: split its rows into disjoint chunks
    let chunks: Vec<MatMut<'_, f64>> = {
        let mut out = Vec::new();
        let mut rest = w;
        let mut r0 = 0;
        while r0 < n {
            let rows = ROW_CHUNK.min(n - r0);
            let (top, bottom) = rest.split_at_row_mut(rows);
            out.push(top);
            rest = bottom;
            r0 += rows;
        }
        out
    };
    chunks.into_par_iter().enumerate().for_each(|(c, wc)| {
        let r0 = c * ROW_CHUNK;
        let rows = wc.nrows();
        matmul(wc, Accum::Add, v.subrows(r0, rows), h, -1.0, Par::Seq);
    });
}

/// `X = V S` (`V: n × k`, `S: k × p`) into `x` (`n × p`), row-chunked.
pub fn combine(v: MatRef<'_, f64>, s: MatRef<'_, f64>, mut x: MatMut<'_, f64>, par: Par) {
    x.fill(0.0);
    // X − V (−S) = V S
    let neg = faer::Mat::from_fn(s.nrows(), s.ncols(), |i, j| -s[(i, j)]);
    subtract(v, neg.as_ref(), x.as_mut(), par);
}

/// Below this length the level-1 kernels ([`dot`], [`axpy`]) run
/// sequentially: they are memory-bound, and the within-block
/// Gram–Schmidt calls them hundreds of times per step, where waking the
/// thread pool (slow on a loaded machine) costs more than a second core
/// gains.
const PAR_MIN_LEVEL1: usize = 1 << 19;

/// `xᵀ y` for two slices.
#[inline]
pub fn dot(x: &[f64], y: &[f64]) -> f64 {
    if x.len() >= PAR_MIN_LEVEL1 {
        x.par_chunks(1 << 14)
            .zip(y.par_chunks(1 << 14))
            .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>())
            .sum()
    } else {
        x.iter().zip(y).map(|(p, q)| p * q).sum()
    }
}

/// `y ← y + alpha x`.
#[inline]
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    if y.len() >= PAR_MIN_LEVEL1 {
        y.par_chunks_mut(1 << 14)
            .zip(x.par_chunks(1 << 14))
            .for_each(|(b, a)| b.iter_mut().zip(a).for_each(|(q, p)| *q += alpha * p));
    } else {
        y.iter_mut().zip(x).for_each(|(q, p)| *q += alpha * p);
    }
}

/// `x ← alpha x`.
#[inline]
pub fn scale(alpha: f64, x: &mut [f64]) {
    x.iter_mut().for_each(|v| *v *= alpha);
}

/// Euclidean norm.
pub fn norm2(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

/// SplitMix64: a tiny, deterministic generator for Lanczos start vectors
/// (reproducible runs; no dependency).
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[-1, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (2.0 / (1u64 << 53) as f64) - 1.0
    }

    /// Fills `x` with uniform values in `[-1, 1)`.
    pub fn fill(&mut self, x: &mut [f64]) {
        x.iter_mut().for_each(|v| *v = self.next_f64());
    }
}
