//! `dashpot frf` through the binary on the bundled small station
//! (1,842 DOF): the response obeys Maxwell–Betti reciprocity
//! (`P(jω)` symmetric ⇒ `H_ij = H_ji`) and `a = −ω² x`; `--method both`
//! states the fast method's error against direct, which is small inside
//! the kept modes' band; the closed loop runs between actuator and sensor
//! channels; user errors name the node or DOF and leave no file behind.
mod cli_common;

use cli_common::{read_json, workspace, Run};

/// `dashpot ARGS` run in `dir` (the outputs' relative paths land there).
fn dashpot(dir: &std::path::Path, args: &[&str]) -> Run {
    cli_common::dashpot().current_dir(dir).args(args).run()
}

fn small() -> String {
    workspace("models/station_small.toml")
}

fn station_controller() -> String {
    workspace("models/controllers/station.toml")
}

fn value(doc: &serde_json::Value, method: &str, f: usize, o: usize, i: usize) -> (f64, f64) {
    let z = &doc[method]["values"][f][o][i];
    (z[0].as_f64().unwrap(), z[1].as_f64().unwrap())
}

#[test]
fn frf_is_reciprocal_and_the_fast_method_states_its_error() {
    let dir = tempfile::tempdir().unwrap();
    let model = small();
    let stdout = dashpot(
        dir.path(),
        &[
            "--quiet", "frf", &model, "--input", "1:uz", "--input", "5:uy", "--output", "1:uz",
            "--output", "5:uy", "--output", "5:uy:acc", "--from", "0.05", "--to", "0.3",
            "--points", "40", "--method", "both", "--json", "h.json", "--csv", "h.csv",
        ],
    )
    .ok()
    .stdout;
    assert!(
        stdout.contains("fast vs direct: max |H_fast − H_direct| / max |H_direct| = "),
        "{stdout}"
    );
    let doc = read_json(&dir.path().join("h.json"));
    let hz: Vec<f64> = doc["frequency_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(hz.len(), 40);
    assert!((hz[0] - 0.05).abs() < 1e-12 && (hz[39] - 0.3).abs() < 1e-12);
    for (f, fz) in hz.iter().enumerate() {
        let w2 = (2.0 * std::f64::consts::PI * fz).powi(2);
        // reciprocity: H(5uy ← 1uz) = H(1uz ← 5uy)
        let (a, b) = (
            value(&doc, "direct", f, 1, 0),
            value(&doc, "direct", f, 0, 1),
        );
        let scale = a.0.hypot(a.1);
        assert!(
            (a.0 - b.0).hypot(a.1 - b.1) <= 1e-9 * scale,
            "f = {fz}: {a:?} vs {b:?}"
        );
        // acceleration = −ω² displacement
        let (x, acc) = (
            value(&doc, "direct", f, 1, 1),
            value(&doc, "direct", f, 2, 1),
        );
        assert!((acc.0 + w2 * x.0).hypot(acc.1 + w2 * x.1) <= 1e-12 * w2 * x.0.hypot(x.1));
    }
    // the fast method below its highest kept mode (40 modes reach 1.25 Hz)
    let err = doc["fast_vs_direct"]["max_relative_to_peak"]
        .as_f64()
        .unwrap();
    assert!(err < 1e-4, "fast error {err:e}");
    assert!(doc["fast"]["projection"]["residual_kept"].as_u64().unwrap() >= 2);
    let csv = std::fs::read_to_string(dir.path().join("h.csv")).unwrap();
    assert_eq!(csv.lines().count(), 41);
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .starts_with("frequency_hz,omega_rad_s,direct 1:uz / 1:uz re"));
}

