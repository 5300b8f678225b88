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

/// A negative number given to an option is refused by that option's own
/// check, which names it: `--count -3` is not a `usize`, `--min-freq -1`
/// is below 0 Hz, `--mass -0.05` is not a positive mass. Before, clap
/// took `-3` for an unknown flag: `unexpected argument '-3' found`, with a
/// tip (`use '-- -3'`) that does not work for an option.
#[test]
fn a_negative_number_is_refused_by_its_options_own_check() {
    let small = workspace("models/station_small.toml");
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl1 = workspace("models/controllers/paper_example1.toml");
    let cases: Vec<(Vec<&str>, &[&str])> = vec![
        (
            vec!["modes", &small, "--count", "-3"],
            &["invalid value '-3' for '--count <N>'"],
        ),
        (
            vec!["modes", &small, "--min-freq", "-1"],
            &["min-freq", "≥ 0 Hz", "-1"],
        ),
        (
            vec![
                "frf", &ex1, "--input", "1:ux", "--output", "1:ux", "--from", "-1",
            ],
            &["--from -1"],
        ),
        (
            vec![
                "tune",
                &ex1,
                "--at",
                "1:ux",
                "--mass",
                "-0.05",
                "--band",
                "0.08:0.24",
                "-o",
                "never.toml",
            ],
            &["--mass -0.05", "must be positive"],
        ),
        (
            vec![
                "certify",
                &ex1,
                "--controller",
                &ctrl1,
                "--zero-frequency",
                "-1",
            ],
            &["--zero-frequency -1", "positive"],
        ),
        (
            vec!["--threads", "-2", "info", &ex1],
            &["invalid value '-2' for '--threads <N>'"],
        ),
    ];
    for (args, needles) in cases {
        let r = run(std::iter::once("-q").chain(args.iter().copied()))
            .refused(needles)
            .no_panic();
        assert!(
            !r.stderr.contains("unexpected argument"),
            "{args:?}: {}",
            r.stderr
        );
        assert!(r.stdout.is_empty(), "{args:?} ran: {}", r.stdout);
    }
    assert!(!std::path::Path::new("never.toml").exists());
}

/// `generate -o missing/x.inp` (or `.vtu`): refused before the model is
/// generated, with the folder named, and nothing created. Before, the
/// model was built and assembled first and the write failed with
/// `export failed: …: No such file or directory`.
#[test]
fn generate_refuses_a_deck_or_grid_in_a_missing_folder_before_building() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing");
    let small = workspace("models/station_small.toml");
    for name in ["x.inp", "x.vtu"] {
        let out = missing.join(name).to_string_lossy().into_owned();
        let r = run(["-q", "generate", &small, "-o", &out])
            .refused(&["-o", "the folder", "does not exist"])
            .no_panic();
        assert!(r.stdout.is_empty(), "{}", r.stdout);
    }
    assert!(!missing.exists());
}

/// `export -o FILE` where FILE is an existing file: refused before the
/// model is loaded with a message that says so (PETSc said only `Not a
/// directory (os error 20)`), the file left as it was; and a Matrix Market
/// export of a closed loop lists every file it wrote, the H matrices and
/// the CSV files included (before: only K, M, D, B).
#[test]
fn export_refuses_a_file_as_its_folder_and_lists_every_file_written() {
    let dir = tempfile::tempdir().unwrap();
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl1 = workspace("models/controllers/paper_example1.toml");
    let file = dir.path().join("taken");
    std::fs::write(&file, "keep").unwrap();
    let f = file.to_string_lossy().into_owned();
    for format in ["petsc", "mtx"] {
        let r = run(["-q", "export", &ex1, "--format", format, "-o", &f])
            .refused(&["-o", "is a file"])
            .no_panic();
        assert!(r.stdout.is_empty(), "{}", r.stdout);
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep");
    }
    let out = dir.path().join("closed");
    let o = out.to_string_lossy().into_owned();
    let r = run([
        "-q",
        "export",
        &ex1,
        "--controller",
        &ctrl1,
        "--format",
        "mtx",
        "-o",
        &o,
    ])
    .ok();
    for name in [
        "K.mtx",
        "M.mtx",
        "D.mtx",
        "B.mtx",
        "Ha.mtx",
        "Hv.mtx",
        "Hd.mtx",
        "dofs.csv",
        "channels.csv",
    ] {
        assert!(out.join(name).is_file(), "{name} not written");
        assert!(
            r.stdout.contains(&out.join(name).display().to_string()),
            "{name} not listed: {}",
            r.stdout
        );
    }
}

/// Two output flags naming one file are refused before the run. Before,
/// `report -o same --json same --md same` wrote all three to one
/// temporary name, renamed it (leaving the Markdown at `same`), then
/// failed on the second rename with "No such file or directory (no report
/// file was written)".
#[test]
fn two_outputs_naming_one_file_are_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl1 = workspace("models/controllers/paper_example1.toml");
    let p = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    let (same, also) = (p("same.out"), p("./same.out"));
    let cases: Vec<(Vec<&str>, [&str; 2])> = vec![
        (
            vec![
                "report",
                &ex1,
                "--controller",
                &ctrl1,
                "-o",
                &same,
                "--json",
                &also,
            ],
            ["-o", "--json"],
        ),
        (
            vec![
                "report",
                &ex1,
                "--controller",
                &ctrl1,
                "-o",
                &same,
                "--md",
                &same,
            ],
            ["-o", "--md"],
        ),
        (
            vec![
                "tune",
                &ex1,
                "--at",
                "1:ux",
                "--mass",
                "0.05",
                "--band",
                "0.08:0.24",
                "-o",
                &same,
                "--json",
                &same,
            ],
            ["-o", "--json"],
        ),
        (
            vec![
                "frf", &ex1, "--input", "1:ux", "--output", "1:ux", "--csv", &same, "--json", &also,
            ],
            ["--csv", "--json"],
        ),
    ];
    for (args, flags) in cases {
        let r = run(std::iter::once("-q").chain(args.iter().copied()))
            .refused(&[flags[0], flags[1], "the same file"])
            .no_panic();
        assert!(r.stdout.is_empty(), "{args:?} ran: {}", r.stdout);
    }
    assert!(cli_common::file_names(dir.path()).is_empty());
}

