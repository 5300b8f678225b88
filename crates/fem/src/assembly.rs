//! Parallel, pattern-first assembly of a [`Mesh`] into a
//! [`SecondOrderSystem`] `M x'' + D x' + K x = 0` (B, H empty: sensors and
//! actuators are the control crate's job).
//!
//! 1. **Numbering** ([`DofNumbering`]): node-major. A node's active
//!    directions are the union of what touches it — truss bars (ux, uy, uz),
//!    frames (all six), springs/dashpots (their direction) — minus its
//!    supported directions, which are *removed* from the numbering, not
//!    penalised.
//! 2. **Pattern**, built once from the node graph: the column of a DOF of
//!    node `a` holds every DOF of every node sharing an element or a
//!    discrete with `a` (including `a`). Rows come out sorted because the
//!    numbering is node-major.
//! 3. **Values**: element matrices are computed in parallel (rayon), then
//!    scattered in parallel *by node* (each node owns the contiguous value
//!    range of its columns, so there are no write conflicts) into K and M;
//!    point masses, springs and dashpots are added; then
//!    `D = α M + β K + Σ dashpots` on the same pattern.
//!
//! ```
//! use dashpot_fem::{assembly::assemble, spec::parse_spec};
//! let mesh = parse_spec("[chain]\nmasses = [2.0]\n[[chain.link]]\na = 1\nk = 8.0\n", "sdof.toml").unwrap();
//! let sys = assemble(&mesh).unwrap();
//! assert_eq!(sys.n(), 1);
//! // ω² = k/m = 4
//! let (k, m) = (sys.K.val()[0], sys.M.val()[0]);
//! assert!((k / m - 4.0).abs() < 1e-14);
//! ```
use dashpot_core::sparse::Pattern;
use dashpot_core::{Direction, Dof, DofMap, SecondOrderSystem};
use faer::sparse::SymbolicSparseColMat;
use rayon::prelude::*;

use crate::element::{self, Frame};
use crate::error::{FemError, Result};
use crate::mesh::{ElementKind, MassFormulation, Mesh, Section};

/// Node-major DOF numbering of a mesh.
#[derive(Clone, Debug)]
pub struct DofNumbering {
    /// Global index of each node's first active DOF.
    pub first: Vec<usize>,
    /// Bit `c` set ⇔ direction component `c` (0..6) is an active DOF.
    pub mask: Vec<u8>,
    /// Total number of DOFs.
    pub n: usize,
}

impl DofNumbering {
    /// Number of active DOFs of node `i`.
    #[inline]
    pub fn count(&self, i: usize) -> usize {
        self.mask[i].count_ones() as usize
    }

    /// Global index of direction `c` (0..6) of node `i`, if active.
    #[inline]
    pub fn index(&self, i: usize, c: usize) -> Option<usize> {
        let m = self.mask[i];
        if m & (1 << c) == 0 {
            return None;
        }
        Some(self.first[i] + (m & ((1u8 << c) - 1)).count_ones() as usize)
    }

    /// Numbers the DOFs of `mesh` (validating node references).
    pub fn of(mesh: &Mesh) -> Result<DofNumbering> {
        check_references(mesh)?;
        let mut mask = acting_directions(mesh);
        for s in &mesh.supports {
            for dir in &s.dirs {
                mask[s.node] &= !(1u8 << dir.component());
            }
        }
        let mut first = Vec::with_capacity(mesh.nodes.len());
        let mut n = 0usize;
        for m in &mask {
            first.push(n);
            n += m.count_ones() as usize;
        }
        Ok(DofNumbering { first, mask, n })
    }

    /// The [`DofMap`] (`Dof::Node { node: user id, dir }` in index order).
    pub fn dof_map(&self, mesh: &Mesh) -> DofMap {
        let mut dofs = Vec::with_capacity(self.n);
        for (i, node) in mesh.nodes.iter().enumerate() {
            for c in 0..6 {
                if self.mask[i] & (1 << c) != 0 {
                    dofs.push(Dof::Node {
                        node: node.id,
                        dir: Direction::from_component(c).expect("component < 6"),
                    });
                }
            }
        }
        DofMap::from_dofs(dofs)
    }
}

