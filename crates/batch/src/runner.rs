//! Running the cases of a shard: bounded parallelism (`jobs`), memory
//! admission, failure isolation, atomic per-case results and resume.
//!
//! Output layout under `out/`:
//!
//! ```text
//! plan.json                    every case of the batch (all shards): id, index, shard, params;
//!                              the base files (path and content hash)
//! cases/<id>/model.toml        the generated documents of the case
//! cases/<id>/controller.toml
//! cases/<id>/<analysis>.json   analysis outputs (written by the analysis)
//! cases/<id>/<analysis>.log    its stdout/stderr (child-process analyses)
//! cases/<id>/result.json       written last, atomically: the case is finished
//! summary.csv, summary.json    this run's cases (summary.shard-I-of-N.* when sharded)
//! ```
//!
//! A run with N shards (N = 1 unsharded) removes the shard summaries of
//! other shard counts that an earlier run of the study left in the folder
//! ([`remove_stale_shard_summaries`]); `summary.csv` and `summary.json`
//! are kept (a merge may have written them).
//!
//! A case is finished exactly when its `result.json` exists, and that file
//! is written by rename, so a killed run leaves every case either finished
//! or not started as far as `--resume` can tell: resume skips the
//! finished ones (unless their inputs changed: the result records a
//! fingerprint of the generated documents and the analyses) and runs the
//! rest.
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::error::{BatchError, Result};
use crate::expand::{case_documents, expand, fnv1a64, Case, Shard};
use crate::memory::{Admission, Budget, MemoryModel};
use crate::spec::BatchSpec;
use crate::summary::{self, Figures};

/// The `tracing` target of the per-case progress lines (started, finished
/// with its time, already done, too large): info level, so `dashpot -v`
/// shows them, while the CLI's default filter keeps this target at warn
/// level (a long batch would print a line per case).
pub const PROGRESS_TARGET: &str = "dashpot_batch::case";

/// `id (name=value …)` of a case, for log lines.
fn case_label(case: &Case) -> String {
    let params: Vec<String> = case
        .params
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if params.is_empty() {
        case.id.clone()
    } else {
        format!("{} ({})", case.id, params.join(" "))
    }
}

/// What an analysis sees of a case.
#[derive(Debug)]
pub struct CaseJob<'a> {
    pub case: &'a Case,
    /// The case folder (`out/cases/<id>`); outputs go here.
    pub dir: &'a Path,
    /// The generated model spec of the case.
    pub model: &'a Path,
    pub controller: Option<&'a Path>,
    pub scenario: Option<&'a Path>,
    /// DOF of the model, when a [`Sizer`] ran.
    pub dof: Option<usize>,
}

/// What an analysis returns on success.
#[derive(Clone, Debug, Default)]
pub struct AnalysisOutput {
    /// Its JSON output, read for the summary (f1, min ζ, verdict, DOF).
    pub json: Option<serde_json::Value>,
    /// Peak resident memory of the process that ran it, in bytes.
    pub peak_rss_bytes: Option<u64>,
}

/// An analysis failure: the message (the child's error), its memory, and
/// any JSON it still wrote (a `not certified` certificate exits non-zero
/// but its verdict belongs in the summary).
#[derive(Clone, Debug)]
pub struct AnalysisFailure {
    pub message: String,
    pub peak_rss_bytes: Option<u64>,
    pub json: Option<serde_json::Value>,
}

impl AnalysisFailure {
    pub fn new(message: impl Into<String>) -> Self {
        AnalysisFailure {
            message: message.into(),
            peak_rss_bytes: None,
            json: None,
        }
    }
}

