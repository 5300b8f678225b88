//! Dense kernels for **tall-skinny** operands (`n × k` with `k ≪ n`: a
//! Krylov basis, a block of vectors): `Vᵀ W`, `W − V H` and `V S` on
//! independent row chunks in parallel, so no spin-synchronised parallel
//! gemm runs on a tiny output. Used by the Lanczos iteration
//! (`dashpot-modal`) and the Krylov FRF basis (`dashpot-frequency`).
//!
//! These products are memory-bound streams over `V` (each entry of `V`
//! meets `b ≤ 6` entries of the small factor: `2b` flops per 8 bytes), so
//! the column-major case runs register-blocked kernels that read each
//! entry of `V` exactly once ([`inner`]: two columns of `V` against up to
//! six of `W` in registers over a `SUB`-row block of `W` kept in L1;
//! [`subtract`], [`combine`]: an `8 × b` block of the result held in
//! registers while every column of `V` passes), compiled for AVX2 when the
//! CPU has it. A general gemm (faer's, sequential per chunk) packs both
//! operands first and splits `b = 6` into 4 + 2 columns: it moved about
//! three times the bytes. Other layouts (a row stride ≠ 1) take that
//! gemm.
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

/// Rows per chunk of the tall-skinny products (one parallel task).
pub const ROW_CHUNK: usize = 8192;

/// Below this many rows the tall-skinny and block sparse products run
/// sequentially.
pub const PAR_MIN_ROWS: usize = 4096;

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

/// `H = Vᵀ W` (`V: n × k`, `W: n × b`, `H: k × b`) for tall-skinny
/// operands: rows are split into chunks, each chunk accumulates its own
/// `k × b` partial sum, and the partial sums are added (no
/// spin-synchronised parallel gemm on a tiny output).
pub fn inner(v: MatRef<'_, f64>, w: MatRef<'_, f64>, h: MatMut<'_, f64>, par: Par) {
    #[cfg(target_arch = "x86_64")]
    if fast::available() {
        if let (Some(vc), Some(wc)) = (fast::columns(v), fast::columns(w)) {
            return fast::inner(&vc, &wc, v.nrows(), h, par);
        }
    }
    inner_gemm(v, w, h, par)
}

/// The general path of [`inner`] (any strides): faer's sequential gemm per
/// row chunk.
fn inner_gemm(v: MatRef<'_, f64>, w: MatRef<'_, f64>, mut h: MatMut<'_, f64>, par: Par) {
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
        // summed in chunk order: the same rounding on every run (a
        // parallel reduce associates the parts as the threads split them)
        .collect::<Vec<_>>()
        .into_iter()
        .fold(faer::Mat::<f64>::zeros(k, b), |mut a, p| {
            a += &p;
            a
        });
    h.copy_from(&sum);
}

/// `W ← W − V H` for tall-skinny `V`, `W`: independent row chunks.
pub fn subtract(v: MatRef<'_, f64>, h: MatRef<'_, f64>, w: MatMut<'_, f64>, par: Par) {
    row_gemm(v, h, w, Accum::Add, -1.0, par)
}

/// `X = V S` (`V: n × k`, `S: k × p`) into `x` (`n × p`), row-chunked
/// (`X` is written once, never read).
pub fn combine(v: MatRef<'_, f64>, s: MatRef<'_, f64>, x: MatMut<'_, f64>, par: Par) {
    row_gemm(v, s, x, Accum::Replace, 1.0, par)
}

/// Rows per block of [`combine_in_place`]'s staging buffer (`p` columns
/// of it stay in L2 between the product and the copy back).
const IN_PLACE_ROWS: usize = 512;

