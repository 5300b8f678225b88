//! Deck → [`Mesh`].
use std::collections::{BTreeMap, HashMap, HashSet};

use dashpot_core::Direction;
use dashpot_fem::{
    BeamShape, Discrete, Element, ElementKind, MassFormulation, Material, Mesh, Node, PointMass,
    Rayleigh, Section, Support, MAX_ELEMENT_LENGTH, MAX_MODULUS,
};

use super::parse::{cards, Card, DataLine};
use super::sections::{shape_properties, DEFAULT_N1};
use crate::error::{IoError, Warning};

/// Keywords that describe the analysis, not the model (steps, procedures,
/// output requests): skipped, and named in one log line. Every deck
/// `generate` writes has five of them; a warning for each made reading
/// one back look like something was wrong.
const ANALYSIS: &[&str] = &[
    "HEADING",
    "PREPRINT",
    "STEP",
    "END STEP",
    "FREQUENCY",
    "STATIC",
    "BUCKLE",
    "MODAL DYNAMIC",
    "DYNAMIC",
    "STEADY STATE DYNAMICS",
    "NODE PRINT",
    "EL PRINT",
    "NODE FILE",
    "EL FILE",
    "NODE OUTPUT",
    "ELEMENT OUTPUT",
    "OUTPUT",
    "ENERGY PRINT",
    "SECTION PRINT",
    "CONTACT PRINT",
    "CONTACT FILE",
    "RESTART",
];

/// Keywords that do not change `M`, `D`, `K` but that a user may expect to
/// act (loads, thermal data): skipped with a warning each (loads are
/// given to `simulate` and `frf` instead).
const NOT_MODELLED: &[&str] = &[
    "CLOAD",
    "DLOAD",
    "AMPLITUDE",
    "EXPANSION",
    "CONDUCTIVITY",
    "SPECIFIC HEAT",
    "PHYSICAL CONSTANTS",
];

/// The keyword parameters the reader understands, per supported keyword.
/// Any other parameter is an error: an unread parameter (`DEPENDENCIES=`,
/// `OFFSET=`, a misspelt `ALHPA=` …) would silently change the model,
/// like an unsupported keyword. Some listed ones are still refused with a
/// specific reason (`*SPRING, NONLINEAR`, `*DAMPING, STRUCTURAL` …).
const PARAMETERS: &[(&str, &[&str])] = &[
    ("NODE", &["NSET", "SYSTEM"]),
    ("ELEMENT", &["TYPE", "ELSET"]),
    ("NSET", &["NSET", "GENERATE"]),
    ("ELSET", &["ELSET", "GENERATE"]),
    ("MATERIAL", &["NAME"]),
    ("ELASTIC", &["TYPE"]),
    ("DENSITY", &[]),
    ("DAMPING", &["ALPHA", "BETA", "STRUCTURAL", "COMPOSITE"]),
    ("SOLID SECTION", &["ELSET", "MATERIAL"]),
    ("BEAM SECTION", &["ELSET", "MATERIAL", "SECTION", "LUMPED"]),
    (
        "BEAM GENERAL SECTION",
        &["ELSET", "SECTION", "MATERIAL", "DENSITY", "LUMPED"],
    ),
    ("SPRING", &["ELSET", "NONLINEAR", "ORIENTATION"]),
    ("DASHPOT", &["ELSET", "NONLINEAR", "ORIENTATION"]),
    ("MASS", &["ELSET", "ALPHA"]),
    ("ROTARY INERTIA", &["ELSET", "ORIENTATION"]),
    ("NONSTRUCTURAL MASS", &["ELSET", "UNITS"]),
    ("BOUNDARY", &["TYPE"]),
];

/// The element types dashpot reads.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum EType {
    T3d2,
    B31,
    Mass,
    RotaryI,
    Spring1,
    Spring2,
    SpringA,
    Dashpot1,
    Dashpot2,
    DashpotA,
}

impl EType {
    fn parse(s: &str) -> Option<EType> {
        Some(match s.to_ascii_uppercase().as_str() {
            "T3D2" => EType::T3d2,
            "B31" => EType::B31,
            "MASS" => EType::Mass,
            "ROTARYI" => EType::RotaryI,
            "SPRING1" => EType::Spring1,
            "SPRING2" => EType::Spring2,
            "SPRINGA" => EType::SpringA,
            "DASHPOT1" => EType::Dashpot1,
            "DASHPOT2" => EType::Dashpot2,
            "DASHPOTA" => EType::DashpotA,
            _ => return None,
        })
    }
    fn nodes(self) -> usize {
        match self {
            EType::Mass | EType::RotaryI | EType::Spring1 | EType::Dashpot1 => 1,
            _ => 2,
        }
    }
}

/// An element as read, before sections and properties are attached.
#[derive(Clone, Debug)]
struct RawElement {
    id: u64,
    etype: EType,
    nodes: Vec<u64>,
    line: usize,
    /// Index into `Mesh::sections`, once a section card names it.
    section: Option<usize>,
}

/// Per-material Rayleigh data from `*DAMPING`.
#[derive(Clone, Debug, Default)]
struct MatExtra {
    alpha: f64,
    beta: f64,
    damping_line: Option<usize>,
    /// Lines of the material's `*ELASTIC` and `*DENSITY` cards: a second
    /// one would silently replace the first.
    elastic_line: Option<usize>,
    density_line: Option<usize>,
    /// Made from a general section's `E, G` line: inherits the model's
    /// Rayleigh pair.
    implicit: bool,
}

struct Reader<'a> {
    file: &'a str,
    warnings: Vec<Warning>,
    nodes: Vec<Node>,
    node_index: HashMap<u64, usize>,
    node_line: HashMap<u64, usize>,
    elements: Vec<RawElement>,
    element_index: HashMap<u64, usize>,
    /// Every node / element number the deck defines, anywhere (sets may
    /// name items defined further down): found before the first pass, so
    /// a set member can be checked where it is written.
    deck_nodes: HashSet<u64>,
    deck_elements: HashSet<u64>,
    /// Set names as written, keyed by upper case; members as user ids.
    nsets: BTreeMap<String, (String, Vec<u64>, usize)>,
    elsets: BTreeMap<String, (String, Vec<u64>, usize)>,
    materials: Vec<Material>,
    material_extra: Vec<MatExtra>,
    material_line: Vec<usize>,
    material_index: HashMap<String, usize>,
    sections: Vec<Section>,
    supports: BTreeMap<usize, Vec<Direction>>,
    lumped: Option<(bool, usize)>,
    /// Spring/dashpot definitions per element id: (dof a, dof b, value).
    springs: HashMap<u64, (Option<usize>, f64)>,
    dashpots: HashMap<u64, (Option<usize>, f64)>,
    masses: HashMap<u64, f64>,
    rotary: HashMap<u64, [f64; 3]>,
    nsm: HashMap<u64, f64>,
    mass_alpha: Option<(f64, usize)>,
}

impl<'a> Reader<'a> {
    fn err(&self, line: usize, message: impl Into<String>) -> IoError {
        IoError::Parse {
            file: self.file.to_string(),
            line,
            message: message.into(),
        }
    }

