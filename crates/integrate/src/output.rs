//! Outputs: linear output groups `z = A ẍ + V ẋ + X x` (sensors `y`,
//! actuator forces `u`, controller states, chosen node displacements),
//! the energy account, and a Foxglove `foxglove.SceneUpdate` drawing of the
//! deformed structure, written as an MCAP file with JSON channels and
//! as CSV. Both writers are atomic: they write temporary files beside the
//! targets and rename them in [`Recorder::finish`]; a failed run leaves no
//! partial output.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use dashpot_core::atomic::temp_path;
use dashpot_core::{SecondOrderSystem, SparseMat};
use serde::Serialize;

use crate::error::{IntegrateError, Result};
use crate::integrator::State;
use crate::kernel::RowMap;

/// A named group of linear outputs `z = A ẍ + V ẋ + X x` (rows labelled).
#[derive(Clone, Debug)]
pub struct OutputGroup {
    /// Topic / file stem, e.g. `sensors`.
    pub topic: String,
    /// One label per row, sanitised to `[A-Za-z0-9_]` (Foxglove message
    /// paths use them as field names).
    pub labels: Vec<String>,
    source: Source,
    acc: Option<RowMap>,
    vel: Option<RowMap>,
    disp: Option<RowMap>,
}

/// Where an output group takes its values from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    /// `A ẍ + V ẋ + X x` of the integrated state.
    Linear,
    /// The sampled actuator forces ([`State::actuator_forces`]).
    Actuators,
    /// The separately integrated controller states ([`State::controller_states`]).
    Controller,
}

/// `node 12 uz` → `node_12_uz`.
pub fn sanitize(label: &str) -> String {
    let s: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.chars().next().is_some_and(|c| c.is_ascii_digit()) || s.is_empty() {
        format!("_{s}")
    } else {
        s
    }
}

impl OutputGroup {
    /// From `m × n` matrices (any may be `None`).
    pub fn linear(
        topic: impl Into<String>,
        labels: &[String],
        n: usize,
        A: Option<&SparseMat>,
        V: Option<&SparseMat>,
        X: Option<&SparseMat>,
    ) -> Result<OutputGroup> {
        let topic = topic.into();
        let m = labels.len();
        let mut maps = [None, None, None];
        for (slot, (name, mat)) in maps.iter_mut().zip([("A", A), ("V", V), ("X", X)]) {
            if let Some(mat) = mat {
                if mat.nrows() != m || mat.ncols() != n {
                    return Err(IntegrateError::Length {
                        what: format!(
                            "output group {topic} matrix {name} ({}x{})",
                            mat.nrows(),
                            mat.ncols()
                        ),
                        len: mat.nrows(),
                        expected: m,
                    });
                }
                if mat.val().iter().any(|v| *v != 0.0) {
                    *slot = Some(RowMap::from_matrix(mat));
                }
            }
        }
        let [acc, vel, disp] = maps;
        Ok(OutputGroup {
            topic,
            labels: labels.iter().map(|l| sanitize(l)).collect(),
            source: Source::Linear,
            acc,
            vel,
            disp,
        })
    }

    /// The sensors `y = Ha ẍ + Hv ẋ + Hd x` of a system (Eq. 2).
    pub fn sensors(sys: &SecondOrderSystem) -> Result<OutputGroup> {
        let labels: Vec<String> = sys.sensors.iter().map(|c| c.label.clone()).collect();
        Self::linear(
            "sensors",
            &labels,
            sys.n(),
            Some(&sys.Ha),
            Some(&sys.Hv),
            Some(&sys.Hd),
        )
    }

    /// Displacements of selected DOFs.
    pub fn dofs(
        topic: impl Into<String>,
        labels: &[String],
        indices: &[usize],
        n: usize,
    ) -> Result<OutputGroup> {
        let topic = topic.into();
        if labels.len() != indices.len() {
            return Err(IntegrateError::Length {
                what: format!("output group {topic} labels"),
                len: labels.len(),
                expected: indices.len(),
            });
        }
        let mut t = Vec::new();
        for (r, &i) in indices.iter().enumerate() {
            if i >= n {
                return Err(IntegrateError::DofOutOfRange {
                    what: format!("output group {topic} entry {}", r + 1),
                    index: i,
                    n,
                });
            }
            t.push((r, i, 1.0));
        }
        let X = dashpot_core::sparse::from_triplets(indices.len(), n, &t);
        Self::linear(topic, labels, n, None, None, Some(&X))
    }

