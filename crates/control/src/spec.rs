//! Controller specs in TOML, in either input form. Every table denies
//! unknown keys; every error reads `FILE:LINE:COL: message`.
//!
//! **Locations** (ports, sensors, actuators) name one plant DOF by
//! `node = 12, dir = "uz"`, by `node_set = "wing1_root", dir = "uz"` (a
//! set of several nodes and/or `dirs = [...]` expands to one location per
//! node and direction, named `NAME[node 12 uz]`), or by `dof = "x1"` (an
//! internal DOF label). `minus = { node = 3, dir = "uz" }` makes it
//! relative: the displacement `x_a − x_b` / the force pair `+u` on `a`,
//! `−u` on `b`.
//!
//! **Physical form** ([`crate::network`]):
//! ```toml
//! [[port]]                  # collocated sensor/actuator point
//! name = "m"
//! node_set = "m1"
//! dir = "ux"
//! [[mass]]                  # a virtual mass = one controller DOF
//! name = "mc"
//! mass = 0.5
//! # relative_to = "m"       # xc measured relative to the port (Example 4)
//! [[spring]]                # also [[dashpot]] (key c) and [[inerter]] (key b)
//! between = ["m", "mc"]     # ports, masses or "ground"
//! k = 10.0
//! [[dashpot]]
//! between = ["mc", "ground"]
//! c = 0.3
//! # an element between a multi-DOF port and ground expands to one per DOF
//! [[absorber]]              # template: Example 1's absorber on every expansion of a port
//! at = "m"
//! mass = 0.5
//! stiffness = 10.0
//! damping = 0.3
//! damping_to = "ground"     # or "port"
//! ```
//! **Matrix form** ([`crate::design`]):
//! ```toml
//! [matrix]
//! Mc = [[0.5]]
//! Dc = [[0.3]]
//! Kc = [[10.0]]
//! [[matrix.sensor]]
//! name = "y"
//! quantity = "displacement"  # "velocity", "acceleration"
//! dof = "x1"
//! [[matrix.actuator]]
//! name = "u"
//! dof = "x1"
//! [matrix.displacement]      # also [matrix.velocity], [matrix.acceleration]
//! Hc = [[10.0]]              # or Bbar = [[...]] (nc × m); direct = [[...]] (p × p, PSD)
//! ```
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::ops::Range;
use std::path::Path;

use dashpot_core::{Direction, NodeId, SecondOrderSystem};
use faer::Mat;
use serde::Deserialize;
use toml::Spanned;

use crate::controller::Controller;
use crate::design::{design, Coupling, MatrixDesign, Part};
use crate::error::{ControlError, Result};
use crate::instrument::{instrument_in_place, Actuator, DofRef, Quantity, Sensor};
use crate::network::{Element, ElementKind, Network, Port, VirtualMass, GROUND};

