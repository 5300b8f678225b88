//! The space-station family.
//!
//! * **Backbone**: a square-section truss along x, centred on the origin:
//!   sections `i = 0..=bays` at `x_i = −L/2 + i · bay_length`, four
//!   corners per section at `(y, z) = (±w/2, ±w/2)`. Members: four
//!   longerons per bay, one diagonal per face per bay (alternating), a
//!   batten ring and one batten diagonal per section. All members are
//!   Euler–Bernoulli frames (pipe sections).
//! * **Modules**: pressurised cylinders (pipe section + contents mass per
//!   length) along the outward normal of a bay face, hung from the face's
//!   four corners by struts.
//! * **Wings** (solar arrays) and **radiators**: ladders of two masts with
//!   rungs; wings root at the two corners of a backbone end face, radiators
//!   at one corner of a face at both ends of a bay. Blanket / panel mass is
//!   non-structural mass on the masts.
//! * **Docking masses**: point masses on a node set; **supports**: fixed
//!   directions on a node set (free-free by default).
//!
//! Every member is split into `refine` frame elements, so DOF scales as
//! `≈ 6 · refine · members` while the geometry stays the same; with
//! `element_size = h` a member of length `L` gets `max(refine, ⌈L/h⌉)`
//! elements instead, which keeps every element near `h` long. That
//! matters for conditioning: the rigid-body modes of a free-floating
//! model are zero only to `≈ eps · tr K / tr M`, and `tr K / tr M` grows
//! like `h⁻⁴` for the shortest frame element `h`.
//!
//! Node sets (indices into `Mesh::nodes`): `backbone_end_a`,
//! `backbone_end_b` (4 corners at x = ∓L/2), `backbone_mid` (corners of
//! section `bays/2`), `backbone` (all section corners); for each module
//! NAME (default `module1`, …) `NAME_root`, `NAME_end`; for each wing
//! (`wing1`, …) and radiator (`radiator1`, …) `NAME_root` (2 root nodes),
//! `NAME_tip` (2 tip nodes).
use std::collections::HashMap;
use std::ops::Range;

use dashpot_core::Direction;
use toml::Spanned;

use crate::error::Result;
use crate::mesh::{
    BeamShape, Element, ElementKind, Material, Mesh, Node, PointMass, Section, Support,
};
use crate::spec::{Ctx, StationSpec, TubeSpec};

/// A pipe: outer radius `r`, wall `t`. `A = π(r² − r_i²)`,
/// `I = π(r⁴ − r_i⁴)/4`, `J = 2I`.
#[derive(Copy, Clone, Debug)]
struct Tube {
    r: f64,
    t: f64,
}

impl Tube {
    fn props(&self) -> (f64, f64, f64) {
        let ri = self.r - self.t;
        let a = std::f64::consts::PI * (self.r * self.r - ri * ri);
        let i = std::f64::consts::PI * (self.r.powi(4) - ri.powi(4)) / 4.0;
        (a, i, 2.0 * i)
    }
}

fn tube(ctx: &Ctx<'_>, spec: Option<&TubeSpec>, default: Tube, what: &str) -> Result<Tube> {
    let Some(s) = spec else { return Ok(default) };
    let r = ctx.pos(&s.radius, &format!("{what}.radius"))?;
    let t = ctx.pos(&s.thickness, &format!("{what}.thickness"))?;
    if t > r {
        return Err(ctx.err(
            s.thickness.span(),
            format!("{what}.thickness = {t} exceeds the radius {r}"),
        ));
    }
    Ok(Tube { r, t })
}

/// Outward normal and the two corner indices of a face.
fn face(ctx: &Ctx<'_>, side: &Spanned<String>) -> Result<([f64; 3], [usize; 2])> {
    // corners: 0 (+,+), 1 (−,+), 2 (−,−), 3 (+,−) in (y, z)
    match side.get_ref().trim() {
        "+z" | "z" => Ok(([0.0, 0.0, 1.0], [0, 1])),
        "-y" => Ok(([0.0, -1.0, 0.0], [1, 2])),
        "-z" => Ok(([0.0, 0.0, -1.0], [2, 3])),
        "+y" | "y" => Ok(([0.0, 1.0, 0.0], [3, 0])),
        other => Err(ctx.err(
            side.span(),
            format!("side = \"{other}\": expected \"+y\", \"-y\", \"+z\" or \"-z\""),
        )),
    }
}

