//! What engineers read next to the eigenvalues: participation factors and
//! effective masses (as in NASTRAN / CalculiX output), and the rigid-body /
//! mechanism check of the zero-frequency modes.
//!
//! Both take the rigid-body vectors `r_d` (unit translation along x, y, z
//! and unit rotation about x, y, z through a reference point, on the free
//! DOFs) from the FE model; this crate never looks at a mesh.
use dashpot_core::SparseMat;
use faer::Mat;
use serde::Serialize;

use crate::dense::{sym_eig, sym_gen_eig};
use crate::kernels::{self, par_for, view, view_mut};
use crate::params::{ModalResult, Mode};

/// Direction labels of the six rigid-body vectors.
pub const DIRECTIONS: [&str; 6] = ["Tx", "Ty", "Tz", "Rx", "Ry", "Rz"];

/// Modal participation in the six rigid-body directions.
#[derive(Clone, Debug, Serialize)]
pub struct Participation {
    /// `r_dᵀ M r_d`: total mass (Tx..Tz) and rotary inertia about the
    /// reference point (Rx..Rz) of the free DOFs.
    pub total: [f64; 6],
    /// Participation factors `Γ_{i,d} = φ_iᵀ M r_d / φ_iᵀ M φ_i`.
    pub factors: Vec<[f64; 6]>,
    /// Effective-mass fractions `Γ_{i,d}² φ_iᵀMφ_i / (r_dᵀ M r_d)`.
    pub fractions: Vec<[f64; 6]>,
    /// Running sums of `fractions` over the modes (1 for a complete set).
    pub cumulative: Vec<[f64; 6]>,
}

/// Participation factors and effective-mass fractions of `modes`.
pub fn participation(M: &SparseMat, modes: &[Mode], rigid: &[Vec<f64>; 6]) -> Participation {
    let n = M.nrows();
    let mut mr = vec![0.0; n * 6];
    let flat: Vec<f64> = rigid.iter().flat_map(|r| r.iter().copied()).collect();
    let mut scratch = Vec::new();
    kernels::sym_matmat(M, &flat, &mut mr, 6, &mut scratch);
    let mut total = [0.0; 6];
    for d in 0..6 {
        total[d] = kernels::dot(&rigid[d], &mr[d * n..(d + 1) * n]);
    }
    let mut factors = Vec::with_capacity(modes.len());
    let mut fractions = Vec::with_capacity(modes.len());
    let mut cumulative = Vec::with_capacity(modes.len());
    let mut run = [0.0; 6];
    for mode in modes {
        let gm = mode.generalized_mass;
        let mut g = [0.0; 6];
        let mut f = [0.0; 6];
        for d in 0..6 {
            let l = kernels::dot(&mode.vector, &mr[d * n..(d + 1) * n]);
            g[d] = l / gm;
            f[d] = if total[d] > 0.0 {
                l * l / (gm * total[d])
            } else {
                0.0
            };
            run[d] += f[d];
        }
        factors.push(g);
        fractions.push(f);
        cumulative.push(run);
    }
    Participation {
        total,
        factors,
        fractions,
        cumulative,
    }
}

/// One unintended zero-energy motion.
#[derive(Clone, Debug, Serialize)]
pub struct Mechanism {
    /// The DOFs with the largest motion, `(dof index, amplitude)` with the
    /// amplitude scaled so the largest is ±1, in decreasing |amplitude|.
    pub dofs: Vec<(usize, f64)>,
}

/// Zero modes against rigid-body motions.
#[derive(Clone, Debug, Serialize)]
pub struct RigidBodyCheck {
    /// Rigid-body motions the supports leave free: the number of
    /// generalized eigenvalues `μ ≈ 0` of `(RᵀKR, RᵀMR)`.
    pub expected: usize,
    /// Zero-frequency modes found.
    pub found: usize,
    /// `found − expected` mechanisms (zero modes with the rigid-body
    /// motions removed), each with the DOFs that move most.
    pub mechanisms: Vec<Mechanism>,
}

