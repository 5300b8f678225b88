//! `dashpot modes` through the binary on the small free-floating station:
//! the JSON document has exactly the schema of issue 3 (extra fields only
//! under "info"), its numbers are consistent (sorted eigenvalues,
//! ω = √λ, f = ω/2π, found = expected = number of modes, six flagged
//! rigid-body modes first, effective-mass fractions in [0, 1] summing to at
//! most 1), and `--vtu` writes one `.vtu` per mode plus a `.pvd` naming them.
mod cli_common;

use std::collections::BTreeSet;
use std::path::Path;

use cli_common::{dashpot, keys, read_json, workspace};

fn model() -> String {
    workspace("models/station_small.toml")
}

#[test]
fn modes_json_matches_the_issue_schema_and_is_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("modes.json");
    // into a folder that does not exist yet: `modes` makes it
    let shapes = dir.path().join("shapes");
    let vtu = shapes.join("shape.vtu");
    let stdout = dashpot()
        .args(["-q", "modes", &model(), "--count", "12", "--json"])
        .arg(&json)
        .arg("--vtu")
        .arg(&vtu)
        .run()
        .ok()
        .stdout;
    assert!(
        stdout.contains("completeness: found 12 of 12 eigenvalues below"),
        "{stdout}"
    );

    let doc = read_json(&json);
    assert_eq!(
        keys(&doc),
        BTreeSet::from(["dof", "rigid_body_modes", "modes", "completeness", "info"])
    );
    let n = doc["dof"].as_u64().unwrap();
    assert!(n > 1000);
    let modes = doc["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 12);
    let c = &doc["completeness"];
    assert_eq!(
        keys(c),
        BTreeSet::from(["below_eigenvalue", "expected", "found"])
    );
    assert_eq!(c["found"].as_u64().unwrap(), 12);
    assert_eq!(c["expected"].as_u64().unwrap(), 12);
    let below = c["below_eigenvalue"].as_f64().unwrap();

    let mode_keys = BTreeSet::from([
        "index",
        "eigenvalue",
        "omega_rad_s",
        "frequency_hz",
        "rigid_body",
        "generalized_mass",
        "residual",
        "effective_mass_fraction",
    ]);
    let mut last = f64::NEG_INFINITY;
    let mut rigid = 0;
    let mut sums = [0.0f64; 6];
    for (i, m) in modes.iter().enumerate() {
        assert_eq!(keys(m), mode_keys);
        assert_eq!(m["index"].as_u64().unwrap(), i as u64 + 1);
        let lambda = m["eigenvalue"].as_f64().unwrap();
        let omega = m["omega_rad_s"].as_f64().unwrap();
        let f = m["frequency_hz"].as_f64().unwrap();
        assert!(lambda >= last, "modes sorted by eigenvalue");
        assert!(lambda < below, "every mode below the Sturm check point");
        last = lambda;
        assert!((omega - lambda.max(0.0).sqrt()).abs() <= 1e-12 * omega.max(1.0));
        assert!((f - omega / (2.0 * std::f64::consts::PI)).abs() <= 1e-12 * f.max(1.0));
        assert!((m["generalized_mass"].as_f64().unwrap() - 1.0).abs() < 1e-9);
        let res = m["residual"].as_f64().unwrap();
        assert!(
            res.is_finite() && res < 1e-6,
            "mode {}: residual {res}",
            i + 1
        );
        let is_rigid = m["rigid_body"].as_bool().unwrap();
        // the six zero modes come first
        assert_eq!(is_rigid, i < 6, "mode {} rigid flag", i + 1);
        rigid += is_rigid as u64;
        let fr = m["effective_mass_fraction"].as_array().unwrap();
        assert_eq!(fr.len(), 6);
        for (d, x) in fr.iter().enumerate() {
            let x = x.as_f64().unwrap();
            assert!((-1e-12..=1.0 + 1e-9).contains(&x));
            sums[d] += x;
        }
    }
    assert_eq!(doc["rigid_body_modes"].as_u64().unwrap(), rigid);
    assert_eq!(rigid, 6);
    // the six rigid-body modes span the rigid motions: together they carry
    // all the mass and rotary inertia in every direction
    for s in sums {
        assert!((s - 1.0).abs() < 1e-6, "cumulative effective mass {sums:?}");
    }
    assert!(doc["info"]["mechanisms"].as_array().unwrap().is_empty());
    // the zero modes' rounding floor against the first flexible
    // eigenvalue (the ill-conditioning warning's numbers), consistent with
    // the modes listed
    let cond = &doc["info"]["solver"]["conditioning"];
    let floor = cond["rounding_floor"].as_f64().unwrap();
    let first = cond["first_flexible_eigenvalue"].as_f64().unwrap();
    assert_eq!(first, modes[6]["eigenvalue"].as_f64().unwrap());
    assert!((cond["ratio"].as_f64().unwrap() - first / floor).abs() <= 1e-9 * first / floor);
    assert_eq!(
        cond["ill_conditioned"].as_bool().unwrap(),
        first / floor < 10.0
    );
    let largest = cond["largest_zero_eigenvalue"].as_f64().unwrap();
    for m in &modes[..6] {
        assert!(m["eigenvalue"].as_f64().unwrap().abs() <= largest);
    }
    assert!(stdout.contains("zero-mode rounding floor"), "{stdout}");

    // mode shapes
    let pvd = std::fs::read_to_string(shapes.join("shape.pvd")).unwrap();
    for k in 1..=12 {
        let name = format!("shape-{k:03}.vtu");
        let file = shapes.join(&name);
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains("<VTKFile") && text.contains("mode_shape"));
        assert!(pvd.contains(&name), "{name} not in the collection");
    }
    assert!(!Path::new(&shapes.join("shape-013.vtu")).exists());
}

