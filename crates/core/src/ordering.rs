//! Fill-reducing ordering on the **compressed graph** of a symmetric
//! pattern: approximate minimum degree on the node graph, not the DOF
//! graph.
//!
//! A finite-element node contributes 3 or 6 DOFs that couple to exactly the
//! same DOFs (its element blocks are dense), so their columns of `K` have
//! identical patterns: they are *indistinguishable* vertices. Eliminating
//! one forces the others, and AMD would find them as one supervariable
//! anyway, after paying for every edge among them. Grouping them first
//! (columns with identical sorted patterns, the diagonal included) and
//! ordering the quotient graph gives the same elimination order with
//! `1/b²` of the edges (`b` DOFs per node): on the medium station the
//! ordering's input shrinks from 1.8·10⁶ to 5·10⁴ entries and nnz(L) is
//! unchanged. This is the compression SuiteSparse's `CHOLMOD` and METIS
//! (`METIS_NodeND` with `compress`) apply before ordering.
//!
//! The grouping is exact: two columns are merged only when their stored
//! patterns are equal entry for entry, so the quotient graph is the graph
//! of `A` with each group as one vertex, and any order of the groups,
//! expanded group by group, is a valid symmetric permutation of `A`.
use std::collections::HashMap;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::amd;
use faer::sparse::SymbolicSparseColMatRef;

/// Compression must remove at least this fraction of the vertices to be
/// worth the pass (otherwise AMD runs on the pattern as it is).
const MIN_GAIN: f64 = 0.25;

/// Groups of indistinguishable columns: `group[j]` for each column and the
/// members of each group in increasing order.
struct Groups {
    of: Vec<usize>,
    members: Vec<Vec<usize>>,
}

