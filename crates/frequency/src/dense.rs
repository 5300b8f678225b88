//! Small dense kernels for the projected (Rayleigh-quotient) problems of the
//! Krylov solver: a complex Schur form with reordering, eigenvectors of a
//! triangular matrix, and the real basis of a conjugation-closed invariant
//! subspace. Sizes are the Krylov dimension (tens to a few hundred), never
//! the model size.
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as c64;

/// Complex Schur form `A = Z T Zᴴ` of a real square matrix: `T` upper
/// triangular (strict lower part exactly zero), `Z` unitary.
///
/// Householder reduction to upper Hessenberg form `A = Q H Qᴴ` (nalgebra),
/// then the implicit single-shift complex QR iteration of LAPACK's
/// `zlahqr` on `H`, accumulating the rotations into `Z = Q ·`:
/// Wilkinson shifts (the eigenvalue of the trailing 2×2 block nearer its
/// last diagonal entry), an exceptional shift every
/// `EXCEPTIONAL_EVERY` (10) iterations without deflation, and the
/// Ahues–Tisseur deflation test — a subdiagonal entry `h_{i,i−1}` is set
/// to zero when
///
/// $$ |h_{i,i-1}|\,\frac{\max(|h_{i,i-1}|,|h_{i-1,i}|)}{s}
///    \le \varepsilon\,|h_{ii}|'\,\frac{\max(|h_{ii}|,|h_{i-1,i-1}-h_{ii}|)}{s} $$
///
/// (with `s` the sum of the two maxima and the primed quantity the
/// minimum), which keeps the backward error `‖A Z − Z T‖` at `O(ε‖A‖)`
/// and, unlike a plain `|h_{i,i−1}| ≤ ε(|h_{i−1,i−1}| + |h_{ii}|)`, does
/// not wait for a small-but-significant entry of a graded matrix.
/// The projected TOAR matrices are graded (shift-inverted images from
/// `|θ| ≈ 1` down to `10⁻⁷`): nalgebra's `Schur`, used before, spent
/// 79 s on one 117×117 such matrix (kept as the regression case
/// `tests/data/toar_projected_117.f64`). Costs `O(n³)`; the sizes here are
/// the Krylov dimension.
///
/// If the iteration runs out of its budget (`ITERATIONS_PER_EIGENVALUE`
/// per eigenvalue; never observed), nalgebra's unbounded `Schur` is used
/// instead, with a warning.
pub fn complex_schur(a: &DMatrix<f64>) -> (DMatrix<c64>, DMatrix<c64>) {
    let ac = a.map(|x| c64::new(x, 0.0));
    match hessenberg_qr(&ac) {
        Some((z, t, _)) => (z, t),
        None => {
            tracing::warn!(
                "complex Schur: the shifted QR iteration did not converge on a {0}x{0} matrix; \
                 falling back to nalgebra's Schur",
                a.nrows()
            );
            let (z, mut t) = nalgebra::Schur::new(ac).unpack();
            for j in 0..t.ncols() {
                for i in j + 1..t.nrows() {
                    t[(i, j)] = c64::new(0.0, 0.0);
                }
            }
            (z, t)
        }
    }
}

/// Iterations without a deflation after which an exceptional shift is
/// used (LAPACK's `KEXSH`).
const EXCEPTIONAL_EVERY: usize = 10;
/// QR iterations allowed per eigenvalue before giving up.
const ITERATIONS_PER_EIGENVALUE: usize = 60;

/// `|Re z| + |Im z|`, LAPACK's `CABS1`.
fn abs1(z: c64) -> f64 {
    z.re.abs() + z.im.abs()
}

