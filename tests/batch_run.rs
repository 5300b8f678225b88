//! Running batches with injected analyses: shards cover every case exactly
//! once (and merge back into one summary), a failing or panicking case does
//! not stop the batch, a run killed midway resumes losing nothing and
//! repeating nothing, the memory budget is never exceeded, and the summary
//! holds the figures read from the analyses' outputs.
mod cli_common;

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

use cli_common::{case_dirs, file_names};
use dashpot_batch::expand::{expand, Shard};
use dashpot_batch::memory::MemoryModel;
use dashpot_batch::runner::{
    AnalysisFailure, AnalysisOutput, CaseJob, CaseResult, CaseStatus, RunOptions, Sizing,
};
use dashpot_batch::{summary, Analysis, BatchSpec, Runner, Sizer};
use serde_json::json;

/// A batch over `x` (and `y`) with a tiny base model in `dir`.
fn setup(dir: &Path, xs: &str, ys: &str) -> BatchSpec {
    std::fs::write(dir.join("m.toml"), "[chain]\nx = 0\ny = 0\n").unwrap();
    let text = format!(
        "model = \"m.toml\"\nanalyses = [\"info\", \"modes\"]\n[sweep.model]\nchain.x = {xs}\nchain.y = {ys}\n"
    );
    let path = dir.join("study.toml");
    std::fs::write(&path, &text).unwrap();
    BatchSpec::from_file(&path).unwrap()
}

/// Reads `chain.x` back from the generated model file of a case: the
/// analysis sees only the case's files, like the real child process.
fn model_x(job: &CaseJob<'_>) -> i64 {
    let doc: toml::Table = toml::from_str(&std::fs::read_to_string(job.model).unwrap()).unwrap();
    doc["chain"]["x"].as_integer().unwrap()
}

/// Appends one line with a single `write` (O_APPEND: atomic across
/// processes for short lines).
fn log_line(path: &Path, line: &str) {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .unwrap();
    f.write_all(format!("{line}\n").as_bytes()).unwrap();
}

/// A fake `modes`: f1 = x Hz; logs `start`/`done`; fails for x in `fail`,
/// panics for x in `panic`, aborts the whole process at the `abort_at`-th
/// call.
struct FakeModes {
    log: PathBuf,
    fail: Vec<i64>,
    panic: Vec<i64>,
    abort_at: Option<usize>,
    calls: AtomicUsize,
}

impl FakeModes {
    fn new(log: PathBuf) -> Self {
        FakeModes {
            log,
            fail: vec![],
            panic: vec![],
            abort_at: None,
            calls: AtomicUsize::new(0),
        }
    }
}

impl Analysis for FakeModes {
    fn name(&self) -> &str {
        "modes"
    }
    fn run(&self, job: &CaseJob<'_>) -> Result<AnalysisOutput, AnalysisFailure> {
        let k = self.calls.fetch_add(1, Ordering::SeqCst) + 1;
        log_line(&self.log, &format!("start {}", job.case.id));
        if self.abort_at == Some(k) {
            std::process::abort(); // a kill in the middle of a case
        }
        let x = model_x(job);
        std::thread::sleep(std::time::Duration::from_millis(5));
        if self.fail.contains(&x) {
            return Err(AnalysisFailure::new(format!("no convergence for x = {x}")));
        }
        if self.panic.contains(&x) {
            panic!("boom at x = {x}");
        }
        log_line(&self.log, &format!("done {}", job.case.id));
        Ok(AnalysisOutput {
            json: Some(json!({
                "dof": 10 * x,
                "modes": [
                    {"index": 1, "frequency_hz": 0.0, "rigid_body": true},
                    {"index": 2, "frequency_hz": x as f64, "rigid_body": false},
                    {"index": 3, "frequency_hz": 2.0 * x as f64, "rigid_body": false}
                ]
            })),
            peak_rss_bytes: Some(1000 + x as u64),
        })
    }
}

fn options(out: &Path, jobs: usize, shard: Shard, resume: bool) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        jobs,
        shard,
        resume,
        retry_failed: false,
        budget_bytes: u64::MAX / 4,
        memory: MemoryModel::default(),
        progress: false,
    }
}