struct Builder {
    mesh: Mesh,
    refine: usize,
    element_size: Option<f64>,
    sections: HashMap<(usize, u64, bool), usize>,
    tubes: Vec<Tube>,
}

fn add(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

impl Builder {
    fn node(&mut self, x: [f64; 3]) -> usize {
        let i = self.mesh.nodes.len();
        self.mesh.nodes.push(Node {
            id: i as u64 + 1,
            x,
        });
        i
    }

    fn tube(&mut self, t: Tube) -> usize {
        self.tubes.push(t);
        self.tubes.len() - 1
    }

    /// The beam section of tube `ti` with non-structural mass `mu`,
    /// oriented by global z (or x when the axis is nearly along z).
    fn section(&mut self, ti: usize, mu: f64, axis: [f64; 3]) -> usize {
        let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let use_x = axis[2].abs() > 0.9 * len;
        let key = (ti, mu.to_bits(), use_x);
        if let Some(&s) = self.sections.get(&key) {
            return s;
        }
        let t = self.tubes[ti];
        let (area, i, j) = t.props();
        self.mesh.sections.push(Section::Beam {
            material: 0,
            area,
            iy: i,
            iz: i,
            j,
            orientation: if use_x {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 0.0, 1.0]
            },
            mass_per_length: mu,
            shape: BeamShape::Pipe { r: t.r, t: t.t },
        });
        let s = self.mesh.sections.len() - 1;
        self.sections.insert(key, s);
        s
    }

    /// Elements along a member of length `len`:
    /// `max(refine, ⌈len / element_size⌉)`.
    fn divisions(&self, len: f64) -> usize {
        match self.element_size {
            Some(h) => self.refine.max((len / h).ceil() as usize),
            None => self.refine,
        }
    }

    /// A member from node `a` to node `b` split into
    /// [`Builder::divisions`] frames; returns the nodes along it (ends
    /// included).
    fn member(&mut self, a: usize, b: usize, ti: usize, mu: f64) -> Vec<usize> {
        let (xa, xb) = (self.mesh.nodes[a].x, self.mesh.nodes[b].x);
        let axis = [xb[0] - xa[0], xb[1] - xa[1], xb[2] - xa[2]];
        let sec = self.section(ti, mu, axis);
        let len = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let parts = self.divisions(len);
        let mut chain = vec![a];
        for k in 1..parts {
            let s = k as f64 / parts as f64;
            let n = self.node(add(xa, axis, s));
            chain.push(n);
        }
        chain.push(b);
        for w in chain.windows(2) {
            let id = self.mesh.elements.len() as u64 + 1;
            self.mesh.elements.push(Element {
                id,
                kind: ElementKind::Frame3d2,
                nodes: [w[0], w[1]],
                section: sec,
            });
        }
        chain
    }

    /// A ladder from roots `r0`, `r1` along `dir` (unit) over `length`,
    /// `panels` rungs; returns the two tip nodes.
    #[allow(clippy::too_many_arguments)]
    fn ladder(
        &mut self,
        r0: usize,
        r1: usize,
        dir: [f64; 3],
        length: f64,
        panels: usize,
        ti: usize,
        mu: f64,
    ) -> [usize; 2] {
        let mut prev = [r0, r1];
        for p in 1..=panels {
            let s = length * p as f64 / panels as f64;
            let n0 = self.node(add(self.mesh.nodes[r0].x, dir, s));
            let n1 = self.node(add(self.mesh.nodes[r1].x, dir, s));
            self.member(prev[0], n0, ti, mu);
            self.member(prev[1], n1, ti, mu);
            self.member(n0, n1, ti, 0.0);
            prev = [n0, n1];
        }
        prev
    }

    /// A [`Builder::ladder`] carrying `mass` (kg) spread over its two
    /// masts, with node sets `NAME_root` and `NAME_tip` (2 nodes each).
    #[allow(clippy::too_many_arguments)]
    fn named_ladder(
        &mut self,
        name: &str,
        roots: [usize; 2],
        dir: [f64; 3],
        length: f64,
        panels: usize,
        ti: usize,
        mass: f64,
    ) {
        let tips = self.ladder(
            roots[0],
            roots[1],
            dir,
            length,
            panels,
            ti,
            mass / (2.0 * length),
        );
        let sets = &mut self.mesh.node_sets;
        sets.insert(format!("{name}_root"), roots.to_vec());
        sets.insert(format!("{name}_tip"), tips.to_vec());
    }
}