    /// The actuator forces `u` held by the state (digital-controller form:
    /// `u_n = H_vc ẋ_c + H_dc x_c − G y_n`), one label per actuator. The
    /// assembled closed loop records the same quantity as a
    /// [`OutputGroup::linear`] group of its state.
    pub fn actuator_forces(topic: impl Into<String>, labels: &[String]) -> OutputGroup {
        Self::sampled(topic.into(), labels, Source::Actuators)
    }

    /// The controller states `x_c` of a separately integrated controller
    /// (digital-controller form), one label per controller DOF.
    pub fn controller_states(topic: impl Into<String>, labels: &[String]) -> OutputGroup {
        Self::sampled(topic.into(), labels, Source::Controller)
    }

    fn sampled(topic: String, labels: &[String], source: Source) -> OutputGroup {
        OutputGroup {
            topic,
            labels: labels.iter().map(|l| sanitize(l)).collect(),
            source,
            acc: None,
            vel: None,
            disp: None,
        }
    }

    /// Checks that `state` provides this group's values (a sampled group
    /// needs the digital-controller form) with one value per label.
    pub fn check(&self, state: &dyn State) -> Result<()> {
        let got = match self.source {
            Source::Linear => return Ok(()),
            Source::Actuators => state.actuator_forces(0).map(|u| u.len()),
            Source::Controller => state.controller_states(0).map(|x| x.len()),
        };
        match got {
            Some(len) if len == self.len() => Ok(()),
            Some(len) => Err(IntegrateError::Length {
                what: format!("output group {}", self.topic),
                len,
                expected: self.len(),
            }),
            None => Err(IntegrateError::Controller(format!(
                "output group {} needs the controller in digital form",
                self.topic
            ))),
        }
    }

    /// Number of outputs.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True if the group has no outputs.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// `out = A ẍ + V ẋ + X x` for one case.
    pub fn evaluate(&self, state: &dyn State, case: usize, out: &mut [f64]) {
        out.iter_mut().for_each(|z| *z = 0.0);
        let sampled = match self.source {
            Source::Linear => None,
            Source::Actuators => state.actuator_forces(case),
            Source::Controller => state.controller_states(case),
        };
        if let Some(z) = sampled {
            out.copy_from_slice(z);
            return;
        }
        if let Some(m) = &self.acc {
            m.apply_add(state.a(case), out);
        }
        if let Some(m) = &self.vel {
            m.apply_add(state.v(case), out);
        }
        if let Some(m) = &self.disp {
            m.apply_add(state.x(case), out);
        }
    }
}

/// Node coordinates and element connectivity for the scene drawing, as
/// plain arrays (the integrator does not know about meshes).
#[derive(Clone, Debug)]
pub struct SceneGeometry {
    /// Reference coordinates of each node.
    pub nodes: Vec<[f64; 3]>,
    /// Global DOF indices of each node's `ux, uy, uz` (None when fixed or
    /// absent).
    pub translations: Vec<[Option<usize>; 3]>,
    /// Node index pairs drawn as line segments (elements, or chords of
    /// decimated members: see [`SceneGeometry::from_elements`]).
    pub edges: Vec<[usize; 2]>,
    /// Also draw the undeformed structure (grey) in every message.
    pub reference: bool,
    /// Displacement magnification.
    pub scale: f64,
    /// A scene message every this many records.
    pub every: usize,
    /// Foxglove frame id.
    pub frame_id: String,
}

