//! The forward and backward sweeps `x ← L⁻ᵀ D⁻¹ L⁻¹ x` of a supernodal
//! LDLᵀ factor on a row-major block `x` of `B ≤ 8` columns in pivot order,
//! on one thread or on the subtrees of a [`TreeSplit`] in parallel.
//!
//! Supernode `s` owns the pivots `[s₀, s₀ + w)` and a dense column-major
//! panel of `(w + r) × w` values: the diagonal block (`D` on its
//! diagonal, the unit lower `L` below it) over the `r` rows `R_s` below.
//! Forward: the triangle, then each row `i ∈ R_s` is updated once,
//! `x_i −= Σ_c l_{ic} x_{s₀+c}`, and the supernode's own rows are scaled
//! by `D⁻¹` (no later supernode updates them: `R_t` holds ancestors of
//! `t` only). Backward: each row of `R_s` is read once into `w`
//! accumulators, then the triangle.
use faer::sparse::linalg::cholesky::supernodal::SupernodalLdltRef;
use rayon::prelude::*;

use super::split::{TreeSplit, NOT_TOP};

/// The widest block the sweeps take in one pass (the widths with a
/// compiled kernel).
pub(crate) const MAX_WIDTH: usize = 8;

/// `x ← L⁻ᵀ D⁻¹ L⁻¹ x` for a row-major `x` of `b ≤ MAX_WIDTH` columns: on
/// the groups of `split` in parallel when given, else on this thread.
pub(crate) fn solve(
    l: SupernodalLdltRef<'_, usize, f64>,
    d: &[f64],
    x: &mut [f64],
    b: usize,
    split: Option<&TreeSplit>,
) {
    assert!((1..=MAX_WIDTH).contains(&b), "block width {b}");
    assert_eq!(x.len(), d.len() * b, "x must be n × b");
    let rows = Rows(x.as_mut_ptr());
    let ns = l.symbolic().n_supernodes();
    // SAFETY (every `run` below): `rows` points to the n × b values of `x`,
    // borrowed mutably for this whole call; each run touches the rows its
    // `Sweep` documents, and concurrent runs touch disjoint rows
    match split {
        None => unsafe {
            run(l, d, rows, b, Sweep::Forward(Nodes::All(ns), None));
            run(l, d, rows, b, Sweep::Backward(Nodes::All(ns)));
        },
        Some(t) => {
            let accs: Vec<Vec<f64>> = t
                .groups
                .par_iter()
                .map(|g| {
                    let mut acc = vec![0.0; t.top_pivots.len() * b];
                    let top = Some((&t.top_slot[..], &mut acc[..]));
                    unsafe { run(l, d, rows, b, Sweep::Forward(Nodes::List(g), top)) };
                    acc
                })
                .collect();
            for (k, &i) in t.top_pivots.iter().enumerate() {
                let xi = &mut x[i as usize * b..(i as usize + 1) * b];
                for acc in &accs {
                    for (v, a) in xi.iter_mut().zip(&acc[k * b..(k + 1) * b]) {
                        *v -= a;
                    }
                }
            }
            let rows = Rows(x.as_mut_ptr());
            unsafe {
                run(l, d, rows, b, Sweep::Forward(Nodes::List(&t.top), None));
                run(l, d, rows, b, Sweep::Backward(Nodes::List(&t.top)));
            }
            t.groups.par_iter().for_each(|g| unsafe {
                run(l, d, rows, b, Sweep::Backward(Nodes::List(g)));
            });
        }
    }
}

/// The rows of the row-major block `x`, shared by the threads of a split
/// solve (each writes only rows no other one touches).
#[derive(Clone, Copy)]
struct Rows(*mut f64);

// SAFETY: a `Rows` is only dereferenced inside `run`, whose callers
// guarantee that concurrent runs write disjoint rows and read no row
// another one writes
unsafe impl Send for Rows {}
unsafe impl Sync for Rows {}

impl Rows {
    /// # Safety
    /// Row `i` exists and no other thread writes it.
    #[inline(always)]
    unsafe fn get<const B: usize>(self, i: usize) -> [f64; B] {
        unsafe { *(self.0.add(i * B) as *const [f64; B]) }
    }