fn run(spec: &BatchSpec, a: Arc<dyn Analysis>, o: RunOptions) -> dashpot_batch::RunInfo {
    Runner {
        spec,
        analyses: vec![a],
        sizer: None,
        options: o,
    }
    .run()
    .unwrap()
}

fn lines(path: &Path) -> Vec<(String, String)> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| {
            let (a, b) = l.split_once(' ').unwrap();
            (a.to_string(), b.to_string())
        })
        .collect()
}

#[test]
fn shards_cover_every_case_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(
        dir.path(),
        "[1, 2, 3, 4, 5, 6, 7]",
        "{ start = 0, stop = 2, step = 1 }",
    );
    let cases = expand(&spec).unwrap();
    assert_eq!(cases.len(), 21);
    for n in 1..=8 {
        let mut count = vec![0usize; cases.len()];
        for i in 0..n {
            for c in Shard::new(i, n).unwrap().select(&cases) {
                count[c.index] += 1;
            }
        }
        assert!(count.iter().all(|&c| c == 1), "n = {n}: {count:?}");
    }
    // Slurm: --array=1-4 gives ids 1..=4, min 1, count 4 → shards 0..3
    let env = |id: &str, min: &str, count: &str| {
        let m: HashMap<&str, String> = [
            ("SLURM_ARRAY_TASK_ID", id.to_string()),
            ("SLURM_ARRAY_TASK_MIN", min.to_string()),
            ("SLURM_ARRAY_TASK_COUNT", count.to_string()),
        ]
        .into_iter()
        .collect();
        move |k: &str| m.get(k).cloned()
    };
    assert_eq!(
        Shard::from_slurm(env("3", "1", "4")).unwrap(),
        Some(Shard { index: 2, count: 4 })
    );
    assert_eq!(
        Shard::from_slurm(env("0", "0", "2")).unwrap(),
        Some(Shard { index: 0, count: 2 })
    );
    assert!(Shard::from_slurm(env("4", "0", "4")).is_err());
    assert_eq!(Shard::from_slurm(|_| None).unwrap(), None);
    assert!(Shard::parse("3/3").is_err());
    assert!(Shard::parse("1-3").is_err());
    assert_eq!(Shard::parse("2/5").unwrap(), Shard { index: 2, count: 5 });

    // three shards run into one folder (as a job array on a shared file
    // system), then merge: every case once, each run exactly once
    let out = dir.path().join("out");
    let log = dir.path().join("calls.log");
    let fake = Arc::new(FakeModes::new(log.clone()));
    let mut total = 0;
    for i in 0..3 {
        let info = run(
            &spec,
            fake.clone(),
            options(&out, 2, Shard::new(i, 3).unwrap(), false),
        );
        assert_eq!(info.total_cases, 21);
        assert_eq!(info.shard_cases, 7);
        assert_eq!(info.ok, 7);
        assert!(out.join(format!("summary.shard-{i}-of-3.csv")).exists());
        total += info.ran;
    }
    assert_eq!(total, 21);
    let merged = out.join("merged");
    let m = summary::merge(std::slice::from_ref(&out), &merged).unwrap();
    assert_eq!(m.merged, 21);
    assert!(m.missing.is_empty());
    assert_eq!(m.duplicates, 0);
    assert!(m.repeated.is_empty());
    // the same folder given again (by another spelling of its path) is
    // read once: its cases are not duplicates of themselves
    let again = summary::merge(&[out.clone(), out.join("."), out.clone()], &merged).unwrap();
    assert_eq!(again.merged, 21);
    assert_eq!(again.duplicates, 0);
    assert_eq!(again.repeated, vec![out.join("."), out.clone()]);
    let csv = std::fs::read_to_string(merged.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 22);
    let mut ids: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 21);
    let done = lines(&log).into_iter().filter(|(k, _)| k == "done").count();
    assert_eq!(done, 21);

    // a missing shard is reported by the merge
    let out2 = dir.path().join("out2");
    run(
        &spec,
        fake.clone(),
        options(&out2, 1, Shard::new(0, 3).unwrap(), false),
    );
    let m = summary::merge(std::slice::from_ref(&out2), &out2.join("merged")).unwrap();
    assert_eq!(m.merged, 7);
    assert_eq!(m.missing.len(), 14);
}

