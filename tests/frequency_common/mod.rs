//! Shared builders for the frequency tests: small sparse structures made
//! directly with dashpot-core, and dense references (test-only, small n).
#![allow(dead_code, non_snake_case)]
use dashpot_core::sparse::{self, Pattern, SparseMat};
use dashpot_core::{DofMap, SecondOrderSystem};
use faer::{c64, Mat};

/// Deterministic numbers in [0, 1).
pub struct Lcg(pub u64);
impl Lcg {
    pub fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// How the grid is damped.
#[derive(Clone, Copy, PartialEq)]
pub enum Damping {
    None,
    /// `D = α M + β K`.
    Rayleigh(f64, f64),
    /// Rayleigh plus discrete dashpots on a few springs (non-proportional).
    Discrete(f64, f64),
}

/// An `nx × ny` grid of point masses, two DOFs (x, y) each, joined by axial
/// and diagonal springs, with the left column grounded by springs
/// (`grounded = false`: free-floating, K singular). Consistent-like mass
/// coupling between horizontal neighbours keeps M non-diagonal.
pub fn grid(
    nx: usize,
    ny: usize,
    damping: Damping,
    grounded: bool,
    seed: u64,
) -> SecondOrderSystem {
    let mut rng = Lcg(seed);
    let node = |i: usize, j: usize| i * ny + j;
    let n = 2 * nx * ny;
    let mut springs: Vec<(usize, usize, f64, f64, f64)> = Vec::new(); // (a, b, k, cx, cy)
    for i in 0..nx {
        for j in 0..ny {
            let mut add = |a: usize, b: usize, dx: f64, dy: f64, rng: &mut Lcg| {
                let l = (dx * dx + dy * dy).sqrt();
                springs.push((a, b, 1000.0 * (0.5 + rng.next()), dx / l, dy / l));
            };
            if i + 1 < nx {
                add(node(i, j), node(i + 1, j), 1.0, 0.0, &mut rng);
            }
            if j + 1 < ny {
                add(node(i, j), node(i, j + 1), 0.0, 1.0, &mut rng);
            }
            if i + 1 < nx && j + 1 < ny {
                add(node(i, j), node(i + 1, j + 1), 1.0, 1.0, &mut rng);
                add(node(i + 1, j), node(i, j + 1), -1.0, 1.0, &mut rng);
            }
        }
    }
    let blocks: Vec<Vec<usize>> = springs
        .iter()
        .map(|&(a, b, ..)| vec![2 * a, 2 * a + 1, 2 * b, 2 * b + 1])
        .collect();
    let pattern = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
    let mut kt = Vec::new();
    for &(a, b, k, cx, cy) in &springs {
        let c = [cx, cy, -cx, -cy];
        let dofs = [2 * a, 2 * a + 1, 2 * b, 2 * b + 1];
        for p in 0..4 {
            for q in 0..4 {
                kt.push((dofs[p], dofs[q], k * c[p] * c[q]));
            }
        }
    }
    if grounded {
        for j in 0..ny {
            let a = node(0, j);
            kt.push((2 * a, 2 * a, 2000.0));
            kt.push((2 * a + 1, 2 * a + 1, 2000.0));
        }
    }
    let K = pattern.assemble(kt);
    let mut mt = Vec::new();
    for a in 0..nx * ny {
        let m = 1.0 + rng.next();
        mt.push((2 * a, 2 * a, m));
        mt.push((2 * a + 1, 2 * a + 1, m));
    }
    for &(a, b, _, cx, cy) in &springs {
        if cy == 0.0 && cx > 0.0 {
            // a small positive-definite coupling between horizontal neighbours
            for d in 0..2 {
                let (p, q) = (2 * a + d, 2 * b + d);
                mt.push((p, p, 0.05));
                mt.push((q, q, 0.05));
                mt.push((p, q, 0.05));
                mt.push((q, p, 0.05));
            }
        }
    }
    let M = pattern.assemble(mt);
    let D = match damping {
        Damping::None => pattern.zeros(),
        Damping::Rayleigh(a, b) => sparse::linear_combination(&[(a, &M), (b, &K)]),
        Damping::Discrete(a, b) => {
            let mut dt: Vec<(usize, usize, f64)> =
                sparse::entries(&sparse::linear_combination(&[(a, &M), (b, &K)])).collect();
            for (s, &(a, b, _, cx, cy)) in springs.iter().enumerate() {
                if s % 7 == 3 {
                    let c = [cx, cy, -cx, -cy];
                    let dofs = [2 * a, 2 * a + 1, 2 * b, 2 * b + 1];
                    let d = 5.0 * (0.5 + rng.next());
                    for p in 0..4 {
                        for q in 0..4 {
                            dt.push((dofs[p], dofs[q], d * c[p] * c[q]));
                        }
                    }
                }
            }
            pattern.assemble(dt)
        }
    };
    SecondOrderSystem::new(DofMap::scalar_chain(n), M, D, K)
}

/// All 2n eigenvalues of `λ²M + λD + K` from the dense companion form
/// `[[0, I], [−M⁻¹K, −M⁻¹D]]` (test-only; small n).
pub fn dense_qep_eigenvalues(sys: &SecondOrderSystem) -> Vec<c64> {
    let n = sys.n();
    let m = sparse::to_dense(&sys.M, 3000).unwrap();
    let k = sparse::to_dense(&sys.K, 3000).unwrap();
    let d = sparse::to_dense(&sys.D, 3000).unwrap();
    let lu = m.partial_piv_lu();
    use faer::linalg::solvers::Solve;
    let mk = lu.solve(&k);
    let md = lu.solve(&d);
    let mut a = Mat::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        a[(i, n + i)] = 1.0;
        for j in 0..n {
            a[(n + i, j)] = -mk[(i, j)];
            a[(n + i, n + j)] = -md[(i, j)];
        }
    }
    a.eigenvalues().unwrap()
}