/// A complex Givens rotation `G = [[c, s], [−s̄, c]]` (c real, unitary)
/// with `G [x; y] = [r; 0]`; returns `(c, s, r)`.
fn givens(x: c64, y: c64) -> (f64, c64, c64) {
    let zero = c64::new(0.0, 0.0);
    if y == zero {
        return (1.0, zero, x);
    }
    let (nx, ny) = (x.norm(), y.norm());
    if nx == 0.0 {
        return (0.0, y.conj() / ny, c64::new(ny, 0.0));
    }
    let nrm = nx.hypot(ny);
    let alpha = x / nx;
    (nx / nrm, alpha * y.conj() / nrm, alpha * nrm)
}

/// The Schur form by Hessenberg reduction and shifted QR (see
/// [`complex_schur`]) and the number of QR sweeps; `None` when the
/// iteration budget runs out.
fn hessenberg_qr(a: &DMatrix<c64>) -> Option<(DMatrix<c64>, DMatrix<c64>, usize)> {
    let n = a.nrows();
    let zero = c64::new(0.0, 0.0);
    if n <= 1 {
        return Some((DMatrix::identity(n, n), a.clone(), 0));
    }
    let (mut z, mut h) = nalgebra::linalg::Hessenberg::new(a.clone()).unpack();
    for j in 0..n {
        for i in j + 2..n {
            h[(i, j)] = zero;
        }
    }
    let eps = f64::EPSILON;
    let smlnum = f64::MIN_POSITIVE * (n as f64 / eps);
    let mut istop = n; // the active block is rows/columns istart..istop
    let mut its = 0; // iterations since the last deflation
    let budget = ITERATIONS_PER_EIGENVALUE * n;
    let mut sweeps = 0;
    while istop > 1 {
        // look for a negligible subdiagonal entry in the active block
        let mut istart = 0;
        for i in (1..istop).rev() {
            let hi = h[(i, i - 1)];
            if abs1(hi) <= smlnum {
                h[(i, i - 1)] = zero;
                istart = i;
                break;
            }
            let mut tst = abs1(h[(i - 1, i - 1)]) + abs1(h[(i, i)]);
            if tst == 0.0 {
                if i >= 2 {
                    tst += abs1(h[(i - 1, i - 2)]);
                }
                if i + 1 < n {
                    tst += abs1(h[(i + 1, i)]);
                }
            }
            if abs1(hi) <= eps * tst {
                // Ahues–Tisseur: is the entry small relative to what it couples?
                let ab = abs1(hi).max(abs1(h[(i - 1, i)]));
                let ba = abs1(hi).min(abs1(h[(i - 1, i)]));
                let d = h[(i - 1, i - 1)] - h[(i, i)];
                let aa = abs1(h[(i, i)]).max(abs1(d));
                let bb = abs1(h[(i, i)]).min(abs1(d));
                let s = aa + ab;
                if ba * (ab / s) <= smlnum.max(eps * (bb * (aa / s))) {
                    h[(i, i - 1)] = zero;
                    istart = i;
                    break;
                }
            }
        }
        if istart + 1 >= istop {
            // a 1×1 block at the bottom has converged
            istop -= 1;
            its = 0;
            continue;
        }
        if sweeps == budget {
            return None;
        }
        sweeps += 1;
        its += 1;
        let l = istop - 1;
        let shift = if its % EXCEPTIONAL_EVERY == 0 {
            h[(l, l)] + 0.75 * abs1(h[(l, l - 1)])
        } else {
            wilkinson_shift(h[(l - 1, l - 1)], h[(l - 1, l)], h[(l, l - 1)], h[(l, l)])
        };
        // implicit single-shift QR sweep over istart..istop (bulge chase)
        for k in istart..l {
            let (c, s, r) = if k == istart {
                givens(h[(k, k)] - shift, h[(k + 1, k)])
            } else {
                givens(h[(k, k - 1)], h[(k + 1, k - 1)])
            };
            if k > istart {
                h[(k, k - 1)] = r;
                h[(k + 1, k - 1)] = zero;
            }
            // rows k, k+1 ← G · rows (the whole Schur form: columns k..n)
            for j in k..n {
                let (x, y) = (h[(k, j)], h[(k + 1, j)]);
                h[(k, j)] = x * c + s * y;
                h[(k + 1, j)] = y * c - s.conj() * x;
            }
            // columns k, k+1 ← columns · Gᴴ: rows 0 ..= min(k + 2, l) of H,
            // every row of Z
            let rot = |m: &mut DMatrix<c64>, rows: usize| {
                for i in 0..rows {
                    let (x, y) = (m[(i, k)], m[(i, k + 1)]);
                    m[(i, k)] = x * c + y * s.conj();
                    m[(i, k + 1)] = y * c - x * s;
                }
            };
            rot(&mut h, (k + 3).min(istop));
            rot(&mut z, n);
        }
    }
    for j in 0..n {
        for i in j + 1..n {
            h[(i, j)] = zero;
        }
    }
    Some((z, h, sweeps))
}

