//! Summaries: the figures read from each case's analysis outputs, the
//! plan of a batch, `summary.csv` / `summary.json`, and merging the
//! results of several shards (or runs) into one summary.
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::error::{BatchError, Result};
use crate::expand::{fnv1a64, Case};
use crate::runner::{write_file, CaseResult, CaseStatus};
use crate::spec::{BatchSpec, Target};

/// The headline figures of a case, read from its analysis outputs.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Figures {
    /// Lowest non-rigid natural frequency (from `modes`: the first mode with
    /// `rigid_body == false`; else the open-loop table of `report`), Hz.
    pub f1_hz: Option<f64>,
    /// Smallest damping ratio ζ = −Re λ / |λ| over the non-rigid damped
    /// closed-loop modes (from `damped`, else the closed-loop table of
    /// `report`).
    pub min_damping_ratio: Option<f64>,
    /// The certificate's verdict (from `certify`).
    pub verdict: Option<String>,
}

fn modes_of(v: &Value) -> impl Iterator<Item = &Value> {
    v.get("modes")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
}

/// A rigid-body mode: `modes` and `damped` say `"rigid_body": true`, a
/// `report` table's row `"kind": "rigid_body"` (before, a report's rows
/// were never rigid here, and a free-floating model's f1 and least damping
/// ratio were its rigid-body modes' 0 Hz and ζ = 0).
fn is_rigid(m: &Value) -> bool {
    m.get("rigid_body")
        .and_then(Value::as_bool)
        .unwrap_or(false)
        || m.get("kind").and_then(Value::as_str) == Some("rigid_body")
}

impl Figures {
    /// Reads the figures from `(analysis name, JSON output)` pairs.
    pub fn from_outputs(outputs: &[(String, Value)]) -> Figures {
        let get = |name: &str| outputs.iter().find(|(n, _)| n == name).map(|(_, v)| v);
        // a report table's modes and its real poles (listed apart from
        // them; an unstable real pole, ζ = −1, is the least damped)
        let report_rows = |table: &str| -> Vec<&Value> {
            ["rows", "overdamped"]
                .iter()
                .filter_map(|list| get("report")?.pointer(&format!("/{table}/{list}")))
                .filter_map(Value::as_array)
                .flatten()
                .collect()
        };
        let first_flexible = |rows: Vec<&Value>| {
            rows.into_iter()
                .filter(|m| !is_rigid(m))
                .find_map(|m| m.get("frequency_hz").and_then(Value::as_f64))
        };
        let least_damped = |rows: Vec<&Value>| {
            rows.into_iter()
                .filter(|m| !is_rigid(m))
                .filter_map(|m| m.get("damping_ratio").and_then(Value::as_f64))
                .filter(|z| z.is_finite())
                .reduce(f64::min)
        };
        let f1_hz = get("modes")
            .and_then(|v| first_flexible(modes_of(v).collect()))
            .or_else(|| first_flexible(report_rows("open_loop")));
        let min_damping_ratio = get("damped")
            .and_then(|v| least_damped(modes_of(v).collect()))
            .or_else(|| least_damped(report_rows("closed_loop")));
        let verdict = get("certify")
            .and_then(|v| v.get("verdict"))
            .or_else(|| get("report").and_then(|v| v.pointer("/certificate/verdict")))
            .and_then(Value::as_str)
            .map(str::to_string);
        Figures {
            f1_hz,
            min_damping_ratio,
            verdict,
        }
    }
}

/// The DOF count from the first output that has one (`info`:
/// `/summary/dofs`; `modes`: `/dof`).
pub fn dof_from_outputs(outputs: &[(String, Value)]) -> Option<usize> {
    outputs
        .iter()
        .find_map(|(_, v)| {
            v.pointer("/summary/dofs")
                .or_else(|| v.pointer("/model/dof"))
                .or_else(|| v.get("dof"))
                .and_then(Value::as_u64)
        })
        .map(|d| d as usize)
}

/// What an output folder's `plan.json` says about the study it holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The batch's name.
    pub name: String,
    /// The parameter names in dimension order (the summary's columns).
    pub params: Vec<String>,
    /// The sweep keys (parameter names), sorted: they make up the case
    /// ids, so two plans with other keys are two different studies.
    pub keys: Vec<String>,
    /// The ids of every case of the plan.
    pub ids: Vec<String>,
    /// The study's base files (`base_files`); `None` for a plan written
    /// before plans recorded them: then whose base files its results are
    /// of is unknown.
    pub base_files: Option<Vec<BaseFile>>,
}

