//! Controller TOML specs: unknown keys and bad references are rejected
//! with FILE:LINE:COL; the bundled paper-example controllers on the
//! bundled paper-example plants give the paper's closed loops and certify.
use std::collections::BTreeMap;

use dashpot_control::certify::{certify_design, CertifyParams, Verdict};
use dashpot_control::spec::{load_controller_file, parse_controller, NodeSets};

/// The workspace root (the folder holding `models/`).
fn root() -> std::path::PathBuf {
    let mut d = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    while !d.join("models").is_dir() {
        assert!(d.pop(), "models/ not found");
    }
    d
}

fn plant(model: &str) -> (NodeSets, dashpot_core::SecondOrderSystem) {
    let mesh = dashpot_fem::spec::load_spec_file(&root().join(model)).unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    let sets = mesh
        .node_sets
        .iter()
        .map(|(k, v)| (k.clone(), v.iter().map(|&i| mesh.nodes[i].id).collect()))
        .collect::<BTreeMap<_, _>>();
    (sets, sys)
}

#[test]
fn unknown_key_is_rejected_with_file_line_and_key() {
    let sets = NodeSets::new();
    let text = "[[port]]\nname = \"m\"\ndof = \"x1\"\n\n[[mass]]\nname = \"mc\"\nmass = 1.0\nstiffnes = 3.0\n";
    let err = parse_controller(text, "ctrl.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("ctrl.toml:8:1:"), "{err}");
    assert!(err.contains("stiffnes"), "{err}");
    let text = "[matrix]\nMc = [[1.0]]\nKc = [[1.0]]\n[matrix.displacement]\nHdc = [[1.0]]\n";
    let err = parse_controller(text, "m.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("m.toml:5:1:") && err.contains("Hdc"),
        "{err}"
    );
}

#[test]
fn bad_references_name_what_is_wrong() {
    let mut sets = NodeSets::new();
    sets.insert("m1".into(), vec![1]);
    let text = "[[port]]\nname = \"m\"\nnode_set = \"m9\"\ndir = \"ux\"\n";
    let err = parse_controller(text, "c.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("c.toml:1:1:") && err.contains("`m9`") && err.contains("known: m1"),
        "{err}"
    );
    let text = "[[port]]\nname = \"m\"\nnode_set = \"m1\"\ndir = \"ux\"\n[[spring]]\nbetween = [\"m\", \"nowhere\"]\nk = 1.0\n";
    let err = parse_controller(text, "c.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("c.toml:5:1:") && err.contains("unknown point `nowhere`"),
        "{err}"
    );
    let text = "[[port]]\nname = \"m\"\nnode_set = \"m1\"\ndir = \"ux\"\n[[spring]]\nbetween = [\"m\", \"ground\"]\nk = -1.0\n";
    let err = parse_controller(text, "c.toml", &sets)
        .unwrap_err()
        .to_string();
    assert!(err.contains("not passive"), "{err}");
    // an element joins exactly two points: three (the third was dropped
    // silently) and one are refused at the table's line
    for between in ["[\"m\", \"ground\", \"m\"]", "[\"m\"]"] {
        let text = format!("[[port]]\nname = \"m\"\nnode_set = \"m1\"\ndir = \"ux\"\n[[spring]]\nbetween = {between}\nk = 1.0\n");
        let err = parse_controller(&text, "c.toml", &sets)
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("c.toml:5:1:") && err.contains("exactly two"),
            "{between}: {err}"
        );
    }
    // an unknown sensor quantity is named as the user wrote it (it was
    // printed as `Some("jerk")`); a missing one is asked for
    let bundled =
        std::fs::read_to_string(root().join("models/controllers/paper_example3.toml")).unwrap();
    let (sets3, _) = plant("models/paper_example3.toml");
    assert!(parse_controller(&bundled, "c.toml", &sets3).is_ok());
    let jerk = bundled.replacen("quantity = \"displacement\"", "quantity = \"jerk\"", 1);
    let err = parse_controller(&jerk, "c.toml", &sets3)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("quantity = \"jerk\"") && !err.contains("Some("),
        "{err}"
    );
    let none = bundled.replacen("quantity = \"displacement\"\n", "", 1);
    let err = parse_controller(&none, "c.toml", &sets3)
        .unwrap_err()
        .to_string();
    assert!(err.contains("give `quantity`"), "{err}");
    // a node of the spec that the plant lacks: an error at the port's
    // line, naming the port and the node
    let (sets, sys) = plant("models/paper_example1.toml");
    let text = "[[port]]\nname = \"far\"\nnode = 7\ndir = \"ux\"\n[[dashpot]]\nbetween = [\"far\", \"ground\"]\nc = 1.0\n";
    let spec = parse_controller(text, "c.toml", &sets).unwrap();
    let err = spec.build(sys).unwrap_err().to_string();
    assert!(
        err.starts_with("c.toml:1:1: port `far`: node 7 has no free DOF"),
        "{err}"
    );
}