/// What [`SceneGeometry::from_elements`] drew and what it dropped to stay
/// within the segment budget.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SceneInfo {
    /// Distinct element edges of the mesh.
    pub elements: usize,
    /// Members: maximal straight chains of elements through nodes shared
    /// by exactly two elements (a refined member between two joints is one
    /// member; a bend over 1° or a third element makes a joint).
    pub members: usize,
    /// Members drawn (all of them unless there are more than the budget).
    pub members_drawn: usize,
    /// Line segments drawn per deformed drawing.
    pub segments: usize,
    /// Every `stride`-th node along a member is kept (1 = every element).
    pub stride: usize,
    /// Whether the undeformed reference drawing fits as well.
    pub reference: bool,
    /// The budget asked for.
    pub max_segments: usize,
}

impl SceneInfo {
    /// One line for the log saying what was drawn and what was dropped.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "scene: {} elements in {} members drawn as {} line segments (budget {})",
            self.elements, self.members, self.segments, self.max_segments
        );
        if self.stride > 1 {
            let _ = write!(
                s,
                "; members decimated to every {}th node (joints kept)",
                self.stride
            );
        }
        if self.members_drawn < self.members {
            let _ = write!(
                s,
                "; {} of {} members dropped (every {}th member drawn as a chord)",
                self.members - self.members_drawn,
                self.members,
                self.members.div_ceil(self.members_drawn.max(1))
            );
        }
        if !self.reference {
            s.push_str("; undeformed reference drawing dropped");
        }
        s
    }
}

/// Largest bend (degrees) at a node inside one member.
const MEMBER_BEND_DEGREES: f64 = 1.0;

/// Splits the element graph into members: maximal paths whose interior
/// nodes belong to exactly two element edges that continue straight on
/// (bend at most [`MEMBER_BEND_DEGREES`]); closed loops of such nodes are
/// members too. Each member is its node sequence.
fn members(coords: &[[f64; 3]], edges: &[[usize; 2]]) -> Vec<Vec<usize>> {
    let nnodes = coords.len();
    let mut deg = vec![0usize; nnodes + 1];
    for &[a, b] in edges {
        deg[a + 1] += 1;
        deg[b + 1] += 1;
    }
    for i in 0..nnodes {
        deg[i + 1] += deg[i];
    }
    let ptr = deg; // CSR offsets
    let mut fill = ptr.clone();
    let mut adj = vec![(0usize, 0usize); ptr[nnodes]]; // (neighbour, edge)
    for (e, &[a, b]) in edges.iter().enumerate() {
        adj[fill[a]] = (b, e);
        fill[a] += 1;
        adj[fill[b]] = (a, e);
        fill[b] += 1;
    }
    let cos_max = MEMBER_BEND_DEGREES.to_radians().cos();
    let inner: Vec<bool> = (0..nnodes)
        .map(|v| {
            if ptr[v + 1] - ptr[v] != 2 {
                return false;
            }
            let (a, b) = (adj[ptr[v]].0, adj[ptr[v] + 1].0);
            let d = |w: usize| -> [f64; 3] { std::array::from_fn(|k| coords[w][k] - coords[v][k]) };
            let (da, db) = (d(a), d(b));
            let dot: f64 = (0..3).map(|k| da[k] * db[k]).sum();
            let na = da.iter().map(|z| z * z).sum::<f64>().sqrt();
            let nb = db.iter().map(|z| z * z).sum::<f64>().sqrt();
            // straight on: the two neighbours lie in opposite directions
            na > 0.0 && nb > 0.0 && -dot >= cos_max * na * nb
        })
        .collect();
    let degree = |v: usize| if inner[v] { 2 } else { usize::MAX };
    let mut used = vec![false; edges.len()];
    let mut out = Vec::new();
    let walk = |start: usize, first: (usize, usize), used: &mut [bool]| {
        let mut chain = vec![start];
        let (mut prev_edge, mut v) = (first.1, first.0);
        used[prev_edge] = true;
        chain.push(v);
        while degree(v) == 2 && v != start {
            let next = adj[ptr[v]..ptr[v + 1]]
                .iter()
                .find(|&&(_, e)| e != prev_edge && !used[e]);
            match next {
                Some(&(w, e)) => {
                    used[e] = true;
                    prev_edge = e;
                    v = w;
                    chain.push(v);
                }
                None => break,
            }
        }
        chain
    };
    for v in 0..nnodes {
        if !inner[v] {
            for q in ptr[v]..ptr[v + 1] {
                if !used[adj[q].1] {
                    out.push(walk(v, adj[q], &mut used));
                }
            }
        }
    }
    // what is left are closed loops of degree-2 nodes
    for v in 0..nnodes {
        for q in ptr[v]..ptr[v + 1] {
            if !used[adj[q].1] {
                out.push(walk(v, adj[q], &mut used));
            }
        }
    }
    out
}

