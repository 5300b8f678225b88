//! `dashpot tune` through the binary.
//!
//! - On an undamped SDOF (m = 2 kg, k = 50 N/m) the relative-dashpot
//!   absorber the CLI tunes is Den Hartog's optimum for μ = mc/m:
//!   frequency ratio 1/(1+μ) to 1e-3, peak |X|k/F between the fixed-point
//!   bound sqrt(1+2/μ) and 0.5 % above it (the exact H∞ optimum, Nishihara
//!   & Asami 2002, lies that close), damping ratio sqrt(3μ/(8(1+μ)³)) to
//!   3 %; the effective mass it reports is m; its direct check (sparse FRF
//!   of the assembled closed loop) agrees with the exact receptance model
//!   to 1e-9 pointwise.
//! - The written controller is read back by `dashpot certify` (stable) and
//!   holds the tuned values exactly.
//! - On a free-floating 12-mass chain (a rigid-body mode) the modal path
//!   (`--modes N`: dashpot-modal's lowest N modes, residual correction)
//!   converges to the exact path and to the direct check as N grows.
//! - Bad input: an unknown node, a missing DOF, mass ≤ 0 or above the
//!   plant's total mass, a mass so small that no design's response is a
//!   number, --check-points outside 3..=100000, a band above the modes
//!   computed: non-zero exit, a message naming it, no file written.
mod cli_common;

use cli_common::{dashpot, read_json as json, write};

const SDOF: &str = "[chain]\nmasses = [2.0]\n[[chain.link]]\na = 1\nk = 50.0\n";