#[test]
fn failing_and_panicking_cases_do_not_stop_the_batch() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path(), "{ start = 1, stop = 8, step = 1 }", "[0]");
    let out = dir.path().join("out");
    let mut fake = FakeModes::new(dir.path().join("calls.log"));
    fake.fail = vec![3];
    fake.panic = vec![5];
    let info = run(&spec, Arc::new(fake), options(&out, 2, Shard::ALL, false));
    assert_eq!(info.shard_cases, 8);
    assert_eq!(info.ran, 8);
    assert_eq!(info.ok, 6);
    assert_eq!(info.failed, 2);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let results = doc["results"].as_array().unwrap();
    assert_eq!(results.len(), 8);
    for r in results {
        let x = r["params"]["model.chain.x"].as_i64().unwrap();
        match x {
            3 => {
                assert_eq!(r["status"], "failed");
                assert!(r["error"]
                    .as_str()
                    .unwrap()
                    .contains("no convergence for x = 3"));
            }
            5 => {
                assert_eq!(r["status"], "failed");
                assert!(r["error"]
                    .as_str()
                    .unwrap()
                    .contains("panicked: boom at x = 5"));
            }
            _ => {
                assert_eq!(r["status"], "ok");
                // f1 is the first non-rigid mode of the output
                assert_eq!(r["f1_hz"].as_f64(), Some(x as f64));
                assert_eq!(r["dof"].as_u64(), Some(10 * x as u64));
                assert_eq!(r["peak_rss_bytes"].as_u64(), Some(1000 + x as u64));
            }
        }
    }
    // the CSV has the parameters as columns and one row per case in order
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    for col in [
        "id",
        "status",
        "model.chain.x",
        "model.chain.y",
        "dof",
        "f1_hz",
        "min_damping_ratio",
        "verdict",
        "modes_s",
        "peak_rss_mb",
        "error",
    ] {
        assert!(header.contains(&col), "missing column {col} in {header:?}");
    }
    let xcol = header.iter().position(|h| *h == "model.chain.x").unwrap();
    let f1col = header.iter().position(|h| *h == "f1_hz").unwrap();
    let stcol = header.iter().position(|h| *h == "status").unwrap();
    for (k, row) in rows.enumerate() {
        let f: Vec<&str> = row.split(',').collect();
        let x: i64 = f[xcol].parse().unwrap();
        assert_eq!(x, k as i64 + 1);
        if x == 3 || x == 5 {
            assert_eq!(f[stcol], "failed");
            assert_eq!(f[f1col], "");
        } else {
            assert_eq!(f[f1col].parse::<f64>().unwrap(), x as f64);
        }
    }

    // resume skips everything, failed cases included; retry_failed reruns
    // exactly the two failed ones
    let fake2 = Arc::new(FakeModes::new(dir.path().join("calls2.log")));
    let info = run(&spec, fake2.clone(), options(&out, 2, Shard::ALL, true));
    assert_eq!((info.ran, info.resumed), (0, 8));
    let mut o = options(&out, 2, Shard::ALL, true);
    o.retry_failed = true;
    let info = run(&spec, fake2.clone(), o);
    assert_eq!((info.ran, info.resumed, info.ok), (2, 6, 8));
}

const CHILD_ENV: &str = "DASHPOT_BATCH_TEST_KILLED_RUN";

