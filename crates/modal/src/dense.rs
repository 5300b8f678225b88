//! Small dense helpers: projected problems of size k ≪ n, and the dense
//! pencil of a small model (`full`, n ≤ 2,000).
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, Par, Side};

/// Below this order the small dense kernels run on one thread: the
/// projected problems (k ≤ a few hundred) would only spin-synchronise
/// rayon's threads; the dense path of a small model (`full`, up to 2,000)
/// runs on all of them.
const DENSE_PAR_MIN: usize = 256;

fn dense_par(k: usize) -> Par {
    if k >= DENSE_PAR_MIN {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}

/// Eigen-decomposition of the symmetric part `(A + Aᵀ)/2` of a small
/// square matrix: eigenvalues ascending and the orthonormal eigenvectors
/// as columns.
pub fn sym_eig(a: &Mat<f64>) -> (Vec<f64>, Mat<f64>) {
    let k = a.nrows();
    let s = Mat::from_fn(k, k, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]));
    let par = dense_par(k);
    let mut vals = faer::diag::Diag::<f64>::zeros(k);
    let mut u = Mat::<f64>::zeros(k, k);
    let req = faer::linalg::evd::self_adjoint_evd_scratch::<f64>(
        k,
        faer::linalg::evd::ComputeEigenvectors::Yes,
        par,
        Default::default(),
    );
    let mut buf = faer::dyn_stack::MemBuffer::new(req);
    faer::linalg::evd::self_adjoint_evd(
        s.as_ref(),
        vals.as_mut(),
        Some(u.as_mut()),
        par,
        faer::dyn_stack::MemStack::new(&mut buf),
        Default::default(),
    )
    .expect("symmetric eigensolver on a small finite matrix");
    let vals = (0..k).map(|i| vals.column_vector()[i]).collect();
    (vals, u)
}

/// The symmetric-definite generalized problem `A u = μ B u` of small size
/// (`B` positive definite): `μ` ascending and `U` with `Uᵀ B U = I`, by
/// Cholesky `B = L Lᵀ` and the standard problem `L⁻¹ A L⁻ᵀ`. Returns
/// `None` when `B` is not numerically positive definite.
pub fn sym_gen_eig(a: &Mat<f64>, b: &Mat<f64>) -> Option<(Vec<f64>, Mat<f64>)> {
    let k = a.nrows();
    let bs = Mat::from_fn(k, k, |i, j| 0.5 * (b[(i, j)] + b[(j, i)]));
    let llt = bs.llt(Side::Lower).ok()?;
    let l = llt.L();
    // X = L⁻¹ A, then C = L⁻¹ Xᵀ = L⁻¹ A L⁻ᵀ
    let mut x = Mat::from_fn(k, k, |i, j| 0.5 * (a[(i, j)] + a[(j, i)]));
    let par = dense_par(k);
    solve_lower_triangular_in_place(l, x.as_mut(), par);
    let mut c = x.transpose().to_owned();
    solve_lower_triangular_in_place(l, c.as_mut(), par);
    let (vals, mut u) = sym_eig(&c);
    solve_upper_triangular_in_place(l.transpose(), u.as_mut(), par);
    Some((vals, u))
}