/// Undamped frequencies ω (ascending) from the dense `K φ = ω² M φ`.
pub fn dense_undamped(sys: &SecondOrderSystem) -> Vec<f64> {
    let mut w: Vec<f64> = dense_qep_eigenvalues(&SecondOrderSystem::new(
        DofMap::scalar_chain(sys.n()),
        sys.M.clone(),
        Pattern::of(&sys.M).zeros(),
        sys.K.clone(),
    ))
    .into_iter()
    .filter(|l| l.im >= 0.0)
    .map(|l| l.norm())
    .collect();
    w.sort_by(f64::total_cmp);
    w
}

/// Roots of a polynomial (highest coefficient first): the eigenvalues of
/// its companion matrix (dense, independent of dashpot's solvers).
pub fn roots(c: &[f64]) -> Vec<c64> {
    let deg = c.len() - 1;
    let mut a = Mat::<f64>::zeros(deg, deg);
    for j in 0..deg {
        a[(0, j)] = -c[j + 1] / c[0];
    }
    for i in 1..deg {
        a[(i, i - 1)] = 1.0;
    }
    a.eigenvalues().unwrap()
}

/// `P(s) = s²M + sD + K` densely (complex).
pub fn dense_pencil(sys: &SecondOrderSystem, s: c64) -> Mat<c64> {
    let n = sys.n();
    let mut p = Mat::<c64>::zeros(n, n);
    for (a, coef) in [(&sys.M, s * s), (&sys.D, s), (&sys.K, c64::new(1.0, 0.0))] {
        for (i, j, v) in sparse::entries(a) {
            p[(i, j)] += coef * v;
        }
    }
    p
}

/// A sparse matrix from dense row-major values (tiny examples).
pub fn small(pattern: &Pattern, rows: &[&[f64]]) -> SparseMat {
    let mut t = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        for (j, v) in r.iter().enumerate() {
            if *v != 0.0 {
                t.push((i, j, *v));
            }
        }
    }
    pattern.assemble(t)
}

/// The free-floating grid (3 rigid-body modes, K singular) with `q`
/// virtual absorbers (paper Eq. 30–32): controller DOF `c` of mass `mc`
/// hangs on plant DOF `port` by a spring `kc` and has a dashpot `dc` to
/// (virtual) ground. `Kt = [[K + kc, −kc], [−kc, kc]]`, `Mt = diag(M, mc)`,
/// `Dt = diag(D, dc)`: the rigid motions stay in null(Kt) and `Dt` is not
/// proportional.
pub fn free_grid_with_absorbers(ports: &[usize]) -> SecondOrderSystem {
    let plant = grid(9, 5, Damping::Rayleigh(0.0, 2e-4), false, 21); // n = 90
    let (n, q) = (plant.n(), ports.len());
    let nt = n + q;
    let (kc, mc, dc) = (300.0, 0.4, 3.0);
    let mut entries: Vec<(usize, usize)> = Vec::new();
    let mut km: Vec<(usize, usize, f64)> = sparse::entries(&plant.K).collect();
    let mut mm: Vec<(usize, usize, f64)> = sparse::entries(&plant.M).collect();
    let mut dm: Vec<(usize, usize, f64)> = sparse::entries(&plant.D).collect();
    for (c, &port) in ports.iter().enumerate() {
        let x = n + c;
        km.extend([(port, port, kc), (port, x, -kc), (x, port, -kc), (x, x, kc)]);
        mm.push((x, x, mc));
        dm.push((x, x, dc));
    }
    for t in km.iter().chain(&mm).chain(&dm) {
        entries.push((t.0, t.1));
    }
    let pattern = Pattern::from_entries(nt, entries.into_iter());
    SecondOrderSystem::new(
        DofMap::scalar_chain(nt),
        pattern.assemble(mm),
        pattern.assemble(dm),
        pattern.assemble(km),
    )
}