#[test]
fn resume_after_a_killed_run_loses_nothing_and_repeats_nothing() {
    // In the child: run the batch with an analysis that aborts the process
    // at its 6th call. In the parent: start that child, then resume.
    if let Ok(dir) = std::env::var(CHILD_ENV) {
        let dir = PathBuf::from(dir);
        let spec = BatchSpec::from_file(&dir.join("study.toml")).unwrap();
        let mut fake = FakeModes::new(dir.join("calls.log"));
        fake.abort_at = Some(6);
        run(
            &spec,
            Arc::new(fake),
            options(&dir.join("out"), 2, Shard::ALL, true),
        );
        unreachable!("the analysis aborts the run");
    }
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path(), "{ start = 1, stop = 6, step = 1 }", "[0, 1]");
    let n = expand(&spec).unwrap().len();
    assert_eq!(n, 12);
    let status = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "resume_after_a_killed_run_loses_nothing_and_repeats_nothing",
            "--test-threads=1",
            "--nocapture",
        ])
        .env(CHILD_ENV, dir.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(!status.success(), "the child must have been killed");
    let out = dir.path().join("out");
    let log = dir.path().join("calls.log");
    let first = lines(&log);
    let finished_first: Vec<String> = first
        .iter()
        .filter(|(k, _)| k == "done")
        .map(|(_, id)| id.clone())
        .collect();
    assert!(
        finished_first.len() >= 4 && finished_first.len() < n,
        "{first:?}"
    );
    // a result on disk only for a finished case (the kill can fall between
    // a case's last analysis call and its atomic result write: that case
    // then has no result and must simply run again)
    let mut results: Vec<String> = std::fs::read_dir(out.join("cases"))
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            p.join("result.json")
                .exists()
                .then(|| p.file_name().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    results.sort();
    for id in &results {
        assert!(
            finished_first.contains(id),
            "result of unfinished case {id}"
        );
    }
    assert!(finished_first.len() - results.len() <= 2, "{first:?}");
    // resume in this process
    let info = run(
        &spec,
        Arc::new(FakeModes::new(log.clone())),
        options(&out, 2, Shard::ALL, true),
    );
    assert_eq!(info.resumed, results.len());
    assert_eq!(info.ran, n - results.len());
    assert_eq!(info.ok, n);
    let all = lines(&log);
    let second = &all[first.len()..];
    // repeats nothing: no case whose result was on disk starts again
    for (_, id) in second.iter().filter(|(k, _)| k == "start") {
        assert!(!results.contains(id), "case {id} ran twice");
    }
    // loses nothing: every case has finished, and each case that had a
    // result finished exactly once overall
    let mut done: BTreeMap<String, usize> = BTreeMap::new();
    for (_, id) in all.iter().filter(|(k, _)| k == "done") {
        *done.entry(id.clone()).or_default() += 1;
    }
    assert_eq!(done.len(), n);
    for id in &results {
        assert_eq!(done[id], 1, "{done:?}");
    }
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), n + 1);

    // changing the base model makes another study: refused in this folder
    std::fs::write(dir.path().join("m.toml"), "[chain]\nx = 0\ny = 0\nz = 1\n").unwrap();
    let e = Runner {
        spec: &spec,
        analyses: vec![Arc::new(FakeModes::new(dir.path().join("calls3.log")))],
        sizer: None,
        options: options(&out, 2, Shard::ALL, true),
    }
    .run()
    .unwrap_err();
    assert!(e.to_string().contains("base model m.toml"), "{e}");
    // ... but a plan of an earlier dashpot does not record the base model;
    // there the fingerprints see the change: resume reruns every case
    strip_base_files(&out);
    let info = run(
        &spec,
        Arc::new(FakeModes::new(dir.path().join("calls3.log"))),
        options(&out, 2, Shard::ALL, true),
    );
    assert_eq!((info.ran, info.resumed), (n, 0));
}

/// A sizer that reads the DOF count from the model (`x` × 10^6 DOF).
struct FakeSizer;
impl Sizer for FakeSizer {
    fn size(&self, job: &CaseJob<'_>) -> Result<Sizing, AnalysisFailure> {
        Ok(Sizing {
            dof: model_x(job) as usize * 1_000_000,
            analysis: None,
        })
    }
}

/// Tracks the sum of the estimates of the cases running at once.
struct Tracking {
    model: MemoryModel,
    now: AtomicU64,
    peak: AtomicU64,
    running: AtomicUsize,
    most_running: AtomicUsize,
}
impl Analysis for Tracking {
    fn name(&self) -> &str {
        "modes"
    }
    fn run(&self, job: &CaseJob<'_>) -> Result<AnalysisOutput, AnalysisFailure> {
        let est = self.model.estimate_bytes(job.dof.unwrap());
        let now = self.now.fetch_add(est, Ordering::SeqCst) + est;
        self.peak.fetch_max(now, Ordering::SeqCst);
        let r = self.running.fetch_add(1, Ordering::SeqCst) + 1;
        self.most_running.fetch_max(r, Ordering::SeqCst);
        std::thread::sleep(std::time::Duration::from_millis(30));
        self.running.fetch_sub(1, Ordering::SeqCst);
        self.now.fetch_sub(est, Ordering::SeqCst);
        Ok(AnalysisOutput::default())
    }
}