fn name_of(
    ctx: &Ctx<'_>,
    name: &Option<Spanned<String>>,
    default: String,
    taken: &Mesh,
) -> Result<String> {
    match name {
        None => Ok(default),
        Some(n) => {
            let s = n.get_ref().trim().to_string();
            if s.is_empty() || !s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(ctx.err(
                    n.span(),
                    format!("name = \"{s}\": use letters, digits and '_'"),
                ));
            }
            if taken
                .node_sets
                .keys()
                .any(|k| k.starts_with(&format!("{s}_")))
            {
                return Err(ctx.err(n.span(), format!("name = \"{s}\" is used twice")));
            }
            Ok(s)
        }
    }
}

/// The largest model a spec may generate, in DOF (6 per node): about
/// 5·10⁷, i.e. ≈ 8.3·10⁶ nodes. Beyond it the mesh alone takes gigabytes
/// and the matrices many more; the spec is refused before anything is
/// allocated (documented in `models/README.md`).
pub const MAX_GENERATED_DOF: f64 = 5.0e7;

/// Node count of the station, estimated in floating point from the
/// (validated) backbone values and the raw item values (an invalid item
/// value counts as its default; it is reported later). Returns the total
/// and, for the message, the span and key of the largest contribution.
fn estimate_nodes(
    spec: &StationSpec,
    bays: usize,
    bay: f64,
    w: f64,
    refine: usize,
    element_size: Option<f64>,
) -> (f64, Range<usize>, &'static str) {
    let refine_f = refine as f64;
    // interior nodes of one member of length `len`
    let interior = |len: f64| -> f64 {
        let parts = match element_size {
            Some(h) => refine_f.max((len / h).ceil()),
            None => refine_f,
        };
        (parts - 1.0).max(0.0)
    };
    let valid = |v: f64, default: f64| if v > 0.0 && v.is_finite() { v } else { default };
    let count = |v: &Option<Spanned<usize>>, default: usize| -> f64 {
        v.as_ref()
            .map(|c| *c.get_ref())
            .filter(|&c| c >= 1)
            .unwrap_or(default) as f64
    };
    let nb = bays as f64;
    let diag = (bay * bay + w * w).sqrt();
    // corners, and per section 4 battens + 1 batten diagonal, per bay 4
    // longerons + 4 face diagonals
    let backbone = 4.0 * (nb + 1.0)
        + (nb + 1.0) * (4.0 * interior(w) + interior(w * std::f64::consts::SQRT_2))
        + nb * 4.0 * (interior(bay) + interior(diag));
    let backbone_key = match (&spec.element_size, &spec.refine) {
        (Some(h), _) if interior(bay.max(diag)) >= refine_f => (h.span(), "element_size"),
        (_, Some(r)) if refine > 1 => (r.span(), "refine"),
        _ => (spec.bays.span(), "bays"),
    };
    let mut total = backbone;
    let mut worst = (backbone, backbone_key.0, backbone_key.1);
    let mut consider = |n: f64, span: Range<usize>, key: &'static str| {
        total += n;
        if n > worst.0 {
            worst = (n, span, key);
        }
    };
    for m in &spec.module {
        let segments = count(&m.segments, 4);
        let length = valid(*m.length.get_ref(), 1.0);
        let standoff = m
            .standoff
            .as_ref()
            .map_or(1.0, |s| valid(*s.get_ref(), 1.0));
        let strut = (bay * bay / 4.0 + w * w / 4.0 + standoff * standoff).sqrt();
        let n = 1.0 + 4.0 * interior(strut) + segments * (1.0 + interior(length / segments));
        let span = m.segments.as_ref().map_or(m.length.span(), |s| s.span());
        consider(n, span, "segments");
    }
    let ladders = spec
        .wing
        .iter()
        .map(|l| (&l.panels, &l.length, 6, w))
        .chain(spec.radiator.iter().map(|l| (&l.panels, &l.length, 3, bay)));
    for (panels, length_key, default, rung) in ladders {
        let p = count(panels, default);
        let length = valid(*length_key.get_ref(), 1.0);
        let n = p * (2.0 + 2.0 * interior(length / p) + interior(rung));
        let span = panels.as_ref().map_or(length_key.span(), |s| s.span());
        consider(n, span, "panels");
    }
    (total, worst.1, worst.2)
}

