//! The LDLᵀ wrapper solves, and its inertia equals the eigenvalue sign
//! counts of a dense symmetric eigen decomposition.
use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{self, Pattern};

/// Fixed–fixed spring chain of n unit masses: K = tridiag(-1, 2, -1).
fn chain(n: usize) -> (Pattern, sparse::SparseMat, sparse::SparseMat) {
    let blocks: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
    let p = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
    let mut t = Vec::new();
    for i in 0..n {
        t.push((i, i, 2.0));
        if i + 1 < n {
            t.push((i, i + 1, -1.0));
            t.push((i + 1, i, -1.0));
        }
    }
    let k = p.assemble(t);
    let m = p.assemble((0..n).map(|i| (i, i, 1.0)));
    (p, k, m)
}

#[test]
fn sturm_count_matches_analytic_eigenvalues_of_a_chain() {
    let n = 300;
    let (_, k, m) = chain(n);
    let sym = SymbolicFactor::analyze(&k).unwrap();
    // eigenvalues 2 - 2 cos(j pi / (n + 1)), j = 1..n
    let exact: Vec<f64> = (1..=n)
        .map(|j| 2.0 - 2.0 * (j as f64 * std::f64::consts::PI / (n as f64 + 1.0)).cos())
        .collect();
    let mut f = SymmetricFactor::ldlt(&sym, &k).unwrap();
    for sigma in [0.001, 0.5, 1.3, 2.7, 3.999] {
        let a = sparse::linear_combination(&[(1.0, &k), (-sigma, &m)]);
        f.refactor(&a).unwrap();
        let below = exact.iter().filter(|&&l| l < sigma).count();
        let inertia = f.inertia(0.0);
        assert_eq!(inertia.negative, below, "sigma = {sigma}");
        assert_eq!(inertia.positive + inertia.negative, n);
    }
}

#[test]
fn block_solve_has_small_residual() {
    let n = 500;
    let (_, k, _) = chain(n);
    let sym = SymbolicFactor::analyze(&k).unwrap();
    let mut f = SymmetricFactor::ldlt(&sym, &k).unwrap();
    let cols = 3;
    let b: Vec<f64> = (0..n * cols)
        .map(|i| ((i * 7919) % 13) as f64 - 6.0)
        .collect();
    let mut x = b.clone();
    f.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut x, n, cols));
    for c in 0..cols {
        let mut r = vec![0.0; n];
        sparse::sym_matvec(k.as_ref(), &x[c * n..(c + 1) * n], &mut r);
        let err: f64 = r
            .iter()
            .zip(&b[c * n..(c + 1) * n])
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        let norm: f64 = b[c * n..(c + 1) * n]
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        assert!(err / norm < 1e-10, "relative residual {}", err / norm);
    }
}

#[test]
fn parallel_and_sequential_matvec_agree() {
    let n = 20_000; // above the parallel threshold
    let (_, k, _) = chain(n);
    let x: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
    let mut y = vec![0.0; n];
    sparse::sym_matvec(k.as_ref(), &x, &mut y);
    let mut z = vec![0.0; n];
    sparse::matvec_add(k.as_ref(), 1.0, &x, &mut z);
    for i in 0..n {
        assert!((y[i] - z[i]).abs() <= 1e-12 * (1.0 + z[i].abs()));
    }
    assert!((y[0] - (2.0 * x[0] - x[1])).abs() < 1e-14);
}

#[test]
fn exact_zero_pivot_is_reported_with_its_dof() {
    // K - 1·M of the unit chain has leading 2x2 minor [[1,-1],[-1,1]]:
    // singular, so LDLᵀ without pivoting meets an exact zero pivot.
    let (_, k, m) = chain(10);
    let a = sparse::linear_combination(&[(1.0, &k), (-1.0, &m)]);
    let sym = SymbolicFactor::analyze(&a).unwrap();
    match SymmetricFactor::ldlt(&sym, &a) {
        Err(dashpot_core::CoreError::ZeroPivot { dof, .. }) => assert!(dof < 10),
        other => panic!("expected a zero pivot, got {other:?}"),
    }
}

/// 5-point Laplacian of an `nx × ny` grid (fill under AMD, a non-trivial
/// permutation) shifted by `sigma`.
fn grid(nx: usize, ny: usize, sigma: f64) -> sparse::SparseMat {
    let n = nx * ny;
    let id = |x: usize, y: usize| x + nx * y;
    let mut blocks = Vec::new();
    let mut t = Vec::new();
    for y in 0..ny {
        for x in 0..nx {
            t.push((id(x, y), id(x, y), 4.0 - sigma));
            for (a, b) in [(x + 1, y), (x, y + 1)] {
                if a < nx && b < ny {
                    blocks.push([id(x, y), id(a, b)]);
                    t.push((id(x, y), id(a, b), -1.0));
                    t.push((id(a, b), id(x, y), -1.0));
                }
            }
        }
    }
    Pattern::from_blocks(n, blocks.iter().map(|b| &b[..])).assemble(t)
}