#[test]
fn memory_budget_is_never_exceeded() {
    let dir = tempfile::tempdir().unwrap();
    // x in 1..=6 and 20 (× 10^6 DOF)
    let spec = setup(dir.path(), "[1, 2, 3, 4, 5, 6, 20]", "[0]");
    let model = MemoryModel::default();
    // every case but the 20·10^6-DOF one fits alone; the first two (x = 1
    // and 2) fit side by side
    let budget = model.estimate_bytes(6_000_000) + model.estimate_bytes(1_000_000);
    let tracking = Arc::new(Tracking {
        model,
        now: AtomicU64::new(0),
        peak: AtomicU64::new(0),
        running: AtomicUsize::new(0),
        most_running: AtomicUsize::new(0),
    });
    let mut o = options(&dir.path().join("out"), 4, Shard::ALL, false);
    o.budget_bytes = budget;
    o.memory = model;
    let info = Runner {
        spec: &spec,
        analyses: vec![tracking.clone()],
        sizer: Some(Arc::new(FakeSizer)),
        options: o,
    }
    .run()
    .unwrap();
    assert_eq!(info.ok, 6);
    assert_eq!(info.skipped, 1, "the 20·10^6-DOF case cannot fit");
    let peak = tracking.peak.load(Ordering::SeqCst);
    assert!(peak <= budget, "peak {peak} > budget {budget}");
    assert!(info.peak_reserved_bytes <= budget);
    // and it did run cases side by side when they fitted
    assert!(
        tracking.most_running.load(Ordering::SeqCst) >= 2,
        "no parallelism"
    );
    let skipped: Vec<CaseResult> = std::fs::read_dir(dir.path().join("out/cases"))
        .unwrap()
        .map(|e| CaseResult::read(&e.unwrap().path().join("result.json")).unwrap())
        .filter(|r| r.status == CaseStatus::Skipped)
        .collect();
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0]
        .error
        .as_deref()
        .unwrap()
        .contains("exceeds the memory budget"));
    assert_eq!(skipped[0].dof, Some(20_000_000));
}

