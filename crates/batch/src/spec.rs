//! The batch spec: a TOML file naming a base model spec (and optionally a
//! controller spec and a simulation scenario), the parameter sweeps that
//! override keys of those documents, and the analyses to run per case.
//!
//! ```toml
//! name = "station-sweep"
//! model = "../station_small.toml"           # or a list: a sweep over files
//! controller = "../station_small_ctrl.toml" # optional
//! analyses = ["info", "modes", "certify"]
//!
//! [args]                                    # extra CLI arguments per analysis
//! modes = ["--count", "12"]
//!
//! [sweep.model]                             # dotted paths into the model spec
//! station.bays = [4, 6, 8]                  # a list
//! station.refinement = { start = 1, stop = 3, step = 1 }          # 1, 2, 3
//!
//! [sweep.controller]
//! "dashpots.0.c" = { start = 1e-2, stop = 1e2, count = 5, log = true }
//!
//! [memory]
//! budget_gb = 16
//! ```
//!
//! Cases are the cartesian product of all dimensions (the last one varies
//! fastest). Ranges are inclusive: `{start, stop, step}` gives
//! `start, start+step, …` up to `stop`; `{start, stop, count}` gives `count`
//! evenly spaced values, geometrically spaced with `log = true`. A range
//! whose `start` and `stop` are integers gives integers.
//!
//! Unknown keys are errors naming the key and the line.
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

use crate::error::{line_of, toml_error, BatchError, Result};
use crate::memory::MemoryModel;

/// The largest `timeout_s` (about 31 years): above it the limit is surely
/// a mistake, and `inf` cannot be a [`std::time::Duration`].
pub const MAX_TIMEOUT_S: f64 = 1e9;

/// Which document a sweep dimension overrides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Target {
    Model,
    Controller,
    Scenario,
}

impl Target {
    /// `model`, `controller` or `scenario`.
    pub fn as_str(self) -> &'static str {
        match self {
            Target::Model => "model",
            Target::Controller => "controller",
            Target::Scenario => "scenario",
        }
    }

    fn parse(s: &str) -> Option<Target> {
        match s {
            "model" => Some(Target::Model),
            "controller" => Some(Target::Controller),
            "scenario" => Some(Target::Scenario),
            _ => None,
        }
    }
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One value a parameter takes in a case.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    Int(i64),
    Float(f64),
    Bool(bool),
    Str(String),
}

impl ParamValue {
    /// The canonical text used for case ids: integers as written, floats
    /// with Rust's shortest round-trip form (always with `.` or `e`, so `1`
    /// and `1.0` differ), strings JSON-quoted.
    pub fn canonical(&self) -> String {
        match self {
            ParamValue::Int(i) => i.to_string(),
            ParamValue::Float(x) => format!("{x:?}"),
            ParamValue::Bool(b) => b.to_string(),
            ParamValue::Str(s) => serde_json::to_string(s).unwrap_or_default(),
        }
    }

    /// The TOML value written into the generated document.
    pub fn to_toml(&self) -> toml::Value {
        match self {
            ParamValue::Int(i) => toml::Value::Integer(*i),
            ParamValue::Float(x) => toml::Value::Float(*x),
            ParamValue::Bool(b) => toml::Value::Boolean(*b),
            ParamValue::Str(s) => toml::Value::String(s.clone()),
        }
    }