/// Per node, bit `c` set ⇔ an element, spring or dashpot acts on direction
/// component `c` (0..6): the node's DOFs before its supports remove some.
/// A support on any other direction removes nothing. The node indices of
/// `mesh` must be valid (as [`DofNumbering::of`] checks).
pub fn acting_directions(mesh: &Mesh) -> Vec<u8> {
    let mut mask = vec![0u8; mesh.nodes.len()];
    for e in &mesh.elements {
        let m = match e.kind {
            ElementKind::Truss3d2 => 0b000111,
            ElementKind::Frame3d2 => 0b111111,
        };
        mask[e.nodes[0]] |= m;
        mask[e.nodes[1]] |= m;
    }
    for d in &mesh.discretes {
        let bit = 1u8 << d.dir.component();
        mask[d.a] |= bit;
        if let Some(b) = d.b {
            mask[b] |= bit;
        }
    }
    mask
}

/// Checks that every node index in elements, point masses, discretes and
/// supports exists.
fn check_references(mesh: &Mesh) -> Result<()> {
    let count = mesh.nodes.len();
    for e in &mesh.elements {
        for &node in &e.nodes {
            if node >= count {
                return Err(FemError::UndefinedNode {
                    element: e.id,
                    node,
                    count,
                });
            }
        }
    }
    let item = |what: String, node: usize| -> Result<()> {
        if node >= count {
            Err(FemError::UndefinedItemNode { what, node, count })
        } else {
            Ok(())
        }
    };
    for (k, p) in mesh.point_masses.iter().enumerate() {
        item(format!("point mass #{}", k + 1), p.node)?;
    }
    for (k, d) in mesh.discretes.iter().enumerate() {
        item(format!("spring/dashpot #{}", k + 1), d.a)?;
        if let Some(b) = d.b {
            item(format!("spring/dashpot #{}", k + 1), b)?;
        }
    }
    for (k, s) in mesh.supports.iter().enumerate() {
        item(format!("support #{}", k + 1), s.node)?;
    }
    Ok(())
}

/// Validated element data.
enum ElemData {
    Truss {
        a: [f64; 3],
        b: [f64; 3],
        ea: f64,
        m: f64,
    },
    Frame(Frame),
}
impl ElemData {
    /// Element matrix dimension.
    fn dim(&self) -> usize {
        match self {
            ElemData::Truss { .. } => 6,
            ElemData::Frame(_) => 12,
        }
    }
}

fn positive(element: u64, what: &'static str, value: f64) -> Result<()> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(FemError::BadProperty {
            element,
            what,
            value,
            rule: "positive and finite",
        })
    }
}

fn nonnegative(element: u64, what: &'static str, value: f64) -> Result<()> {
    if value >= 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(FemError::BadProperty {
            element,
            what,
            value,
            rule: "non-negative and finite",
        })
    }
}