/// One analysis run on each case. The real implementation runs the
/// `dashpot` binary as a child process ([`crate::child::ChildAnalysis`]);
/// tests inject fakes.
pub trait Analysis: Send + Sync {
    /// The name used in file names and the summary (`modes`).
    fn name(&self) -> &str;
    /// Runs on one case. A panic is caught and recorded as a failure.
    fn run(&self, job: &CaseJob<'_>) -> std::result::Result<AnalysisOutput, AnalysisFailure>;
}

/// Finds a case's DOF count before memory admission.
pub trait Sizer: Send + Sync {
    /// The DOF count; may also return the output of the analysis it ran
    /// (`(name, output, wall seconds)`), which then is not run again.
    fn size(&self, job: &CaseJob<'_>) -> std::result::Result<Sizing, AnalysisFailure>;
}

/// The result of sizing a case.
#[derive(Clone, Debug)]
pub struct Sizing {
    pub dof: usize,
    pub analysis: Option<(String, AnalysisOutput, f64)>,
}

/// A [`Sizer`] that runs an analysis (e.g. `info`) and reads the DOF count
/// at the first of some JSON pointers of its output that holds an integer
/// (e.g. `/summary/dofs`, `/dof`).
pub struct AnalysisSizer {
    pub analysis: Arc<dyn Analysis>,
    pub dof_pointers: Vec<String>,
}

impl Sizer for AnalysisSizer {
    fn size(&self, job: &CaseJob<'_>) -> std::result::Result<Sizing, AnalysisFailure> {
        let t = Instant::now();
        let out = catch(|| self.analysis.run(job)).map_err(|mut f| {
            f.message = format!("{}: {}", self.analysis.name(), f.message);
            f
        })?;
        let wall = t.elapsed().as_secs_f64();
        let dof = out
            .json
            .as_ref()
            .and_then(|j| {
                self.dof_pointers
                    .iter()
                    .find_map(|p| j.pointer(p).and_then(|v| v.as_u64()))
            })
            .ok_or_else(|| AnalysisFailure {
                message: format!(
                    "{}: output has no DOF count at {}",
                    self.analysis.name(),
                    self.dof_pointers.join(" or ")
                ),
                peak_rss_bytes: out.peak_rss_bytes,
                json: out.json.clone(),
            })?;
        Ok(Sizing {
            dof: dof as usize,
            analysis: Some((self.analysis.name().to_string(), out, wall)),
        })
    }
}

/// A case's status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CaseStatus {
    /// Every analysis succeeded.
    Ok,
    /// At least one analysis (or the case setup) failed; see `error`.
    Failed,
    /// Not run: its memory estimate exceeds the whole budget. Resume
    /// tries it again (the budget may be larger then).
    Skipped,
}

/// One analysis of one case, as recorded.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct AnalysisRecord {
    pub name: String,
    pub ok: bool,
    pub wall_s: f64,
    pub peak_rss_bytes: Option<u64>,
    pub error: Option<String>,
}

/// `cases/<id>/result.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CaseResult {
    pub id: String,
    pub index: usize,
    pub params: serde_json::Map<String, serde_json::Value>,
    pub status: CaseStatus,
    /// The first error (which analysis, and its message).
    pub error: Option<String>,
    pub dof: Option<usize>,
    pub estimated_bytes: Option<u64>,
    #[serde(flatten)]
    pub figures: Figures,
    pub analyses: Vec<AnalysisRecord>,
    /// Wall time of the whole case.
    pub wall_s: f64,
    /// Largest peak RSS over the case's analyses.
    pub peak_rss_bytes: Option<u64>,
    /// Hash of the generated documents and the analyses; resume reruns a
    /// case whose fingerprint changed.
    pub fingerprint: String,
    pub shard: String,
    pub finished_unix: u64,
}

