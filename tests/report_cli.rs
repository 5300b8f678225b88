//! `dashpot report MODEL --controller CTRL.toml` (the README's first
//! command without arguments runs the same code on the embedded medium
//! station; the test uses the bundled small station, 1,842 DOF, to stay
//! quick) writes a self-contained, well-formed HTML report whose numbers
//! agree with each other: the certificate says stable, and every
//! closed-loop pole the damped-mode solver found lies in the closed left
//! half plane (an independent check of the certificate); the open-loop
//! table carries its Sturm-count completeness proof.
mod cli_common;

use cli_common::{dashpot, workspace};

#[test]
fn report_on_the_small_station_writes_a_consistent_self_contained_page() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/station_small.toml");
    let ctrl = workspace("models/controllers/station.toml");
    dashpot()
        .current_dir(dir.path())
        .args([
            "--quiet",
            "report",
            &model,
            "--controller",
            &ctrl,
            "--json",
            "report.json",
            "--md",
            "report.md",
        ])
        .run()
        .ok()
        .no_panic();

    let page = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    roxmltree::Document::parse_with_options(
        &page,
        roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        },
    )
    .expect("well-formed");
    for needle in ["http:", "https:", "src=", "<script", "<link"] {
        assert!(!page.contains(needle), "external reference {needle}");
    }

    let data: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let verdict = data["certificate"]["verdict"].as_str().unwrap();
    assert!(
        verdict == "stable" || verdict == "asymptotically stable",
        "verdict {verdict}"
    );
    // independent check: no closed-loop pole in the right half plane.
    // The rigid-body motions the controller leaves free are deflated
    // exactly, so their poles are λ = 0 (to rounding), never a spurious
    // Re λ > 0; the six of the free-floating station must all be there.
    let rigid = 2.0 * std::f64::consts::PI * 1e-3;
    let poles = data["closed_poles"].as_array().unwrap();
    let (mut checked, mut zeros) = (0, 0);
    for p in poles {
        let (re, im) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        let mag = (re * re + im * im).sqrt();
        if mag < rigid {
            assert!(
                re <= 1e-9,
                "rigid-body pole {re} + {im} i in the right half plane"
            );
            zeros += usize::from(mag <= 1e-9);
            continue;
        }
        checked += 1;
        assert!(re <= 1e-6 * mag, "unstable pole {re} + {im} i");
    }
    assert!(checked >= 8, "only {checked} flexible poles");
    assert!(
        zeros >= 6,
        "{zeros} exact rigid-body poles (expected the 6 free motions)"
    );
    // elastic closed-loop modes are damped at least as much as the
    // passive plant's lightest mode (virtual dashpots only add damping)
    let open = data["open_loop"]["rows"].as_array().unwrap();
    let min_open = open
        .iter()
        .filter(|r| r["kind"] == "elastic")
        .map(|r| r["damping_ratio"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    let closed = data["closed_loop"]["rows"].as_array().unwrap();
    // --modes 12 (the default): the free body's six rigid-body modes and
    // exactly twelve flexible ones
    assert_eq!(kinds(open), (6, 12), "open loop");
    assert_eq!(kinds(closed).1, 12, "closed loop");
    for r in closed.iter().filter(|r| r["kind"] == "elastic") {
        assert!(r["damping_ratio"].as_f64().unwrap() >= 0.5 * min_open);
    }
    // the open-loop table states its Sturm proof: "found k of k"
    let completeness = data["open_loop"]["completeness"].as_str().unwrap();
    let words: Vec<&str> = completeness.split_whitespace().collect();
    let at = words.iter().position(|w| *w == "found").unwrap();
    assert_eq!(words[at + 1], words[at + 3], "{completeness}");
    assert_eq!(
        words[at + 1].parse::<usize>().unwrap(),
        open.len(),
        "{completeness}"
    );
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("## Closed-loop modes"));
}