/// The case folders under `out/cases`, sorted.
#[test]
fn an_output_folder_takes_only_the_same_study() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path(), "[1, 2, 3]", "[0]");
    let out = dir.path().join("out");
    let fake = Arc::new(FakeModes::new(dir.path().join("calls.log")));
    run(&spec, fake.clone(), options(&out, 1, Shard::ALL, false));
    let before = case_dirs(&out);
    assert_eq!(before.len(), 3);
    let plan = std::fs::read(out.join("plan.json")).unwrap();

    // another study (other sweep keys) into the same folder is refused,
    // naming the folder, both studies and the way out; nothing is written
    let other_dir = dir.path().join("other");
    std::fs::create_dir(&other_dir).unwrap();
    std::fs::write(other_dir.join("m.toml"), "[chain]\nx = 0\nz = 0\n").unwrap();
    std::fs::write(
        other_dir.join("other.toml"),
        "name = \"other\"\nmodel = \"m.toml\"\nanalyses = [\"modes\"]\n[sweep.model]\nchain.z = [7, 8]\n",
    )
    .unwrap();
    let other = BatchSpec::from_file(&other_dir.join("other.toml")).unwrap();
    for resume in [false, true] {
        let e = Runner {
            spec: &other,
            analyses: vec![fake.clone()],
            sizer: None,
            options: options(&out, 1, Shard::ALL, resume),
        }
        .run()
        .unwrap_err();
        let msg = e.to_string();
        for needle in [
            out.display().to_string().as_str(),
            "another study",
            "`study`",
            "model.chain.x",
            "`other`",
            "model.chain.z",
            "--out",
        ] {
            assert!(msg.contains(needle), "{needle:?} not in: {msg}");
        }
    }
    assert_eq!(case_dirs(&out), before);
    assert_eq!(std::fs::read(out.join("plan.json")).unwrap(), plan);

    // the same study with fewer values: its finished cases are kept and
    // resumed; the dropped case stays on disk but is in no summary
    let narrowed = setup(dir.path(), "[1, 2]", "[0]");
    let info = run(&narrowed, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!((info.ran, info.resumed, info.ok), (0, 2, 2));
    assert_eq!(case_dirs(&out), before);
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let m = summary::merge(std::slice::from_ref(&out), &dir.path().join("merged")).unwrap();
    assert_eq!((m.merged, m.not_in_plan), (2, 1));
    // ... and with more values again, the third case's result is reused
    let widened = setup(dir.path(), "[1, 2, 3, 4]", "[0]");
    let info = run(&widened, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!((info.ran, info.resumed, info.ok), (1, 3, 4));

    // case folders without a plan are not taken as this study's either
    std::fs::remove_file(out.join("plan.json")).unwrap();
    let e = Runner {
        spec: &widened,
        analyses: vec![fake.clone()],
        sizer: None,
        options: options(&out, 1, Shard::ALL, true),
    }
    .run()
    .unwrap_err();
    assert!(
        e.to_string().contains("no plan.json") && e.to_string().contains(&*out.to_string_lossy()),
        "{e}"
    );
    assert!(!out.join("plan.json").exists());
}

#[test]
fn merge_refuses_folders_of_different_studies() {
    let dir = tempfile::tempdir().unwrap();
    let fake = Arc::new(FakeModes::new(dir.path().join("calls.log")));
    // shard 0 of a study over x and y ...
    let a = dir.path().join("a");
    let spec = setup(dir.path(), "[1, 2, 3]", "[0]");
    run(
        &spec,
        fake.clone(),
        options(&a, 1, Shard::new(0, 2).unwrap(), false),
    );
    // ... and shard 1 of a study over x only (other keys: other ids)
    let b_dir = dir.path().join("b_spec");
    std::fs::create_dir(&b_dir).unwrap();
    std::fs::write(b_dir.join("m.toml"), "[chain]\nx = 0\ny = 0\n").unwrap();
    std::fs::write(
        b_dir.join("study.toml"),
        "model = \"m.toml\"\nanalyses = [\"modes\"]\n[sweep.model]\nchain.x = [1, 2, 3]\n",
    )
    .unwrap();
    let spec_b = BatchSpec::from_file(&b_dir.join("study.toml")).unwrap();
    let b = dir.path().join("b");
    run(
        &spec_b,
        fake.clone(),
        options(&b, 1, Shard::new(1, 2).unwrap(), false),
    );

    let merged = dir.path().join("merged");
    let e = summary::merge(&[a.clone(), b.clone()], &merged).unwrap_err();
    let msg = e.to_string();
    for needle in [
        a.display().to_string().as_str(),
        b.display().to_string().as_str(),
        "different studies",
        "model.chain.y",
    ] {
        assert!(msg.contains(needle), "{needle:?} not in: {msg}");
    }
    assert!(!merged.exists(), "a refused merge writes nothing");

    // a folder without a plan is judged by its results' parameters
    std::fs::remove_file(b.join("plan.json")).unwrap();
    let msg = summary::merge(&[a.clone(), b.clone()], &merged)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("different studies") && msg.contains("result.json"),
        "{msg}"
    );
    assert!(!merged.exists());
    // one study's shards still merge
    let info = summary::merge(std::slice::from_ref(&a), &merged).unwrap();
    assert_eq!(info.merged, 2);
}

/// `plan.json` of `out` without its `base_files` (as an earlier dashpot
/// wrote it).
fn strip_base_files(out: &Path) {
    let path = out.join("plan.json");
    let mut plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(plan.as_object_mut().unwrap().remove("base_files").is_some());
    std::fs::write(&path, serde_json::to_vec(&plan).unwrap()).unwrap();
}

