//! `dashpot batch BATCH.toml [--jobs N] [--shard i/n] [--out DIR] [--resume]`:
//! a parameter study over generated models (see `dashpot_batch`). Each case
//! runs this same binary as a child process per analysis, on the case's
//! generated files, so a crash or an out-of-memory kill fails that case
//! only. `dashpot batch --merge DIR… --out DIR` merges shards' results.
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;
use dashpot_batch::child::ChildAnalysis;
use dashpot_batch::runner::CaseJob;
use dashpot_batch::spec::Target;
use dashpot_batch::{expand, summary, BatchSpec, RunOptions, Runner, Shard};

/// Arguments of `dashpot batch`.
#[derive(Debug, Args)]
#[command(
    after_long_help = "Logging: -v prints a line per case on stderr: started, finished (its status, \
wall time and the time of each analysis), skipped because already done (--resume), or not \
run because too large for the memory budget. Without -v only failed cases get a line."
)]
pub struct BatchArgs {
    /// The batch spec (see models/batches/).
    #[arg(required_unless_present = "merge")]
    pub batch: Option<PathBuf>,
    /// Cases running at once (each gets cores / N threads; at most the
    /// shard's case count).
    #[arg(short, long, value_name = "N", default_value_t = 1)]
    pub jobs: usize,
    /// Run shard i of n (0-based), e.g. 3/16. Default: from
    /// SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT, else the whole batch.
    ///
    /// Shard i of n writes its summary to OUT/summary.shard-i-of-n.csv and
    /// .json (the whole batch: OUT/summary.csv and .json). A run with n
    /// shards removes the summary.shard-*-of-m.* files of any other count m
    /// (a run of the whole batch: all of them) that an earlier run of the
    /// study left in OUT, since they no longer describe the folder, and
    /// names them in a note on stderr. --merge reads each case's
    /// result.json, never these files.
    #[arg(long, value_name = "i/n", allow_hyphen_values = true)]
    pub shard: Option<String>,
    /// Output folder (default: BATCH's stem + "-results"; with --merge: "merged").
    ///
    /// A folder holds one study: its sweep keys and its base files (the
    /// model, controller and scenario files the spec names; OUT/plan.json
    /// records each one's path, relative to the spec, and a hash of its
    /// content). The same study (the same sweep keys and base files of the
    /// same content; the sweep's values may have been added or removed) may
    /// run into it again, one shard or all: its case folders are kept and
    /// --resume skips the finished ones; cases that are no longer in the
    /// study stay on disk but are left out of the summaries and of --merge.
    /// A folder that holds another study's results (other sweep keys, or a
    /// base file of other content: another file, or the same one edited
    /// since) is refused, naming what differs, and nothing is written:
    /// give a fresh folder, or delete the old one if its results are no
    /// longer needed. A plan.json of an earlier dashpot, which does not
    /// record the base files, is taken on its sweep keys alone, with a
    /// warning.
    #[arg(short, long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Skip cases already finished in OUT (same inputs).
    #[arg(long)]
    pub resume: bool,
    /// With --resume: run failed cases again.
    #[arg(long, requires = "resume")]
    pub retry_failed: bool,
    /// Memory budget in GB for the running cases (default: the spec's
    /// [memory] budget_gb, else 80% of the available memory: the kernel's
    /// MemAvailable, or the room under the job's cgroup limit when less,
    /// e.g. a Slurm job's --mem; DASHPOT_MEMORY_GB replaces both).
    #[arg(long, value_name = "GB")]
    pub memory_gb: Option<f64>,
    /// List the cases of the shard (id and parameters) and exit. Checks
    /// each case's inputs as a run would before its analyses (overrides,
    /// model, controller, scenario): an invalid case is an error on stderr
    /// and the exit status is non-zero. The options of a run (--jobs,
    /// --memory-gb, --resume, --out) are refused with it.
    #[arg(long)]
    pub list: bool,
    /// Merge the results of these output folders into OUT's summary. The
    /// folders must hold one study (the same sweep keys and, where their
    /// plan.json records them, the same base files): folders of different
    /// studies are refused, naming what differs. The merge reads each
    /// case's cases/ID/result.json, not the folders' summary files. The
    /// options of a run (--jobs, --memory-gb) are refused with it.
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with_all = ["batch", "resume", "list", "shard"])]
    pub merge: Vec<PathBuf>,
}

/// The invalid cases `--list` names one by one; the rest are counted.
const MAX_LISTED_ERRORS: usize = 20;