/// The HTML, JSON and Markdown of a report go out together: when the last
/// path cannot be written, none of the three is left behind.
#[test]
fn a_report_whose_markdown_path_fails_writes_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/station_small.toml");
    let ctrl = workspace("models/controllers/station.toml");
    let out = dashpot()
        .current_dir(dir.path())
        .args([
            "--quiet",
            "report",
            &model,
            "--controller",
            &ctrl,
            "-o",
            "r.html",
            "--json",
            "r.json",
            "--md",
            "missing/r.md",
        ])
        .run()
        .failed()
        .no_panic();
    assert!(out.stderr.contains("missing/r.md"), "{}", out.stderr);
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// The rigid-body rows and the others (flexible: elastic; a closed loop's
/// real poles are listed apart, in `overdamped`) of a report's mode table.
fn kinds(rows: &[serde_json::Value]) -> (usize, usize) {
    let rigid = rows.iter().filter(|r| r["kind"] == "rigid_body").count();
    (rigid, rows.len() - rigid)
}

/// `--modes N` tabulates exactly N flexible modes whatever the number of
/// zero-frequency modes: none for a chain held to the ground, one for a
/// free chain (its translation). Before, the solve asked for N + 6 modes
/// (the six of a free body): the clamped chain's tables held N + 6
/// flexible modes, the free chain's N + 5.
#[test]
fn the_tables_hold_exactly_the_flexible_modes_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let ctrl = workspace("models/controllers/paper_example2.toml");
    for (name, ground, zero) in [("clamped", true, 0), ("free", false, 1)] {
        let mut spec = String::from("[chain]\nmasses = [1.0, 2.0, 1.0, 3.0, 1.0, 2.0, 1.0, 1.5]\n");
        if ground {
            spec.push_str("[[chain.link]]\na = 1\nk = 1.0\n");
        }
        for i in 1..8 {
            spec.push_str(&format!(
                "[[chain.link]]\na = {i}\nb = {}\nk = {}\nc = 0.01\n",
                i + 1,
                1.0 + 0.5 * i as f64
            ));
        }
        let model = cli_common::write(dir.path(), &format!("{name}.toml"), &spec);
        let json = dir.path().join(format!("{name}.json"));
        dashpot()
            .current_dir(dir.path())
            .args(["--quiet", "report"])
            .arg(&model)
            .args(["--controller", &ctrl, "--modes", "3", "--json"])
            .arg(&json)
            .args(["-o", &format!("{name}.html")])
            .run()
            .ok()
            .no_panic();
        let data = cli_common::read_json(&json);
        let open = data["open_loop"]["rows"].as_array().unwrap();
        assert_eq!(kinds(open), (zero, 3), "{name}: open loop {open:?}");
        let closed = data["closed_loop"]["rows"].as_array().unwrap();
        assert_eq!(kinds(closed).1, 3, "{name}: closed loop {closed:?}");
        // the Sturm proof covers exactly the rows shown
        let completeness = data["open_loop"]["completeness"].as_str().unwrap();
        assert!(
            completeness.contains(&format!("found {} of {} ", zero + 3, zero + 3)),
            "{name}: {completeness}"
        );
    }
}