/// Validates one element (nodes, section kind, material, properties,
/// length, orientation) and returns what the matrices need.
fn element_data(mesh: &Mesh, k: usize) -> Result<ElemData> {
    let e = &mesh.elements[k];
    let (na, nb) = (&mesh.nodes[e.nodes[0]], &mesh.nodes[e.nodes[1]]);
    let sec = mesh
        .sections
        .get(e.section)
        .ok_or_else(|| FemError::MissingSection {
            element: e.id,
            reason: format!("section {} is undefined", e.section),
        })?;
    let mat_idx = sec.material();
    let mat = mesh
        .materials
        .get(mat_idx)
        .ok_or(FemError::MissingMaterial {
            element: e.id,
            section: e.section,
            material: mat_idx,
        })?;
    positive(e.id, "Young's modulus E", mat.youngs_modulus)?;
    if mat.youngs_modulus > crate::MAX_MODULUS {
        return Err(FemError::BadProperty {
            element: e.id,
            what: "Young's modulus E",
            value: mat.youngs_modulus,
            rule: "at most 1e30 Pa",
        });
    }
    nonnegative(e.id, "density", mat.density)?;
    let l = element::length(na.x, nb.x);
    let scale =
        na.x.iter()
            .chain(nb.x.iter())
            .fold(1.0f64, |m, v| m.max(v.abs()));
    if l.is_nan() || l <= 1e-12 * scale {
        return Err(FemError::ZeroLength {
            element: e.id,
            a: na.id,
            b: nb.id,
            length: l,
            scale,
        });
    }
    if l.is_nan() || l > crate::MAX_ELEMENT_LENGTH {
        return Err(FemError::TooLong {
            element: e.id,
            length: l,
            max: crate::MAX_ELEMENT_LENGTH,
        });
    }
    match (e.kind, sec) {
        (
            ElementKind::Truss3d2,
            Section::Truss {
                area,
                mass_per_length,
                ..
            },
        ) => {
            positive(e.id, "area A", *area)?;
            nonnegative(e.id, "mass per length", *mass_per_length)?;
            Ok(ElemData::Truss {
                a: na.x,
                b: nb.x,
                ea: mat.youngs_modulus * area,
                m: (mat.density * area + mass_per_length) * l,
            })
        }
        (
            ElementKind::Frame3d2,
            Section::Beam {
                area,
                iy,
                iz,
                j,
                orientation,
                mass_per_length,
                ..
            },
        ) => {
            positive(e.id, "area A", *area)?;
            positive(e.id, "Iy", *iy)?;
            positive(e.id, "Iz", *iz)?;
            positive(e.id, "torsion constant J", *j)?;
            nonnegative(e.id, "mass per length", *mass_per_length)?;
            let g = mat.shear_modulus();
            positive(e.id, "shear modulus G", g)?;
            let f = Frame {
                a: na.x,
                b: nb.x,
                orientation: *orientation,
                e: mat.youngs_modulus,
                g,
                area: *area,
                iy: *iy,
                iz: *iz,
                j: *j,
                density: mat.density,
                mass_per_length: *mass_per_length,
            };
            if f.local_axes().is_none() {
                return Err(FemError::OrientationParallel {
                    element: e.id,
                    orientation: *orientation,
                });
            }
            Ok(ElemData::Frame(f))
        }
        (ElementKind::Truss3d2, Section::Beam { .. }) => Err(FemError::MissingSection {
            element: e.id,
            reason: format!("truss element has beam section {}", e.section),
        }),
        (ElementKind::Frame3d2, Section::Truss { .. }) => Err(FemError::MissingSection {
            element: e.id,
            reason: format!("frame element has truss section {}", e.section),
        }),
    }
}

/// The sparsity structure of an assembled mesh: node graph in CSR form and
/// the DOF pattern built from it.
struct Structure {
    /// Neighbours of node `a` (sorted, including `a` when it has DOFs):
    /// `adj_idx[adj_ptr[a]..adj_ptr[a+1]]`.
    adj_ptr: Vec<usize>,
    adj_idx: Vec<usize>,
    /// Offset of that neighbour's DOFs within each column of node `a`.
    adj_off: Vec<usize>,
    pattern: Pattern,
}

impl Structure {
    /// Position in the value array of (row = component `cb` of node `b`,
    /// column = component `ca` of node `a`); both must be active and
    /// adjacent.
    #[inline]
    fn position(
        &self,
        num: &DofNumbering,
        a: usize,
        ca: usize,
        b: usize,
        cb: usize,
    ) -> Option<usize> {
        let col = num.index(a, ca)?;
        let row_local = num.index(b, cb)? - num.first[b];
        let nbrs = &self.adj_idx[self.adj_ptr[a]..self.adj_ptr[a + 1]];
        let k = nbrs.binary_search(&b).ok()?;
        let cp = self.pattern.symbolic().col_ptr();
        Some(cp[col] + self.adj_off[self.adj_ptr[a] + k] + row_local)
    }
}