/// The case's error message with `origin`'s position (`origin:LINE:` or
/// `origin:LINE:COL:`) replaced by `base`: the positions are in the case's
/// generated document, which `--list` does not write, so they would send
/// the reader to lines of a file that does not exist.
fn at_base(message: &str, origin: &str, base: &Path) -> String {
    let Some(mut rest) = message
        .strip_prefix(origin)
        .and_then(|r| r.strip_prefix(':'))
    else {
        return format!("{} with the case's values: {message}", base.display());
    };
    for _ in 0..2 {
        match rest.split_once(':') {
            Some((n, r)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => rest = r,
            _ => break,
        }
    }
    format!(
        "{} with the case's values: {}",
        base.display(),
        rest.trim_start()
    )
}

/// The checks a run makes of a case's inputs before its analyses compute
/// anything: the sweep's overrides apply to the base documents (else the
/// run fails the case at setup), and the generated model, controller and
/// scenario load as `info`, `certify` and `simulate` load them (model
/// generated and assembled, the controller built on it). The errors name
/// the base file and the key.
fn check_case(spec: &BatchSpec, case: &expand::Case) -> anyhow::Result<()> {
    let docs = expand::case_documents(case, &spec.dimensions).context("setup")?;
    let origin = |kind: &str| format!("<case {} {kind}>", case.id);
    let (model_origin, ctrl_origin) = (origin("model"), origin("controller"));
    let mesh = dashpot_fem::spec::parse_spec(&docs.model, &model_origin)
        .map_err(|e| anyhow::anyhow!(at_base(&e.to_string(), &model_origin, &case.model)))?;
    let plant = dashpot_fem::assembly::assemble(&mesh).map_err(|e| {
        anyhow::anyhow!(
            "{} with the case's values: assembly failed: {e}",
            case.model.display()
        )
    })?;
    if let (Some(text), Some(base)) = (&docs.controller, &case.controller) {
        let sets = crate::model::node_sets(&mesh);
        let c = dashpot_control::spec::parse_controller(text, &ctrl_origin, &sets)
            .map_err(|e| anyhow::anyhow!(at_base(&e.to_string(), &ctrl_origin, base)))?;
        c.build(plant).map_err(|e| {
            anyhow::anyhow!(
                "{} with the case's values: controller does not fit the model: {e}",
                base.display()
            )
        })?;
    }
    if let (Some(text), Some(base)) = (&docs.scenario, &case.scenario) {
        let o = origin("scenario");
        crate::commands::simulate::check_scenario(text, &o)
            .map_err(|e| anyhow::anyhow!(at_base(&format!("{e:#}"), &o, base)))?;
    }
    Ok(())
}

/// The document parsers behind a batch's sweep-key check
/// ([`BatchSpec::from_file_checked`]): keys and value types only, no mesh
/// generated and no model needed.
fn check_keys(target: Target, text: &str, origin: &str) -> Result<(), String> {
    match target {
        Target::Model => dashpot_fem::spec::check_keys(text, origin).map_err(|e| e.to_string()),
        Target::Controller => {
            dashpot_control::spec::check_keys(text, origin).map_err(|e| e.to_string())
        }
        Target::Scenario => {
            crate::commands::simulate::check_scenario(text, origin).map_err(|e| format!("{e:#}"))
        }
    }
}

/// Refuses an `--out` that cannot hold a results folder: an existing
/// file there (the batch spec itself, a model) failed only after the run
/// started, with "OUT/plan.json: Not a directory" (a merge: "OUT: File
/// exists"), and a path below a file.
fn check_out_folder(out: &Path) -> anyhow::Result<()> {
    if out.exists() && !out.is_dir() {
        bail!(
            "--out {}: is a file, not a folder; --out names the folder the results go into",
            out.display()
        );
    }
    crate::output::check_dir("--out", out)
}

/// Parses each analysis's command line as a case's child process gets
/// it (the spec's `[args]` after the arguments batch gives), so that an
/// unknown option, a value of the wrong type or an option batch already
/// sets (`--json`) is an error of the spec at its `[args]` line, before
/// the run; before, every case failed with the child's usage message.
/// The case's paths do not matter to the parse: the first case's
/// folder under `out` stands for all.
fn check_args(spec: &BatchSpec, out: &Path) -> anyhow::Result<()> {
    let case = expand::Case {
        index: 0,
        id: "c000000000000".into(),
        params: Vec::new(),
        model: spec.models[0].clone(),
        controller: spec.controllers.first().cloned(),
        scenario: spec.scenarios.first().cloned(),
    };
    let dir = out.join("cases").join(&case.id);
    let model = dir.join("model.toml");
    let controller = dir.join("controller.toml");
    let scenario = dir.join("scenario.toml");
    let job = CaseJob {
        case: &case,
        dir: &dir,
        model: &model,
        controller: case.controller.as_ref().map(|_| controller.as_path()),
        scenario: case.scenario.as_ref().map(|_| scenario.as_path()),
        dof: None,
    };
    for req in &spec.analyses {
        let child = ChildAnalysis {
            exe: PathBuf::from("dashpot"),
            kind: req.kind,
            args: req.args.clone(),
            threads: Some(1),
            timeout: None,
        };
        let argv = child.arguments(&job);
        let Err(e) = crate::command()
            .try_get_matches_from(std::iter::once("dashpot".to_string()).chain(argv.clone()))
        else {
            continue;
        };
        let why = match e.kind() {
            clap::error::ErrorKind::DisplayHelp
            | clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                "it asks for the help text instead of a run".to_string()
            }
            clap::error::ErrorKind::DisplayVersion => {
                "it asks for the version instead of a run".to_string()
            }
            _ => {
                let text = e.to_string();
                let first = text.lines().next().unwrap_or_default();
                first.strip_prefix("error: ").unwrap_or(first).to_string()
            }
        };
        let at = match req.args_line {
            Some(line) => format!("{}:{line}: args.{}", spec.file.display(), req.kind.name()),
            None => format!("{}: analysis {}", spec.file.display(), req.kind.name()),
        };
        bail!(
            "{at}: every case would fail: `dashpot {}` is not a valid command line: {why}",
            argv.join(" ")
        );
    }
    Ok(())
}