/// An output below an existing file says that file is not a folder (it
/// said "the folder … does not exist", or, for a matrix folder, only
/// `File exists (os error 17)` after the model was built); `generate -o
/// FILE` (matrices into an existing file) is refused before the model is
/// built, the file kept; `--index64` with Matrix Market (which has no index
/// width) is refused instead of ignored.
#[test]
fn outputs_below_a_file_and_matrices_into_a_file_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ex1 = workspace("models/paper_example1.toml");
    let ctrl1 = workspace("models/controllers/paper_example1.toml");
    let file = cli_common::write(dir.path(), "taken", "keep");
    let f = file.to_string_lossy().into_owned();
    let below = |name: &str| file.join(name).to_string_lossy().into_owned();
    let (json, sub) = (below("x.json"), below("sub"));
    let not_a_folder = format!("{f} is a file, not a folder");
    for args in [
        vec!["info", &ex1, "--json", &json],
        vec!["certify", &ex1, "--controller", &ctrl1, "--json", &json],
        vec!["generate", &ex1, "-o", &sub],
        vec!["export", &ex1, "-o", &sub],
        vec!["export", &ex1, "--format", "mtx", "-o", &sub],
    ] {
        let r = run(std::iter::once("-q").chain(args.iter().copied()))
            .refused(&[&not_a_folder])
            .no_panic();
        assert!(r.stdout.is_empty(), "{args:?} ran: {}", r.stdout);
    }
    run(["-q", "generate", &ex1, "-o", &f])
        .refused(&["-o", "is a file"])
        .no_panic();
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "keep");
    let out = dir.path().join("m").to_string_lossy().into_owned();
    run([
        "-q",
        "export",
        &ex1,
        "--format",
        "mtx",
        "--index64",
        "-o",
        &out,
    ])
    .refused(&["--index64", "petsc"])
    .no_panic();
    assert_eq!(
        cli_common::file_names(dir.path()),
        vec!["taken".to_string()]
    );
}

/// An output naming one of the command's own input files is refused
/// before the run, and the input is left as it was. Before,
/// `certify MODEL --controller C --json MODEL` replaced the model with
/// the certificate's JSON.
#[test]
fn an_output_naming_an_input_file_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let copy = |rel: &str, name: &str| {
        let to = dir.path().join(name);
        std::fs::copy(workspace(rel), &to).unwrap();
        to.to_string_lossy().into_owned()
    };
    let model = copy("models/paper_example1.toml", "plant.toml");
    let ctrl = copy("models/controllers/paper_example1.toml", "ctrl.toml");
    let scen = copy(
        "models/scenarios/paper_example1_free_decay.toml",
        "scen.toml",
    );
    let before: Vec<Vec<u8>> = [&model, &ctrl, &scen]
        .iter()
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    // the same file by another spelling counts too
    let ctrl_dot = dir.path().join(".").join("ctrl.toml");
    let ctrl_dot = ctrl_dot.to_string_lossy().into_owned();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["certify", &model, "--controller", &ctrl, "--json", &model],
            "--json",
        ),
        (
            vec![
                "certify",
                &model,
                "--controller",
                &ctrl,
                "--json",
                &ctrl_dot,
            ],
            "--json",
        ),
        (
            vec!["modes", &model, "--count", "1", "--json", &model],
            "--json",
        ),
        (vec!["info", &model, "--json", &model], "--json"),
        (
            vec!["simulate", &model, "--scenario", &scen, "-o", &scen],
            "-o",
        ),
        (
            vec!["report", &model, "--controller", &ctrl, "-o", &ctrl],
            "-o",
        ),
    ];
    for (args, flag) in cases {
        run(args.clone())
            .refused(&[flag, "is a file this command reads"])
            .no_panic();
        let after: Vec<Vec<u8>> = [&model, &ctrl, &scen]
            .iter()
            .map(|p| std::fs::read(p).unwrap())
            .collect();
        assert!(after == before, "{args:?} changed an input file");
    }
    // another file in the same folder is written as before
    let out = dir.path().join("cert.json").to_string_lossy().into_owned();
    run([
        "-q",
        "certify",
        &model,
        "--controller",
        &ctrl,
        "--json",
        &out,
    ])
    .ok();
    assert!(std::path::Path::new(&out).is_file());
}

/// Log lines written to a pipe or a file carry no terminal colour codes
/// (before, every line was wrapped in `ESC[2m…ESC[0m` and `ESC[32m INFO`).
#[test]
fn log_lines_into_a_pipe_have_no_colour_codes() {
    let model = workspace("models/station_small.toml");
    let r = run(["modes", &model, "--count", "3"]).ok();
    assert!(r.stderr.contains("INFO"), "{}", r.stderr);
    assert!(!r.stderr.contains('\u{1b}'), "{:?}", r.stderr);
}
