//! Deterministic expansion of a batch spec into cases, stable case ids,
//! the generated per-case documents, and sharding.
use std::path::{Path, PathBuf};

use crate::error::{toml_error, BatchError, Result};
use crate::spec::{BatchSpec, Dimension, ParamValue, Target};

/// One case of a batch: a point of the cartesian product of the sweeps.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// Position in the full (unsharded) expansion, 0-based.
    pub index: usize,
    /// Stable id: a hash of the parameters only ([`case_id`]), so adding
    /// values to a sweep keeps the ids (and results) of existing cases.
    pub id: String,
    /// `(name, value)` per dimension, in dimension order.
    pub params: Vec<(String, ParamValue)>,
    /// The base model spec of this case.
    pub model: PathBuf,
    pub controller: Option<PathBuf>,
    pub scenario: Option<PathBuf>,
}

/// 64-bit FNV-1a: a hash that is the same on every platform and Rust
/// version (std's `DefaultHasher` is not), used for case ids and input
/// fingerprints.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// The id of a case with these parameters: `c` followed by 12 hex digits
/// of FNV-1a over `name=canonical value` lines sorted by name. The
/// parameter order in the spec does not matter. With 48 bits, a collision
/// among 10^6 cases has probability ≈ 10^12 / 2^49 ≈ 2·10^-3 — and is
/// detected, see [`expand`].
pub fn case_id(params: &[(String, ParamValue)]) -> String {
    let mut lines: Vec<String> = params
        .iter()
        .map(|(k, v)| format!("{k}={}", v.canonical()))
        .collect();
    lines.sort();
    let h = fnv1a64(lines.join("\n").as_bytes());
    format!("c{:012x}", h >> 16)
}

/// All cases of the spec: the cartesian product of its dimensions, the last
/// dimension varying fastest. A batch without sweeps has one case.
pub fn expand(spec: &BatchSpec) -> Result<Vec<Case>> {
    let dims = &spec.dimensions;
    let total = spec.case_count();
    let mut cases = Vec::with_capacity(total);
    let mut seen = std::collections::HashMap::with_capacity(total);
    let mut idx = vec![0usize; dims.len()];
    for index in 0..total {
        let mut params = Vec::with_capacity(dims.len());
        let mut model = spec.models[0].clone();
        let mut controller = spec.controllers.first().cloned();
        let mut scenario = spec.scenarios.first().cloned();
        for (d, &k) in dims.iter().zip(&idx) {
            params.push((d.name(), d.values[k].clone()));
            if d.path.is_empty() {
                match d.target {
                    Target::Model => model = spec.models[k].clone(),
                    Target::Controller => controller = Some(spec.controllers[k].clone()),
                    Target::Scenario => scenario = Some(spec.scenarios[k].clone()),
                }
            }
        }
        let id = case_id(&params);
        if let Some(other) = seen.insert(id.clone(), index) {
            return Err(BatchError::Spec {
                file: spec.file.clone(),
                line: 1,
                key: "sweep".into(),
                message: format!("cases {other} and {index} have the same id {id}"),
            });
        }
        cases.push(Case {
            index,
            id,
            params,
            model,
            controller,
            scenario,
        });
        // odometer increment, last dimension fastest
        for j in (0..dims.len()).rev() {
            idx[j] += 1;
            if idx[j] < dims[j].values.len() {
                break;
            }
            idx[j] = 0;
        }
    }
    Ok(cases)
}

/// A deterministic subset of the cases: shard `index` of `count`
/// (0-based) holds the cases whose position `p` has `p mod count == index`.
/// Round-robin keeps the shards balanced when a sweep grows the model size
/// along one dimension. Every case is in exactly one shard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// The whole batch.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `i/n` (0 ≤ i < n).
    pub fn parse(s: &str) -> Result<Shard> {
        let bad = |m: &str| BatchError::Shard(s.to_string(), m.to_string());
        let (i, n) = s.split_once('/').ok_or_else(|| bad("expected i/n"))?;
        let index: usize = i.trim().parse().map_err(|_| bad("i is not a number"))?;
        let count: usize = n.trim().parse().map_err(|_| bad("n is not a number"))?;
        Shard::new(index, count).map_err(|m| bad(&m))
    }

    /// Checks `index < count`.
    pub fn new(index: usize, count: usize) -> std::result::Result<Shard, String> {
        if count == 0 {
            return Err("n must be at least 1".into());
        }
        if index >= count {
            return Err(format!("i must be in 0..{count} (0-based)"));
        }
        Ok(Shard { index, count })
    }

    /// The shard of a Slurm job array task, from an environment lookup:
    /// `SLURM_ARRAY_TASK_ID − SLURM_ARRAY_TASK_MIN` of
    /// `SLURM_ARRAY_TASK_COUNT` (so `--array=0-15` and `--array=1-16` both
    /// work). `None` when not in a job array.
    pub fn from_slurm(env: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>> {
        let Some(id) = env("SLURM_ARRAY_TASK_ID") else {
            return Ok(None);
        };
        let parse = |k: &str, v: String| -> Result<usize> {
            v.trim().parse().map_err(|_| {
                BatchError::Shard(format!("{k}={v}"), "not a non-negative integer".into())
            })
        };
        let id = parse("SLURM_ARRAY_TASK_ID", id)?;
        let count = match env("SLURM_ARRAY_TASK_COUNT") {
            Some(c) => parse("SLURM_ARRAY_TASK_COUNT", c)?,
            None => return Ok(None),
        };
        let min = match env("SLURM_ARRAY_TASK_MIN") {
            Some(m) => parse("SLURM_ARRAY_TASK_MIN", m)?,
            None => 0,
        };
        let index = id.checked_sub(min).ok_or_else(|| {
            BatchError::Shard(
                format!("task {id}"),
                format!("below SLURM_ARRAY_TASK_MIN={min}"),
            )
        })?;
        Shard::new(index, count)
            .map(Some)
            .map_err(|m| BatchError::Shard(format!("{index}/{count} (from Slurm)"), m))
    }

    /// Whether the case at position `p` belongs to this shard.
    pub fn contains(&self, p: usize) -> bool {
        p % self.count == self.index
    }

    /// How many of `total` cases (positions `0..total`) the shard holds.
    pub fn size(&self, total: usize) -> usize {
        total.saturating_sub(self.index).div_ceil(self.count)
    }

    /// The cases of this shard, in order.
    pub fn select<'a>(&self, cases: &'a [Case]) -> Vec<&'a Case> {
        cases.iter().filter(|c| self.contains(c.index)).collect()
    }

    /// `i/n`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.index, self.count)
    }
}