/// Columns with equal stored patterns, found in one pass: a column equal
/// to its predecessor joins it (the usual numbering of a node's DOFs),
/// any other is looked up by a hash of its pattern and compared entry by
/// entry.
fn group_columns(a: SymbolicSparseColMatRef<'_, usize>) -> Groups {
    let n = a.ncols();
    let mut of = vec![0usize; n];
    let mut members: Vec<Vec<usize>> = Vec::new();
    let mut by_hash: HashMap<u64, Vec<usize>> = HashMap::new();
    let hash = |rows: &[usize]| {
        rows.iter().fold(rows.len() as u64, |h, &i| {
            (h ^ i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        })
    };
    for j in 0..n {
        let rows = a.row_idx_of_col_raw(j);
        if j > 0 && rows == a.row_idx_of_col_raw(j - 1) {
            of[j] = of[j - 1];
            members[of[j]].push(j);
            continue;
        }
        let bucket = by_hash.entry(hash(rows)).or_default();
        let found = bucket
            .iter()
            .copied()
            .find(|&g| a.row_idx_of_col_raw(members[g][0]) == rows);
        let g = found.unwrap_or_else(|| {
            members.push(Vec::new());
            bucket.push(members.len() - 1);
            members.len() - 1
        });
        of[j] = g;
        members[g].push(j);
    }
    Groups { of, members }
}

/// An AMD ordering of `a`'s pattern (both triangles stored, sorted row
/// indices) computed on its compressed graph: `perm[k]` is the original
/// index of the `k`-th pivot. `None` when compression does not pay (fewer
/// than `MIN_GAIN` of the columns merge) or AMD fails; the caller then
/// orders the pattern as it is.
pub fn compressed_amd(a: SymbolicSparseColMatRef<'_, usize>) -> Option<Vec<usize>> {
    let n = a.ncols();
    if n == 0 {
        return None;
    }
    let groups = group_columns(a);
    let ng = groups.members.len();
    if (ng as f64) > (1.0 - MIN_GAIN) * n as f64 {
        return None;
    }
    // the quotient graph: group g is adjacent to the groups of the rows of
    // its first member's column
    let mut col_ptr = Vec::with_capacity(ng + 1);
    let mut row_idx = Vec::new();
    let mut mark = vec![usize::MAX; ng];
    col_ptr.push(0);
    for (g, members) in groups.members.iter().enumerate() {
        let start = row_idx.len();
        for &i in a.row_idx_of_col_raw(members[0]) {
            let h = groups.of[i];
            if mark[h] != g {
                mark[h] = g;
                row_idx.push(h);
            }
        }
        row_idx[start..].sort_unstable();
        col_ptr.push(row_idx.len());
    }
    let q = SymbolicSparseColMatRef::new_checked(ng, ng, &col_ptr, None, &row_idx);
    let mut perm = vec![0usize; ng];
    let mut perm_inv = vec![0usize; ng];
    let mut buf = MemBuffer::try_new(amd::order_scratch::<usize>(ng, row_idx.len())).ok()?;
    amd::order(
        &mut perm,
        &mut perm_inv,
        q,
        amd::Control::default(),
        MemStack::new(&mut buf),
    )
    .ok()?;
    let mut out = Vec::with_capacity(n);
    for &g in &perm {
        out.extend_from_slice(&groups.members[g]);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sparse::Pattern;

    /// Two 3-DOF "nodes" per element along a chain of `nodes` nodes, DOFs
    /// numbered node by node, plus one extra DOF coupled to node 0 only.
    fn chain(nodes: usize) -> Pattern {
        let mut blocks: Vec<Vec<usize>> = (0..nodes - 1)
            .map(|e| (3 * e..3 * e + 6).collect())
            .collect();
        blocks.push(vec![0, 3 * nodes]);
        Pattern::from_blocks(3 * nodes + 1, blocks.iter().map(|b| &b[..]))
    }

    #[test]
    fn groups_are_exactly_the_columns_with_equal_patterns() {
        let p = chain(5);
        let a = p.zeros();
        let g = group_columns(a.symbolic());
        // node 0's DOF 0 also couples to the extra DOF: it is alone
        for j in 0..a.ncols() {
            for i in 0..a.ncols() {
                let same = a.symbolic().row_idx_of_col_raw(i) == a.symbolic().row_idx_of_col_raw(j);
                assert_eq!(g.of[i] == g.of[j], same, "columns {i}, {j}");
            }
        }
        assert_eq!(g.members.len(), 1 + 1 + 4 + 1);
    }

    #[test]
    fn non_adjacent_equal_columns_are_merged_too() {
        // DOFs of each node numbered field by field: x of all nodes, then
        // y, then z (equal columns are `nodes` apart)
        let nodes = 6;
        let dof = |node: usize, c: usize| c * nodes + node;
        let blocks: Vec<Vec<usize>> = (0..nodes - 1)
            .map(|e| (0..3).flat_map(|c| [dof(e, c), dof(e + 1, c)]).collect())
            .collect();
        let p = Pattern::from_blocks(3 * nodes, blocks.iter().map(|b| &b[..]));
        let g = group_columns(p.zeros().symbolic());
        assert_eq!(g.members.len(), nodes);
        for node in 0..nodes {
            assert_eq!(
                g.members[g.of[dof(node, 0)]],
                vec![dof(node, 0), dof(node, 1), dof(node, 2)]
            );
        }
    }

    #[test]
    fn the_ordering_is_a_permutation_keeping_groups_together() {
        let p = chain(40);
        let a = p.zeros();
        let perm = compressed_amd(a.symbolic()).expect("compressible");
        let mut seen = perm.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..a.ncols()).collect::<Vec<_>>());
        let g = group_columns(a.symbolic());
        // each group's members are consecutive pivots
        let mut pos = vec![0usize; a.ncols()];
        for (k, &i) in perm.iter().enumerate() {
            pos[i] = k;
        }
        for m in &g.members {
            let first = pos[m[0]];
            for (r, &j) in m.iter().enumerate() {
                assert_eq!(pos[j], first + r);
            }
        }
    }

    #[test]
    fn an_incompressible_pattern_is_left_to_plain_amd() {
        // a path graph: every column differs
        let blocks: Vec<[usize; 2]> = (0..30).map(|i| [i, i + 1]).collect();
        let p = Pattern::from_blocks(31, blocks.iter().map(|b| &b[..]));
        assert!(compressed_amd(p.zeros().symbolic()).is_none());
    }
}