fn build_structure(mesh: &Mesh, num: &DofNumbering) -> Structure {
    let nn = mesh.nodes.len();
    // node graph (both directions), self included
    let mut deg = vec![1usize; nn];
    let edges = || {
        mesh.elements
            .iter()
            .map(|e| (e.nodes[0], e.nodes[1]))
            .chain(mesh.discretes.iter().filter_map(|d| d.b.map(|b| (d.a, b))))
    };
    for (a, b) in edges() {
        deg[a] += 1;
        deg[b] += 1;
    }
    let mut adj_ptr = Vec::with_capacity(nn + 1);
    adj_ptr.push(0);
    for d in &deg {
        adj_ptr.push(adj_ptr.last().unwrap() + d);
    }
    let mut adj_idx = vec![0usize; *adj_ptr.last().unwrap()];
    let mut fill = adj_ptr[..nn].to_vec();
    for a in 0..nn {
        adj_idx[fill[a]] = a;
        fill[a] += 1;
    }
    for (a, b) in edges() {
        adj_idx[fill[a]] = b;
        fill[a] += 1;
        adj_idx[fill[b]] = a;
        fill[b] += 1;
    }
    // sort + dedup each list in parallel, then compact
    let mut lists: Vec<Vec<usize>> = (0..nn)
        .into_par_iter()
        .map(|a| {
            let mut v: Vec<usize> = adj_idx[adj_ptr[a]..adj_ptr[a + 1]]
                .iter()
                .copied()
                .filter(|&b| num.mask[b] != 0)
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        })
        .collect();
    let mut adj_ptr = Vec::with_capacity(nn + 1);
    adj_ptr.push(0);
    let mut adj_idx = Vec::with_capacity(lists.iter().map(Vec::len).sum());
    let mut adj_off = Vec::with_capacity(adj_idx.capacity());
    for l in lists.iter_mut() {
        let mut off = 0;
        for &b in l.iter() {
            adj_idx.push(b);
            adj_off.push(off);
            off += num.count(b);
        }
        adj_ptr.push(adj_idx.len());
    }
    drop(lists);
    // column pointers: every DOF column of node a has the same rows
    let mut col_ptr = Vec::with_capacity(num.n + 1);
    col_ptr.push(0usize);
    let mut rows_of_node = vec![0usize; nn];
    for a in 0..nn {
        let ca = num.count(a);
        if ca == 0 {
            continue;
        }
        let len: usize = adj_idx[adj_ptr[a]..adj_ptr[a + 1]]
            .iter()
            .map(|&b| num.count(b))
            .sum();
        rows_of_node[a] = len;
        for _ in 0..ca {
            col_ptr.push(col_ptr.last().unwrap() + len);
        }
    }
    let nnz = *col_ptr.last().unwrap();
    let mut row_idx = vec![0usize; nnz];
    // fill in parallel: split the row array into per-node blocks
    let mut blocks: Vec<(usize, &mut [usize])> = Vec::with_capacity(nn);
    let mut rest: &mut [usize] = &mut row_idx;
    for a in 0..nn {
        let size = num.count(a) * rows_of_node[a];
        let (head, tail) = rest.split_at_mut(size);
        blocks.push((a, head));
        rest = tail;
    }
    blocks.into_par_iter().for_each(|(a, block)| {
        let len = rows_of_node[a];
        if len == 0 {
            return;
        }
        let mut k = 0;
        for &b in &adj_idx[adj_ptr[a]..adj_ptr[a + 1]] {
            for r in num.first[b]..num.first[b] + num.count(b) {
                block[k] = r;
                k += 1;
            }
        }
        let (first, others) = block.split_at_mut(len);
        for chunk in others.chunks_mut(len) {
            chunk.copy_from_slice(first);
        }
    });
    let symbolic = SymbolicSparseColMat::new_checked(num.n, num.n, col_ptr, None, row_idx);
    Structure {
        adj_ptr,
        adj_idx,
        adj_off,
        pattern: Pattern::from_symbolic(symbolic),
    }
}

