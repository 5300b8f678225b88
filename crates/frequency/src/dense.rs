//! Small dense kernels for the projected (Rayleigh-quotient) problems of the
//! Krylov solver: a complex Schur form with reordering, eigenvectors of a
//! triangular matrix, and the real basis of a conjugation-closed invariant
//! subspace. Sizes are the Krylov dimension (tens to a few hundred), never
//! the model size.
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64 as c64;

/// Complex Schur form `A = Z T Zᴴ` of a real square matrix: `T` upper
/// triangular, `Z` unitary.
pub fn complex_schur(a: &DMatrix<f64>) -> (DMatrix<c64>, DMatrix<c64>) {
    let ac = a.map(|x| c64::new(x, 0.0));
    let (z, mut t) = nalgebra::Schur::new(ac).unpack();
    // clear the strictly lower part (rounding-level after convergence)
    for j in 0..t.ncols() {
        for i in j + 1..t.nrows() {
            t[(i, j)] = c64::new(0.0, 0.0);
        }
    }
    (z, t)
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