/// `V[:, ..p] ← V S` in place (`V: n × k`, `S: k × p`, `p ≤ k`): each block
/// of rows is combined into a small staging buffer and copied back, so no
/// second `n × p` array is needed (a thick restart keeps `p` of `k` basis
/// vectors). Row blocks are independent, so the chunks run in parallel.
pub fn combine_in_place(v: MatMut<'_, f64>, s: MatRef<'_, f64>, par: Par) {
    let (k, p) = (s.nrows(), s.ncols());
    assert!(
        v.ncols() >= k && p <= k,
        "combine_in_place: V is n × k, S is k × p ≤ k"
    );
    let v = v.subcols_mut(0, k);
    let chunk = |mut vc: MatMut<'_, f64>| {
        let rows = vc.nrows();
        let mut stage = faer::Mat::<f64>::zeros(IN_PLACE_ROWS.min(rows), p);
        let mut r0 = 0;
        while r0 < rows {
            let len = IN_PLACE_ROWS.min(rows - r0);
            let mut st = stage.as_mut().subrows_mut(0, len);
            combine(vc.as_ref().subrows(r0, len), s, st.as_mut(), Par::Seq);
            vc.as_mut()
                .subrows_mut(r0, len)
                .subcols_mut(0, p)
                .copy_from(st.as_ref());
            r0 += len;
        }
    };
    if matches!(par, Par::Seq) || v.nrows() < 2 * ROW_CHUNK {
        chunk(v);
    } else {
        row_chunks(v).into_par_iter().for_each(chunk);
    }
}