/// The eigenvalue of `[[a, b], [c, d]]` nearer `d` (computed on the block
/// scaled to unit size).
fn wilkinson_shift(a: c64, b: c64, c: c64, d: c64) -> c64 {
    let s = abs1(a) + abs1(b) + abs1(c) + abs1(d);
    if s == 0.0 {
        return d;
    }
    let (a, b, c, d) = (a / s, b / s, c / s, d / s);
    let half = (a - d) * 0.5;
    let disc = (half * half + b * c).sqrt();
    let mid = (a + d) * 0.5;
    let (l1, l2) = (mid + disc, mid - disc);
    let l = if (l1 - d).norm() <= (l2 - d).norm() {
        l1
    } else {
        l2
    };
    l * s
}

/// Swaps the adjacent diagonal entries `j`, `j+1` of the triangular `T`,
/// updating `Z` so that `Z T Zᴴ` is unchanged.
///
/// With `x = [t_{j,j+1}, t_{j+1,j+1} − t_{jj}]ᵀ` (the eigenvector of the
/// 2×2 block for `t_{j+1,j+1}`) and the unitary `U = [x̂, x̂^⊥]`,
/// `Uᴴ [[t11, t12], [0, t22]] U = [[t22, ·], [0, t11]]`.
pub fn swap_adjacent(t: &mut DMatrix<c64>, z: &mut DMatrix<c64>, j: usize) {
    let n = t.nrows();
    let (t11, t12, t22) = (t[(j, j)], t[(j, j + 1)], t[(j + 1, j + 1)]);
    let x0 = t12;
    let x1 = t22 - t11;
    let nrm = (x0.norm_sqr() + x1.norm_sqr()).sqrt();
    if nrm == 0.0 {
        return; // equal eigenvalues and no coupling: nothing to swap
    }
    let (a, b) = (x0 / nrm, x1 / nrm);
    // U = [[a, −conj(b)], [b, conj(a)]]
    let (u00, u01, u10, u11) = (a, -b.conj(), b, a.conj());
    // T ← T U (columns j, j+1), Z ← Z U
    for m in [&mut *t, &mut *z] {
        for i in 0..n {
            let (p, q) = (m[(i, j)], m[(i, j + 1)]);
            m[(i, j)] = p * u00 + q * u10;
            m[(i, j + 1)] = p * u01 + q * u11;
        }
    }
    // T ← Uᴴ T (rows j, j+1)
    for c in 0..n {
        let (p, q) = (t[(j, c)], t[(j + 1, c)]);
        t[(j, c)] = u00.conj() * p + u10.conj() * q;
        t[(j + 1, c)] = u01.conj() * p + u11.conj() * q;
    }
    t[(j + 1, j)] = c64::new(0.0, 0.0);
}

/// Reorders the Schur form so the selected eigenvalues come first (in
/// their original relative order), as LAPACK's `ztrsen`. Returns how many
/// were selected.
pub fn reorder(t: &mut DMatrix<c64>, z: &mut DMatrix<c64>, select: &[bool]) -> usize {
    let mut ks = 0;
    for (k, &picked) in select.iter().enumerate() {
        if picked {
            let mut here = k;
            while here > ks {
                swap_adjacent(t, z, here - 1);
                here -= 1;
            }
            ks += 1;
        }
    }
    ks
}