/// Refuses an option given on the command line that `--merge` or
/// `--list` ignores: neither runs a case, so `--jobs`, `--memory-gb`
/// (and, with `--list`, `--resume` and `--out`) were silently ignored;
/// their defaults are not options given.
fn refuse_unused_options(args: &BatchArgs) -> anyhow::Result<()> {
    use crate::given::given;
    let merge = !args.merge.is_empty();
    let (mode, does) = if merge {
        (
            "--merge",
            "merges the results of earlier runs and runs no case",
        )
    } else if args.list {
        (
            "--list",
            "lists and checks the cases, runs none and writes nothing",
        )
    } else {
        return Ok(());
    };
    let out = args.out.as_ref().map(|p| format!(" {}", p.display()));
    for (id, flag, value, applies, ignored) in [
        (
            "jobs",
            "--jobs",
            Some(format!(" {}", args.jobs)),
            "a run of the batch (the cases running at once)",
            true,
        ),
        (
            "memory_gb",
            "--memory-gb",
            args.memory_gb.map(|gb| format!(" {gb}")),
            "a run of the batch (the memory budget of the running cases)",
            true,
        ),
        (
            "resume",
            "--resume",
            None,
            "a run of the batch (it skips the cases finished in OUT)",
            !merge,
        ),
        (
            "out",
            "--out",
            out,
            "a run of the batch and --merge (the folder the results go into)",
            !merge,
        ),
    ] {
        if given(id) && ignored {
            let value = value.unwrap_or_default();
            bail!("{flag}{value}: applies to {applies}; {mode} {does}");
        }
    }
    Ok(())
}