/// Compares the zero modes of `result` with the rigid-body motions
/// `rigid` allows and names the DOFs of any extra (mechanism) mode:
/// `Z' = Z − R₀ R₀ᵀ M Z` (the zero modes minus their rigid-body parts),
/// then the `found − expected` dominant directions of `Z'`. `top` DOFs are
/// listed per mechanism. An empty `rigid` means no rigid motion is
/// expected (every zero mode is a mechanism). `rigid_tol` is
/// [`ModalParams::rigid_tol`](crate::ModalParams::rigid_tol): a rigid
/// combination `q` is free when `|qᵀKq|` is at its rounding level.
pub fn rigid_body_check(
    K: &SparseMat,
    M: &SparseMat,
    result: &ModalResult,
    rigid: &[Vec<f64>],
    rigid_tol: f64,
    top: usize,
) -> RigidBodyCheck {
    let n = M.nrows();
    let par = par_for(n);
    let mut scratch = Vec::new();
    // M-orthonormal basis Q of span(rigid), dropping dependent vectors
    let mut q: Vec<f64> = Vec::new();
    let mut mq: Vec<f64> = Vec::new();
    let mut mv = vec![0.0; n];
    for r in rigid {
        let mut v = r.clone();
        dashpot_core::sparse::sym_matvec(M.as_ref(), &v, &mut mv);
        let nu0 = kernels::dot(&v, &mv).max(0.0).sqrt();
        for _ in 0..2 {
            for c in 0..q.len() / n {
                let h = kernels::dot(&mq[c * n..(c + 1) * n], &v);
                kernels::axpy(-h, &q[c * n..(c + 1) * n], &mut v);
            }
        }
        dashpot_core::sparse::sym_matvec(M.as_ref(), &v, &mut mv);
        let nu = kernels::dot(&v, &mv).max(0.0).sqrt();
        if nu > 1e-8 * nu0 && nu > 0.0 {
            q.extend(v.iter().map(|x| x / nu));
            mq.extend(mv.iter().map(|x| x / nu));
        }
    }
    let nq = q.len() / n;
    // rigid motions the supports leave free: μ ≈ 0 of QᵀKQ
    let mut r0: Vec<f64> = Vec::new();
    if nq > 0 {
        let mut kq = vec![0.0; n * nq];
        kernels::sym_matmat(K, &q, &mut kq, nq, &mut scratch);
        let mut a = Mat::<f64>::zeros(nq, nq);
        kernels::inner(view(&q, n, nq), view(&kq, n, nq), a.as_mut(), par);
        let (mu, u) = sym_eig(&a);
        // rounding level of the rigid combinations: rigid_tol·ε‖|K||q|‖ (q
        // M-unit), |K||Q| in the same pass over K for all of them
        let mut ak = vec![0.0; n * nq];
        kernels::abs_matmat(K, &q, &mut ak, nq, &mut scratch);
        let level = (0..nq)
            .map(|c| {
                let col = c * n..(c + 1) * n;
                kernels::zero_level(rigid_tol, &ak[col.clone()], &mq[col])
            })
            .fold(0.0, f64::max);
        let zero: Vec<usize> = (0..nq).filter(|&i| mu[i].abs() <= level).collect();
        if !zero.is_empty() {
            let s = Mat::from_fn(nq, zero.len(), |k, c| u[(k, zero[c])]);
            r0 = vec![0.0; n * zero.len()];
            kernels::combine(
                view(&q, n, nq),
                s.as_ref(),
                view_mut(&mut r0, n, zero.len()),
                par,
            );
        }
    }
    let expected = r0.len() / n;
    let zmodes: Vec<&Mode> = result.modes.iter().filter(|m| m.rigid_body).collect();
    let found = zmodes.len();
    let mut mechanisms = Vec::new();
    if found > expected {
        let nz = found;
        let mut z: Vec<f64> = zmodes
            .iter()
            .flat_map(|m| m.vector.iter().copied())
            .collect();
        let mut mz = vec![0.0; n * nz];
        if expected > 0 {
            kernels::sym_matmat(M, &z, &mut mz, nz, &mut scratch);
            let mut h = Mat::<f64>::zeros(expected, nz);
            kernels::inner(view(&r0, n, expected), view(&mz, n, nz), h.as_mut(), par);
            kernels::subtract(
                view(&r0, n, expected),
                h.as_ref(),
                view_mut(&mut z, n, nz),
                par,
            );
        }
        kernels::sym_matmat(M, &z, &mut mz, nz, &mut scratch);
        let mut g = Mat::<f64>::zeros(nz, nz);
        kernels::inner(view(&z, n, nz), view(&mz, n, nz), g.as_mut(), par);
        let eye = Mat::<f64>::identity(nz, nz);
        let (gv, u) = sym_gen_eig(&g, &eye).expect("identity is definite");
        // the dominant found − expected directions (eigenvalues ≈ 1)
        for c in (0..nz).rev().take(found - expected) {
            let mut shape = vec![0.0; n];
            for k in 0..nz {
                kernels::axpy(u[(k, c)], &z[k * n..(k + 1) * n], &mut shape);
            }
            let s = gv[c].max(f64::MIN_POSITIVE).sqrt();
            kernels::scale(1.0 / s, &mut shape);
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| shape[b].abs().total_cmp(&shape[a].abs()));
            let peak = shape[order[0]];
            let dofs = order
                .iter()
                .take(top)
                .filter(|&&i| shape[i] != 0.0)
                .map(|&i| (i, shape[i] / peak))
                .collect();
            mechanisms.push(Mechanism { dofs });
        }
    }
    RigidBodyCheck {
        expected,
        found,
        mechanisms,
    }
}
