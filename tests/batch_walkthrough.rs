//! A first user's walk through `dashpot batch` with bad input: every
//! mistake in a batch spec that would fail every case is refused before a
//! run writes anything, at the spec's line and key, with a non-zero exit
//! and no panic.
mod cli_common;

use std::path::{Path, PathBuf};

use cli_common::{root, run, write};

/// Writes a copy of paper Example 1's plant and controller into `dir`
/// and a batch spec `study.toml` of `text` beside them.
fn study(dir: &Path, text: &str) -> PathBuf {
    let m = root().join("models");
    std::fs::copy(m.join("paper_example1.toml"), dir.join("plant.toml")).unwrap();
    std::fs::copy(
        m.join("controllers/paper_example1.toml"),
        dir.join("ctrl.toml"),
    )
    .unwrap();
    write(dir, "study.toml", text)
}

/// `dashpot batch SPEC --out OUT`.
fn batch(spec: &Path, out: &Path) -> cli_common::Run {
    run([
        "batch",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// Runs `dashpot batch SPEC --out DIR/out` and checks that it is refused
/// with every one of `says` on stderr, that it did not panic and that the
/// output folder was not created.
#[track_caller]
fn refused_before_writing(dir: &Path, spec: &Path, says: &[&str]) {
    let out = dir.join("out");
    batch(spec, &out).refused(says).no_panic();
    assert!(!out.exists(), "{} was created", out.display());
}

/// `timeout_s = inf` (valid TOML) panicked in `Duration::from_secs_f64`
/// (exit 101); 1e300 overflowed it the same way.
#[test]
fn an_infinite_or_huge_timeout_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    for t in ["inf", "1e300", "nan", "-1.0"] {
        let spec = study(
            dir.path(),
            &format!("model = \"plant.toml\"\nanalyses = [\"info\"]\ntimeout_s = {t}\n"),
        );
        refused_before_writing(
            dir.path(),
            &spec,
            &["study.toml:3:", "timeout_s", "positive number of seconds"],
        );
    }
    // a long but finite limit is still fine
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\"]\ntimeout_s = 86400.0\n",
    );
    let out = dir.path().join("ok");
    batch(&spec, &out).ok();
}

/// `[memory] nnz_l_exponent = nan` made every case's estimate 0 bytes,
/// so the memory budget admitted everything; the other `[memory]` keys
/// were checked, this one not.
#[test]
fn a_factor_exponent_that_is_not_a_growth_rate_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for a in ["nan", "inf", "-1.0", "0.0", "3.0"] {
        let spec = study(
            dir.path(),
            &format!(
                "model = \"plant.toml\"\nanalyses = [\"info\"]\n[memory]\nnnz_l_exponent = {a}\n"
            ),
        );
        refused_before_writing(
            dir.path(),
            &spec,
            &["study.toml:4:", "memory.nnz_l_exponent", "(0, 2]"],
        );
    }
}

/// A missing base model (or a folder in its place) made a run create the
/// output folder, write plan.json and record every case as failed at
/// setup; the spec names the file, so it is refused at its line.
#[test]
fn a_missing_base_file_is_refused_before_the_output_folder_exists() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("folder.toml")).unwrap();
    let cases = [
        (
            "model = \"nope.toml\"\nanalyses = [\"info\"]\n",
            vec!["study.toml:1:", "model", "nope.toml", "No such file"],
        ),
        (
            "model = \"folder.toml\"\nanalyses = [\"info\"]\n",
            vec!["study.toml:1:", "folder.toml", "is a folder"],
        ),
        (
            "model = \"plant.toml\"\n\ncontroller = \"gone.toml\"\nanalyses = [\"certify\"]\n",
            vec!["study.toml:3:", "controller", "gone.toml"],
        ),
        (
            "model = [\"plant.toml\", \"nope.toml\"]\nanalyses = [\"info\"]\n",
            vec!["study.toml:1:", "nope.toml"],
        ),
    ];
    for (text, says) in cases {
        let spec = study(dir.path(), text);
        refused_before_writing(dir.path(), &spec, &says);
    }
    // --list says the same, once, instead of once per case
    let spec = study(
        dir.path(),
        "model = \"nope.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"chain.masses.0\" = [1.0, 2.0]\n",
    );
    let l = run(["batch", spec.to_str().unwrap(), "--list"])
        .refused(&["study.toml:1:", "nope.toml"])
        .no_panic();
    assert_eq!(l.stdout, "", "cases listed: {}", l.stdout);
}

