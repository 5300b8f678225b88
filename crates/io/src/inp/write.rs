//! [`Mesh`] → deck.
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;

use dashpot_fem::assembly::DofNumbering;
use dashpot_fem::{ElementKind, MassFormulation, Mesh, Section};

use super::sections::shape_properties;
use crate::error::IoError;

/// Which tool the deck is written for.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub enum InpFlavour {
    /// Abaqus keywords for every mesh item (`B31` with shaped or general
    /// sections, `ROTARYI`, `DASHPOT1/2`, `*NONSTRUCTURAL MASS`): the deck
    /// dashpot reads back exactly.
    #[default]
    Abaqus,
    /// What CalculiX 2.20 runs (see the module docs): `B32R` beams with a
    /// `PIPE`/`RECT` section, non-structural mass folded into a per-section
    /// density, dashpots as `DASHPOTA`, rotary inertia on satellite masses. Not
    /// meant to be read back by dashpot (`B32R` is not in the read subset).
    Calculix,
}

/// Options of the deck writer.
#[derive(Clone, Debug)]
pub struct InpWriteOptions {
    /// Eigenfrequencies requested in the `*FREQUENCY` step (capped so that
    /// CalculiX's Lanczos basis fits the model: at most `n/4`).
    pub frequencies: usize,
    /// Target tool.
    pub flavour: InpFlavour,
    /// [`InpFlavour::Calculix`] only: `B32R` elements per dashpot frame
    /// element. CalculiX expands a `B32R` into one quadratic brick along
    /// its length, whose curvature is constant: a member bent in double
    /// curvature (a ladder rung, a joint-to-joint truss member) is far too
    /// stiff as one element; 4 brings the small station's lowest modes
    /// within ~1 % of the Hermite frames (tests/io_calculix.rs).
    pub calculix_beam_divisions: usize,
}

impl Default for InpWriteOptions {
    fn default() -> Self {
        InpWriteOptions {
            frequencies: 10,
            flavour: InpFlavour::Abaqus,
            calculix_beam_divisions: 4,
        }
    }
}

/// CalculiX section data of a beam section: `SECTION=PIPE` with `(r, t)`
/// or `SECTION=RECT` with `(a, b)`, reproducing `A, Iy, Iz` exactly.
///
/// CalculiX 2.20 integrates `PIPE` only on `B32R` and `CIRC` poorly (an
/// 8-node brick through the circle), so a solid circle is written as a
/// pipe with no bore, `t = r`. A general section with `Iy = Iz` becomes
/// the pipe with the same `A` and `I`: `A = π(r² − rᵢ²)`,
/// `I = A (r² + rᵢ²)/4`, so `r² = (4I/A + A/π)/2`, `rᵢ² = (4I/A − A/π)/2`,
/// which exists when `I ≥ A²/(4π)` (the solid circle). Its torsion
/// constant is CalculiX's own (`2I` for the exact pipe): the returned note
/// says when that differs from `J`.
fn calculix_beam_section(
    area: f64,
    iy: f64,
    iz: f64,
    j: f64,
    shape: &dashpot_fem::BeamShape,
) -> Result<(&'static str, [f64; 2], Option<String>), String> {
    use dashpot_fem::BeamShape;
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    let exact = shape_properties(shape)
        .ok()
        .filter(|p| same(p.0, area) && same(p.1, iy) && same(p.2, iz) && same(p.3, j));
    match (exact, shape) {
        (Some(_), BeamShape::Pipe { r, t }) => return Ok(("PIPE", [*r, *t], None)),
        (Some(_), BeamShape::Circ { r }) => return Ok(("PIPE", [*r, *r], None)),
        (Some(_), BeamShape::Rect { a, b }) => return Ok(("RECT", [*a, *b], None)),
        _ => {}
    }
    if !same(iy, iz) {
        return Err(format!(
            "a general beam section with Iy = {iy:e} ≠ Iz = {iz:e} (CalculiX 2.20 has no general section; only a pipe-equivalent Iy = Iz section is written)"
        ));
    }
    let i = iy;
    let (u, v) = (4.0 * i / area, area / std::f64::consts::PI);
    if !(area > 0.0 && i > 0.0) || u < v * (1.0 - 1e-12) {
        return Err(format!(
            "a general beam section A = {area:e}, I = {i:e}: below the solid circle's I = A²/(4π), no pipe has it"
        ));
    }
    let r = ((u + v) / 2.0).sqrt();
    let ri = ((u - v).max(0.0) / 2.0).sqrt();
    let note = (!same(j, 2.0 * i)).then(|| {
        format!(
            "torsion constant J = {j:e} written as its equivalent pipe's 2I = {:e}",
            2.0 * i
        )
    });
    Ok(("PIPE", [r, r - ri], note))
}

/// CalculiX reads at most this many characters of a data field (a longer
/// one is an error or, cut short, a different number).
const FIELD_WIDTH: usize = 20;

