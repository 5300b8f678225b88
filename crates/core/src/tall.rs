//! Dense kernels for **tall-skinny** operands (`n × k` with `k ≪ n`: a
//! Krylov basis, a block of vectors): `Vᵀ W`, `W − V H` and `V S` through
//! faer's sequential gemm on independent row chunks in parallel, so no
//! spin-synchronised parallel gemm runs on a tiny output. Used by the
//! Lanczos iteration (`dashpot-modal`) and the Krylov FRF basis
//! (`dashpot-frequency`).
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows per chunk of the tall-skinny products (a chunk of `V` stays in
/// cache while it is used).
pub const ROW_CHUNK: usize = 8192;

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
    row_gemm(v, h, w, Accum::Add, -1.0, par)
}

/// `X = V S` (`V: n × k`, `S: k × p`) into `x` (`n × p`), row-chunked
/// (`X` is written once, never read).
pub fn combine(v: MatRef<'_, f64>, s: MatRef<'_, f64>, x: MatMut<'_, f64>, par: Par) {
    row_gemm(v, s, x, Accum::Replace, 1.0, par)
}

/// `X ← α V S` (`Replace`) or `X ← X + α V S` (`Add`) for tall-skinny
/// `V`, `X`: independent row chunks, each a sequential gemm.
fn row_gemm(
    v: MatRef<'_, f64>,
    s: MatRef<'_, f64>,
    x: MatMut<'_, f64>,
    accum: Accum,
    alpha: f64,
    par: Par,
) {
    let n = v.nrows();
    if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
        matmul(x, accum, v, s, alpha, Par::Seq);
        return;
    }
    // column-major X: split its rows into disjoint chunks
    row_chunks(x)
        .into_par_iter()
        .enumerate()
        .for_each(|(c, xc)| {
            let r0 = c * ROW_CHUNK;
            let rows = xc.nrows();
            matmul(xc, accum, v.subrows(r0, rows), s, alpha, Par::Seq);
        });
}

/// Disjoint row chunks of `ROW_CHUNK` rows of a column-major block.
pub fn row_chunks(w: MatMut<'_, f64>) -> Vec<MatMut<'_, f64>> {
    let n = w.nrows();
    let mut out = Vec::with_capacity(n.div_ceil(ROW_CHUNK));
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
}