/// Named node sets of the model (user node ids), e.g. from the FEM generator.
pub type NodeSets = BTreeMap<String, Vec<NodeId>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    #[serde(default)]
    port: Vec<Spanned<PortSpec>>,
    #[serde(default)]
    mass: Vec<Spanned<MassSpec>>,
    #[serde(default)]
    spring: Vec<Spanned<ElementSpec>>,
    #[serde(default)]
    dashpot: Vec<Spanned<ElementSpec>>,
    #[serde(default)]
    inerter: Vec<Spanned<ElementSpec>>,
    #[serde(default)]
    absorber: Vec<Spanned<AbsorberSpec>>,
    matrix: Option<Spanned<MatrixSpec>>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct LocSpec {
    node: Option<NodeId>,
    node_set: Option<String>,
    dof: Option<String>,
    dir: Option<String>,
    dirs: Option<Vec<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortSpec {
    name: String,
    node: Option<NodeId>,
    node_set: Option<String>,
    dof: Option<String>,
    dir: Option<String>,
    dirs: Option<Vec<String>>,
    minus: Option<LocSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MassSpec {
    name: String,
    mass: f64,
    relative_to: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ElementSpec {
    /// exactly two points (checked with the table's line)
    between: Vec<String>,
    k: Option<f64>,
    c: Option<f64>,
    b: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AbsorberSpec {
    at: String,
    mass: f64,
    stiffness: f64,
    #[serde(default)]
    damping: f64,
    #[serde(default = "default_damping_to")]
    damping_to: String,
}

fn default_damping_to() -> String {
    GROUND.into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct MatrixSpec {
    Mc: Option<Vec<Vec<f64>>>,
    Dc: Option<Vec<Vec<f64>>>,
    Kc: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    sensor: Vec<Spanned<ChannelSpec>>,
    #[serde(default)]
    actuator: Vec<Spanned<ChannelSpec>>,
    displacement: Option<Spanned<PartSpec>>,
    velocity: Option<Spanned<PartSpec>>,
    acceleration: Option<Spanned<PartSpec>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChannelSpec {
    name: String,
    quantity: Option<String>,
    node: Option<NodeId>,
    node_set: Option<String>,
    dof: Option<String>,
    dir: Option<String>,
    minus: Option<LocSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
struct PartSpec {
    Hc: Option<Vec<Vec<f64>>>,
    Bbar: Option<Vec<Vec<f64>>>,
    direct: Option<Vec<Vec<f64>>>,
}

/// A parsed controller spec, resolved against the model's node sets.
#[derive(Clone, Debug)]
pub struct ControllerSpec {
    form: Form,
    /// The spec's origin (its file), for the errors of [`build`](Self::build).
    file: String,
    /// Every plant DOF the spec names, with where: checked against the
    /// plant by [`build`](Self::build), so a DOF the model does not have
    /// is an error at its line.
    located: Vec<Located>,
}

#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
enum Form {
    /// Physical form: a network of virtual elements.
    Physical(Network),
    /// Matrix form: channels and a design.
    Matrix {
        sensors: Vec<Sensor>,
        actuators: Vec<Actuator>,
        design: MatrixDesign,
    },
}

/// A plant DOF named by the spec: what named it (`port `m``), and the
/// position of that table in the spec.
#[derive(Clone, Debug)]
struct Located {
    dof: DofRef,
    what: String,
    line: usize,
    col: usize,
}

impl ControllerSpec {
    /// Instruments `plant` (in place: no copy of a large plant) and returns
    /// it with the controller. A DOF of the spec the plant does not have
    /// is an error at the spec's line, naming the node's free DOFs.
    pub fn build(&self, mut plant: SecondOrderSystem) -> Result<(SecondOrderSystem, Controller)> {
        self.check_dofs(&plant)?;
        match &self.form {
            Form::Physical(net) => {
                let r = net.realize()?;
                instrument_in_place(&mut plant, &r.sensors, &r.actuators)?;
                Ok((plant, r.controller))
            }
            Form::Matrix {
                sensors,
                actuators,
                design: d,
            } => {
                instrument_in_place(&mut plant, sensors, actuators)?;
                let c = design(&plant, d)?;
                Ok((plant, c))
            }
        }
    }

    /// Every named DOF exists in `plant`; else the first missing one, at
    /// its line.
    fn check_dofs(&self, plant: &SecondOrderSystem) -> Result<()> {
        for l in &self.located {
            if l.dof.resolve(plant, &l.what).is_ok() {
                continue;
            }
            let message = match &l.dof {
                DofRef::Node { node, dir } => {
                    let free: Vec<String> = plant
                        .dofs
                        .free_directions(*node)
                        .iter()
                        .map(|d| d.to_string())
                        .collect();
                    if free.is_empty() {
                        format!(
                            "{}: node {node} has no free DOF in the model (no such node, or all its DOFs are constrained)",
                            l.what
                        )
                    } else {
                        format!(
                            "{}: node {node} has no free {dir} DOF (constrained, or its element type has none; its free DOFs: {})",
                            l.what,
                            free.join(", ")
                        )
                    }
                }
                other => format!("{}: DOF {other} is not in the model", l.what),
            };
            return Err(ControlError::Spec {
                file: self.file.clone(),
                line: l.line,
                col: l.col,
                message,
            });
        }
        Ok(())
    }
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    sets: &'a NodeSets,
    /// The DOFs [`expand`](Self::expand) resolved, for [`ControllerSpec::build`].
    located: RefCell<Vec<Located>>,
}

/// 1-based line and column (characters) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while offset > 0 && !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map(|p| before[p + 1..].chars().count())
        .unwrap_or_else(|| before.chars().count())
        + 1;
    (line, col)
}

impl Ctx<'_> {
    /// The spec's tables as written, an error at the offending key.
    fn read_keys(&self) -> Result<SpecFile> {
        toml::from_str(self.text)
            .map_err(|e| self.err(e.span().unwrap_or(0..0), e.message().trim().to_string()))
    }

    fn err(&self, span: Range<usize>, message: impl Into<String>) -> ControlError {
        let (line, col) = line_col(self.text, span.start);
        ControlError::Spec {
            file: self.file.into(),
            line,
            col,
            message: message.into(),
        }
    }

    fn dir(&self, span: &Range<usize>, s: &str) -> Result<Direction> {
        Direction::parse(s).ok_or_else(|| {
            self.err(
                span.clone(),
                format!("unknown direction `{s}` (expected ux, uy, uz, rx, ry, rz)"),
            )
        })
    }

    /// Expands one location to `(suffix, DofRef)` pairs.
    #[allow(clippy::too_many_arguments)]
    fn expand(
        &self,
        span: &Range<usize>,
        what: &str,
        node: Option<NodeId>,
        node_set: &Option<String>,
        dof: &Option<String>,
        dir: &Option<String>,
        dirs: &Option<Vec<String>>,
    ) -> Result<Vec<(String, DofRef)>> {
        let given = node.is_some() as u8 + node_set.is_some() as u8 + dof.is_some() as u8;
        if given != 1 {
            return Err(self.err(
                span.clone(),
                format!("{what}: give exactly one of `node`, `node_set`, `dof`"),
            ));
        }
        if let Some(l) = dof {
            if dir.is_some() || dirs.is_some() {
                return Err(self.err(span.clone(), format!("{what}: `dof` takes no `dir`")));
            }
            let out = vec![(l.clone(), DofRef::label(l.clone()))];
            self.record(span, what, &out);
            return Ok(out);
        }
        let dir_list: Vec<Direction> = match (dir, dirs) {
            (Some(d), None) => vec![self.dir(span, d)?],
            (None, Some(ds)) if !ds.is_empty() => ds
                .iter()
                .map(|d| self.dir(span, d))
                .collect::<Result<_>>()?,
            _ => {
                return Err(self.err(
                    span.clone(),
                    format!("{what}: give `dir` or a non-empty `dirs`"),
                ))
            }
        };
        let nodes: Vec<NodeId> = match (node, node_set) {
            (Some(n), _) => vec![n],
            (_, Some(s)) => self.sets.get(s).cloned().ok_or_else(|| {
                let known: Vec<&str> = self.sets.keys().map(String::as_str).collect();
                self.err(
                    span.clone(),
                    format!(
                        "{what}: node set `{s}` is not defined by the model (known: {})",
                        known.join(", ")
                    ),
                )
            })?,
            _ => unreachable!(),
        };
        let mut out = Vec::new();
        for &n in &nodes {
            for &d in &dir_list {
                out.push((format!("node {n} {d}"), DofRef::node(n, d)));
            }
        }
        self.record(span, what, &out);
        Ok(out)
    }

    /// Keeps the DOFs `what` (the table at `span`) names, for the check
    /// against the plant in [`ControllerSpec::build`].
    fn record(&self, span: &Range<usize>, what: &str, dofs: &[(String, DofRef)]) {
        let (line, col) = line_col(self.text, span.start);
        self.located
            .borrow_mut()
            .extend(dofs.iter().map(|(_, dof)| Located {
                dof: dof.clone(),
                what: what.to_string(),
                line,
                col,
            }));
    }

    /// The `minus` DOF of a relative location whose own DOFs are `of`.
    /// A `minus` naming the location's own DOF made the coordinate
    /// `x − x`, identically zero: a controller on it did nothing, and
    /// certified.
    fn minus(
        &self,
        span: &Range<usize>,
        what: &str,
        m: &Option<LocSpec>,
        of: &[(String, DofRef)],
    ) -> Result<Option<DofRef>> {
        let Some(m) = m else { return Ok(None) };
        let v = self.expand(
            span,
            &format!("{what}.minus"),
            m.node,
            &m.node_set,
            &m.dof,
            &m.dir,
            &m.dirs,
        )?;
        if v.len() != 1 {
            return Err(self.err(
                span.clone(),
                format!("{what}.minus must name exactly one DOF"),
            ));
        }
        let (label, dof) = v.into_iter().next().expect("one");
        if of.iter().any(|(_, d)| *d == dof) {
            return Err(self.err(
                span.clone(),
                format!(
                    "{what}: `minus` names {label}, the location's own DOF, so its relative coordinate is identically zero"
                ),
            ));
        }
        Ok(Some(dof))
    }

    fn matrix(&self, span: &Range<usize>, name: &str, rows: &[Vec<f64>]) -> Result<Mat<f64>> {
        let r = rows.len();
        let c = rows.first().map_or(0, Vec::len);
        if rows.iter().any(|row| row.len() != c) {
            return Err(self.err(span.clone(), format!("{name}: rows of different lengths")));
        }
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(self.err(span.clone(), format!("{name}: non-finite entry")));
        }
        Ok(Mat::from_fn(r, c, |i, j| rows[i][j]))
    }
}

fn terms(a: DofRef, minus: &Option<DofRef>) -> Vec<(DofRef, f64)> {
    let mut t = vec![(a, 1.0)];
    if let Some(b) = minus {
        t.push((b.clone(), -1.0));
    }
    t
}

/// Reads a controller spec file (see the module docs).
pub fn load_controller_file(path: &Path, sets: &NodeSets) -> Result<ControllerSpec> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ControlError::Io {
        file: file.clone(),
        source,
    })?;
    parse_controller(&text, &file, sets)
}

/// Checks controller spec `text` against the spec's keys and value types
/// only, as [`parse_controller`] reads them (no model needed: node sets
/// are not resolved).
pub fn check_keys(text: &str, origin: &str) -> Result<()> {
    let sets = NodeSets::default();
    let ctx = Ctx {
        file: origin,
        text,
        sets: &sets,
        located: RefCell::default(),
    };
    ctx.read_keys().map(|_| ())
}

/// Parses a controller spec; `origin` prefixes every error.
pub fn parse_controller(text: &str, origin: &str, sets: &NodeSets) -> Result<ControllerSpec> {
    let ctx = Ctx {
        file: origin,
        text,
        sets,
        located: RefCell::default(),
    };
    let spec = ctx.read_keys()?;
    let physical = !spec.port.is_empty()
        || !spec.mass.is_empty()
        || !spec.spring.is_empty()
        || !spec.dashpot.is_empty()
        || !spec.inerter.is_empty()
        || !spec.absorber.is_empty();
    let form = match (&spec.matrix, physical) {
        (Some(m), true) => Err(ctx.err(
            m.span(),
            "a controller spec is either physical ([[port]], [[mass]], …) or [matrix], not both",
        )),
        (None, false) => Err(ctx.err(
            0..0,
            "empty controller spec: give [[port]]/[[mass]]/[[spring]]… or [matrix]",
        )),
        (Some(m), false) => matrix_form(&ctx, m),
        (None, true) => physical_form(&ctx, &spec),
    }?;
    Ok(ControllerSpec {
        form,
        file: origin.to_string(),
        located: ctx.located.into_inner(),
    })
}

fn physical_form(ctx: &Ctx<'_>, spec: &SpecFile) -> Result<Form> {
    let mut net = Network::default();
    // port name -> names of its expansions
    let mut groups: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for p in &spec.port {
        let span = p.span();
        let p = p.get_ref();
        let what = format!("port `{}`", p.name);
        let locs = ctx.expand(&span, &what, p.node, &p.node_set, &p.dof, &p.dir, &p.dirs)?;
        let minus = ctx.minus(&span, &what, &p.minus, &locs)?;
        if minus.is_some() && locs.len() != 1 {
            return Err(ctx.err(
                span,
                format!("{what}: a relative port (minus) must name one DOF"),
            ));
        }
        if groups.contains_key(&p.name) || p.name == GROUND {
            return Err(ctx.err(span, format!("{what}: name used twice")));
        }
        let names: Vec<String> = if locs.len() == 1 {
            vec![p.name.clone()]
        } else {
            locs.iter()
                .map(|(s, _)| format!("{}[{s}]", p.name))
                .collect()
        };
        for (name, (_, dof)) in names.iter().zip(locs) {
            net.ports.push(Port {
                name: name.clone(),
                terms: terms(dof, &minus),
            });
        }
        groups.insert(p.name.clone(), names);
    }
    let single = |span: &Range<usize>, name: &str, what: &str| -> Result<()> {
        match groups.get(name) {
            Some(g) if g.len() > 1 => Err(ctx.err(
                span.clone(),
                format!(
                    "{what}: port `{name}` expands to {} DOFs; use an [[absorber]] or name one DOF",
                    g.len()
                ),
            )),
            _ => Ok(()),
        }
    };
    for m in &spec.mass {
        let span = m.span();
        let m = m.get_ref();
        // a name used twice was "DOF label `mc` is used twice", with no
        // line, when the loop was closed
        let clash = if m.name == GROUND {
            Some("virtual ground".to_string())
        } else if groups.contains_key(&m.name) {
            Some("a [[port]]".to_string())
        } else if net.masses.iter().any(|o| o.name == m.name) {
            Some("an earlier [[mass]]".to_string())
        } else {
            None
        };
        if let Some(what) = clash {
            return Err(ctx.err(
                span,
                format!(
                    "mass `{}`: the name is already {what}; every port and mass needs its own name",
                    m.name
                ),
            ));
        }
        if !(m.mass.is_finite() && m.mass > 0.0) {
            return Err(ctx.err(
                span,
                format!("mass `{}`: mass = {} must be positive", m.name, m.mass),
            ));
        }
        if let Some(r) = &m.relative_to {
            single(&span, r, &format!("mass `{}`", m.name))?;
            if !groups.contains_key(r) {
                return Err(ctx.err(
                    span,
                    format!("mass `{}`: relative_to `{r}` is not a port", m.name),
                ));
            }
        }
        net.masses.push(VirtualMass {
            name: m.name.clone(),
            mass: m.mass,
            relative_to: m.relative_to.clone(),
        });
    }
    let known = |name: &str| {
        name == GROUND || groups.contains_key(name) || net.masses.iter().any(|m| m.name == name)
    };
    let mut elements = Vec::new();
    for (table, kind, key, list) in [
        ("spring", ElementKind::Spring, "k", &spec.spring),
        ("dashpot", ElementKind::Dashpot, "c", &spec.dashpot),
        ("inerter", ElementKind::Inerter, "b", &spec.inerter),
    ] {
        for e in list {
            let span = e.span();
            let e = e.get_ref();
            if e.between.len() != 2 {
                return Err(ctx.err(
                    span,
                    format!(
                        "[[{table}]]: between = {:?} names {} point(s); an element joins exactly two",
                        e.between,
                        e.between.len()
                    ),
                ));
            }
            let what = format!("[[{table}]] {} – {}", e.between[0], e.between[1]);
            let value = match (kind, e.k, e.c, e.b) {
                (ElementKind::Spring, Some(v), None, None)
                | (ElementKind::Dashpot, None, Some(v), None)
                | (ElementKind::Inerter, None, None, Some(v)) => v,
                _ => return Err(ctx.err(span, format!("{what}: give exactly the key `{key}`"))),
            };
            if !(value.is_finite() && value >= 0.0) {
                return Err(ctx.err(span, format!("{what}: {key} = {value} must be non-negative (a negative element is not passive)")));
            }
            for p in &e.between {
                if !known(p) {
                    return Err(ctx.err(
                        span.clone(),
                        format!(
                            "{what}: unknown point `{p}` (expected a port, a mass or `ground`)"
                        ),
                    ));
                }
            }
            if e.between[0] == e.between[1] {
                return Err(ctx.err(span, format!("{what}: both ends are the same point")));
            }
            // a multi-DOF port to ground expands to one element per DOF
            let (a, b) = (&e.between[0], &e.between[1]);
            let multi = |x: &str| groups.get(x).filter(|g| g.len() > 1);
            match (multi(a), multi(b)) {
                (Some(g), None) if b == GROUND => {
                    for p in g {
                        elements.push(Element::new(kind, p, GROUND, value));
                    }
                }
                (None, Some(g)) if a == GROUND => {
                    for p in g {
                        elements.push(Element::new(kind, p, GROUND, value));
                    }
                }
                _ => {
                    single(&span, a, &what)?;
                    single(&span, b, &what)?;
                    elements.push(Element::new(kind, a, b, value));
                }
            }
        }
    }
    for a in &spec.absorber {
        let span = a.span();
        let a = a.get_ref();
        let what = format!("[[absorber]] at `{}`", a.at);
        let ports = groups
            .get(&a.at)
            .ok_or_else(|| ctx.err(span.clone(), format!("{what}: `{}` is not a port", a.at)))?
            .clone();
        for (v, key) in [(a.mass, "mass"), (a.stiffness, "stiffness")] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ctx.err(
                    span.clone(),
                    format!("{what}: {key} = {v} must be positive"),
                ));
            }
        }
        if !(a.damping.is_finite() && a.damping >= 0.0) {
            return Err(ctx.err(
                span.clone(),
                format!("{what}: damping must be non-negative"),
            ));
        }
        if a.damping_to != GROUND && a.damping_to != "port" {
            return Err(ctx.err(
                span.clone(),
                format!(
                    "{what}: damping_to = `{}` (expected \"ground\" or \"port\")",
                    a.damping_to
                ),
            ));
        }
        for p in ports {
            // a second absorber on a port (two tuned masses) gets its own
            // name: two masses of one name failed the loop's closing
            let mut mc = format!("{p}.absorber");
            let mut k = 1;
            while net.masses.iter().any(|m| m.name == mc) || groups.contains_key(&mc) {
                k += 1;
                mc = format!("{p}.absorber{k}");
            }
            net.masses.push(VirtualMass {
                name: mc.clone(),
                mass: a.mass,
                relative_to: None,
            });
            elements.push(Element::new(ElementKind::Spring, &p, &mc, a.stiffness));
            if a.damping > 0.0 {
                let to = if a.damping_to == GROUND {
                    GROUND.to_string()
                } else {
                    p.clone()
                };
                elements.push(Element::new(ElementKind::Dashpot, &mc, to, a.damping));
            }
        }
    }
    net.elements = elements;
    Ok(Form::Physical(net))
}