/// A base file of a study (a model, controller or scenario document the
/// sweeps override): part of what makes two runs one study, with the
/// sweep keys. Two studies whose base files differ in content are two
/// studies, even with the same sweep keys.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BaseFile {
    /// The document: `model`, `controller` or `scenario`.
    pub role: String,
    /// The path as the batch spec gives it, relative to the spec's folder
    /// (absolute when the spec gives an absolute path), without `./`.
    pub path: String,
    /// `fnv1a64:` and 16 hex digits of 64-bit FNV-1a over the file's bytes
    /// ([`fnv1a64`], the hash of case ids and fingerprints); `None` when
    /// the file could not be read (its cases then fail at setup).
    pub hash: Option<String>,
}

impl BaseFile {
    /// `m.toml (fnv1a64:…)` for messages.
    fn text(&self) -> String {
        format!(
            "{} ({})",
            self.path,
            self.hash.as_deref().unwrap_or("unreadable")
        )
    }

    fn to_json(&self) -> Value {
        json!({"role": self.role, "path": self.path, "hash": self.hash})
    }

    fn from_json(v: &Value) -> Option<BaseFile> {
        let hash = match v.get("hash")? {
            Value::Null => None,
            Value::String(s) => Some(s.clone()),
            _ => return None,
        };
        Some(BaseFile {
            role: v.get("role")?.as_str()?.to_string(),
            path: v.get("path")?.as_str()?.to_string(),
            hash,
        })
    }
}

/// The content hash recorded for a base file (see [`BaseFile::hash`]).
pub fn content_hash(bytes: &[u8]) -> String {
    format!("fnv1a64:{:016x}", fnv1a64(bytes))
}

/// `path` relative to the folder of the spec `file` (the path as the spec
/// gives it, since the spec's paths are resolved against that folder),
/// without `.` components.
fn relative_to_spec(path: &Path, file: &Path) -> String {
    let base = file.parent().unwrap_or(Path::new(""));
    let rel = path.strip_prefix(base).unwrap_or(path);
    let clean: PathBuf = rel
        .components()
        .filter(|c| !matches!(c, std::path::Component::CurDir))
        .collect();
    clean.display().to_string()
}

/// The base files of a spec, in the order model(s), controller(s),
/// scenario(s), each with its content hash (read now).
pub fn base_files(spec: &BatchSpec) -> Vec<BaseFile> {
    let mut out = Vec::new();
    for (target, files) in [
        (Target::Model, &spec.models),
        (Target::Controller, &spec.controllers),
        (Target::Scenario, &spec.scenarios),
    ] {
        for f in files {
            out.push(BaseFile {
                role: target.as_str().to_string(),
                path: relative_to_spec(f, &spec.file),
                hash: std::fs::read(f).ok().map(|b| content_hash(&b)),
            });
        }
    }
    out
}

/// What differs between the base files `a` (of `a_name`) and `b` (of
/// `b_name`), one clause per difference; empty when they are the same
/// inputs. Files are compared role by role and in order; two files are
/// the same input when their contents hash the same (whatever their
/// paths), or, when either could not be read, when their paths are equal.
pub fn base_difference(a_name: &str, a: &[BaseFile], b_name: &str, b: &[BaseFile]) -> Vec<String> {
    let mut out = Vec::new();
    for role in ["model", "controller", "scenario"] {
        let of = |x: &[BaseFile]| -> Vec<BaseFile> {
            x.iter().filter(|f| f.role == role).cloned().collect()
        };
        let (fa, fb) = (of(a), of(b));
        let list = |x: &[BaseFile]| -> String {
            if x.is_empty() {
                "none".to_string()
            } else {
                x.iter().map(BaseFile::text).collect::<Vec<_>>().join(", ")
            }
        };
        if fa.len() != fb.len() {
            out.push(format!(
                "base {role} files: {a_name} has {}, {b_name} has {}",
                list(&fa),
                list(&fb)
            ));
            continue;
        }
        for (x, y) in fa.iter().zip(&fb) {
            let same = match (&x.hash, &y.hash) {
                (Some(hx), Some(hy)) => hx == hy,
                _ => x.path == y.path,
            };
            if same {
                continue;
            }
            if x.path == y.path {
                out.push(format!(
                    "base {role} {}: its content differs: {} in {a_name}, {} in {b_name}",
                    x.path,
                    x.hash.as_deref().unwrap_or("unreadable"),
                    y.hash.as_deref().unwrap_or("unreadable"),
                ));
            } else {
                out.push(format!(
                    "base {role}: {a_name} has {}, {b_name} has {}",
                    x.text(),
                    y.text()
                ));
            }
        }
    }
    out
}