    /// # Safety
    /// Row `i` exists and no other thread reads or writes it.
    #[inline(always)]
    unsafe fn row_mut<'a, const B: usize>(self, i: usize) -> &'a mut [f64; B] {
        unsafe { &mut *(self.0.add(i * B) as *mut [f64; B]) }
    }
}

/// The supernodes one run visits: all of them, or a list in ascending
/// order (children before parents).
#[derive(Clone, Copy)]
enum Nodes<'a> {
    All(usize),
    List(&'a [u32]),
}

impl<'a> Nodes<'a> {
    /// The nodes in ascending order (`.rev()`: descending). An iterator,
    /// not a closure-taking method: a closure would be compiled without
    /// the AVX2 features of the kernel that calls it.
    #[inline(always)]
    fn iter(self) -> NodeIter<'a> {
        match self {
            Nodes::All(ns) => NodeIter::All(0..ns),
            Nodes::List(l) => NodeIter::List(l.iter()),
        }
    }
}

enum NodeIter<'a> {
    All(std::ops::Range<usize>),
    List(std::slice::Iter<'a, u32>),
}

impl Iterator for NodeIter<'_> {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        match self {
            NodeIter::All(r) => r.next(),
            NodeIter::List(l) => l.next().map(|&s| s as usize),
        }
    }
}

impl DoubleEndedIterator for NodeIter<'_> {
    #[inline(always)]
    fn next_back(&mut self) -> Option<usize> {
        match self {
            NodeIter::All(r) => r.next_back(),
            NodeIter::List(l) => l.next_back().map(|&s| s as usize),
        }
    }
}

/// One sweep over some supernodes.
enum Sweep<'a> {
    /// Forward and `D⁻¹` on the nodes' own rows. The updates of the rows
    /// below go into `x`, except, when the top's `(slot, acc)` is given,
    /// those of rows with a slot, which are added into `acc` (`b` values
    /// per slot) to be subtracted from `x` later.
    Forward(Nodes<'a>, Option<(&'a [u32], &'a mut [f64])>),
    /// Backward: reads the rows below each node, writes its own rows.
    Backward(Nodes<'a>),
}

/// One call of the sweep kernels: a sweep of `x` (`b` columns) with the
/// factor `l` and its pivots `d`.
struct Job<'a> {
    l: SupernodalLdltRef<'a, usize, f64>,
    d: &'a [f64],
    x: Rows,
    b: usize,
    sweep: Sweep<'a>,
}

/// Runs `sweep` with the kernel compiled for width `b` (and for AVX2/FMA
/// where the CPU has it).
///
/// # Safety
/// `x` points to `n × b` values; a forward run writes the own rows of its
/// nodes and the rows below them that have no slot; a backward run reads
/// the rows below its nodes and writes their own rows. No other thread
/// may touch those rows meanwhile.
unsafe fn run(l: SupernodalLdltRef<'_, usize, f64>, d: &[f64], x: Rows, b: usize, sweep: Sweep) {
    let job = Job { l, d, x, b, sweep };
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the CPU has the features; the rest is the caller's
        unsafe { run_avx(job) };
        return;
    }
    unsafe { run_any(job) };
}

/// [`run_any`] compiled for AVX2/FMA CPUs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_avx(job: Job<'_>) {
    unsafe { run_any(job) };
}

#[inline(always)]
unsafe fn run_any(job: Job<'_>) {
    let Job { l, d, x, b, sweep } = job;
    macro_rules! widths {
        ($($w:literal)*) => {
            match (b, sweep) {
                $(
                    ($w, Sweep::Forward(nodes, top)) => unsafe { forward::<$w>(l, d, x, nodes, top) },
                    ($w, Sweep::Backward(nodes)) => unsafe { backward::<$w>(l, x, nodes) },
                )*
                _ => unreachable!("the caller splits wider blocks"),
            }
        };
    }
    widths!(1 2 3 4 5 6 7 8)
}