/// Unit-norm eigenvector of the upper-triangular `T` for its `i`-th
/// diagonal entry, by back substitution (LAPACK `ztrevc`, with tiny
/// denominators perturbed to `ε‖T‖`).
pub fn triangular_eigenvector(t: &DMatrix<c64>, i: usize) -> DVector<c64> {
    let n = t.nrows();
    let lam = t[(i, i)];
    let tnorm = t
        .iter()
        .map(|x| x.norm())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let small = f64::EPSILON * tnorm;
    let mut z = DVector::from_element(n, c64::new(0.0, 0.0));
    z[i] = c64::new(1.0, 0.0);
    for l in (0..i).rev() {
        let mut acc = t[(l, i)];
        for m in l + 1..i {
            acc += t[(l, m)] * z[m];
        }
        let mut den = t[(l, l)] - lam;
        if den.norm() < small {
            den = c64::new(small, 0.0);
        }
        z[l] = -acc / den;
    }
    let nz = z.norm();
    z / c64::new(nz, 0.0)
}

/// An orthonormal real basis (columns) of the complex span of the columns
/// of `w`, assumed closed under conjugation: the left singular vectors of
/// `[Re W, Im W]` with singular values above `rel_tol · σ₁`.
pub fn real_basis(w: &DMatrix<c64>, rel_tol: f64) -> DMatrix<f64> {
    let (k, p) = (w.nrows(), w.ncols());
    let mut r = DMatrix::<f64>::zeros(k, 2 * p);
    for j in 0..p {
        for i in 0..k {
            r[(i, j)] = w[(i, j)].re;
            r[(i, p + j)] = w[(i, j)].im;
        }
    }
    orthonormal_range(&r, rel_tol)
}

