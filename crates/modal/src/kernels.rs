//! Kernels of the Lanczos iteration: the symmetric sparse block products
//! and the tall-skinny dense products (from `dashpot_core`, re-exported),
//! the transformed Gram matrix of Cholesky–QR2, level-1 kernels, first
//! touches of fresh memory on all threads, and residual measures.
use faer::{MatRef, Par};
use rayon::prelude::*;

pub use dashpot_core::random::SplitMix64;
pub use dashpot_core::sparse::block::{
    abs_matmat, sym_and_abs_matmat, sym_matmat, sym_matmat_gram, Gram, NodeRuns, Operand,
};
pub use dashpot_core::tall::{
    combine, combine_in_place, inner, par_for, row_chunks, subtract, view, view_mut, ROW_CHUNK,
};

/// Values per task of [`par_to_vec`] and [`par_grow`]: whole 2 MiB pages
/// (transparent huge pages), so two threads do not fault the same one.
const FAULT_CHUNK: usize = 1 << 18;

/// `v` extended by a copy of `src` written on all threads: a first touch
/// of fresh memory (page faults, zeroing by the kernel) costs as much as
/// the copy on a VM, and the threads share it. Sequential when short.
pub fn par_extend_from(v: &mut Vec<f64>, src: &[f64]) {
    if src.len() < 2 * FAULT_CHUNK {
        v.extend_from_slice(src);
    } else {
        v.par_extend(src.par_iter().with_min_len(FAULT_CHUNK).copied());
    }
}

/// `src.to_vec()` with [`par_extend_from`].
pub fn par_to_vec(src: &[f64]) -> Vec<f64> {
    let mut v = Vec::with_capacity(src.len());
    par_extend_from(&mut v, src);
    v
}

/// `v.resize(len, 0.0)` for a growing `v`, the zeros written on all
/// threads (see [`par_extend_from`]).
pub fn par_grow(v: &mut Vec<f64>, len: usize) {
    let add = len.saturating_sub(v.len());
    if add < 2 * FAULT_CHUNK {
        v.resize(len, 0.0);
    } else {
        v.par_extend(rayon::iter::repeat_n(0.0, add).with_min_len(FAULT_CHUNK));
    }
}

/// `G = (W R)ᵀ (MW R)` for `n × b` blocks `W`, `MW` and a small `b × b`
/// `R`, without forming `W R`: each row chunk is transformed in cache and
/// its partial Gram matrix summed (one read of `W` and `MW`). The second
/// Gram matrix of Cholesky–QR2.
pub fn transformed_gram(
    w: MatRef<'_, f64>,
    mw: MatRef<'_, f64>,
    r: MatRef<'_, f64>,
    par: Par,
) -> faer::Mat<f64> {
    let (n, b) = (w.nrows(), r.ncols());
    // one chunk: cache-sized blocks of `W R` and `MW R` (reused buffers,
    // so no allocation the size of a chunk), each block's Gram matrix
    // added into the chunk's
    let part = |r0: usize, rows: usize| {
        let mut q = faer::Mat::<f64>::zeros(GRAM_ROWS.min(rows), b);
        let mut mq = faer::Mat::<f64>::zeros(GRAM_ROWS.min(rows), b);
        let mut g = faer::Mat::<f64>::zeros(b, b);
        let mut gb = faer::Mat::<f64>::zeros(b, b);
        let mut s = 0;
        while s < rows {
            let m = GRAM_ROWS.min(rows - s);
            let (mut qs, mut mqs) = (q.as_mut().subrows_mut(0, m), mq.as_mut().subrows_mut(0, m));
            combine(w.subrows(r0 + s, m), r, qs.as_mut(), Par::Seq);
            combine(mw.subrows(r0 + s, m), r, mqs.as_mut(), Par::Seq);
            inner(qs.as_ref(), mqs.as_ref(), gb.as_mut(), Par::Seq);
            g += &gb;
            s += m;
        }
        g
    };
    let chunks = n.div_ceil(ROW_CHUNK);
    let at = |c: usize| {
        let r0 = c * ROW_CHUNK;
        part(r0, ROW_CHUNK.min(n - r0))
    };
    let add = |mut a: faer::Mat<f64>, p: faer::Mat<f64>| {
        a += &p;
        a
    };
    if matches!(par, Par::Seq) || n < 2 * ROW_CHUNK {
        (0..chunks).map(at).fold(faer::Mat::zeros(b, b), add)
    } else {
        // summed in chunk order (reproducible, as in block_product)
        (0..chunks)
            .into_par_iter()
            .map(at)
            .collect::<Vec<_>>()
            .into_iter()
            .fold(faer::Mat::zeros(b, b), add)
    }
}

