//! `dashpot modes MODEL --controller CTRL.toml --damped` through the binary:
//! on paper Example 1 (m = 1, k = 1; virtual absorber mc = 0.5, kc = 10,
//! dc = 0.3 to virtual ground; Eq. 32) the modal JSON carries, per mode,
//! `real`, `imag`, `damping_ratio`, and they are the roots of the
//! characteristic polynomial
//! `det(λ²Mt + λDt + Kt) = (mλ² + k + kc)(mc λ² + dc λ + kc) − kc²`
//! (solved here independently, by the eigenvalues of its companion
//! matrix). Bad combinations of options are refused with a message.
mod cli_common;
mod frequency_common;

use cli_common::{dashpot, read_json, run, workspace as root};
use faer::c64;
use frequency_common::roots;

/// `dashpot modes MODEL --controller CTRL --damped --count N --json`
/// (paths relative to the workspace), asserted to succeed; the JSON.
fn damped_modes_json(model: &str, controller: &str, count: usize) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("modes.json");
    dashpot()
        .args([
            "modes",
            &root(model),
            "--controller",
            &root(controller),
            "--damped",
        ])
        .args(["--count", &count.to_string(), "--json"])
        .arg(&json)
        .run()
        .ok();
    read_json(&json)
}

#[test]
fn example1_damped_closed_loop_modes_are_the_characteristic_roots() {
    let doc = damped_modes_json(
        "models/paper_example1.toml",
        "models/controllers/paper_example1.toml",
        2,
    );
    assert_eq!(doc["dof"], 2);
    assert_eq!(doc["controller_dof"], 1);
    assert_eq!(doc["damped"], true);
    let modes = doc["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);

    // (λ² + 11)(0.5 λ² + 0.3 λ + 10) − 100
    let (m, k, mc, kc, dc) = (1.0, 1.0, 0.5, 10.0, 0.3);
    let poly = [
        m * mc,
        m * dc,
        m * kc + (k + kc) * mc,
        (k + kc) * dc,
        (k + kc) * kc - kc * kc,
    ];
    let mut want: Vec<c64> = roots(&poly).into_iter().filter(|z| z.im > 0.0).collect();
    want.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    assert_eq!(want.len(), 2, "two oscillatory pairs expected: {want:?}");
    for (mode, w) in modes.iter().zip(&want) {
        let re = mode["real"].as_f64().unwrap();
        let im = mode["imag"].as_f64().unwrap();
        let zeta = mode["damping_ratio"].as_f64().unwrap();
        let got = c64::new(re, im);
        assert!(
            (got - w).norm() < 1e-10 * w.norm(),
            "pole {got} vs root {w}"
        );
        assert!((zeta + w.re / w.norm()).abs() < 1e-10, "zeta {zeta}");
        let omega = mode["omega_rad_s"].as_f64().unwrap();
        assert!((omega - w.norm()).abs() < 1e-10 * w.norm());
        assert!(re < 0.0, "closed loop is asymptotically stable (dc > 0)");
        assert_eq!(mode["kind"], "oscillatory");
    }
    // 4 eigenvalues in a 2-DOF problem: the Krylov space is the whole space
    let status = doc["info"]["solver"]["status"].as_str().unwrap();
    assert!(status == "Exhausted" || status == "Converged", "{status}");
    let statement = doc["completeness"]["statement"].as_str().unwrap();
    assert!(!statement.contains("NOT CONVERGED"), "{statement}");
}

#[test]
fn damped_option_combinations_are_refused_with_a_message() {
    // --controller without --damped: a usage error
    run([
        "modes",
        &root("models/paper_example1.toml"),
        "--controller",
        &root("models/controllers/paper_example1.toml"),
    ])
    .refused(&["--damped"]);
    // a frequency band is not a damped-mode selection
    run([
        "modes",
        &root("models/paper_example1.toml"),
        "--damped",
        "--max-freq",
        "1",
    ])
    .refused(&["--count"])
    .no_panic();
    // --block sizes the undamped Lanczos blocks; TOAR has none (it was
    // ignored in silence), refused before the model is read
    let r = run(["modes", "nowhere.toml", "--damped", "--block", "4"])
        .refused(&[
            "--block 4: applies to the undamped Lanczos solver",
            "--damped uses TOAR",
        ])
        .no_panic();
    assert!(!r.stderr.contains("nowhere.toml"), "{}", r.stderr);
    // its default is no option given
    run([
        "-q",
        "modes",
        &root("models/paper_example1.toml"),
        "--damped",
        "--count",
        "1",
    ])
    .ok();
}

/// The free-floating small station closed with the bundled controller
/// (absorbers and dashpots to virtual ground at the wing roots): the six
/// rigid motions are deflated exactly, so six poles are exactly λ = 0 and
/// labelled rigid body, the certificate's null-space test accepted all six,
/// and no mode — in particular no rigid-body artefact — has Re λ > 0.
#[test]
fn free_floating_station_reports_exact_rigid_poles_and_no_unstable_artefacts() {
    let doc = damped_modes_json(
        "models/station_small.toml",
        "models/controllers/station.toml",
        14,
    );
    let defl = &doc["rigid_body_deflation"];
    assert_eq!(defl["motions"], 6, "{defl}");
    assert_eq!(defl["coupled"], true, "dashpots to ground couple: {defl}");
    let modes = doc["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 14);
    let zeros = modes
        .iter()
        .filter(|m| m["real"] == 0.0 && m["imag"] == 0.0)
        .collect::<Vec<_>>();
    assert_eq!(zeros.len(), 6);
    assert!(zeros.iter().all(|m| m["rigid_body"] == true));
    for m in modes {
        let (re, w) = (
            m["real"].as_f64().unwrap(),
            m["omega_rad_s"].as_f64().unwrap(),
        );
        assert!(re <= 1e-12 * w, "Re λ = {re} > 0 in {m}");
        assert!(m["backward_error"].as_f64().unwrap() < 1e-10, "{m}");
    }
    // elastic modes are not labelled rigid
    assert!(modes
        .iter()
        .filter(|m| m["rigid_body"] == false)
        .all(|m| m["frequency_hz"].as_f64().unwrap() > 1e-3));
}

/// The undamped 1-DOF plant (m = k = 1, Re λ = 0): ζ was printed as
/// `-0.0000e0` and written as `-0.0`, and the completeness line spoke of
/// "the 1 modes reported are".
#[test]
fn an_undamped_mode_has_a_damping_ratio_of_plus_zero_and_one_mode_is_singular() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("d.json");
    let r = dashpot()
        .args([
            "-q",
            "modes",
            &root("models/paper_example1.toml"),
            "--damped",
            "--count",
            "5",
            "--json",
        ])
        .arg(&json)
        .run()
        .ok();
    assert!(!r.stdout.contains("-0.0000e0"), "{}", r.stdout);
    assert!(
        r.stdout.contains("the 1 mode reported is exact"),
        "{}",
        r.stdout
    );
    let doc = read_json(&json);
    let zeta = doc["modes"][0]["damping_ratio"].as_f64().unwrap();
    assert!(zeta == 0.0 && zeta.is_sign_positive(), "ζ = {zeta:?}");
}

/// A solve that fails writes no JSON: exit 1, the reason on stderr, and
/// neither a new file nor a replaced one. Before, `modes --damped --json F`
/// wrote the document of the modes that had converged, then exited 1 (an
/// earlier good F was replaced by it). The small station's 10 lowest
/// damped modes need a restart, so `--max-restarts 0` makes TOAR give up;
/// the undamped solve fails the same way (Lanczos needs restarts too).
#[test]
fn a_solve_that_does_not_converge_writes_no_json() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("modes.json");
    let model = root("models/station_small.toml");
    let solve = |damped: bool| {
        let mut args = vec!["-q", "modes", model.as_str(), "--count", "10"];
        if damped {
            args.push("--damped");
        }
        dashpot()
            .args(args)
            .args(["--max-restarts", "0", "--json"])
            .arg(&json)
            .run()
    };
    solve(true)
        .refused(&[
            "the damped-mode solve did not converge within 0 restarts (--max-restarts)",
            "modes.json not written",
        ])
        .no_panic();
    assert_eq!(cli_common::file_names(dir.path()), Vec::<String>::new());
    // an earlier result stays as it was
    std::fs::write(&json, "{\"earlier\": true}\n").unwrap();
    for damped in [true, false] {
        // both name the option that raises the budget
        solve(damped)
            .refused(&["did not converge", "0 restarts", "--max-restarts"])
            .no_panic();
        assert_eq!(
            std::fs::read_to_string(&json).unwrap(),
            "{\"earlier\": true}\n",
            "damped: {damped}"
        );
        assert_eq!(cli_common::file_names(dir.path()), vec!["modes.json"]);
    }
    // with the default budget the same request succeeds and writes it
    dashpot()
        .args([
            "-q",
            "modes",
            model.as_str(),
            "--count",
            "10",
            "--damped",
            "--json",
        ])
        .arg(&json)
        .run()
        .ok();
    assert_eq!(read_json(&json)["modes"].as_array().unwrap().len(), 10);
}