/// A base model that is not TOML fails every case the same way: refused
/// at the base file's own line.
#[test]
fn a_base_file_that_is_not_toml_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(dir.path(), "model = \"bad.toml\"\nanalyses = [\"info\"]\n");
    write(dir.path(), "bad.toml", "[chain]\nmasses = [1.0\n");
    refused_before_writing(dir.path(), &spec, &["bad.toml:2"]);
}

/// An override that cannot be applied (an index past the end of an
/// array, a key below a number) is the same for every value of the
/// sweep: a run failed each case at setup; it is refused at the sweep
/// key's line now, naming the base file.
#[test]
fn an_override_no_case_can_apply_is_refused_at_the_sweep_key() {
    let dir = tempfile::tempdir().unwrap();
    for (key, says) in [
        ("\"chain.masses.7\"", "out of range"),
        ("\"chain.masses.0.x\"", "not a table"),
    ] {
        let spec = study(
            dir.path(),
            &format!(
                "model = \"plant.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n{key} = [1.0, 2.0]\n"
            ),
        );
        refused_before_writing(
            dir.path(),
            &spec,
            &["study.toml:4:", "plant.toml", "every case would fail", says],
        );
    }
    // the same on a controller key, and with `*` over an empty array
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\ncontroller = \"ctrl.toml\"\nanalyses = [\"certify\"]\n\
         [sweep.controller]\n\"spring.3.k\" = [1.0, 2.0]\n",
    );
    refused_before_writing(
        dir.path(),
        &spec,
        &["study.toml:5:", "ctrl.toml", "spring.3.k", "out of range"],
    );
}

/// The same file listed twice in a file sweep gave "cases 0 and 1 have
/// the same id c…", naming neither the key nor the file.
#[test]
fn a_file_listed_twice_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(
        dir.path(),
        "analyses = [\"info\"]\nmodel = [\"plant.toml\", \"plant.toml\"]\n",
    );
    refused_before_writing(
        dir.path(),
        &spec,
        &["study.toml:2:", "model", "plant.toml is listed twice"],
    );
}

/// `[args]` that the analysis's command line does not take (an unknown
/// option, a second `--json`) failed every case with the child's usage
/// message, and `--list` called the study valid; both now refuse the
/// spec at the `[args]` line, naming the analysis and the option.
#[test]
fn args_an_analysis_does_not_take_are_refused_at_their_line() {
    let dir = tempfile::tempdir().unwrap();
    for (args, says) in [
        ("modes = [\"--bogus\"]", "--bogus"),
        ("modes = [\"--count\", \"many\"]", "many"),
        ("info = [\"--json\", \"x.json\"]", "--json"),
        ("modes = [\"--help\"]", "help text"),
    ] {
        let spec = study(
            dir.path(),
            &format!("model = \"plant.toml\"\nanalyses = [\"info\", \"modes\"]\n[args]\n{args}\n"),
        );
        let kind = args.split(' ').next().unwrap();
        let at = format!("study.toml:4: args.{kind}");
        refused_before_writing(dir.path(), &spec, &[&at, "every case would fail", says]);
        let l = run(["batch", spec.to_str().unwrap(), "--list"])
            .refused(&[&at, says])
            .no_panic();
        assert_eq!(l.stdout, "", "{}", l.stdout);
    }
    // arguments it takes still run
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\", \"modes\"]\n[args]\nmodes = [\"--count\", \"1\"]\n",
    );
    let out = dir.path().join("fine");
    batch(&spec, &out).ok();
}