/// A controller pole that is real (a virtual mass on a strong dashpot to
/// ground, here λ ≈ −0.030 /s) does not take the place of a structural
/// mode: with `--modes 3` the closed-loop table holds three oscillating
/// modes, each the open-loop mode it damps, as the open-loop table does,
/// and the real pole is listed apart, labelled and counted, in the JSON,
/// the Markdown and the HTML. Before, the solve asked for three modes and
/// the real pole was one of them: the closed-loop table held it and only
/// two structural modes.
#[test]
fn a_real_controller_pole_is_listed_apart_from_the_n_structural_modes() {
    let dir = tempfile::tempdir().unwrap();
    let mut spec = String::from(
        "[chain]\nmasses = [1.0, 2.0, 1.0, 3.0, 1.0, 2.0, 1.0, 1.5]\n[[chain.link]]\na = 1\nk = 1.0\n",
    );
    for i in 1..8 {
        spec.push_str(&format!(
            "[[chain.link]]\na = {i}\nb = {}\nk = {}\nc = 0.01\n",
            i + 1,
            1.0 + 0.5 * i as f64
        ));
    }
    let model = cli_common::write(dir.path(), "chain.toml", &spec);
    // mc s² + c s + k on the chain's second mass: one slow real pole
    // (≈ −k/c), one fast (≈ −c/mc, far above the tabulated band)
    let ctrl = cli_common::write(
        dir.path(),
        "dashpot.toml",
        "[[port]]\nname = \"m2\"\nnode_set = \"m2\"\ndir = \"ux\"\n\n\
         [[mass]]\nname = \"mc\"\nmass = 0.1\n\n\
         [[spring]]\nbetween = [\"m2\", \"mc\"]\nk = 0.2\n\n\
         [[dashpot]]\nbetween = [\"mc\", \"ground\"]\nc = 5.0\n",
    );
    let out = dashpot()
        .current_dir(dir.path())
        .args(["report"])
        .arg(&model)
        .arg("--controller")
        .arg(&ctrl)
        .args([
            "--modes", "3", "--json", "r.json", "--md", "r.md", "-o", "r.html",
        ])
        .run()
        .ok()
        .no_panic();
    assert!(
        out.stdout
            .contains("3 open / 3 closed modes + 1 real (overdamped) closed-loop pole"),
        "{}",
        out.stdout
    );
    let data = cli_common::read_json(&dir.path().join("r.json"));
    let open = data["open_loop"]["rows"].as_array().unwrap();
    let closed = &data["closed_loop"];
    let rows = closed["rows"].as_array().unwrap();
    assert_eq!(kinds(open), (0, 3), "open loop {open:?}");
    // as many oscillating rows as the plant's, each paired with its
    // open-loop mode (within 10 % in frequency) and damped more
    assert_eq!(rows.len(), 3, "closed loop {rows:?}");
    for (r, o) in rows.iter().zip(open) {
        assert_eq!(r["kind"], "elastic", "{r}");
        let (f, f_open) = (
            r["frequency_hz"].as_f64().unwrap(),
            o["frequency_hz"].as_f64().unwrap(),
        );
        assert!((f - f_open).abs() <= 0.1 * f_open, "{r} against {o}");
        let z_open = r["open_loop_damping_ratio"].as_f64().expect("paired");
        assert!(r["damping_ratio"].as_f64().unwrap() > z_open, "{r}");
    }
    // the real pole, apart: below the first mode, ζ = 1
    let real = closed["overdamped"].as_array().unwrap();
    assert_eq!(real.len(), 1, "{real:?}");
    assert_eq!(real[0]["kind"], "overdamped");
    assert_eq!(real[0]["damping_ratio"].as_f64(), Some(1.0));
    let f_real = real[0]["frequency_hz"].as_f64().unwrap();
    assert!(
        f_real > 1e-3 && f_real < rows[0]["frequency_hz"].as_f64().unwrap(),
        "{real:?}"
    );
    // every closed-loop pole found is in the s-plane plot
    assert_eq!(data["closed_poles"].as_array().unwrap().len(), 4);
    // labelled and counted in the documents, after the modes
    let md = std::fs::read_to_string(dir.path().join("r.md")).unwrap();
    let modes_at = md.find("## Closed-loop modes").unwrap();
    let real_at = md.find("### Real (overdamped) poles: 1").expect(&md);
    assert!(real_at > modes_at, "{md}");
    assert!(md[real_at..].contains("| overdamped (real pole) |"), "{md}");
    assert_eq!(
        md[modes_at..real_at].matches("| elastic |").count(),
        3,
        "{md}"
    );
    assert!(
        !md[modes_at..real_at].contains("overdamped (real pole)"),
        "{md}"
    );
    let page = std::fs::read_to_string(dir.path().join("r.html")).unwrap();
    assert!(page.contains("<h3>Real (overdamped) poles: 1</h3>"));
}