    fn unsupported(&self, card: &Card, reason: impl Into<String>) -> IoError {
        IoError::Unsupported {
            file: self.file.to_string(),
            line: card.line,
            keyword: card.keyword.clone(),
            reason: reason.into(),
        }
    }

    /// Refuses a parameter of `card` that the reader does not understand
    /// (see [`PARAMETERS`]).
    fn check_params(&self, card: &Card) -> Result<(), IoError> {
        let Some((_, allowed)) = PARAMETERS.iter().find(|(k, _)| *k == card.keyword) else {
            return Ok(());
        };
        for (k, v) in &card.params {
            if !allowed.contains(&k.as_str()) {
                let written = if v.is_empty() {
                    k.clone()
                } else {
                    format!("{k}={v}")
                };
                let known = if allowed.is_empty() {
                    "none".to_string()
                } else {
                    allowed.join(", ")
                };
                return Err(self.unsupported(
                    card,
                    format!("unknown or unsupported parameter {written} (dashpot reads: {known})"),
                ));
            }
        }
        Ok(())
    }

    fn warn(&mut self, line: usize, message: impl Into<String>) {
        self.warnings.push(Warning {
            file: self.file.to_string(),
            line,
            message: message.into(),
        });
    }

    fn float(&self, d: &DataLine, k: usize, what: &str) -> Result<f64, IoError> {
        let s = d
            .fields
            .get(k)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| self.err(d.line, format!("missing {what} (field {})", k + 1)))?;
        parse_float(s).ok_or_else(|| self.err(d.line, format!("malformed number '{s}' for {what}")))
    }

    /// Field `k` as a real that must be positive and finite (an area, a
    /// modulus …): an error at the data line otherwise.
    fn positive(&self, d: &DataLine, k: usize, what: &str) -> Result<f64, IoError> {
        let v = self.float(d, k, what)?;
        if v > 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(d.line, format!("{what} = {v} must be positive")))
        }
    }

    /// Field `k` as an elastic modulus: positive and at most
    /// [`MAX_MODULUS`].
    fn modulus(&self, d: &DataLine, k: usize, what: &str) -> Result<f64, IoError> {
        let v = self.positive(d, k, what)?;
        self.at_most_max_modulus(d, v, what)
    }

    /// `v` (a modulus read from `d`) if it is at most [`MAX_MODULUS`].
    fn at_most_max_modulus(&self, d: &DataLine, v: f64, what: &str) -> Result<f64, IoError> {
        if v > MAX_MODULUS {
            return Err(self.err(
                d.line,
                format!("{what} = {v:e} exceeds {MAX_MODULUS:e} Pa (no material is that stiff; K would overflow)"),
            ));
        }
        Ok(v)
    }

    /// Field `k` as a real that must be non-negative and finite (a mass,
    /// a stiffness …).
    fn non_negative(&self, d: &DataLine, k: usize, what: &str) -> Result<f64, IoError> {
        let v = self.float(d, k, what)?;
        if v >= 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(d.line, format!("{what} = {v} must be non-negative")))
        }
    }

    fn float_or(&self, d: &DataLine, k: usize, what: &str, default: f64) -> Result<f64, IoError> {
        match d.fields.get(k).filter(|s| !s.is_empty()) {
            None => Ok(default),
            Some(_) => self.float(d, k, what),
        }
    }

    fn int(&self, d: &DataLine, k: usize, what: &str) -> Result<u64, IoError> {
        let s = d
            .fields
            .get(k)
            .filter(|s| !s.is_empty())
            .ok_or_else(|| self.err(d.line, format!("missing {what} (field {})", k + 1)))?;
        s.parse::<u64>()
            .ok()
            .or_else(|| {
                // 12.0 or 1.2e1 written for an integer
                parse_float(s)
                    .filter(|f| f.fract() == 0.0 && *f >= 0.0 && *f < 1e15)
                    .map(|f| f as u64)
            })
            .ok_or_else(|| self.err(d.line, format!("malformed integer '{s}' for {what}")))
    }

    fn required<'c>(&self, card: &'c Card, key: &str) -> Result<&'c str, IoError> {
        card.param(key)
            .filter(|v| !v.is_empty())
            .ok_or_else(|| self.err(card.line, format!("*{} needs {key}=", card.keyword)))
    }

    fn first_data<'c>(&self, card: &'c Card, what: &str) -> Result<&'c DataLine, IoError> {
        card.data.first().ok_or_else(|| {
            self.err(
                card.line,
                format!("*{}: missing data line ({what})", card.keyword),
            )
        })
    }

    /// The element ids of element set `name` (undefined set = error).
    fn elset(&self, card: &Card, name: &str) -> Result<Vec<u64>, IoError> {
        self.elsets
            .get(&name.to_ascii_uppercase())
            .map(|(_, v, _)| v.clone())
            .ok_or_else(|| {
                self.err(
                    card.line,
                    format!("*{}: undefined element set '{name}'", card.keyword),
                )
            })
    }

    fn element(&self, line: usize, id: u64, what: &str) -> Result<usize, IoError> {
        self.element_index
            .get(&id)
            .copied()
            .ok_or_else(|| self.err(line, format!("{what}: undefined element {id}")))
    }

    // ---- cards ---------------------------------------------------------

    fn node_card(&mut self, card: &Card) -> Result<(), IoError> {
        if card
            .param("SYSTEM")
            .is_some_and(|s| !s.eq_ignore_ascii_case("R"))
        {
            return Err(self.unsupported(card, "only rectangular coordinates (SYSTEM=R)"));
        }
        let mut ids = Vec::new();
        for d in &card.data {
            let id = self.int(d, 0, "node number")?;
            if id == 0 {
                return Err(self.err(
                    d.line,
                    "node number 0: node numbers start at 1 (CalculiX takes node 0 for undefined)",
                ));
            }
            let mut x = [0.0; 3];
            for (c, xc) in x.iter_mut().enumerate() {
                *xc = self.float_or(d, 1 + c, "coordinate", 0.0)?;
            }
            if let Some(&prev) = self.node_line.get(&id) {
                return Err(self.err(
                    d.line,
                    format!("node {id} is defined twice (first on line {prev})"),
                ));
            }
            self.node_line.insert(id, d.line);
            self.node_index.insert(id, self.nodes.len());
            self.nodes.push(Node { id, x });
            ids.push(id);
        }
        if let Some(name) = card.param("NSET") {
            self.add_set(true, name, ids, card.line);
        }
        Ok(())
    }

    fn add_set(&mut self, nodes: bool, name: &str, ids: Vec<u64>, line: usize) {
        let map = if nodes {
            &mut self.nsets
        } else {
            &mut self.elsets
        };
        let e = map
            .entry(name.to_ascii_uppercase())
            .or_insert_with(|| (name.to_string(), Vec::new(), line));
        let mut seen: HashSet<u64> = e.1.iter().copied().collect();
        for id in ids {
            if seen.insert(id) {
                e.1.push(id);
            }
        }
    }

    fn element_card(&mut self, card: &Card) -> Result<(), IoError> {
        let tname = self.required(card, "TYPE")?;
        let etype = EType::parse(tname).ok_or_else(|| {
            self.unsupported(
                card,
                format!("unknown element type TYPE={tname} (supported: T3D2, B31, MASS, ROTARYI, SPRING1, SPRING2, SPRINGA, DASHPOT1, DASHPOT2, DASHPOTA)"),
            )
        })?;
        let mut ids = Vec::new();
        for d in &card.data {
            let id = self.int(d, 0, "element number")?;
            if id == 0 {
                return Err(self.err(
                    d.line,
                    "element number 0: element numbers start at 1 (CalculiX 2.20 crashes on element 0)",
                ));
            }
            let nn = etype.nodes();
            if d.fields.len() != 1 + nn {
                return Err(self.err(
                    d.line,
                    format!(
                        "element {id} of type {tname} needs {nn} node(s), found {}",
                        d.fields.len().saturating_sub(1)
                    ),
                ));
            }
            let mut nodes = Vec::with_capacity(nn);
            for k in 0..nn {
                nodes.push(self.int(d, 1 + k, "node number")?);
            }
            if let Some(&prev) = self.element_index.get(&id) {
                return Err(self.err(
                    d.line,
                    format!(
                        "element {id} is defined twice (first on line {})",
                        self.elements[prev].line
                    ),
                ));
            }
            self.element_index.insert(id, self.elements.len());
            self.elements.push(RawElement {
                id,
                etype,
                nodes,
                line: d.line,
                section: None,
            });
            ids.push(id);
        }
        if let Some(name) = card.param("ELSET") {
            self.add_set(false, name, ids, card.line);
        }
        Ok(())
    }

    fn set_card(&mut self, card: &Card, nodes: bool) -> Result<(), IoError> {
        let key = if nodes { "NSET" } else { "ELSET" };
        let name = self.required(card, key)?.to_string();
        let generate = card.param("GENERATE").is_some();
        let mut ids = Vec::new();
        for d in &card.data {
            if generate {
                let a = self.int(d, 0, "first")?;
                let b = self.int(d, 1, "last")?;
                let s = if d.fields.len() > 2 {
                    self.int(d, 2, "increment")?
                } else {
                    1
                };
                if s == 0 || b < a {
                    return Err(self.err(d.line, format!("bad GENERATE range {a}, {b}, {s}")));
                }
                // every member must be defined, so the walk stops at the
                // first undefined one: at most (defined items + 1) steps,
                // whatever the range
                let mut id = a;
                loop {
                    self.defined_member(d, &name, nodes, id)?;
                    ids.push(id);
                    match id.checked_add(s) {
                        Some(next) if next <= b => id = next,
                        _ => break,
                    }
                }
            } else {
                for (k, f) in d.fields.iter().enumerate() {
                    if f.is_empty() {
                        continue;
                    }
                    if f.chars().next().is_some_and(|c| c.is_ascii_digit()) {
                        let id = self.int(d, k, "member")?;
                        self.defined_member(d, &name, nodes, id)?;
                        ids.push(id);
                    } else {
                        let map = if nodes { &self.nsets } else { &self.elsets };
                        let members = map
                            .get(&f.to_ascii_uppercase())
                            .map(|(_, v, _)| v.clone())
                            .ok_or_else(|| {
                                self.err(d.line, format!("undefined set '{f}' in *{key}"))
                            })?;
                        ids.extend(members);
                    }
                }
            }
        }
        self.add_set(nodes, &name, ids, card.line);
        Ok(())
    }

    /// Set member `id` (written on `d`) must be a node / element the deck
    /// defines.
    fn defined_member(&self, d: &DataLine, set: &str, nodes: bool, id: u64) -> Result<(), IoError> {
        let (defined, key, what) = if nodes {
            (&self.deck_nodes, "NSET", "node")
        } else {
            (&self.deck_elements, "ELSET", "element")
        };
        if defined.contains(&id) {
            Ok(())
        } else {
            Err(self.err(
                d.line,
                format!(
                    "*{key} {key}={set}: undefined {what} {id} (the deck defines {} {what}s)",
                    defined.len()
                ),
            ))
        }
    }

    fn material_card(&mut self, card: &Card) -> Result<usize, IoError> {
        let name = self.required(card, "NAME")?.to_string();
        let key = name.to_ascii_uppercase();
        if self.material_index.contains_key(&key) {
            return Err(self.err(card.line, format!("material '{name}' is defined twice")));
        }
        self.material_index.insert(key, self.materials.len());
        self.materials.push(Material {
            name,
            youngs_modulus: f64::NAN,
            poisson_ratio: 0.0,
            density: 0.0,
        });
        self.material_extra.push(MatExtra::default());
        self.material_line.push(card.line);
        Ok(self.materials.len() - 1)
    }

    fn material_of(&self, card: &Card) -> Result<usize, IoError> {
        let name = self.required(card, "MATERIAL")?;
        self.material_index
            .get(&name.to_ascii_uppercase())
            .copied()
            .ok_or_else(|| {
                self.err(
                    card.line,
                    format!("*{}: undefined material '{name}'", card.keyword),
                )
            })
    }

    /// Attaches section `s` to every element of the card's ELSET, which must
    /// all be of type `want`.
    fn attach_section(&mut self, card: &Card, s: usize, want: EType) -> Result<(), IoError> {
        let name = self.required(card, "ELSET")?.to_string();
        for id in self.elset(card, &name)? {
            let k = self.element(card.line, id, &format!("*{} ELSET={name}", card.keyword))?;
            let e = &self.elements[k];
            if e.etype != want {
                return Err(self.err(
                    card.line,
                    format!(
                        "*{} ELSET={name}: element {id} is {:?}, the section applies to {:?} only",
                        card.keyword, e.etype, want
                    ),
                ));
            }
            if e.section.is_some() {
                return Err(self.err(card.line, format!("element {id} is given a second section")));
            }
            self.elements[k].section = Some(s);
        }
        Ok(())
    }

    fn solid_section(&mut self, card: &Card) -> Result<(), IoError> {
        let material = self.material_of(card)?;
        let d = self.first_data(card, "cross-section area")?;
        let area = self.positive(d, 0, "cross-section area")?;
        self.sections.push(Section::Truss {
            material,
            area,
            mass_per_length: 0.0,
        });
        let s = self.sections.len() - 1;
        self.attach_section(card, s, EType::T3d2)
    }

    fn lumped_param(&mut self, card: &Card) -> Result<(), IoError> {
        if let Some(v) = card.param("LUMPED") {
            let lumped = match v.to_ascii_uppercase().as_str() {
                "YES" | "" => true,
                "NO" => false,
                _ => return Err(self.err(card.line, format!("LUMPED={v}: expected YES or NO"))),
            };
            match self.lumped {
                Some((l, line)) if l != lumped => {
                    return Err(self.unsupported(
                        card,
                        format!("LUMPED={v} differs from line {line}; dashpot uses one mass formulation per model"),
                    ))
                }
                _ => self.lumped = Some((lumped, card.line)),
            }
        }
        Ok(())
    }

    fn orientation(&self, card: &Card, k: usize) -> Result<[f64; 3], IoError> {
        match card.data.get(k) {
            None => Ok(DEFAULT_N1),
            Some(d) if d.fields.is_empty() => Ok(DEFAULT_N1),
            Some(d) => Ok([
                self.float_or(d, 0, "n1 x", 0.0)?,
                self.float_or(d, 1, "n1 y", 0.0)?,
                self.float_or(d, 2, "n1 z", 0.0)?,
            ]),
        }
    }

    fn shape(&self, card: &Card, kind: &str, d: &DataLine) -> Result<BeamShape, IoError> {
        Ok(match kind {
            "RECT" => BeamShape::Rect { a: self.float(d, 0, "a")?, b: self.float(d, 1, "b")? },
            "CIRC" => BeamShape::Circ { r: self.float(d, 0, "r")? },
            "PIPE" => BeamShape::Pipe { r: self.float(d, 0, "r")?, t: self.float(d, 1, "t")? },
            _ => {
                return Err(self.unsupported(
                    card,
                    format!("SECTION={kind} (supported: RECT, CIRC, PIPE, and GENERAL for *BEAM GENERAL SECTION)"),
                ))
            }
        })
    }

    fn beam_section(&mut self, card: &Card) -> Result<(), IoError> {
        self.lumped_param(card)?;
        let kind = self.required(card, "SECTION")?.to_ascii_uppercase();
        let material = self.material_of(card)?;
        let d = self.first_data(card, "section dimensions")?;
        let shape = self.shape(card, &kind, d)?;
        let (area, iy, iz, j) = shape_properties(&shape).map_err(|m| self.err(d.line, m))?;
        let orientation = self.orientation(card, 1)?;
        self.sections.push(Section::Beam {
            material,
            area,
            iy,
            iz,
            j,
            orientation,
            mass_per_length: 0.0,
            shape,
        });
        let s = self.sections.len() - 1;
        self.attach_section(card, s, EType::B31)
    }

    fn beam_general_section(&mut self, card: &Card) -> Result<(), IoError> {
        self.lumped_param(card)?;
        let kind = card
            .param("SECTION")
            .unwrap_or("GENERAL")
            .to_ascii_uppercase();
        let d = self.first_data(card, "section properties")?;
        let (shape, area, iy, iz, j) = if kind == "GENERAL" {
            let area = self.positive(d, 0, "A")?;
            let i11 = self.positive(d, 1, "I11")?;
            let i12 = self.float_or(d, 2, "I12", 0.0)?;
            let i22 = self.positive(d, 3, "I22")?;
            let j = self.positive(d, 4, "J")?;
            if i12 != 0.0 {
                return Err(self.unsupported(
                    card,
                    format!("I12 = {i12}: dashpot's frame element needs principal axes (I12 = 0)"),
                ));
            }
            (BeamShape::General, area, i11, i22, j)
        } else {
            let shape = self.shape(card, &kind, d)?;
            let (a, iy, iz, j) = shape_properties(&shape).map_err(|m| self.err(d.line, m))?;
            (shape, a, iy, iz, j)
        };
        let orientation = self.orientation(card, 1)?;
        let material = match card.param("MATERIAL") {
            Some(_) => self.material_of(card)?,
            None => {
                // Abaqus linear general section: E, G on data line 3,
                // density as the DENSITY= option
                let d3 = card.data.get(2).ok_or_else(|| {
                    self.err(
                        card.line,
                        "*BEAM GENERAL SECTION without MATERIAL= needs E, G on the third data line",
                    )
                })?;
                let e = self.modulus(d3, 0, "E")?;
                let g = self.float(d3, 1, "G")?;
                let g = self.at_most_max_modulus(d3, g, "shear modulus G")?;
                let density = match card.param("DENSITY") {
                    Some(v) => parse_float(v).ok_or_else(|| {
                        self.err(card.line, format!("malformed number '{v}' for DENSITY"))
                    })?,
                    None => 0.0,
                };
                if g.is_nan() || g <= 0.0 {
                    return Err(
                        self.err(d3.line, format!("shear modulus G = {g} must be positive"))
                    );
                }
                let poisson_ratio = e / (2.0 * g) - 1.0;
                let name = format!("{}_GENERAL", self.required(card, "ELSET")?);
                self.materials.push(Material {
                    name,
                    youngs_modulus: e,
                    poisson_ratio,
                    density,
                });
                self.material_extra.push(MatExtra {
                    implicit: true,
                    ..MatExtra::default()
                });
                self.material_line.push(d3.line);
                self.materials.len() - 1
            }
        };
        self.sections.push(Section::Beam {
            material,
            area,
            iy,
            iz,
            j,
            orientation,
            mass_per_length: 0.0,
            shape,
        });
        let s = self.sections.len() - 1;
        self.attach_section(card, s, EType::B31)
    }

    /// `*SPRING` / `*DASHPOT`: DOF line for the 1- and 2-node kinds, then
    /// the constant.
    fn discrete_card(&mut self, card: &Card, spring: bool) -> Result<(), IoError> {
        if card.param("NONLINEAR").is_some() {
            return Err(self.unsupported(card, "NONLINEAR springs and dashpots"));
        }
        if card.param("ORIENTATION").is_some() {
            return Err(self.unsupported(
                card,
                "ORIENTATION= (local directions) on springs and dashpots",
            ));
        }
        let name = self.required(card, "ELSET")?.to_string();
        let ids = self.elset(card, &name)?;
        let Some(&first) = ids.first() else {
            return Ok(());
        };
        let k0 = self.element(card.line, first, &format!("*{} ELSET={name}", card.keyword))?;
        let axial = matches!(self.elements[k0].etype, EType::SpringA | EType::DashpotA);
        let (dof, value_line) = if axial {
            (None, self.first_data(card, "constant")?)
        } else {
            let d = self.first_data(card, "degree of freedom")?;
            let dof = self.int(d, 0, "degree of freedom")? as usize;
            if let Some(second) = d.fields.get(1).filter(|s| !s.is_empty()) {
                let dof2 = self.int(d, 1, "degree of freedom")? as usize;
                if dof2 != dof {
                    return Err(self.unsupported(card, format!("DOF {dof} at one end and {second} at the other (dashpot's discrete elements act on one direction)")));
                }
            }
            if !(1..=6).contains(&dof) {
                return Err(self.err(d.line, format!("degree of freedom {dof} is not 1..6")));
            }
            let v = card
                .data
                .get(1)
                .ok_or_else(|| self.err(d.line, "missing constant line"))?;
            (Some(dof), v)
        };
        let value = self.non_negative(
            value_line,
            0,
            if spring {
                "stiffness"
            } else {
                "damping coefficient"
            },
        )?;
        for id in ids {
            let k = self.element(card.line, id, &format!("*{} ELSET={name}", card.keyword))?;
            let et = self.elements[k].etype;
            let ok = if spring {
                matches!(et, EType::Spring1 | EType::Spring2 | EType::SpringA)
            } else {
                matches!(et, EType::Dashpot1 | EType::Dashpot2 | EType::DashpotA)
            };
            if !ok || matches!(et, EType::SpringA | EType::DashpotA) != axial {
                return Err(self.err(
                    card.line,
                    format!("*{} ELSET={name}: element {id} is {et:?}", card.keyword),
                ));
            }
            let map = if spring {
                &mut self.springs
            } else {
                &mut self.dashpots
            };
            map.insert(id, (dof, value));
        }
        Ok(())
    }

    fn mass_card(&mut self, card: &Card) -> Result<(), IoError> {
        let name = self.required(card, "ELSET")?.to_string();
        let d = self.first_data(card, "mass")?;
        let m = self.non_negative(d, 0, "mass")?;
        if let Some(a) = card.param("ALPHA") {
            let a = parse_float(a)
                .ok_or_else(|| self.err(card.line, format!("malformed number '{a}' for ALPHA")))?;
            self.mass_alpha = Some((a, card.line));
        }
        for id in self.elset(card, &name)? {
            let k = self.element(card.line, id, &format!("*MASS ELSET={name}"))?;
            if self.elements[k].etype != EType::Mass {
                return Err(self.err(
                    card.line,
                    format!("*MASS ELSET={name}: element {id} is not a MASS element"),
                ));
            }
            self.masses.insert(id, m);
        }
        Ok(())
    }

    fn rotary_card(&mut self, card: &Card) -> Result<(), IoError> {
        if card.param("ORIENTATION").is_some() {
            return Err(self.unsupported(card, "ORIENTATION= (inertia in local axes)"));
        }
        let name = self.required(card, "ELSET")?.to_string();
        let d = self.first_data(card, "I11, I22, I33")?;
        let j = [
            self.non_negative(d, 0, "I11")?,
            self.non_negative(d, 1, "I22")?,
            self.non_negative(d, 2, "I33")?,
        ];
        for k in 3..6 {
            if self.float_or(d, k, "product of inertia", 0.0)? != 0.0 {
                return Err(self.unsupported(card, "products of inertia (I12, I13, I23 must be 0)"));
            }
        }
        for id in self.elset(card, &name)? {
            let k = self.element(card.line, id, &format!("*ROTARY INERTIA ELSET={name}"))?;
            if self.elements[k].etype != EType::RotaryI {
                return Err(self.err(
                    card.line,
                    format!("*ROTARY INERTIA ELSET={name}: element {id} is not a ROTARYI element"),
                ));
            }
            self.rotary.insert(id, j);
        }
        Ok(())
    }

    fn nsm_card(&mut self, card: &Card) -> Result<(), IoError> {
        let units = card.param("UNITS").unwrap_or("").to_ascii_uppercase();
        let units = norm(&units);
        if units != "MASS PER LENGTH" {
            return Err(
                self.unsupported(card, format!("UNITS={units} (only UNITS=MASS PER LENGTH)"))
            );
        }
        let name = self.required(card, "ELSET")?.to_string();
        let d = self.first_data(card, "mass per length")?;
        let mu = self.non_negative(d, 0, "mass per length")?;
        for id in self.elset(card, &name)? {
            self.element(card.line, id, &format!("*NONSTRUCTURAL MASS ELSET={name}"))?;
            *self.nsm.entry(id).or_insert(0.0) += mu;
        }
        Ok(())
    }

    fn boundary_card(&mut self, card: &Card) -> Result<(), IoError> {
        if card
            .param("TYPE")
            .is_some_and(|t| !t.eq_ignore_ascii_case("DISPLACEMENT"))
        {
            return Err(self.unsupported(card, "only displacement boundary conditions"));
        }
        for d in &card.data {
            let target = d.fields.first().cloned().unwrap_or_default();
            let nodes: Vec<u64> = if target.chars().next().is_some_and(|c| c.is_ascii_digit()) {
                vec![self.int(d, 0, "node number")?]
            } else {
                self.nsets
                    .get(&target.to_ascii_uppercase())
                    .map(|(_, v, _)| v.clone())
                    .ok_or_else(|| {
                        self.err(d.line, format!("*BOUNDARY: undefined node set '{target}'"))
                    })?
            };
            let second = d.fields.get(1).cloned().unwrap_or_default();
            let (first, last) = match second.to_ascii_uppercase().as_str() {
                "ENCASTRE" => (1, 6),
                "PINNED" => (1, 3),
                "" => return Err(self.err(d.line, "*BOUNDARY: missing first degree of freedom")),
                s if s.chars().next().is_some_and(|c| c.is_ascii_alphabetic()) => {
                    return Err(self.err(d.line, format!("*BOUNDARY type '{second}' is not supported (use DOF numbers, ENCASTRE or PINNED)")))
                }
                _ => {
                    let a = self.int(d, 1, "first degree of freedom")?;
                    let b = match d.fields.get(2).filter(|s| !s.is_empty()) {
                        Some(_) => self.int(d, 2, "last degree of freedom")?,
                        None => a,
                    };
                    (a, b)
                }
            };
            if !(1..=6).contains(&first) || !(first..=6).contains(&last) {
                return Err(self.err(
                    d.line,
                    format!("*BOUNDARY: degrees of freedom {first}..{last} are not within 1..6"),
                ));
            }
            if self.float_or(d, 3, "magnitude", 0.0)? != 0.0 {
                self.warn(
                    d.line,
                    "*BOUNDARY: non-zero prescribed displacement read as a fixed DOF",
                );
            }
            for id in nodes {
                let i = *self
                    .node_index
                    .get(&id)
                    .ok_or_else(|| self.err(d.line, format!("*BOUNDARY: undefined node {id}")))?;
                let dirs = self.supports.entry(i).or_default();
                for c in first..=last {
                    let dir = Direction::from_component(c as usize - 1).expect("1..6");
                    if !dirs.contains(&dir) {
                        dirs.push(dir);
                    }
                }
            }
        }
        Ok(())
    }

    /// A material option card (`*ELASTIC`, `*DENSITY`, `*DAMPING`) given
    /// a second time in material `m`: an error naming the first, since the
    /// second would silently replace it.
    fn once(&self, card: &Card, m: usize, first: Option<usize>) -> Result<(), IoError> {
        match first {
            Some(line) => Err(self.err(
                card.line,
                format!(
                    "material '{}': *{} is given twice (first on line {line})",
                    self.materials[m].name, card.keyword
                ),
            )),
            None => Ok(()),
        }
    }

    fn damping_card(&mut self, card: &Card, material: Option<usize>) -> Result<(), IoError> {
        let m = material.ok_or_else(|| self.err(card.line, "*DAMPING outside a *MATERIAL"))?;
        self.once(card, m, self.material_extra[m].damping_line)?;
        if card.param("STRUCTURAL").is_some() || card.param("COMPOSITE").is_some() {
            return Err(self.unsupported(card, "only Rayleigh ALPHA= and BETA="));
        }
        let get = |k: &str| -> Result<f64, IoError> {
            match card.param(k) {
                None => Ok(0.0),
                Some(v) => parse_float(v)
                    .ok_or_else(|| self.err(card.line, format!("malformed number '{v}' for {k}"))),
            }
        };
        let (alpha, beta) = (get("ALPHA")?, get("BETA")?);
        for (k, v) in [("ALPHA", alpha), ("BETA", beta)] {
            if v < 0.0 {
                return Err(self.err(
                    card.line,
                    format!("*DAMPING: {k} = {v} must be non-negative (Rayleigh D = αM + βK with α, β ≥ 0)"),
                ));
            }
        }
        let x = &mut self.material_extra[m];
        (x.alpha, x.beta, x.damping_line) = (alpha, beta, Some(card.line));
        Ok(())
    }

    // ---- final assembly of the mesh -------------------------------------

    fn finish(
        mut self,
        directives: &super::parse::Directives,
    ) -> Result<(Mesh, Vec<Warning>), IoError> {
        let mut mesh = Mesh::default();
        let node_of = |r: &Reader, e: &RawElement, k: usize| -> Result<usize, IoError> {
            r.node_index.get(&e.nodes[k]).copied().ok_or_else(|| {
                r.err(
                    e.line,
                    format!("element {}: undefined node {}", e.id, e.nodes[k]),
                )
            })
        };
        let mut element_slot: HashMap<u64, usize> = HashMap::new();
        // rotary inertia merges into a MASS at the same node when there is one
        let mut mass_at: HashMap<usize, usize> = HashMap::new();
        let mut pending_rotary: Vec<(usize, [f64; 3])> = Vec::new();
        let mut masses: Vec<(u64, PointMass)> = Vec::new();
        let mut discretes: Vec<(u64, Discrete)> = Vec::new();
        let mut used_materials = vec![false; self.materials.len()];
        for e in &self.elements {
            match e.etype {
                EType::T3d2 | EType::B31 => {
                    let a = node_of(&self, e, 0)?;
                    let b = node_of(&self, e, 1)?;
                    let s = e.section.ok_or_else(|| {
                        self.err(e.line, format!("element {} has no section (missing *SOLID SECTION / *BEAM SECTION for its element set)", e.id))
                    })?;
                    let xa = self.nodes[a].x;
                    let xb = self.nodes[b].x;
                    let len = dist(xa, xb);
                    let scale = xa
                        .iter()
                        .chain(&xb)
                        .fold(0.0f64, |m, v| m.max(v.abs()))
                        .max(1.0);
                    if len == 0.0 {
                        return Err(self.err(
                            e.line,
                            format!(
                                "element {}: zero length (nodes {} and {} coincide)",
                                e.id, e.nodes[0], e.nodes[1]
                            ),
                        ));
                    }
                    if len <= 1e-12 * scale {
                        return Err(self.err(
                            e.line,
                            format!(
                                "element {} is {len:e} m long: shorter than 1e-12 of its coordinates' magnitude ({scale:e} m), too short to resolve (nodes {} and {} nearly coincide)",
                                e.id, e.nodes[0], e.nodes[1]
                            ),
                        ));
                    }
                    if len.is_nan() || len > MAX_ELEMENT_LENGTH {
                        return Err(self.err(
                            e.line,
                            format!(
                                "element {} is {len:e} m long: longer than {MAX_ELEMENT_LENGTH:e} m (its bending stiffness E I / L³ would underflow)",
                                e.id
                            ),
                        ));
                    }
                    used_materials[self.sections[s].material()] = true;
                    element_slot.insert(e.id, mesh.elements.len());
                    mesh.elements.push(Element {
                        id: e.id,
                        kind: if e.etype == EType::T3d2 {
                            ElementKind::Truss3d2
                        } else {
                            ElementKind::Frame3d2
                        },
                        nodes: [a, b],
                        section: s,
                    });
                }
                EType::Mass => {
                    let a = node_of(&self, e, 0)?;
                    let m = *self.masses.get(&e.id).ok_or_else(|| {
                        self.err(
                            e.line,
                            format!("MASS element {} has no *MASS (missing section)", e.id),
                        )
                    })?;
                    masses.push((
                        e.id,
                        PointMass {
                            node: a,
                            mass: m,
                            inertia: None,
                        },
                    ));
                }
                EType::RotaryI => {
                    let a = node_of(&self, e, 0)?;
                    let j = *self.rotary.get(&e.id).ok_or_else(|| {
                        self.err(
                            e.line,
                            format!(
                                "ROTARYI element {} has no *ROTARY INERTIA (missing section)",
                                e.id
                            ),
                        )
                    })?;
                    pending_rotary.push((a, j));
                }
                EType::Spring1
                | EType::Spring2
                | EType::SpringA
                | EType::Dashpot1
                | EType::Dashpot2
                | EType::DashpotA => {
                    let spring =
                        matches!(e.etype, EType::Spring1 | EType::Spring2 | EType::SpringA);
                    let map = if spring {
                        &self.springs
                    } else {
                        &self.dashpots
                    };
                    let &(dof, value) = map.get(&e.id).ok_or_else(|| {
                        self.err(
                            e.line,
                            format!(
                                "{:?} element {} has no *{} (missing section)",
                                e.etype,
                                e.id,
                                if spring { "SPRING" } else { "DASHPOT" }
                            ),
                        )
                    })?;
                    let a = node_of(&self, e, 0)?;
                    let b = if e.nodes.len() > 1 {
                        Some(node_of(&self, e, 1)?)
                    } else {
                        None
                    };
                    let dir = match dof {
                        Some(c) => Direction::from_component(c - 1).expect("checked 1..6"),
                        None => {
                            // axial: representable when the axis is a global direction
                            let b = b.expect("two nodes");
                            let d: Vec<f64> = (0..3)
                                .map(|c| self.nodes[b].x[c] - self.nodes[a].x[c])
                                .collect();
                            let len = dashpot_fem::scaled_norm([d[0], d[1], d[2]]);
                            let axis = (0..3)
                                .find(|&c| d[c].abs() > 0.0 && (len - d[c].abs()) <= 1e-12 * len);
                            match axis {
                                Some(c) => Direction::from_component(c).expect("0..3"),
                                None => {
                                    return Err(self.err(e.line, format!(
                                        "{:?} element {}: axis is not along a global direction (dashpot's discrete elements act on one global direction)",
                                        e.etype, e.id
                                    )))
                                }
                            }
                        }
                    };
                    let (stiffness, damping) = if spring { (value, 0.0) } else { (0.0, value) };
                    discretes.push((
                        e.id,
                        Discrete {
                            a,
                            b,
                            dir,
                            stiffness,
                            damping,
                        },
                    ));
                }
            }
        }
        // point masses and discretes in element-number order; a dashpot on
        // the same ends and direction as an undamped spring joins it
        masses.sort_by_key(|x| x.0);
        for (_, p) in masses {
            mass_at.entry(p.node).or_insert(mesh.point_masses.len());
            mesh.point_masses.push(p);
        }
        discretes.sort_by_key(|x| x.0);
        for (_, d) in discretes {
            if d.stiffness == 0.0 {
                if let Some(s) = mesh.discretes.iter_mut().find(|s| {
                    s.a == d.a
                        && s.b == d.b
                        && s.dir == d.dir
                        && s.damping == 0.0
                        && s.stiffness != 0.0
                }) {
                    s.damping = d.damping;
                    continue;
                }
            }
            mesh.discretes.push(d);
        }
        for (a, j) in pending_rotary {
            match mass_at.get(&a) {
                Some(&k) if mesh.point_masses[k].inertia.is_none() => {
                    mesh.point_masses[k].inertia = Some(j)
                }
                _ => mesh.point_masses.push(PointMass {
                    node: a,
                    mass: 0.0,
                    inertia: Some(j),
                }),
            }
        }
        // non-structural mass: per section; every element of a section
        // must carry the same value
        let mut section_mu: Vec<Option<(f64, u64)>> = vec![None; self.sections.len()];
        for e in &mesh.elements {
            let mu = self.nsm.get(&e.id).copied().unwrap_or(0.0);
            match section_mu[e.section] {
                None => section_mu[e.section] = Some((mu, e.id)),
                Some((m0, id0)) if m0 != mu => {
                    let line = self.elements[self.element_index[&e.id]].line;
                    return Err(self.err(line, format!(
                        "element {} has non-structural mass {mu} but element {id0} of the same section has {m0}; give them separate sections",
                        e.id
                    )));
                }
                _ => {}
            }
        }
        for (s, mu) in section_mu.iter().enumerate() {
            if let Some((mu, _)) = mu {
                match &mut self.sections[s] {
                    Section::Truss {
                        mass_per_length, ..
                    }
                    | Section::Beam {
                        mass_per_length, ..
                    } => *mass_per_length = *mu,
                }
            }
        }
        // a beam's n1 must not lie along its axis (the element's line)
        for e in &mesh.elements {
            if let Section::Beam { orientation, .. } = &self.sections[e.section] {
                let (xa, xb) = (self.nodes[e.nodes[0]].x, self.nodes[e.nodes[1]].x);
                // unit vectors first: the test must not depend on the
                // element's length or n1's magnitude (no overflow of the
                // cross product for long elements, no underflow for short)
                let t: [f64; 3] = std::array::from_fn(|c| xb[c] - xa[c]);
                let n = orientation;
                let (lt, ln) = (dashpot_fem::scaled_norm(t), dashpot_fem::scaled_norm(*n));
                let (t, u) = if ln > 0.0 {
                    (t.map(|x| x / lt), n.map(|x| x / ln))
                } else {
                    ([0.0; 3], [0.0; 3])
                };
                let cross = [
                    t[1] * u[2] - t[2] * u[1],
                    t[2] * u[0] - t[0] * u[2],
                    t[0] * u[1] - t[1] * u[0],
                ];
                if dashpot_fem::scaled_norm(cross) <= 1e-9 {
                    let line = self.elements[self.element_index[&e.id]].line;
                    return Err(self.err(
                        line,
                        format!(
                            "element {}: the beam section's n1 = {n:?} is parallel to the element axis (or zero)",
                            e.id
                        ),
                    ));
                }
            }
        }
        for (m, mat) in self.materials.iter().enumerate() {
            if used_materials[m] && !mat.youngs_modulus.is_finite() {
                return Err(self.err(
                    self.material_line[m],
                    format!("material '{}' has no *ELASTIC", mat.name),
                ));
            }
        }
        // Rayleigh: one (α, β) for the whole model
        let mut rayleigh: Option<(f64, f64, usize)> = None;
        for (m, x) in self.material_extra.iter().enumerate() {
            if !used_materials[m] || x.implicit {
                continue;
            }
            let line = x.damping_line.unwrap_or(0);
            match rayleigh {
                None => rayleigh = Some((x.alpha, x.beta, line)),
                Some((a, b, l0)) if a != x.alpha || b != x.beta => {
                    return Err(IoError::Unsupported {
                        file: self.file.to_string(),
                        line: line.max(l0),
                        keyword: "DAMPING".into(),
                        reason: format!(
                            "material '{}' has Rayleigh (α, β) = ({}, {}) but another has ({a}, {b}); dashpot uses one D = αM + βK per model",
                            self.materials[m].name, x.alpha, x.beta
                        ),
                    });
                }
                _ => {}
            }
        }
        if let Some((a, _)) = self.mass_alpha {
            match rayleigh {
                None => rayleigh = Some((a, 0.0, 0)),
                Some((ra, _, _)) if ra != a => self.warn(
                    self.mass_alpha.map(|x| x.1).unwrap_or(0),
                    format!("*MASS ALPHA={a} differs from the material ALPHA={ra}; dashpot applies α = {ra} to all mass"),
                ),
                _ => {}
            }
        }
        mesh.rayleigh = rayleigh
            .filter(|(a, b, _)| *a != 0.0 || *b != 0.0)
            .map(|(alpha, beta, _)| Rayleigh { alpha, beta });
        // sets, in user ids → indices (unknown members are errors)
        for (name, ids, line) in self.nsets.values() {
            let mut v = Vec::with_capacity(ids.len());
            for id in ids {
                let i = self.node_index.get(id).copied().ok_or_else(|| {
                    self.err(*line, format!("node set '{name}': undefined node {id}"))
                })?;
                v.push(i);
            }
            mesh.node_sets.insert(name.clone(), v);
        }
        for (name, ids, line) in self.elsets.values() {
            // only sets of truss/frame elements are kept (MASS/SPRING sets
            // are deck bookkeeping)
            let v: Vec<usize> = ids
                .iter()
                .filter_map(|id| element_slot.get(id).copied())
                .collect();
            for id in ids {
                if !self.element_index.contains_key(id) {
                    return Err(self.err(
                        *line,
                        format!("element set '{name}': undefined element {id}"),
                    ));
                }
            }
            if !v.is_empty() && v.len() == ids.len() && !is_section_set(name) {
                mesh.element_sets.insert(name.clone(), v);
            }
        }
        for (node, mut dirs) in std::mem::take(&mut self.supports) {
            dirs.sort();
            mesh.supports.push(Support { node, dirs });
        }
        mesh.nodes = std::mem::take(&mut self.nodes);
        mesh.materials = std::mem::take(&mut self.materials);
        mesh.sections = std::mem::take(&mut self.sections);
        mesh.mass = match self.lumped {
            Some((true, _)) => MassFormulation::Lumped,
            Some((false, _)) => MassFormulation::Consistent,
            None => MassFormulation::Consistent,
        };
        for (line, k, v) in &directives.items {
            if k == "mass" {
                mesh.mass = match v.as_str() {
                    "lumped" => MassFormulation::Lumped,
                    "consistent" => MassFormulation::Consistent,
                    _ => {
                        return Err(self.err(
                            *line,
                            format!("dashpot directive mass={v}: expected lumped or consistent"),
                        ))
                    }
                };
            }
        }
        Ok((mesh, self.warnings))
    }
}

