//! Exact deflation of known rigid-body motions from a closed-loop inertia
//! count.
//!
//! The rigid-body modes of a free-floating plant are null vectors of `Kt`
//! only up to rounding: an LDLᵀ of `Kt ± σ Mt` sees them at
//! `λ ≈ ±c·ε·tr Kt / tr Mt`, which is not always far below a usable zero
//! threshold σ (on a 10⁶-DOF frame station it is ≈ (2π·0.6 Hz)²). When the
//! rigid-body vectors are known (from the geometry), they are taken out of
//! the count exactly:
//!
//! 1. **Which candidates are null vectors of `A`** ([`null_subspace`]).
//!    The candidates `V` (nt × q) are orthonormalised, `Q = V T`, and the
//!    row-scaled residual `W = diag(1/s) A Q`, `s_i = Σ_j |A_ij| e_j`,
//!    `e_j = ‖Q_{j,:}‖` (the largest `|v_j|` over unit `v ∈ span Q`), is
//!    computed. For a true null vector every row of `A v` is a sum that
//!    cancels to rounding, `|(A v)_i| ≲ γ ε s_i`, so `‖W c‖ ≲ γ ε √nt`; a
//!    spring that holds the motion leaves an O(k / s_i) residual in the
//!    rows it touches. The null subspace is spanned by the eigenvectors of
//!    `WᵀW` with `√μ ≤ tol·√nt`. On that subspace the Ritz values θ of
//!    `(A, Mt)` must also be negligible, `|θ| ≤ rayleigh_bound` (the
//!    certificate uses `max(σ / floor_margin, 2·ε·tr A/tr Mt)`: the
//!    assembled matrix itself moves exact rigid motions to |θ| of about
//!    half that floor): deflating a direction with
//!    residual `e = A v` is exact for `A − E` with `‖E‖ ~ |θ|`, so no
//!    eigenvalue moves across the threshold. The result `N` has
//!    orthonormal columns.
//!    Candidates shorter than `nt` are plant vectors: the trailing
//!    controller DOFs are filled with the motion the controller follows,
//!    `v_c = −A_cc⁺ A_cp v_p` (the absorber mass on a spring moves with the
//!    body; a spring to ground then leaves a residual and breaks the mode).
//!
//! 2. **The bordered inertia** ([`bordered_negative_count`]). With
//!    `C = Mt N` (full column rank r), Haynsworth's inertia additivity and
//!    Gould's bordered-matrix theorem give
//!    $$ \nu\begin{bmatrix} A - sM_t & C \\ C^T & 0 \end{bmatrix}
//!    = \nu(A - sM_t) + \nu(-C^T (A - sM_t)^{-1} C)
//!    = \nu\big(Z^T (A - sM_t) Z\big) + r, $$
//!    `Z` spanning `{x : Cᵀ x = 0}`, the `Mt`-orthogonal complement of the
//!    rigid motions. The first equality is the LDLᵀ of the bordered matrix
//!    with its r dense rows ordered last (computed here as the sparse LDLᵀ
//!    of `A − sMt` plus an r × r Schur complement from r solves, so the
//!    symbolic analysis of `A`'s pattern is reused). The rounding-level
//!    pivots of the rigid directions may have either sign: whatever sign
//!    `ν(A − sMt)` gives them, the Schur complement gives the opposite, and
//!    the sum only counts eigenvalues of `A` on the complement, where the
//!    spectrum starts at the first flexible mode λ₁.
//!
//! ```
//! use dashpot_control::deflate::null_subspace;
//! use dashpot_core::sparse::Pattern;
//! // two unit masses on a spring, free-free: the translation [1, 1] is
//! // a null vector of K; with a spring to ground it is not
//! let p = Pattern::from_entries(2, [(0, 1), (1, 0)].into_iter());
//! let m = p.assemble([(0, 0, 1.0), (1, 1, 1.0)]);
//! let free = p.assemble([(0, 0, 3.0), (0, 1, -3.0), (1, 0, -3.0), (1, 1, 3.0)]);
//! let held = p.assemble([(0, 0, 4.0), (0, 1, -3.0), (1, 0, -3.0), (1, 1, 3.0)]);
//! let t = vec![vec![1.0, 1.0]];
//! let ns = null_subspace(&free, &m, &t, 1e-12, 1e-6).unwrap();
//! assert_eq!(ns.vectors.len(), 1);
//! assert!((ns.vectors[0][0].abs() - 0.5f64.sqrt()).abs() < 1e-15);
//! assert!(null_subspace(&held, &m, &t, 1e-12, 1e-6).unwrap().vectors.is_empty());
//! ```
use dashpot_core::factor::SymmetricFactor;
use dashpot_core::sparse::block::{sym_matmat, NodeRuns, Operand};
use dashpot_core::sparse::{self, SparseMat};
use faer::{Mat, Side};

