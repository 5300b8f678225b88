//! A split of a supernodal elimination tree into independent subtrees for
//! the threads of a parallel triangular solve.
//!
//! Supernode `s` updates (forward sweep), or reads (backward sweep), only
//! the rows of its pattern, which are pivots of its ancestors. Two
//! subtrees neither of which contains the other therefore touch disjoint
//! rows, except the rows of their common ancestors. A split chooses such
//! subtrees, assigns them to `P` groups of about equal work, and leaves
//! the rest of the tree, the *top* (every ancestor of a chosen subtree),
//! to one thread:
//!
//! - forward: the groups run in parallel, each writing the updates of
//!   top rows into its own accumulator; the accumulators are added into
//!   `x`, then the top runs;
//! - backward: the top runs first, then the groups, which only read top
//!   rows.
//!
//! The subtrees are found by proportional splitting (Pothen & Sun 1993;
//! the "subtree-to-subcube" mapping of multifrontal solvers): start from
//! the roots, and while the heaviest candidate subtree is too heavy to
//! balance the groups, move its root to the top and its children to the
//! candidates. The cost of a node is the number of panel entries a sweep
//! reads.

/// The subtrees of each thread and the top of the tree.
#[derive(Clone, Debug)]
pub(crate) struct TreeSplit {
    /// Per group, the supernodes of its subtrees in ascending order
    /// (children before parents).
    pub groups: Vec<Vec<u32>>,
    /// The remaining supernodes, ascending.
    pub top: Vec<u32>,
    /// Per pivot: its position among the top pivots, or [`NOT_TOP`].
    pub top_slot: Vec<u32>,
    /// The pivots of the top supernodes, ascending.
    pub top_pivots: Vec<u32>,
    /// The modelled time of the split solve over that of one thread
    /// (largest group plus top, over the whole tree).
    pub makespan_ratio: f64,
}

/// [`TreeSplit::top_slot`] of a pivot that is not in the top.
pub(crate) const NOT_TOP: u32 = u32::MAX;

/// Candidate subtrees are split at most this many times, and no more
/// than `PATIENCE` times past the best split so far.
const MAX_EXPANSIONS: usize = 4096;
const PATIENCE: usize = 64;

/// A split is used only when it models at most this fraction of the
/// sequential time.
const WORTH_IT: f64 = 0.8;