impl CaseResult {
    /// Reads a result file.
    pub fn read(path: &Path) -> Result<CaseResult> {
        let text = std::fs::read_to_string(path).map_err(|e| BatchError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| BatchError::Results {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }
}

/// Options of a run (Params in).
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// Cases running at once (≥ 1).
    pub jobs: usize,
    pub shard: Shard,
    /// Skip cases whose result exists with an unchanged fingerprint.
    pub resume: bool,
    /// With `resume`: run failed cases again.
    pub retry_failed: bool,
    /// Memory budget in bytes.
    pub budget_bytes: u64,
    pub memory: MemoryModel,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

/// What a run did (Info out).
#[derive(Clone, Debug, Default)]
pub struct RunInfo {
    /// Cases in the whole batch.
    pub total_cases: usize,
    /// Cases in this shard.
    pub shard_cases: usize,
    /// Cases run now.
    pub ran: usize,
    /// Cases skipped because already finished (resume).
    pub resumed: usize,
    pub ok: usize,
    pub failed: usize,
    pub skipped: usize,
    pub wall_s: f64,
    /// Largest sum of memory reservations at any moment.
    pub peak_reserved_bytes: u64,
    pub summary_csv: PathBuf,
    pub summary_json: PathBuf,
}

/// Runs a batch: expands, shards, and runs every case of the shard with
/// the given analyses.
pub struct Runner<'a> {
    pub spec: &'a BatchSpec,
    pub analyses: Vec<Arc<dyn Analysis>>,
    pub sizer: Option<Arc<dyn Sizer>>,
    pub options: RunOptions,
}

/// The file names of this run's summaries.
pub fn summary_paths(out: &Path, shard: Shard) -> (PathBuf, PathBuf) {
    if shard.count == 1 {
        (out.join("summary.csv"), out.join("summary.json"))
    } else {
        let stem = format!("summary.shard-{}-of-{}", shard.index, shard.count);
        (
            out.join(format!("{stem}.csv")),
            out.join(format!("{stem}.json")),
        )
    }
}

/// The shard count of a shard summary's file name
/// (`summary.shard-I-of-N.csv` or `.json`, I < N), else `None`.
pub fn shard_summary_count(file_name: &str) -> Option<usize> {
    let stem = file_name
        .strip_prefix("summary.shard-")?
        .strip_suffix(".csv")
        .or_else(|| {
            file_name
                .strip_prefix("summary.shard-")?
                .strip_suffix(".json")
        })?;
    let (i, n) = stem.split_once("-of-")?;
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(i) || !digits(n) {
        return None;
    }
    let (i, n): (usize, usize) = (i.parse().ok()?, n.parse().ok()?);
    (i < n).then_some(n)
}

/// Removes the shard summaries (`summary.shard-I-of-N.*`) in `out` whose
/// shard count N is not `count` (1: an unsharded run): an earlier run of
/// the study with another shard count left them, and they no longer
/// describe the folder (the study's cases are now run in other shards).
/// The folder holds one study ([`summary::check_output_folder`]), so they
/// are this study's. Returns the files removed, sorted; a file that
/// cannot be removed is a warning, not an error (the run goes on).
pub fn remove_stale_shard_summaries(out: &Path, count: usize) -> Result<Vec<PathBuf>> {
    let entries = match std::fs::read_dir(out) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(BatchError::io(out, e)),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| BatchError::io(out, e))?;
        let name = entry.file_name();
        let Some(n) = name.to_str().and_then(shard_summary_count) else {
            continue;
        };
        if n == count || !entry.file_type().is_ok_and(|t| t.is_file()) {
            continue;
        }
        let path = entry.path();
        match std::fs::remove_file(&path) {
            Ok(()) => removed.push(path),
            // another shard of this run removed it first
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!(
                "cannot remove {}, a summary of an earlier run with {n} shards: {e}; it is \
                 stale, do not use it",
                path.display()
            ),
        }
    }
    removed.sort();
    Ok(removed)
}

fn status_word(s: CaseStatus) -> &'static str {
    match s {
        CaseStatus::Ok => "ok",
        CaseStatus::Failed => "failed",
        CaseStatus::Skipped => "too large",
    }
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn catch<T>(
    f: impl FnOnce() -> std::result::Result<T, AnalysisFailure>,
) -> std::result::Result<T, AnalysisFailure> {
    match std::panic::catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(AnalysisFailure::new(format!("panicked: {msg}")))
        }
    }
}