/// Rows per cache block of [`transformed_gram`] (two `GRAM_ROWS × b`
/// blocks stay in L1/L2 between their write and their Gram product).
const GRAM_ROWS: usize = 512;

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
        // the chunks' sums added in chunk order (reproducible)
        x.par_chunks(1 << 14)
            .zip(y.par_chunks(1 << 14))
            .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>())
            .collect::<Vec<f64>>()
            .iter()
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

/// `‖Kφ − λMφ‖₂` of one pair from its products `Kφ`, `Mφ`, without
/// forming the difference.
pub fn residual_norm(kphi: &[f64], mphi: &[f64], lambda: f64) -> f64 {
    kphi.iter()
        .zip(mphi)
        .map(|(k, m)| (k - lambda * m).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// The rounding floor of a pair's relative residual,
/// `ε ‖|K||φ| + |λ||M||φ|‖₂ / (‖Kφ‖₂ + |λ|‖Mφ‖₂)`, from `|K||φ|`, `|M||φ|`
/// and the denominator.
pub fn rounding_floor(abs_k: &[f64], abs_m: &[f64], lambda: f64, denom: f64) -> f64 {
    let sum_norm = abs_k
        .iter()
        .zip(abs_m)
        .map(|(k, m)| (k + lambda.abs() * m).powi(2))
        .sum::<f64>()
        .sqrt();
    f64::EPSILON * sum_norm / denom
}

/// `|λ|` at or below this is rounding noise for the vector φ:
/// `rigid_tol · ε ‖|K||φ|‖₂ / ‖Mφ‖₂`.
pub fn zero_level(rigid_tol: f64, abs_k: &[f64], mphi: &[f64]) -> f64 {
    rigid_tol * f64::EPSILON * norm2(abs_k) / norm2(mphi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_sums_do_not_depend_on_the_thread_count() {
        // every parallel sum of the Lanczos kernels here (the transformed
        // Gram matrix, the tall inner products, dot; the block product's
        // Gram matrix is checked in dashpot_core) adds its parts in a fixed
        // order: the same bits on 1 to 4 threads, so a solve repeats bit
        // for bit
        let n = 12 * 16384 + 42;
        let b = 6;
        let mut rng = SplitMix64::new(42);
        let (mut x, mut y) = (vec![0.0; n * b], vec![0.0; n * b]);
        rng.fill(&mut x);
        rng.fill(&mut y);
        let long: Vec<f64> = (0..PAR_MIN_LEVEL1 + 12_345)
            .map(|i| ((i % 977) as f64).sin())
            .collect();
        let r = faer::Mat::<f64>::from_fn(b, b, |i, j| {
            if i <= j {
                1.0 + (i * b + j) as f64 * 0.1
            } else {
                0.0
            }
        });
        let sums = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let par = par_for(n);
                let t = transformed_gram(view(&x, n, b), view(&y, n, b), r.as_ref(), par);
                let mut h = faer::Mat::<f64>::zeros(b, b);
                inner(view(&x, n, b), view(&y, n, b), h.as_mut(), par);
                let bits = |m: &faer::Mat<f64>| -> Vec<u64> {
                    (0..b)
                        .flat_map(|i| (0..b).map(move |j| (i, j)))
                        .map(|(i, j)| m[(i, j)].to_bits())
                        .collect()
                };
                (bits(&t), bits(&h), dot(&long, &long).to_bits())
            })
        };
        let one = sums(1);
        for threads in 2..=4 {
            assert_eq!(sums(threads), one, "{threads} threads");
        }
    }

    #[test]
    fn parallel_copies_and_growth_equal_the_sequential_ones() {
        let mut rng = SplitMix64::new(5);
        for len in [
            0usize,
            17,
            2 * FAULT_CHUNK - 1,
            2 * FAULT_CHUNK + 3,
            5 * FAULT_CHUNK + 1,
        ] {
            let mut src = vec![0.0; len];
            rng.fill(&mut src);
            assert_eq!(par_to_vec(&src), src.to_vec(), "len {len}");
            let mut v = vec![1.5; 3];
            par_extend_from(&mut v, &src);
            assert_eq!(&v[..3], &[1.5; 3]);
            assert_eq!(&v[3..], &src[..]);
            let mut g = src.clone();
            par_grow(&mut g, len + len / 2 + 1);
            assert_eq!(&g[..len], &src[..]);
            assert!(g[len..].iter().all(|&x| x == 0.0) && g.len() == len + len / 2 + 1);
        }
    }
}