/// Every mode of a 1,002-DOF station (the medium layout with one element
/// per member): Lanczos slicing used to stop near the top of the spectrum
/// ("902 eigenvalue(s) found ... no more could be generated"); at least
/// half of a small model's spectrum is now solved as a dense pencil and
/// proven by the same Sturm count.
#[test]
fn every_mode_of_a_small_station_is_found_and_proven() {
    let dir = tempfile::tempdir().unwrap();
    let spec = std::fs::read_to_string(workspace("models/station_medium.toml")).unwrap();
    let spec: String = spec
        .lines()
        .map(|l| {
            if l.trim_start().starts_with("refine =") {
                "refine = 1"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let model = cli_common::write(dir.path(), "station_r1.toml", &spec);
    let json = dir.path().join("all.json");
    let out = dashpot()
        .args(["-q", "modes"])
        .arg(&model)
        .args(["--count", "1002", "--json"])
        .arg(&json)
        .run()
        .ok()
        .stdout;
    assert!(
        out.contains("completeness: found 1002 of 1002 eigenvalues below"),
        "{out}"
    );
    assert!(out.contains("dense pencil"), "{out}");
    let doc = read_json(&json);
    assert_eq!(doc["dof"], 1002);
    assert_eq!(doc["rigid_body_modes"], 6);
    let modes = doc["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 1002);
    let lambda: Vec<f64> = modes
        .iter()
        .map(|m| m["eigenvalue"].as_f64().unwrap())
        .collect();
    assert!(lambda.windows(2).all(|w| w[0] <= w[1]), "not sorted");
    for m in modes {
        let r = m["residual"].as_f64().unwrap();
        assert!(r < 1e-7, "mode {}: residual {r:e}", m["index"]);
        let g = m["generalized_mass"].as_f64().unwrap();
        assert!(
            (g - 1.0).abs() < 1e-12,
            "mode {}: generalized mass {g}",
            m["index"]
        );
    }
    // the top of the spectrum comes from the direct form L⁻¹KL⁻ᵀ, exact
    // to rounding there (the shift-invert form alone left 6·10⁻¹⁰)
    for m in &modes[modes.len() - 10..] {
        let r = m["residual"].as_f64().unwrap();
        assert!(r < 1e-13, "mode {}: residual {r:e}", m["index"]);
    }
    // the effective masses of the whole spectrum add up to the total mass
    // in every direction
    for d in 0..6 {
        let sum: f64 = modes
            .iter()
            .map(|m| m["effective_mass_fraction"][d].as_f64().unwrap())
            .sum();
        assert!((sum - 1.0).abs() < 1e-6, "direction {d}: {sum}");
    }
}

/// Every file and folder below `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            out.push(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    out.sort();
    out
}

/// `--vtu` paths that cannot be written are refused before the solve (no
/// mode table on stdout) and leave nothing behind; a missing folder is
/// made, as the help's example `--vtu shapes/mode` shows.
#[test]
fn an_unwritable_vtu_path_is_refused_before_the_solve() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    std::fs::write(dir.path().join("afile"), "x").unwrap();
    std::fs::create_dir(dir.path().join("shape.pvd")).unwrap();
    std::fs::create_dir(dir.path().join("shapes")).unwrap();
    let before = tree(dir.path());
    for (vtu, says) in [
        ("afile/shape", "afile is not a folder"),
        ("afile/deeper/shape", "afile is not a folder"),
        ("shape", "shape.pvd is a folder"),
        // a folder is not a prefix (before: shapes-001.vtu, … and
        // shapes.pvd were written beside it)
        (
            "shapes",
            "is a folder; give a file name in it, e.g. --vtu shapes/mode",
        ),
        ("missing/", "is a folder; give a file name in it"),
    ] {
        let out = dashpot()
            .current_dir(dir.path())
            .args(["modes", &model, "--count", "1", "--vtu", vtu])
            .run()
            .refused(&[&format!("--vtu {vtu}"), says])
            .no_panic();
        assert!(
            !out.stdout.contains("completeness"),
            "{vtu}: solved before refusing: {}",
            out.stdout
        );
        assert_eq!(tree(dir.path()), before, "{vtu} left something behind");
    }
    dashpot()
        .current_dir(dir.path())
        .args([
            "-q",
            "modes",
            &model,
            "--count",
            "1",
            "--vtu",
            "new/sub/mode",
        ])
        .run()
        .ok();
    assert!(dir.path().join("new/sub/mode-001.vtu").is_file());
    assert!(dir.path().join("new/sub/mode.pvd").is_file());
}

/// `--count` below the six rigid-body modes of the free-floating station:
/// the run takes a few factorizations and returns the whole zero cluster,
/// proven. Before, the Sturm bracketing descended ×10⁻³ into the rounding
/// of the zero modes down to underflow: 303 factorizations for
/// `--count 2` (0.6 s, against 0.07 s for `--count 20`).
#[test]
fn fewer_modes_than_the_rigid_body_ones_take_a_few_factorizations() {
    let model = model();
    for count in ["1", "2", "3"] {
        let r = cli_common::run(["-q", "modes", &model, "--count", count]).ok();
        assert!(
            r.stdout
                .contains("rigid-body modes: 6; completeness: found 6 of 6 eigenvalues below"),
            "--count {count}: {}",
            r.stdout
        );
        let factorizations = factorizations(&r.stdout);
        assert!(
            factorizations <= 20,
            "--count {count}: {factorizations} factorizations"
        );
    }
}

/// The factorization count of the summary line.
fn factorizations(stdout: &str) -> usize {
    stdout
        .split(" factorizations")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|s| s.parse::<usize>().ok())
        .unwrap_or_else(|| panic!("no factorization count: {stdout}"))
}

/// The 1-DOF paper example (λ = 1 exactly) with `--count 5`: the Sturm
/// bracketing of the wanted eigenvalue took all 60 counts of a small
/// model's budget (62 factorizations, 60 log lines), creeping up on
/// λ = 1 from below, because a bound was tested for tightness only when
/// a new one was found.
#[test]
fn a_one_dof_model_takes_a_few_factorizations() {
    let model = workspace("models/paper_example1.toml");
    let r = cli_common::run(["-q", "modes", &model, "--count", "5"]).ok();
    assert!(
        r.stdout
            .contains("completeness: found 1 of 1 eigenvalues below"),
        "{}",
        r.stdout
    );
    let f = factorizations(&r.stdout);
    assert!(f <= 12, "{f} factorizations");
}

/// A band whose lower edge lies above zero leaves the rigid-body modes
/// out by request; `modes` printed "note: 6 rigid-body motion(s) are free
/// but only 0 zero-frequency mode(s) were requested/found" for it. The
/// note stays for a request from the bottom of the spectrum that holds
/// fewer zero modes than the free motions (here `--max-freq` inside the
/// zero cluster's rounding is raised above it, so all six are found and
/// no note is due either).
#[test]
fn a_band_above_zero_gives_no_note_about_missing_rigid_body_modes() {
    let band = cli_common::run(["modes", &model(), "--min-freq", "0.04", "--max-freq", "0.2"]).ok();
    assert!(
        band.stdout.contains("completeness: found"),
        "{}",
        band.stdout
    );
    assert!(
        !band.stderr.contains("rigid-body motion(s) are free"),
        "{}",
        band.stderr
    );
    let bottom = cli_common::run(["modes", &model(), "--max-freq", "0.1"]).ok();
    assert!(
        bottom.stdout.contains("rigid-body modes: 6;"),
        "{}",
        bottom.stdout
    );
    assert!(!bottom.stderr.contains("note:"), "{}", bottom.stderr);
}

/// `--block 0` is refused by name (the message named `slice_modes`, an
/// internal parameter no option sets).
#[test]
fn a_zero_block_size_is_refused_by_name() {
    let r = cli_common::run(["modes", &model(), "--block", "0"]).failed();
    assert!(
        r.stderr.contains("block size must be at least 1"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("slice_modes"), "{}", r.stderr);
}

/// A band edge above 10¹⁵ Hz is refused by its option, as `frf --to` is,
/// with the value as typed and before the model is read (the model here
/// does not exist). Before, `--max-freq 1e300` failed after assembly with
/// "modal solve failed: zero pivot in LDLᵀ at elimination step 0", and on
/// the small station `--max-freq 1e20` with "incomplete modal solve: the
/// Sturm count proves 42 eigenvalue(s) … but only 1 were found" (K − ω²M
/// at ω² ≈ 4·10⁴¹ sees only M); a negative edge was quoted reformatted
/// (`--min-freq -1e-3` as `-0.001`).
#[test]
fn a_band_edge_above_the_frequency_limit_is_refused_by_name() {
    for (args, says) in [
        (
            &["--max-freq", "1e300"][..],
            "--max-freq 1e300: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &["--max-freq", "1e20"][..],
            "--max-freq 1e20: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &["--min-freq", "1e20"][..],
            "--min-freq 1e20: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &["--min-freq", "0.1", "--max-freq", "2E16"][..],
            "--max-freq 2E16: frequencies up to 1e15 Hz are accepted",
        ),
        (
            // `=`: clap takes a separate `-1e-3` for a flag (its negative
            // numbers have no exponent)
            &["--min-freq=-1e-3"][..],
            "--min-freq -1e-3: must be a finite frequency ≥ 0 Hz",
        ),
    ] {
        let r = cli_common::run(
            ["modes", "nowhere.toml"]
                .into_iter()
                .chain(args.iter().copied()),
        )
        .refused(&[says])
        .no_panic();
        assert!(
            !r.stderr.contains("nowhere.toml"),
            "model read: {}",
            r.stderr
        );
    }
    // the limit itself is a valid band edge
    cli_common::run([
        "modes",
        &workspace("models/paper_example1.toml"),
        "--max-freq",
        "1e15",
    ])
    .ok();
}

/// The conditioning line's "first flexible eigenvalue" is a proven
/// eigenvalue or absent. With fewer modes asked for than the six
/// rigid-body ones, a pair locked above the zero modes was printed as the
/// first flexible eigenvalue although it was a mixture of zero modes (the
/// small station's `--count 2` printed 1.2e-4, `--count 1` 3.4e-5; the
/// Sturm counts put no eigenvalue between the zero modes and 3.6e-2).
#[test]
fn the_first_flexible_eigenvalue_printed_is_a_true_one_or_none() {
    let model = model();
    let first = |count: &str| -> Option<f64> {
        let r = cli_common::run(["-q", "modes", &model, "--count", count]).ok();
        r.stdout
            .split("first flexible eigenvalue ")
            .nth(1)
            .map(|s| {
                s.split(':')
                    .next()
                    .unwrap()
                    .trim()
                    .parse::<f64>()
                    .unwrap_or_else(|_| panic!("{}", r.stdout))
            })
    };
    // --count 20 returns the flexible modes themselves
    let truth = first("20").expect("--count 20 prints the conditioning line");
    assert!((truth - 7.198314e-2).abs() < 1e-6, "{truth}");
    for count in ["1", "2", "3", "6", "7"] {
        if let Some(f) = first(count) {
            assert!(
                (f - truth).abs() <= 1e-8 * truth,
                "--count {count}: first flexible eigenvalue {f}, the true one is {truth}"
            );
        }
    }
}

/// `modes --vtu` stopped by a signal while it writes the new shapes
/// leaves the set an earlier run wrote as it was, and no temporary file.
/// Before, each new shape replaced the old one as soon as it was written
/// and the interrupted run then removed what it had written: the old
/// `mode-001.vtu`, … were gone, and `mode.pvd` named missing files. The
/// process is stopped (SIGSTOP) as soon as its first shape is being
/// written, sent SIGTERM, and continued, so the signal lands mid-set.
#[cfg(unix)]
#[test]
fn an_interrupted_shape_export_keeps_the_earlier_set() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let shapes = dir.path().join("shapes");
    std::fs::create_dir(&shapes).unwrap();
    // the earlier run's set, marked so that a replacement shows
    let earlier: Vec<String> = (1..=3)
        .map(|k| format!("mode-{k:03}.vtu"))
        .chain(["mode.pvd".to_string(), "modes.json".to_string()])
        .collect();
    for name in &earlier {
        cli_common::write(&shapes, name, &format!("earlier {name}\n"));
    }
    let mut child = dashpot()
        .current_dir(&shapes)
        .args(["-q", "modes", &model(), "--count", "60"])
        .args(["--vtu", "mode", "--json", "modes.json"])
        .spawn_quiet();
    let pid = child.id().to_string();
    let first = shapes.join(format!(".mode-001.vtu.tmp-{pid}"));
    let replaced = || {
        std::fs::read_to_string(shapes.join("mode-001.vtu")).ok()
            != Some("earlier mode-001.vtu\n".to_string())
    };
    let t0 = Instant::now();
    while !first.exists() && !replaced() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no {first:?}");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(1));
    }
    let signal = |sig: &str| {
        let sent = std::process::Command::new("kill")
            .args([sig, &pid])
            .status()
            .unwrap();
        assert!(sent.success(), "kill {sig}");
    };
    signal("-STOP");
    signal("-TERM");
    signal("-CONT");
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(15), "{status:?}");
    let mut want = earlier.clone();
    want.sort();
    assert_eq!(
        cli_common::file_names(&shapes),
        want,
        "the earlier set, and no temporary"
    );
    for name in &earlier {
        assert_eq!(
            std::fs::read_to_string(shapes.join(name)).unwrap(),
            format!("earlier {name}\n"),
            "{name} was replaced"
        );
    }
}