pub(crate) fn generate(ctx: &Ctx<'_>, spec: &StationSpec) -> Result<Mesh> {
    let bays = ctx.count(&spec.bays, "bays")?;
    let bay = ctx.pos(&spec.bay_length, "bay_length")?;
    let w = ctx.pos(&spec.width, "width")?;
    let refine = match &spec.refine {
        Some(r) => ctx.count(r, "refine")?,
        None => 1,
    };
    let element_size = match &spec.element_size {
        Some(h) => Some(ctx.pos(h, "element_size")?),
        None => None,
    };
    let (nodes, span, key) = estimate_nodes(spec, bays, bay, w, refine, element_size);
    let dof = 6.0 * nodes;
    if dof.is_nan() || dof > MAX_GENERATED_DOF {
        return Err(ctx.err(
            span,
            format!(
                "{key}: the station would have about {dof:.3e} DOF ({nodes:.3e} nodes), more than the limit of {MAX_GENERATED_DOF:.0e} DOF a spec may generate"
            ),
        ));
    }
    let material = match &spec.material {
        None => Material {
            name: "aluminium".into(),
            youngs_modulus: 70e9,
            poisson_ratio: 0.33,
            density: 2700.0,
        },
        Some(m) => {
            let nu = *m.poisson_ratio.get_ref();
            if !(-1.0 < nu && nu < 0.5) {
                return Err(ctx.err(
                    m.poisson_ratio.span(),
                    format!("poisson_ratio = {nu} must lie in (-1, 0.5)"),
                ));
            }
            Material {
                name: "material".into(),
                youngs_modulus: {
                    let e = ctx.pos(&m.youngs_modulus, "youngs_modulus")?;
                    if e > crate::MAX_MODULUS {
                        return Err(ctx.err(
                            m.youngs_modulus.span(),
                            format!("youngs_modulus = {e:e} exceeds {:e} Pa (no material is that stiff; K would overflow)", crate::MAX_MODULUS),
                        ));
                    }
                    e
                },
                poisson_ratio: nu,
                density: ctx.nonneg(&m.density, "density")?,
            }
        }
    };
    let mut b = Builder {
        mesh: Mesh::default(),
        refine,
        element_size,
        sections: HashMap::new(),
        tubes: Vec::new(),
    };
    b.mesh.materials.push(material);
    let bb_tube = tube(
        ctx,
        spec.backbone_tube.as_ref(),
        Tube { r: 0.1, t: 0.004 },
        "backbone_tube",
    )?;
    let bb = b.tube(bb_tube);

    // backbone sections
    let h = w / 2.0;
    let x0 = -0.5 * bays as f64 * bay;
    let corner_yz = [(h, h), (-h, h), (-h, -h), (h, -h)];
    let mut corners: Vec<[usize; 4]> = Vec::with_capacity(bays + 1);
    for i in 0..=bays {
        let x = x0 + i as f64 * bay;
        let c = corner_yz.map(|(y, z)| b.node([x, y, z]));
        corners.push(c);
    }
    for i in 0..=bays {
        let c = corners[i];
        for k in 0..4 {
            b.member(c[k], c[(k + 1) % 4], bb, 0.0);
        }
        b.member(c[0], c[2], bb, 0.0);
        if i < bays {
            let d = corners[i + 1];
            for k in 0..4 {
                b.member(c[k], d[k], bb, 0.0);
                let k1 = (k + 1) % 4;
                if i % 2 == 0 {
                    b.member(c[k], d[k1], bb, 0.0);
                } else {
                    b.member(c[k1], d[k], bb, 0.0);
                }
            }
        }
    }
    b.mesh
        .node_sets
        .insert("backbone_end_a".into(), corners[0].to_vec());
    b.mesh
        .node_sets
        .insert("backbone_end_b".into(), corners[bays].to_vec());
    b.mesh
        .node_sets
        .insert("backbone_mid".into(), corners[bays / 2].to_vec());
    b.mesh.node_sets.insert(
        "backbone".into(),
        corners.iter().flatten().copied().collect(),
    );

    let bay_ref = |v: &Spanned<usize>| -> Result<usize> {
        let k = *v.get_ref();
        if k >= 1 && k <= bays {
            Ok(k)
        } else {
            Err(ctx.err(v.span(), format!("bay = {k}: bays are numbered 1..={bays}")))
        }
    };

    for (m, ms) in spec.module.iter().enumerate() {
        let name = name_of(ctx, &ms.name, format!("module{}", m + 1), &b.mesh)?;
        let k = bay_ref(&ms.bay)?;
        let (normal, fc) = face(ctx, &ms.side)?;
        let length = ctx.pos(&ms.length, "length")?;
        let r = ctx.pos(&ms.radius, "radius")?;
        let t = ctx.pos(&ms.thickness, "thickness")?;
        if t > r {
            return Err(ctx.err(
                ms.thickness.span(),
                format!("thickness = {t} exceeds the radius {r}"),
            ));
        }
        let contents = match &ms.contents_mass {
            Some(v) => ctx.nonneg(v, "contents_mass")?,
            None => 0.0,
        };
        let segments = match &ms.segments {
            Some(v) => ctx.count(v, "segments")?,
            None => 4,
        };
        let standoff = match &ms.standoff {
            Some(v) => ctx.pos(v, "standoff")?,
            None => 1.0,
        };
        let quad = [
            corners[k - 1][fc[0]],
            corners[k - 1][fc[1]],
            corners[k][fc[1]],
            corners[k][fc[0]],
        ];
        let mut centre = [0.0; 3];
        for &q in &quad {
            centre = add(centre, b.mesh.nodes[q].x, 0.25);
        }
        let root = b.node(add(centre, normal, standoff));
        for &q in &quad {
            b.member(root, q, bb, 0.0);
        }
        let mt = b.tube(Tube { r, t });
        let mu = contents / length;
        let mut prev = root;
        for s in 1..=segments {
            let n = b.node(add(
                b.mesh.nodes[root].x,
                normal,
                length * s as f64 / segments as f64,
            ));
            b.member(prev, n, mt, mu);
            prev = n;
        }
        b.mesh.node_sets.insert(format!("{name}_root"), vec![root]);
        b.mesh.node_sets.insert(format!("{name}_end"), vec![prev]);
    }

    for (m, ws) in spec.wing.iter().enumerate() {
        let name = name_of(ctx, &ws.name, format!("wing{}", m + 1), &b.mesh)?;
        let end = match ws.end.get_ref().trim() {
            "a" | "A" => 0,
            "b" | "B" => bays,
            other => {
                return Err(ctx.err(
                    ws.end.span(),
                    format!("end = \"{other}\": expected \"a\" or \"b\""),
                ))
            }
        };
        let (normal, fc) = face(ctx, &ws.side)?;
        let length = ctx.pos(&ws.length, "length")?;
        let panels = match &ws.panels {
            Some(v) => ctx.count(v, "panels")?,
            None => 6,
        };
        let blanket = match &ws.blanket_mass {
            Some(v) => ctx.nonneg(v, "blanket_mass")?,
            None => 0.0,
        };
        let mast = tube(ctx, ws.mast.as_ref(), Tube { r: 0.06, t: 0.002 }, "mast")?;
        let ti = b.tube(mast);
        let roots = [corners[end][fc[0]], corners[end][fc[1]]];
        b.named_ladder(&name, roots, normal, length, panels, ti, blanket);
    }

    for (m, rs) in spec.radiator.iter().enumerate() {
        let name = name_of(ctx, &rs.name, format!("radiator{}", m + 1), &b.mesh)?;
        let k = bay_ref(&rs.bay)?;
        let (normal, fc) = face(ctx, &rs.side)?;
        let length = ctx.pos(&rs.length, "length")?;
        let panels = match &rs.panels {
            Some(v) => ctx.count(v, "panels")?,
            None => 3,
        };
        let panel_mass = match &rs.panel_mass {
            Some(v) => ctx.nonneg(v, "panel_mass")?,
            None => 0.0,
        };
        let mast = tube(ctx, rs.mast.as_ref(), Tube { r: 0.05, t: 0.002 }, "mast")?;
        let ti = b.tube(mast);
        let roots = [corners[k - 1][fc[0]], corners[k][fc[0]]];
        b.named_ladder(&name, roots, normal, length, panels, ti, panel_mass);
    }

    let set = |mesh: &Mesh, at: &Spanned<String>| -> Result<Vec<usize>> {
        let name = at.get_ref().trim();
        mesh.node_sets.get(name).cloned().ok_or_else(|| {
            let known: Vec<&str> = mesh.node_sets.keys().map(String::as_str).collect();
            ctx.err(
                at.span(),
                format!(
                    "at = \"{name}\": undefined node set (known: {})",
                    known.join(", ")
                ),
            )
        })
    };
    for d in &spec.docking {
        let nodes = set(&b.mesh, &d.at)?;
        let mass = ctx.nonneg(&d.mass, "mass")?;
        let inertia = match &d.inertia {
            Some(j) => {
                let v = *j.get_ref();
                if v.iter().any(|x| !(*x >= 0.0 && x.is_finite())) {
                    return Err(ctx.err(j.span(), format!("inertia = {v:?} must be non-negative")));
                }
                Some(v.map(|x| x / nodes.len() as f64))
            }
            None => None,
        };
        for &n in &nodes {
            b.mesh.point_masses.push(PointMass {
                node: n,
                mass: mass / nodes.len() as f64,
                inertia,
            });
        }
    }
    for s in &spec.support {
        let nodes = set(&b.mesh, &s.at)?;
        let dirs = match &s.dirs {
            None => Direction::ALL.to_vec(),
            Some(list) => list
                .iter()
                .map(|d| {
                    Direction::parse(d.get_ref()).ok_or_else(|| {
                        ctx.err(
                            d.span(),
                            format!("dirs: \"{}\" is not ux, uy, uz, rx, ry or rz", d.get_ref()),
                        )
                    })
                })
                .collect::<Result<_>>()?,
        };
        for &n in &nodes {
            b.mesh.supports.push(Support {
                node: n,
                dirs: dirs.clone(),
            });
        }
    }
    Ok(b.mesh)
}