use crate::dense;
use crate::error::{ControlError, Result};

/// The null subspace of a matrix within the span of candidate vectors.
#[derive(Clone, Debug, Default)]
pub struct NullSubspace {
    /// Orthonormal basis (nt-long columns) of the null directions found.
    pub vectors: Vec<Vec<f64>>,
    /// Rank of the candidates (linearly independent, nonzero directions).
    pub candidates: usize,
    /// `√μ` of every candidate direction, ascending: the row-scaled
    /// residual norm (≈ γ ε √nt for a rounding-level null vector).
    pub residuals: Vec<f64>,
    /// The acceptance threshold `tol·√nt` the residuals were compared with.
    pub threshold: f64,
    /// Ritz values `θ` of `(A, Mt)` on the directions that passed the
    /// residual test, ascending; only those with `|θ| <= rayleigh_bound`
    /// are deflated (a weak spring that escapes the row test still moves
    /// θ by its energy `k v_p² / vᵀMt v`).
    pub rayleigh: Vec<f64>,
    pub rayleigh_bound: f64,
}

/// Modified Gram–Schmidt, twice.
fn orthonormalize(mut v: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    for _ in 0..2 {
        for i in 0..v.len() {
            let (done, rest) = v.split_at_mut(i);
            let vi = &mut rest[0];
            for u in done.iter() {
                let c = dot(u, vi);
                vi.iter_mut().zip(u).for_each(|(x, y)| *x -= c * y);
            }
            let n = dot(vi, vi).sqrt();
            vi.iter_mut().for_each(|x| *x /= n);
        }
    }
    v
}

/// `y = A x` for each `x` of `xs` (both triangles stored), in one pass
/// over `A` for the whole block (core's block product; `a` with its node
/// runs, found once per matrix by the caller).
fn matvecs(a: &NodeRuns<'_>, xs: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let n = a.matrix().nrows();
    if xs.is_empty() {
        return Vec::new();
    }
    let x: Vec<f64> = xs.iter().flatten().copied().collect();
    let mut y = vec![0.0; x.len()];
    sym_matmat(a, &x, &mut y, xs.len(), &mut Vec::new());
    y.chunks_exact(n).map(<[f64]>::to_vec).collect()
}

/// Pseudo-inverse of a small symmetric matrix (eigenvalues with
/// `|λ| <= 1e-12·max|λ|` dropped).
fn pinv_sym(a: &Mat<f64>) -> Result<Mat<f64>> {
    let n = a.nrows();
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    let evd = dense::sym_part(a)
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ControlError::Design(format!("symmetric eigen solve failed: {e:?}")))?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let max = (0..n).fold(0.0f64, |m, i| m.max(s[i].abs()));
    let mut out = Mat::<f64>::zeros(n, n);
    for k in 0..n {
        if s[k].abs() > 1e-12 * max {
            let inv = 1.0 / s[k];
            for j in 0..n {
                let ujk = u[(j, k)] * inv;
                for i in 0..n {
                    out[(i, j)] += u[(i, k)] * ujk;
                }
            }
        }
    }
    Ok(out)
}

