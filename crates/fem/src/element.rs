//! Element matrices in global coordinates.
//!
//! DOF order inside an element is node-major: for a frame
//! `[u1 v1 w1 θx1 θy1 θz1 u2 v2 w2 θx2 θy2 θz2]`, for a truss bar
//! `[u1 v1 w1 u2 v2 w2]`, all in **global** axes.
//!
//! ```
//! use dashpot_fem::element::{truss_stiffness, Frame};
//! // a 2 m bar along x, EA = 10: axial stiffness EA/L = 5
//! let k = truss_stiffness([0.0; 3], [2.0, 0.0, 0.0], 10.0);
//! assert!((k[(0, 0)] - 5.0).abs() < 1e-12 && (k[(0, 3)] + 5.0).abs() < 1e-12);
//! # let _ = Frame::local_axes;
//! ```
use nalgebra::{Matrix3, SMatrix, Vector3};

/// 12×12 frame matrix.
pub type Mat12 = SMatrix<f64, 12, 12>;
/// 6×6 truss matrix.
pub type Mat6 = SMatrix<f64, 6, 6>;

/// Length of the segment `a → b`.
/// (scaled: no overflow of the squares for long elements, no underflow for
/// short ones).
pub fn length(a: [f64; 3], b: [f64; 3]) -> f64 {
    crate::mesh::scaled_norm(std::array::from_fn(|c| b[c] - a[c]))
}

/// Truss bar stiffness in global axes,
/// `K = (EA/L) [n nᵀ, −n nᵀ; −n nᵀ, n nᵀ]`, `n = (b − a)/L`.
pub fn truss_stiffness(a: [f64; 3], b: [f64; 3], ea: f64) -> Mat6 {
    let d = Vector3::from(b) - Vector3::from(a);
    let l = d.norm();
    let n = d / l;
    let nn = n * n.transpose() * (ea / l);
    let mut k = Mat6::zeros();
    k.fixed_view_mut::<3, 3>(0, 0).copy_from(&nn);
    k.fixed_view_mut::<3, 3>(3, 3).copy_from(&nn);
    k.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-nn));
    k.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-nn));
    k
}

/// Truss bar mass in global axes for a bar of mass `m = (ρA + μ) L`.
/// Consistent: `(m/6) [2 I, I; I, 2 I]` (linear interpolation of all three
/// translations, invariant under rotation); lumped: `(m/2) I₆`.
pub fn truss_mass(m: f64, lumped: bool) -> Mat6 {
    let mut out = Mat6::zeros();
    for i in 0..3 {
        if lumped {
            out[(i, i)] = m / 2.0;
            out[(i + 3, i + 3)] = m / 2.0;
        } else {
            out[(i, i)] = m / 3.0;
            out[(i + 3, i + 3)] = m / 3.0;
            out[(i, i + 3)] = m / 6.0;
            out[(i + 3, i)] = m / 6.0;
        }
    }
    out
}

/// A 3D Euler–Bernoulli frame element (shear deformation neglected).
///
/// Local axes: `e1 = (b − a)/L`; `e2` = the orientation vector `v` with its
/// `e1` component removed, normalised (local y); `e3 = e1 × e2` (local z).
/// `Iy` is the second moment about local y (bending in the local x–z
/// plane, DOFs `w, θy`), `Iz` about local z (bending in x–y, DOFs `v, θz`).
#[derive(Copy, Clone, Debug)]
pub struct Frame {
    pub a: [f64; 3],
    pub b: [f64; 3],
    pub orientation: [f64; 3],
    /// Young's modulus E.
    pub e: f64,
    /// Shear modulus G.
    pub g: f64,
    pub area: f64,
    pub iy: f64,
    pub iz: f64,
    /// Torsion constant J.
    pub j: f64,
    /// Density ρ.
    pub density: f64,
    /// Non-structural mass per length μ (translational only).
    pub mass_per_length: f64,
}

impl Frame {
    /// `(L, R)` with `R` the rotation whose rows are `e1, e2, e3`
    /// (local = R · global), or `None` when `v ∥ e1` (or `L = 0`).
    pub fn local_axes(&self) -> Option<(f64, Matrix3<f64>)> {
        let d = Vector3::from(self.b) - Vector3::from(self.a);
        let l = length(self.a, self.b);
        if l == 0.0 || !l.is_finite() {
            return None;
        }
        let e1 = d / l;
        let vn = crate::mesh::scaled_norm(self.orientation);
        if vn == 0.0 || !vn.is_finite() {
            return None;
        }
        // unit n1: the parallel test is then independent of both scales
        let v = Vector3::from(self.orientation) / vn;
        let perp = v - e1 * e1.dot(&v);
        if perp.norm() <= 1e-9 {
            return None;
        }
        let e2 = perp.normalize();
        let e3 = e1.cross(&e2);
        let r = Matrix3::from_rows(&[e1.transpose(), e2.transpose(), e3.transpose()]);
        Some((l, r))
    }