/// Solves `A X = B` for a deterministic `B` of `cols` columns by the block
/// solve and by faer's column solve; asserts they agree to `tol` of the
/// largest entry and that `X` solves the system (residual).
fn check_block_solve(
    f: &mut SymmetricFactor,
    a: &sparse::SparseMat,
    cols: usize,
    tol: f64,
    what: &str,
) {
    let n = a.nrows();
    let b: Vec<f64> = (0..n * cols)
        .map(|i| ((i * 7919 + 13) % 101) as f64 / 50.0 - 1.0)
        .collect();
    let mut x = b.clone();
    f.solve_block_in_place(&mut x, cols);
    let mut y = b.clone();
    f.solve_in_place(faer::MatMut::from_column_major_slice_mut(&mut y, n, cols));
    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, (p, q)) in x.iter().zip(&y).enumerate() {
        assert!(
            (p - q).abs() <= tol * scale,
            "{what} b={cols} entry {k}: {p} vs {q}"
        );
    }
    // and the residual of A X = B itself
    for c in 0..cols {
        let mut r = vec![0.0; n];
        sparse::sym_matvec(a.as_ref(), &x[c * n..(c + 1) * n], &mut r);
        let err = r
            .iter()
            .zip(&b[c * n..(c + 1) * n])
            .map(|(p, q)| (p - q).abs())
            .fold(0.0f64, f64::max);
        assert!(
            err < 1e-10 * scale.max(1.0),
            "{what} b={cols}: residual {err}"
        );
    }
}

#[test]
fn row_major_block_solve_matches_the_column_solve_on_indefinite_matrices() {
    // σ = 1.3 lies inside the spectrum (0, 8): LDLᵀ with negative pivots
    let mut simplicial = 0;
    for (nx, ny, sigma) in [(23, 17, 1.3), (40, 40, -0.5), (7, 3, 2.2)] {
        let a = grid(nx, ny, sigma);
        let sym = SymbolicFactor::analyze(&a).unwrap();
        let mut f = SymmetricFactor::ldlt(&sym, &a).unwrap();
        assert!(sym.permutation().iter().enumerate().any(|(i, &p)| i != p));
        simplicial += usize::from(!sym.is_supernodal());
        for cols in [1usize, 2, 3, 5, 6, 8, 11] {
            check_block_solve(&mut f, &a, cols, 1e-12, &format!("{nx}x{ny}"));
        }
    }
    // the row-major sweeps (not the supernodal fallback) were exercised
    assert!(simplicial > 0);
}

/// The supernodal sweeps of the block solve against faer's own supernodal
/// solve and against the residual, on indefinite and definite grids, block
/// widths 1..=8 and wider ones (split into groups).
#[test]
fn supernodal_block_solve_matches_faer_and_solves_the_system() {
    for (nx, ny, sigma) in [(23, 17, 1.3), (40, 40, -0.5), (7, 3, 2.2), (60, 45, 3.9)] {
        let a = grid(nx, ny, sigma);
        let sym = SymbolicFactor::analyze_supernodal(&a).unwrap();
        assert!(sym.is_supernodal());
        let mut f = SymmetricFactor::ldlt(&sym, &a).unwrap();
        for cols in [1usize, 2, 3, 6, 8, 9, 17] {
            check_block_solve(&mut f, &a, cols, 1e-11, &format!("{nx}x{ny} σ {sigma}"));
        }
        // the inertia of the supernodal factor is the simplicial one's
        let simp = SymmetricFactor::ldlt(&SymbolicFactor::analyze(&a).unwrap(), &a).unwrap();
        assert_eq!(f.inertia(0.0), simp.inertia(0.0), "{nx}x{ny} σ {sigma}");
    }
}

#[test]
fn split_block_solve_matches_the_one_thread_solve_and_solves_the_system() {
    // big enough for the parallel solve (nnz(L) ≥ 2·10⁵). σ = −0.5: definite,
    // κ ≈ 17; σ = 0.7 lies inside the dense spectrum (0, 8): negative pivots
    // on both sides of the split and κ ~ 10⁴, whose rounding the
    // tolerances allow (a missed or doubled update is an O(1) error)
    for (sigma, tol) in [(-0.5, 1e-12), (0.7, 1e-9)] {
        let a = grid(200, 150, sigma);
        let n = a.nrows();
        for threads in [2usize, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                // a fresh analysis: the split is made for the calling pool
                let sym = SymbolicFactor::analyze_supernodal(&a).unwrap();
                let mut f = SymmetricFactor::ldlt(&sym, &a).unwrap();
                let split = f.solve_split().expect("a grid's tree splits");
                assert_eq!(split.groups, threads);
                assert!(
                    split.top_pivots > 0 && split.top_pivots < n / 10,
                    "{split:?}"
                );
                assert!(split.modelled_ratio < 0.8, "{split:?}");
                let mut one = SymmetricFactor::ldlt(&sym, &a).unwrap().sequential();
                assert!(one.solve_split().is_none());
                for cols in [1usize, 3, 6, 8, 11] {
                    let what = format!("σ {sigma}, {threads} threads");
                    check_block_solve(&mut f, &a, cols, tol, &what);
                    let b: Vec<f64> = (0..n * cols)
                        .map(|i| ((i * 31) % 17) as f64 - 8.0)
                        .collect();
                    let (mut x, mut y) = (b.clone(), b.clone());
                    f.solve_block_in_place(&mut x, cols);
                    one.solve_block_in_place(&mut y, cols);
                    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let diff = x
                        .iter()
                        .zip(&y)
                        .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
                    assert!(diff <= tol * scale, "{what} b={cols}: {diff} of {scale}");
                }
            });
        }
    }
}