    /// The JSON value used in results and summaries.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            ParamValue::Int(i) => serde_json::Value::from(*i),
            ParamValue::Float(x) => serde_json::Number::from_f64(*x)
                .map(serde_json::Value::Number)
                .unwrap_or(serde_json::Value::Null),
            ParamValue::Bool(b) => serde_json::Value::Bool(*b),
            ParamValue::Str(s) => serde_json::Value::String(s.clone()),
        }
    }

    /// The inverse of [`ParamValue::to_json`] (for merging results).
    pub fn from_json(v: &serde_json::Value) -> Option<ParamValue> {
        match v {
            serde_json::Value::Bool(b) => Some(ParamValue::Bool(*b)),
            serde_json::Value::Number(n) => n
                .as_i64()
                .map(ParamValue::Int)
                .or_else(|| n.as_f64().map(ParamValue::Float)),
            serde_json::Value::String(s) => Some(ParamValue::Str(s.clone())),
            _ => None,
        }
    }

    fn from_toml(v: &toml::Value) -> Option<ParamValue> {
        match v {
            toml::Value::Integer(i) => Some(ParamValue::Int(*i)),
            toml::Value::Float(x) => Some(ParamValue::Float(*x)),
            toml::Value::Boolean(b) => Some(ParamValue::Bool(*b)),
            toml::Value::String(s) => Some(ParamValue::Str(s.clone())),
            _ => None,
        }
    }

    fn as_f64(&self) -> Option<f64> {
        match self {
            ParamValue::Int(i) => Some(*i as f64),
            ParamValue::Float(x) => Some(*x),
            _ => None,
        }
    }
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Str(s) => f.write_str(s),
            other => f.write_str(&other.canonical()),
        }
    }
}

/// One sweep dimension: a key of one document and the values it takes.
#[derive(Clone, Debug, PartialEq)]
pub struct Dimension {
    /// The document whose key is overridden.
    pub target: Target,
    /// The dotted path into that document (`["station", "bays"]`); numeric
    /// segments index arrays. Empty: the dimension is the document file
    /// itself (`model = ["a.toml", "b.toml"]`).
    pub path: Vec<String>,
    /// The values, in the order given.
    pub values: Vec<ParamValue>,
    /// Line of the dimension in the batch file.
    pub line: usize,
}

impl Dimension {
    /// The parameter name used in case ids and summary columns:
    /// `model.station.bays`, or `model_file` for a file dimension.
    pub fn name(&self) -> String {
        if self.path.is_empty() {
            format!("{}_file", self.target)
        } else {
            format!("{}.{}", self.target, self.path.join("."))
        }
    }
}

/// An analysis to run on every case.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AnalysisKind {
    /// `dashpot info` (DOF, nnz, mass).
    Info,
    /// `dashpot modes` (undamped modes; gives f1).
    Modes,
    /// `dashpot modes --controller --damped` (closed-loop damped modes; gives min ζ).
    Damped,
    /// `dashpot certify` (the stability certificate; gives the verdict).
    Certify,
    /// `dashpot simulate`.
    Simulate,
    /// `dashpot report`.
    Report,
}

impl AnalysisKind {
    /// All kinds, in the order they run within a case.
    pub const ALL: [AnalysisKind; 6] = [
        AnalysisKind::Info,
        AnalysisKind::Modes,
        AnalysisKind::Damped,
        AnalysisKind::Certify,
        AnalysisKind::Simulate,
        AnalysisKind::Report,
    ];

    /// The name used in the spec, in file names and in the summary.
    pub fn name(self) -> &'static str {
        match self {
            AnalysisKind::Info => "info",
            AnalysisKind::Modes => "modes",
            AnalysisKind::Damped => "damped",
            AnalysisKind::Certify => "certify",
            AnalysisKind::Simulate => "simulate",
            AnalysisKind::Report => "report",
        }
    }

    /// Parses a spec name.
    pub fn parse(s: &str) -> Option<AnalysisKind> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Whether the analysis needs a controller spec.
    pub fn needs_controller(self) -> bool {
        matches!(
            self,
            AnalysisKind::Damped | AnalysisKind::Certify | AnalysisKind::Report
        )
    }

    /// Whether the analysis needs a scenario.
    pub fn needs_scenario(self) -> bool {
        matches!(self, AnalysisKind::Simulate)
    }
}

/// One requested analysis with its extra command-line arguments.
#[derive(Clone, Debug, PartialEq)]
pub struct AnalysisRequest {
    pub kind: AnalysisKind,
    pub args: Vec<String>,
    /// Line of its `[args]` entry in the batch file, if it has one.
    pub args_line: Option<usize>,
}