#[test]
fn an_output_folder_refuses_the_same_keys_over_other_base_files() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path(), "[1, 2, 3]", "[0]");
    let out = dir.path().join("out");
    let fake = Arc::new(FakeModes::new(dir.path().join("calls.log")));
    run(&spec, fake.clone(), options(&out, 1, Shard::ALL, false));
    let before = case_dirs(&out);
    assert_eq!(before.len(), 3);
    let plan = std::fs::read(out.join("plan.json")).unwrap();
    let summary_csv = std::fs::read(out.join("summary.csv")).unwrap();
    let original = std::fs::read(dir.path().join("m.toml")).unwrap();
    let old_hash = summary::content_hash(&original);
    let refused = |spec: &BatchSpec, needles: &[&str]| {
        for (resume, shard) in [(false, Shard::ALL), (true, Shard::new(1, 2).unwrap())] {
            let e = Runner {
                spec,
                analyses: vec![fake.clone()],
                sizer: None,
                options: options(&out, 1, shard, resume),
            }
            .run()
            .unwrap_err();
            let msg = e.to_string();
            for needle in needles {
                assert!(msg.contains(needle), "{needle:?} not in: {msg}");
            }
        }
        // nothing written
        assert_eq!(case_dirs(&out), before);
        assert_eq!(std::fs::read(out.join("plan.json")).unwrap(), plan);
        assert_eq!(std::fs::read(out.join("summary.csv")).unwrap(), summary_csv);
    };

    // the same spec (same keys) after its base model was edited
    let edited = "[chain]\nx = 0\ny = 5\n";
    std::fs::write(dir.path().join("m.toml"), edited).unwrap();
    let new_hash = summary::content_hash(edited.as_bytes());
    assert_ne!(old_hash, new_hash);
    let again = BatchSpec::from_file(&dir.path().join("study.toml")).unwrap();
    refused(
        &again,
        &[
            out.display().to_string().as_str(),
            "another study",
            "base model m.toml",
            "content differs",
            &old_hash,
            &new_hash,
            "--out",
        ],
    );

    // a spec with the same keys over another model file
    std::fs::write(dir.path().join("m.toml"), &original).unwrap();
    std::fs::write(dir.path().join("other_m.toml"), edited).unwrap();
    std::fs::write(
        dir.path().join("other.toml"),
        "name = \"other\"\nmodel = \"other_m.toml\"\nanalyses = [\"info\", \"modes\"]\n[sweep.model]\nchain.x = [1, 2]\nchain.y = [0]\n",
    )
    .unwrap();
    let other = BatchSpec::from_file(&dir.path().join("other.toml")).unwrap();
    refused(
        &other,
        &[
            "another study",
            "`other`",
            "base model",
            &format!("m.toml ({old_hash})"),
            &format!("other_m.toml ({new_hash})"),
        ],
    );

    // the same study again, its base model as it was: resumed
    let info = run(&spec, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!((info.ran, info.resumed), (0, 3));
    // the same content under another name is the same base model
    std::fs::write(dir.path().join("renamed.toml"), &original).unwrap();
    std::fs::write(
        dir.path().join("renamed_study.toml"),
        "model = \"./renamed.toml\"\nanalyses = [\"info\", \"modes\"]\n[sweep.model]\nchain.x = [1, 2, 3]\nchain.y = [0]\n",
    )
    .unwrap();
    let renamed = BatchSpec::from_file(&dir.path().join("renamed_study.toml")).unwrap();
    let info = run(&renamed, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!((info.ran, info.resumed), (0, 3));
    let plan_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).unwrap()).unwrap();
    assert_eq!(
        plan_json["base_files"],
        json!([{"role": "model", "path": "renamed.toml", "hash": old_hash}])
    );

    // a plan of an earlier dashpot (no base files) is taken on its keys,
    // and the run records its base files
    strip_base_files(&out);
    std::fs::write(dir.path().join("m.toml"), edited).unwrap();
    let info = run(&again, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!(info.ok, 3);
    let plan = summary::Plan::read(&out.join("plan.json"))
        .unwrap()
        .unwrap();
    let files = plan.base_files.expect("the run records its base files");
    assert_eq!(files.len(), 1);
    assert_eq!(
        (files[0].path.as_str(), files[0].hash.as_deref()),
        ("m.toml", Some(new_hash.as_str()))
    );
}