    /// Local stiffness (DOFs `u v w θx θy θz` per node, local axes):
    /// axial `EA/L`, torsion `GJ/L`, and the cubic-Hermite bending blocks
    /// `EI/L³ [12, 6L, −12, 6L; 6L, 4L², −6L, 2L²; …]` in both planes (the
    /// `w, θy` plane with the sign of the coupling flipped, `θy = −w'`).
    pub fn local_stiffness(&self, l: f64) -> Mat12 {
        let mut k = Mat12::zeros();
        let ea = self.e * self.area / l;
        let gj = self.g * self.j / l;
        let put2 = |k: &mut Mat12, i: usize, j: usize, c: f64| {
            k[(i, i)] += c;
            k[(j, j)] += c;
            k[(i, j)] -= c;
            k[(j, i)] -= c;
        };
        put2(&mut k, 0, 6, ea);
        put2(&mut k, 3, 9, gj);
        // bending in x–y: v (1, 7), θz (5, 11), EIz
        let ei = self.e * self.iz;
        hermite(&mut k, [1, 5, 7, 11], l, ei, 1.0);
        // bending in x–z: w (2, 8), θy (4, 10), EIy, sign flip
        let ei = self.e * self.iy;
        hermite(&mut k, [2, 4, 8, 10], l, ei, -1.0);
        k
    }

    /// Local consistent mass: axial `(m/6)[2 1; 1 2]`, torsional
    /// `(ρ Ip L/6)[2 1; 1 2]` with the polar moment `Ip = Iy + Iz`, and the
    /// Hermite bending blocks `(m/420)[156, 22L, 54, −13L; …]`, with
    /// `m = (ρA + μ) L`.
    pub fn local_consistent_mass(&self, l: f64) -> Mat12 {
        let mut mm = Mat12::zeros();
        let m = (self.density * self.area + self.mass_per_length) * l;
        let ip = self.density * (self.iy + self.iz) * l;
        for (i, j, c) in [(0, 6, m), (3, 9, ip)] {
            mm[(i, i)] += c / 3.0;
            mm[(j, j)] += c / 3.0;
            mm[(i, j)] += c / 6.0;
            mm[(j, i)] += c / 6.0;
        }
        for (idx, s) in [([1usize, 5, 7, 11], 1.0), ([2, 4, 8, 10], -1.0)] {
            let c = m / 420.0;
            let b = [
                [156.0, 22.0 * l * s, 54.0, -13.0 * l * s],
                [22.0 * l * s, 4.0 * l * l, 13.0 * l * s, -3.0 * l * l],
                [54.0, 13.0 * l * s, 156.0, -22.0 * l * s],
                [-13.0 * l * s, -3.0 * l * l, -22.0 * l * s, 4.0 * l * l],
            ];
            for p in 0..4 {
                for q in 0..4 {
                    mm[(idx[p], idx[q])] += c * b[p][q];
                }
            }
        }
        mm
    }

    /// Global stiffness `K = Tᵀ k T`, `T = diag(R, R, R, R)`.
    pub fn stiffness(&self) -> Option<Mat12> {
        let (l, r) = self.local_axes()?;
        Some(rotate(&self.local_stiffness(l), &r))
    }

    /// Global mass. Consistent: `Tᵀ m T`. Lumped: `m/2` on each node's
    /// three translations, zero rotational inertia (a singular M).
    pub fn mass(&self, lumped: bool) -> Option<Mat12> {
        let (l, r) = self.local_axes()?;
        if lumped {
            let m = (self.density * self.area + self.mass_per_length) * l;
            let mut out = Mat12::zeros();
            for i in [0, 1, 2, 6, 7, 8] {
                out[(i, i)] = m / 2.0;
            }
            Some(out)
        } else {
            Some(rotate(&self.local_consistent_mass(l), &r))
        }
    }
}

/// Adds `s`-signed Hermite bending block `EI/L³ [12, 6L, −12, 6L; …]` on
/// DOFs `[v1, θ1, v2, θ2]`.
fn hermite(k: &mut Mat12, idx: [usize; 4], l: f64, ei: f64, s: f64) {
    let c = ei / (l * l * l);
    let b = [
        [12.0, 6.0 * l * s, -12.0, 6.0 * l * s],
        [6.0 * l * s, 4.0 * l * l, -6.0 * l * s, 2.0 * l * l],
        [-12.0, -6.0 * l * s, 12.0, -6.0 * l * s],
        [6.0 * l * s, 2.0 * l * l, -6.0 * l * s, 4.0 * l * l],
    ];
    for p in 0..4 {
        for q in 0..4 {
            k[(idx[p], idx[q])] += c * b[p][q];
        }
    }
}

/// `Tᵀ A T` for `T = diag(R, R, R, R)`, block by 3×3 block:
/// `(Tᵀ A T)_{IJ} = Rᵀ A_{IJ} R`.
fn rotate(a: &Mat12, r: &Matrix3<f64>) -> Mat12 {
    let mut out = Mat12::zeros();
    let rt = r.transpose();
    for bi in 0..4 {
        for bj in 0..4 {
            let blk = a.fixed_view::<3, 3>(3 * bi, 3 * bj);
            if blk.iter().all(|v| *v == 0.0) {
                continue;
            }
            let g = rt * blk * r;
            out.fixed_view_mut::<3, 3>(3 * bi, 3 * bj).copy_from(&g);
        }
    }
    out
}
