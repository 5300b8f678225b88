//! Complex multiply-add kernels of the supernodal LDLᵀ, in two
//! implementations: portable scalar code, and AVX2/FMA code for x86-64
//! CPUs that have it (detected once per factorization or solve).
//!
//! Plain `c64` arithmetic compiles to scalar SSE2 (four multiplies and
//! four adds per complex multiply-add, no FMA): on the medium station the
//! factorization and the block solve ran at that scalar peak. The AVX2
//! kernels hold two complex numbers per 256-bit register and do a
//! multiply-add in two FMAs:
//!
//! $$ y + a x = y + \operatorname{Re} a \cdot [x_r, x_i]
//!    + \operatorname{Im} a \cdot [-x_i, x_r]. $$
//!
//! The factorization and solve bodies are generic over [`Kern`] and
//! `#[inline(always)]`; the AVX2 instance is entered through one
//! `#[target_feature]` function, so every kernel call inlines into it.
//! Both instances compute the same products; FMA rounds once where the
//! scalar code rounds twice, so results differ in the last bits.
use faer::c64;

/// The kernels the factorization and solve need (and the residual pass
/// of [`crate::frf`]).
pub(crate) trait Kern: Copy {
    /// `Σ_i |x_i|` (moduli, not the 1-norm of the real parts).
    fn abs_sum(self, x: &[c64]) -> f64;

    /// `y[i] += a x[i]` over the common length.
    fn axpy(self, y: &mut [c64], a: c64, x: &[c64]);

    /// `t[r] = Σ_q coef[q] a[q·stride + r]` for `r < t.len()` (a small
    /// column-major matrix times a vector, the sum kept in registers).
    fn combine(self, t: &mut [c64], a: &[c64], stride: usize, coef: &[c64]);

    /// `w[i R + c] −= Σ_j l[j·stride + r] w[(j0 + j) R + c]` for every
    /// `(r, i)` of `rows`, `j < nc`, `c < R`: the below-diagonal rows of
    /// a supernode's forward substitution, one update per row of `w`
    /// (`l` starts at the supernode's first below-diagonal row; the rows
    /// `j0..j0 + nc` of `w` are the supernode's own and are not in `rows`).
    fn sub_panel<const R: usize, I: Iterator<Item = usize>>(
        self,
        l: &[c64],
        stride: usize,
        nc: usize,
        rows: I,
        j0: usize,
        w: &mut [c64],
    );

    /// `w[i R + c] −= l_r wj[c]` for every `(r, i)` of `rows` and
    /// `c < R`, with `l_r = col[r]` (one column's forward-substitution
    /// update of an `R`-column interleaved block).
    fn sub_rows<const R: usize, I: Iterator<Item = usize>>(
        self,
        col: &[c64],
        rows: I,
        w: &mut [c64],
        wj: [c64; R],
    );

    /// `Σ_r col[r] w[i_r R + c]` for `c < R` over the `(r, i_r)` of
    /// `rows` (one column's backward-substitution product).
    fn dot_rows<const R: usize, I: Iterator<Item = usize>>(
        self,
        col: &[c64],
        rows: I,
        w: &[c64],
    ) -> [c64; R];
}

/// Portable complex arithmetic.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scalar;

impl Kern for Scalar {
    #[inline(always)]
    fn abs_sum(self, x: &[c64]) -> f64 {
        // sqrt(re² + im²): far from overflow here, and libm's `hypot`
        // (what `norm` calls) costs several times more
        x.iter().map(|z| z.norm_sqr().sqrt()).sum()
    }

    #[inline(always)]
    fn axpy(self, y: &mut [c64], a: c64, x: &[c64]) {
        for (o, v) in y.iter_mut().zip(x) {
            *o += a * *v;
        }
    }

    #[inline(always)]
    fn combine(self, t: &mut [c64], a: &[c64], stride: usize, coef: &[c64]) {
        t.fill(c64::new(0.0, 0.0));
        for (q, c) in coef.iter().enumerate() {
            self.axpy(t, *c, &a[q * stride..]);
        }
    }

    #[inline(always)]
    fn sub_panel<const R: usize, I: Iterator<Item = usize>>(
        self,
        l: &[c64],
        stride: usize,
        nc: usize,
        rows: I,
        j0: usize,
        w: &mut [c64],
    ) {
        for (r, i) in rows.enumerate() {
            let mut acc = [c64::new(0.0, 0.0); R];
            for j in 0..nc {
                let lv = l[j * stride + r];
                for c in 0..R {
                    acc[c] += lv * w[(j0 + j) * R + c];
                }
            }
            for c in 0..R {
                w[i * R + c] -= acc[c];
            }
        }
    }

