//! The fill-reducing ordering on the compressed (node) graph
//! (`dashpot_core::ordering`, used by every `SymbolicFactor::analyze`):
//! on a station whose nodes carry 3 or 6 DOFs it orders the DOFs of each
//! node as consecutive pivots, gives a factor no larger than AMD on the
//! uncompressed DOF graph, and the factorization on it solves `K − σM`.
use dashpot_core::factor::{SymbolicFactor, SymmetricFactor};
use dashpot_core::sparse::{linear_combination, sym_matvec};
use dashpot_core::{Dof, NodeId};
use dashpot_fem::{assembly::assemble, spec::parse_spec};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymmetricOrdering,
};
use faer::Side;

fn station_small() -> dashpot_core::SecondOrderSystem {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/station_small.toml");
    let text = std::fs::read_to_string(path).unwrap();
    assemble(&parse_spec(&text, path).unwrap()).unwrap()
}

#[test]
fn node_graph_ordering_keeps_nodes_together_and_matches_plain_amd_fill() {
    let sys = station_small();
    let n = sys.n();
    let a = linear_combination(&[(1.0, &sys.K), (-0.3, &sys.M)]);
    let ours = SymbolicFactor::analyze(&a).unwrap();
    let plain = factorize_symbolic_cholesky(
        a.symbolic(),
        Side::Lower,
        SymmetricOrdering::Amd,
        CholeskySymbolicParams::default(),
    )
    .unwrap();
    let (ours_l, plain_l) = (ours.nnz_l() as f64, plain.len_val() as f64);
    eprintln!("nnz(L): node graph {ours_l}, DOF graph {plain_l}");
    assert!(
        ours_l <= 1.02 * plain_l,
        "node-graph ordering fills more: {ours_l} vs {plain_l}"
    );

    // the DOFs of one node are consecutive pivots, in the order AMD gave
    // the node (a node is what the compression merged)
    let perm = ours.permutation();
    let node_order = dashpot_core::ordering::compressed_amd(a.symbolic())
        .expect("a station's pattern compresses (3 or 6 DOFs per node)");
    assert_eq!(perm, node_order, "analyze orders on the node graph");
    let node_of = |i: usize| match sys.dofs.dof(i) {
        Dof::Node { node, .. } => Some(*node),
        _ => None,
    };
    let mut runs: std::collections::HashMap<NodeId, (usize, usize)> = Default::default();
    for (k, &i) in perm.iter().enumerate() {
        if let Some(node) = node_of(i) {
            let r = runs.entry(node).or_insert((k, 0));
            r.1 += 1;
            assert_eq!(
                r.0 + r.1 - 1,
                k,
                "node {node:?}: its DOFs are not consecutive pivots"
            );
        }
    }
    let grouped = runs.values().filter(|r| r.1 >= 3).count();
    assert!(grouped * 2 > runs.len(), "most nodes carry 3 or 6 DOFs");

    // and the factor on that ordering solves the indefinite K − σM x = b
    // to rounding level
    let mut f = SymmetricFactor::ldlt(&ours, &a).unwrap();
    let mut x: Vec<f64> = (0..n)
        .map(|i| ((i * 7919) % 97) as f64 / 97.0 - 0.5)
        .collect();
    let b = x.clone();
    f.solve_vec(&mut x);
    let mut ax = vec![0.0; n];
    sym_matvec(a.as_ref(), &x, &mut ax);
    let res = ax
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt();
    let bn = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(res <= 1e-8 * bn, "relative residual {}", res / bn);
}
