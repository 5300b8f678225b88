//! A user's walk through `simulate`, `frf`, `tune`, `modes` and `report`:
//! the rough edges found, each pinned by the run that showed it.
//!
//! - `simulate --csv FILE/sub` (a CSV folder below a file) was refused
//!   only once the model was built, as "FILE/sub: Not a directory",
//!   without naming `--csv`.
//! - A scenario that records or loads a node the model does not have
//!   said "node 7 has no free translation" / "(unknown or fixed)"; it now
//!   says the node does not exist.
//! - The digital form's energy audit with average acceleration (the
//!   bundled `paper_example1_digital.toml`) printed a balance error of
//!   15 % of the initial energy: a false alarm of the audit.
//! - `frf --method fast` on a model with fewer DOF than `--modes` warned
//!   that the result is not accurate above the highest kept mode and to
//!   raise `--modes`, although the basis holds every mode (exact).
//! - `modes --vtu` stopped by a signal left the shapes written so far, a
//!   half-written temporary file and the folder it made.
mod cli_common;

use cli_common::{file_names, run, workspace, write};

const DECAY: &str = "[time]\ndt = 0.01\nduration = 0.1\n[[case]]\nname = \"a\"\n";

#[test]
fn a_csv_folder_below_a_file_is_refused_by_name_before_the_model_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let scen = write(dir.path(), "s.toml", DECAY);
    write(dir.path(), "notes.txt", "mine");
    let csv = dir.path().join("notes.txt").join("h");
    // a model that does not exist: the output check comes first
    run([
        "simulate",
        "nowhere.toml",
        "--scenario",
        scen.to_str().unwrap(),
        "-o",
        dir.path().join("a.mcap").to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ])
    .refused(&["--csv", "notes.txt is a file, not a folder"])
    .no_panic();
    assert_eq!(file_names(dir.path()), ["notes.txt", "s.toml"]);
}