#[cfg(test)]
mod tests {
    use crate::spec::parse_spec;

    /// The size estimate follows the generator (it guards the DOF limit).
    #[test]
    fn node_estimate_matches_the_generated_mesh() {
        for name in ["station_small", "station_medium", "station_large"] {
            let path = format!("{}/../../models/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let text = std::fs::read_to_string(&path).unwrap();
            let spec: crate::spec::SpecFile = toml::from_str(&text).unwrap();
            let s = spec.station.as_ref().unwrap();
            let refine = s.refine.as_ref().map_or(1, |r| *r.get_ref());
            let h = s.element_size.as_ref().map(|h| *h.get_ref());
            let (est, _, _) = super::estimate_nodes(
                s,
                *s.bays.get_ref(),
                *s.bay_length.get_ref(),
                *s.width.get_ref(),
                refine,
                h,
            );
            if name == "station_large" {
                // 1e6 DOF: generating it here is too slow for a unit test
                assert!(
                    (6.0 * est - 1_003_506.0).abs() < 0.01 * 1_003_506.0,
                    "{est}"
                );
                continue;
            }
            let mesh = parse_spec(&text, &path).unwrap();
            let n = mesh.nodes.len() as f64;
            assert!(
                (est - n).abs() <= 0.01 * n,
                "{name}: estimate {est}, {n} nodes"
            );
        }
    }
}