impl Plan {
    /// Reads a `plan.json`; `None` when there is no such file.
    pub fn read(path: &Path) -> Result<Option<Plan>> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(BatchError::io(path, e)),
        };
        let bad = |message: String| BatchError::Results {
            path: path.to_path_buf(),
            message: format!("not a batch plan: {message}"),
        };
        let plan: Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let dims = plan
            .get("dimensions")
            .and_then(Value::as_array)
            .ok_or_else(|| bad("no `dimensions` list".into()))?;
        let mut keys = Vec::with_capacity(dims.len());
        for d in dims {
            let name = d
                .get("name")
                .and_then(Value::as_str)
                .ok_or_else(|| bad("a dimension without a `name`".into()))?;
            keys.push(name.to_string());
        }
        let params = keys.clone();
        keys.sort();
        let ids = plan
            .get("cases")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .filter_map(|c| c.get("id").and_then(Value::as_str).map(str::to_string))
            .collect();
        let base_files = match plan.get("base_files") {
            None => None,
            Some(v) => {
                let list = v
                    .as_array()
                    .ok_or_else(|| bad("`base_files` is not a list".into()))?;
                let mut files = Vec::with_capacity(list.len());
                for f in list {
                    files.push(BaseFile::from_json(f).ok_or_else(|| {
                        bad(format!(
                            "a `base_files` entry without `role`, `path` and `hash`: {f}"
                        ))
                    })?);
                }
                Some(files)
            }
        };
        Ok(Some(Plan {
            name: plan
                .get("name")
                .and_then(Value::as_str)
                .unwrap_or("?")
                .to_string(),
            params,
            keys,
            ids,
            base_files,
        }))
    }
}

/// The sweep keys of a spec (its dimensions' names), sorted as in
/// [`Plan::keys`].
pub fn study_keys(spec: &BatchSpec) -> Vec<String> {
    let mut keys: Vec<String> = spec.dimensions.iter().map(|d| d.name()).collect();
    keys.sort();
    keys
}

/// `` `name` with sweep keys a, b `` for messages.
fn study_text(name: Option<&str>, keys: &[String]) -> String {
    let keys = if keys.is_empty() {
        "no sweep keys".to_string()
    } else {
        format!("sweep keys {}", keys.join(", "))
    };
    match name {
        Some(n) => format!("`{n}` with {keys}"),
        None => format!("results with {keys}"),
    }
}

/// ` (only A sweeps x; only B sweeps y)`, the keys that differ.
fn key_difference(a_name: &str, a: &[String], b_name: &str, b: &[String]) -> String {
    let only_in = |x: &[String], y: &[String]| -> Vec<String> {
        x.iter().filter(|k| !y.contains(k)).cloned().collect()
    };
    let mut parts = Vec::new();
    for (name, keys) in [(a_name, only_in(a, b)), (b_name, only_in(b, a))] {
        if !keys.is_empty() {
            parts.push(format!("only {name} sweeps {}", keys.join(", ")));
        }
    }
    format!(" ({})", parts.join("; "))
}