/// `dashpot modes MODEL [--damped] --count N --json` on a bundled model;
/// the JSON.
fn modes_json(model: &str, count: usize, damped: bool) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("modes.json");
    let mut cmd = dashpot().args(["modes", &root(model), "--count", &count.to_string()]);
    if damped {
        cmd = cmd.arg("--damped");
    }
    cmd.arg("--json").arg(&json).run().ok();
    read_json(&json)
}

/// The medium station (99,534 DOF, free-floating) has Rayleigh damping
/// `D = βK` only, so every underdamped root of `λ² + βω²λ + ω² = 0` has
/// `|λ| = ω` exactly: the damped solver's frequencies must be the
/// undamped solver's (Sturm-proven, residuals ≤ 1e-8). With the
/// linearization scaled by γ = 80 rad/s (a floor meant for rigid motions
/// that are not deflated; the wanted |λ| are 0.27–1.8 rad/s) the lowest
/// flexible frequency was off by 2.5·10⁻³; scaled by σ it is within
/// 2·10⁻⁴. And whatever the accuracy, each mode's reported error estimate
/// (the distance of the Ritz value from the Rayleigh functional, an
/// estimate, not a bound) must be the size of its actual error: within a
/// factor 2 of covering it.
#[test]
fn medium_station_damped_frequencies_are_the_undamped_ones() {
    let model = "models/station_medium.toml";
    let undamped = modes_json(model, 20, false);
    let damped = modes_json(model, 20, true);
    let modes = |d: &serde_json::Value| -> Vec<serde_json::Value> {
        d["modes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|m| m["rigid_body"] == false)
            .cloned()
            .collect()
    };
    let (u, d) = (modes(&undamped), modes(&damped));
    assert_eq!(u.len(), 14, "14 flexible undamped modes");
    assert_eq!(d.len(), 14, "14 flexible damped modes");
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut worst = 0.0f64;
    for (i, (mu, md)) in u.iter().zip(&d).enumerate() {
        let fu = mu["frequency_hz"].as_f64().unwrap();
        let fd = md["frequency_hz"].as_f64().unwrap();
        let estimate = md["error_estimate"].as_f64().unwrap();
        let err = (fd - fu).abs() * two_pi;
        assert!(
            // (+ 1e-7 ω: the undamped reference's own relative error)
            err <= 2.0 * estimate + 1e-7 * fu * two_pi,
            "mode {i}: |ω_damped − ω| = {err:.3e} rad/s, estimate {estimate:.3e}"
        );
        worst = worst.max((fd - fu).abs() / fu);
    }
    assert!(
        worst < 1e-3,
        "damped frequencies off the undamped ones by up to {worst:.2e}"
    );
}