#[test]
fn closed_loop_frf_between_actuator_and_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let model = small();
    let ctrl = station_controller();
    dashpot(
        dir.path(),
        &[
            "--quiet",
            "frf",
            &model,
            "--controller",
            &ctrl,
            "--input",
            "actuator:0",
            "--output",
            "sensor:0",
            "--from",
            "0.05",
            "--to",
            "0.3",
            "--points",
            "30",
            "--method",
            "both",
            "--json",
            "h.json",
        ],
    )
    .ok();
    let doc = read_json(&dir.path().join("h.json"));
    // the closed loop has the controller DOFs; the fast basis keeps them
    let dof = doc["dof"].as_u64().unwrap();
    assert!(dof > 1842, "{dof}");
    assert_eq!(
        doc["fast"]["projection"]["dofs_kept"].as_u64().unwrap(),
        dof - 1842
    );
    let err = doc["fast_vs_direct"]["max_relative_to_peak"]
        .as_f64()
        .unwrap();
    assert!(err < 1e-3, "closed-loop fast error {err:e}");
    assert_eq!(doc["direct"]["info"]["lu_fallbacks"].as_u64().unwrap(), 0);
}

#[test]
fn krylov_method_reports_its_residual_and_matches_direct() {
    // the free-floating small station over 0.02–3 Hz: many resonances and
    // the rigid-body range; the closed loop adds the controller DOFs.
    // What this proves: the method runs through the binary, reports its
    // residuals and points, and agrees with direct to < 1e-4 of the peak
    let dir = tempfile::tempdir().unwrap();
    let model = small();
    let ctrl = station_controller();
    for controller in [false, true] {
        let mut args = vec![
            "frf",
            &model,
            "--input",
            "1:uz",
            "--input",
            "5:uy",
            "--output",
            "1:uz",
            "--output",
            "5:uy:acc",
            "--from",
            "0.02",
            "--to",
            "3",
            "--points",
            "120",
            "--method",
            "krylov",
            "--tol",
            "1e-6",
            "--compare",
            "--json",
            "k.json",
        ];
        if controller {
            args.extend(["--controller", ctrl.as_str()]);
        }
        let Run { stdout, stderr, .. } = dashpot(dir.path(), &args).ok();
        // progress on stderr, the certificate and the error on stdout
        assert!(
            stderr.contains("krylov") && stderr.contains("worst residual"),
            "{stderr}"
        );
        assert!(
            stdout.contains("max relative residual ‖P x − b‖/‖b‖ = "),
            "{stdout}"
        );
        assert!(
            stdout.contains("krylov vs direct: max |H_krylov − H_direct|"),
            "{stdout}"
        );
        let doc = read_json(&dir.path().join("k.json"));
        let info = &doc["krylov"]["krylov"];
        // NOT asserted: convergence to 1e-6. On this station the loop stalls
        // at ~1e-4 (a residual that large even at an expansion point: the
        // energy-norm basis loses part of P(jω_i)⁻¹B; see benches/results/frf.md)
        let points = info["points"].as_array().unwrap().len();
        assert!((4..60).contains(&points), "{points} expansion points");
        let res = doc["krylov"]["residuals"].as_array().unwrap();
        assert_eq!(res.len(), 120);
        let worst = res
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
            .fold(0.0f64, f64::max);
        // the reported maximum is the maximum of the reported residuals
        assert_eq!(worst, info["max_residual"].as_f64().unwrap());
        // agreement with direct where the direct solve is determined (the
        // rigid-body floor of K limits both below ~0.05 Hz on a station)
        let err = doc["krylov_vs_direct"]["max_relative_to_peak"]
            .as_f64()
            .unwrap();
        eprintln!("controller {controller}: {points} points, worst residual {worst:.2e}, error / peak {err:.2e}");
        assert!(err < 1e-4, "krylov error {err:e}");
    }
    // a typed error for a bad tolerance, nothing written
    dashpot(
        dir.path(),
        &[
            "frf", &model, "--input", "1:uz", "--output", "1:uz", "--method", "krylov", "--tol",
            "0", "--json", "bad.json",
        ],
    )
    .refused(&["--tol 0"]);
    assert!(!dir.path().join("bad.json").exists());
}