/// Extends plant-length candidates (length `np < nt`) over the trailing
/// controller DOFs with `v_c = −A_cc⁺ A_cp v_p`.
fn extend(a_runs: &NodeRuns<'_>, candidates: &[Vec<f64>]) -> Result<Vec<Vec<f64>>> {
    let a = a_runs.matrix();
    let nt = a.nrows();
    let Some(np) = candidates.first().map(Vec::len) else {
        return Ok(Vec::new());
    };
    if let Some(v) = candidates.iter().find(|v| v.len() != np) {
        return Err(ControlError::Dimension {
            what: "rigid-body vector".into(),
            rows: v.len(),
            cols: 1,
            expected_rows: np,
            expected_cols: 1,
        });
    }
    if np > nt {
        return Err(ControlError::Dimension {
            what: "rigid-body vector".into(),
            rows: np,
            cols: 1,
            expected_rows: nt,
            expected_cols: 1,
        });
    }
    let nc = nt - np;
    if nc == 0 {
        return Ok(candidates.to_vec());
    }
    if nc > dense::DENSE_LIMIT {
        return Err(ControlError::Design(format!(
            "{nc} controller DOFs: too many to extend the rigid-body vectors densely (limit {})",
            dense::DENSE_LIMIT
        )));
    }
    let mut acc = Mat::<f64>::zeros(nc, nc);
    for (i, j, v) in sparse::entries(a) {
        if i >= np && j >= np {
            acc[(i - np, j - np)] = v;
        }
    }
    let pinv = pinv_sym(&acc)?;
    let mut out: Vec<Vec<f64>> = candidates
        .iter()
        .map(|v| {
            let mut x = v.clone();
            x.resize(nt, 0.0);
            x
        })
        .collect();
    let ys = matvecs(a_runs, &out);
    for (x, y) in out.iter_mut().zip(&ys) {
        for i in 0..nc {
            let mut s = 0.0;
            for j in 0..nc {
                s += pinv[(i, j)] * y[np + j];
            }
            x[np + i] = -s;
        }
    }
    Ok(out)
}

/// The null directions of `a` within the span of `candidates` (see the
/// module docs; `tol` is the per-row relative residual accepted, the
/// threshold is `tol·√nt`).
pub fn null_subspace(
    a: &SparseMat,
    mt: &SparseMat,
    candidates: &[Vec<f64>],
    tol: f64,
    rayleigh_bound: f64,
) -> Result<NullSubspace> {
    let nt = a.nrows();
    let (a_runs, mt_runs) = (NodeRuns::new(a), NodeRuns::new(mt));
    let v = extend(&a_runs, candidates)?;
    let q = v.len();
    let threshold = tol * (nt as f64).sqrt();
    if q == 0 {
        return Ok(NullSubspace {
            threshold,
            rayleigh_bound,
            ..Default::default()
        });
    }
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    // G = VᵀV → T = U Λ^{-1/2} on the numerical range (Q = V T orthonormal)
    let g = Mat::from_fn(q, q, |i, j| dot(&v[i], &v[j]));
    let evd = g
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ControlError::Design(format!("Gram eigen solve failed: {e:?}")))?;
    let (s, u) = (evd.S().column_vector(), evd.U());
    let gmax = (0..q).fold(0.0f64, |m, i| m.max(s[i]));
    let keep: Vec<usize> = (0..q)
        .filter(|&k| gmax > 0.0 && s[k] > 1e-10 * gmax)
        .collect();
    let k = keep.len();
    let t = Mat::from_fn(q, k, |i, c| u[(i, keep[c])] / s[keep[c]].sqrt());
    let qcols: Vec<Vec<f64>> = (0..k)
        .map(|c| {
            let mut w = vec![0.0; nt];
            for (l, vl) in v.iter().enumerate() {
                let tl = t[(l, c)];
                if tl != 0.0 {
                    w.iter_mut().zip(vl).for_each(|(wi, x)| *wi += tl * x);
                }
            }
            w
        })
        .collect();
    drop(v);
    // envelope e_j and row scales s_i = Σ_j |A_ij| e_j
    let e: Vec<f64> = (0..nt)
        .map(|j| qcols.iter().map(|c| c[j] * c[j]).sum::<f64>().sqrt())
        .collect();
    let mut scale = vec![0.0; nt];
    {
        let cp = a.symbolic().col_ptr();
        let ri = a.symbolic().row_idx();
        let val = a.val();
        for j in 0..nt {
            for p in cp[j]..cp[j + 1] {
                scale[ri[p]] += val[p].abs() * e[j];
            }
        }
    }
    let mut w = matvecs(&a_runs, &qcols);
    for y in &mut w {
        y.iter_mut().zip(&scale).for_each(|(yi, si)| {
            *yi = if *si > 0.0 { *yi / si } else { 0.0 };
        });
    }
    let h = Mat::from_fn(k, k, |i, j| dot(&w[i], &w[j]));
    let evd = h
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| ControlError::Design(format!("residual eigen solve failed: {e:?}")))?;
    let (mu, p) = (evd.S().column_vector(), evd.U());
    let residuals: Vec<f64> = (0..k).map(|i| mu[i].max(0.0).sqrt()).collect();
    let combine = |basis: &[Vec<f64>], coef: &dyn Fn(usize) -> f64| {
        let mut n = vec![0.0; nt];
        for (c, b) in basis.iter().enumerate() {
            let pc = coef(c);
            if pc != 0.0 {
                n.iter_mut().zip(b).for_each(|(ni, x)| *ni += pc * x);
            }
        }
        n
    };
    let accepted: Vec<Vec<f64>> = (0..k)
        .filter(|&i| residuals[i] <= threshold)
        .map(|i| combine(&qcols, &|c| p[(c, i)]))
        .collect();
    drop(qcols);
    // energy test: Ritz values θ of (A, Mt) on the accepted subspace; keep
    // the directions with |θ| <= rayleigh_bound
    let r = accepted.len();
    let an = matvecs(&a_runs, &accepted);
    let mn = matvecs(&mt_runs, &accepted);
    let ra = Mat::from_fn(r, r, |i, j| {
        0.5 * (dot(&accepted[i], &an[j]) + dot(&accepted[j], &an[i]))
    });
    let rm = Mat::from_fn(r, r, |i, j| {
        0.5 * (dot(&accepted[i], &mn[j]) + dot(&accepted[j], &mn[i]))
    });
    drop((an, mn));
    let mut rayleigh = Vec::new();
    let mut vectors = Vec::new();
    if r > 0 {
        let l = rm
            .llt(Side::Lower)
            .map_err(|_| {
                ControlError::Design("Mt is not positive definite on the rigid-body motions".into())
            })?
            .L()
            .to_owned();
        let mut li = Mat::<f64>::identity(r, r);
        faer::linalg::triangular_solve::solve_lower_triangular_in_place(
            l.as_ref(),
            li.as_mut(),
            faer::Par::Seq,
        );
        let c = dense::sym_part(&(&li * &ra * li.transpose()));
        let evd = c
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| ControlError::Design(format!("Ritz eigen solve failed: {e:?}")))?;
        let (theta, y) = (evd.S().column_vector(), evd.U());
        // coefficients of the Ritz vectors in `accepted`: L⁻ᵀ y
        let coef = li.transpose() * y;
        for i in 0..r {
            rayleigh.push(theta[i]);
            if theta[i].abs() <= rayleigh_bound {
                let mut v = combine(&accepted, &|c| coef[(c, i)]);
                let norm = dot(&v, &v).sqrt();
                v.iter_mut().for_each(|x| *x /= norm);
                vectors.push(v);
            }
        }
    }
    // re-orthonormalise (Ritz vectors are Mt-orthogonal, not orthonormal)
    let vectors = orthonormalize(vectors);
    Ok(NullSubspace {
        vectors,
        candidates: k,
        residuals,
        threshold,
        rayleigh,
        rayleigh_bound,
    })
}