#[test]
fn a_scenario_naming_a_node_the_model_lacks_says_it_does_not_exist() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    let out = dir.path().join("a.mcap");
    let recorded = write(
        dir.path(),
        "rec.toml",
        &format!("[output]\nnodes = [7]\n{DECAY}"),
    );
    let loaded = write(
        dir.path(),
        "load.toml",
        &format!("{DECAY}[[case.force]]\nnode = 7\ndir = \"ux\"\nfunction = \"constant\"\n"),
    );
    let fixed = write(
        dir.path(),
        "fixed.toml",
        &format!("{DECAY}[[case.force]]\nnode = 1\ndir = \"uz\"\nfunction = \"constant\"\n"),
    );
    for (scen, line, says) in [
        (&recorded, 2, "node 7 does not exist in the model"),
        (&loaded, 7, "node 7 does not exist in the model"),
        (&fixed, 7, "node 1 has no free DOF uz"),
    ] {
        let at = format!("{}:{line}: {says}", scen.display());
        run([
            "simulate",
            &model,
            "--scenario",
            scen.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .refused(&[&at])
        .no_panic();
    }
    assert!(!out.exists());
}

/// The numbers after `key` on the `case …` line of `simulate`'s stdout.
fn energy(stdout: &str, key: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("case "))
        .unwrap_or_else(|| panic!("no case line in {stdout}"));
    let rest = &line[line
        .find(&format!(" {key} "))
        .unwrap_or_else(|| panic!("no {key} in {line}"))
        + key.len()
        + 2..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn the_bundled_digital_scenario_closes_its_energy_balance() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.mcap");
    let r = run([
        "-q",
        "simulate",
        &workspace("models/paper_example1.toml"),
        "--controller",
        &workspace("models/controllers/paper_example1.toml"),
        "--scenario",
        &workspace("models/scenarios/paper_example1_digital.toml"),
        "-o",
        out.to_str().unwrap(),
    ])
    .ok();
    // x(0) = 0.1 m on k = 1 N/m: E0 = 5e-3 J
    let e0 = 0.5 * 0.1f64 * 0.1;
    let balance = energy(&r.stdout, "balance error");
    assert!(balance.abs() < 1e-10 * e0, "{}", r.stdout);
    // what the sampled controller exchanges is accounted, not lost: the
    // plant's energy went to the controller (input < 0) and to the hold
    let input = energy(&r.stdout, "input");
    let numerical = energy(&r.stdout, "numerical");
    assert!(input < -0.9 * e0 && numerical != 0.0, "{}", r.stdout);
}

#[test]
fn the_fast_method_does_not_warn_about_modes_a_small_model_does_not_have() {
    let model = workspace("models/paper_example2.toml");
    // 2 DOF, 40 modes asked for: the basis is the whole space
    let r = run([
        "frf", &model, "--input", "1:ux", "--output", "2:ux", "--method", "both", "--from", "0.01",
        "--to", "10", "--points", "30",
    ])
    .ok();
    assert!(!r.stderr.contains("highest kept mode"), "{}", r.stderr);
    // and it is exact there: fast against direct at rounding
    let line = r
        .stdout
        .lines()
        .find(|l| l.starts_with("fast vs direct"))
        .unwrap_or_else(|| panic!("{}", r.stdout));
    let err: f64 = line
        .split("= ")
        .nth(1)
        .and_then(|s| s.split(';').next())
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(err < 1e-12, "{line}");
    // a model with more modes than the basis still gets the warning
    run([
        "frf",
        &workspace("models/station_small.toml"),
        "--input",
        "lab_end:uz",
        "--output",
        "lab_end:uz",
        "--method",
        "fast",
        "--modes",
        "12",
        "--to",
        "5",
        "--points",
        "10",
    ])
    .ok()
    .says(&["above the highest kept mode"]);
}

#[cfg(unix)]
#[test]
fn a_terminated_mode_shape_export_leaves_nothing_behind() {
    use std::os::unix::process::ExitStatusExt;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    // 60 shapes of the small station, written to temporary names and
    // renamed into place together: the run is stopped (SIGSTOP) once the
    // first is there, sent SIGTERM and continued, so the signal lands
    // mid-set
    let mut child = cli_common::dashpot()
        .current_dir(dir.path())
        .args([
            "-q",
            "modes",
            &workspace("models/station_small.toml"),
            "--count",
            "60",
            "--vtu",
            "shapes/mode",
            "--json",
            "modes.json",
        ])
        .spawn_quiet();
    let pid = child.id().to_string();
    let first = dir
        .path()
        .join("shapes")
        .join(format!(".mode-001.vtu.tmp-{pid}"));
    let t0 = Instant::now();
    while !first.exists() {
        assert!(t0.elapsed() < Duration::from_secs(300), "no {first:?}");
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(1));
    }
    for sig in ["-STOP", "-TERM", "-CONT"] {
        let sent = std::process::Command::new("kill")
            .args([sig, &pid])
            .status()
            .unwrap();
        assert!(sent.success(), "kill {sig}");
    }
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(15), "{status:?}");
    let left = file_names(dir.path());
    assert!(
        left.is_empty(),
        "left behind: {left:?} {:?}",
        file_names(&dir.path().join("shapes"))
    );
}

/// A scenario with one case `kick` loading node 1 by `table` from `file`.
fn table_scenario(dir: &std::path::Path, file: &str) -> std::path::PathBuf {
    write(
        dir,
        "table.toml",
        &format!(
            "[time]\ndt = 0.01\nduration = 0.1\n[[case]]\nname = \"kick\"\n\
             [[case.force]]\nnode = 1\ndir = \"ux\"\nfunction = \"table\"\nfile = \"{file}\"\n"
        ),
    )
}

#[test]
fn a_time_table_that_cannot_be_used_is_named_with_the_scenario_line_and_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    let out = dir.path().join("a.mcap");
    let sim = |scen: &std::path::Path| {
        run([
            "simulate",
            &model,
            "--scenario",
            scen.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
    };
    // a missing table: before, only "nowhere.csv: cannot read"
    let scen = table_scenario(dir.path(), "nowhere.csv");
    let at = format!("{}:10: file = \"nowhere.csv\": cannot read", scen.display());
    sim(&scen).refused(&[&at, "nowhere.csv"]).no_panic();
    // a NaN in the table: before, "non-finite entry at position 4"
    write(dir.path(), "nan.csv", "t,value\n0,1\n0.5,nan\n");
    let scen = table_scenario(dir.path(), "nan.csv");
    let at = format!("{}:10: time table ", scen.display());
    sim(&scen)
        .refused(&[&at, "nan.csv:3: `0.5,nan`: time and value must be finite"])
        .no_panic();
    assert!(!out.exists());
}

#[test]
fn a_diverging_run_names_its_case_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "big.csv", "t,value\n0,1\n0.05,1e308\n");
    let scen = table_scenario(dir.path(), "big.csv");
    run([
        "simulate",
        &workspace("models/paper_example1.toml"),
        "--scenario",
        scen.to_str().unwrap(),
        "-o",
        dir.path().join("a.mcap").to_str().unwrap(),
        "--csv",
        dir.path().join("csv").to_str().unwrap(),
    ])
    .refused(&["the response became non-finite", "in case `kick`"])
    .no_panic();
    assert_eq!(file_names(dir.path()), ["big.csv", "table.toml"]);
}