/// A `--vtu` set smaller than an earlier one with the same prefix: the
/// earlier run's extra shapes stay (they are the user's files) and a
/// warning names them, since the new `.pvd` lists only the new ones and
/// ParaView shows a folder's files all the same. Before, nothing was said.
#[test]
fn shapes_an_earlier_run_left_beside_a_smaller_set_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/station_small.toml");
    let shapes = |count: &str| {
        dashpot()
            .current_dir(dir.path())
            .args(["modes", &model, "--count", count, "--vtu", "mode"])
            .run()
            .ok()
    };
    let first = shapes("9");
    assert!(!first.stderr.contains("earlier run"), "{}", first.stderr);
    let second = shapes("7");
    assert!(
        second
            .stderr
            .contains("2 mode shape(s) of an earlier run remain")
            && second.stderr.contains("(mode-008.vtu, mode-009.vtu)")
            && second.stderr.contains("lists only this run's 7"),
        "{}",
        second.stderr
    );
    for k in 1..=9 {
        assert!(dir.path().join(format!("mode-{k:03}.vtu")).is_file());
    }
    let pvd = std::fs::read_to_string(dir.path().join("mode.pvd")).unwrap();
    assert!(pvd.contains("mode-007.vtu") && !pvd.contains("mode-008.vtu"));
    // the full set again: nothing stale
    let third = shapes("9");
    assert!(!third.stderr.contains("earlier run"), "{}", third.stderr);
}
