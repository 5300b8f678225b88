//! `dashpot certify` through the binary: the JSON document has exactly the
//! keys and nesting of issue 4, its counts are consistent with the closed
//! loop's size and with the verdict; a design that is not passive
//! (violated placement, a negative virtual spring) is a `not certified`
//! verdict with the reason in the JSON and a non-zero exit, and a usage
//! error leaves no JSON behind.
mod cli_common;

use std::collections::BTreeSet;
use std::path::Path;

use cli_common::{dashpot, keys, read_json as read, workspace as root, Run};
use serde_json::Value;

fn certify(model: &str, controller: &Path, json: &Path, extra: &[&str]) -> Run {
    dashpot()
        .args(["-q", "certify", model, "--controller"])
        .arg(controller)
        .arg("--json")
        .arg(json)
        .args(extra)
        .run()
}

/// Checks the issue's schema exactly and returns the document.
fn check_schema(v: &Value) {
    let want: BTreeSet<&str> = [
        "verdict",
        "reason",
        "mass",
        "stiffness",
        "damping",
        "uncontrolled_rigid_body_modes",
        "controller_dof",
    ]
    .into();
    assert_eq!(keys(v), want);
    let counts: BTreeSet<&str> = ["positive", "zero", "negative"].into();
    for m in ["mass", "stiffness", "damping"] {
        assert_eq!(keys(&v[m]), counts, "{m}");
        for c in &counts {
            assert!(v[m][c].is_u64(), "{m}.{c}");
        }
    }
    assert!(v["reason"].is_string());
    assert!(v["uncontrolled_rigid_body_modes"].is_u64());
    assert!(v["controller_dof"].is_u64());
    let verdict = v["verdict"].as_str().unwrap();
    assert!(
        ["asymptotically stable", "stable", "not certified"].contains(&verdict),
        "{verdict}"
    );
}

fn total(v: &Value, m: &str) -> u64 {
    ["positive", "zero", "negative"]
        .iter()
        .map(|c| v[m][c].as_u64().unwrap())
        .sum()
}

#[test]
fn certify_json_has_the_issue_schema_and_consistent_counts() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cert.json");
    let stdout = certify(
        &root("models/station_small.toml"),
        Path::new(&root("models/controllers/station.toml")),
        &json,
        &[],
    )
    .ok()
    .stdout;
    let v = read(&json);
    check_schema(&v);
    // 1,842 plant DOF + 24 absorber masses
    let nt = 1842 + 24;
    assert_eq!(v["controller_dof"], 24);
    for m in ["mass", "stiffness", "damping"] {
        assert_eq!(total(&v, m), nt, "{m}");
    }
    assert_eq!(v["mass"]["positive"], nt);
    // free-floating station: the 6 rigid-body motions stay free (deflated
    // exactly), nothing negative, so `stable`
    assert_eq!(v["verdict"], "stable");
    assert_eq!(v["uncontrolled_rigid_body_modes"], 6);
    assert_eq!(v["stiffness"]["zero"], 6);
    assert_eq!(v["stiffness"]["negative"], 0);
    assert!(
        v["reason"]
            .as_str()
            .unwrap()
            .contains("6 of 6 rigid-body motion(s)"),
        "{}",
        v["reason"]
    );
    assert!(stdout.contains("verdict: stable"), "{stdout}");
}

#[test]
fn non_passive_designs_are_not_certified_with_the_reason_and_a_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let model = root("models/paper_example2.toml");
    for (name, spec, expect) in [
        (
            // displacement sensor on x1, actuator on x2: Bᵀ is not in the
            // row space of Hd (Eq. 15)
            "placement",
            "[matrix]\nMc = [[0.5]]\nDc = [[0.3]]\nKc = [[10.0]]\n\
             [[matrix.sensor]]\nname = \"y1\"\nquantity = \"displacement\"\nnode_set = \"m1\"\ndir = \"ux\"\n\
             [[matrix.actuator]]\nname = \"u2\"\nnode_set = \"m2\"\ndir = \"ux\"\n\
             [matrix.displacement]\nHc = [[10.0]]\n",
            "Eq. 15",
        ),
        (
            // collocated, but a negative virtual spring
            "negative_kc",
            "[matrix]\nMc = [[0.5]]\nDc = [[0.3]]\nKc = [[-10.0]]\n\
             [[matrix.sensor]]\nname = \"y2\"\nquantity = \"displacement\"\nnode_set = \"m2\"\ndir = \"ux\"\n\
             [[matrix.actuator]]\nname = \"u2\"\nnode_set = \"m2\"\ndir = \"ux\"\n\
             [matrix.displacement]\nHc = [[10.0]]\n",
            "Kc",
        ),
    ] {
        let ctrl = dir.path().join(format!("{name}.toml"));
        std::fs::write(&ctrl, spec).unwrap();
        let json = dir.path().join(format!("{name}.json"));
        certify(&model, &ctrl, &json, &[])
            .refused(&["not certified"])
            .no_panic();
        let v = read(&json);
        check_schema(&v);
        assert_eq!(v["verdict"], "not certified", "{name}");
        let reason = v["reason"].as_str().unwrap();
        assert!(reason.contains(expect), "{name}: {reason}");
    }
}

#[test]
fn a_bad_zero_frequency_is_a_usage_error_and_writes_no_json() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cert.json");
    certify(
        &root("models/paper_example1.toml"),
        Path::new(&root("models/controllers/paper_example1.toml")),
        &json,
        &["--zero-frequency=0"],
    )
    .refused(&["--zero-frequency"]);
    assert!(!json.exists());
}

/// A zero threshold must lie below the plant's first flexible mode: on
/// the SDOF of paper example 1 (0.159 Hz, no rigid-body motion) 0.2 Hz and
/// 1e9 Hz are refused before the controller is read, 0.1 Hz is accepted;
/// on the free-floating small station 1e9 Hz (it certified "stable" with
/// 1860 flexible modes counted as zero) is refused.
#[test]
fn a_zero_frequency_inside_the_flexible_spectrum_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cert.json");
    let ex1 = root("models/paper_example1.toml");
    let ctrl1 = root("models/controllers/paper_example1.toml");
    for (bad, shown) in [
        ("0.2", "0.2"),
        ("1e9", "1000000000"),
        ("-1", "-1"),
        ("inf", "inf"),
    ] {
        let arg = format!("--zero-frequency={bad}");
        certify(&ex1, Path::new(&ctrl1), &json, &[&arg])
            .refused(&[&format!("--zero-frequency {shown}")])
            .no_panic();
        assert!(!json.exists(), "{bad} wrote the certificate");
    }
    certify(&ex1, Path::new(&ctrl1), &json, &["--zero-frequency", "0.2"])
        .says(&["1.5915e-1 Hz", "first flexible mode"]);
    certify(&ex1, Path::new(&ctrl1), &json, &["--zero-frequency", "0.1"]).ok();
    assert!(json.exists());
    std::fs::remove_file(&json).unwrap();
    certify(
        &root("models/station_small.toml"),
        Path::new(&root("models/controllers/station.toml")),
        &json,
        &["--zero-frequency", "1e9"],
    )
    .refused(&["--zero-frequency 1000000000", "6 rigid-body motion(s)"])
    .no_panic();
    assert!(!json.exists());
}