#[test]
fn channel_errors_name_the_node_or_dof_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let model = small();
    // (the arguments after the model, what stderr must say)
    for (args, needle) in [
        (
            "--input 999999:uz --output 1:uz",
            "node 999999 does not exist",
        ),
        ("--input 1:uq --output 1:uz", "'uq' is not a direction"),
        (
            "--input wing1_tip:uz --output lab_end:uz",
            "node set 'wing1_tip' holds 2 nodes",
        ),
        (
            "--input 1:uz --output 1:uz:jerk",
            "'jerk' is not a quantity",
        ),
        (
            "--input actuator:0 --output 1:uz",
            "the model has no actuators (they come with --controller)",
        ),
        (
            "--input 1:uz --output 1:uz --from 2 --to 1",
            "need 0 < from < to",
        ),
        (
            "--input 1:uz --output 1:uz --points 0",
            "--points 0: must be 1 to 100000",
        ),
        (
            "--input 1:uz --output 1:uz --points 1000000000",
            "--points 1000000000: must be 1 to 100000",
        ),
        (
            "--input 1:uz --output 1:uz --method krylov --max-points 200000",
            "--max-points 200000: must be 1 to 100000",
        ),
    ] {
        let mut all = vec!["frf", model.as_str()];
        all.extend(args.split_whitespace());
        all.extend(["--csv", "h.csv", "--json", "h.json"]);
        dashpot(dir.path(), &all).refused(&[needle]).no_panic();
        assert!(!dir.path().join("h.csv").exists() && !dir.path().join("h.json").exists());
    }
}

/// `--compare` checks fast or krylov against direct: with direct (given,
/// or the default) it has nothing to compare and is refused before any
/// solve, with no file written; with fast it prints the comparison.
#[test]
fn compare_with_the_direct_method_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    let base = [
        "frf", &model, "--input", "1:ux", "--output", "1:ux", "--points", "5", "--json", "h.json",
    ];
    for extra in [&["--method", "direct", "--compare"][..], &["--compare"][..]] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        dashpot(dir.path(), &args)
            .refused(&["--compare", "--method direct", "--method fast --compare"])
            .no_panic();
        assert!(
            !dir.path().join("h.json").exists(),
            "{extra:?} wrote h.json"
        );
    }
    let args: Vec<&str> = base
        .iter()
        .chain(&["--method", "fast", "--modes", "1", "--compare"])
        .copied()
        .collect();
    let out = dashpot(dir.path(), &args).ok();
    assert!(out.stdout.contains("fast vs direct"), "{}", out.stdout);
    assert!(read_json(&dir.path().join("h.json"))["fast_vs_direct"].is_object());
}

/// The direct method reports its progress on stderr (a log line at each
/// tenth of the grid when stderr is not a terminal); before, a grid of
/// 10⁵ frequencies, an hour on the medium station, printed nothing
/// between "one LDLᵀ of P(jω) per frequency" and its result.
#[test]
fn the_direct_method_reports_its_progress() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example2.toml");
    let run = dashpot(
        dir.path(),
        &[
            "frf", &model, "--input", "1:ux", "--output", "2:ux", "--points", "50",
        ],
    )
    .ok()
    .no_panic();
    // one line per tenth (the count in it is whichever thread got there)
    let lines = run.stderr.matches(" frequencies (").count();
    assert!(lines >= 5, "{lines} progress lines in:\n{}", run.stderr);
    assert!(
        run.stderr.contains("frf: direct 50/50 frequencies (100 %)"),
        "{}",
        run.stderr
    );
    // -q: errors only
    let quiet = dashpot(
        dir.path(),
        &[
            "-q", "frf", &model, "--input", "1:ux", "--output", "2:ux", "--points", "50",
        ],
    )
    .ok();
    assert!(quiet.stderr.is_empty(), "{}", quiet.stderr);
}

/// `actuator:J` and `sensor:J` without `--controller` said "actuator 1
/// does not exist (the controller has 0)", naming a controller that was
/// not given; past the last channel the range is now stated.
#[test]
fn channel_numbers_are_checked_against_the_controller_given_or_its_absence() {
    let dir = tempfile::tempdir().unwrap();
    let model = small();
    for (flag, spec, kind) in [
        ("--input", "actuator:0", "actuators"),
        ("--output", "sensor:0", "sensors"),
    ] {
        let (input, output) = if flag == "--input" {
            (spec, "101:uz")
        } else {
            ("101:uz", spec)
        };
        let r = dashpot(
            dir.path(),
            &[
                "frf", &model, "--input", input, "--output", output, "--points", "2",
            ],
        )
        .failed()
        .no_panic();
        assert!(
            r.stderr.contains(&format!(
                "{flag} {spec}: the model has no {kind} (they come with --controller)"
            )),
            "{}",
            r.stderr
        );
    }
    let ctrl = station_controller();
    let r = dashpot(
        dir.path(),
        &[
            "frf",
            &model,
            "--controller",
            &ctrl,
            "--input",
            "actuator:999",
            "--output",
            "101:uz",
            "--points",
            "2",
        ],
    )
    .failed()
    .no_panic();
    assert!(
        r.stderr
            .contains("--input actuator:999: actuator 999 does not exist (the controller has ")
            && r.stderr.contains(", numbered 0 to "),
        "{}",
        r.stderr
    );
}

