//! `.inp` round trip: a model exported to a deck and read back assembles
//! to the same K, M and D (relative 1e-12), with the same DOF numbering —
//! for the small station (frames, pipe sections with non-structural mass,
//! point masses, Rayleigh damping), in both mass formulations, and for a
//! spring–mass chain (discrete springs, dashpots, grounded links).
mod io_common;

use dashpot_fem::{
    assembly::assemble, spec::load_spec_file, summary::ModelSummary, MassFormulation, Mesh,
};
use dashpot_io::inp::{parse_inp, read_inp_file, write_inp_file};
use io_common::{relative_difference, root};

fn round_trip(mesh: &Mesh, name: &str) -> Mesh {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    write_inp_file(mesh, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let (_, warnings) = parse_inp(&text, name).unwrap();
    // only the analysis step is skipped on the way back
    for w in &warnings {
        assert!(
            ["*HEADING", "*STEP", "*FREQUENCY", "*NODE FILE", "*END STEP"]
                .iter()
                .any(|k| w.message.starts_with(k)),
            "unexpected warning {w}"
        );
    }
    read_inp_file(&path).unwrap()
}

fn assert_same_system(a: &Mesh, b: &Mesh) {
    let sa = assemble(a).unwrap();
    let sb = assemble(b).unwrap();
    assert_eq!(sa.dofs.dofs(), sb.dofs.dofs(), "DOF numbering");
    for (name, x, y) in [
        ("K", &sa.K, &sb.K),
        ("M", &sa.M, &sb.M),
        ("D", &sa.D, &sb.D),
    ] {
        let r = relative_difference(x, y);
        assert!(r <= 1e-12, "{name}: relative difference {r:e}");
    }
    // not vacuous: the matrices are non-trivial and the models differ from
    // a perturbed one
    assert!(sa.K.val().iter().any(|v| *v != 0.0) && sa.M.val().iter().any(|v| *v != 0.0));
}

#[test]
fn station_deck_round_trip_gives_the_same_k_m_d() {
    let mut mesh = load_spec_file(&root().join("models/station_small.toml")).unwrap();
    assert!(mesh.elements.len() > 500 && !mesh.point_masses.is_empty());
    for mass in [MassFormulation::Consistent, MassFormulation::Lumped] {
        mesh.mass = mass;
        let back = round_trip(&mesh, "station.inp");
        assert_eq!(back.mass, mass);
        assert_eq!(back.nodes, mesh.nodes);
        assert_eq!(back.node_sets, mesh.node_sets);
        assert_eq!(back.point_masses, mesh.point_masses);
        assert_eq!(back.rayleigh, mesh.rayleigh);
        assert_same_system(&mesh, &back);
    }
}

#[test]
fn the_comparison_detects_a_changed_property() {
    // the check above can fail: a 1e-6 change of one section's Iy is seen
    let mesh = load_spec_file(&root().join("models/station_small.toml")).unwrap();
    let mut other = round_trip(&mesh, "s.inp");
    if let dashpot_fem::Section::Beam { iy, .. } = &mut other.sections[other.elements[0].section] {
        *iy *= 1.0 + 1e-6;
    }
    let r = relative_difference(&assemble(&mesh).unwrap().K, &assemble(&other).unwrap().K);
    assert!(r > 1e-12, "{r:e}");
}

#[test]
fn chain_deck_round_trip_gives_the_same_k_m_d() {
    for model in [
        "paper_example1.toml",
        "paper_example2.toml",
        "paper_example3.toml",
    ] {
        let mesh = load_spec_file(&root().join("models").join(model)).unwrap();
        let back = round_trip(&mesh, "chain.inp");
        assert_eq!(back.discretes, mesh.discretes, "{model}");
        assert_eq!(back.point_masses, mesh.point_masses, "{model}");
        assert_same_system(&mesh, &back);
    }
}

/// The summary's supports count the DOFs they remove: `constrained_dofs`
/// plus the free DOFs is the number of DOFs the elements act on. A support
/// on a truss node's rotation, or on the directions a deck fixes beside a
/// one-direction spring, removes nothing (the info line said "2 nodes, 6
/// DOF removed" for a 6-DOF truss with 3 removed).
#[test]
fn summary_supports_count_only_the_dofs_they_remove() {
    let deck = "*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n3, 2, 0, 0\n\
                *ELEMENT, TYPE=T3D2, ELSET=BARS\n1, 1, 2\n2, 2, 3\n\
                *MATERIAL, NAME=AL\n*ELASTIC\n70e9, 0.3\n*DENSITY\n2700\n\
                *SOLID SECTION, ELSET=BARS, MATERIAL=AL\n1e-4\n\
                *BOUNDARY\n1, 1, 3\n3, 2, 5\n";
    let (mesh, _) = parse_inp(deck, "truss.inp").unwrap();
    let sys = assemble(&mesh).unwrap();
    let s = ModelSummary::of(&mesh, &sys);
    // 9 translations; node 1 loses 3, node 3 its uy, uz (rx, ry do not exist)
    assert_eq!(sys.n(), 4);
    assert_eq!((s.supported_nodes, s.constrained_dofs), (2, 5));
    assert_eq!(s.constrained_dofs + s.dofs, 3 * mesh.nodes.len());
    assert!(s.to_string().contains("2 nodes, 5 DOF removed"), "{s}");
    // only the rotations fixed: nothing is removed
    let (mesh, _) = parse_inp(&deck.replace("1, 1, 3\n3, 2, 5", "1, 4, 6"), "t.inp").unwrap();
    let s = ModelSummary::of(&mesh, &assemble(&mesh).unwrap());
    assert_eq!((s.supported_nodes, s.constrained_dofs), (0, 0));
    // a model and its deck (which fixes the directions no element acts
    // on, for CalculiX) have the same supports
    for model in ["paper_example1.toml", "paper_example2.toml"] {
        let mesh = load_spec_file(&root().join("models").join(model)).unwrap();
        let back = round_trip(&mesh, "chain.inp");
        let (a, b) = (
            ModelSummary::of(&mesh, &assemble(&mesh).unwrap()),
            ModelSummary::of(&back, &assemble(&back).unwrap()),
        );
        assert_eq!(
            (a.supported_nodes, a.constrained_dofs),
            (b.supported_nodes, b.constrained_dofs),
            "{model}"
        );
        assert_eq!(a.to_string(), b.to_string(), "{model}");
    }
}