impl SceneGeometry {
    /// The drawing of a mesh's element edges within a budget of
    /// `max_segments` line segments per scene message: the edges are
    /// grouped into members (see [`SceneInfo::members`]); if every element
    /// fits twice (deformed and undeformed), all are drawn; otherwise the
    /// deformed drawing alone keeps every `stride`-th node along each
    /// member plus its end joints, with the smallest stride that fits; if
    /// even one chord per member does not fit, every `m`-th member is drawn
    /// as a chord. Element edges are deduplicated; self-loops dropped.
    #[allow(clippy::too_many_arguments)]
    pub fn from_elements(
        nodes: Vec<[f64; 3]>,
        translations: Vec<[Option<usize>; 3]>,
        elements: &[[usize; 2]],
        max_segments: usize,
        scale: f64,
        every: usize,
        frame_id: impl Into<String>,
    ) -> (SceneGeometry, SceneInfo) {
        let max_segments = max_segments.max(1);
        let mut edges: Vec<[usize; 2]> = elements
            .iter()
            .filter(|e| e[0] != e[1])
            .map(|&[a, b]| if a < b { [a, b] } else { [b, a] })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let mut info = SceneInfo {
            elements: edges.len(),
            max_segments,
            stride: 1,
            ..Default::default()
        };
        let chains = members(&nodes, &edges);
        info.members = chains.len();
        let drawn = if 2 * edges.len() <= max_segments {
            info.reference = true;
            info.members_drawn = chains.len();
            edges
        } else {
            // segments of a chain of L elements at stride k: ⌈L/k⌉
            let count =
                |k: usize| -> usize { chains.iter().map(|c| (c.len() - 1).div_ceil(k)).sum() };
            let longest = chains.iter().map(|c| c.len() - 1).max().unwrap_or(1);
            if chains.len() <= max_segments {
                let (mut lo, mut hi) = (1usize, longest.max(1));
                while lo < hi {
                    let mid = (lo + hi) / 2;
                    if count(mid) <= max_segments {
                        hi = mid;
                    } else {
                        lo = mid + 1;
                    }
                }
                info.stride = lo;
                info.members_drawn = chains.len();
                let mut out = Vec::with_capacity(count(lo));
                for c in &chains {
                    let last = c.len() - 1;
                    let mut i = 0;
                    while i < last {
                        let j = (i + lo).min(last);
                        out.push([c[i], c[j]]);
                        i = j;
                    }
                }
                out
            } else {
                let m = chains.len().div_ceil(max_segments);
                info.stride = longest;
                let out: Vec<[usize; 2]> = chains
                    .iter()
                    .step_by(m)
                    .map(|c| [c[0], c[c.len() - 1]])
                    .collect();
                info.members_drawn = out.len();
                out
            }
        };
        info.segments = drawn.len();
        (
            SceneGeometry {
                nodes,
                translations,
                edges: drawn,
                reference: info.reference,
                scale,
                every,
                frame_id: frame_id.into(),
            },
            info,
        )
    }
}