/// A parsed, validated batch spec.
#[derive(Clone, Debug)]
pub struct BatchSpec {
    /// The batch's name (default: the file stem).
    pub name: String,
    /// The batch file.
    pub file: PathBuf,
    /// Base model specs (resolved against the batch file's folder). More
    /// than one is a sweep dimension over files.
    pub models: Vec<PathBuf>,
    /// Base controller specs (may be empty).
    pub controllers: Vec<PathBuf>,
    /// Base scenarios (may be empty).
    pub scenarios: Vec<PathBuf>,
    /// Analyses per case, in run order.
    pub analyses: Vec<AnalysisRequest>,
    /// Key sweeps, in sorted path order, after the file dimensions.
    pub dimensions: Vec<Dimension>,
    /// Memory model and budget.
    pub memory: MemorySpec,
    /// Per-analysis wall-clock limit.
    pub timeout_s: Option<f64>,
}

/// `[memory]`: the budget and the factor-size model used to admit cases.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MemorySpec {
    /// Total memory the running cases may use, in GB (10^9 bytes).
    /// Default: 80 % of the machine's available memory.
    pub budget_gb: Option<f64>,
    /// nnz(L) ≈ coeff · n^exponent.
    pub nnz_l_coeff: Option<f64>,
    pub nnz_l_exponent: Option<f64>,
    /// Bytes per DOF besides the factor (matrices, Krylov vectors).
    pub bytes_per_dof: Option<f64>,
    /// Multiplies the estimate.
    pub safety: Option<f64>,
}