/// A real as CalculiX and Abaqus read it: shortest round-trip digits (the
/// Abaqus flavour: read back exactly), or with a `width` (the CalculiX
/// flavour, [`FIELD_WIDTH`]) those digits when they fit, else as many
/// significant digits as fit (at least 14 for |exponent| < 100, a
/// relative change below 5e-14; 13 for a negative number with a
/// three-digit exponent). Always with a decimal point (CalculiX tells a
/// DOF line from a constant line by integer vs real).
fn real_width(v: f64, width: Option<usize>) -> String {
    let point = |s: String| match s.split_once('e') {
        Some((m, e)) if !m.contains('.') => format!("{m}.0e{e}"),
        _ => s,
    };
    let s = point(format!("{v:e}"));
    let Some(width) = width.filter(|&w| s.len() > w) else {
        return s;
    };
    (1..=16)
        .rev()
        .map(|p| point(format!("{v:.p$e}")))
        .find(|s| s.len() <= width)
        .unwrap_or(s)
}

fn check_name(path: &str, what: &str, name: &str) -> Result<(), IoError> {
    let bad = name.is_empty()
        || name.len() > 80
        || !name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        || name
            .chars()
            .any(|c| !(c.is_ascii_alphanumeric() || "_-.".contains(c)));
    if bad {
        return Err(IoError::Export {
            path: path.into(),
            what: format!("{what} '{name}': deck names start with a letter and use only letters, digits, '_', '-', '.' (at most 80)"),
        });
    }
    if super::read::is_section_set(name) {
        return Err(IoError::Export {
            path: path.into(),
            what: format!(
                "{what} '{name}': names starting with DP_ are reserved for the writer's own sets"
            ),
        });
    }
    Ok(())
}

/// Checks that names are distinct ignoring case (decks are
/// case-insensitive).
fn check_distinct<'a>(
    path: &str,
    what: &str,
    names: impl Iterator<Item = &'a str>,
) -> Result<(), IoError> {
    let mut seen: HashMap<String, &str> = HashMap::new();
    for n in names {
        check_name(path, what, n)?;
        if let Some(prev) = seen.insert(n.to_ascii_uppercase(), n) {
            return Err(IoError::Export {
                path: path.into(),
                what: format!("{what}s '{prev}' and '{n}': deck names are case-insensitive"),
            });
        }
    }
    Ok(())
}

fn id_lines(out: &mut String, ids: impl Iterator<Item = u64>) {
    let ids: Vec<u64> = ids.collect();
    for chunk in ids.chunks(16) {
        let s: Vec<String> = chunk.iter().map(|i| i.to_string()).collect();
        let _ = writeln!(out, "{}", s.join(", "));
    }
}

/// The deck text of `mesh` (`path` only names the target in errors). The
/// notes of [`write_inp_noted`] are logged with `tracing::warn!`.
pub fn write_inp(mesh: &Mesh, opts: &InpWriteOptions, path: &str) -> Result<String, IoError> {
    let (text, notes) = write_inp_noted(mesh, opts, path)?;
    for n in &notes {
        tracing::warn!("{path}: {n}");
    }
    Ok(text)
}

/// A unit vector along global axis `c` (0, 1, 2).
fn axis(c: usize) -> [f64; 3] {
    let mut e = [0.0; 3];
    e[c] = 1.0;
    e
}