    #[inline(always)]
    fn sub_rows<const R: usize, I: Iterator<Item = usize>>(
        self,
        col: &[c64],
        rows: I,
        w: &mut [c64],
        wj: [c64; R],
    ) {
        for (l, i) in col.iter().zip(rows) {
            let o = &mut w[i * R..(i + 1) * R];
            for c in 0..R {
                o[c] -= *l * wj[c];
            }
        }
    }

    #[inline(always)]
    fn dot_rows<const R: usize, I: Iterator<Item = usize>>(
        self,
        col: &[c64],
        rows: I,
        w: &[c64],
    ) -> [c64; R] {
        let mut acc = [c64::new(0.0, 0.0); R];
        for (l, i) in col.iter().zip(rows) {
            let v = &w[i * R..(i + 1) * R];
            for c in 0..R {
                acc[c] += *l * v[c];
            }
        }
        acc
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx::Avx;

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;

    use faer::c64;

    use super::Kern;

    /// AVX2/FMA kernels; only [`Avx::detect`] makes one, so holding one
    /// proves the CPU has the features.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx(());

    impl Avx {
        /// `Some` when the CPU has AVX2 and FMA.
        pub(crate) fn detect() -> Option<Avx> {
            dashpot_core::cpu::has_avx2_fma().then_some(Avx(()))
        }
    }

    impl Kern for Avx {
        #[inline(always)]
        fn abs_sum(self, x: &[c64]) -> f64 {
            // SAFETY: an `Avx` exists only where `detect` found the features
            unsafe { abs_sum(x) }
        }

        #[inline(always)]
        fn axpy(self, y: &mut [c64], a: c64, x: &[c64]) {
            // SAFETY: an `Avx` exists only where `detect` found the features
            unsafe { axpy(y, a, x) }
        }

        #[inline(always)]
        fn combine(self, t: &mut [c64], a: &[c64], stride: usize, coef: &[c64]) {
            // SAFETY: as above
            unsafe { combine(t, a, stride, coef) }
        }

        #[inline(always)]
        fn sub_panel<const R: usize, I: Iterator<Item = usize>>(
            self,
            l: &[c64],
            stride: usize,
            nc: usize,
            rows: I,
            j0: usize,
            w: &mut [c64],
        ) {
            // SAFETY: as above
            unsafe { sub_panel::<R, I>(l, stride, nc, rows, j0, w) }
        }

        #[inline(always)]
        fn sub_rows<const R: usize, I: Iterator<Item = usize>>(
            self,
            col: &[c64],
            rows: I,
            w: &mut [c64],
            wj: [c64; R],
        ) {
            // SAFETY: as above
            unsafe { sub_rows(col, rows, w, wj) }
        }

        #[inline(always)]
        fn dot_rows<const R: usize, I: Iterator<Item = usize>>(
            self,
            col: &[c64],
            rows: I,
            w: &[c64],
        ) -> [c64; R] {
            // SAFETY: as above
            unsafe { dot_rows(col, rows, w) }
        }
    }

    /// `[x_r, x_i, …] → [−x_i, x_r, …]`: `j x` per complex lane pair.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn times_j256(x: __m256d) -> __m256d {
        let s = _mm256_permute_pd(x, 0b0101);
        _mm256_xor_pd(s, _mm256_setr_pd(-0.0, 0.0, -0.0, 0.0))
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    fn times_j128(x: __m128d) -> __m128d {
        let s = _mm_permute_pd(x, 0b01);
        _mm_xor_pd(s, _mm_setr_pd(-0.0, 0.0))
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn axpy(y: &mut [c64], a: c64, x: &[c64]) {
        let n = y.len().min(x.len());
        let (yp, xp) = (y.as_mut_ptr().cast::<f64>(), x.as_ptr().cast::<f64>());
        let (re, im) = (_mm256_set1_pd(a.re), _mm256_set1_pd(a.im));
        let mut i = 0;
        // SAFETY: every access is below 2n doubles of both slices
        // (`c64` is `repr(C)` {re, im})
        unsafe {
            while i + 2 <= n {
                let xv = _mm256_loadu_pd(xp.add(2 * i));
                let mut yv = _mm256_loadu_pd(yp.add(2 * i));
                yv = _mm256_fmadd_pd(re, xv, yv);
                yv = _mm256_fmadd_pd(im, times_j256(xv), yv);
                _mm256_storeu_pd(yp.add(2 * i), yv);
                i += 2;
            }
            if i < n {
                let (re, im) = (_mm_set1_pd(a.re), _mm_set1_pd(a.im));
                let xv = _mm_loadu_pd(xp.add(2 * i));
                let mut yv = _mm_loadu_pd(yp.add(2 * i));
                yv = _mm_fmadd_pd(re, xv, yv);
                yv = _mm_fmadd_pd(im, times_j128(xv), yv);
                _mm_storeu_pd(yp.add(2 * i), yv);
            }
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn abs_sum(x: &[c64]) -> f64 {
        let (n, p) = (x.len(), x.as_ptr().cast::<f64>());
        let mut acc = _mm256_setzero_pd();
        let mut i = 0;
        // SAFETY: every read is below 2n doubles
        unsafe {
            while i + 4 <= n {
                let a = _mm256_loadu_pd(p.add(2 * i));
                let b = _mm256_loadu_pd(p.add(2 * i + 4));
                // [|x0|², |x2|², |x1|², |x3|²]: the order does not matter
                let sq = _mm256_hadd_pd(_mm256_mul_pd(a, a), _mm256_mul_pd(b, b));
                acc = _mm256_add_pd(acc, _mm256_sqrt_pd(sq));
                i += 4;
            }
        }
        let mut lanes = [0.0; 4];
        // SAFETY: four doubles
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc) };
        lanes.iter().sum::<f64>() + x[i..].iter().map(|z| z.norm_sqr().sqrt()).sum::<f64>()
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn combine(t: &mut [c64], a: &[c64], stride: usize, coef: &[c64]) {
        let n = t.len();
        if let Some(last) = coef.len().checked_sub(1) {
            assert!(a.len() >= last * stride + n, "combine: a is too short");
        } else {
            t.fill(c64::new(0.0, 0.0));
            return;
        }
        let mut i = 0;
        // SAFETY: the assertion bounds every read of `a` by
        // (last·stride + n) complex; `t` holds n complex
        unsafe {
            while i + 4 <= n {
                combine_rows::<4>(t, a, stride, coef, i);
                i += 4;
            }
            if i + 2 <= n {
                combine_rows::<2>(t, a, stride, coef, i);
                i += 2;
            }
            if i < n {
                combine_rows::<1>(t, a, stride, coef, i);
            }
        }
    }

    /// `t[i..i + B] = Σ_q coef[q] a[q·stride + i..][..B]`, the sums
    /// `Σ Re c · a` and `Σ Im c · a` in registers.
    ///
    /// # Safety
    /// `i + B ≤ t.len()` and `a` holds `(coef.len() − 1)·stride + i + B`
    /// complex.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn combine_rows<const B: usize>(
        t: &mut [c64],
        a: &[c64],
        stride: usize,
        coef: &[c64],
        i: usize,
    ) {
        let (tp, ap) = (t.as_mut_ptr().cast::<f64>(), a.as_ptr().cast::<f64>());
        let (mut re, mut im) = (Row::<B>::zero(), Row::<B>::zero());
        // SAFETY: the caller's bounds
        unsafe {
            for (q, c) in coef.iter().enumerate() {
                let x = Row::<B>::load(ap.add(2 * (q * stride + i)));
                re = re.fmadd(c.re, x);
                im = im.fmadd(c.im, x);
            }
            re.fmadd(1.0, im.times_j()).store(tp.add(2 * i));
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sub_panel<const R: usize, I: Iterator<Item = usize>>(
        l: &[c64],
        stride: usize,
        nc: usize,
        rows: I,
        j0: usize,
        w: &mut [c64],
    ) {
        assert!(R <= 8 && w.len() >= (j0 + nc) * R);
        for (r, i) in rows.enumerate() {
            let (mut re, mut im) = (Row::<R>::zero(), Row::<R>::zero());
            for j in 0..nc {
                let lv = l[j * stride + r];
                // SAFETY: the assertion bounds row j0 + j of `w`
                let x = unsafe { Row::<R>::load(w.as_ptr().add((j0 + j) * R).cast()) };
                re = re.fmadd(lv.re, x);
                im = im.fmadd(lv.im, x);
            }
            let o = &mut w[i * R..(i + 1) * R];
            let ptr = o.as_mut_ptr().cast::<f64>();
            // SAFETY: `o` holds 2R doubles
            unsafe {
                let y = Row::<R>::load(ptr).fmadd(-1.0, re.fmadd(1.0, im.times_j()));
                y.store(ptr);
            }
        }
    }

    /// An `R`-complex row (`R ≤ 8`) as 256-bit pairs and a 128-bit tail:
    /// pairs `0..R/2` in `p`, the odd last one in `t`.
    #[derive(Clone, Copy)]
    struct Row<const R: usize> {
        p: [__m256d; 4],
        t: __m128d,
    }

    impl<const R: usize> Row<R> {
        const PAIRS: usize = R / 2;
        const TAIL: bool = R % 2 == 1;

        #[inline]
        #[target_feature(enable = "avx2,fma")]
        fn zero() -> Row<R> {
            Row {
                p: [_mm256_setzero_pd(); 4],
                t: _mm_setzero_pd(),
            }
        }

        /// # Safety
        /// `ptr` is valid for `2R` doubles.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn load(ptr: *const f64) -> Row<R> {
            let mut r = Row::zero();
            // SAFETY: the caller's bound
            unsafe {
                for k in 0..Self::PAIRS {
                    r.p[k] = _mm256_loadu_pd(ptr.add(4 * k));
                }
                if Self::TAIL {
                    r.t = _mm_loadu_pd(ptr.add(4 * Self::PAIRS));
                }
            }
            r
        }

        /// # Safety
        /// `ptr` is valid for `2R` doubles.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        unsafe fn store(self, ptr: *mut f64) {
            // SAFETY: the caller's bound
            unsafe {
                for k in 0..Self::PAIRS {
                    _mm256_storeu_pd(ptr.add(4 * k), self.p[k]);
                }
                if Self::TAIL {
                    _mm_storeu_pd(ptr.add(4 * Self::PAIRS), self.t);
                }
            }
        }

        #[inline]
        #[target_feature(enable = "avx2,fma")]
        fn times_j(self) -> Row<R> {
            let mut r = self;
            for k in 0..Self::PAIRS {
                r.p[k] = times_j256(self.p[k]);
            }
            r.t = times_j128(self.t);
            r
        }

        /// `self + a x` with `a` a real broadcast.
        #[inline]
        #[target_feature(enable = "avx2,fma")]
        fn fmadd(self, a: f64, x: Row<R>) -> Row<R> {
            let mut r = self;
            let a4 = _mm256_set1_pd(a);
            for k in 0..Self::PAIRS {
                r.p[k] = _mm256_fmadd_pd(a4, x.p[k], self.p[k]);
            }
            r.t = _mm_fmadd_pd(_mm_set1_pd(a), x.t, self.t);
            r
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sub_rows<const R: usize, I: Iterator<Item = usize>>(
        col: &[c64],
        rows: I,
        w: &mut [c64],
        wj: [c64; R],
    ) {
        assert!(R <= 8);
        // SAFETY: `wj` holds 2R doubles
        let v = unsafe { Row::<R>::load(wj.as_ptr().cast()) };
        let vj = v.times_j();
        for (l, i) in col.iter().zip(rows) {
            let o = &mut w[i * R..(i + 1) * R];
            let ptr = o.as_mut_ptr().cast::<f64>();
            // SAFETY: `o` holds R complex = 2R doubles
            unsafe {
                let y = Row::<R>::load(ptr).fmadd(-l.re, v).fmadd(-l.im, vj);
                y.store(ptr);
            }
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn dot_rows<const R: usize, I: Iterator<Item = usize>>(
        col: &[c64],
        rows: I,
        w: &[c64],
    ) -> [c64; R] {
        assert!(R <= 8);
        // Σ l v = Σ Re l · v + j Σ Im l · v: two accumulators, one `j` at
        // the end
        let (mut re, mut im) = (Row::<R>::zero(), Row::<R>::zero());
        for (l, i) in col.iter().zip(rows) {
            let v = &w[i * R..(i + 1) * R];
            // SAFETY: `v` holds 2R doubles
            let x = unsafe { Row::<R>::load(v.as_ptr().cast()) };
            re = re.fmadd(l.re, x);
            im = im.fmadd(l.im, x);
        }
        let sum = re.fmadd(1.0, im.times_j());
        let mut out = [c64::new(0.0, 0.0); R];
        // SAFETY: `out` holds 2R doubles
        unsafe { sum.store(out.as_mut_ptr().cast()) };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(n: usize, salt: f64) -> Vec<c64> {
        (0..n)
            .map(|i| {
                let t = i as f64 + salt;
                c64::new((1.3 * t).sin(), (0.7 * t + 0.2).cos())
            })
            .collect()
    }

    fn close(a: &[c64], b: &[c64]) -> bool {
        a.iter()
            .zip(b)
            .all(|(x, y)| (*x - *y).norm() <= 1e-14 * (1.0 + y.norm()))
    }

    /// Every kernel of both implementations against the definitions
    /// (lengths 0–10, R = 1–8, gathered and contiguous rows).
    fn check<K: Kern>(k: K) {
        for n in 0..11 {
            let x = vals(n, 1.5);
            let want: f64 = x.iter().map(|z| z.norm()).sum();
            assert!(
                (k.abs_sum(&x) - want).abs() <= 1e-14 * (1.0 + want),
                "abs_sum n = {n}"
            );
        }
        for n in 0..10 {
            let (x, y0) = (vals(n, 0.5), vals(n, 3.0));
            let a = c64::new(0.3, -1.7);
            let mut y = y0.clone();
            k.axpy(&mut y, a, &x);
            let want: Vec<c64> = y0.iter().zip(&x).map(|(y, x)| *y + a * *x).collect();
            assert!(close(&y, &want), "axpy n = {n}");
        }
        for n in 0..11 {
            for nq in 0..5 {
                let (stride, a) = (n + 3, vals((n + 3) * 5, 0.25));
                let coef = vals(nq, 4.0);
                let mut t = vals(n, 7.0);
                k.combine(&mut t, &a, stride, &coef);
                let want: Vec<c64> = (0..n)
                    .map(|r| (0..nq).map(|q| coef[q] * a[q * stride + r]).sum())
                    .collect();
                assert!(close(&t, &want), "combine n = {n}, {nq} columns");
            }
        }
        fn rows_case<K: Kern, const R: usize>(k: K) {
            let rows = 7;
            let col = vals(5, 1.0);
            let idx = [6usize, 0, 3, 5, 1];
            let w0 = vals(rows * R, 2.0);
            let wj: [c64; R] = vals(R, 9.0).try_into().unwrap();
            let mut w = w0.clone();
            k.sub_rows(&col, idx.iter().copied(), &mut w, wj);
            let mut want = w0.clone();
            for (l, &i) in col.iter().zip(&idx) {
                for c in 0..R {
                    want[i * R + c] -= *l * wj[c];
                }
            }
            assert!(close(&w, &want), "sub_rows R = {R}");
            let got = k.dot_rows::<R, _>(&col, 2..7, &w0);
            let mut dot = [c64::new(0.0, 0.0); R];
            for (l, i) in col.iter().zip(2..7) {
                for c in 0..R {
                    dot[c] += *l * w0[i * R + c];
                }
            }
            assert!(close(&got, &dot), "dot_rows R = {R}");
            // a 2-column supernode at rows 0..2 updating rows 6, 3, 5
            let (nc, stride) = (2, 4);
            let l = vals(nc * stride, 5.0);
            let mut w = w0.clone();
            k.sub_panel::<R, _>(&l, stride, nc, [6usize, 3, 5].into_iter(), 0, &mut w);
            let mut want = w0.clone();
            for (r, i) in [6usize, 3, 5].into_iter().enumerate() {
                for j in 0..nc {
                    for c in 0..R {
                        want[i * R + c] -= l[j * stride + r] * w0[j * R + c];
                    }
                }
            }
            assert!(close(&w, &want), "sub_panel R = {R}");
        }
        rows_case::<K, 1>(k);
        rows_case::<K, 2>(k);
        rows_case::<K, 3>(k);
        rows_case::<K, 4>(k);
        rows_case::<K, 5>(k);
        rows_case::<K, 6>(k);
        rows_case::<K, 8>(k);
    }

    #[test]
    fn scalar_kernels_match_their_definitions() {
        check(Scalar);
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx_kernels_match_their_definitions() {
        match Avx::detect() {
            Some(k) => check(k),
            None => eprintln!("no AVX2/FMA on this CPU: only the scalar kernels ran"),
        }
    }
}