impl MemorySpec {
    /// The memory model with the spec's overrides of the defaults.
    pub fn model(&self) -> MemoryModel {
        let d = MemoryModel::default();
        MemoryModel {
            nnz_l_coeff: self.nnz_l_coeff.unwrap_or(d.nnz_l_coeff),
            nnz_l_exponent: self.nnz_l_exponent.unwrap_or(d.nnz_l_exponent),
            bytes_per_dof: self.bytes_per_dof.unwrap_or(d.bytes_per_dof),
            safety: self.safety.unwrap_or(d.safety),
            base_bytes: d.base_bytes,
        }
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    fn into_vec(self) -> Vec<String> {
        match self {
            OneOrMany::One(s) => vec![s],
            OneOrMany::Many(v) => v,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: Option<String>,
    model: Spanned<OneOrMany>,
    controller: Option<Spanned<OneOrMany>>,
    scenario: Option<Spanned<OneOrMany>>,
    analyses: Spanned<Vec<Spanned<String>>>,
    #[serde(default)]
    args: BTreeMap<Spanned<String>, Vec<String>>,
    sweep: Option<toml::Table>,
    #[serde(default)]
    memory: MemorySpec,
    timeout_s: Option<f64>,
}

/// Checks a base document's keys: `(target, text, origin)` to `Err` with
/// the document parser's message ([`BatchSpec::from_file_checked`]).
pub type KeyCheck = dyn Fn(Target, &str, &str) -> std::result::Result<(), String>;

impl BatchSpec {
    /// Reads and validates a batch spec file.
    /// Its base files are read and the sweep's overrides applied to them
    /// ([`BatchSpec::check_base_files`]).
    pub fn from_file(path: &Path) -> Result<BatchSpec> {
        Self::from_file_checked(path, &|_, _, _| Ok(()))
    }

    /// [`from_file`](Self::from_file), with each base file's keys (after
    /// the sweep's overrides) checked by `keys(target, text, origin)`, the
    /// document's own parser, which this crate does not know: a sweep key
    /// the document does not have (a misspelt `chain.massez`) is then an
    /// error at its line ([`BatchSpec::check_base_files`]).
    pub fn from_file_checked(path: &Path, keys: &KeyCheck) -> Result<BatchSpec> {
        let text = std::fs::read_to_string(path).map_err(|e| BatchError::io(path, e))?;
        let spec = Self::parse(&text, path)?;
        spec.check_base_files(&text, keys)?;
        Ok(spec)
    }

    /// An error of the spec at sweep key `d`'s line.
    fn sweep_error(&self, d: &Dimension, message: String) -> BatchError {
        BatchError::Spec {
            file: self.file.clone(),
            line: d.line,
            key: format!("sweep.{}", d.name()),
            message,
        }
    }

    /// Reads every base file and applies the sweep's overrides to it as a
    /// case would (each dimension's first value, in dimension order). A
    /// base file that is missing, a folder or not TOML, or a key the
    /// overrides cannot set (an index past the end of an array, a key
    /// below a number), fails every case of the batch the same way: before,
    /// a run created the output folder and recorded each case as failed at
    /// setup. It is an error of the spec now, at the line of its `model`,
    /// `controller` or `scenario` key or of the sweep key, before anything
    /// is written. So is an override of a key the document does not have:
    /// before, each case's document got it as a new key, and every case
    /// failed with "unknown field". `keys` checks an overridden document
    /// (an "unknown field `NAME`" in its message is that error, named at
    /// the sweep key whose path holds `NAME`); `text` is the spec's text
    /// (for the lines).
    pub fn check_base_files(&self, text: &str, keys: &KeyCheck) -> Result<()> {
        let spans = DeTable::parse(text).ok();
        let key_line = |key: &str| {
            spans
                .as_ref()
                .and_then(|s| s.get_ref().get(key))
                .map_or(1, |v| line_of(text, v.span().start))
        };
        for (target, files) in [
            (Target::Model, &self.models),
            (Target::Controller, &self.controllers),
            (Target::Scenario, &self.scenarios),
        ] {
            for f in files {
                let refused = |message: String| BatchError::Spec {
                    file: self.file.clone(),
                    line: key_line(target.as_str()),
                    key: target.as_str().to_string(),
                    message: format!("{}: {message}", f.display()),
                };
                if f.is_dir() {
                    return Err(refused(format!(
                        "is a folder; `{target}` names a {target} spec file"
                    )));
                }
                let body = std::fs::read_to_string(f).map_err(|e| refused(e.to_string()))?;
                let mut doc: toml::Table =
                    toml::from_str(&body).map_err(|e| toml_error(f, &body, &e))?;
                let dims: Vec<&Dimension> = self
                    .dimensions
                    .iter()
                    .filter(|d| d.target == target && !d.path.is_empty())
                    .collect();
                for d in &dims {
                    crate::expand::set_path(&mut doc, &d.path, &d.values[0]).map_err(|m| {
                        self.sweep_error(
                            d,
                            format!(
                                "every case would fail at setup: {}: cannot set `{}`: {m}",
                                f.display(),
                                d.path.join(".")
                            ),
                        )
                    })?;
                }
                if dims.is_empty() {
                    continue;
                }
                let overridden = toml::to_string(&doc).map_err(|e| refused(e.to_string()))?;
                let Err(m) = keys(target, &overridden, &f.display().to_string()) else {
                    continue;
                };
                let Some(at) = m.find("unknown field `") else {
                    continue;
                };
                let what = m[at..].lines().next().unwrap_or_default();
                let name = what["unknown field `".len()..].split('`').next();
                let message = |path: &str| {
                    format!(
                        "every case would fail: {} has no key `{path}` ({what})",
                        f.display()
                    )
                };
                return Err(
                    match dims
                        .iter()
                        .rev()
                        .find(|d| name.is_some_and(|n| d.path.iter().any(|p| p == n)))
                    {
                        Some(d) => self.sweep_error(d, message(&d.path.join("."))),
                        None => refused(what.to_string()),
                    },
                );
            }
        }
        Ok(())
    }

    /// Parses a batch spec; `file` names it in errors and anchors relative
    /// paths (the folder it is in).
    pub fn parse(text: &str, file: &Path) -> Result<BatchSpec> {
        let raw: RawSpec = toml::from_str(text).map_err(|e| toml_error(file, text, &e))?;
        let spans = DeTable::parse(text).map_err(|e| toml_error(file, text, &e))?;
        let base = file.parent().unwrap_or(Path::new("")).to_path_buf();
        let err = |span: std::ops::Range<usize>, key: &str, message: String| BatchError::Spec {
            file: file.to_path_buf(),
            line: line_of(text, span.start),
            key: key.to_string(),
            message,
        };
        let resolve = |v: Vec<String>| -> Vec<PathBuf> {
            v.into_iter()
                .map(|p| {
                    let p = PathBuf::from(p);
                    if p.is_absolute() {
                        p
                    } else {
                        base.join(p)
                    }
                })
                .collect()
        };

        let model_span = raw.model.span();
        let models = resolve(raw.model.into_inner().into_vec());
        if models.is_empty() {
            return Err(err(model_span, "model", "at least one model spec".into()));
        }
        let (controllers, controller_span) = match raw.controller {
            Some(c) => {
                let span = c.span();
                (resolve(c.into_inner().into_vec()), Some(span))
            }
            None => (Vec::new(), None),
        };
        let (scenarios, scenario_span) = match raw.scenario {
            Some(c) => {
                let span = c.span();
                (resolve(c.into_inner().into_vec()), Some(span))
            }
            None => (Vec::new(), None),
        };

        // analyses
        let mut analyses: Vec<AnalysisRequest> = Vec::new();
        let list_span = raw.analyses.span();
        for a in raw.analyses.into_inner() {
            let kind = AnalysisKind::parse(a.get_ref()).ok_or_else(|| {
                err(
                    a.span(),
                    "analyses",
                    format!(
                        "unknown analysis `{}` (expected one of: {})",
                        a.get_ref(),
                        AnalysisKind::ALL.map(|k| k.name()).join(", ")
                    ),
                )
            })?;
            if analyses.iter().any(|r| r.kind == kind) {
                return Err(err(
                    a.span(),
                    "analyses",
                    format!("`{}` listed twice", kind.name()),
                ));
            }
            if kind.needs_controller() && controllers.is_empty() {
                return Err(err(
                    a.span(),
                    "analyses",
                    format!("`{}` needs a `controller = ...` spec", kind.name()),
                ));
            }
            if kind.needs_scenario() && scenarios.is_empty() {
                return Err(err(
                    a.span(),
                    "analyses",
                    format!("`{}` needs a `scenario = ...` file", kind.name()),
                ));
            }
            analyses.push(AnalysisRequest {
                kind,
                args: Vec::new(),
                args_line: None,
            });
        }
        if analyses.is_empty() {
            return Err(err(list_span, "analyses", "at least one analysis".into()));
        }
        // run in the canonical order (info first: it sizes the case)
        analyses.sort_by_key(|r| AnalysisKind::ALL.iter().position(|k| *k == r.kind));
        for (key, args) in raw.args {
            let kind = AnalysisKind::parse(key.get_ref());
            match analyses.iter_mut().find(|r| Some(r.kind) == kind) {
                Some(r) => {
                    r.args = args;
                    r.args_line = Some(line_of(text, key.span().start));
                }
                None => {
                    return Err(err(
                        key.span(),
                        &format!("args.{}", key.get_ref()),
                        "arguments for an analysis that is not in `analyses`".into(),
                    ))
                }
            }
        }

        // file dimensions first
        let mut dimensions = Vec::new();
        // a file listed twice gives two cases with one id
        for (key, files, span) in [
            ("model", &models, Some(model_span.clone())),
            ("controller", &controllers, controller_span.clone()),
            ("scenario", &scenarios, scenario_span.clone()),
        ] {
            for (i, f) in files.iter().enumerate() {
                if files[..i].contains(f) {
                    return Err(err(
                        span.unwrap_or(0..0),
                        key,
                        format!("{} is listed twice", f.display()),
                    ));
                }
            }
        }
        let file_dim =
            |target: Target, files: &[PathBuf], span: std::ops::Range<usize>| Dimension {
                target,
                path: Vec::new(),
                values: files
                    .iter()
                    .map(|p| ParamValue::Str(p.display().to_string()))
                    .collect(),
                line: line_of(text, span.start),
            };
        if models.len() > 1 {
            dimensions.push(file_dim(Target::Model, &models, model_span));
        }
        if controllers.len() > 1 {
            dimensions.push(file_dim(
                Target::Controller,
                &controllers,
                controller_span.unwrap_or(0..0),
            ));
        }
        if scenarios.len() > 1 {
            dimensions.push(file_dim(
                Target::Scenario,
                &scenarios,
                scenario_span.unwrap_or(0..0),
            ));
        }

        // key sweeps
        if let Some(sweep) = &raw.sweep {
            let sweep_spans = spans.get_ref().get("sweep");
            for (target_name, value) in sweep {
                let tspan = child_span(sweep_spans, target_name);
                let target = Target::parse(target_name).ok_or_else(|| {
                    err(
                        tspan.clone(),
                        &format!("sweep.{target_name}"),
                        "sweep keys go under [sweep.model], [sweep.controller] or [sweep.scenario]"
                            .into(),
                    )
                })?;
                let present = match target {
                    Target::Model => true,
                    Target::Controller => !controllers.is_empty(),
                    Target::Scenario => !scenarios.is_empty(),
                };
                if !present {
                    return Err(err(
                        tspan,
                        &format!("sweep.{target_name}"),
                        format!("a {target} sweep needs a `{target} = ...` file"),
                    ));
                }
                let toml::Value::Table(table) = value else {
                    return Err(err(
                        tspan,
                        &format!("sweep.{target_name}"),
                        "expected a table of dotted keys".into(),
                    ));
                };
                let node = sweep_spans.and_then(|s| child(s, target_name));
                let mut ctx = Walk {
                    text,
                    file,
                    target,
                    out: &mut dimensions,
                };
                ctx.table(&mut Vec::new(), table, node)?;
            }
        }
        let total: f64 = dimensions.iter().map(|d| d.values.len() as f64).product();
        if total > 1e7 {
            return Err(err(
                0..0,
                "sweep",
                format!("{total:.3e} cases; more than 10^7 is surely a mistake"),
            ));
        }

        if let Some(t) = raw.timeout_s {
            // `inf` or 1e300 would panic in `Duration::from_secs_f64`
            if !(t > 0.0 && t <= MAX_TIMEOUT_S) {
                return Err(err(
                    spans
                        .get_ref()
                        .get("timeout_s")
                        .map(|s| s.span())
                        .unwrap_or(0..0),
                    "timeout_s",
                    format!(
                        "{t} s: must be a positive number of seconds, at most {MAX_TIMEOUT_S:e} \
                         (omit it for no limit)"
                    ),
                ));
            }
        }
        let memory = raw.memory;
        for (k, v) in [
            ("budget_gb", memory.budget_gb),
            ("nnz_l_coeff", memory.nnz_l_coeff),
            ("bytes_per_dof", memory.bytes_per_dof),
            ("safety", memory.safety),
        ] {
            if let Some(v) = v {
                if v.is_nan() || v <= 0.0 || !v.is_finite() {
                    let span = spans
                        .get_ref()
                        .get("memory")
                        .and_then(|m| child(m, k))
                        .map(|s| s.span())
                        .unwrap_or(0..0);
                    return Err(err(span, &format!("memory.{k}"), "must be positive".into()));
                }
            }
        }
        // nnz(L) ≈ c n^α: a NaN exponent made every estimate 0 bytes (the
        // budget admitted everything); a factor grows with n (the default
        // fit is 0.94) and at most like a dense one, n²
        if let Some(a) = memory.nnz_l_exponent {
            if !(a > 0.0 && a <= 2.0) {
                let span = spans
                    .get_ref()
                    .get("memory")
                    .and_then(|m| child(m, "nnz_l_exponent"))
                    .map(|s| s.span())
                    .unwrap_or(0..0);
                return Err(err(
                    span,
                    "memory.nnz_l_exponent",
                    format!("{a}: must lie in (0, 2] (nnz(L) ≈ c n^α grows with n, and at most like a dense factor's n²)"),
                ));
            }
        }

        let name = raw.name.unwrap_or_else(|| {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "batch".into())
        });
        Ok(BatchSpec {
            name,
            file: file.to_path_buf(),
            models,
            controllers,
            scenarios,
            analyses,
            dimensions,
            memory,
            timeout_s: raw.timeout_s,
        })
    }

    /// Number of cases (product of the dimension sizes).
    pub fn case_count(&self) -> usize {
        self.dimensions.iter().map(|d| d.values.len()).product()
    }
}

fn child<'a, 'i>(node: &'a Spanned<DeValue<'i>>, key: &str) -> Option<&'a Spanned<DeValue<'i>>> {
    match node.get_ref() {
        DeValue::Table(t) => t.get(key),
        DeValue::Array(a) => key.parse::<usize>().ok().and_then(|i| a.get(i)),
        _ => None,
    }
}

fn child_span(node: Option<&Spanned<DeValue<'_>>>, key: &str) -> std::ops::Range<usize> {
    node.and_then(|n| child(n, key))
        .map(|c| c.span())
        .or_else(|| node.map(|n| n.span()))
        .unwrap_or(0..0)
}

struct Walk<'a> {
    text: &'a str,
    file: &'a Path,
    target: Target,
    out: &'a mut Vec<Dimension>,
}

const RANGE_KEYS: [&str; 5] = ["start", "stop", "step", "count", "log"];

impl Walk<'_> {
    fn err(
        &self,
        node: Option<&Spanned<DeValue<'_>>>,
        path: &[String],
        message: String,
    ) -> BatchError {
        BatchError::Spec {
            file: self.file.to_path_buf(),
            line: node
                .map(|n| line_of(self.text, n.span().start))
                .unwrap_or(1),
            key: format!("sweep.{}.{}", self.target, path.join(".")),
            message,
        }
    }