/// A DOF the plant does not have is an error at the line of the table
/// that names it (it used to carry no line: "far: DOF node 7 ux is not in
/// the model"), with the node's free DOFs when the node has some, for
/// ports, a `minus` and matrix-form channels alike.
#[test]
fn a_dof_the_plant_lacks_is_an_error_at_its_line_with_the_free_dofs() {
    // paper Example 1: one mass on a spring, node 1 with the single DOF ux
    let (sets, sys) = plant("models/paper_example1.toml");
    let build_err = |text: &str| {
        parse_controller(text, "c.toml", &sets)
            .unwrap()
            .build(sys.clone())
            .unwrap_err()
            .to_string()
    };
    let text = "# absorber\n\n[[port]]\nname = \"m\"\nnode = 1\ndir = \"uz\"\n[[dashpot]]\nbetween = [\"m\", \"ground\"]\nc = 1.0\n";
    let err = build_err(text);
    assert!(
        err.starts_with("c.toml:3:1: port `m`: node 1 has no free uz DOF")
            && err.contains("its free DOFs: ux"),
        "{err}"
    );
    // the relative part of a port
    let text = "[[port]]\nname = \"m\"\nnode = 1\ndir = \"ux\"\n\n[[port]]\nname = \"rel\"\nnode = 1\ndir = \"ux\"\nminus = { node = 5, dir = \"ux\" }\n[[dashpot]]\nbetween = [\"m\", \"ground\"]\nc = 1.0\n";
    let err = build_err(text);
    assert!(
        err.starts_with("c.toml:6:1: port `rel`.minus: node 5 has no free DOF"),
        "{err}"
    );
    // a matrix-form sensor
    let text = "[matrix]\nMc = [[1.0]]\nKc = [[1.0]]\n[[matrix.sensor]]\nname = \"y\"\nquantity = \"velocity\"\nnode = 1\ndir = \"ux\"\n[[matrix.sensor]]\nname = \"y2\"\nquantity = \"velocity\"\nnode = 1\ndir = \"ry\"\n";
    let err = build_err(text);
    assert!(
        err.starts_with("c.toml:9:1: sensor `y2`: node 1 has no free ry DOF"),
        "{err}"
    );
    // and a spec whose DOFs all exist builds
    let text = "[[port]]\nname = \"m\"\nnode = 1\ndir = \"ux\"\n[[dashpot]]\nbetween = [\"m\", \"ground\"]\nc = 1.0\n";
    let built = parse_controller(text, "c.toml", &sets).unwrap().build(sys);
    assert!(built.is_ok(), "{:?}", built.err());
}

#[test]
fn bundled_paper_controllers_certify_with_the_papers_matrices() {
    for i in 1..=4 {
        let (sets, sys) = plant(&format!("models/paper_example{i}.toml"));
        let spec = load_controller_file(
            &root().join(format!("models/controllers/paper_example{i}.toml")),
            &sets,
        )
        .unwrap();
        let (inst, ctrl) = spec.build(sys).unwrap();
        let (cert, closed) = certify_design(&inst, &ctrl, &CertifyParams::default()).unwrap();
        assert_eq!(
            cert.verdict,
            Verdict::AsymptoticallyStable,
            "example {i}: {}",
            cert.reason
        );
        let cl = closed.unwrap();
        let k = cl.K.to_dense();
        let m = cl.M.to_dense();
        // plants: m = 1, k = 1 (chain links); controllers: mc = 0.5, kc = 10, dc = 0.3
        match i {
            1 => assert_eq!(
                (k[(0, 0)], k[(0, 1)], k[(1, 1)], m[(1, 1)]),
                (11.0, -10.0, 10.0, 0.5)
            ),
            2 => assert_eq!(
                (k[(1, 1)], k[(1, 2)], k[(0, 2)], k[(2, 2)]),
                (11.0, -10.0, 0.0, 10.0)
            ),
            3 => {
                // NOTES.md 4×4 with k1 = k2 = 1, kc1 = kc2 = 10
                let want = [
                    [12.0, -1.0, -10.0, 0.0],
                    [-1.0, 11.0, 0.0, -10.0],
                    [-10.0, 0.0, 10.0, 0.0],
                    [0.0, -10.0, 0.0, 10.0],
                ];
                for r in 0..4 {
                    for c in 0..4 {
                        assert!(
                            (k[(r, c)] - want[r][c]).abs() < 1e-13,
                            "Kt[{r},{c}] = {}",
                            k[(r, c)]
                        );
                    }
                }
            }
            _ => assert_eq!(
                (m[(0, 0)], m[(0, 1)], m[(1, 1)], k[(0, 1)], k[(1, 1)]),
                (1.5, 0.5, 0.5, 0.0, 10.0)
            ),
        }
    }
}