/// Something that receives the state at recorded steps.
pub trait Recorder {
    /// Called at t = 0 and at every recorded step.
    fn record(&mut self, state: &dyn State) -> Result<()>;
    /// Flushes and renames the outputs into place.
    fn finish(&mut self) -> Result<()>;
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> IntegrateError + '_ {
    move |source| IntegrateError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn energy_fields(parts: &[String]) -> Vec<String> {
    let mut f: Vec<String> = [
        "kinetic",
        "strain",
        "dissipated",
        "numerical",
        "input",
        "balance_error",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for p in parts {
        f.push(format!("dissipated_{}", sanitize(p)));
    }
    f
}

fn energy_values(e: &crate::Energy, out: &mut Vec<f64>) {
    out.clear();
    out.extend([
        e.kinetic,
        e.strain,
        e.dissipated,
        e.numerical,
        e.input,
        e.balance_error,
    ]);
    out.extend(e.dissipated_parts.iter().copied());
}

fn topic_name(case_name: &str, cases: usize, topic: &str) -> String {
    if cases > 1 {
        format!("/{}/{}", sanitize(case_name), topic)
    } else {
        format!("/{topic}")
    }
}

fn number_schema(title: &str, fields: &[String]) -> String {
    let mut props = serde_json::Map::new();
    props.insert(
        "timestamp".into(),
        serde_json::json!({"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}),
    );
    props.insert(
        "t".into(),
        serde_json::json!({"type": "number", "description": "simulation time (s)"}),
    );
    for f in fields {
        props.insert(f.clone(), serde_json::json!({"type": "number"}));
    }
    serde_json::json!({"title": title, "type": "object", "properties": props}).to_string()
}

/// Foxglove's `foxglove.SceneUpdate` JSON schema (the subset of fields this
/// writer fills, with Foxglove's names and nesting).
pub fn scene_update_schema() -> String {
    let time = serde_json::json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}});
    let vec3 = serde_json::json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let quat = serde_json::json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}});
    let color = serde_json::json!({"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}});
    let pose = serde_json::json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let line = serde_json::json!({
        "title": "foxglove.LinePrimitive", "type": "object",
        "properties": {
            "type": {"title": "foxglove.LineType", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                     "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1}, {"title": "LINE_LIST", "const": 2}]},
            "pose": pose, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": vec3}, "color": color,
            "colors": {"type": "array", "items": color}, "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}
        }
    });
    let entity = serde_json::json!({
        "title": "foxglove.SceneEntity", "type": "object",
        "properties": {
            "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "frame_locked": {"type": "boolean"},
            "metadata": {"type": "array", "items": {"type": "object", "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
            "arrows": {"type": "array"}, "cubes": {"type": "array"}, "spheres": {"type": "array"},
            "cylinders": {"type": "array"}, "lines": {"type": "array", "items": line},
            "triangles": {"type": "array"}, "texts": {"type": "array"}, "models": {"type": "array"}
        }
    });
    serde_json::json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "$comment": "Generated from Foxglove's published foxglove.SceneUpdate layout",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object", "properties": {"timestamp": time, "type": {"type": "integer"}, "id": {"type": "string"}}}},
            "entities": {"type": "array", "items": entity}
        }
    })
    .to_string()
}

fn stamp(t: f64) -> (u64, u64, u64) {
    let ns = (t.max(0.0) * 1e9).round() as u64;
    (ns, ns / 1_000_000_000, ns % 1_000_000_000)
}

fn write_point(buf: &mut String, p: [f64; 3]) {
    let _ = write!(
        buf,
        "{{\"x\":{:e},\"y\":{:e},\"z\":{:e}}}",
        p[0], p[1], p[2]
    );
}

impl SceneGeometry {
    fn deformed(&self, x: &[f64], node: usize) -> [f64; 3] {
        let mut p = self.nodes[node];
        for (d, dof) in self.translations[node].iter().enumerate() {
            if let Some(i) = dof {
                p[d] += self.scale * x[*i];
            }
        }
        p
    }

    fn line(&self, buf: &mut String, x: Option<&[f64]>, color: [f64; 4], thickness: f64) {
        buf.push_str("{\"type\":2,\"pose\":{\"position\":{\"x\":0,\"y\":0,\"z\":0},\"orientation\":{\"x\":0,\"y\":0,\"z\":0,\"w\":1}},");
        let _ = write!(
            buf,
            "\"thickness\":{thickness},\"scale_invariant\":true,\"points\":["
        );
        for (e, [a, b]) in self.edges.iter().enumerate() {
            if e > 0 {
                buf.push(',');
            }
            let (pa, pb) = match x {
                Some(x) => (self.deformed(x, *a), self.deformed(x, *b)),
                None => (self.nodes[*a], self.nodes[*b]),
            };
            write_point(buf, pa);
            buf.push(',');
            write_point(buf, pb);
        }
        let _ = write!(
            buf,
            "],\"color\":{{\"r\":{},\"g\":{},\"b\":{},\"a\":{}}},\"colors\":[],\"indices\":[]}}",
            color[0], color[1], color[2], color[3]
        );
    }

    /// One `foxglove.SceneUpdate` JSON message for displacement `x`.
    pub fn scene_update(&self, buf: &mut String, t: f64, id: &str, x: &[f64]) {
        let (_, sec, nsec) = stamp(t);
        buf.clear();
        let _ = write!(
            buf,
            "{{\"deletions\":[],\"entities\":[{{\"timestamp\":{{\"sec\":{sec},\"nsec\":{nsec}}},\"frame_id\":\"{}\",\"id\":\"{}\",\"lifetime\":{{\"sec\":0,\"nsec\":0}},\"frame_locked\":false,\"metadata\":[{{\"key\":\"scale\",\"value\":\"{}\"}}],\"arrows\":[],\"cubes\":[],\"spheres\":[],\"cylinders\":[],\"lines\":[",
            self.frame_id, id, self.scale
        );
        if self.reference {
            self.line(buf, None, [0.6, 0.6, 0.6, 0.5], 1.0);
            buf.push(',');
        }
        self.line(buf, Some(x), [0.1, 0.5, 1.0, 1.0], 2.0);
        buf.push_str("],\"triangles\":[],\"texts\":[],\"models\":[]}]}");
    }
}

fn write_values(buf: &mut String, t: f64, fields: &[String], values: &[f64]) {
    let (_, sec, nsec) = stamp(t);
    buf.clear();
    let _ = write!(
        buf,
        "{{\"timestamp\":{{\"sec\":{sec},\"nsec\":{nsec}}},\"t\":{t:e}"
    );
    for (f, v) in fields.iter().zip(values) {
        let v = if v.is_finite() { *v } else { 0.0 };
        let _ = write!(buf, ",\"{f}\":{v:e}");
    }
    buf.push('}');
}

struct McapChannel {
    id: u16,
    seq: u32,
}

/// Writes an MCAP file (zstd chunks) with one JSON channel per output
/// group and load case, an `energy` channel, and a `scene`
/// (`foxglove.SceneUpdate`) channel.
pub struct McapRecorder {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    groups: Vec<OutputGroup>,
    energy_fields: Vec<String>,
    scene: Option<SceneGeometry>,
    /// channels[case][group], then energy, then scene
    channels: Vec<Vec<McapChannel>>,
    records: usize,
    buf: String,
    values: Vec<f64>,
}

impl McapRecorder {
    /// Opens the temporary file and declares schemas and channels.
    pub fn create(
        path: &Path,
        state: &dyn State,
        groups: Vec<OutputGroup>,
        damping_parts: &[String],
        scene: Option<SceneGeometry>,
        metadata: &BTreeMap<String, String>,
    ) -> Result<McapRecorder> {
        for g in &groups {
            g.check(state)?;
        }
        let tmp = temp_path(path);
        let merr = |e: mcap::McapError| IntegrateError::Mcap {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let file = File::create(&tmp).map_err(io_err(path))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile("")
            .create(BufWriter::new(file))
            .map_err(merr)?;
        let energy_fields = energy_fields(damping_parts);
        let empty = BTreeMap::new();
        let mut channels = Vec::new();
        let mut schema_ids = Vec::new();
        for g in &groups {
            let name = format!("dashpot.{}", g.topic);
            schema_ids.push(
                w.add_schema(
                    &name,
                    "jsonschema",
                    number_schema(&name, &g.labels).as_bytes(),
                )
                .map_err(merr)?,
            );
        }
        let energy_schema = w
            .add_schema(
                "dashpot.energy",
                "jsonschema",
                number_schema("dashpot.energy", &energy_fields).as_bytes(),
            )
            .map_err(merr)?;
        let scene_schema = if scene.is_some() {
            Some(
                w.add_schema(
                    "foxglove.SceneUpdate",
                    "jsonschema",
                    scene_update_schema().as_bytes(),
                )
                .map_err(merr)?,
            )
        } else {
            None
        };
        for case in 0..state.cases() {
            let name = state.case_name(case);
            let mut ch = Vec::new();
            for (g, sid) in groups.iter().zip(&schema_ids) {
                let topic = topic_name(name, state.cases(), &g.topic);
                ch.push(McapChannel {
                    id: w.add_channel(*sid, &topic, "json", &empty).map_err(merr)?,
                    seq: 0,
                });
            }
            let topic = topic_name(name, state.cases(), "energy");
            ch.push(McapChannel {
                id: w
                    .add_channel(energy_schema, &topic, "json", &empty)
                    .map_err(merr)?,
                seq: 0,
            });
            if let Some(sid) = scene_schema {
                let topic = topic_name(name, state.cases(), "scene");
                ch.push(McapChannel {
                    id: w.add_channel(sid, &topic, "json", &empty).map_err(merr)?,
                    seq: 0,
                });
            }
            channels.push(ch);
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "dashpot".into(),
            metadata: metadata.clone(),
        })
        .map_err(merr)?;
        Ok(McapRecorder {
            path: path.to_path_buf(),
            tmp,
            writer: Some(w),
            groups,
            energy_fields,
            scene,
            channels,
            records: 0,
            buf: String::new(),
            values: Vec::new(),
        })
    }

    fn merr(&self) -> impl Fn(mcap::McapError) -> IntegrateError + '_ {
        move |e| IntegrateError::Mcap {
            path: self.path.display().to_string(),
            reason: e.to_string(),
        }
    }
}