#[test]
fn a_modal_request_that_cannot_be_met_is_refused_by_its_option_before_the_model_is_read() {
    // the model does not exist: the request is checked first, by option
    // (before: "MODEL: modal solve failed: invalid modal request: …",
    // after reading and assembling the model)
    for (args, says) in [
        (&["--count", "0"][..], "--count 0: ask for at least 1 mode"),
        (&["--min-freq", "-1"][..], "--min-freq -1: must be a finite"),
        // quoted as typed (was `--max-freq NaN`, the parsed value's
        // formatting)
        (
            &["--max-freq", "nan"][..],
            "--max-freq nan: must be a finite",
        ),
        (
            &["--min-freq", "1", "--max-freq", "0.5"][..],
            "--min-freq 1 --max-freq 0.5: empty band",
        ),
        (
            &["--block", "0"][..],
            "--block 0: the block size must be at least 1",
        ),
    ] {
        let r = run(["modes", "nowhere.toml"].iter().chain(args))
            .refused(&[says])
            .no_panic();
        assert!(!r.stderr.contains("nowhere.toml"), "{}", r.stderr);
    }
}

#[test]
fn an_unknown_channel_label_lists_the_labels_there_are() {
    let model = workspace("models/paper_example1.toml");
    let ctrl = workspace("models/controllers/paper_example1.toml");
    // `simulate` records the sensor `m.d` as the column `m_d`; before, the
    // message said only "1 sensors"
    run([
        "frf",
        &model,
        "--controller",
        &ctrl,
        "--input",
        "m",
        "--output",
        "m_d",
    ])
    .refused(&[
        "--output m_d: no sensor is labelled 'm_d'",
        "1 sensor: m.d)",
    ])
    .no_panic();
    run([
        "frf",
        &model,
        "--controller",
        &ctrl,
        "--input",
        "f",
        "--output",
        "m.d",
    ])
    .refused(&["--input f: no actuator is labelled 'f'", "1 actuator: m)"])
    .no_panic();
    run(["frf", &model, "--input", "f", "--output", "1:ux"])
        .refused(&["the model has no actuators; they come with --controller"])
        .no_panic();
    // and the label listed is the one that works
    run([
        "frf",
        &model,
        "--controller",
        &ctrl,
        "--input",
        "m",
        "--output",
        "m.d",
        "--points",
        "3",
    ])
    .ok();
}

#[test]
fn an_unknown_node_set_or_actuator_in_a_scenario_lists_the_known_ones() {
    let dir = tempfile::tempdir().unwrap();
    let model = workspace("models/paper_example1.toml");
    let out = dir.path().join("a.mcap");
    let sets = write(
        dir.path(),
        "sets.toml",
        &format!("[output]\nnode_sets = [\"tip\"]\n{DECAY}"),
    );
    let act = write(
        dir.path(),
        "act.toml",
        &format!("{DECAY}[[case.actuator]]\nname = \"f\"\nfunction = \"step\"\n"),
    );
    let sim = |scen: &std::path::Path, ctrl: Option<&str>| {
        let mut args = vec![
            "simulate".to_string(),
            model.clone(),
            "--scenario".into(),
            scen.display().to_string(),
            "-o".into(),
            out.display().to_string(),
        ];
        if let Some(c) = ctrl {
            args.extend(["--controller".to_string(), workspace(c)]);
        }
        run(args)
    };
    let at = format!(
        "{}:2: unknown node set `tip` (node sets: all, m1)",
        sets.display()
    );
    sim(&sets, None).refused(&[&at]).no_panic();
    let at = format!(
        "{}:7: unknown actuator `f` (the model has none; actuators come with --controller)",
        act.display()
    );
    sim(&act, None).refused(&[&at]).no_panic();
    let at = format!("{}:7: unknown actuator `f` (actuators: m)", act.display());
    sim(&act, Some("models/controllers/paper_example1.toml"))
        .refused(&[&at])
        .no_panic();
    assert!(!out.exists());
}