/// Writes bytes atomically, creating the parent folder.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).map_err(|e| BatchError::io(p, e))?;
    }
    dashpot_core::atomic::write_atomic(path, |w| std::io::Write::write_all(w, bytes))
        .map_err(|e| BatchError::io(path, e))
}

/// Stamps a case result with its wall time and finish time and writes it
/// atomically to `path`: the one place a case's `result.json` lands.
fn seal(r: &mut CaseResult, t0: Instant, path: &Path) -> Result<()> {
    r.wall_s = t0.elapsed().as_secs_f64();
    r.finished_unix = now_unix();
    write_file(path, &serde_json::to_vec_pretty(r).expect("serializable"))
}

struct Shared<'a> {
    results: Mutex<Vec<Option<CaseResult>>>,
    /// Cases in the shard.
    cases: usize,
    counts: Mutex<(usize, usize, usize, usize)>, // ran, ok, failed, skipped
    bar: ProgressBar,
    budget: Budget,
    last_summary: Mutex<Instant>,
    spec: &'a BatchSpec,
    options: &'a RunOptions,
    param_names: Vec<String>,
    analysis_names: Vec<String>,
}

impl Runner<'_> {
    /// Runs the shard. Errors only for problems with the output folder;
    /// every case-level problem is recorded in that case's result.
    pub fn run(&self) -> Result<RunInfo> {
        let t0 = Instant::now();
        let o = &self.options;
        let spec = self.spec;
        let cases = expand(spec)?;
        let mine = o.shard.select(&cases);
        summary::check_output_folder(&o.out, spec)?;
        std::fs::create_dir_all(o.out.join("cases")).map_err(|e| BatchError::io(&o.out, e))?;
        summary::write_plan(&o.out.join("plan.json"), spec, &cases)?;
        let stale = remove_stale_shard_summaries(&o.out, o.shard.count)?;
        if !stale.is_empty() {
            let names: Vec<String> = stale
                .iter()
                .filter_map(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .collect();
            let this = if o.shard.count == 1 {
                "this run is not sharded".to_string()
            } else {
                format!("this run has {} shards", o.shard.count)
            };
            tracing::warn!(
                "removed {} stale summary file(s) of an earlier run of this study with another \
                 shard count from {}: {} ({this}; `dashpot batch --merge` reads the case \
                 results, not these files)",
                names.len(),
                o.out.display(),
                names.join(", "),
            );
        }

        let param_names: Vec<String> = spec.dimensions.iter().map(|d| d.name()).collect();
        let analysis_names: Vec<String> =
            self.analyses.iter().map(|a| a.name().to_string()).collect();
        let bar = if o.progress {
            ProgressBar::with_draw_target(Some(mine.len() as u64), ProgressDrawTarget::stderr())
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} cases  {msg}  elapsed {elapsed} ETA {eta}",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        bar.set_prefix(format!("batch {} shard {}", spec.name, o.shard.label()));
        let shared = Shared {
            results: Mutex::new(vec![None; mine.len()]),
            cases: mine.len(),
            counts: Mutex::new((0, 0, 0, 0)),
            bar,
            budget: Budget::new(o.budget_bytes, o.memory),
            last_summary: Mutex::new(Instant::now()),
            spec,
            options: o,
            param_names,
            analysis_names,
        };
        let resumed = AtomicUsize::new(0);
        let next = AtomicUsize::new(0);
        let jobs = o.jobs.max(1).min(mine.len().max(1));
        let fatal: Mutex<Option<BatchError>> = Mutex::new(None);
        std::thread::scope(|s| {
            for _ in 0..jobs {
                s.spawn(|| loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    if k >= mine.len() || fatal.lock().unwrap().is_some() {
                        break;
                    }
                    match self.case(mine[k], &shared) {
                        Ok((result, was_resumed)) => {
                            if was_resumed {
                                resumed.fetch_add(1, Ordering::SeqCst);
                            }
                            self.finished(k, mine[k], result, was_resumed, &shared);
                        }
                        Err(e) => {
                            *fatal.lock().unwrap() = Some(e);
                            break;
                        }
                    }
                });
            }
        });
        if let Some(e) = fatal.into_inner().unwrap() {
            shared.bar.abandon();
            return Err(e);
        }
        shared.bar.finish();
        let (csv, json) = summary_paths(&o.out, o.shard);
        self.write_summaries(&shared)?;
        let (ran, ok, failed, skipped) = *shared.counts.lock().unwrap();
        Ok(RunInfo {
            total_cases: cases.len(),
            shard_cases: mine.len(),
            ran,
            resumed: resumed.into_inner(),
            ok,
            failed,
            skipped,
            wall_s: t0.elapsed().as_secs_f64(),
            peak_reserved_bytes: shared.budget.peak_reserved(),
            summary_csv: csv,
            summary_json: json,
        })
    }

    fn finished(
        &self,
        k: usize,
        case: &Case,
        result: CaseResult,
        was_resumed: bool,
        sh: &Shared<'_>,
    ) {
        let done = {
            let mut c = sh.counts.lock().unwrap();
            if !was_resumed {
                c.0 += 1;
            }
            match result.status {
                CaseStatus::Ok => c.1 += 1,
                CaseStatus::Failed => c.2 += 1,
                CaseStatus::Skipped => c.3 += 1,
            }
            let mut msg = format!("{} ok, {} failed", c.1, c.2);
            if c.3 > 0 {
                msg.push_str(&format!(", {} too large", c.3));
            }
            sh.bar.set_message(msg);
            c.1 + c.2 + c.3
        };
        // a visible progress bar is redrawn only when a line is printed
        let verbose = tracing::enabled!(target: PROGRESS_TARGET, tracing::Level::INFO);
        let failed = result.status == CaseStatus::Failed && !was_resumed;
        let (label, of) = (case_label(case), sh.cases);
        if verbose || failed {
            sh.bar.suspend(|| {
                if was_resumed {
                    tracing::info!(
                        target: PROGRESS_TARGET,
                        "[{done}/{of}] case {label}: skipped, already {} in an earlier run",
                        status_word(result.status)
                    );
                    return;
                }
                let times: Vec<String> = result
                    .analyses
                    .iter()
                    .map(|a| format!("{} {:.2} s", a.name, a.wall_s))
                    .collect();
                match result.status {
                    CaseStatus::Ok => tracing::info!(
                        target: PROGRESS_TARGET,
                        "[{done}/{of}] case {label}: ok in {:.2} s ({})",
                        result.wall_s,
                        times.join(", ")
                    ),
                    CaseStatus::Failed => tracing::warn!(
                        "case {} failed: {}",
                        result.id,
                        result.error.as_deref().unwrap_or("?")
                    ),
                    CaseStatus::Skipped => tracing::info!(
                        target: PROGRESS_TARGET,
                        "[{done}/{of}] case {label}: not run, {}",
                        result.error.as_deref().unwrap_or("too large for the memory budget")
                    ),
                }
                if result.status == CaseStatus::Failed {
                    tracing::info!(
                        target: PROGRESS_TARGET,
                        "[{done}/{of}] case {label}: failed in {:.2} s ({})",
                        result.wall_s,
                        times.join(", ")
                    );
                }
            });
        }
        sh.results.lock().unwrap()[k] = Some(result);
        sh.bar.inc(1);
        // keep a partial summary on disk during long runs
        let due = {
            let mut last = sh.last_summary.lock().unwrap();
            if last.elapsed() > Duration::from_secs(5) {
                *last = Instant::now();
                true
            } else {
                false
            }
        };
        if due {
            if let Err(e) = self.write_summaries(sh) {
                tracing::warn!("cannot write the partial summary: {e}");
            }
        }
    }

    fn write_summaries(&self, sh: &Shared<'_>) -> Result<()> {
        let results: Vec<CaseResult> = sh
            .results
            .lock()
            .unwrap()
            .iter()
            .flatten()
            .cloned()
            .collect();
        let (csv, json) = summary_paths(&sh.options.out, sh.options.shard);
        summary::write_summary(
            &csv,
            &json,
            &sh.spec.name,
            &sh.options.shard.label(),
            &sh.param_names,
            &sh.analysis_names,
            &results,
        )
    }

    /// Runs (or resumes) one case. `Err` only for output-folder problems.
    fn case(&self, case: &Case, sh: &Shared<'_>) -> Result<(CaseResult, bool)> {
        let o = sh.options;
        let t0 = Instant::now();
        let dir = o.out.join("cases").join(&case.id);
        let result_path = dir.join("result.json");
        let mut result = CaseResult {
            id: case.id.clone(),
            index: case.index,
            params: case
                .params
                .iter()
                .map(|(k, v)| (k.clone(), v.to_json()))
                .collect(),
            status: CaseStatus::Ok,
            error: None,
            dof: None,
            estimated_bytes: None,
            figures: Figures::default(),
            analyses: Vec::new(),
            wall_s: 0.0,
            peak_rss_bytes: None,
            fingerprint: String::new(),
            shard: o.shard.label(),
            finished_unix: 0,
        };
        let fail = |mut r: CaseResult, msg: String| -> Result<(CaseResult, bool)> {
            r.status = CaseStatus::Failed;
            r.error = Some(msg);
            seal(&mut r, t0, &result_path)?;
            Ok((r, false))
        };

        // 1. generate the documents; their hash is the fingerprint
        let docs = match case_documents(case, &self.spec.dimensions) {
            Ok(d) => d,
            Err(e) => {
                std::fs::create_dir_all(&dir).map_err(|e| BatchError::io(&dir, e))?;
                return fail(result, format!("setup: {e}"));
            }
        };
        let mut fp_text = docs.model.clone();
        for part in [&docs.controller, &docs.scenario] {
            fp_text.push_str("\n\u{0}\n");
            fp_text.push_str(part.as_deref().unwrap_or(""));
        }
        for a in &self.spec.analyses {
            fp_text.push_str(&format!("\n\u{0}{}:{:?}", a.kind.name(), a.args));
        }
        for a in &self.analyses {
            fp_text.push_str(&format!("\n\u{1}{}", a.name()));
        }
        result.fingerprint = format!("{:016x}", fnv1a64(fp_text.as_bytes()));

        // 2. resume
        if o.resume && result_path.exists() {
            match CaseResult::read(&result_path) {
                Ok(old) if old.fingerprint == result.fingerprint => {
                    let done = match old.status {
                        CaseStatus::Ok => true,
                        CaseStatus::Failed => !o.retry_failed,
                        CaseStatus::Skipped => false,
                    };
                    if done {
                        return Ok((old, true));
                    }
                }
                Ok(_) => tracing::info!(
                    "case {}: inputs changed since its result; running again",
                    case.id
                ),
                Err(e) => {
                    tracing::warn!("case {}: unreadable result ({e}); running again", case.id)
                }
            }
        }

        if tracing::enabled!(target: PROGRESS_TARGET, tracing::Level::INFO) {
            sh.bar.suspend(
                || tracing::info!(target: PROGRESS_TARGET, "case {}: started", case_label(case)),
            );
        }

        // 3. write the case inputs
        let model = dir.join("model.toml");
        write_file(&model, docs.model.as_bytes())?;
        let controller = match &docs.controller {
            Some(c) => {
                let p = dir.join("controller.toml");
                write_file(&p, c.as_bytes())?;
                Some(p)
            }
            None => None,
        };
        let scenario = match &docs.scenario {
            Some(c) => {
                let p = dir.join("scenario.toml");
                write_file(&p, c.as_bytes())?;
                Some(p)
            }
            None => None,
        };
        let mut job = CaseJob {
            case,
            dir: &dir,
            model: &model,
            controller: controller.as_deref(),
            scenario: scenario.as_deref(),
            dof: None,
        };

        // 4. size it, and wait for memory
        let mut outputs: Vec<(String, serde_json::Value)> = Vec::new();
        let mut done_by_sizer: Option<String> = None;
        let mut reserved = 0u64;
        if let Some(sizer) = &self.sizer {
            let t = Instant::now();
            match catch(|| sizer.size(&job)) {
                Ok(sz) => {
                    job.dof = Some(sz.dof);
                    result.dof = Some(sz.dof);
                    if let Some((name, out, wall)) = sz.analysis {
                        result.analyses.push(AnalysisRecord {
                            name: name.clone(),
                            ok: true,
                            wall_s: wall,
                            peak_rss_bytes: out.peak_rss_bytes,
                            error: None,
                        });
                        if let Some(j) = out.json {
                            outputs.push((name.clone(), j));
                        }
                        done_by_sizer = Some(name);
                    }
                }
                Err(f) => {
                    result.analyses.push(AnalysisRecord {
                        name: "size".into(),
                        ok: false,
                        wall_s: t.elapsed().as_secs_f64(),
                        peak_rss_bytes: f.peak_rss_bytes,
                        error: Some(f.message.clone()),
                    });
                    result.peak_rss_bytes = f.peak_rss_bytes;
                    return fail(result, format!("size: {}", f.message));
                }
            }
            let n = job.dof.unwrap_or(0);
            match sh.budget.admit(n) {
                Admission::Granted { bytes } => {
                    reserved = bytes;
                    result.estimated_bytes = Some(bytes);
                }
                Admission::TooLarge { bytes, total } => {
                    result.status = CaseStatus::Skipped;
                    result.estimated_bytes = Some(bytes);
                    result.error = Some(format!(
                        "estimated {:.2} GB for {n} DOF exceeds the memory budget of {:.2} GB",
                        bytes as f64 / 1e9,
                        total as f64 / 1e9
                    ));
                    seal(&mut result, t0, &result_path)?;
                    return Ok((result, false));
                }
            }
        }

        // 5. the analyses; a failure is recorded and the others still run
        for a in &self.analyses {
            if done_by_sizer.as_deref() == Some(a.name()) {
                continue;
            }
            let t = Instant::now();
            let r = catch(|| a.run(&job));
            let wall = t.elapsed().as_secs_f64();
            match r {
                Ok(out) => {
                    result.analyses.push(AnalysisRecord {
                        name: a.name().to_string(),
                        ok: true,
                        wall_s: wall,
                        peak_rss_bytes: out.peak_rss_bytes,
                        error: None,
                    });
                    if let Some(j) = out.json {
                        outputs.push((a.name().to_string(), j));
                    }
                }
                Err(f) => {
                    if let Some(j) = f.json {
                        outputs.push((a.name().to_string(), j));
                    }
                    if result.error.is_none() {
                        result.error = Some(format!("{}: {}", a.name(), f.message));
                    }
                    result.status = CaseStatus::Failed;
                    result.analyses.push(AnalysisRecord {
                        name: a.name().to_string(),
                        ok: false,
                        wall_s: wall,
                        peak_rss_bytes: f.peak_rss_bytes,
                        error: Some(f.message),
                    });
                }
            }
        }
        result.peak_rss_bytes = result
            .analyses
            .iter()
            .filter_map(|a| a.peak_rss_bytes)
            .max();
        if reserved > 0 {
            sh.budget.release(reserved);
            if let Some(p) = result.peak_rss_bytes {
                sh.budget.observe(reserved, p);
            }
        }
        result.figures = Figures::from_outputs(&outputs);
        if result.dof.is_none() {
            result.dof = summary::dof_from_outputs(&outputs);
        }
        seal(&mut result, t0, &result_path)?;
        Ok((result, false))
    }
}