impl TreeSplit {
    /// The best split for `threads` groups found by proportional
    /// splitting of the supernodal factor with first pivots `begin`
    /// (`begin[s]`, `s ≤ ns`, `begin[ns] = n`) and patterns below the
    /// diagonal blocks `pattern(s)` (sorted), or `None` when none models
    /// at most [`WORTH_IT`] of the sequential time (a chain-like tree, or
    /// one thread).
    pub fn new<'a>(
        begin: &[usize],
        pattern: impl Fn(usize) -> &'a [usize],
        threads: usize,
    ) -> Option<TreeSplit> {
        let ns = begin.len().saturating_sub(1);
        let n = begin.last().copied().unwrap_or(0);
        if threads < 2 || ns < 2 || n >= NOT_TOP as usize {
            return None;
        }
        // pivot → supernode, parent, children, costs
        let mut owner = vec![0u32; n];
        for s in 0..ns {
            owner[begin[s]..begin[s + 1]].fill(s as u32);
        }
        let mut parent = vec![u32::MAX; ns];
        let mut cost = vec![0.0f64; ns];
        for s in 0..ns {
            let w = (begin[s + 1] - begin[s]) as f64;
            let rows = pattern(s);
            cost[s] = w * (w + 1.0) / 2.0 + rows.len() as f64 * (w + 1.0);
            if let Some(&i) = rows.first() {
                parent[s] = owner[i];
            }
        }
        let mut sub = cost.clone();
        for s in 0..ns {
            // parents come after their children (rows below the diagonal)
            if parent[s] != u32::MAX {
                sub[parent[s] as usize] += sub[s];
            }
        }
        let mut child_ptr = vec![0usize; ns + 1];
        for &p in &parent {
            if p != u32::MAX {
                child_ptr[p as usize + 1] += 1;
            }
        }
        for s in 0..ns {
            child_ptr[s + 1] += child_ptr[s];
        }
        let mut children = vec![0u32; child_ptr[ns]];
        let mut fill = child_ptr.clone();
        for (s, &p) in parent.iter().enumerate() {
            if p != u32::MAX {
                let p = p as usize;
                children[fill[p]] = s as u32;
                fill[p] += 1;
            }
        }
        let total: f64 = cost.iter().sum();

        // proportional splitting; `cand` holds candidate subtree roots
        let mut cand: Vec<u32> = (0..ns as u32)
            .filter(|&s| parent[s as usize] == u32::MAX)
            .collect();
        let mut top_cost = 0.0;
        let mut moved: Vec<u32> = Vec::new();
        let mut best: Option<(f64, usize, Vec<u32>)> = None;
        let mut since_best = 0;
        for _ in 0..MAX_EXPANSIONS {
            let span = lpt_makespan(&cand, &sub, threads) + top_cost;
            if best.as_ref().is_none_or(|b| span < b.0) {
                best = Some((span, moved.len(), cand.clone()));
                since_best = 0;
            } else {
                since_best += 1;
                if since_best > PATIENCE {
                    break;
                }
            }
            // expand the heaviest candidate with children, unless it is
            // already small against a group's share
            let Some((at, &s)) = cand
                .iter()
                .enumerate()
                .filter(|(_, &s)| child_ptr[s as usize + 1] > child_ptr[s as usize])
                .max_by(|a, b| sub[*a.1 as usize].total_cmp(&sub[*b.1 as usize]))
            else {
                break;
            };
            let s = s as usize;
            if sub[s] * (threads as f64) < total * 0.25 {
                break;
            }
            cand.swap_remove(at);
            top_cost += cost[s];
            moved.push(s as u32);
            cand.extend_from_slice(&children[child_ptr[s]..child_ptr[s + 1]]);
        }
        let (span, n_moved, cand) = best?;
        let makespan_ratio = span / total;
        if makespan_ratio > WORTH_IT {
            return None;
        }
        // groups by LPT; each group's supernodes in ascending order
        let mut order = cand.clone();
        order.sort_by(|a, b| sub[*b as usize].total_cmp(&sub[*a as usize]));
        let mut load = vec![0.0f64; threads];
        let mut group_of_root = vec![u32::MAX; ns];
        for &r in &order {
            let g = (0..threads)
                .min_by(|&a, &b| load[a].total_cmp(&load[b]))
                .expect("threads ≥ 2");
            load[g] += sub[r as usize];
            group_of_root[r as usize] = g as u32;
        }
        // a supernode's group is that of its nearest chosen ancestor
        // (itself included); parents come later, so walk downwards
        let mut group = vec![u32::MAX; ns];
        let mut in_top = vec![false; ns];
        for &s in &moved[..n_moved] {
            in_top[s as usize] = true;
        }
        for s in (0..ns).rev() {
            if group_of_root[s] != u32::MAX {
                group[s] = group_of_root[s];
            } else if parent[s] != u32::MAX && !in_top[s] {
                group[s] = group[parent[s] as usize];
            }
        }
        let mut groups = vec![Vec::new(); threads];
        let mut top = Vec::new();
        for (s, &g) in group.iter().enumerate() {
            match g {
                u32::MAX => top.push(s as u32),
                g => groups[g as usize].push(s as u32),
            }
        }
        let mut top_slot = vec![NOT_TOP; n];
        let mut top_pivots = Vec::new();
        for &s in &top {
            let pivots = begin[s as usize]..begin[s as usize + 1];
            for (slot, i) in top_slot[pivots.clone()].iter_mut().zip(pivots) {
                *slot = top_pivots.len() as u32;
                top_pivots.push(i as u32);
            }
        }
        Some(TreeSplit {
            groups,
            top,
            top_slot,
            top_pivots,
            makespan_ratio,
        })
    }
}