impl Recorder for McapRecorder {
    fn record(&mut self, state: &dyn State) -> Result<()> {
        let t = state.time();
        let (ns, _, _) = stamp(t);
        let path = self.path.display().to_string();
        let merr = |e: mcap::McapError| IntegrateError::Mcap {
            path: path.clone(),
            reason: e.to_string(),
        };
        let w = self.writer.as_mut().expect("record after finish");
        for case in 0..state.cases() {
            let chans = &mut self.channels[case];
            let mut put = |ch: &mut McapChannel, data: &[u8]| -> Result<()> {
                let header = mcap::records::MessageHeader {
                    channel_id: ch.id,
                    sequence: ch.seq,
                    log_time: ns,
                    publish_time: ns,
                };
                ch.seq += 1;
                w.write_to_known_channel(&header, data).map_err(&merr)
            };
            for (gi, g) in self.groups.iter().enumerate() {
                self.values.resize(g.len(), 0.0);
                g.evaluate(state, case, &mut self.values);
                write_values(&mut self.buf, t, &g.labels, &self.values);
                put(&mut chans[gi], self.buf.as_bytes())?;
            }
            energy_values(state.energy(case), &mut self.values);
            write_values(&mut self.buf, t, &self.energy_fields, &self.values);
            put(&mut chans[self.groups.len()], self.buf.as_bytes())?;
            if let Some(scene) = &self.scene {
                if self.records.is_multiple_of(scene.every.max(1)) {
                    scene.scene_update(&mut self.buf, t, state.case_name(case), state.x(case));
                    put(&mut chans[self.groups.len() + 1], self.buf.as_bytes())?;
                }
            }
        }
        self.records += 1;
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        if let Some(mut w) = self.writer.take() {
            w.finish().map_err(self.merr())?;
            let mut inner = w.into_inner();
            inner.flush().map_err(io_err(&self.path))?;
            inner.get_ref().sync_all().map_err(io_err(&self.path))?;
            drop(inner);
            std::fs::rename(&self.tmp, &self.path).map_err(io_err(&self.path))?;
        }
        Ok(())
    }
}