/// Checks that the output folder `out` may take the results of `spec`:
/// it is new, or empty, or holds the results of the same study (the same
/// sweep keys and the same base files, see [`base_difference`]; the
/// values may differ: the case ids of the values they share are the same,
/// so `--resume` keeps those cases). A folder that holds another study's
/// results, or case folders without a plan, is refused, naming the
/// folder, both studies and what differs (the keys, or which base file,
/// the folder's and this one's); nothing is written then. A plan written
/// before plans recorded the base files is taken as this study's when its
/// keys are the same, with a warning.
pub fn check_output_folder(out: &Path, spec: &BatchSpec) -> Result<()> {
    let plan_path = out.join("plan.json");
    let d = out.display();
    match Plan::read(&plan_path)? {
        Some(plan) => {
            let keys = study_keys(spec);
            if plan.keys != keys {
                return Err(BatchError::Study(format!(
                    "output folder {d} holds the results of another study, {}, not {}{}: \
                     its case folders would mix with this study's. Give a fresh folder with \
                     --out, or delete {d} if its results are no longer needed",
                    study_text(Some(&plan.name), &plan.keys),
                    study_text(Some(&spec.name), &keys),
                    key_difference("the folder's study", &plan.keys, "this one", &keys),
                )));
            }
            match &plan.base_files {
                Some(old) => {
                    let diff =
                        base_difference("the folder's study", old, "this one", &base_files(spec));
                    if !diff.is_empty() {
                        return Err(BatchError::Study(format!(
                            "output folder {d} holds the results of another study, {}, not \
                             `{}` with the same sweep keys over other base files ({}): its case \
                             folders would mix with this study's. Give a fresh folder with \
                             --out, or delete {d} if its results are no longer needed",
                            study_text(Some(&plan.name), &plan.keys),
                            spec.name,
                            diff.join("; "),
                        )));
                    }
                }
                None => tracing::warn!(
                    "{} does not record the base files of its study (an earlier dashpot \
                     wrote it), so whether its results are of the same model, controller \
                     and scenario as this run's is unknown: taking them as this study's \
                     (the same sweep keys); this run records its base files",
                    plan_path.display()
                ),
            }
        }
        None => {
            let cases = out.join("cases");
            let used = match std::fs::read_dir(&cases) {
                Ok(mut rd) => rd.next().is_some(),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
                Err(e) => return Err(BatchError::io(&cases, e)),
            };
            if used {
                return Err(BatchError::Study(format!(
                    "output folder {d} holds case folders ({}) but no plan.json, so whose \
                     results they are is unknown. Give a fresh folder with --out, or delete {d} \
                     if its results are no longer needed",
                    cases.display()
                )));
            }
        }
    }
    Ok(())
}