/// Left singular vectors of `a` whose singular values exceed
/// `rel_tol · σ₁`, in decreasing order of singular value.
pub fn orthonormal_range(a: &DMatrix<f64>, rel_tol: f64) -> DMatrix<f64> {
    let svd = a.clone().svd(true, false);
    let u = svd.u.expect("left singular vectors");
    let s = &svd.singular_values;
    let mut order: Vec<usize> = (0..s.len()).collect();
    order.sort_by(|&x, &y| s[y].total_cmp(&s[x]));
    let s1 = order.first().map(|&i| s[i]).unwrap_or(0.0);
    let keep: Vec<usize> = order
        .into_iter()
        .filter(|&i| s[i] > rel_tol * s1 && s[i] > 0.0)
        .collect();
    DMatrix::from_fn(a.nrows(), keep.len(), |i, j| u[(i, keep[j])])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize) -> DMatrix<f64> {
        let mut s = 12345u64;
        DMatrix::from_fn(n, n, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
    }

    /// A real orthogonal matrix (Q of the QR of a random matrix).
    fn orthogonal(n: usize, seed: u64) -> DMatrix<f64> {
        let mut g = sample(n + seed as usize % 7);
        g = g.view((0, 0), (n, n)).into_owned();
        g.qr().q()
    }

    /// Checks the Schur form of `a` as the brief asks: `‖AZ − ZT‖_F ≤
    /// c·n·ε‖A‖_F`, `‖ZᴴZ − I‖_F ≤ c·n·ε`, `T` exactly upper triangular, and
    /// returns the eigenvalues (diagonal of T) and the QR sweep count.
    fn check(a: &DMatrix<f64>, what: &str) -> (Vec<c64>, usize) {
        let n = a.nrows();
        let ac = a.map(|x| c64::new(x, 0.0));
        let (z, t, sweeps) = hessenberg_qr(&ac).unwrap_or_else(|| panic!("{what}: no convergence"));
        let eps = f64::EPSILON;
        let res = residual(a, &z, &t);
        let bound = 4.0 * n as f64 * eps * a.norm().max(f64::MIN_POSITIVE);
        assert!(res <= bound, "{what}: ‖AZ − ZT‖ = {res:e} > {bound:e}");
        let unit = (z.adjoint() * &z - DMatrix::<c64>::identity(n, n)).norm();
        assert!(unit <= 4.0 * n as f64 * eps, "{what}: ‖ZᴴZ − I‖ = {unit:e}");
        for j in 0..n {
            for i in j + 1..n {
                assert_eq!(t[(i, j)], c64::new(0.0, 0.0), "{what}: T[{i},{j}] ≠ 0");
            }
        }
        eprintln!(
            "{what}: n = {n}, ‖AZ − ZT‖/(nε‖A‖) = {:.2}, ‖ZᴴZ − I‖/(nε) = {:.2}, {sweeps} sweeps",
            res / (n as f64 * eps * a.norm().max(f64::MIN_POSITIVE)),
            unit / (n as f64 * eps)
        );
        ((0..n).map(|i| t[(i, i)]).collect(), sweeps)
    }

    /// The projected TOAR matrix on which nalgebra's `Schur` took 79 s
    /// (the 816-DOF closed loop of `benches/first_order.rs`, second cycle,
    /// k = 117), stored column-major as little-endian f64.
    fn toar_projected_117() -> DMatrix<f64> {
        let bytes = include_bytes!("../tests/data/toar_projected_117.f64");
        let v: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        DMatrix::from_vec(117, 117, v)
    }

    #[test]
    fn schur_of_the_captured_toar_matrix_is_backward_stable_and_fast_to_converge() {
        let a = toar_projected_117();
        let (eig, sweeps) = check(&a, "captured TOAR 117");
        // a few sweeps per eigenvalue, as for any well-behaved QR
        // iteration (nalgebra's needed minutes on this matrix)
        assert!(sweeps <= 5 * 117, "{sweeps} sweeps");
        // the eigenvalues agree with faer's dense eigenvalues (an
        // independent multishift QR), as multisets
        let af = faer::Mat::<f64>::from_fn(117, 117, |i, j| a[(i, j)]);
        let other = af.eigenvalues().unwrap();
        let scale = a.norm();
        for e in &other {
            let d = eig
                .iter()
                .map(|x| (x - c64::new(e.re, e.im)).norm())
                .fold(f64::MAX, f64::min);
            assert!(d <= 1e-9 * scale, "faer eigenvalue {e} unmatched ({d:e})");
        }
    }

    #[test]
    fn schur_is_backward_stable_on_random_defective_clustered_and_graded_matrices() {
        let n = 60;
        // random
        check(&sample(150), "random 150");
        // a 6×6 nilpotent Jordan block (λ = 0, the rigid-body shape of a
        // free undamped linearization) and a 4×4 Jordan block at 2, hidden
        // by an orthogonal similarity, plus random eigenvalues elsewhere
        let mut j = DMatrix::<f64>::zeros(n, n);
        let r = sample(n);
        for c in 0..n {
            for i in 0..=c {
                j[(i, c)] = r[(i, c)];
            }
        }
        for i in 0..6 {
            j[(i, i)] = 0.0;
            if i + 1 < 6 {
                j[(i, i + 1)] = 1.0;
            }
        }
        for i in 6..10 {
            j[(i, i)] = 2.0;
        }
        for i in 10..n {
            j[(i, i)] = 3.0 + 0.1 * i as f64;
        }
        let q = orthogonal(n, 1);
        let a = &q * &j * q.transpose();
        let (eig, _) = check(&a, "defective");
        // a Jordan block of size 6 at 0 perturbed by ε‖A‖ spreads its
        // eigenvalues by about (ε‖A‖)^(1/6) times the coupling: all six stay
        // near 0, the four at 2 stay near 2
        let near = |c: f64, r: f64| eig.iter().filter(|x| (*x - c).norm() < r).count();
        assert_eq!(near(0.0, 0.5), 6, "defective: eigenvalues near 0");
        assert_eq!(near(2.0, 0.5), 4, "defective: eigenvalues near 2");
        // clustered: 20 eigenvalues within 1e-12 of 1 and conjugate pairs
        // with a non-normal coupling
        let mut c = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            c[(i, i)] = if i < 20 {
                1.0 + 1e-12 * i as f64
            } else {
                0.1 * i as f64
            };
        }
        for i in (20..n - 1).step_by(2) {
            c[(i, i + 1)] = 3.0;
            c[(i + 1, i)] = -1.0;
            c[(i + 1, i + 1)] = c[(i, i)];
        }
        for i in 0..n {
            for k in i + 2..n {
                c[(i, k)] = r[(i, k)];
            }
        }
        let a = &q * &c * q.transpose();
        let (eig, _) = check(&a, "clustered");
        // (with O(1) coupling the cluster behaves like a Jordan block: its
        // computed eigenvalues may spread by ε^(1/20), but stay apart from
        // the rest)
        assert_eq!(eig.iter().filter(|x| (*x - 1.0).norm() < 0.5).count(), 20);
        // graded: D A D⁻¹ with D from 1 to 1e-12 (like the shift-inverted
        // images 1/(μ − σ̃) of a wide spectrum)
        let g = DMatrix::from_fn(n, n, |i, k| {
            r[(i, k)] * 10f64.powf(-12.0 * (i as f64 - k as f64) / n as f64)
        });
        check(&g, "graded");
        // a companion matrix with defective roots
        let mut comp = DMatrix::<f64>::zeros(8, 8);
        // x (x−1)³ (x+2)² (x²+1), monic of degree 8: coefficients of
        // x⁰ … x⁷
        let coeffs = [0.0, -4.0, 8.0, -5.0, 3.0, 0.0, -4.0, 1.0];
        for i in 1..8 {
            comp[(i, i - 1)] = 1.0;
        }
        for (i, c) in coeffs.iter().enumerate() {
            comp[(i, 7)] = -c;
        }
        check(&comp, "companion");
        // zero and 1×1
        check(&DMatrix::zeros(5, 5), "zero");
        check(&DMatrix::from_element(1, 1, 3.0), "1x1");
    }

    fn residual(a: &DMatrix<f64>, z: &DMatrix<c64>, t: &DMatrix<c64>) -> f64 {
        let ac = a.map(|x| c64::new(x, 0.0));
        (ac * z - z * t).norm()
    }

    #[test]
    fn schur_reorder_keeps_similarity_and_moves_selected_first() {
        let a = sample(12);
        let (mut z, mut t) = complex_schur(&a);
        assert!(residual(&a, &z, &t) < 1e-12 * a.norm());
        let eig: Vec<c64> = (0..12).map(|i| t[(i, i)]).collect();
        // select the 4 of largest modulus
        let mut order: Vec<usize> = (0..12).collect();
        order.sort_by(|&x, &y| eig[y].norm().total_cmp(&eig[x].norm()));
        let mut select = vec![false; 12];
        for &i in &order[..4] {
            select[i] = true;
        }
        assert_eq!(reorder(&mut t, &mut z, &select), 4);
        assert!(residual(&a, &z, &t) < 1e-12 * a.norm());
        let unitary = (z.adjoint() * &z - DMatrix::<c64>::identity(12, 12)).norm();
        assert!(unitary < 1e-13);
        for i in 0..4 {
            let d = (0..4)
                .map(|m| (t[(i, i)] - eig[order[m]]).norm())
                .fold(f64::MAX, f64::min);
            assert!(d < 1e-12, "eigenvalue {i} moved wrongly");
        }
        // eigenvectors of T give eigenvectors of A
        let ac = a.map(|x| c64::new(x, 0.0));
        for i in 0..12 {
            let y = &z * triangular_eigenvector(&t, i);
            let r = (&ac * &y - &y * t[(i, i)]).norm();
            assert!(r < 1e-11, "eigenvector {i} residual {r}");
        }
    }
}