/// The deck text of `mesh` and notes on what the flavour does not carry
/// over exactly (always empty for [`InpFlavour::Abaqus`]; for
/// [`InpFlavour::Calculix`]: rotary inertia it cannot carry, a lumped model written
/// with CalculiX's consistent brick mass, torsion constants replaced).
pub fn write_inp_noted(
    mesh: &Mesh,
    opts: &InpWriteOptions,
    path: &str,
) -> Result<(String, Vec<String>), IoError> {
    let ccx = opts.flavour == InpFlavour::Calculix;
    let real = |v: f64| real_width(v, ccx.then_some(FIELD_WIDTH));
    let mut notes: Vec<String> = Vec::new();
    let export_err = |what: String| IoError::Export {
        path: path.into(),
        what,
    };
    let num = DofNumbering::of(mesh).map_err(|e| export_err(format!("an invalid mesh: {e}")))?;
    check_distinct(path, "node set", mesh.node_sets.keys().map(String::as_str))?;
    check_distinct(
        path,
        "element set",
        mesh.element_sets.keys().map(String::as_str),
    )?;
    check_distinct(
        path,
        "material",
        mesh.materials.iter().map(|m| m.name.as_str()),
    )?;
    let mut out = String::with_capacity(64 * (mesh.nodes.len() + mesh.elements.len()) + 4096);
    let o = &mut out;
    let _ = writeln!(o, "*HEADING");
    let _ = writeln!(
        o,
        "dashpot model: {} nodes, {} elements, {} DOF",
        mesh.nodes.len(),
        mesh.elements.len(),
        num.n
    );
    let mass = match mesh.mass {
        MassFormulation::Consistent => "consistent",
        MassFormulation::Lumped => "lumped",
    };
    let _ = writeln!(
        o,
        "** mass formulation of every bar and beam (read back by dashpot):"
    );
    let _ = writeln!(o, "**dashpot: mass={mass}");
    let _ = writeln!(o, "*NODE");
    for n in &mesh.nodes {
        let _ = writeln!(
            o,
            "{}, {}, {}, {}",
            n.id,
            real(n.x[0]),
            real(n.x[1]),
            real(n.x[2])
        );
    }
    // CalculiX flavour: further nodes (beam mid-nodes, dashpot helpers)
    // numbered after the mesh's, written here once all are known
    let extra_nodes_at = o.len();
    let mut extra_nodes = String::new();
    let mut next_node = mesh.nodes.iter().map(|n| n.id).max().unwrap_or(0) + 1;
    let mut new_node = |x: [f64; 3], out: &mut String| {
        let id = next_node;
        next_node += 1;
        let _ = writeln!(out, "{id}, {}, {}, {}", real(x[0]), real(x[1]), real(x[2]));
        id
    };
    // elements, one set per section; the CalculiX flavour's extra beam
    // elements are numbered from `base` on, the lumped items after them
    let base = mesh.elements.iter().map(|e| e.id).max().unwrap_or(0) + 1;
    let mut next_element = base;
    let divisions = opts.calculix_beam_divisions.max(1);
    let mut by_section: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (k, e) in mesh.elements.iter().enumerate() {
        let s = mesh.sections.get(e.section).ok_or_else(|| {
            export_err(format!("element {}: undefined section {}", e.id, e.section))
        })?;
        let ok = matches!(
            (e.kind, s),
            (ElementKind::Truss3d2, Section::Truss { .. })
                | (ElementKind::Frame3d2, Section::Beam { .. })
        );
        if !ok {
            return Err(export_err(format!(
                "element {}: its section kind does not match {:?}",
                e.id, e.kind
            )));
        }
        by_section.entry(e.section).or_default().push(k);
    }
    for (&s, members) in &by_section {
        let kind = mesh.elements[members[0]].kind;
        let ty = match (kind, ccx) {
            (ElementKind::Truss3d2, _) => "T3D2",
            (ElementKind::Frame3d2, false) => "B31",
            (ElementKind::Frame3d2, true) => "B32R",
        };
        let _ = writeln!(o, "*ELEMENT, TYPE={ty}, ELSET=DP_SEC{s}");
        for &k in members {
            let e = &mesh.elements[k];
            let (a, b) = (&mesh.nodes[e.nodes[0]], &mesh.nodes[e.nodes[1]]);
            if ccx && kind == ElementKind::Frame3d2 {
                // corner and mid-nodes at s = i / (2 divisions) along a→b
                let mut chain = vec![a.id];
                for i in 1..2 * divisions {
                    let s = i as f64 / (2 * divisions) as f64;
                    let x = std::array::from_fn(|c| a.x[c] + s * (b.x[c] - a.x[c]));
                    chain.push(new_node(x, &mut extra_nodes));
                }
                chain.push(b.id);
                for (d, w) in chain.windows(3).step_by(2).enumerate() {
                    let id = if d == 0 {
                        e.id
                    } else {
                        next_element += 1;
                        next_element - 1
                    };
                    let _ = writeln!(o, "{id}, {}, {}, {}", w[0], w[1], w[2]);
                }
            } else {
                let _ = writeln!(o, "{}, {}, {}", e.id, a.id, b.id);
            }
        }
    }
    // element numbers of the lumped items, consecutive after the last
    // element (CalculiX sizes its arrays by the element count) and in mesh
    // order, from which the reader restores the order: masses, rotary
    // inertias, then per discrete its spring and its dashpot
    let mut next = next_element;
    let mut take = || {
        next += 1;
        next - 1
    };
    let mass_ids: Vec<u64> = mesh
        .point_masses
        .iter()
        .map(|p| {
            if p.mass != 0.0 || p.inertia.is_none() {
                take()
            } else {
                0
            }
        })
        .collect();
    let rot_ids: Vec<u64> = mesh
        .point_masses
        .iter()
        .map(|p| {
            if p.inertia.is_some() && !ccx {
                take()
            } else {
                0
            }
        })
        .collect();
    let mut spring_ids = Vec::with_capacity(mesh.discretes.len());
    let mut dashpot_ids = Vec::with_capacity(mesh.discretes.len());
    for d in &mesh.discretes {
        spring_ids.push(if d.stiffness != 0.0 || d.damping == 0.0 {
            take()
        } else {
            0
        });
        dashpot_ids.push(if d.damping != 0.0 { take() } else { 0 });
    }
    let mass_id = |k: usize| mass_ids[k];
    let rot_id = |k: usize| rot_ids[k];
    let discrete_id = |k: usize, dashpot: bool| {
        if dashpot {
            dashpot_ids[k]
        } else {
            spring_ids[k]
        }
    };
    let alpha = mesh.rayleigh.map(|r| r.alpha).unwrap_or(0.0);
    // CalculiX flavour, rotary inertia J = diag(Jx, Jy, Jz) of a point
    // mass m on a frame node: six satellite masses at ±d along the global
    // axes on stiff, nearly massless B32R links carry it. A pair of masses
    // m_x at ±d e_x adds 2 m_x d² to Jy and Jz, so
    // m_x = (Jy + Jz − Jx)/(4d²) (and cyclically), which is ≥ 0 for a
    // physical inertia; d is chosen so the satellites take half of m
    // (Σ 2 m_c = (Jx + Jy + Jz)/(2d²) = m/2) and the node keeps the rest:
    // the same mass and inertia in the rigid-link limit. Inertia on a node
    // with no frame, on a zero mass, or non-physical is dropped (noted).
    let mut on_frame = vec![false; mesh.nodes.len()];
    for e in &mesh.elements {
        if e.kind == ElementKind::Frame3d2 {
            on_frame[e.nodes[0]] = true;
            on_frame[e.nodes[1]] = true;
        }
    }
    let mut carried: Vec<Option<(f64, [f64; 3])>> = vec![None; mesh.point_masses.len()];
    let mut node_mass: Vec<f64> = mesh.point_masses.iter().map(|p| p.mass).collect();
    if ccx {
        for (k, p) in mesh.point_masses.iter().enumerate() {
            let Some(j) = p.inertia else { continue };
            let sum = j[0] + j[1] + j[2];
            let four_md2 = [j[1] + j[2] - j[0], j[0] + j[2] - j[1], j[0] + j[1] - j[2]];
            if on_frame[p.node]
                && p.mass > 0.0
                && sum > 0.0
                && four_md2.iter().all(|&v| v >= -1e-12 * sum)
            {
                let d = (sum / p.mass).sqrt();
                let ms = four_md2.map(|v| v.max(0.0) / (4.0 * d * d));
                carried[k] = Some((d, ms));
                node_mass[k] = p.mass - 2.0 * (ms[0] + ms[1] + ms[2]);
            }
        }
    }
    // point masses, grouped by value
    let mut mass_groups: BTreeMap<u64, Vec<usize>> = BTreeMap::new();
    let mut rot_groups: BTreeMap<[u64; 3], Vec<usize>> = BTreeMap::new();
    for (k, p) in mesh.point_masses.iter().enumerate() {
        if p.mass != 0.0 || p.inertia.is_none() {
            mass_groups
                .entry(node_mass[k].to_bits())
                .or_default()
                .push(k);
        }
        if let Some(j) = p.inertia {
            if !ccx {
                rot_groups.entry(j.map(f64::to_bits)).or_default().push(k);
            }
        }
    }
    if ccx {
        let (count, sum) = mesh
            .point_masses
            .iter()
            .zip(&carried)
            .filter(|(_, c)| c.is_none())
            .filter_map(|(p, _)| p.inertia)
            .fold((0usize, [0.0f64; 3]), |(c, s), j| {
                (c + 1, [s[0] + j[0], s[1] + j[1], s[2] + j[2]])
            });
        if count > 0 {
            notes.push(format!(
                "rotary inertia of {count} point mass(es) (sum Jx, Jy, Jz = {:e}, {:e}, {:e} kg m²) dropped: CalculiX 2.20 has no ROTARYI element, and these are on a node without a frame, on a zero mass, or not a physical inertia",
                sum[0], sum[1], sum[2]
            ));
        }
    }
    let mut props = String::new();
    for (g, (bits, members)) in mass_groups.iter().enumerate() {
        let _ = writeln!(o, "*ELEMENT, TYPE=MASS, ELSET=DP_MASS{g}");
        for &k in members {
            let _ = writeln!(
                o,
                "{}, {}",
                mass_id(k),
                mesh.nodes[mesh.point_masses[k].node].id
            );
        }
        if alpha != 0.0 {
            let _ = writeln!(props, "*MASS, ELSET=DP_MASS{g}, ALPHA={}", real(alpha));
        } else {
            let _ = writeln!(props, "*MASS, ELSET=DP_MASS{g}");
        }
        let _ = writeln!(props, "{}", real(f64::from_bits(*bits)));
    }
    if carried.iter().any(Option::is_some) {
        let mut links = String::new();
        let mut link_d = f64::INFINITY;
        for (k, c) in carried.iter().enumerate() {
            let Some((d, ms)) = *c else { continue };
            link_d = link_d.min(d);
            let node = &mesh.nodes[mesh.point_masses[k].node];
            let mut sats: [Vec<u64>; 3] = Default::default();
            for (axis_c, m_c) in ms.iter().enumerate() {
                if *m_c == 0.0 {
                    continue;
                }
                for sign in [1.0, -1.0] {
                    let at = |f: f64| {
                        std::array::from_fn(|i| node.x[i] + sign * f * d * axis(axis_c)[i])
                    };
                    let mid = new_node(at(0.5), &mut extra_nodes);
                    let sat = new_node(at(1.0), &mut extra_nodes);
                    let _ = writeln!(links, "{}, {}, {mid}, {sat}", take(), node.id);
                    sats[axis_c].push(sat);
                }
            }
            for (axis_c, ids) in sats.iter().enumerate() {
                if ids.is_empty() {
                    continue;
                }
                let set = format!("DP_ROT_M{k}_{axis_c}");
                let _ = writeln!(o, "*ELEMENT, TYPE=MASS, ELSET={set}");
                for sat in ids {
                    let _ = writeln!(o, "{}, {sat}", take());
                }
                let _ = writeln!(props, "*MASS, ELSET={set}");
                let _ = writeln!(props, "{}", real(ms[axis_c]));
            }
        }
        let _ = writeln!(
            o,
            "** stiff links carrying rotary inertia to satellite masses"
        );
        let _ = writeln!(o, "*ELEMENT, TYPE=B32R, ELSET=DP_ROT_LINK");
        o.push_str(&links);
        // links 100× stiffer than the stiffest material (their own modes
        // sit 10³ above a station's lowest; stiffer only worsens ccx's
        // rigid-body rounding), 10⁻⁶ of its density, solid circles of
        // radius d/10 (shortest link d)
        let e_max = mesh
            .materials
            .iter()
            .map(|m| m.youngs_modulus)
            .fold(0.0f64, f64::max);
        let e_link = if e_max > 0.0 { 1e2 * e_max } else { 1e13 };
        let rho_max = mesh
            .materials
            .iter()
            .map(|m| m.density)
            .fold(0.0f64, f64::max);
        let rho_link = if rho_max > 0.0 { 1e-6 * rho_max } else { 1e-3 };
        let r = link_d / 10.0;
        let _ = writeln!(props, "*MATERIAL, NAME=DP_ROT_LINK_MAT");
        let _ = writeln!(props, "*ELASTIC\n{}, 0.3", real(e_link));
        let _ = writeln!(props, "*DENSITY\n{}", real(rho_link));
        let _ = writeln!(
            props,
            "*BEAM SECTION, ELSET=DP_ROT_LINK, MATERIAL=DP_ROT_LINK_MAT, SECTION=PIPE"
        );
        let _ = writeln!(props, "{}, {}", real(r), real(r));
        let _ = writeln!(props, "1., 1., 1.");
    }
    for (g, (bits, members)) in rot_groups.iter().enumerate() {
        let _ = writeln!(o, "*ELEMENT, TYPE=ROTARYI, ELSET=DP_ROT{g}");
        for &k in members {
            let _ = writeln!(
                o,
                "{}, {}",
                rot_id(k),
                mesh.nodes[mesh.point_masses[k].node].id
            );
        }
        let j = bits.map(f64::from_bits);
        let _ = writeln!(props, "*ROTARY INERTIA, ELSET=DP_ROT{g}");
        let _ = writeln!(
            props,
            "{}, {}, {}, 0., 0., 0.",
            real(j[0]),
            real(j[1]),
            real(j[2])
        );
    }
    // springs and dashpots, grouped by (grounded?, dof, value)
    type Key = (bool, usize, u64);
    let mut springs: BTreeMap<Key, Vec<usize>> = BTreeMap::new();
    let mut dashpots: BTreeMap<Key, Vec<usize>> = BTreeMap::new();
    for (k, d) in mesh.discretes.iter().enumerate() {
        let dof = d.dir.component() + 1;
        if ccx && dof > 3 {
            return Err(export_err(format!(
                "discrete {k} (node {}) in rotation {dof}: CalculiX 2.20 ignores SPRING1/2 in rotations and its DASHPOTA is translational",
                mesh.nodes[d.a].id
            )));
        }
        if d.stiffness != 0.0 || d.damping == 0.0 {
            springs
                .entry((d.b.is_none(), dof, d.stiffness.to_bits()))
                .or_default()
                .push(k);
        }
        if d.damping != 0.0 {
            dashpots
                .entry((d.b.is_none(), dof, d.damping.to_bits()))
                .or_default()
                .push(k);
        }
    }
    let no_dashpots = BTreeMap::new();
    for (word, prefix, groups) in [
        ("SPRING", "DP_SPR", &springs),
        (
            "DASHPOT",
            "DP_DSH",
            if ccx { &no_dashpots } else { &dashpots },
        ),
    ] {
        for (g, ((grounded, dof, bits), members)) in groups.iter().enumerate() {
            let ty = if *grounded {
                format!("{word}1")
            } else {
                format!("{word}2")
            };
            let _ = writeln!(o, "*ELEMENT, TYPE={ty}, ELSET={prefix}{g}");
            for &k in members {
                let d = &mesh.discretes[k];
                match d.b {
                    None => {
                        let _ = writeln!(
                            o,
                            "{}, {}",
                            discrete_id(k, word == "DASHPOT"),
                            mesh.nodes[d.a].id
                        );
                    }
                    Some(b) => {
                        let _ = writeln!(
                            o,
                            "{}, {}, {}",
                            discrete_id(k, word == "DASHPOT"),
                            mesh.nodes[d.a].id,
                            mesh.nodes[b].id
                        );
                    }
                }
            }
            let _ = writeln!(props, "*{word}, ELSET={prefix}{g}");
            if *grounded {
                let _ = writeln!(props, "{dof}");
            } else {
                let _ = writeln!(props, "{dof}, {dof}");
            }
            // a real with a decimal point or exponent (CalculiX tells the
            // DOF line from the constant line by integer vs real)
            let _ = writeln!(props, "{}", real(f64::from_bits(*bits)));
        }
    }
    // CalculiX flavour: DASHPOTA acts along the line between its nodes.
    // Grounded, direction e: from node a to a fixed helper at x_a + e.
    // Between a and b along e: directly when b − a is parallel to e;
    // otherwise on a helper p at x_a + e whose e-translation is tied by
    // `*EQUATION` u_p = u_b − u_a (its other translations fixed), to a
    // fixed helper q at x_a + 2e. Helper translations are fixed in the
    // `*BOUNDARY` below; the equations follow the properties.
    let mut helper_fixed: Vec<(u64, [bool; 3])> = Vec::new();
    let mut equations = String::new();
    if ccx {
        for (g, ((_, dof, bits), members)) in dashpots.iter().enumerate() {
            let c = dof - 1;
            let e = axis(c);
            let _ = writeln!(o, "*ELEMENT, TYPE=DASHPOTA, ELSET=DP_DSH{g}");
            for &k in members {
                let d = &mesh.discretes[k];
                let xa = mesh.nodes[d.a].x;
                let at = |s: f64| std::array::from_fn(|i| xa[i] + s * e[i]);
                let (n1, n2) = match d.b {
                    None => {
                        let q = new_node(at(1.0), &mut extra_nodes);
                        helper_fixed.push((q, [true; 3]));
                        (mesh.nodes[d.a].id, q)
                    }
                    Some(b) => {
                        let xb = mesh.nodes[b].x;
                        let r: [f64; 3] = std::array::from_fn(|i| xb[i] - xa[i]);
                        let len = r.iter().map(|v| v * v).sum::<f64>().sqrt();
                        let off = r
                            .iter()
                            .enumerate()
                            .filter(|&(i, _)| i != c)
                            .map(|(_, v)| v.abs())
                            .fold(0.0f64, f64::max);
                        if len > 0.0 && off <= 1e-12 * len {
                            (mesh.nodes[d.a].id, mesh.nodes[b].id)
                        } else {
                            let p = new_node(at(1.0), &mut extra_nodes);
                            let q = new_node(at(2.0), &mut extra_nodes);
                            let mut fixed = [true; 3];
                            fixed[c] = false;
                            helper_fixed.push((p, fixed));
                            helper_fixed.push((q, [true; 3]));
                            let _ = writeln!(equations, "*EQUATION\n3");
                            let _ = writeln!(
                                equations,
                                "{p}, {dof}, 1., {}, {dof}, -1., {}, {dof}, 1.",
                                mesh.nodes[b].id, mesh.nodes[d.a].id
                            );
                            (p, q)
                        }
                    }
                };
                let _ = writeln!(o, "{}, {n1}, {n2}", discrete_id(k, true));
            }
            // first data line: unused for DASHPOTA (left blank)
            let _ = writeln!(props, "*DASHPOT, ELSET=DP_DSH{g}\n");
            let _ = writeln!(props, "{}", real(f64::from_bits(*bits)));
        }
    }
    // user sets
    for (name, members) in &mesh.node_sets {
        let _ = writeln!(o, "*NSET, NSET={name}");
        for &i in members {
            if i >= mesh.nodes.len() {
                return Err(export_err(format!(
                    "node set '{name}': undefined node index {i}"
                )));
            }
        }
        id_lines(o, members.iter().map(|&i| mesh.nodes[i].id));
    }
    for (name, members) in &mesh.element_sets {
        let _ = writeln!(o, "*ELSET, ELSET={name}");
        for &k in members {
            if k >= mesh.elements.len() {
                return Err(export_err(format!(
                    "element set '{name}': undefined element index {k}"
                )));
            }
        }
        id_lines(o, members.iter().map(|&k| mesh.elements[k].id));
    }
    // materials actually used
    let mut used = vec![false; mesh.materials.len()];
    for &s in by_section.keys() {
        let m = mesh.sections[s].material();
        if m >= used.len() {
            return Err(export_err(format!("section {s}: undefined material {m}")));
        }
        used[m] = true;
    }
    let material = |o: &mut String, name: &str, mat: &dashpot_fem::Material, density: f64| {
        let _ = writeln!(o, "*MATERIAL, NAME={name}");
        let _ = writeln!(o, "*ELASTIC");
        let _ = writeln!(
            o,
            "{}, {}",
            real(mat.youngs_modulus),
            real(mat.poisson_ratio)
        );
        let _ = writeln!(o, "*DENSITY");
        let _ = writeln!(o, "{}", real(density));
        if let Some(r) = mesh.rayleigh {
            let _ = writeln!(
                o,
                "*DAMPING, ALPHA={}, BETA={}",
                real(r.alpha),
                real(r.beta)
            );
        }
    };
    for (m, mat) in mesh.materials.iter().enumerate() {
        if used[m] {
            material(o, &mat.name, mat, mat.density);
        }
    }
    if ccx && mesh.mass == MassFormulation::Lumped && !by_section.is_empty() {
        notes.push(
            "the model's lumped bar and beam mass is written as CalculiX's consistent brick mass (CalculiX expands bars and beams into 20-node solids)".into(),
        );
    }
    if mesh.rayleigh.is_some_and(|r| r.beta != 0.0) && !mesh.discretes.is_empty() {
        tracing::warn!(
            "{path}: Abaqus applies BETA damping to material stiffness only; dashpot's D = αM + βK also includes the springs"
        );
    }
    // sections
    for &s in by_section.keys() {
        let sec = &mesh.sections[s];
        let mat = &mesh.materials[sec.material()];
        if ccx {
            // non-structural mass μ folded into the density of a section
            // material, ρ' = ρ + μ/A: the same mass per length (exact for
            // the translations); the section's rotary inertia grows by
            // the same factor (dashpot puts μ on the axis)
            let (area, mu) = match sec {
                Section::Truss {
                    area,
                    mass_per_length,
                    ..
                }
                | Section::Beam {
                    area,
                    mass_per_length,
                    ..
                } => (*area, *mass_per_length),
            };
            let name = if mu != 0.0 {
                let name = format!("DP_SEC{s}_MAT");
                material(o, &name, mat, mat.density + mu / area);
                name
            } else {
                mat.name.clone()
            };
            match sec {
                Section::Truss { area, .. } => {
                    let _ = writeln!(o, "*SOLID SECTION, ELSET=DP_SEC{s}, MATERIAL={name}");
                    let _ = writeln!(o, "{}", real(*area));
                }
                Section::Beam {
                    area,
                    iy,
                    iz,
                    j,
                    orientation: n1,
                    shape,
                    ..
                } => {
                    let (kind, dims, note) = calculix_beam_section(*area, *iy, *iz, *j, shape)
                        .map_err(|w| export_err(format!("section {s} to CalculiX: {w}")))?;
                    if let Some(note) = note {
                        notes.push(format!("section {s}: {note}"));
                    }
                    let _ = writeln!(
                        o,
                        "*BEAM SECTION, ELSET=DP_SEC{s}, MATERIAL={name}, SECTION={kind}"
                    );
                    let _ = writeln!(o, "{}, {}", real(dims[0]), real(dims[1]));
                    let _ = writeln!(o, "{}, {}, {}", real(n1[0]), real(n1[1]), real(n1[2]));
                }
            }
            continue;
        }
        let mu = match sec {
            Section::Truss {
                area,
                mass_per_length,
                ..
            } => {
                let _ = writeln!(o, "*SOLID SECTION, ELSET=DP_SEC{s}, MATERIAL={}", mat.name);
                let _ = writeln!(o, "{}", real(*area));
                *mass_per_length
            }
            Section::Beam {
                area,
                iy,
                iz,
                j,
                orientation,
                mass_per_length,
                shape,
                ..
            } => {
                let lumped = if mesh.mass == MassFormulation::Lumped {
                    "YES"
                } else {
                    "NO"
                };
                let n1 = orientation;
                let exact = shape_properties(shape).ok().filter(|p| {
                    let same = |a: f64, b: f64| (a - b).abs() <= 1e-14 * a.abs().max(b.abs());
                    same(p.0, *area) && same(p.1, *iy) && same(p.2, *iz) && same(p.3, *j)
                });
                match (exact, shape) {
                    (Some(_), dashpot_fem::BeamShape::Rect { a, b }) => {
                        let _ = writeln!(o, "*BEAM SECTION, ELSET=DP_SEC{s}, MATERIAL={}, SECTION=RECT, LUMPED={lumped}", mat.name);
                        let _ = writeln!(o, "{}, {}", real(*a), real(*b));
                    }
                    (Some(_), dashpot_fem::BeamShape::Circ { r }) => {
                        let _ = writeln!(o, "*BEAM SECTION, ELSET=DP_SEC{s}, MATERIAL={}, SECTION=CIRC, LUMPED={lumped}", mat.name);
                        let _ = writeln!(o, "{}", real(*r));
                    }
                    (Some(_), dashpot_fem::BeamShape::Pipe { r, t }) => {
                        let _ = writeln!(o, "*BEAM SECTION, ELSET=DP_SEC{s}, MATERIAL={}, SECTION=PIPE, LUMPED={lumped}", mat.name);
                        let _ = writeln!(o, "{}, {}", real(*r), real(*t));
                    }
                    _ => {
                        let _ = writeln!(
                            o,
                            "*BEAM GENERAL SECTION, ELSET=DP_SEC{s}, SECTION=GENERAL, DENSITY={}, LUMPED={lumped}",
                            real(mat.density)
                        );
                        let _ = writeln!(
                            o,
                            "{}, {}, 0., {}, {}",
                            real(*area),
                            real(*iy),
                            real(*iz),
                            real(*j)
                        );
                    }
                }
                let _ = writeln!(o, "{}, {}, {}", real(n1[0]), real(n1[1]), real(n1[2]));
                if exact.is_none() {
                    let _ = writeln!(
                        o,
                        "{}, {}",
                        real(mat.youngs_modulus),
                        real(mat.shear_modulus())
                    );
                }
                *mass_per_length
            }
        };
        if mu != 0.0 {
            let _ = writeln!(
                o,
                "*NONSTRUCTURAL MASS, ELSET=DP_SEC{s}, UNITS=MASS PER LENGTH"
            );
            let _ = writeln!(o, "{}", real(mu));
        }
    }
    o.push_str(&props);
    o.push_str(&equations);
    // supports
    if !mesh.supports.is_empty() {
        let _ = writeln!(o, "*BOUNDARY");
        for sup in &mesh.supports {
            let id = mesh
                .nodes
                .get(sup.node)
                .ok_or_else(|| export_err(format!("support on undefined node index {}", sup.node)))?
                .id;
            let mut comps: Vec<usize> = sup.dirs.iter().map(|d| d.component() + 1).collect();
            comps.sort_unstable();
            comps.dedup();
            let mut k = 0;
            while k < comps.len() {
                let mut e = k;
                while e + 1 < comps.len() && comps[e + 1] == comps[e] + 1 {
                    e += 1;
                }
                let _ = writeln!(o, "{id}, {}, {}", comps[k], comps[e]);
                k = e + 1;
            }
        }
    }
    // translations a deck tool creates at every node of an element (MASS,
    // SPRING…) but on which nothing in the model acts: fixed, so that the
    // deck has the same DOFs as dashpot's model
    let mut touched = vec![false; mesh.nodes.len()];
    for p in &mesh.point_masses {
        touched[p.node] = true;
    }
    for d in &mesh.discretes {
        touched[d.a] = true;
        if let Some(b) = d.b {
            touched[b] = true;
        }
    }
    let mut extra = String::new();
    for (i, &t) in touched.iter().enumerate() {
        if !t {
            continue;
        }
        for c in 0..3 {
            let supported = mesh
                .supports
                .iter()
                .any(|s| s.node == i && s.dirs.iter().any(|d| d.component() == c));
            if num.index(i, c).is_none() && !supported {
                let _ = writeln!(extra, "{}, {}, {}", mesh.nodes[i].id, c + 1, c + 1);
            }
        }
    }
    if !extra.is_empty() {
        let _ = writeln!(o, "** translations no element of the model acts on");
        let _ = writeln!(o, "*BOUNDARY");
        o.push_str(&extra);
    }
    if !helper_fixed.is_empty() {
        let _ = writeln!(o, "** fixed translations of the dashpot helper nodes");
        let _ = writeln!(o, "*BOUNDARY");
        for (id, fixed) in &helper_fixed {
            for (c, _) in fixed.iter().enumerate().filter(|(_, f)| **f) {
                let _ = writeln!(o, "{id}, {}, {}", c + 1, c + 1);
            }
        }
    }
    let nev = opts.frequencies.min(num.n / 4).max(1);
    let _ = writeln!(o, "*STEP");
    let _ = writeln!(o, "*FREQUENCY");
    let _ = writeln!(o, "{nev}");
    let _ = writeln!(o, "*NODE FILE");
    let _ = writeln!(o, "U");
    let _ = writeln!(o, "*END STEP");
    if !extra_nodes.is_empty() {
        extra_nodes.insert_str(
            0,
            "** nodes CalculiX needs: beam mid-nodes, dashpot helpers\n*NODE\n",
        );
        out.insert_str(extra_nodes_at, &extra_nodes);
    }
    Ok((out, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reals_fit_calculix_fields_and_keep_14_digits() {
        for v in [
            0.15000000000000002,
            -0.15000000000000002,
            -1.2345678901234567e-123,
            std::f64::consts::PI * 1e300,
            -f64::MIN_POSITIVE,
            2.5,
            -7.0,
            1e-4,
        ] {
            let s = real_width(v, Some(FIELD_WIDTH));
            assert!(s.len() <= FIELD_WIDTH, "{v:e} -> {s} ({} chars)", s.len());
            assert!(s.contains('.'), "{s}");
            let back: f64 = s.parse().unwrap();
            let tol = if (1e-99..1e100).contains(&v.abs()) {
                5e-14
            } else {
                5e-13
            };
            assert!((back - v).abs() <= tol * v.abs(), "{v:e} -> {s}");
        }
        assert_eq!(real_width(2.5, Some(FIELD_WIDTH)), "2.5e0");
        assert_eq!(real_width(-7.0, None), "-7.0e0");
        // the Abaqus flavour keeps every digit
        assert_eq!(
            real_width(0.15000000000000002, None),
            "1.5000000000000002e-1"
        );
    }
}