/// Writes `plan.json`: every case of the batch with its id, position,
/// parameters and dimensions. Identical for every shard of a batch, so
/// concurrent shards may all write it.
pub fn write_plan(path: &Path, spec: &BatchSpec, cases: &[Case]) -> Result<()> {
    let plan = json!({
        "name": spec.name,
        "batch_file": spec.file.display().to_string(),
        "base_files": base_files(spec).iter().map(BaseFile::to_json).collect::<Vec<_>>(),
        "total_cases": cases.len(),
        "analyses": spec.analyses.iter().map(|a| a.kind.name()).collect::<Vec<_>>(),
        "dimensions": spec.dimensions.iter().map(|d| json!({
            "name": d.name(),
            "values": d.values.iter().map(|v| v.to_json()).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "cases": cases.iter().map(|c| json!({
            "id": c.id,
            "index": c.index,
            "params": c.params.iter().map(|(k, v)| (k.clone(), v.to_json())).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
    });
    write_file(path, &serde_json::to_vec(&plan).expect("serializable"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn num(x: Option<f64>) -> String {
    x.map(|v| format!("{v}")).unwrap_or_default()
}

fn json_scalar(v: Option<&Value>) -> String {
    match v {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
    }
}

/// The CSV text of a summary: one row per case, sorted by position, with
/// `id, index, status, <parameters…>, dof, f1_hz, min_damping_ratio,
/// verdict, wall_s, <analysis>_s…, peak_rss_mb, estimated_mb, error`.
pub fn summary_csv(params: &[String], analyses: &[String], results: &[CaseResult]) -> String {
    let mut rows: Vec<&CaseResult> = results.iter().collect();
    rows.sort_by_key(|r| r.index);
    let mut out = String::new();
    let mut header: Vec<String> = vec!["id".into(), "index".into(), "status".into()];
    header.extend(params.iter().cloned());
    header.extend(
        ["dof", "f1_hz", "min_damping_ratio", "verdict", "wall_s"]
            .iter()
            .map(|s| s.to_string()),
    );
    header.extend(analyses.iter().map(|a| format!("{a}_s")));
    header.extend(
        ["peak_rss_mb", "estimated_mb", "error"]
            .iter()
            .map(|s| s.to_string()),
    );
    out.push_str(
        &header
            .iter()
            .map(|h| csv_field(h))
            .collect::<Vec<_>>()
            .join(","),
    );
    out.push('\n');
    for r in rows {
        let mut f: Vec<String> = vec![
            r.id.clone(),
            r.index.to_string(),
            match r.status {
                CaseStatus::Ok => "ok",
                CaseStatus::Failed => "failed",
                CaseStatus::Skipped => "skipped",
            }
            .into(),
        ];
        for p in params {
            f.push(json_scalar(r.params.get(p)));
        }
        f.push(r.dof.map(|d| d.to_string()).unwrap_or_default());
        f.push(num(r.figures.f1_hz));
        f.push(num(r.figures.min_damping_ratio));
        f.push(r.figures.verdict.clone().unwrap_or_default());
        f.push(format!("{:.3}", r.wall_s));
        for a in analyses {
            f.push(
                r.analyses
                    .iter()
                    .find(|x| &x.name == a)
                    .map(|x| format!("{:.3}", x.wall_s))
                    .unwrap_or_default(),
            );
        }
        f.push(
            r.peak_rss_bytes
                .map(|b| format!("{:.1}", b as f64 / 1e6))
                .unwrap_or_default(),
        );
        f.push(
            r.estimated_bytes
                .map(|b| format!("{:.1}", b as f64 / 1e6))
                .unwrap_or_default(),
        );
        f.push(
            r.error
                .as_deref()
                .map(|e| e.replace('\n', " "))
                .unwrap_or_default(),
        );
        let _ = writeln!(
            out,
            "{}",
            f.iter().map(|x| csv_field(x)).collect::<Vec<_>>().join(",")
        );
    }
    out
}

/// Writes `summary.csv` and `summary.json` (atomically).
pub fn write_summary(
    csv: &Path,
    json_path: &Path,
    name: &str,
    shard: &str,
    params: &[String],
    analyses: &[String],
    results: &[CaseResult],
) -> Result<()> {
    let mut sorted: Vec<&CaseResult> = results.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let count = |s: CaseStatus| results.iter().filter(|r| r.status == s).count();
    let doc = json!({
        "name": name,
        "shard": shard,
        "cases": sorted.len(),
        "ok": count(CaseStatus::Ok),
        "failed": count(CaseStatus::Failed),
        "skipped": count(CaseStatus::Skipped),
        "parameters": params,
        "analyses": analyses,
        "results": sorted,
    });
    write_file(csv, summary_csv(params, analyses, results).as_bytes())?;
    write_file(
        json_path,
        &serde_json::to_vec_pretty(&doc).expect("serializable"),
    )
}

/// What a merge found (Info out).
#[derive(Clone, Debug, Default)]
pub struct MergeInfo {
    /// Cases in the merged summary.
    pub merged: usize,
    /// Cases listed by a plan that have no result in any folder.
    pub missing: Vec<String>,
    /// Cases with results in more than one folder (the most recent kept).
    pub duplicates: usize,
    /// Inputs that name a folder given before (the same folder by its
    /// canonical path, e.g. `out` and `./out`): read once, not counted as
    /// duplicates.
    pub repeated: Vec<PathBuf>,
    /// Case results left out because their folder's plan does not list
    /// them (cases of an earlier run of the study with other values).
    pub not_in_plan: usize,
    pub ok: usize,
    pub failed: usize,
    pub skipped: usize,
}

/// The study of a merge input, for the check that all inputs hold one.
struct Reference {
    /// The folder (or results file) the keys were read from.
    source: PathBuf,
    /// The study's name, when its plan gives one.
    name: Option<String>,
    keys: Vec<String>,
}

impl Reference {
    /// Refuses `other` when it sweeps other keys.
    fn check(&self, other: &Reference) -> Result<()> {
        if self.keys == other.keys {
            return Ok(());
        }
        let (a, b) = (self.source.display(), other.source.display());
        Err(BatchError::Study(format!(
            "cannot merge {a} and {b}: they hold different studies: {a} has {}, {b} has {}{}. \
             Merge only the output folders of one batch spec",
            study_text(self.name.as_deref(), &self.keys),
            study_text(other.name.as_deref(), &other.keys),
            key_difference(&a.to_string(), &self.keys, &b.to_string(), &other.keys),
        )))
    }
}

/// The base files of a merge input whose plan records them, for the
/// check that all inputs are of the same base files.
struct BaseReference {
    /// The folder whose plan lists them.
    source: PathBuf,
    name: String,
    keys: Vec<String>,
    files: Vec<BaseFile>,
}

impl BaseReference {
    /// Refuses `other` when its base files differ (keys already checked).
    fn check(&self, other: &BaseReference) -> Result<()> {
        let (a, b) = (self.source.display(), other.source.display());
        let (an, bn) = (a.to_string(), b.to_string());
        let diff = base_difference(&an, &self.files, &bn, &other.files);
        if diff.is_empty() {
            return Ok(());
        }
        let names = if self.name == other.name {
            format!("both `{}`", self.name)
        } else {
            format!("`{}` and `{}`", self.name, other.name)
        };
        Err(BatchError::Study(format!(
            "cannot merge {a} and {b}: they hold different studies: {names}, {} but over \
             other base files ({}). Merge only the output folders of one batch spec",
            if self.keys.is_empty() {
                "with no sweep keys".to_string()
            } else {
                format!("with the same sweep keys {}", self.keys.join(", "))
            },
            diff.join("; "),
        )))
    }
}

/// Merges the results of several output folders (shards of one batch, or
/// runs of one batch on different machines) into one `summary.csv` and
/// `summary.json` in `out`. Reads every `cases/*/result.json`, so it works
/// for shards that were killed before writing their summary; reports the
/// cases of the plan that have no result. A folder with a `plan.json`
/// contributes only the cases its plan lists. Folders of different
/// studies (other sweep keys, or plans whose base files differ, see
/// [`base_difference`]) are refused before anything is written; a plan
/// that does not record its base files (an earlier dashpot's) is merged
/// on its keys alone, with a warning.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<MergeInfo> {
    let mut by_id: BTreeMap<String, CaseResult> = BTreeMap::new();
    let mut info = MergeInfo::default();
    let mut plan_ids: Vec<String> = Vec::new();
    let mut seen_in_plans: HashSet<String> = HashSet::new();
    let mut params: Vec<String> = Vec::new();
    let mut analyses: Vec<String> = Vec::new();
    let mut name = String::from("merged");
    let mut reference: Option<Reference> = None;
    let mut base_reference: Option<BaseReference> = None;
    let mut check = |r: Reference| -> Result<()> {
        match &reference {
            Some(first) => first.check(&r),
            None => {
                reference = Some(r);
                Ok(())
            }
        }
    };
    // every folder first: a typo in the last one fails before any reading
    for dir in dirs {
        if !dir.is_dir() {
            return Err(BatchError::Results {
                path: dir.clone(),
                message: if dir.exists() {
                    "not a folder: --merge takes the output folders of batch runs (each holds \
                     plan.json and cases/)"
                        .into()
                } else {
                    "no such folder: --merge takes the output folders of batch runs (each \
                     holds plan.json and cases/)"
                        .into()
                },
            });
        }
    }
    // a folder named twice (`--merge out out`, or `out` and `./out`) is
    // read once: twice, every case of it counted as a duplicate
    let mut seen_dirs: HashSet<PathBuf> = HashSet::new();
    let mut unique: Vec<&PathBuf> = Vec::new();
    for dir in dirs {
        let key = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.clone());
        if seen_dirs.insert(key) {
            unique.push(dir);
        } else {
            info.repeated.push(dir.clone());
        }
    }
    for dir in unique {
        let plan_path = dir.join("plan.json");
        let plan = Plan::read(&plan_path)?;
        if let Some(p) = &plan {
            check(Reference {
                source: dir.clone(),
                name: Some(p.name.clone()),
                keys: p.keys.clone(),
            })?;
            match &p.base_files {
                Some(files) => {
                    let here = BaseReference {
                        source: dir.clone(),
                        name: p.name.clone(),
                        keys: p.keys.clone(),
                        files: files.clone(),
                    };
                    match &base_reference {
                        Some(first) => first.check(&here)?,
                        None => base_reference = Some(here),
                    }
                }
                None => tracing::warn!(
                    "{} does not record the base files of its study (an earlier dashpot \
                     wrote it), so whether its results are of the same model, controller and \
                     scenario as the other folders' is unknown: merging them as one study \
                     (the same sweep keys)",
                    plan_path.display()
                ),
            }
            name = p.name.clone();
            if params.is_empty() {
                params = p.params.clone();
            }
            for id in &p.ids {
                if seen_in_plans.insert(id.clone()) {
                    plan_ids.push(id.clone());
                }
            }
        }
        let in_plan: Option<HashSet<&str>> = plan
            .as_ref()
            .map(|p| p.ids.iter().map(String::as_str).collect());
        let cases_dir = dir.join("cases");
        let entries = match std::fs::read_dir(&cases_dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && plan.is_some() => continue,
            Err(e) => return Err(BatchError::io(&cases_dir, e)),
        };
        for entry in entries {
            let entry = entry.map_err(|e| BatchError::io(&cases_dir, e))?;
            let path = entry.path().join("result.json");
            if !path.exists() {
                continue;
            }
            let r = CaseResult::read(&path)?;
            match &in_plan {
                Some(ids) => {
                    if !ids.contains(r.id.as_str()) {
                        info.not_in_plan += 1;
                        continue;
                    }
                }
                None => {
                    let mut keys: Vec<String> = r.params.keys().cloned().collect();
                    keys.sort();
                    check(Reference {
                        source: path.clone(),
                        name: None,
                        keys,
                    })?;
                }
            }
            for a in &r.analyses {
                if a.name != "size" && !analyses.contains(&a.name) {
                    analyses.push(a.name.clone());
                }
            }
            match by_id.get(&r.id) {
                Some(old) => {
                    info.duplicates += 1;
                    if r.finished_unix >= old.finished_unix {
                        by_id.insert(r.id.clone(), r);
                    }
                }
                None => {
                    by_id.insert(r.id.clone(), r);
                }
            }
        }
    }
    if params.is_empty() {
        if let Some(r) = by_id.values().next() {
            params = r.params.keys().cloned().collect();
        }
    }
    info.missing = plan_ids
        .into_iter()
        .filter(|id| !by_id.contains_key(id))
        .collect();
    let results: Vec<CaseResult> = by_id.into_values().collect();
    info.merged = results.len();
    info.ok = results
        .iter()
        .filter(|r| r.status == CaseStatus::Ok)
        .count();
    info.failed = results
        .iter()
        .filter(|r| r.status == CaseStatus::Failed)
        .count();
    info.skipped = results
        .iter()
        .filter(|r| r.status == CaseStatus::Skipped)
        .count();
    std::fs::create_dir_all(out).map_err(|e| BatchError::io(out, e))?;
    write_summary(
        &out.join("summary.csv"),
        &out.join("summary.json"),
        &name,
        "merged",
        &params,
        &analyses,
        &results,
    )?;
    Ok(info)
}

#[cfg(test)]
mod tests {
    use super::Figures;
    use serde_json::json;

    /// A report's figures skip its rigid-body rows and read the closed
    /// loop's real poles too (listed apart from its rows).
    #[test]
    fn a_reports_figures_skip_rigid_rows_and_read_the_real_poles() {
        let rigid = json!({"kind": "rigid_body", "frequency_hz": 0.0, "damping_ratio": 0.0});
        let report = json!({
            "open_loop": {"rows": [
                rigid,
                {"kind": "elastic", "frequency_hz": 0.5, "damping_ratio": 0.001},
            ], "overdamped": []},
            "closed_loop": {"rows": [
                rigid,
                {"kind": "elastic", "frequency_hz": 0.5, "damping_ratio": 0.02},
            ], "overdamped": [
                {"kind": "overdamped", "frequency_hz": 0.01, "damping_ratio": 1.0},
            ]},
            "certificate": {"verdict": "stable"},
        });
        let f = Figures::from_outputs(&[("report".into(), report.clone())]);
        assert_eq!(f.f1_hz, Some(0.5));
        assert_eq!(f.min_damping_ratio, Some(0.02));
        assert_eq!(f.verdict.as_deref(), Some("stable"));
        // an unstable real pole (ζ = −1) is the least damped
        let mut unstable = report;
        unstable["closed_loop"]["overdamped"][0]["damping_ratio"] = json!(-1.0);
        let f = Figures::from_outputs(&[("report".into(), unstable)]);
        assert_eq!(f.min_damping_ratio, Some(-1.0));
    }
}