/// Names the writer gives its own bookkeeping sets (sections, masses,
/// springs): not user sets.
pub(crate) fn is_section_set(name: &str) -> bool {
    let u = name.to_ascii_uppercase();
    ["DP_SEC", "DP_MASS", "DP_ROT", "DP_SPR", "DP_DSH"]
        .iter()
        .any(|p| u.starts_with(p))
}

fn norm(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Distance, scaled (no overflow or underflow of the squares).
fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    dashpot_fem::scaled_norm(std::array::from_fn(|c| a[c] - b[c]))
}

/// Parses a Fortran-style real (`1.5`, `2e3`, `2.D3`, `.5`). Rejects NaN
/// and infinities.
pub(crate) fn parse_float(s: &str) -> Option<f64> {
    let t = s.trim().replace(['d', 'D'], "e");
    let v: f64 = t.parse().ok()?;
    v.is_finite().then_some(v)
}

/// Reads a deck. See [`super::parse_inp`].
pub(crate) fn parse(text: &str, origin: &str) -> Result<(Mesh, Vec<Warning>), IoError> {
    // the byte-order mark Windows editors put first ("data line before
    // the first keyword" at line 1, before)
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let (cards, directives) = cards(text);
    let mut r = Reader {
        file: origin,
        warnings: Vec::new(),
        nodes: Vec::new(),
        node_index: HashMap::new(),
        node_line: HashMap::new(),
        elements: Vec::new(),
        element_index: HashMap::new(),
        deck_nodes: HashSet::new(),
        deck_elements: HashSet::new(),
        nsets: BTreeMap::new(),
        elsets: BTreeMap::new(),
        materials: Vec::new(),
        material_extra: Vec::new(),
        material_line: Vec::new(),
        material_index: HashMap::new(),
        sections: Vec::new(),
        supports: BTreeMap::new(),
        lumped: None,
        springs: HashMap::new(),
        dashpots: HashMap::new(),
        masses: HashMap::new(),
        rotary: HashMap::new(),
        nsm: HashMap::new(),
        mass_alpha: None,
    };
    // pass 0: the node and element numbers (a malformed one is reported
    // by pass 1)
    let (mut deck_nodes, mut deck_elements) = (HashSet::new(), HashSet::new());
    for card in &cards {
        let defined = match card.keyword.as_str() {
            "NODE" => &mut deck_nodes,
            "ELEMENT" => &mut deck_elements,
            _ => continue,
        };
        for d in &card.data {
            if let Ok(id) = r.int(d, 0, "number") {
                defined.insert(id);
            }
        }
    }
    (r.deck_nodes, r.deck_elements) = (deck_nodes, deck_elements);
    // pass 1: geometry, sets, materials (sections may name materials and
    // sets defined further down)
    let mut material: Option<usize> = None;
    let mut skipped = Vec::new();
    for card in &cards {
        let kw = card.keyword.as_str();
        r.check_params(card)?;
        match kw {
            // the scanner's card for data before any keyword starts at
            // that data line; a `*` line with no name has its data below
            "" if card.data.first().is_some_and(|d| d.line == card.line) => {
                return Err(r.err(card.line, "data line before the first keyword"))
            }
            "" => return Err(r.err(
                card.line,
                "a keyword line without a keyword name ('*' must be followed by one, e.g. *NODE)",
            )),
            "NODE" => r.node_card(card)?,
            "ELEMENT" => r.element_card(card)?,
            "NSET" => r.set_card(card, true)?,
            "ELSET" => r.set_card(card, false)?,
            "MATERIAL" => material = Some(r.material_card(card)?),
            "ELASTIC" => {
                let m = material.ok_or_else(|| r.err(card.line, "*ELASTIC outside a *MATERIAL"))?;
                r.once(card, m, r.material_extra[m].elastic_line)?;
                if card
                    .param("TYPE")
                    .is_some_and(|t| !t.eq_ignore_ascii_case("ISOTROPIC"))
                {
                    return Err(r.unsupported(card, "only TYPE=ISOTROPIC"));
                }
                if card.data.len() > 1 {
                    return Err(r.unsupported(
                        card,
                        "temperature-dependent elasticity (more than one data line)",
                    ));
                }
                let d = r.first_data(card, "E, ν")?;
                let e = r.modulus(d, 0, "Young's modulus")?;
                let nu = r.float_or(d, 1, "Poisson's ratio", 0.0)?;
                if !(nu > -1.0 && nu < 0.5) {
                    return Err(r.err(
                        d.line,
                        format!("Poisson's ratio ν = {nu} must lie in (−1, 0.5)"),
                    ));
                }
                r.materials[m].youngs_modulus = e;
                r.materials[m].poisson_ratio = nu;
                r.material_extra[m].elastic_line = Some(card.line);
            }
            "DENSITY" => {
                let m = material.ok_or_else(|| r.err(card.line, "*DENSITY outside a *MATERIAL"))?;
                r.once(card, m, r.material_extra[m].density_line)?;
                if card.data.len() > 1 {
                    return Err(r.unsupported(
                        card,
                        "temperature-dependent density (more than one data line)",
                    ));
                }
                let d = r.first_data(card, "ρ")?;
                r.materials[m].density = r.non_negative(d, 0, "density")?;
                r.material_extra[m].density_line = Some(card.line);
            }
            "DAMPING" => r.damping_card(card, material)?,
            "PLASTIC" => {
                r.warn(card.line, "*PLASTIC ignored: dashpot is linear");
            }
            "SOLID SECTION"
            | "BEAM SECTION"
            | "BEAM GENERAL SECTION"
            | "SPRING"
            | "DASHPOT"
            | "MASS"
            | "ROTARY INERTIA"
            | "NONSTRUCTURAL MASS"
            | "BOUNDARY" => material = None,
            _ if ANALYSIS.contains(&kw) => {
                material = None;
                skipped.push(format!("*{kw} (line {})", card.line));
            }
            _ if NOT_MODELLED.contains(&kw) => {
                material = None;
                r.warn(card.line, format!("*{kw} ignored (no effect on M, D, K)"));
            }
            "INCLUDE" => {
                return Err(r.unsupported(
                    card,
                    format!(
                        "dashpot reads one flat deck; paste the contents of {} here",
                        card.param("INPUT").unwrap_or("the included file")
                    ),
                ));
            }
            _ => {
                return Err(r.unsupported(
                    card,
                    "not supported by dashpot (it would change the model's physics)",
                ));
            }
        }
    }
    if r.nodes.is_empty() {
        // before, an empty deck (or one of comments and *HEADING only)
        // failed in assembly with "no active degree of freedom"
        return Err(r.err(
            text.lines().count().max(1),
            "the deck ends without a *NODE card: it defines no node",
        ));
    }
    // pass 2: properties that refer to sets and materials
    for card in &cards {
        match card.keyword.as_str() {
            "SOLID SECTION" => r.solid_section(card)?,
            "BEAM SECTION" => r.beam_section(card)?,
            "BEAM GENERAL SECTION" => r.beam_general_section(card)?,
            "SPRING" => r.discrete_card(card, true)?,
            "DASHPOT" => r.discrete_card(card, false)?,
            "MASS" => r.mass_card(card)?,
            "ROTARY INERTIA" => r.rotary_card(card)?,
            "NONSTRUCTURAL MASS" => r.nsm_card(card)?,
            "BOUNDARY" => r.boundary_card(card)?,
            _ => {}
        }
    }
    if !skipped.is_empty() {
        const NAMED: usize = 6;
        let more = match skipped.len().saturating_sub(NAMED) {
            0 => String::new(),
            k => format!(" and {k} more"),
        };
        skipped.truncate(NAMED);
        tracing::info!(
            "{origin}: skipped the analysis and output cards {}{more} (dashpot reads the model only)",
            skipped.join(", ")
        );
    }
    r.finish(&directives)
}