/// The largest load when the subtrees `cand` are assigned, heaviest
/// first, each to the least loaded of `threads` groups.
fn lpt_makespan(cand: &[u32], sub: &[f64], threads: usize) -> f64 {
    let mut w: Vec<f64> = cand.iter().map(|&s| sub[s as usize]).collect();
    w.sort_by(|a, b| b.total_cmp(a));
    let mut load = vec![0.0f64; threads];
    for x in w {
        let g = (0..threads)
            .min_by(|&a, &b| load[a].total_cmp(&load[b]))
            .expect("threads ≥ 2");
        load[g] += x;
    }
    load.into_iter().fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factor::SymbolicFactor;
    use crate::sparse::Pattern;

    /// The pattern of a 5-point `nx × ny` grid.
    fn grid(nx: usize, ny: usize) -> crate::sparse::SparseMat {
        let id = |x: usize, y: usize| x + nx * y;
        let mut blocks = Vec::new();
        for y in 0..ny {
            for x in 0..nx {
                for (a, b) in [(x + 1, y), (x, y + 1)] {
                    if a < nx && b < ny {
                        blocks.push([id(x, y), id(a, b)]);
                    }
                }
            }
        }
        let p = Pattern::from_blocks(nx * ny, blocks.iter().map(|b| &b[..]));
        let t = (0..nx * ny).map(|i| (i, i, 1.0));
        p.assemble(t)
    }

    #[test]
    fn a_split_partitions_the_tree_into_closed_subtrees_and_their_ancestors() {
        let a = grid(90, 70);
        let sym = SymbolicFactor::analyze_supernodal(&a).unwrap();
        let faer::sparse::linalg::cholesky::SymbolicCholeskyRaw::Supernodal(s) = sym.inner.raw()
        else {
            panic!("supernodal");
        };
        let ns = s.n_supernodes();
        let n = s.nrows();
        let begin: Vec<usize> = s.supernode_begin().iter().copied().chain([n]).collect();
        let owner = |i: usize| begin.partition_point(|&b| b <= i) - 1;
        let parent = |k: usize| s.supernode(k).pattern().first().map(|&i| owner(i));
        for threads in [2usize, 3, 4] {
            let t = sym.tree_split(threads).expect("a grid's tree splits");
            assert_eq!(t.groups.len(), threads);
            assert!(t.makespan_ratio <= WORTH_IT);
            assert!(t.makespan_ratio >= 1.0 / threads as f64 - 1e-12);
            // every supernode exactly once: in one group or in the top
            let mut home = vec![usize::MAX; ns];
            for (g, nodes) in t.groups.iter().enumerate() {
                assert!(nodes.windows(2).all(|w| w[0] < w[1]), "ascending");
                for &k in nodes {
                    assert_eq!(home[k as usize], usize::MAX);
                    home[k as usize] = g;
                }
            }
            for &k in &t.top {
                assert_eq!(home[k as usize], usize::MAX);
                home[k as usize] = threads;
            }
            assert!(home.iter().all(|&h| h != usize::MAX));
            for k in 0..ns {
                match parent(k) {
                    // a group's node has its parent in its group or the top
                    Some(p) if home[k] < threads => {
                        assert!(home[p] == home[k] || home[p] == threads, "node {k}")
                    }
                    // the top is closed under parents
                    Some(p) => assert_eq!(home[p], threads, "top node {k}"),
                    None => {}
                }
                // the rows a node updates: its own group's or the top's
                for &i in s.supernode(k).pattern() {
                    let h = home[owner(i)];
                    assert!(h == home[k] || h == threads, "node {k} row {i}");
                }
            }
            // the slots number exactly the pivots of the top
            let mut top_pivots = Vec::new();
            for &k in &t.top {
                top_pivots.extend(begin[k as usize] as u32..begin[k as usize + 1] as u32);
            }
            assert_eq!(t.top_pivots, top_pivots);
            for (i, &slot) in t.top_slot.iter().enumerate() {
                match t.top_pivots.binary_search(&(i as u32)) {
                    Ok(pos) => assert_eq!(slot as usize, pos),
                    Err(_) => assert_eq!(slot, NOT_TOP),
                }
            }
        }
        assert!(sym.tree_split(1).is_none(), "one thread: no split");
    }

    #[test]
    fn a_chain_does_not_split() {
        // a path graph's elimination tree (identity-like order) is a chain
        // or nearly one: nothing runs in parallel, so no split is made
        let begin = [0usize, 1, 2, 3, 4, 5];
        let rows: Vec<Vec<usize>> = (0..5)
            .map(|k| if k < 4 { vec![k + 1] } else { vec![] })
            .collect();
        assert!(TreeSplit::new(&begin, |k| &rows[k][..], 2).is_none());
    }
}