/// `C = Mt N` as a dense nt × r block.
pub fn border(mt: &SparseMat, null: &[Vec<f64>]) -> Mat<f64> {
    let nt = mt.nrows();
    let mut c = Mat::<f64>::zeros(nt, null.len());
    for (k, y) in matvecs(&NodeRuns::new(mt), null).into_iter().enumerate() {
        for (i, yi) in y.into_iter().enumerate() {
            c[(i, k)] = yi;
        }
    }
    c
}

/// `ν` of the bordered matrix `[[F, C], [Cᵀ, 0]]`, with `f` the LDLᵀ of
/// `F = A − s Mt`: `ν(F) + ν(−Cᵀ F⁻¹ C)` (see the module docs). Subtract
/// `r = C.ncols()` to get `ν(Zᵀ F Z)`.
pub fn bordered_negative_count(f: &mut SymmetricFactor, c: &Mat<f64>) -> Result<usize> {
    let nu_f = f.pivots().iter().filter(|d| **d < 0.0).count();
    let r = c.ncols();
    if r == 0 {
        return Ok(nu_f);
    }
    let mut x = c.to_owned();
    f.solve_in_place(x.as_mut());
    let s = -(c.transpose() * &x);
    let ev = dense::sym_eigenvalues(&s)?;
    Ok(nu_f + ev.iter().filter(|v| **v < 0.0).count())
}