#[test]
fn an_output_named_as_another_format_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).display().to_string();
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl = workspace("models/controllers/paper_example1.toml");
    let scen = workspace("models/scenarios/paper_example1_free_decay.toml");
    let frf = |extra: &[String]| {
        let mut a: Vec<String> = ["frf", &ex1, "--input", "1:ux", "--output", "1:ux"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend(extra.iter().cloned());
        run(a)
    };
    // the two files of frf swapped: each was written in the other's format
    frf(&["--csv".into(), p("h.json"), "--json".into(), p("h.csv")])
        .refused(&[
            "--csv",
            "h.json: writes CSV, not a .json file; give it the extension .csv",
        ])
        .no_panic();
    frf(&["--json".into(), p("h.csv")])
        .refused(&["--json", "h.csv: writes JSON, not a .csv file"])
        .no_panic();
    run(["simulate", &ex1, "--scenario", &scen, "-o", &p("run.csv")])
        .refused(&["-o", "run.csv: writes an MCAP file, not a .csv file"])
        .no_panic();
    run([
        "tune",
        &ex1,
        "--at",
        "1:ux",
        "--mass",
        "0.05",
        "--band",
        "0.1:0.3",
        "-o",
        &p("c.json"),
    ])
    .refused(&[
        "-o",
        "c.json: writes a controller spec (TOML), not a .json file",
    ])
    .no_panic();
    run(["modes", &ex1, "--json", &p("m.toml")])
        .refused(&["--json", "m.toml: writes JSON"])
        .no_panic();
    run(["report", &ex1, "--controller", &ctrl, "-o", &p("r.md")])
        .refused(&["-o", "r.md: writes an HTML report, not a .md file"])
        .no_panic();
    run([
        "report",
        &ex1,
        "--controller",
        &ctrl,
        "-o",
        &p("r.html"),
        "--md",
        &p("r.html2"),
        "--json",
        &p("r.json"),
    ])
    .ok();
    assert_eq!(file_names(dir.path()), ["r.html", "r.html2", "r.json"]);
}

#[test]
fn a_tuned_peak_on_the_band_edge_is_called_out() {
    let model = workspace("models/station_small.toml");
    let tune = |band: &str| {
        run([
            "-q",
            "tune",
            &model,
            "--at",
            "lab_end:uz",
            "--mass",
            "50",
            "--band",
            band,
            "--topology",
            "grounded",
            "--modes",
            "60",
        ])
        .ok()
    };
    // free-free: from 0.05 Hz the rigid-body mass line tops the band, at
    // its lower edge, whatever the absorber does
    let r = tune("0.05:0.5");
    assert!(
        r.stdout.contains("at 0.050000 Hz")
            && r.stdout
                .contains("note: the band peak lies on the band's lower edge"),
        "{}",
        r.stdout
    );
    // around the targeted mode (0.416 Hz) the peak is the mode's: no note
    let r = tune("0.4:0.43");
    assert!(!r.stdout.contains("band's lower edge"), "{}", r.stdout);
    assert!(!r.stdout.contains("band's upper edge"), "{}", r.stdout);
}

#[test]
fn a_band_without_modes_is_named_as_typed() {
    // `{}` of 1e-320 printed a 320-digit decimal in the message
    let r = run([
        "tune",
        &workspace("models/paper_example1.toml"),
        "--at",
        "1:ux",
        "--mass",
        "0.1",
        "--band",
        "1e-320:1e-310",
    ])
    .refused(&[
        "--band 1e-320:1e-310 Hz contains none of the 1 flexible modes computed (0.159155 Hz)",
    ])
    .no_panic();
    assert!(r.stderr.len() < 300, "{}", r.stderr);
}
