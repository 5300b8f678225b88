//! Bad decks — malformed number, unknown element type, undefined node,
//! zero-length element, missing section, an unsupported keyword — give a
//! message with the file name and the right line, and through the CLI
//! (`dashpot generate bad.inp -o OUT`) a non-zero exit, no panic, and no
//! output file left behind.
mod cli_common;

use std::collections::BTreeSet;
use std::path::Path;

use cli_common::{dashpot, Run};

const HEAD: &str = "*HEADING\nbad deck\n*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n3, 1, 1, 0\n*MATERIAL, NAME=AL\n*ELASTIC\n70e9, 0.33\n*DENSITY\n2700\n";
// HEAD has 11 lines; the first line after it is line 12.

fn cases() -> Vec<(&'static str, String, usize, &'static str)> {
    let sec = "*SOLID SECTION, ELSET=E, MATERIAL=AL\n1e-4\n";
    vec![
        ("malformed number", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n2, 2, 3x\n{sec}"), 14, "malformed integer '3x'"),
        ("malformed real", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n{}", "*SOLID SECTION, ELSET=E, MATERIAL=AL\n1e-4.5\n"), 15, "malformed number '1e-4.5'"),
        ("unknown element type", format!("{HEAD}*ELEMENT, TYPE=S4R, ELSET=E\n1, 1, 2, 3, 1\n"), 12, "TYPE=S4R"),
        ("undefined node", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n2, 2, 44\n{sec}"), 14, "undefined node 44"),
        ("zero-length element", format!("{HEAD}*NODE\n4, 1, 1, 0\n*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n2, 3, 4\n{sec}"), 16, "zero length"),
        ("missing section", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*ELEMENT, TYPE=T3D2, ELSET=F\n2, 2, 3\n{sec}"), 15, "no section"),
        ("physics keyword", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n{sec}*EQUATION\n2\n1, 1, 1., 2, 1, -1.\n"), 16, "*EQUATION"),
        ("set of undefined nodes", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n{sec}*NSET, NSET=g4, GENERATE\n1, 3000000000, 1\n"), 17, "undefined node 4"),
        ("negative Rayleigh", format!("{HEAD}*DAMPING, ALPHA=-1\n*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n{sec}"), 12, "ALPHA = -1"),
        ("unknown parameter", format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E, FOO=2\n1, 1, 2\n{sec}"), 12, "FOO=2"),
        ("absurd modulus", HEAD.replace("70e9", "1e308") + &format!("*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n{sec}"), 9, "exceeds 1e30 Pa"),
    ]
}

#[test]
fn library_errors_name_file_and_line() {
    for (what, deck, line, text) in cases() {
        let err = dashpot_io::inp::parse_inp(&deck, "bad.inp").expect_err(what);
        let msg = err.to_string();
        assert!(
            msg.starts_with(&format!("bad.inp:{line}: ")),
            "{what}: expected line {line}: {msg}"
        );
        assert!(msg.contains(text), "{what}: expected '{text}' in: {msg}");
    }
}

/// `dashpot ARGS` run in `dir`.
fn run_cli(dir: &Path, args: &[&str]) -> Run {
    dashpot().current_dir(dir).args(args).run()
}

#[test]
fn cli_exits_non_zero_without_panic_or_output() {
    let dir = tempfile::tempdir().unwrap();
    for (what, deck, line, text) in cases() {
        std::fs::write(dir.path().join("bad.inp"), &deck).unwrap();
        for out in ["out.inp", "out.vtu", "outdir"] {
            run_cli(dir.path(), &["generate", "bad.inp", "-o", out])
                .failed()
                .no_panic()
                .says(&[&format!("bad.inp:{line}:"), text]);
            assert!(!dir.path().join(out).exists(), "{what}: {out} left behind");
        }
    }
    // nothing else (temporary files) was left either
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["bad.inp".to_string()]);
}

#[test]
fn cli_generate_writes_every_format_from_a_spec_and_a_deck() {
    let dir = tempfile::tempdir().unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/station_small.toml");
    let stdout = run_cli(
        dir.path(),
        &["generate", spec.to_str().unwrap(), "-o", "s.inp"],
    )
    .ok()
    .stdout;
    assert!(
        stdout.contains("nodes") && stdout.contains("DOF") && stdout.contains("s.inp"),
        "{stdout}"
    );
    let dof: Vec<&str> = stdout.split_whitespace().collect();
    let stdout2 = run_cli(dir.path(), &["generate", "s.inp", "-o", "s.vtu"])
        .ok()
        .stdout;
    // the deck has the spec's nodes, elements and DOF
    let summary = |s: &str| {
        s.split(':')
            .nth(1)
            .unwrap()
            .split("->")
            .next()
            .unwrap()
            .trim()
            .to_string()
    };
    assert_eq!(summary(&stdout), summary(&stdout2), "{dof:?}");
    run_cli(
        dir.path(),
        &["generate", "s.inp", "-o", "mtx/", "--mass", "lumped"],
    )
    .ok();
    for f in ["K.mtx", "M.mtx", "D.mtx", "B.mtx", "dofs.csv"] {
        assert!(dir.path().join("mtx").join(f).is_file(), "{f}");
    }
    run_cli(dir.path(), &["generate", "s.inp", "-o", "s.xyz"]).refused(&["unknown output format"]);
    assert!(!dir.path().join("s.xyz").exists());
}

/// The CalculiX flavour refuses what CalculiX 2.20 would silently get
/// wrong or reject (a spring in a rotation, a general section with
/// Iy ≠ Iz), and `--flavour` on a non-deck output: non-zero exit, a
/// message naming the item, nothing written.
#[test]
fn cli_calculix_flavour_refuses_what_calculix_cannot_run() {
    let dir = tempfile::tempdir().unwrap();
    let beam = "*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n";
    let decks = [
        (
            "rotational spring",
            format!("{HEAD}{beam}*BEAM SECTION, ELSET=E, MATERIAL=AL, SECTION=RECT\n0.1, 0.1\n0, 0, 1\n*ELEMENT, TYPE=SPRING1, ELSET=S\n9, 2\n*SPRING, ELSET=S\n4\n1e3\n"),
            "discrete 0 (node 2) in rotation 4",
        ),
        (
            "general section Iy ≠ Iz",
            format!("{HEAD}{beam}*BEAM GENERAL SECTION, ELSET=E, SECTION=GENERAL, DENSITY=2700\n1e-3, 1e-6, 0., 2e-6, 2e-6\n0, 0, 1\n70e9, 26e9\n"),
            "Iy = 1e-6 ≠ Iz = 2e-6",
        ),
    ];
    for (what, deck, text) in decks {
        std::fs::write(dir.path().join("m.inp"), deck).unwrap();
        // the Abaqus flavour writes it
        run_cli(dir.path(), &["generate", "m.inp", "-o", "a.inp"]).ok();
        std::fs::remove_file(dir.path().join("a.inp")).unwrap();
        run_cli(
            dir.path(),
            &["generate", "m.inp", "-o", "c.inp", "--flavour", "calculix"],
        )
        .failed()
        .no_panic()
        .says(&["c.inp", text]);
        assert!(
            !dir.path().join("c.inp").exists(),
            "{what}: c.inp left behind"
        );
    }
    run_cli(
        dir.path(),
        &["generate", "m.inp", "-o", "c.vtu", "--flavour", "calculix"],
    )
    .refused(&["applies to an .inp deck only"]);
    let names: BTreeSet<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        BTreeSet::from(["m.inp".to_string()]),
        "nothing else written"
    );
}

/// `--beam-divisions 0` is refused (it was silently 1), and an existing
/// directory named `b.inp` is not filled with Matrix Market files.
#[test]
fn cli_generate_refuses_zero_divisions_and_a_directory_named_like_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/station_small.toml");
    let spec = spec.to_str().unwrap();
    run_cli(
        dir.path(),
        &[
            "generate",
            spec,
            "-o",
            "c.inp",
            "--flavour",
            "calculix",
            "--beam-divisions",
            "0",
        ],
    )
    .refused(&["--beam-divisions 0"]);
    assert!(!dir.path().join("c.inp").exists());
    for name in ["b.inp", "b.vtu"] {
        std::fs::create_dir(dir.path().join(name)).unwrap();
        run_cli(dir.path(), &["generate", spec, "-o", name]).refused(&[name, "existing directory"]);
        let inside = std::fs::read_dir(dir.path().join(name)).unwrap().count();
        assert_eq!(inside, 0, "{name}: files written into the directory");
    }
    // an existing directory without a file extension still takes the matrices
    std::fs::create_dir(dir.path().join("mtx")).unwrap();
    run_cli(dir.path(), &["generate", spec, "-o", "mtx"]).ok();
    assert!(dir.path().join("mtx/K.mtx").is_file());
}