/// Assembles `M`, `D`, `K` of `mesh` on one shared pattern (see the module
/// docs for the three steps). `D = α M + β K + Σ dashpots`. Errors name the
/// element id or node id at fault.
pub fn assemble(mesh: &Mesh) -> Result<SecondOrderSystem> {
    let t0 = std::time::Instant::now();
    let num = DofNumbering::of(mesh)?;
    if num.n == 0 {
        return Err(FemError::NoDofs);
    }
    for p in &mesh.point_masses {
        if num.mask[p.node] == 0 {
            return Err(FemError::MassOnInactiveNode {
                node: mesh.nodes[p.node].id,
            });
        }
        let what = || format!("point mass on node {}", mesh.nodes[p.node].id);
        if !(p.mass >= 0.0 && p.mass.is_finite()) {
            return Err(FemError::BadItem {
                what: what(),
                message: format!("mass {} must be non-negative and finite", p.mass),
            });
        }
        if let Some(j) = p.inertia {
            if j.iter().any(|v| !(*v >= 0.0 && v.is_finite())) {
                return Err(FemError::BadItem {
                    what: what(),
                    message: format!("rotary inertia {j:?} must be non-negative and finite"),
                });
            }
        }
    }
    for (k, d) in mesh.discretes.iter().enumerate() {
        let what = || format!("spring/dashpot #{} on node {}", k + 1, mesh.nodes[d.a].id);
        if d.b == Some(d.a) {
            return Err(FemError::BadItem {
                what: what(),
                message: "both ends are the same node".into(),
            });
        }
        if !(d.stiffness >= 0.0
            && d.stiffness.is_finite()
            && d.damping >= 0.0
            && d.damping.is_finite())
        {
            return Err(FemError::BadItem {
                what: what(),
                message: format!(
                    "stiffness {} and damping {} must be non-negative and finite",
                    d.stiffness, d.damping
                ),
            });
        }
    }
    let data: Vec<ElemData> = match (0..mesh.elements.len())
        .into_par_iter()
        .map(|k| element_data(mesh, k))
        .collect::<Result<_>>()
    {
        Ok(data) => data,
        // the parallel collect stops at whichever error a thread met
        // first; report the first bad element in input order instead, the
        // same one on every run
        Err(_) => {
            let first = (0..mesh.elements.len()).find_map(|k| element_data(mesh, k).err());
            return Err(first.expect("a failing element fails again"));
        }
    };
    let t_check = t0.elapsed();

    let st = build_structure(mesh, &num);
    let t_pattern = t0.elapsed();

    // element matrices in parallel into one flat array: element k's
    // stiffness then mass (column-major, dim = 6 truss / 12 frame) at
    // offset[k]
    let lumped = mesh.mass == MassFormulation::Lumped;
    let mut offset = Vec::with_capacity(data.len() + 1);
    offset.push(0usize);
    for d in &data {
        let dim = d.dim();
        offset.push(offset.last().unwrap() + 2 * dim * dim);
    }
    let mut store = vec![0.0f64; *offset.last().unwrap()];
    {
        let mut slices: Vec<&mut [f64]> = Vec::with_capacity(data.len());
        let mut rest: &mut [f64] = &mut store;
        for k in 0..data.len() {
            let (head, tail) = rest.split_at_mut(offset[k + 1] - offset[k]);
            slices.push(head);
            rest = tail;
        }
        slices
            .into_par_iter()
            .zip(data.par_iter())
            .with_min_len(64)
            .for_each(|(out, d)| match d {
                ElemData::Truss { a, b, ea, m } => {
                    let (k, mm) = out.split_at_mut(36);
                    k.copy_from_slice(element::truss_stiffness(*a, *b, *ea).as_slice());
                    mm.copy_from_slice(element::truss_mass(*m, lumped).as_slice());
                }
                ElemData::Frame(f) => {
                    let (k, mm) = out.split_at_mut(144);
                    k.copy_from_slice(f.stiffness().expect("validated").as_slice());
                    mm.copy_from_slice(f.mass(lumped).expect("validated").as_slice());
                }
            });
    }
    drop(data);
    let t_elements = t0.elapsed();

    // incidence: node -> (element, slot)
    let nn = mesh.nodes.len();
    let mut inc_ptr = vec![0usize; nn + 1];
    for e in &mesh.elements {
        inc_ptr[e.nodes[0] + 1] += 1;
        inc_ptr[e.nodes[1] + 1] += 1;
    }
    for a in 0..nn {
        inc_ptr[a + 1] += inc_ptr[a];
    }
    let mut inc = vec![(0u32, 0u8); inc_ptr[nn]];
    let mut fill = inc_ptr[..nn].to_vec();
    for (k, e) in mesh.elements.iter().enumerate() {
        for s in 0..2 {
            let a = e.nodes[s];
            inc[fill[a]] = (k as u32, s as u8);
            fill[a] += 1;
        }
    }

    let nnz = st.pattern.nnz();
    let col_ptr = st.pattern.symbolic().col_ptr();
    let mut kv = vec![0.0; nnz];
    let mut mv = vec![0.0; nnz];
    {
        // per-node value blocks (each node owns its columns' values)
        let mut kb: Vec<(usize, &mut [f64], &mut [f64])> = Vec::with_capacity(nn);
        let (mut kr, mut mr): (&mut [f64], &mut [f64]) = (&mut kv, &mut mv);
        for a in 0..nn {
            let c = num.count(a);
            let size = if c == 0 {
                0
            } else {
                col_ptr[num.first[a] + c] - col_ptr[num.first[a]]
            };
            let (kh, kt) = kr.split_at_mut(size);
            let (mh, mt) = mr.split_at_mut(size);
            kb.push((a, kh, mh));
            kr = kt;
            mr = mt;
        }
        kb.into_par_iter()
            .with_min_len(256)
            .for_each(|(a, kblk, mblk)| {
                let ca_n = num.count(a);
                if ca_n == 0 {
                    return;
                }
                let base = col_ptr[num.first[a]];
                let len = (col_ptr[num.first[a] + ca_n] - base) / ca_n;
                let nbrs = &st.adj_idx[st.adj_ptr[a]..st.adj_ptr[a + 1]];
                let offs = &st.adj_off[st.adj_ptr[a]..st.adj_ptr[a + 1]];
                for &(ke, s) in &inc[inc_ptr[a]..inc_ptr[a + 1]] {
                    let e = &mesh.elements[ke as usize];
                    let s = s as usize;
                    // column-major element matrices: entry (i, j) at i + j * dim
                    let ke = ke as usize;
                    let size = offset[ke + 1] - offset[ke];
                    let (ncomp, dim) = if size == 2 * 36 { (3, 6) } else { (6, 12) };
                    let (kel, mel) = store[offset[ke]..offset[ke + 1]].split_at(size / 2);
                    for ca in 0..ncomp {
                        let Some(col) = num.index(a, ca) else {
                            continue;
                        };
                        let col_local = col - num.first[a];
                        for t in 0..2 {
                            let b = e.nodes[t];
                            if num.mask[b] == 0 {
                                continue;
                            }
                            let kk = nbrs.binary_search(&b).expect("neighbour in graph");
                            let start = col_local * len + offs[kk];
                            for cb in 0..ncomp {
                                let Some(row) = num.index(b, cb) else {
                                    continue;
                                };
                                let p = start + row - num.first[b];
                                // element row = (t, cb), column = (s, ca)
                                let q = (t * ncomp + cb) + (s * ncomp + ca) * dim;
                                kblk[p] += kel[q];
                                mblk[p] += mel[q];
                            }
                        }
                    }
                }
            });
    }
    drop(store);
    let mut dv = vec![0.0; nnz];
    // point masses
    for p in &mesh.point_masses {
        for c in 0..3 {
            if let Some(pos) = st.position(&num, p.node, c, p.node, c) {
                mv[pos] += p.mass;
            }
        }
        if let Some(j) = p.inertia {
            for c in 0..3 {
                if let Some(pos) = st.position(&num, p.node, 3 + c, p.node, 3 + c) {
                    mv[pos] += j[c];
                }
            }
        }
    }
    // springs and dashpots: [k −k; −k k] on (a.dir, b.dir); a supported end
    // is ground
    for d in &mesh.discretes {
        let c = d.dir.component();
        let ends: Vec<(usize, f64)> = std::iter::once((d.a, 1.0))
            .chain(d.b.map(|b| (b, -1.0)))
            .collect();
        for &(i, si) in &ends {
            for &(j, sj) in &ends {
                if let Some(pos) = st.position(&num, j, c, i, c) {
                    kv[pos] += si * sj * d.stiffness;
                    dv[pos] += si * sj * d.damping;
                }
            }
        }
    }
    if let Some(r) = mesh.rayleigh {
        dv.par_iter_mut()
            .zip(mv.par_iter().zip(kv.par_iter()))
            .for_each(|(d, (m, k))| *d += r.alpha * m + r.beta * k);
    }
    let t_values = t0.elapsed();
    let dofs = num.dof_map(mesh);
    let t_dofmap = t0.elapsed();
    let sys = SecondOrderSystem::new(
        dofs,
        st.pattern.with_values(mv),
        st.pattern.with_values(dv),
        st.pattern.with_values(kv),
    );
    tracing::debug!(
        n = num.n,
        nnz,
        check = ?t_check,
        pattern = ?t_pattern,
        elements = ?t_elements,
        values = ?t_values,
        dofmap = ?t_dofmap,
        total = ?t0.elapsed(),
        "assembled"
    );
    Ok(sys)
}