impl Drop for McapRecorder {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes one CSV per load case and output group (`DIR/<group>.csv`, or
/// `DIR/<case>_<group>.csv` with several cases) plus `energy.csv`:
/// a header `t,<labels>` and one row per recorded step.
pub struct CsvRecorder {
    files: Vec<(PathBuf, PathBuf, Option<BufWriter<File>>)>,
    groups: Vec<OutputGroup>,
    buf: String,
    values: Vec<f64>,
    finished: bool,
    /// The folders `create` made (outermost first): removed, when empty,
    /// if the run does not finish.
    made: Vec<PathBuf>,
}

impl CsvRecorder {
    pub fn create(
        dir: &Path,
        state: &dyn State,
        groups: Vec<OutputGroup>,
        damping_parts: &[String],
    ) -> Result<CsvRecorder> {
        for g in &groups {
            g.check(state)?;
        }
        // the missing folders, made one by one so that a run that does not
        // finish removes them again (an empty `--csv` folder was left)
        let missing: Vec<&Path> = dir
            .ancestors()
            .take_while(|d| !d.as_os_str().is_empty() && !d.exists())
            .collect();
        let mut me = CsvRecorder {
            files: Vec::new(),
            groups,
            buf: String::new(),
            values: Vec::new(),
            finished: false,
            made: Vec::new(),
        };
        for d in missing.into_iter().rev() {
            std::fs::create_dir(d).map_err(io_err(d))?;
            me.made.push(d.to_path_buf());
        }
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let efields = energy_fields(damping_parts);
        for case in 0..state.cases() {
            let prefix = if state.cases() > 1 {
                format!("{}_", sanitize(state.case_name(case)))
            } else {
                String::new()
            };
            let headers = me
                .groups
                .iter()
                .map(|g| (g.topic.clone(), &g.labels))
                .chain(std::iter::once(("energy".to_string(), &efields)));
            for (topic, labels) in headers {
                let path = dir.join(format!("{prefix}{topic}.csv"));
                let tmp = temp_path(&path);
                let mut w = BufWriter::new(File::create(&tmp).map_err(io_err(&path))?);
                let header = std::iter::once("t".to_string())
                    .chain(labels.iter().cloned())
                    .collect::<Vec<_>>()
                    .join(",");
                // pushed before the header is written: a failure removes it
                me.files.push((path, tmp, None));
                let entry = me.files.last_mut().expect("just pushed");
                writeln!(w, "{header}").map_err(io_err(&entry.0))?;
                entry.2 = Some(w);
            }
        }
        Ok(me)
    }
}

impl Recorder for CsvRecorder {
    fn record(&mut self, state: &dyn State) -> Result<()> {
        let per_case = self.groups.len() + 1;
        let t = state.time();
        for case in 0..state.cases() {
            for gi in 0..per_case {
                if gi < self.groups.len() {
                    let g = &self.groups[gi];
                    self.values.resize(g.len(), 0.0);
                    g.evaluate(state, case, &mut self.values);
                } else {
                    energy_values(state.energy(case), &mut self.values);
                }
                self.buf.clear();
                let _ = write!(self.buf, "{t:e}");
                for v in &self.values {
                    let _ = write!(self.buf, ",{v:e}");
                }
                let (path, _, w) = &mut self.files[case * per_case + gi];
                let w = w.as_mut().expect("record after finish");
                writeln!(w, "{}", self.buf).map_err(io_err(path))?;
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        for (path, tmp, w) in &mut self.files {
            if let Some(mut w) = w.take() {
                w.flush().map_err(io_err(path))?;
                drop(w);
                std::fs::rename(&*tmp, &*path).map_err(io_err(path))?;
            }
        }
        self.finished = true;
        Ok(())
    }
}

impl Drop for CsvRecorder {
    fn drop(&mut self) {
        if !self.finished {
            for (_, tmp, w) in &mut self.files {
                drop(w.take());
                let _ = std::fs::remove_file(tmp);
            }
            // innermost first; remove_dir leaves a folder someone filled
            for d in self.made.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
        }
    }
}