fn matrix_form(ctx: &Ctx<'_>, m: &Spanned<MatrixSpec>) -> Result<Form> {
    let span = m.span();
    let m = m.get_ref();
    let mut sensors = Vec::new();
    for s in &m.sensor {
        let sp = s.span();
        let s = s.get_ref();
        let what = format!("sensor `{}`", s.name);
        let locs = ctx.expand(&sp, &what, s.node, &s.node_set, &s.dof, &s.dir, &None)?;
        if locs.len() != 1 {
            return Err(ctx.err(
                sp,
                format!(
                    "{what}: a matrix-form sensor must name exactly one DOF (its node set has {})",
                    locs.len()
                ),
            ));
        }
        let minus = ctx.minus(&sp, &what, &s.minus, &locs)?;
        let quantity = match s.quantity.as_deref() {
            Some("displacement") => Quantity::Displacement,
            Some("velocity") => Quantity::Velocity,
            Some("acceleration") => Quantity::Acceleration,
            Some(other) => {
                return Err(ctx.err(sp, format!("{what}: quantity = {other:?} (expected \"displacement\", \"velocity\" or \"acceleration\")")))
            }
            None => {
                return Err(ctx.err(sp, format!("{what}: give `quantity` (\"displacement\", \"velocity\" or \"acceleration\")")))
            }
        };
        sensors.push(Sensor {
            label: s.name.clone(),
            quantity,
            terms: terms(locs.into_iter().next().expect("one").1, &minus),
        });
    }
    let mut actuators = Vec::new();
    for a in &m.actuator {
        let sp = a.span();
        let a = a.get_ref();
        let what = format!("actuator `{}`", a.name);
        if a.quantity.is_some() {
            return Err(ctx.err(sp, format!("{what}: an actuator takes no `quantity`")));
        }
        let locs = ctx.expand(&sp, &what, a.node, &a.node_set, &a.dof, &a.dir, &None)?;
        if locs.len() != 1 {
            return Err(ctx.err(
                sp,
                format!("{what}: a matrix-form actuator must name exactly one DOF"),
            ));
        }
        let minus = ctx.minus(&sp, &what, &a.minus, &locs)?;
        actuators.push(Actuator {
            label: a.name.clone(),
            terms: terms(locs.into_iter().next().expect("one").1, &minus),
        });
    }
    let block = |name: &str, v: &Option<Vec<Vec<f64>>>| -> Result<Option<Mat<f64>>> {
        v.as_ref()
            .map(|rows| ctx.matrix(&span, name, rows))
            .transpose()
    };
    let mc = block("Mc", &m.Mc)?;
    let nc = mc.as_ref().map_or(0, |a| a.nrows());
    let mut d = MatrixDesign::new(nc);
    for (name, v, slot) in [
        ("Mc", mc, 0usize),
        ("Dc", block("Dc", &m.Dc)?, 1),
        ("Kc", block("Kc", &m.Kc)?, 2),
    ] {
        let Some(v) = v else { continue };
        if v.nrows() != nc || v.ncols() != nc {
            return Err(ctx.err(
                span.clone(),
                format!(
                    "{name} is {}x{}, expected {nc}x{nc} (the size of Mc)",
                    v.nrows(),
                    v.ncols()
                ),
            ));
        }
        match slot {
            0 => d.Mc = v,
            1 => d.Dc = v,
            _ => d.Kc = v,
        }
    }
    let part = |p: &Option<Spanned<PartSpec>>, kind: &str| -> Result<Part> {
        let Some(p) = p else {
            return Ok(Part::default());
        };
        let sp = p.span();
        let p = p.get_ref();
        let coupling = match (&p.Hc, &p.Bbar) {
            (Some(h), None) => Coupling::Output(ctx.matrix(&sp, &format!("{kind}.Hc"), h)?),
            (None, Some(b)) => Coupling::Bbar(ctx.matrix(&sp, &format!("{kind}.Bbar"), b)?),
            (None, None) => Coupling::None,
            (Some(_), Some(_)) => {
                return Err(ctx.err(
                    sp,
                    format!("[matrix.{kind}]: give `Hc` or `Bbar`, not both"),
                ))
            }
        };
        let direct = p
            .direct
            .as_ref()
            .map(|s| ctx.matrix(&sp, &format!("{kind}.direct"), s))
            .transpose()?;
        Ok(Part { coupling, direct })
    };
    d.displacement = part(&m.displacement, "displacement")?;
    d.velocity = part(&m.velocity, "velocity")?;
    d.acceleration = part(&m.acceleration, "acceleration")?;
    Ok(Form::Matrix {
        sensors,
        actuators,
        design: d,
    })
}
