//! Bad spec input is a typed error naming the file, line and column —
//! malformed number, unknown key (named), undefined node set, undefined
//! mass, zero-length member, bad side — and through the CLI binary a
//! non-zero exit with that message and no panic.
mod cli_common;

use cli_common::{read_json, run};
use dashpot_fem::spec::parse_spec;

const GOOD: &str = r#"[station]
bays = 3
bay_length = 4.0
width = 3.0

[[station.wing]]
end = "a"
side = "+y"
length = 10.0

[[station.docking]]
at = "wing1_tip"
mass = 100.0
"#;

/// Parses `text` and returns the error message, which must start with
/// `bad.toml:LINE:`.
fn error_at(text: &str, line: usize) -> String {
    let err = parse_spec(text, "bad.toml")
        .expect_err("must fail")
        .to_string();
    let prefix = format!("bad.toml:{line}:");
    assert!(err.starts_with(&prefix), "expected {prefix}…, got: {err}");
    err
}

#[test]
fn the_good_spec_parses() {
    let mesh = parse_spec(GOOD, "good.toml").unwrap();
    assert_eq!(mesh.point_masses.len(), 2);
}

#[test]
fn malformed_number_names_the_line() {
    let err = error_at(&GOOD.replace("bay_length = 4.0", "bay_length = 4.0.0"), 3);
    assert!(!err.is_empty());
    error_at(&GOOD.replace("length = 10.0", "length = 1o.0"), 9);
}

#[test]
fn unknown_key_names_the_key_and_the_line() {
    let err = error_at(&GOOD.replace("width = 3.0", "width = 3.0\nwidht = 3.0"), 5);
    assert!(err.contains("widht"), "{err}");
    let err = error_at(&GOOD.replace("side = \"+y\"", "side = \"+y\"\nspan = 3"), 9);
    assert!(err.contains("span"), "{err}");
    let err = error_at(
        "[chain]\nmasses = [1.0]\n[[chain.link]]\na = 1\nk = 1.0\nd = 0.5\n",
        6,
    );
    assert!(err.contains("`d`") || err.contains("d"), "{err}");
    let err = error_at("[chian]\nmasses = [1.0]\n", 1);
    assert!(err.contains("chian"), "{err}");
}

#[test]
fn wrong_type_names_the_line() {
    error_at(&GOOD.replace("bays = 3", "bays = \"three\""), 2);
    error_at(&GOOD.replace("bays = 3", "bays = 2.5"), 2);
}

#[test]
fn undefined_node_set_names_the_line_and_the_set() {
    let err = error_at(
        &GOOD.replace("at = \"wing1_tip\"", "at = \"wing9_tip\""),
        12,
    );
    assert!(
        err.contains("wing9_tip") && err.contains("undefined node set"),
        "{err}"
    );
    assert!(err.contains("wing1_tip"), "lists the known sets: {err}");
}

#[test]
fn undefined_mass_in_a_chain_names_the_line() {
    let err = error_at(
        "[chain]\nmasses = [1.0, 2.0]\n[[chain.link]]\na = 1\nb = 3\nk = 1.0\n",
        5,
    );
    assert!(err.contains("undefined mass"), "{err}");
    let err = error_at(
        "[chain]\nmasses = [1.0, 2.0]\n[[chain.link]]\na = 1\nk = 1.0\n",
        2,
    );
    assert!(err.contains("mass 2 has no link"), "{err}");
}

#[test]
fn zero_length_member_names_the_line() {
    let err = error_at(&GOOD.replace("width = 3.0", "width = 0.0"), 4);
    assert!(err.contains("zero-length"), "{err}");
    error_at(&GOOD.replace("length = 10.0", "length = -1.0"), 9);
    error_at(&GOOD.replace("bays = 3", "bays = 0"), 2);
}

#[test]
fn non_positive_element_size_names_the_key_and_the_line() {
    let err = error_at(&GOOD.replace("bays = 3", "bays = 3\nelement_size = 0.0"), 3);
    assert!(err.contains("element_size"), "{err}");
}

#[test]
fn bad_side_and_bay_name_the_line() {
    let err = error_at(&GOOD.replace("side = \"+y\"", "side = \"up\""), 8);
    assert!(err.contains("up"), "{err}");
    let text = format!("{GOOD}\n[[station.module]]\nbay = 7\nside = \"-z\"\nlength = 5.0\nradius = 1.0\nthickness = 0.01\n");
    let err = error_at(&text, 16);
    assert!(err.contains("bay = 7"), "{err}");
}