/// The documents (model, controller, scenario) of one case: the base files
/// with the case's overrides applied.
#[derive(Clone, Debug)]
pub struct CaseDocuments {
    pub model: String,
    pub controller: Option<String>,
    pub scenario: Option<String>,
}

/// Builds the documents of `case`: reads each base file and sets every key
/// the case overrides (`dims` gives the paths).
pub fn case_documents(case: &Case, dims: &[Dimension]) -> Result<CaseDocuments> {
    let build = |target: Target, base: &Path| -> Result<String> {
        let text = std::fs::read_to_string(base).map_err(|e| BatchError::io(base, e))?;
        let mut doc: toml::Table =
            toml::from_str(&text).map_err(|e| toml_error(base, &text, &e))?;
        for (d, (_, v)) in dims.iter().zip(&case.params) {
            if d.target == target && !d.path.is_empty() {
                set_path(&mut doc, &d.path, v).map_err(|message| BatchError::Override {
                    file: base.to_path_buf(),
                    key: d.path.join("."),
                    message,
                })?;
            }
        }
        Ok(toml::to_string(&doc).expect("a toml table serializes"))
    };
    Ok(CaseDocuments {
        model: build(Target::Model, &case.model)?,
        controller: case
            .controller
            .as_deref()
            .map(|c| build(Target::Controller, c))
            .transpose()?,
        scenario: case
            .scenario
            .as_deref()
            .map(|c| build(Target::Scenario, c))
            .transpose()?,
    })
}

/// Sets `path` (dotted segments; numeric segments index arrays; `*`
/// stands for every element of an array or every entry of a table, so
/// `absorber.*.damping` sets the damping of all absorbers at once) in
/// `doc` to `value`, creating missing tables on the way. An integer given
/// for a key that holds a float becomes a float (and an integral float for
/// an integer key an integer), so `E = [1, 2]` works for a float `E`.
pub fn set_path(
    doc: &mut toml::Table,
    path: &[String],
    value: &ParamValue,
) -> std::result::Result<(), String> {
    let mut root = toml::Value::Table(std::mem::take(doc));
    let r = set_in(&mut root, "", path, value);
    if let toml::Value::Table(t) = root {
        *doc = t;
    }
    r
}

fn set_in(
    node: &mut toml::Value,
    at: &str,
    path: &[String],
    value: &ParamValue,
) -> std::result::Result<(), String> {
    let (seg, rest) = path.split_first().ok_or("empty path")?;
    let here = if at.is_empty() {
        seg.clone()
    } else {
        format!("{at}.{seg}")
    };
    let name = if at.is_empty() { "the document" } else { at };
    if seg == "*" {
        if rest.is_empty() {
            return Err(format!("`{here}`: `*` must be followed by a key"));
        }
        let children: Vec<&mut toml::Value> = match node {
            toml::Value::Table(t) => t.iter_mut().map(|(_, v)| v).collect(),
            toml::Value::Array(a) => a.iter_mut().collect(),
            other => {
                return Err(format!(
                    "`{name}` is a {}, not a table or array",
                    other.type_str()
                ))
            }
        };
        if children.is_empty() {
            return Err(format!("`{here}` matches nothing: `{name}` is empty"));
        }
        for c in children {
            set_in(c, &here, rest, value)?;
        }
        return Ok(());
    }
    match node {
        toml::Value::Table(t) => {
            if rest.is_empty() {
                let new = coerce(t.get(seg.as_str()), value);
                t.insert(seg.clone(), new);
                Ok(())
            } else {
                let next = t
                    .entry(seg.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                set_in(next, &here, rest, value)
            }
        }
        toml::Value::Array(a) => {
            let len = a.len();
            let i: usize = seg
                .parse()
                .map_err(|_| format!("`{name}` is an array; `{seg}` is not an index"))?;
            let slot = a
                .get_mut(i)
                .ok_or_else(|| format!("`{name}` has {len} entries; index {i} is out of range"))?;
            if rest.is_empty() {
                *slot = coerce(Some(slot), value);
                Ok(())
            } else {
                set_in(slot, &here, rest, value)
            }
        }
        other => Err(format!("`{name}` is a {}, not a table", other.type_str())),
    }
}

fn coerce(old: Option<&toml::Value>, value: &ParamValue) -> toml::Value {
    match (old, value) {
        (Some(toml::Value::Float(_)), ParamValue::Int(i)) => toml::Value::Float(*i as f64),
        (Some(toml::Value::Integer(_)), ParamValue::Float(x))
            if x.fract() == 0.0 && x.abs() < 9e15 =>
        {
            toml::Value::Integer(*x as i64)
        }
        _ => value.to_toml(),
    }
}