#[test]
fn merge_refuses_folders_of_the_same_keys_over_other_base_files() {
    let dir = tempfile::tempdir().unwrap();
    let fake = Arc::new(FakeModes::new(dir.path().join("calls.log")));
    let (a_spec, b_spec) = (dir.path().join("a_spec"), dir.path().join("b_spec"));
    std::fs::create_dir(&a_spec).unwrap();
    std::fs::create_dir(&b_spec).unwrap();
    // shard 0 of a study, and shard 1 of the same spec over another model
    let spec_a = setup(&a_spec, "[1, 2, 3]", "[0]");
    let spec_b = setup(&b_spec, "[1, 2, 3]", "[0]");
    let edited = "[chain]\nx = 0\ny = 0\nz = 1\n";
    std::fs::write(b_spec.join("m.toml"), edited).unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(
        &spec_a,
        fake.clone(),
        options(&a, 1, Shard::new(0, 2).unwrap(), false),
    );
    run(
        &spec_b,
        fake.clone(),
        options(&b, 1, Shard::new(1, 2).unwrap(), false),
    );
    let merged = dir.path().join("merged");
    let msg = summary::merge(&[a.clone(), b.clone()], &merged)
        .unwrap_err()
        .to_string();
    let old_hash = summary::content_hash(b"[chain]\nx = 0\ny = 0\n");
    let new_hash = summary::content_hash(edited.as_bytes());
    for needle in [
        a.display().to_string().as_str(),
        b.display().to_string().as_str(),
        "different studies",
        "base model m.toml",
        &old_hash,
        &new_hash,
    ] {
        assert!(msg.contains(needle), "{needle:?} not in: {msg}");
    }
    assert!(!merged.exists(), "a refused merge writes nothing");

    // a plan of an earlier dashpot (no base files) merges on its keys
    strip_base_files(&b);
    let info = summary::merge(&[a.clone(), b.clone()], &merged).unwrap();
    assert_eq!((info.merged, info.missing.len()), (3, 0));
}

/// The `summary.shard-*` files in `out`, sorted.
fn shard_summaries(out: &Path) -> Vec<String> {
    file_names(out)
        .into_iter()
        .filter(|n| n.starts_with("summary.shard-"))
        .collect()
}

#[test]
fn a_run_removes_the_shard_summaries_of_other_shard_counts() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path(), "[1, 2, 3, 4, 5, 6]", "[0]");
    let out = dir.path().join("out");
    let fake = Arc::new(FakeModes::new(dir.path().join("calls.log")));
    for i in 0..3 {
        run(
            &spec,
            fake.clone(),
            options(&out, 1, Shard::new(i, 3).unwrap(), false),
        );
    }
    assert_eq!(shard_summaries(&out).len(), 6);
    // files that only look alike are not touched
    for other in ["summary.shard-notes.txt", "summary.shard-3-of-3.csv"] {
        std::fs::write(out.join(other), "mine").unwrap();
    }
    // the same study with 2 shards: the first one removes the 3-shard files
    run(
        &spec,
        fake.clone(),
        options(&out, 1, Shard::new(0, 2).unwrap(), true),
    );
    assert_eq!(
        shard_summaries(&out),
        [
            "summary.shard-0-of-2.csv",
            "summary.shard-0-of-2.json",
            "summary.shard-3-of-3.csv",
            "summary.shard-notes.txt"
        ]
    );
    // the other shard of the same count keeps the first one's summary
    run(
        &spec,
        fake.clone(),
        options(&out, 1, Shard::new(1, 2).unwrap(), true),
    );
    assert_eq!(shard_summaries(&out).len(), 6);
    assert!(out.join("summary.shard-0-of-2.csv").exists());
    // an unsharded run removes every shard summary
    run(&spec, fake.clone(), options(&out, 1, Shard::ALL, true));
    assert_eq!(
        shard_summaries(&out),
        ["summary.shard-3-of-3.csv", "summary.shard-notes.txt"]
    );
    assert!(out.join("summary.csv").exists());
    let m = summary::merge(std::slice::from_ref(&out), &dir.path().join("merged")).unwrap();
    assert_eq!((m.merged, m.missing.len()), (6, 0));
}