    fn table(
        &mut self,
        path: &mut Vec<String>,
        table: &toml::Table,
        node: Option<&Spanned<DeValue<'_>>>,
    ) -> Result<()> {
        for (key, value) in table {
            let sub = node.and_then(|n| child(n, key));
            let segs: Vec<String> = key.split('.').map(str::to_string).collect();
            if segs.iter().any(|s| s.is_empty()) {
                return Err(self.err(sub, path, format!("empty segment in key `{key}`")));
            }
            let depth = path.len();
            path.extend(segs);
            self.value(path, value, sub)?;
            path.truncate(depth);
        }
        Ok(())
    }

    fn value(
        &mut self,
        path: &mut Vec<String>,
        value: &toml::Value,
        node: Option<&Spanned<DeValue<'_>>>,
    ) -> Result<()> {
        let line = node
            .map(|n| line_of(self.text, n.span().start))
            .unwrap_or(1);
        let values = match value {
            toml::Value::Table(t) if t.contains_key("start") || t.contains_key("stop") => {
                if let Some(bad) = t.keys().find(|k| !RANGE_KEYS.contains(&k.as_str())) {
                    return Err(self.err(
                        node.and_then(|n| child(n, bad)),
                        path,
                        format!("unknown range key `{bad}` (a range has start, stop and step, or start, stop, count and optionally log)"),
                    ));
                }
                parse_range(t).map_err(|m| self.err(node, path, m))?
            }
            toml::Value::Table(t) => return self.table(path, t, node),
            toml::Value::Array(items) => {
                let mut vals = Vec::with_capacity(items.len());
                for (i, item) in items.iter().enumerate() {
                    let v = ParamValue::from_toml(item).ok_or_else(|| {
                        self.err(
                            node.and_then(|n| child(n, &i.to_string())).or(node),
                            path,
                            "sweep values must be numbers, strings or booleans".into(),
                        )
                    })?;
                    vals.push(v);
                }
                if vals.is_empty() {
                    return Err(self.err(node, path, "empty list of values".into()));
                }
                vals
            }
            scalar => vec![ParamValue::from_toml(scalar).ok_or_else(|| {
                self.err(
                    node,
                    path,
                    "sweep values must be numbers, strings or booleans".into(),
                )
            })?],
        };
        for (i, a) in values.iter().enumerate() {
            if values[..i].iter().any(|b| b == a) {
                return Err(self.err(node, path, format!("value {a} appears twice")));
            }
        }
        let dim = Dimension {
            target: self.target,
            path: path.clone(),
            values,
            line,
        };
        if self.out.iter().any(|d| d.name() == dim.name()) {
            return Err(self.err(node, path, "key swept twice".into()));
        }
        self.out.push(dim);
        Ok(())
    }
}