/// Runs `dashpot batch`.
pub fn run(args: &BatchArgs) -> anyhow::Result<()> {
    refuse_unused_options(args)?;
    if !args.merge.is_empty() {
        let out = args.out.clone().unwrap_or_else(|| PathBuf::from("merged"));
        check_out_folder(&out)?;
        let info = summary::merge(&args.merge, &out)?;
        println!(
            "merged {} cases ({} ok, {} failed, {} too large; {} duplicates) into {}",
            info.merged,
            info.ok,
            info.failed,
            info.skipped,
            info.duplicates,
            out.join("summary.csv").display()
        );
        for dir in &info.repeated {
            tracing::warn!(
                "{}: this folder was given to --merge more than once; its results were read once",
                dir.display()
            );
        }
        if info.not_in_plan > 0 {
            tracing::warn!(
                "{} case result(s) left out: their folder's plan.json does not list them (cases of an earlier run of the study with other values)",
                info.not_in_plan
            );
        }
        if !info.missing.is_empty() {
            let shown: Vec<&str> = info.missing.iter().take(10).map(String::as_str).collect();
            bail!(
                "{} cases of the plan have no result: {}{}",
                info.missing.len(),
                shown.join(", "),
                if info.missing.len() > 10 { ", …" } else { "" }
            );
        }
        return Ok(());
    }
    let batch = args.batch.as_ref().expect("clap requires BATCH");
    let spec = BatchSpec::from_file_checked(batch, &check_keys)?;
    let shard = match &args.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard::from_slurm(|k| std::env::var(k).ok())?.unwrap_or(Shard::ALL),
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = batch
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        PathBuf::from(format!("{stem}-results"))
    });
    check_args(&spec, &out)?;
    if args.list {
        let cases = expand::expand(&spec)?;
        let mine = shard.select(&cases);
        let mut invalid = 0usize;
        for c in &mine {
            let params: Vec<String> = c.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
            println!("{} {:>5} {}", c.id, c.index, params.join(" "));
            if let Err(e) = check_case(&spec, c) {
                invalid += 1;
                if invalid <= MAX_LISTED_ERRORS {
                    eprintln!(
                        "error: case {} ({}): {}",
                        c.id,
                        params.join(" "),
                        crate::error_message(&e)
                    );
                }
            }
        }
        if invalid > 0 {
            if invalid > MAX_LISTED_ERRORS {
                eprintln!("error: … and {} more", invalid - MAX_LISTED_ERRORS);
            }
            bail!(
                "{invalid} of {} cases in shard {} of {} are invalid: a run would fail them",
                mine.len(),
                shard.label(),
                batch.display()
            );
        }
        return Ok(());
    }
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    check_out_folder(&out)?;
    let budget_gb = args.memory_gb.or(spec.memory.budget_gb);
    let budget_bytes = match budget_gb {
        // `inf` printed as a budget of 18446744073.7 GB
        Some(gb) if gb > 0.0 && gb.is_finite() => (gb * 1e9) as u64,
        Some(gb) => bail!("memory budget {gb} GB must be positive and finite"),
        None => crate::memory::available_bytes()
            .map(|b| b / 10 * 8)
            .unwrap_or(8_000_000_000),
    };
    let exe = std::env::current_exe().context("cannot find the dashpot executable")?;
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    // more jobs than the shard has cases never run: the header said "64
    // jobs × 1 threads" for 2 cases, and each case got a 64th of the cores
    let shard_cases = shard.size(spec.case_count());
    let jobs = args.jobs.min(shard_cases.max(1));
    // a job array with more tasks than the study has cases: the spare
    // tasks end at once (status 0, so the array does not count them as
    // failed), and say why
    if shard_cases == 0 {
        tracing::warn!(
            "shard {} has no cases: the study has {} case(s), fewer than its {} shards; this task has nothing to do (use at most {} shards)",
            shard.label(),
            spec.case_count(),
            shard.count,
            spec.case_count()
        );
    }
    let threads = (cores / jobs).max(1);
    let (analyses, sizer) = dashpot_batch::child_analyses(&spec, &exe, Some(threads));
    let options = RunOptions {
        out: out.clone(),
        jobs,
        shard,
        resume: args.resume,
        retry_failed: args.retry_failed,
        budget_bytes,
        memory: spec.memory.model(),
        // the bar on a terminal, not with -q (as `modes`' spinner)
        progress: std::io::stderr().is_terminal() && tracing::enabled!(tracing::Level::WARN),
    };
    // -q: only errors on stderr, so no header either
    if tracing::enabled!(tracing::Level::WARN) {
        eprintln!(
            "batch {}: {} cases; shard {}; {} jobs × {} threads; memory budget {:.1} GB; output {}",
            spec.name,
            spec.case_count(),
            shard.label(),
            jobs,
            threads,
            budget_bytes as f64 / 1e9,
            out.display()
        );
    }
    let info = Runner {
        spec: &spec,
        analyses,
        sizer,
        options,
    }
    .run()?;
    println!(
        "{} of {} cases in shard {}: {} ok, {} failed, {} too large for the budget ({} run now, {} already done) in {:.1} s",
        info.shard_cases,
        info.total_cases,
        shard.label(),
        info.ok,
        info.failed,
        info.skipped,
        info.ran,
        info.resumed,
        info.wall_s
    );
    println!(
        "summary: {} and {}",
        info.summary_csv.display(),
        info.summary_json.display()
    );
    if info.failed + info.skipped > 0 {
        bail!(
            "{} case(s) failed and {} did not fit the memory budget (errors in {})",
            info.failed,
            info.skipped,
            info.summary_csv.display()
        );
    }
    Ok(())
}