/// A free-floating chain of 12 masses (1.0, 1.1, …, 2.1 kg) and 11
/// springs of 100 N/m, stiffness-proportional damping β = 1e-3: one
/// rigid-body mode, flexible modes at 0.340, 0.668, 0.985, … Hz.
fn free_chain() -> String {
    let mut t = String::from("[rayleigh]\nbeta = 1e-3\n[chain]\nmasses = [");
    t += &(0..12)
        .map(|i| format!("{:.1}", 1.0 + 0.1 * i as f64))
        .collect::<Vec<_>>()
        .join(", ");
    t += "]\n";
    for a in 1..12 {
        t += &format!("[[chain.link]]\na = {a}\nb = {}\nk = 100.0\n", a + 1);
    }
    t
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn sdof_tuning_is_den_hartog_and_the_controller_certifies() {
    let dir = tempfile::tempdir().unwrap();
    let model = write(dir.path(), "sdof.toml", SDOF);
    let (m, k) = (2.0f64, 50.0f64);
    let wp = (k / m).sqrt();
    let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
    let band = format!("{}:{}", hz(0.5 * wp), hz(1.5 * wp));
    for mu in [0.05, 0.2] {
        let ctrl = dir.path().join(format!("absorber-{mu}.toml"));
        let out_json = dir.path().join(format!("tune-{mu}.json"));
        let mass = format!("{}", mu * m);
        let stdout = dashpot()
            .arg("tune")
            .arg(&model)
            .args(["--at", "1:ux", "--mass", &mass, "--band", &band])
            .arg("-o")
            .arg(&ctrl)
            .arg("--json")
            .arg(&out_json)
            .run()
            .ok()
            .stdout;
        let doc = json(&out_json);
        assert_eq!(doc["exact"], true);
        let t = &doc["tuned"];
        assert_eq!(t["converged"], true);
        let (f_dh, z_dh, p_dh) = (
            1.0 / (1.0 + mu),
            (3.0 * mu / (8.0 * (1.0 + mu).powi(3))).sqrt(),
            (1.0 + 2.0 / mu).sqrt(),
        );
        // the targeted mode's effective mass at the attachment of an SDOF is m
        let tm = &doc["targeted_mode"];
        assert!((f(&tm["effective_mass"]) - m).abs() < 1e-10 * m, "{tm}");
        assert!((f(&tm["frequency_hz"]) - hz(wp)).abs() < 1e-10 * hz(wp));
        // the reference printed is Den Hartog's formula
        let dh = &doc["den_hartog"];
        assert!((f(&dh["frequency_ratio"]) - f_dh).abs() < 1e-12);
        assert!((f(&dh["damping_ratio"]) - z_dh).abs() < 1e-12);
        assert!((f(&dh["peak"]) * k - p_dh).abs() < 1e-9 * p_dh);
        // the tuned design: recomputed from (mc, kc, dc), not read from the
        // ratios the CLI prints
        let (mc, kc, dc) = (f(&t["mc"]), f(&t["kc"]), f(&t["dc"]));
        assert!((mc - mu * m).abs() < 1e-15);
        let ratio = (kc / mc).sqrt() / wp;
        let zeta = dc / (2.0 * mc * wp);
        let peak = f(&t["peak"]) * k;
        assert!(
            (ratio - f_dh).abs() <= 1e-3 * f_dh,
            "mu {mu}: f {ratio} vs {f_dh}"
        );
        assert!(
            peak >= p_dh * (1.0 - 1e-9) && peak <= p_dh * (1.0 + 5e-3),
            "mu {mu}: peak {peak} vs Den Hartog {p_dh}"
        );
        assert!(
            (zeta - z_dh).abs() <= 0.03 * z_dh,
            "mu {mu}: zeta {zeta} vs {z_dh}"
        );
        // untreated undamped SDOF: the band peak is the resonance (huge)
        assert!(f(&t["untreated_peak"]) > 1e3 * f(&t["peak"]));
        // the independent direct check: same |H| pointwise, same peak
        let c = &doc["check"];
        assert!(f(&c["max_pointwise_relative"]) < 1e-9, "{c}");
        assert!(f(&c["peak_relative_difference"]).abs() < 1e-4, "{c}");
        assert!(f(&c["peak_relative_difference"]) <= 1e-9, "{c}");
        assert!(stdout.contains("Den Hartog reference"), "{stdout}");

        // the controller file holds the tuned values exactly and certifies
        let spec: toml::Value = toml::from_str(&std::fs::read_to_string(&ctrl).unwrap()).unwrap();
        assert_eq!(spec["mass"][0]["mass"].as_float(), Some(mc));
        assert_eq!(spec["spring"][0]["k"].as_float(), Some(kc));
        assert_eq!(spec["dashpot"][0]["c"].as_float(), Some(dc));
        let between = spec["dashpot"][0]["between"].as_array().unwrap();
        assert_eq!(
            between[0].as_str(),
            Some("at"),
            "relative dashpot port-to-mass"
        );
        let cs = dashpot()
            .arg("certify")
            .arg(&model)
            .arg("--controller")
            .arg(&ctrl)
            .run()
            .ok()
            .stdout;
        assert!(
            cs.contains("verdict: asymptotically stable") || cs.contains("verdict: stable"),
            "{cs}"
        );
    }
}

#[test]
fn free_chain_modal_path_matches_the_exact_path() {
    let dir = tempfile::tempdir().unwrap();
    let model = write(dir.path(), "free12.toml", &free_chain());
    let run = |extra: &[&str], name: &str| {
        let j = dir.path().join(name);
        dashpot()
            .arg("tune")
            .arg(&model)
            .args(["--at", "12:ux", "--mass", "0.5", "--band", "0.25:0.5"])
            .args(extra)
            .arg("--json")
            .arg(&j)
            .run()
            .ok();
        json(&j)
    };
    // 12 DOF: exact receptances; --modes N: the rigid-body mode and N − 1
    // flexible modes from dashpot-modal with the residual correction
    let exact = run(&[], "exact.json");
    assert_eq!(exact["exact"], true);
    let ce = &exact["check"];
    assert!(f(&ce["max_pointwise_relative"]) < 1e-9, "{ce}");
    let mut last = f64::INFINITY;
    for (count, bound) in [(3, 0.5), (6, 1e-2), (9, 1e-4)] {
        let modal = run(
            &["--modes", &count.to_string()],
            &format!("modal{count}.json"),
        );
        assert_eq!(modal["exact"], false);
        for doc in [&exact, &modal] {
            // mode 2 (the first flexible one, 0.3403 Hz) is the target
            assert_eq!(doc["targeted_mode"]["index"], 2, "{}", doc["targeted_mode"]);
            assert!((f(&doc["targeted_mode"]["frequency_hz"]) - 0.340263).abs() < 1e-5);
        }
        // the modal model's error against the direct solve of the closed
        // loop falls as modes are added (measured: 0.18, 6e-3, 2e-5)
        let err = f(&modal["check"]["max_pointwise_relative"]);
        assert!(
            err < bound && err < 0.5 * last,
            "{count} modes: error {err} (previous {last})"
        );
        last = err;
        // and the tuned design converges to the exact one
        for key in ["kc", "dc", "peak"] {
            let (a, b) = (f(&exact["tuned"][key]), f(&modal["tuned"][key]));
            assert!(
                (a - b).abs() <= bound * a.abs(),
                "{count} modes, {key}: exact {a} vs modal {b}"
            );
        }
    }
    // the absorber lowers the (lightly damped) resonance peak
    assert!(f(&exact["tuned"]["peak"]) < 0.2 * f(&exact["tuned"]["untreated_peak"]));
}

#[test]
fn bad_input_is_refused_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let sdof = write(dir.path(), "sdof.toml", SDOF);
    let free12 = write(dir.path(), "free12.toml", &free_chain());
    let station = cli_common::root().join("models/station_small.toml");
    let ctrl = dir.path().join("out.toml");
    // (model, the arguments after it, what stderr must say)
    let cases = [
        // a node set names a node only when it holds one
        (
            &station,
            "--at wing1_tip:uz --mass 1 --band 0.1:0.3",
            "node set 'wing1_tip' holds 2 nodes",
        ),
        (
            &station,
            "--at wing9_tip:uz --mass 1 --band 0.1:0.3",
            "neither a node number nor a node set",
        ),
        (&sdof, "--at 99:ux --mass 0.1 --band 0.5:1.5", "node 99"),
        (&sdof, "--at 1:uz --mass 0.1 --band 0.5:1.5", "no free uz"),
        (&sdof, "--at 1:ux --mass 0 --band 0.5:1.5", "mass"),
        (&sdof, "--at 1:ux --mass -1 --band 0.5:1.5", "mass"),
        // heavier than the whole structure (2 kg), quoted as typed (was
        // `--mass 1000000000000000000000000000000 kg`)
        (
            &sdof,
            "--at 1:ux --mass 1e30 --band 0.5:1.5",
            "--mass 1e30 kg exceeds the total mass",
        ),
        (
            &sdof,
            "--at 1:ux --mass 2.5 --band 0.5:1.5",
            "--mass 2.5 kg exceeds the total mass",
        ),
        (
            &station,
            "--at 101:uz --mass 1e12 --band 0.1:0.3",
            "exceeds the total mass",
        ),
        (
            &sdof,
            "--at 1:ux --mass 0.1 --band 0.5:1.5 --check-points 100001",
            "--check-points 100001",
        ),
        (
            &sdof,
            "--at 1:ux --mass 0.1 --band 0.5:1.5 --check-points 2",
            "--check-points 2",
        ),
        // so light that every design's receptance is NaN (num-complex
        // division of |den|² ~ 1e-400): was "after -inf m/N", converged,
        // and a controller written
        (
            &sdof,
            "--at 1:ux --mass 1e-200 --band 0.5:1.5",
            "is not finite",
        ),
        // a band above 10¹⁵ Hz, as frf's grid: was "the closed-loop
        // receptance of every design tried is not finite", blaming --mass
        (
            &sdof,
            "--at 1:ux --mass 0.1 --band 0.5:1e300",
            "--band 0.5:1e300: frequencies up to 1e15 Hz are accepted",
        ),
        (
            &sdof,
            "--at 1:ux --mass 0.1 --band 0.5:2e15",
            "--band 0.5:2e15: frequencies up to 1e15 Hz are accepted",
        ),
        // three modes computed (0, 0.340, 0.668 Hz), band reaching 0.9 Hz
        (
            &free12,
            "--at 1:ux --mass 0.1 --band 0.3:0.9 --modes 3",
            "raise --modes",
        ),
    ];
    for (model, args, needle) in cases {
        dashpot()
            .arg("tune")
            .arg(model)
            .args(args.split_whitespace())
            .arg("-o")
            .arg(&ctrl)
            .run()
            .refused(&[needle]);
        assert!(!ctrl.exists(), "{args:?} wrote {}", ctrl.display());
    }
}