/// `X ← α V S` (`Replace`) or `X ← X + α V S` (`Add`) for tall-skinny
/// `V`, `X`: independent row chunks, each running the register-blocked
/// kernel (column-major operands, AVX2/FMA) or a sequential gemm.
fn row_gemm(
    v: MatRef<'_, f64>,
    s: MatRef<'_, f64>,
    x: MatMut<'_, f64>,
    accum: Accum,
    alpha: f64,
    par: Par,
) {
    #[cfg(target_arch = "x86_64")]
    let x = match (fast::available(), fast::columns(v)) {
        (true, Some(vc)) => match fast::columns_mut(x) {
            Ok(xc) => {
                let add = matches!(accum, Accum::Add);
                return fast::row_gemm(&vc, s, xc, v.nrows(), add, alpha, par);
            }
            Err(x) => x,
        },
        _ => x,
    };
    // the general path (any strides): faer's sequential gemm per row chunk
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

/// The register-blocked AVX2/FMA kernels for column-major operands.
#[cfg(target_arch = "x86_64")]
mod fast {
    use super::ROW_CHUNK;
    use faer::{MatMut, MatRef, Par};
    use rayon::prelude::*;

    /// Rows per cache block inside a chunk of [`inner`]: a `SUB × 6` block of
    /// `W` (24 KiB) stays in L1 while every column of `V` streams past it.
    const SUB: usize = 512;

    /// Widest column group the register-blocked kernels hold (wider factors
    /// are split into groups; `V` is then re-read once per group from cache
    /// or memory).
    const GROUP: usize = 6;

    /// Rows of the result block [`row_gemm`]'s kernel keeps in registers.
    const RB: usize = 8;

    /// Whether the AVX2/FMA kernels can run (detected once per process).
    pub(super) fn available() -> bool {
        crate::cpu::has_avx2_fma()
    }

    /// The columns of a column-major view as slices (`None`: a row stride
    /// other than 1, handled by the general gemm).
    pub(super) fn columns(m: MatRef<'_, f64>) -> Option<Vec<&[f64]>> {
        m.col_iter()
            .map(|c| c.try_as_col_major().map(|c| c.as_slice()))
            .collect()
    }

    /// Mutable column slices of a column-major view (`None` as [`columns`];
    /// the view is then handed back).
    pub(super) fn columns_mut(m: MatMut<'_, f64>) -> Result<Vec<&mut [f64]>, MatMut<'_, f64>> {
        if m.row_stride() != 1 {
            return Err(m);
        }
        Ok(m.col_iter_mut()
            .map(|c| {
                c.try_as_col_major_mut()
                    .expect("row stride 1")
                    .as_slice_mut()
            })
            .collect())
    }

    /// [`super::inner`] on column slices (`n` rows): each row chunk
    /// accumulates its own `k × b` partial sum, and the partial sums are
    /// added.
    pub(super) fn inner(vc: &[&[f64]], wc: &[&[f64]], n: usize, mut h: MatMut<'_, f64>, par: Par) {
        let (k, b) = (vc.len(), wc.len());
        // one chunk's partial sum, row-major k × b
        let part = |r0: usize, r1: usize| {
            let mut acc = vec![0.0; k * b];
            inner_rows(vc, wc, r0, r1, &mut acc);
            acc
        };
        let sum = if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
            part(0, n)
        } else {
            (0..n.div_ceil(ROW_CHUNK))
                .into_par_iter()
                .map(|c| part(c * ROW_CHUNK, ((c + 1) * ROW_CHUNK).min(n)))
                // in chunk order (reproducible, as in inner_gemm)
                .collect::<Vec<_>>()
                .into_iter()
                .fold(vec![0.0; k * b], |mut a, p| {
                    a.iter_mut().zip(&p).for_each(|(x, y)| *x += y);
                    a
                })
        };
        for i in 0..k {
            for c in 0..b {
                h[(i, c)] = sum[i * b + c];
            }
        }
    }

    /// `acc[i·b + c] += Σ_{r ∈ [r0, r1)} v_i[r] w_c[r]`, block by block of
    /// `SUB` rows and column group by column group of `W`.
    fn inner_rows(v: &[&[f64]], w: &[&[f64]], r0: usize, r1: usize, acc: &mut [f64]) {
        let b = w.len();
        let mut s = r0;
        while s < r1 {
            let e = (s + SUB).min(r1);
            let mut c0 = 0;
            while c0 < b {
                let g = GROUP.min(b - c0);
                let wg = &w[c0..c0 + g];
                match g {
                    1 => inner_group::<1>(v, wg, s, e, acc, b, c0),
                    2 => inner_group::<2>(v, wg, s, e, acc, b, c0),
                    3 => inner_group::<3>(v, wg, s, e, acc, b, c0),
                    4 => inner_group::<4>(v, wg, s, e, acc, b, c0),
                    5 => inner_group::<5>(v, wg, s, e, acc, b, c0),
                    _ => inner_group::<6>(v, wg, s, e, acc, b, c0),
                }
                c0 += g;
            }
            s = e;
        }
    }

    /// [`inner_rows`] for one group of `B` columns of `W` on rows `[s, e)`.
    fn inner_group<const B: usize>(
        v: &[&[f64]],
        w: &[&[f64]],
        s: usize,
        e: usize,
        acc: &mut [f64],
        b: usize,
        c0: usize,
    ) {
        let wg: [&[f64]; B] = std::array::from_fn(|c| &w[c][s..e]);
        assert!(available() && v.iter().all(|x| x.len() >= e));
        // SAFETY: AVX2 and FMA are present, every column of V reaches row e,
        // and wg is cut to [s, e) (asserted)
        unsafe { inner_kernel_avx2::<B>(v, &wg, s, e, acc, b, c0) }
    }

    /// Two columns of `V` at a time against the `B` columns of `w` (rows
    /// `[s, e)` of `V`; `w` already cut to them), in AVX2/FMA intrinsics:
    /// `2·B ≤ 12` accumulator registers, two loads of `V` and `B` of `W` per
    /// four rows, so each entry of `V` and `W` is loaded once per column pair.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA; `v[i].len() ≥ e` and
    /// `w[c].len() = e − s` (checked by the caller).
    #[target_feature(enable = "avx2,fma")]
    unsafe fn inner_kernel_avx2<const B: usize>(
        v: &[&[f64]],
        w: &[&[f64]; B],
        s: usize,
        e: usize,
        acc: &mut [f64],
        b: usize,
        c0: usize,
    ) {
        use std::arch::x86_64::*;
        let len = e - s;
        let q = len / 4 * 4;
        let k = v.len();
        let wp: [*const f64; B] = std::array::from_fn(|c| w[c].as_ptr());
        let hsum = |x: __m256d| {
            let lo = _mm256_castpd256_pd128(x);
            let hi = _mm256_extractf128_pd::<1>(x);
            let s2 = _mm_add_pd(lo, hi);
            _mm_cvtsd_f64(_mm_add_sd(s2, _mm_unpackhi_pd(s2, s2)))
        };
        let mut i = 0;
        while i < k {
            let two = i + 1 < k;
            let x0 = v[i].as_ptr().add(s);
            let x1 = if two { v[i + 1].as_ptr().add(s) } else { x0 };
            let mut a0 = [_mm256_setzero_pd(); B];
            let mut a1 = [_mm256_setzero_pd(); B];
            let mut r = 0;
            while r < q {
                let p0 = _mm256_loadu_pd(x0.add(r));
                let p1 = _mm256_loadu_pd(x1.add(r));
                for c in 0..B {
                    let y = _mm256_loadu_pd(wp[c].add(r));
                    a0[c] = _mm256_fmadd_pd(p0, y, a0[c]);
                    a1[c] = _mm256_fmadd_pd(p1, y, a1[c]);
                }
                r += 4;
            }
            for c in 0..B {
                let (mut t0, mut t1) = (hsum(a0[c]), hsum(a1[c]));
                for rr in q..len {
                    t0 += *x0.add(rr) * *wp[c].add(rr);
                    t1 += *x1.add(rr) * *wp[c].add(rr);
                }
                acc[i * b + c0 + c] += t0;
                if two {
                    acc[(i + 1) * b + c0 + c] += t1;
                }
            }
            i += 2;
        }
    }

    /// [`super::row_gemm`] on column slices: `X (+)= α V S` row chunk by row
    /// chunk, each chunk block by block of `SUB` rows (the `V` block stays in
    /// cache across the column groups of `X`).
    pub(super) fn row_gemm(
        vc: &[&[f64]],
        s: MatRef<'_, f64>,
        mut xc: Vec<&mut [f64]>,
        n: usize,
        add: bool,
        alpha: f64,
        par: Par,
    ) {
        assert!(available(), "the fast kernels need AVX2 and FMA");
        let p = s.ncols();
        // α S, column group by column group, row-major within a group
        let groups: Vec<(usize, Vec<f64>)> = (0..p)
            .step_by(GROUP)
            .map(|c0| {
                let g = GROUP.min(p - c0);
                let t = (0..vc.len())
                    .flat_map(|i| (0..g).map(move |c| (i, c)))
                    .map(|(i, c)| alpha * s[(i, c0 + c)])
                    .collect();
                (c0, t)
            })
            .collect();
        let rows = |r0: usize, r1: usize, xc: &mut [&mut [f64]]| {
            for (c0, t) in &groups {
                let g = GROUP.min(p - c0);
                let xg = &mut xc[*c0..c0 + g];
                // SAFETY: `row_gemm` is called only where `available()` holds
                // (AVX2 and FMA present)
                unsafe {
                    match g {
                        1 => gemm_kernel_avx2::<1>(vc, t, xg, r0, r1, add),
                        2 => gemm_kernel_avx2::<2>(vc, t, xg, r0, r1, add),
                        3 => gemm_kernel_avx2::<3>(vc, t, xg, r0, r1, add),
                        4 => gemm_kernel_avx2::<4>(vc, t, xg, r0, r1, add),
                        5 => gemm_kernel_avx2::<5>(vc, t, xg, r0, r1, add),
                        _ => gemm_kernel_avx2::<6>(vc, t, xg, r0, r1, add),
                    }
                }
            }
        };
        if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
            // row blocks of SUB: the V block of each stays in cache across
            // the column groups
            let mut r0 = 0;
            while r0 < n {
                let r1 = (r0 + SUB).min(n);
                let mut sub: Vec<&mut [f64]> = xc.iter_mut().map(|c| &mut c[r0..r1]).collect();
                rows(r0, r1, &mut sub);
                r0 = r1;
            }
            return;
        }
        // split every column of X into the same disjoint row chunks
        let chunks = n.div_ceil(ROW_CHUNK);
        let mut per_chunk: Vec<Vec<&mut [f64]>> =
            (0..chunks).map(|_| Vec::with_capacity(p)).collect();
        for col in xc.iter_mut() {
            for (c, piece) in col.chunks_mut(ROW_CHUNK).enumerate() {
                per_chunk[c].push(piece);
            }
        }
        per_chunk
            .into_par_iter()
            .enumerate()
            .for_each(|(c, mut xs)| {
                let base = c * ROW_CHUNK;
                let len = xs.first().map_or(0, |x| x.len());
                let mut r0 = 0;
                while r0 < len {
                    let r1 = (r0 + SUB).min(len);
                    let mut sub: Vec<&mut [f64]> = xs.iter_mut().map(|x| &mut x[r0..r1]).collect();
                    rows(base + r0, base + r1, &mut sub);
                    r0 = r1;
                }
            });
    }

    /// `x_c[r] (+)= Σ_i v_i[r0 + r] t[i·B + c]` (`t` is `α S` of this group,
    /// row-major `k × B`) in AVX2/FMA intrinsics: the `8 × B` block of `X`
    /// stays in `2·B ≤ 12` registers while all `k` columns of `V` pass; per
    /// column of `V` two loads, `B` broadcasts of `t` and `2·B` fused
    /// multiply-adds.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (the lengths the pointer
    /// arithmetic relies on are asserted here).
    #[target_feature(enable = "avx2,fma")]
    unsafe fn gemm_kernel_avx2<const B: usize>(
        v: &[&[f64]],
        t: &[f64],
        x: &mut [&mut [f64]],
        r0: usize,
        r1: usize,
        add: bool,
    ) {
        use std::arch::x86_64::*;
        assert!(v.iter().all(|c| c.len() >= r1));
        assert!(x.iter().all(|c| c.len() == r1 - r0) && t.len() == v.len() * B);
        let len = r1 - r0;
        let q = len / RB * RB;
        let k = v.len();
        let vp: Vec<*const f64> = v.iter().map(|c| c.as_ptr().add(r0)).collect();
        let xp: [*mut f64; B] = std::array::from_fn(|c| x[c].as_mut_ptr());
        let tp = t.as_ptr();
        let mut r = 0;
        while r < q {
            let mut lo = [_mm256_setzero_pd(); B];
            let mut hi = [_mm256_setzero_pd(); B];
            if add {
                for c in 0..B {
                    lo[c] = _mm256_loadu_pd(xp[c].add(r));
                    hi[c] = _mm256_loadu_pd(xp[c].add(r + 4));
                }
            }
            for (i, &vi) in vp.iter().enumerate() {
                let p0 = _mm256_loadu_pd(vi.add(r));
                let p1 = _mm256_loadu_pd(vi.add(r + 4));
                for c in 0..B {
                    let h = _mm256_broadcast_sd(&*tp.add(i * B + c));
                    lo[c] = _mm256_fmadd_pd(p0, h, lo[c]);
                    hi[c] = _mm256_fmadd_pd(p1, h, hi[c]);
                }
            }
            for c in 0..B {
                _mm256_storeu_pd(xp[c].add(r), lo[c]);
                _mm256_storeu_pd(xp[c].add(r + 4), hi[c]);
            }
            r += RB;
        }
        for rr in q..len {
            for (c, &xc) in xp.iter().enumerate() {
                let mut a = if add { *xc.add(rr) } else { 0.0 };
                for (i, &vi) in vp.iter().enumerate().take(k) {
                    a += *vi.add(rr) * *tp.add(i * B + c);
                }
                *xc.add(rr) = a;
            }
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    /// Deterministic entries in [-1, 1).
    fn filled(rows: usize, cols: usize, seed: u64) -> Mat<f64> {
        let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        Mat::from_fn(rows, cols, |_, _| {
            z ^= z << 13;
            z ^= z >> 7;
            z ^= z << 17;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        })
    }

    fn close(a: MatRef<'_, f64>, b: MatRef<'_, f64>, scale: f64, what: &str) {
        assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()), "{what}");
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                let d = (a[(i, j)] - b[(i, j)]).abs();
                assert!(
                    d <= 1e-13 * scale,
                    "{what}: ({i}, {j}) {} vs {}",
                    a[(i, j)],
                    b[(i, j)]
                );
            }
        }
    }

    /// `combine_in_place` against the definition: the first `p` columns
    /// become `V S` (computed from the old values, although they are
    /// overwritten block by block), the columns beyond `k` are untouched;
    /// row counts below, at and above the staging block and the parallel
    /// threshold, `p` from 1 to `k`.
    #[test]
    fn combine_in_place_equals_the_definition() {
        for &n in &[1usize, 511, 512, 1_025, 2 * ROW_CHUNK + 777] {
            for &(k, p) in &[(1usize, 1usize), (7, 3), (14, 14), (20, 9)] {
                let cols = k + 2;
                let v0 = filled(n, cols, (n * 17 + k * 3 + p) as u64);
                let s = filled(k, p, (k * 29 + p) as u64);
                let vs = Mat::from_fn(n, p, |r, c| {
                    (0..k).map(|i| v0[(r, i)] * s[(i, c)]).sum::<f64>()
                });
                for par in [Par::Seq, Par::rayon(2)] {
                    let what = format!("in place n {n} k {k} p {p} {par:?}");
                    let mut v = v0.clone();
                    combine_in_place(v.as_mut(), s.as_ref(), par);
                    close(v.as_ref().subcols(0, p), vs.as_ref(), k as f64, &what);
                    close(
                        v.as_ref().subcols(p, cols - p),
                        v0.as_ref().subcols(p, cols - p),
                        0.0,
                        &format!("{what}: untouched columns"),
                    );
                }
            }
        }
    }

    /// The register-blocked kernels against a plain triple loop, on every
    /// column-group width (1..=6 and split groups), row counts that are
    /// and are not multiples of the lane and block sizes, sequential and
    /// parallel (above `2·ROW_CHUNK` rows), and strided views (the gemm
    /// path).
    #[test]
    fn kernels_equal_the_definition() {
        for &n in &[0usize, 1, 7, 13, 517, 2 * ROW_CHUNK + 1_037] {
            for &k in &[0usize, 1, 2, 5, 14] {
                for &b in &[1usize, 2, 3, 4, 5, 6, 7, 13] {
                    let v = filled(n, k, (n * 131 + k * 7 + b) as u64);
                    let w = filled(n, b, (n + 3 * k + 11 * b) as u64);
                    let s = filled(k, b, (k * 5 + b) as u64);
                    let scale = (n.max(1) + k) as f64;
                    // definitions
                    let h_ref =
                        Mat::from_fn(k, b, |i, c| (0..n).map(|r| v[(r, i)] * w[(r, c)]).sum());
                    let vs = Mat::from_fn(n, b, |r, c| {
                        (0..k).map(|i| v[(r, i)] * s[(i, c)]).sum::<f64>()
                    });
                    for par in [Par::Seq, Par::rayon(2)] {
                        let what = format!("n {n} k {k} b {b} {par:?}");
                        let mut h = Mat::<f64>::from_fn(k, b, |_, _| f64::NAN);
                        inner(v.as_ref(), w.as_ref(), h.as_mut(), par);
                        close(h.as_ref(), h_ref.as_ref(), scale, &format!("inner {what}"));
                        let mut x = Mat::<f64>::from_fn(n, b, |_, _| f64::NAN);
                        combine(v.as_ref(), s.as_ref(), x.as_mut(), par);
                        close(x.as_ref(), vs.as_ref(), scale, &format!("combine {what}"));
                        let mut x = w.clone();
                        subtract(v.as_ref(), s.as_ref(), x.as_mut(), par);
                        close(
                            x.as_ref(),
                            (&w - &vs).as_ref(),
                            scale,
                            &format!("subtract {what}"),
                        );
                    }
                    // strided (row-major) operands take the general gemm
                    if n > 0 && k > 0 {
                        let vt = v.transpose().to_owned();
                        let mut h = Mat::<f64>::zeros(k, b);
                        inner(vt.transpose(), w.as_ref(), h.as_mut(), Par::Seq);
                        close(h.as_ref(), h_ref.as_ref(), scale, "inner, strided V");
                        let mut xt = Mat::<f64>::zeros(b, n);
                        combine(
                            vt.transpose(),
                            s.as_ref(),
                            xt.as_mut().transpose_mut(),
                            Par::Seq,
                        );
                        close(xt.transpose(), vs.as_ref(), scale, "combine, strided X");
                    }
                }
            }
        }
    }
}