/// Expands a range table `{start, stop, step}` or `{start, stop, count,
/// log}` into its values (both ends inclusive).
pub fn parse_range(t: &toml::Table) -> std::result::Result<Vec<ParamValue>, String> {
    let num = |k: &str| -> std::result::Result<Option<ParamValue>, String> {
        match t.get(k) {
            None => Ok(None),
            Some(toml::Value::Integer(i)) => Ok(Some(ParamValue::Int(*i))),
            Some(toml::Value::Float(x)) if x.is_finite() => Ok(Some(ParamValue::Float(*x))),
            Some(_) => Err(format!("range `{k}` must be a finite number")),
        }
    };
    let start = num("start")?.ok_or("range needs `start`")?;
    let stop = num("stop")?.ok_or("range needs `stop`")?;
    let step = num("step")?;
    let count = match t.get("count") {
        None => None,
        Some(toml::Value::Integer(c)) if *c >= 1 => Some(*c as usize),
        Some(_) => return Err("range `count` must be an integer >= 1".into()),
    };
    let log = match t.get("log") {
        None => false,
        Some(toml::Value::Boolean(b)) => *b,
        Some(_) => return Err("range `log` must be true or false".into()),
    };
    let integers = matches!((&start, &stop), (ParamValue::Int(_), ParamValue::Int(_)))
        && matches!(step, None | Some(ParamValue::Int(_)));
    let (a, b) = (start.as_f64().unwrap(), stop.as_f64().unwrap());
    let raw: Vec<f64> = match (step, count) {
        (Some(_), Some(_)) => return Err("give `step` or `count`, not both".into()),
        (None, None) => return Err("a range needs `step` or `count`".into()),
        (Some(step), None) => {
            if log {
                return Err("`log = true` goes with `count`, not `step`".into());
            }
            let h = step.as_f64().unwrap();
            if h == 0.0 || (b - a) * h < 0.0 {
                return Err(format!("step {h} does not lead from {a} to {b}"));
            }
            let n = ((b - a) / h + 1e-9).floor() as usize + 1;
            if n > 10_000_000 {
                return Err(format!("{n} values"));
            }
            (0..n).map(|k| a + k as f64 * h).collect()
        }
        (None, Some(n)) => {
            if n > 10_000_000 {
                return Err(format!("{n} values"));
            }
            if log {
                if !(a > 0.0 && b > 0.0) {
                    return Err("a log range needs start > 0 and stop > 0".into());
                }
                let (la, lb) = (a.ln(), b.ln());
                (0..n)
                    .map(|k| {
                        if n == 1 {
                            a
                        } else if k + 1 == n {
                            b
                        } else {
                            (la + (lb - la) * k as f64 / (n - 1) as f64).exp()
                        }
                    })
                    .map(round_sig)
                    .collect()
            } else {
                (0..n)
                    .map(|k| {
                        if n == 1 {
                            a
                        } else if k + 1 == n {
                            b
                        } else {
                            a + (b - a) * k as f64 / (n - 1) as f64
                        }
                    })
                    .map(round_sig)
                    .collect()
            }
        }
    };
    let mut out: Vec<ParamValue> = Vec::with_capacity(raw.len());
    for x in raw {
        let v = if integers {
            ParamValue::Int(x.round() as i64)
        } else {
            ParamValue::Float(x)
        };
        if !out.contains(&v) {
            out.push(v);
        }
    }
    Ok(out)
}

/// Rounds to 12 significant digits, so computed range values print as the
/// user expects (`0.1`, not `0.10000000000000002`).
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    format!("{x:.11e}").parse().unwrap_or(x)
}