/// `--points 1` is `--from` alone, as its help says: `--from 20 --points
/// 1` was refused with "need 0 < from < to" because of `--to`'s default
/// of 10 Hz. The one point is the analytic receptance of paper Example 1
/// (m = 1 kg, k = 1 N/m, undamped): H = 1 / (k − m ω²).
#[test]
fn one_point_is_the_from_frequency_alone() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    let out = dashpot(
        dir.path(),
        &[
            "frf", &model, "--input", "1:ux", "--output", "1:ux", "--from", "20", "--points", "1",
            "--json", "h.json",
        ],
    )
    .ok();
    assert!(!out.stderr.contains("need 0 < from"), "{}", out.stderr);
    let doc = read_json(&dir.path().join("h.json"));
    let hz: Vec<f64> = doc["frequency_hz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(hz, vec![20.0]);
    let w = 2.0 * std::f64::consts::PI * 20.0;
    let (re, im) = value(&doc, "direct", 0, 0, 0);
    let exact = 1.0 / (1.0 - w * w);
    assert!(
        (re - exact).abs() <= 1e-12 * exact.abs() && im.abs() <= 1e-12 * exact.abs(),
        "H = {re} + {im}i, exact {exact}"
    );
    // a bad --from is still refused, by name
    dashpot(
        dir.path(),
        &[
            "frf", &model, "--input", "1:ux", "--output", "1:ux", "--from", "0", "--points", "1",
        ],
    )
    .refused(&["--from 0: need 0 < from"])
    .no_panic();
}

/// An `frf` command line on a model that does not exist: options refused
/// by name are refused before the model is read.
const REFUSED_BEFORE_READING: [&str; 8] = [
    "frf",
    "nowhere.toml",
    "--input",
    "1:ux",
    "--output",
    "1:ux",
    "--json",
    "h.json",
];

/// A grid reaching above 10¹⁵ Hz is refused by the option that sets its
/// top, with the accepted range, before the model is read (the model
/// here does not exist). Before, `--to 1e300` made ω² infinite and the
/// first factorization called the model "numerically singular"; 10¹⁵ Hz
/// itself is still accepted.
#[test]
fn a_frequency_whose_dynamic_stiffness_overflows_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let base = REFUSED_BEFORE_READING;
    for (extra, says) in [
        (
            &["--to", "1e300"][..],
            "--to 1e300: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &["--to", "2e15"][..],
            "--to 2e15: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &["--from", "1e200", "--points", "1"][..],
            "--from 1e200: frequencies up to 1e15 Hz are accepted",
        ),
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let out = dashpot(dir.path(), &args).refused(&[says, "ω²"]).no_panic();
        assert!(!out.stderr.contains("singular"), "{}", out.stderr);
        assert!(
            !out.stderr.contains("nowhere.toml"),
            "model read: {}",
            out.stderr
        );
        assert!(
            !dir.path().join("h.json").exists(),
            "{extra:?} wrote h.json"
        );
    }
    // the bound itself is a valid grid top
    let model = workspace("models/paper_example1.toml");
    dashpot(
        dir.path(),
        &[
            "frf", &model, "--input", "1:ux", "--output", "1:ux", "--from", "1e14", "--to", "1e15",
            "--points", "3",
        ],
    )
    .ok();
}