/// `--out` naming a file (the batch spec itself, the model) failed after
/// the run's header with "b.toml/plan.json: Not a directory", and a
/// merge into a file with "File exists"; both are refused up front now,
/// the file left as it was.
#[test]
fn an_output_folder_that_is_a_file_is_refused_and_the_file_kept() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\"]\n",
    );
    let before = std::fs::read(&spec).unwrap();
    let plant = dir.path().join("plant.toml");
    let plant_before = std::fs::read(&plant).unwrap();
    for target in [&spec, &plant] {
        let t = target.to_str().unwrap();
        let r = run(["batch", spec.to_str().unwrap(), "--out", t])
            .refused(&["--out", t, "is a file, not a folder"])
            .no_panic();
        assert!(!r.stderr.contains("Not a directory"), "{}", r.stderr);
    }
    let below = plant.join("results");
    batch(&spec, &below).refused(&["--out", "is a file, not a folder"]);
    // a merge into a file
    let out = dir.path().join("out");
    batch(&spec, &out).ok();
    run([
        "batch",
        "--merge",
        out.to_str().unwrap(),
        "--out",
        spec.to_str().unwrap(),
    ])
    .refused(&["--out", "is a file, not a folder"])
    .no_panic();
    assert_eq!(std::fs::read(&spec).unwrap(), before);
    assert_eq!(std::fs::read(&plant).unwrap(), plant_before);
}

/// `--memory-gb inf` ran with a "memory budget 18446744073.7 GB"; a
/// negative shard index got clap's "unexpected argument '-1'" and a tip
/// (`-- -1`) that does not work for an option.
#[test]
fn an_infinite_budget_and_a_negative_shard_get_their_own_errors() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\"]\n",
    );
    let out = dir.path().join("out");
    let (s, o) = (spec.to_str().unwrap(), out.to_str().unwrap());
    run(["batch", s, "--out", o, "--memory-gb", "inf"])
        .refused(&["memory budget inf GB", "finite"])
        .no_panic();
    assert!(!out.exists());
    let r = run(["batch", s, "--out", o, "--shard", "-1/2"])
        .refused(&["bad shard `-1/2`", "i is not a number"])
        .no_panic();
    assert!(!r.stderr.contains("unexpected argument"), "{}", r.stderr);
    assert!(!out.exists());
}

/// The pids of the running children of process `pid` (Linux `/proc`).
#[cfg(target_os = "linux")]
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
    {
        let path = task.unwrap().path().join("children");
        let text = std::fs::read_to_string(path).unwrap_or_default();
        out.extend(
            text.split_whitespace()
                .filter_map(|p| p.parse::<u32>().ok()),
        );
    }
    out
}

/// Whether process `pid` still runs (not gone, not a zombie).
#[cfg(target_os = "linux")]
fn running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // the state follows the parenthesised command name
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

