//! Options every command shares, and output paths that cannot be written:
//! refused with a message, nothing left behind.
mod cli_common;
use cli_common::{run, workspace};

#[test]
fn thread_counts_outside_one_to_256_are_refused_before_any_work() {
    let model = workspace("models/paper_example1.toml");
    for bad in ["0", "5000", "100000"] {
        run(["--threads", bad, "info", &model])
            .refused(&["--threads"])
            .no_panic();
    }
    run(["--threads", "1", "info", &model]).ok();
}

/// `--json DIR` where DIR is an existing directory: the finished
/// temporary file cannot be renamed onto it, and must not stay behind.
#[test]
fn a_json_path_that_is_a_directory_fails_and_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("out.json");
    std::fs::create_dir(&target).unwrap();
    let model = workspace("models/paper_example1.toml");
    let t = target.to_str().unwrap();
    run(["-q", "info", &model, "--json", t]).failed().no_panic();
    run(["-q", "modes", &model, "--count", "1", "--json", t])
        .failed()
        .no_panic();
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "out.json")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// `report --frf-points` takes 2 to 100000 (0 and 1 were silently 2).
#[test]
fn report_frf_points_outside_two_to_100000_are_refused() {
    for bad in ["0", "1", "100001"] {
        run(["report", "--frf-points", bad])
            .refused(&["--frf-points"])
            .no_panic();
    }
}

/// An output file in a folder that does not exist, or that is a folder:
/// refused before the model is loaded or anything computed (nothing on
/// stdout: no table, no response, no report line), for every command that
/// writes one. Before, `modes`, `frf`, `tune`, `certify` and `report`
/// failed only when writing, after the whole solve.
#[test]
fn output_files_in_missing_folders_are_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let small = workspace("models/station_small.toml");
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl = workspace("models/controllers/station.toml");
    let missing = dir.path().join("missing");
    let m = |name: &str| missing.join(name).to_string_lossy().into_owned();
    let a_dir = dir.path().to_string_lossy().into_owned();
    let (json, csv, html, md, toml) =
        (m("x.json"), m("x.csv"), m("r.html"), m("r.md"), m("c.toml"));
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["info", &small, "--json", &json], "--json"),
        (
            vec!["modes", &small, "--count", "3", "--json", &json],
            "--json",
        ),
        (
            vec!["modes", &small, "--count", "3", "--json", &a_dir],
            "is a directory",
        ),
        (
            vec!["modes", &small, "--damped", "--count", "2", "--json", &json],
            "--json",
        ),
        (
            vec![
                "frf", &small, "--input", "1:uz", "--output", "1:uz", "--csv", &csv,
            ],
            "--csv",
        ),
        (
            vec![
                "frf", &small, "--input", "1:uz", "--output", "1:uz", "--json", &json,
            ],
            "--json",
        ),
        (
            vec![
                "tune", &ex1, "--at", "1:ux", "--mass", "0.1", "--band", "0.05:0.3", "-o", &toml,
            ],
            "-o",
        ),
        (
            vec!["certify", &small, "--controller", &ctrl, "--json", &json],
            "--json",
        ),
        (
            vec!["report", &small, "--controller", &ctrl, "-o", &html],
            "-o",
        ),
        (
            vec!["report", &small, "--controller", &ctrl, "--md", &md],
            "--md",
        ),
    ];
    for (args, flag) in cases {
        let r = run(std::iter::once("-q").chain(args.iter().copied()))
            .refused(&[flag])
            .no_panic();
        assert!(
            r.stderr.contains("does not exist") || r.stderr.contains("is a directory"),
            "{args:?}: {}",
            r.stderr
        );
        assert!(
            r.stdout.is_empty(),
            "{args:?} ran before failing: {}",
            r.stdout
        );
    }
    assert!(!missing.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// `-v` shows more than the default: the solvers' debug lines (here the
/// Lanczos run's per-restart residual line). Before, `-v` meant "info",
/// which the default already showed for the dashpot crates.
#[test]
fn verbose_adds_the_solvers_debug_lines() {
    let model = workspace("models/station_small.toml");
    let plain = run(["modes", &model, "--count", "3"]).ok();
    let verbose = run(["-v", "modes", &model, "--count", "3"]).ok();
    let line = "worst wanted residual";
    assert!(!plain.stderr.contains(line), "{}", plain.stderr);
    assert!(verbose.stderr.contains(line), "{}", verbose.stderr);
    // the default's progress lines stay in both
    for r in [&plain, &verbose] {
        assert!(r.stderr.contains("ordered in"), "{}", r.stderr);
    }
}