/// A message that quotes an option's value back quotes it as typed,
/// before the model is read (the model here does not exist). Before, the
/// parsed number was formatted again: `--tol 1e-3` came back as `--tol
/// 0.001`, `--from 1e-3 --to 1e-4` as `--from 0.001 --to 0.0001`, `--to
/// 100000000000000000000` as `--to 1e20`, `--tol 1e0` as `--tol 1`.
#[test]
fn a_refused_value_is_quoted_as_typed() {
    let dir = tempfile::tempdir().unwrap();
    let base = REFUSED_BEFORE_READING;
    for (extra, says, not) in [
        (
            &["--tol", "1e-3"][..],
            "--tol 1e-3: applies to --method krylov",
            "0.001",
        ),
        (
            &["--method", "krylov", "--tol", "1e0"][..],
            "--tol 1e0: need 0 < tol < 1",
            "--tol 1:",
        ),
        (
            &["--from", "1e-3", "--to", "1e-4"][..],
            "--from 1e-3 --to 1e-4: need 0 < from < to (Hz)",
            "0.0001",
        ),
        (
            &["--from=-2.50", "--points", "1"][..],
            "--from -2.50: need 0 < from (Hz)",
            "-2.5:",
        ),
        (
            &["--to", "100000000000000000000"][..],
            "--to 100000000000000000000: frequencies up to 1e15 Hz are accepted",
            "--to 1e20",
        ),
        (
            &["--method", "krylov", "--max-points", "0100001"][..],
            "--max-points 0100001: must be 1 to 100000",
            "--max-points 100001",
        ),
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let out = dashpot(dir.path(), &args).refused(&[says]).no_panic();
        assert!(!out.stderr.contains(not), "{extra:?}: {}", out.stderr);
        assert!(
            !out.stderr.contains("nowhere.toml"),
            "model read: {}",
            out.stderr
        );
    }
}

/// An option the chosen method does not use is refused when given,
/// naming the option, the method it applies to and the method chosen,
/// before the model is read (the model here does not exist). Before,
/// `--tol`, `--max-points` and `--modes` were ignored in silence by the
/// direct method (the default), `--tol` and `--max-points` by fast and
/// both, `--modes` by krylov. Their defaults, and each option with its
/// own method, are accepted.
#[test]
fn an_option_the_method_does_not_use_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let base = REFUSED_BEFORE_READING;
    for (extra, says) in [
        (
            &["--tol", "1e-3"][..],
            &[
                "--tol 1e-3: applies to --method krylov",
                "--method direct (the default)",
            ][..],
        ),
        (
            &["--max-points", "5"][..],
            &[
                "--max-points 5: applies to --method krylov",
                "--method direct (the default)",
            ],
        ),
        (
            &["--modes", "3"][..],
            &[
                "--modes 3: applies to --method fast and both",
                "--method direct (the default)",
            ],
        ),
        (
            &["--method", "direct", "--modes", "3"][..],
            &[
                "--modes 3: applies to --method fast and both",
                "--method direct factors",
            ],
        ),
        (
            &["--method", "fast", "--tol", "1e-3"][..],
            &[
                "--tol 1e-3: applies to --method krylov",
                "--method fast projects",
            ],
        ),
        (
            &["--method", "both", "--max-points", "5"][..],
            &[
                "--max-points 5: applies to --method krylov",
                "--method both runs",
            ],
        ),
        (
            &["--method", "krylov", "--modes", "3"][..],
            &[
                "--modes 3: applies to --method fast and both",
                "--method krylov builds",
            ],
        ),
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        let out = dashpot(dir.path(), &args).refused(says).no_panic();
        assert!(
            !out.stderr.contains("nowhere.toml"),
            "model read: {}",
            out.stderr
        );
        assert!(
            !dir.path().join("h.json").exists(),
            "{extra:?} wrote h.json"
        );
    }
    // each with its own method gets as far as reading the model
    for extra in [
        &["--method", "krylov", "--tol", "1e-3", "--max-points", "5"][..],
        &["--method", "fast", "--modes", "3"],
        &["--method", "both", "--modes", "3"],
    ] {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        dashpot(dir.path(), &args)
            .refused(&["nowhere.toml: cannot read"])
            .no_panic();
    }
    // and the defaults never count as given
    let model = workspace("models/paper_example1.toml");
    for method in ["direct", "fast", "krylov", "both"] {
        dashpot(
            dir.path(),
            &[
                "frf", &model, "--input", "1:ux", "--output", "1:ux", "--points", "3", "--method",
                method,
            ],
        )
        .ok();
    }
}