/// `kill PID` of a batch (what a supervisor or a scheduler sending
/// SIGTERM to the batch process does) left its running analysis behind
/// as an orphan that computed on and wrote into its case folder after the
/// batch had gone (and would race a `--resume` into the same folder).
/// The analysis now ends with the batch, and the case has no result, so
/// a resume runs it again.
#[cfg(target_os = "linux")]
#[test]
fn a_killed_batch_takes_its_running_analysis_with_it() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    // about 900 million steps: minutes, far longer than the test waits
    write(
        dir.path(),
        "long.toml",
        "[time]\nscheme = \"average_acceleration\"\ndt = 0.001\nduration = 900000.0\n\
         [output]\nevery = 1000000\nnodes = [1]\n[[case]]\nname = \"decay\"\n\
         [case.initial]\ndisplacement = [{ node = 1, dir = \"ux\", value = 0.1 }]\n",
    );
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nscenario = \"long.toml\"\nanalyses = [\"simulate\"]\n",
    );
    let out = dir.path().join("out");
    let mut batch = cli_common::dashpot()
        .args([
            "batch",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .spawn_quiet();
    let pid = batch.id();
    let t0 = Instant::now();
    let child = loop {
        if let Some(&c) = children_of(pid).first() {
            break c;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the batch started no analysis"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // let the child get going, then end the batch alone
    std::thread::sleep(Duration::from_millis(300));
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    batch.wait().unwrap();
    let t1 = Instant::now();
    while running(child) && t1.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let orphan = running(child);
    if orphan {
        let _ = std::process::Command::new("kill")
            .args(["-KILL", &child.to_string()])
            .status();
    }
    assert!(
        !orphan,
        "the analysis (pid {child}) still ran 10 s after its batch was killed"
    );
    let cases = cli_common::case_dirs(&out);
    assert_eq!(cases.len(), 1, "{cases:?}");
    let case = out.join("cases").join(&cases[0]);
    assert!(
        !case.join("result.json").exists(),
        "an interrupted case finished"
    );
    // the simulation removed its partial recording
    let left: Vec<String> = cli_common::file_names(&case)
        .into_iter()
        .filter(|n| n.contains("mcap"))
        .collect();
    assert!(left.is_empty(), "partial outputs left: {left:?}");
}

/// `--jobs 64` on a two-case study printed "64 jobs × 1 threads" and gave
/// each case a 64th of the cores, though at most two cases can run; the
/// jobs are capped at the shard's case count, and the threads follow.
#[test]
fn more_jobs_than_cases_are_capped_and_the_cores_shared_among_those() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"chain.masses.0\" = [1.0, 2.0]\n",
    );
    let out = dir.path().join("out");
    let r = run([
        "batch",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "64",
    ])
    .ok();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let header = format!("2 jobs × {} threads", (cores / 2).max(1));
    assert!(r.stderr.contains(&header), "no `{header}`: {}", r.stderr);
}

/// A sweep key its document does not have (`chain.massez` for
/// `chain.masses.0`, `spring.0.kk` for `spring.0.k`) was set as a new key
/// in every case's document: the run wrote OUT and failed all cases with
/// "unknown field". It is refused at the sweep key's line now, naming the
/// base file and the keys it has; a value one case gets wrong still fails
/// only that case.
#[test]
fn a_sweep_key_the_document_does_not_have_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    for (sweep, says) in [
        (
            "[sweep.model]\n\"chain.massez\" = [1.0, 2.0]\n",
            [
                "study.toml:5:",
                "sweep.model.chain.massez",
                "unknown field `massez`",
            ],
        ),
        (
            "[sweep.controller]\n\"spring.0.kk\" = [1.0, 2.0]\n",
            [
                "study.toml:5:",
                "sweep.controller.spring.0.kk",
                "unknown field `kk`",
            ],
        ),
    ] {
        let spec = study(
            dir.path(),
            &format!(
                "model = \"plant.toml\"\ncontroller = \"ctrl.toml\"\nanalyses = [\"certify\"]\n{sweep}"
            ),
        );
        refused_before_writing(dir.path(), &spec, &says);
    }
    // the same keys spelt right run
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\ncontroller = \"ctrl.toml\"\nanalyses = [\"certify\"]\n\
         [sweep.controller]\n\"spring.0.k\" = [1.0, 2.0]\n",
    );
    batch(&spec, &dir.path().join("fine")).ok();
}

/// A job array with more tasks than the study has cases: the spare tasks
/// end with status 0 (Slurm must not count them as failed), and now say
/// why instead of only printing "0 of 2 cases in shard 3/4"; a shard with
/// cases says nothing of the kind.
#[test]
fn an_empty_shard_ends_with_status_zero_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let spec = study(
        dir.path(),
        "model = \"plant.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"chain.masses.0\" = [1.0, 2.0]\n",
    );
    let shard = |s: &str, out: &str| {
        run([
            "batch",
            spec.to_str().unwrap(),
            "--out",
            dir.path().join(out).to_str().unwrap(),
            "--shard",
            s,
        ])
        .ok()
    };
    let r = shard("3/4", "spare");
    assert!(
        r.stderr.contains("shard 3/4 has no cases")
            && r.stderr
                .contains("the study has 2 case(s), fewer than its 4 shards"),
        "{}",
        r.stderr
    );
    assert!(
        r.stdout.contains("0 of 2 cases in shard 3/4"),
        "{}",
        r.stdout
    );
    let r = shard("1/4", "busy");
    assert!(!r.stderr.contains("has no cases"), "{}", r.stderr);
    assert!(
        r.stdout.contains("1 of 2 cases in shard 1/4"),
        "{}",
        r.stdout
    );
}