/// The forward sweep and `D⁻¹` over `nodes` (see [`Sweep::Forward`]).
#[inline(always)]
unsafe fn forward<const B: usize>(
    l: SupernodalLdltRef<'_, usize, f64>,
    d: &[f64],
    x: Rows,
    nodes: Nodes<'_>,
    top: Option<(&[u32], &mut [f64])>,
) {
    let (vals, cpv) = (l.values(), l.symbolic().col_ptr_for_val());
    let (slot, acc): (&[u32], &mut [f64]) = match top {
        Some((s, a)) => (s, a),
        None => (&[], &mut []),
    };
    let split = !slot.is_empty();
    // the supernode's own rows of x, reused across supernodes
    let mut local: Vec<[f64; B]> = Vec::new();
    for s in nodes.iter() {
        let node = l.supernode(s);
        let (s0, rows, p) = (node.start(), node.pattern(), node.val());
        let (w, ld) = (p.ncols(), p.nrows());
        let v = &vals[cpv[s]..cpv[s + 1]];
        local.clear();
        // SAFETY: own rows of a node of this run
        for c in 0..w {
            local.push(unsafe { x.get::<B>(s0 + c) });
        }
        for c in 0..w {
            let xc = local[c];
            let col = &v[c * ld..c * ld + w];
            for (rr, xr) in local.iter_mut().enumerate().skip(c + 1) {
                let lv = col[rr];
                for q in 0..B {
                    xr[q] -= lv * xc[q];
                }
            }
        }
        for (k, &i) in rows.iter().enumerate() {
            let mut a = [0.0f64; B];
            for (c, xc) in local.iter().enumerate() {
                let lv = v[c * ld + w + k];
                for q in 0..B {
                    a[q] += lv * xc[q];
                }
            }
            let t = if split { slot[i] } else { NOT_TOP };
            if t == NOT_TOP {
                // SAFETY: a row below without a slot: the caller's
                let xi = unsafe { x.row_mut::<B>(i) };
                for q in 0..B {
                    xi[q] -= a[q];
                }
            } else {
                let ai = &mut acc[t as usize * B..(t as usize + 1) * B];
                for q in 0..B {
                    ai[q] += a[q];
                }
            }
        }
        for (c, xc) in local.iter().enumerate() {
            let inv = 1.0 / d[s0 + c];
            // SAFETY: own rows
            let xo = unsafe { x.row_mut::<B>(s0 + c) };
            for q in 0..B {
                xo[q] = xc[q] * inv;
            }
        }
    }
}

/// The backward sweep over `nodes`, parents before children.
#[inline(always)]
unsafe fn backward<const B: usize>(
    l: SupernodalLdltRef<'_, usize, f64>,
    x: Rows,
    nodes: Nodes<'_>,
) {
    let (vals, cpv) = (l.values(), l.symbolic().col_ptr_for_val());
    let mut local: Vec<[f64; B]> = Vec::new();
    for s in nodes.iter().rev() {
        let node = l.supernode(s);
        let (s0, rows, p) = (node.start(), node.pattern(), node.val());
        let (w, ld) = (p.ncols(), p.nrows());
        let v = &vals[cpv[s]..cpv[s + 1]];
        local.clear();
        local.resize(w, [0.0; B]);
        for (k, &i) in rows.iter().enumerate() {
            // SAFETY: a row below: read only, final (its node ran before)
            let xi: [f64; B] = unsafe { x.get::<B>(i) };
            for (c, a) in local.iter_mut().enumerate() {
                let lv = v[c * ld + w + k];
                for q in 0..B {
                    a[q] += lv * xi[q];
                }
            }
        }
        for c in (0..w).rev() {
            let col = &v[c * ld..c * ld + w];
            let mut a = local[c];
            for (rr, &lv) in col.iter().enumerate().skip(c + 1) {
                // SAFETY: own rows
                let xr = unsafe { x.get::<B>(s0 + rr) };
                for q in 0..B {
                    a[q] += lv * xr[q];
                }
            }
            // SAFETY: own rows
            let xc = unsafe { x.row_mut::<B>(s0 + c) };
            for q in 0..B {
                xc[q] -= a[q];
            }
        }
    }
}