#[test]
fn missing_station_or_chain_is_an_error() {
    error_at("mass = \"lumped\"\n", 1);
    let err = error_at(&GOOD.replace("[station]", "mass = \"heavy\"\n[station]"), 1);
    assert!(err.contains("heavy"), "{err}");
}

#[test]
fn cli_exits_non_zero_with_file_and_line_and_no_panic() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            GOOD.replace("bay_length = 4.0", "bay_length = 4.0.0"),
            "bad.toml:3:",
        ),
        (
            GOOD.replace("width = 3.0", "width = 3.0\nwidht = 3.0"),
            "bad.toml:5:",
        ),
        (
            GOOD.replace("at = \"wing1_tip\"", "at = \"nowhere\""),
            "bad.toml:12:",
        ),
        (GOOD.replace("width = 3.0", "width = 0.0"), "bad.toml:4:"),
    ];
    for (text, want) in cases {
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = run(["info", path.to_str().unwrap()])
            .failed()
            .no_panic()
            .says(&[want]);
        assert_ne!(out.status.code(), Some(101), "panicked: {}", out.stderr);
    }
    run(["info", dir.path().join("missing.toml").to_str().unwrap()]).refused(&["missing.toml"]);
}

#[test]
fn cli_info_reports_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("good.toml");
    std::fs::write(&path, GOOD).unwrap();
    let json = dir.path().join("info.json");
    let stdout = run([
        "info",
        path.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ])
    .ok()
    .stdout;
    assert!(
        stdout.contains("DOF") && stdout.contains("total mass"),
        "{stdout}"
    );
    let v = read_json(&json);
    let mesh = parse_spec(GOOD, "good.toml").unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    assert_eq!(v["summary"]["dofs"].as_u64(), Some(sys.n() as u64));
    assert_eq!(
        v["summary"]["nodes"].as_u64(),
        Some(mesh.nodes.len() as u64)
    );
}

/// Sizes a spec cannot generate are refused before anything is
/// allocated, at the key responsible, naming the DOF estimate; no integer
/// makes the generator panic (`bays = i64::MAX` was a capacity overflow).
#[test]
fn oversized_specs_are_refused_with_the_estimate() {
    let cases = [
        (GOOD.replace("bays = 3", "bays = 9223372036854775807"), 2, "bays"),
        (GOOD.replace("bays = 3", "bays = 4000000000"), 2, "bays"),
        (GOOD.replace("width = 3.0", "width = 3.0\nrefine = 100000000"), 5, "refine"),
        (GOOD.replace("width = 3.0", "width = 3.0\nrefine = 9223372036854775807"), 5, "refine"),
        (GOOD.replace("width = 3.0", "width = 3.0\nelement_size = 1e-9"), 5, "element_size"),
        (GOOD.replace("width = 3.0", "width = 3.0\nelement_size = 1e-300"), 5, "element_size"),
        (GOOD.replace("length = 10.0", "length = 10.0\npanels = 9223372036854775807"), 10, "panels"),
        (
            GOOD.replace(
                "[[station.docking]]",
                "[[station.module]]\nbay = 1\nside = \"+z\"\nlength = 5.0\nradius = 1.0\nthickness = 0.01\nsegments = 100000000000\n\n[[station.docking]]",
            ),
            17,
            "segments",
        ),
    ];
    for (text, line, key) in cases {
        let err = error_at(&text, line);
        assert!(
            err.contains(key) && err.contains("DOF") && err.contains("limit"),
            "{err}"
        );
    }
    // the limit leaves the shipped models (up to 10⁶ DOF) alone
    error_at(&GOOD.replace("bays = 3", "bays = 3000000"), 2);
    assert!(parse_spec(&GOOD.replace("bays = 3", "bays = 300"), "ok.toml").is_ok());
}

#[test]
fn cli_refuses_an_oversized_spec_without_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.toml");
    std::fs::write(
        &path,
        GOOD.replace("bays = 3", "bays = 9223372036854775807"),
    )
    .unwrap();
    run(["info", path.to_str().unwrap()])
        .failed()
        .no_panic()
        .says(&["huge.toml:2:", "DOF"]);
}

/// An absurd modulus is refused at its key (E = 1e308 used to end in a
/// zero pivot that named nothing).
#[test]
fn absurd_youngs_modulus_is_refused_at_its_key() {
    let text = GOOD.replace(
        "width = 3.0\n",
        "width = 3.0\n[station.material]\nyoungs_modulus = 1e308\npoisson_ratio = 0.3\ndensity = 1000.0\n",
    );
    let err = error_at(&text, 6);
    assert!(err.contains("youngs_modulus"), "{err}");
}
