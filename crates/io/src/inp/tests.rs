use dashpot_core::Direction;
use dashpot_fem::{
    BeamShape, Discrete, Element, ElementKind, MassFormulation, Material, Mesh, Node, PointMass,
    Rayleigh, Section, Support,
};

use super::*;

const DECK: &str = "\
*Heading
 frame with everything
** comment line
*NODE, NSET=ALL
1, 0., 0., 0.
2, 2.0, 0, 0
3, 2.0, 1.5D0, 0
4, 0, 1.5, 0.
*Element, type=B31, elset=Beams
10, 1,
 2
11, 2, 3
*ELEMENT, TYPE=T3D2, ELSET=BRACE
12, 1, 3
*ELEMENT, TYPE=B31, ELSET=GEN
13, 3, 4
*ELEMENT, TYPE=MASS, ELSET=TIP
20, 3
*ELEMENT, TYPE=ROTARYI, ELSET=TIPROT
21, 3
*ELEMENT, TYPE=SPRING1, ELSET=GROUND
30, 4
*ELEMENT, TYPE=DASHPOTA, ELSET=DAMPER
31, 4, 1
*ELSET, ELSET=GEN2, GENERATE
10, 13, 3
*NSET, NSET=ENDS
1, 4
*Material, Name=Steel
*Elastic
2.1e11, 0.3
*Density
7850.
*DAMPING, ALPHA=0.5, BETA=1e-4
*BEAM SECTION, ELSET=BEAMS, MATERIAL=STEEL, SECTION=PIPE, LUMPED=NO
0.05, 0.004
0., 0., 1.
*SOLID SECTION, ELSET=brace, MATERIAL=steel
3.0e-4
*BEAM GENERAL SECTION, ELSET=GEN, SECTION=GENERAL, DENSITY=2700
1e-3, 2e-7, 0, 3e-7, 4e-7
0, 0, 1
7e10, 2.6e10
*NONSTRUCTURAL MASS, ELSET=GEN, UNITS=MASS PER LENGTH
1.25
*MASS, ELSET=TIP
12.5
*ROTARY INERTIA, ELSET=TIPROT
1., 2., 3.
*SPRING, ELSET=GROUND
2
1.0e5
*DASHPOT, ELSET=DAMPER

20.
*BOUNDARY
1, ENCASTRE
ENDS, 3
*STEP
*FREQUENCY
5
*END STEP
";

#[test]
fn reads_every_supported_card() {
    let (mesh, warnings) = parse_inp(DECK, "frame.inp").unwrap();
    assert_eq!(mesh.nodes.len(), 4);
    assert_eq!(mesh.nodes[2].x, [2.0, 1.5, 0.0]);
    assert_eq!(mesh.elements.len(), 4);
    assert_eq!(mesh.elements[0].nodes, [0, 1], "continued element line");
    assert_eq!(mesh.elements[2].kind, ElementKind::Truss3d2);
    // pipe: exact thick-wall formulas
    let (a, i) = {
        let ri: f64 = 0.046;
        (
            std::f64::consts::PI * (0.0025 - ri * ri),
            std::f64::consts::PI * (0.05f64.powi(4) - ri.powi(4)) / 4.0,
        )
    };
    match &mesh.sections[mesh.elements[0].section] {
        Section::Beam {
            area,
            iy,
            iz,
            j,
            orientation,
            shape,
            material,
            ..
        } => {
            assert!(
                (area - a).abs() < 1e-15 && (iy - i).abs() < 1e-18 && iz == iy && *j == 2.0 * iy
            );
            assert_eq!(*orientation, [0.0, 0.0, 1.0]);
            assert_eq!(*shape, BeamShape::Pipe { r: 0.05, t: 0.004 });
            assert_eq!(mesh.materials[*material].name, "Steel");
        }
        s => panic!("{s:?}"),
    }
    match &mesh.sections[mesh.elements[3].section] {
        Section::Beam {
            area,
            iy,
            iz,
            j,
            mass_per_length,
            material,
            ..
        } => {
            assert_eq!(
                (*area, *iy, *iz, *j, *mass_per_length),
                (1e-3, 2e-7, 3e-7, 4e-7, 1.25)
            );
            let m = &mesh.materials[*material];
            assert_eq!((m.youngs_modulus, m.density), (7e10, 2700.0));
            assert!((m.shear_modulus() - 2.6e10).abs() < 1e-3);
        }
        s => panic!("{s:?}"),
    }
    assert_eq!(
        mesh.sections[mesh.elements[2].section],
        Section::Truss {
            material: 0,
            area: 3e-4,
            mass_per_length: 0.0
        }
    );
    assert_eq!(
        mesh.point_masses,
        vec![PointMass {
            node: 2,
            mass: 12.5,
            inertia: Some([1.0, 2.0, 3.0])
        }]
    );
    assert_eq!(
        mesh.discretes,
        vec![
            Discrete {
                a: 3,
                b: None,
                dir: Direction::Uy,
                stiffness: 1e5,
                damping: 0.0
            },
            // DASHPOTA from node 4 (0, 1.5, 0) to node 1 (0, 0, 0): along y
            Discrete {
                a: 3,
                b: Some(0),
                dir: Direction::Uy,
                stiffness: 0.0,
                damping: 20.0
            },
        ]
    );
    assert_eq!(
        mesh.rayleigh,
        Some(Rayleigh {
            alpha: 0.5,
            beta: 1e-4
        }),
        "{:?}",
        mesh.materials
    );
    assert_eq!(mesh.mass, MassFormulation::Consistent);
    assert_eq!(mesh.element_sets["GEN2"], vec![0, 3]);
    assert_eq!(mesh.node_sets["ENDS"], vec![0, 3]);
    assert_eq!(
        mesh.supports,
        vec![
            Support {
                node: 0,
                dirs: Direction::ALL.to_vec()
            },
            Support {
                node: 3,
                dirs: vec![Direction::Uz]
            },
        ]
    );
    // *HEADING, *STEP, *FREQUENCY, *END STEP describe the analysis: one
    // log line, no warning (before, a warning each)
    assert!(warnings.is_empty(), "{warnings:?}");
}

/// A load is skipped with a warning at its line (a user may expect it to
/// act); the analysis cards around it are not warned about.
#[test]
fn loads_are_warned_about_and_analysis_cards_are_not() {
    let deck = format!(
        "{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n\
         *STEP\n*STATIC\n*CLOAD\n2, 1, 10.0\n*NODE PRINT\nU\n*END STEP\n"
    );
    let (_, warnings) = parse_inp(&deck, "load.inp").unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert_eq!(warnings[0].line, 15);
    assert!(
        warnings[0].message.starts_with("*CLOAD ignored"),
        "{warnings:?}"
    );
}

fn mesh() -> Mesh {
    let mut m = Mesh::default();
    for (i, x) in [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 1.0],
        [3.0, 0.0, 0.0],
    ]
    .into_iter()
    .enumerate()
    {
        m.nodes.push(Node {
            id: 100 + i as u64,
            x,
        });
    }
    m.materials.push(Material {
        name: "Al-7075".into(),
        youngs_modulus: 71.7e9,
        poisson_ratio: 0.33,
        density: 2810.0,
    });
    m.materials.push(Material {
        name: "unused".into(),
        youngs_modulus: 1.0,
        poisson_ratio: 0.0,
        density: 1.0,
    });
    m.sections.push(Section::Truss {
        material: 0,
        area: 1.0 / 3.0 * 1e-3,
        mass_per_length: 0.7,
    });
    m.sections.push(Section::Beam {
        material: 0,
        area: 0.02,
        iy: 1.0 / 3.0 * 1e-5,
        iz: 2e-5,
        j: 3e-5,
        orientation: [0.0, 0.3, 1.0],
        mass_per_length: 0.0,
        shape: BeamShape::General,
    });
    let (a, iy, iz, j) = sections::shape_properties(&BeamShape::Rect { a: 0.1, b: 0.03 }).unwrap();
    m.sections.push(Section::Beam {
        material: 0,
        area: a,
        iy,
        iz,
        j,
        orientation: [0.0, 0.0, 1.0],
        mass_per_length: 2.5,
        shape: BeamShape::Rect { a: 0.1, b: 0.03 },
    });
    // a "pipe" whose properties are not the pipe's: written as general
    m.sections.push(Section::Beam {
        material: 0,
        area: 1e-3,
        iy: 1e-6,
        iz: 1e-6,
        j: 2e-6,
        orientation: [1.0, 0.0, 0.0],
        mass_per_length: 0.0,
        shape: BeamShape::Pipe { r: 0.1, t: 0.01 },
    });
    m.elements.push(Element {
        id: 7,
        kind: ElementKind::Truss3d2,
        nodes: [0, 1],
        section: 0,
    });
    m.elements.push(Element {
        id: 8,
        kind: ElementKind::Frame3d2,
        nodes: [1, 2],
        section: 1,
    });
    m.elements.push(Element {
        id: 9,
        kind: ElementKind::Frame3d2,
        nodes: [2, 3],
        section: 2,
    });
    m.elements.push(Element {
        id: 3,
        kind: ElementKind::Frame3d2,
        nodes: [3, 0],
        section: 3,
    });
    m.point_masses.push(PointMass {
        node: 2,
        mass: 4.0,
        inertia: Some([0.1, 0.2, 0.3]),
    });
    m.point_masses.push(PointMass {
        node: 3,
        mass: 4.0,
        inertia: None,
    });
    m.discretes.push(Discrete {
        a: 4,
        b: Some(1),
        dir: Direction::Ux,
        stiffness: 1e4,
        damping: 3.0,
    });
    m.discretes.push(Discrete {
        a: 4,
        b: None,
        dir: Direction::Ux,
        stiffness: 5e3,
        damping: 0.0,
    });
    m.point_masses.push(PointMass {
        node: 4,
        mass: 2.0,
        inertia: None,
    });
    m.supports.push(Support {
        node: 0,
        dirs: vec![Direction::Ux, Direction::Uy, Direction::Uz, Direction::Rz],
    });
    m.node_sets.insert("tips".into(), vec![2, 3]);
    m.element_sets.insert("frames".into(), vec![1, 2, 3]);
    m.mass = MassFormulation::Lumped;
    m.rayleigh = Some(Rayleigh {
        alpha: 0.01,
        beta: 0.0,
    });
    m
}

#[test]
fn write_then_read_gives_the_same_mesh() {
    let m = mesh();
    let text = write_inp(&m, &InpWriteOptions::default(), "m.inp").unwrap();
    let (r, warnings) = parse_inp(&text, "m.inp").unwrap();
    assert_eq!(r.nodes, m.nodes);
    assert_eq!(r.mass, m.mass);
    assert_eq!(r.rayleigh, m.rayleigh);
    assert_eq!(r.node_sets, m.node_sets);
    assert_eq!(r.element_sets, m.element_sets);
    assert_eq!(r.point_masses, m.point_masses);
    assert_eq!(r.discretes, m.discretes);
    // node 4 has only ux (springs): uy, uz are fixed in the deck
    let extra: Vec<_> = r.supports.iter().filter(|s| s.node == 4).collect();
    assert_eq!(extra.len(), 1);
    assert_eq!(extra[0].dirs, vec![Direction::Uy, Direction::Uz]);
    assert_eq!(r.supports[0], m.supports[0]);
    // elements come back grouped by section, same ids, nodes and properties
    assert_eq!(r.elements.len(), m.elements.len());
    for e in &m.elements {
        let f = r.elements.iter().find(|f| f.id == e.id).unwrap();
        assert_eq!((f.kind, f.nodes), (e.kind, e.nodes));
        let (s0, s1) = (&m.sections[e.section], &r.sections[f.section]);
        match (s0, s1) {
            (
                Section::Beam {
                    area,
                    iy,
                    iz,
                    j,
                    orientation,
                    mass_per_length,
                    material,
                    ..
                },
                Section::Beam {
                    area: a1,
                    iy: y1,
                    iz: z1,
                    j: j1,
                    orientation: o1,
                    mass_per_length: mu1,
                    material: m1,
                    ..
                },
            ) => {
                assert_eq!(
                    (area, iy, iz, j, orientation, mass_per_length),
                    (a1, y1, z1, j1, o1, mu1)
                );
                let (ma, mb) = (&m.materials[*material], &r.materials[*m1]);
                assert_eq!(
                    (ma.youngs_modulus, ma.density),
                    (mb.youngs_modulus, mb.density)
                );
                assert!(
                    (ma.shear_modulus() - mb.shear_modulus()).abs() <= 1e-15 * ma.shear_modulus()
                );
            }
            (a, b) => assert_eq!(a, b),
        }
    }
    // the rect keeps its shape; the inconsistent pipe became general
    let shape_of =
        |id: u64| match &r.sections[r.elements.iter().find(|f| f.id == id).unwrap().section] {
            Section::Beam { shape, .. } => shape.clone(),
            _ => panic!(),
        };
    assert_eq!(shape_of(9), BeamShape::Rect { a: 0.1, b: 0.03 });
    assert_eq!(shape_of(3), BeamShape::General);
    assert!(text.contains("*FREQUENCY\n"));
    assert_eq!(
        warnings
            .iter()
            .filter(|w| !w.message.contains("STEP")
                && !w.message.contains("FREQUENCY")
                && !w.message.contains("HEADING")
                && !w.message.contains("NODE FILE"))
            .count(),
        0,
        "{warnings:?}"
    );
}

#[test]
fn export_refuses_what_a_deck_cannot_name() {
    let mut m = mesh();
    m.node_sets.insert("has space".into(), vec![0]);
    let e = write_inp(&m, &InpWriteOptions::default(), "x.inp").unwrap_err();
    assert!(e.to_string().contains("has space"), "{e}");
    let mut m = mesh();
    m.node_sets.insert("TIPS".into(), vec![0]);
    let e = write_inp(&m, &InpWriteOptions::default(), "x.inp").unwrap_err();
    assert!(e.to_string().contains("case-insensitive"), "{e}");
    let mut m = mesh();
    m.elements[0].section = 1; // a truss with a beam section
    let e = write_inp(&m, &InpWriteOptions::default(), "x.inp").unwrap_err();
    assert!(e.to_string().contains("element 7"), "{e}");
}

/// `(deck, expected line, expected text)`.
fn bad(deck: &str, line: usize, text: &str) {
    let err = parse_inp(deck, "bad.inp").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with(&format!("bad.inp:{line}:")),
        "want line {line}: {msg}"
    );
    assert!(msg.contains(text), "want '{text}': {msg}");
    assert_eq!(err.line(), Some(line));
}

const HEAD: &str =
    "*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n*MATERIAL, NAME=M\n*ELASTIC\n1e9, 0.3\n*DENSITY\n1000\n";

#[test]
fn bad_decks_name_file_and_line() {
    // malformed number (line 3)
    bad(
        "*NODE\n1, 0, 0, 0\n2, 1.0.0, 0, 0\n",
        3,
        "malformed number '1.0.0'",
    );
    // unknown element type: the keyword line
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=C3D8, ELSET=E\n1, 1, 2\n"),
        9,
        "TYPE=C3D8",
    );
    // undefined node: the element's line
    bad(&format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 9\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n"), 10, "undefined node 9");
    // zero length
    bad("*NODE\n1, 0, 0, 0\n2, 0, 0, 0\n*MATERIAL, NAME=M\n*ELASTIC\n1e9, 0.3\n*ELEMENT, TYPE=T3D2, ELSET=E\n7, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n", 8, "zero length");
    // missing section
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n"),
        10,
        "no section",
    );
    // physics-changing keyword
    bad(
        &format!("{HEAD}*EQUATION\n2\n1, 1, 1., 2, 1, -1.\n"),
        9,
        "*EQUATION",
    );
    bad(
        &format!("{HEAD}*SHELL SECTION, ELSET=E, MATERIAL=M\n0.01\n"),
        9,
        "*SHELL SECTION",
    );
    // undefined material and set
    bad(&format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=X\n1e-4\n"), 11, "undefined material 'X'");
    bad(&format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=F, MATERIAL=M\n1e-4\n"), 11, "undefined element set 'F'");
    // a section of the wrong kind
    bad(&format!("{HEAD}*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n"), 11, "element 1");
    // duplicate node
    bad(
        "*NODE\n1, 0, 0, 0\n1, 1, 0, 0\n",
        3,
        "node 1 is defined twice",
    );
    // beam section unsupported shape
    bad(&format!("{HEAD}*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n*BEAM SECTION, ELSET=E, MATERIAL=M, SECTION=I\n1, 2, 3\n"), 11, "SECTION=I");
    bad(
        &format!("{HEAD}*BOUNDARY\n7, 1, 3\n"),
        10,
        "undefined node 7",
    );
    bad("1, 2, 3\n", 1, "before the first keyword");
    bad(
        &format!("{HEAD}*NSET, NSET=S\n1, 5\n"),
        10,
        "undefined node 5",
    );
    bad("*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n*MATERIAL, NAME=M\n*DENSITY\n1\n*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n", 4, "no *ELASTIC");
}

/// More cards, each bad value at the line that carries it (these used to
/// surface only from assembly, without a line, or not at all).
#[test]
fn bad_values_name_the_data_line() {
    let truss = "*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n";
    let beam = "*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n";
    let material = |e: &str, nu: &str, rho: &str| {
        format!("*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n*MATERIAL, NAME=M\n*ELASTIC\n{e}, {nu}\n*DENSITY\n{rho}\n{truss}*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n")
    };
    bad(
        &material("-1e9", "0.3", "1000"),
        6,
        "Young's modulus = -1000000000 must be positive",
    );
    bad(
        &material("1e9", "0.6", "1000"),
        6,
        "Poisson's ratio ν = 0.6",
    );
    bad(
        &material("1e9", "0.3", "-5"),
        8,
        "density = -5 must be non-negative",
    );
    bad(
        &format!("{HEAD}{truss}*SOLID SECTION, ELSET=E, MATERIAL=M\n-1e-4\n"),
        12,
        "cross-section area = -0.0001 must be positive",
    );
    bad(
        &format!("{HEAD}{truss}*SOLID SECTION, ELSET=E, MATERIAL=M\n1e400\n"),
        12,
        "malformed number '1e400'",
    );
    bad(&format!("{HEAD}{beam}*BEAM GENERAL SECTION, ELSET=E, SECTION=GENERAL, DENSITY=1\n1e-3, 1e-6, 0., -1e-6, 2e-6\n0, 0, 1\n1e9, 4e8\n"), 12, "I22 = -0.000001 must be positive");
    bad(&format!("{HEAD}{beam}*BEAM GENERAL SECTION, ELSET=E, SECTION=GENERAL, DENSITY=1\n1e-3, 1e-6, 0., 1e-6, 2e-6\n0, 0, 1\n0, 4e8\n"), 14, "E = 0 must be positive");
    // n1 along the beam: the element's line
    bad(
        &format!(
            "{HEAD}{beam}*BEAM SECTION, ELSET=E, MATERIAL=M, SECTION=RECT\n0.1, 0.1\n2, 0, 0\n"
        ),
        10,
        "parallel to the element axis",
    );
    // lumped items
    let mass = |v: &str| format!("{HEAD}*ELEMENT, TYPE=MASS, ELSET=P\n5, 1\n*MASS, ELSET=P\n{v}\n");
    bad(&mass("-2."), 12, "mass = -2 must be non-negative");
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=MASS, ELSET=P\n5, 1\n*MASS, ELSET=Q\n2.\n"),
        11,
        "undefined element set 'Q'",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=MASS, ELSET=P\n5, 1\n"),
        10,
        "has no *MASS",
    );
    bad(
        &format!(
            "{HEAD}*ELEMENT, TYPE=ROTARYI, ELSET=R\n5, 1\n*ROTARY INERTIA, ELSET=R\n1., -1., 1.\n"
        ),
        12,
        "I22 = -1 must be non-negative",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=DASHPOT1, ELSET=D\n5, 1\n*DASHPOT, ELSET=D\n1\n-3.\n"),
        13,
        "damping coefficient = -3 must be non-negative",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=SPRING1, ELSET=S\n5, 1\n*SPRING, ELSET=S\n7\n1e3\n"),
        12,
        "degree of freedom 7 is not 1..6",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=SPRING1, ELSET=S\n5, 1\n*SPRING, ELSET=S\n1\n"),
        12,
        "missing constant line",
    );
    bad(&format!("{HEAD}{truss}*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n*NONSTRUCTURAL MASS, ELSET=E, UNITS=MASS PER LENGTH\n-1\n"), 14, "mass per length = -1 must be non-negative");
    // topology and sets
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2, 1\n"),
        10,
        "needs 2 node(s), found 3",
    );
    bad(
        &format!("{HEAD}{truss}2, 1, 2\n1, 2, 1\n"),
        12,
        "element 1 is defined twice (first on line 10)",
    );
    bad(
        &format!("{HEAD}*ELSET, ELSET=G, GENERATE\n1, 10, 0\n"),
        10,
        "bad GENERATE range",
    );
    bad(
        &format!("{HEAD}{truss}*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n*BOUNDARY\n1, 1, 7\n"),
        14,
        "1..7 are not within 1..6",
    );
}

/// The CalculiX flavour of the small station, checked without CalculiX:
/// only keywords and element types CalculiX 2.20 has, every element node
/// defined, element and node numbers unique, every real within the
/// 20-character field, `divisions` B32R per frame plus six satellite links
/// per rotary inertia, and the total mass kept: point masses, satellites
/// and ρ'·A·L of every section (ρ' = ρ + μ/A) add up to the model's mass
/// (to the links' 10⁻⁶-density mass).
#[test]
fn calculix_flavour_station_deck_is_consistent() {
    use std::collections::{HashMap, HashSet};
    let spec =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/station_small.toml");
    let mesh = dashpot_fem::spec::load_spec_file(&spec).unwrap();
    let divisions = 3;
    let opts = InpWriteOptions {
        flavour: super::InpFlavour::Calculix,
        calculix_beam_divisions: divisions,
        ..Default::default()
    };
    let (text, notes) = super::write_inp_noted(&mesh, &opts, "s.inp").unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    for banned in [
        "ROTARYI",
        "ROTARY INERTIA",
        "NONSTRUCTURAL",
        "DASHPOT1",
        "DASHPOT2",
        "B31",
        "LUMPED",
        "GENERAL SECTION",
    ] {
        assert!(!text.contains(banned), "{banned} in a CalculiX deck");
    }
    let mut nodes: HashMap<u64, [f64; 3]> = HashMap::new();
    let mut elements: HashSet<u64> = HashSet::new();
    let mut sets: HashMap<String, (String, Vec<Vec<u64>>)> = HashMap::new();
    let mut density: HashMap<String, f64> = HashMap::new();
    let mut mass_of_set: Vec<(String, f64)> = Vec::new();
    let mut area_of_set: Vec<(String, String, f64)> = Vec::new();
    let (mut keyword, mut set, mut material) = (String::new(), String::new(), String::new());
    let opt = |k: &str, name: &str| -> String {
        k.split(&format!("{name}="))
            .nth(1)
            .unwrap()
            .split(',')
            .next()
            .unwrap()
            .trim()
            .to_string()
    };
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with("**") && !l.trim().is_empty());
    while let Some(line) = lines.next() {
        if let Some(k) = line.strip_prefix('*') {
            keyword = k.to_ascii_uppercase();
            if keyword.starts_with("ELEMENT") {
                set = opt(&keyword, "ELSET");
                sets.entry(set.clone())
                    .or_insert((opt(&keyword, "TYPE"), Vec::new()));
            } else if keyword.starts_with("MATERIAL") {
                material = opt(&keyword, "NAME");
            } else if keyword == "DENSITY" {
                density.insert(material.clone(), lines.next().unwrap().parse().unwrap());
            } else if keyword.starts_with("MASS") {
                mass_of_set.push((
                    opt(&keyword, "ELSET"),
                    lines.next().unwrap().parse().unwrap(),
                ));
            } else if keyword.starts_with("BEAM SECTION") {
                assert!(keyword.contains("SECTION=PIPE"), "{keyword}");
                let d: Vec<f64> = lines
                    .next()
                    .unwrap()
                    .split(',')
                    .map(|f| f.trim().parse().unwrap())
                    .collect();
                let ri = d[0] - d[1];
                let area = std::f64::consts::PI * (d[0] * d[0] - ri * ri);
                area_of_set.push((opt(&keyword, "ELSET"), opt(&keyword, "MATERIAL"), area));
            }
            continue;
        }
        if keyword == "HEADING" {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        for f in &fields {
            assert!(
                f.len() <= 20,
                "field '{f}' longer than 20 characters: {line}"
            );
        }
        if keyword == "NODE" {
            let id: u64 = fields[0].parse().unwrap();
            let x = [1, 2, 3].map(|k| fields[k].parse::<f64>().unwrap());
            assert!(nodes.insert(id, x).is_none(), "node {id} twice");
        } else if keyword.starts_with("ELEMENT") {
            let ids: Vec<u64> = fields.iter().map(|f| f.parse().unwrap()).collect();
            assert!(elements.insert(ids[0]), "element {} twice", ids[0]);
            sets.get_mut(&set).unwrap().1.push(ids[1..].to_vec());
        }
    }
    let b32r: usize = sets
        .values()
        .filter(|(t, _)| t == "B32R")
        .map(|(_, m)| m.len())
        .sum();
    let inertias = mesh
        .point_masses
        .iter()
        .filter(|p| p.inertia.is_some())
        .count();
    assert!(inertias > 0);
    assert_eq!(
        b32r,
        divisions * mesh.elements.len() + 6 * inertias,
        "B32R elements"
    );
    for (name, (_, members)) in &sets {
        for n in members.iter().flatten() {
            assert!(nodes.contains_key(n), "{name}: node {n} not defined");
        }
    }
    // total mass of the deck
    let mut deck_mass = 0.0;
    for (name, m) in &mass_of_set {
        deck_mass += m * sets[name].1.len() as f64;
    }
    for (name, mat, area) in &area_of_set {
        let rho = density[mat];
        for e in &sets[name].1 {
            let (a, b) = (nodes[&e[0]], nodes[e.last().unwrap()]);
            let l = (0..3).map(|c| (b[c] - a[c]).powi(2)).sum::<f64>().sqrt();
            deck_mass += rho * area * l;
        }
    }
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    let ones_x: Vec<f64> = sys
        .dofs
        .dofs()
        .iter()
        .map(|d| match d {
            dashpot_core::Dof::Node {
                dir: Direction::Ux, ..
            } => 1.0,
            _ => 0.0,
        })
        .collect();
    // rigid translation in x: 1ᵀ M 1 = total mass
    let mut total = 0.0;
    let m = sys.M.as_ref();
    for j in 0..m.ncols() {
        for (i, v) in m.row_idx_of_col(j).zip(m.val_of_col(j)) {
            total += ones_x[i] * v * ones_x[j];
        }
    }
    let rel = (deck_mass - total).abs() / total;
    assert!(
        rel < 1e-6,
        "deck mass {deck_mass} vs model {total} (relative {rel:e})"
    );
}

/// Two nodes `L` apart along x, one B31 with section n1 = (0, 0, 1).
fn beam_deck(l: &str, e: &str) -> String {
    format!("*NODE\n1, 0, 0, 0\n2, {l}, 0, 0\n*MATERIAL, NAME=M\n*ELASTIC\n{e}, 0.3\n*DENSITY\n1000\n*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n*BEAM SECTION, ELSET=E, MATERIAL=M, SECTION=CIRC\n0.01\n0, 0, 1\n")
}

#[test]
fn set_members_must_be_defined_without_expanding_the_range() {
    // 3·10⁹ members: refused at the data line, at once
    let t = std::time::Instant::now();
    bad(
        &format!("{HEAD}*NSET, NSET=g4, GENERATE\n1, 3000000000, 1\n"),
        10,
        "undefined node 3",
    );
    assert!(t.elapsed().as_secs() < 5, "{:?}", t.elapsed());
    bad(
        &format!("{HEAD}*NSET, NSET=g4, GENERATE\n1, 18446744073709551615, 1\n"),
        10,
        "NSET=g4: undefined node 3",
    );
    bad(
        &format!("{HEAD}*NSET, NSET=g4\n1, 2, 7\n"),
        10,
        "undefined node 7",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n*ELSET, ELSET=big, GENERATE\n1, 4000000000, 1\n"),
        14,
        "ELSET=big: undefined element 2",
    );
    // members defined further down are still accepted (the reader always
    // has: sets are resolved against the whole deck)
    let deck = format!(
        "*NSET, NSET=ends, GENERATE\n1, 2, 1\n{HEAD}*NSET, NSET=last\n2\n*BOUNDARY\nends, 1, 6\n"
    );
    let mesh = parse_inp(&deck, "fwd.inp").unwrap().0;
    assert_eq!(mesh.node_sets["ends"], vec![0, 1]);
    // a GENERATE that ends exactly at u64::MAX without overflowing
    let deck = "*NODE\n18446744073709551615, 0, 0, 0\n*NSET, NSET=top, GENERATE\n18446744073709551615, 18446744073709551615, 7\n";
    assert_eq!(
        parse_inp(deck, "max.inp").unwrap().0.node_sets["top"],
        vec![0]
    );
}

#[test]
fn negative_rayleigh_coefficients_are_refused() {
    let deck = |p: &str| {
        format!("{HEAD}*DAMPING, {p}\n*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n")
    };
    bad(&deck("ALPHA=-1"), 9, "ALPHA = -1 must be non-negative");
    bad(
        &deck("ALPHA=0.1, BETA=-1e-4"),
        9,
        "BETA = -0.0001 must be non-negative",
    );
    let mesh = parse_inp(&deck("ALPHA=0.1, BETA=1e-4"), "ok.inp")
        .unwrap()
        .0;
    assert_eq!(mesh.rayleigh.map(|r| r.alpha), Some(0.1));
}

#[test]
fn unknown_parameters_of_supported_keywords_are_refused() {
    let truss =
        "*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n";
    bad(
        &format!("{HEAD}*DAMPING, GAMMA=3\n{truss}"),
        9,
        "parameter GAMMA=3 (dashpot reads: ALPHA, BETA",
    );
    bad(
        &HEAD.replace("*ELASTIC", "*ELASTIC, FOO=BAR"),
        5,
        "parameter FOO=BAR (dashpot reads: TYPE)",
    );
    bad(
        &HEAD.replace("*ELASTIC", "*ELASTIC, DEPENDENCIES=1"),
        5,
        "DEPENDENCIES=1",
    );
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E, FOO=2\n1, 1, 2\n"),
        9,
        "parameter FOO=2 (dashpot reads: TYPE, ELSET)",
    );
    bad(
        &beam_deck("1", "1e9").replace("SECTION=CIRC", "SECTION=CIRC, FOO=1"),
        11,
        "unsupported keyword *BEAM SECTION: unknown or unsupported parameter FOO=1",
    );
    bad(
        &HEAD.replace("*DENSITY", "*DENSITY, DEPENDENCIES=1"),
        7,
        "(dashpot reads: none)",
    );
    // the specific refusals still come first for the parameters they name
    bad(
        &format!(
            "{HEAD}*ELEMENT, TYPE=SPRINGA, ELSET=S\n1, 1, 2\n*SPRING, ELSET=S, NONLINEAR\n\n1\n"
        ),
        11,
        "NONLINEAR springs",
    );
    // harmless keywords keep their parameters (and are skipped)
    parse_inp(
        &format!("{HEAD}*STEP, NLGEOM, INC=100\n*FREQUENCY\n3\n*END STEP\n{truss}"),
        "ok.inp",
    )
    .unwrap();
}

#[test]
fn geometry_checks_are_scale_aware() {
    // 1e200 m along x is perpendicular to n1 = z: not "parallel"
    let err = parse_inp(&beam_deck("1e200", "1e9"), "long.inp")
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("long.inp:10:")
            && err.contains("1e200 m long")
            && !err.contains("parallel"),
        "{err}"
    );
    // overflowing geometry: the difference of coordinates is infinite
    let deck = beam_deck("1e308", "1e9").replace("1, 0, 0, 0", "1, -1e308, 0, 0");
    let err = parse_inp(&deck, "inf.inp").unwrap_err().to_string();
    assert!(
        err.starts_with("inf.inp:10:") && err.contains("inf m long"),
        "{err}"
    );
    // 1e-200 m: the nodes do not coincide, the element is too short
    let err = parse_inp(&beam_deck("1e-200", "1e9"), "short.inp")
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("short.inp:10:")
            && err.contains("is 1e-200 m long: shorter than 1e-12")
            && !err.contains("zero length"),
        "{err}"
    );
    // a tiny model (1e-5 m elements) and a big one (1e8 m) are fine, with
    // n1 ∥ axis still caught at any scale
    for l in ["1e-5", "1e8"] {
        parse_inp(&beam_deck(l, "1e9"), "ok.inp").unwrap();
        let deck = beam_deck(l, "1e9").replace("\n0, 0, 1\n", "\n1e-300, 0, 0\n");
        let err = parse_inp(&deck, "par.inp").unwrap_err().to_string();
        assert!(err.contains("parallel to the element axis"), "{err}");
    }
}

#[test]
fn absurd_moduli_are_refused_at_the_data_line() {
    bad(
        &beam_deck("1", "1e308"),
        6,
        "Young's modulus = 1e308 exceeds 1e30 Pa",
    );
    bad(
        "*NODE\n1, 0, 0, 0\n2, 1, 0, 0\n*ELEMENT, TYPE=B31, ELSET=E\n1, 1, 2\n*BEAM GENERAL SECTION, ELSET=E, SECTION=GENERAL, DENSITY=1\n1, 1, 0, 1, 1\n0, 0, 1\n1e9, 1e300\n",
        9,
        "shear modulus G = 1e300 exceeds",
    );
    parse_inp(&beam_deck("1", "1e30"), "ok.inp").unwrap();
}

/// A second `*ELASTIC`, `*DENSITY` or `*DAMPING` in one material is an
/// error at its line naming the first (it used to replace the first
/// silently: a pasted `*ELASTIC` of 1e9 Pa turned 70 GPa aluminium soft).
#[test]
fn a_material_option_given_twice_is_refused() {
    let truss =
        "*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n";
    // HEAD: *ELASTIC on line 5, *DENSITY on line 7; the new card is line 9
    bad(
        &format!("{HEAD}*ELASTIC\n1e6, 0.3\n{truss}"),
        9,
        "material 'M': *ELASTIC is given twice (first on line 5)",
    );
    bad(
        &format!("{HEAD}*DENSITY\n1\n{truss}"),
        9,
        "material 'M': *DENSITY is given twice (first on line 7)",
    );
    bad(
        &format!("{HEAD}*DAMPING, ALPHA=0.1\n*DAMPING, BETA=1e-4\n{truss}"),
        10,
        "material 'M': *DAMPING is given twice (first on line 9)",
    );
    // one of each in each of two materials is fine
    let deck = format!(
        "{HEAD}*DAMPING, BETA=1e-4\n*MATERIAL, NAME=N\n*ELASTIC\n2e9, 0.3\n*DENSITY\n2000\n*DAMPING, BETA=1e-4\n{truss}"
    );
    let mesh = parse_inp(&deck, "ok.inp").unwrap().0;
    assert_eq!(mesh.materials[0].youngs_modulus, 1e9);
    assert_eq!(mesh.materials[1].density, 2000.0);
}

/// A `*` line without a keyword name is named as such (it was reported as
/// "data line before the first keyword", at a line after many keywords).
#[test]
fn a_keyword_line_without_a_name_is_named() {
    bad(
        &format!("{HEAD}*\n1, 2\n"),
        9,
        "a keyword line without a keyword name",
    );
    bad(&format!("{HEAD}*, NSET=A\n"), 9, "without a keyword name");
    bad("*\n", 1, "without a keyword name");
    bad(
        "1, 0, 0, 0\n*NODE\n",
        1,
        "data line before the first keyword",
    );
}

/// A deck that is not UTF-8 (a Latin-1 `Ø` in a comment) is an error at
/// its line and column; before, the whole read failed with "stream did not
/// contain valid UTF-8" and no line.
#[test]
fn bytes_that_are_not_utf8_are_named_by_line_and_column() {
    let mut deck = b"*NODE\n1, 0, 0, 0\n** pipe \xD8 50 mm\n".to_vec();
    let err = deck_text(deck.clone(), "latin.inp")
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("latin.inp:3: byte 0xD8 at column 9 is not UTF-8"),
        "{err}"
    );
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("latin.inp");
    std::fs::write(&path, &deck).unwrap();
    let err = read_inp_file(&path).unwrap_err();
    assert_eq!(err.line(), Some(3), "{err}");
    // the same deck in UTF-8 reads
    deck.splice(25..26, "Ø".bytes());
    std::fs::write(&path, &deck).unwrap();
    assert_eq!(read_inp_file(&path).unwrap().nodes.len(), 1);
}

/// `*INCLUDE` says what to do about it (it said "it would change the
/// model's physics", which an include does not).
#[test]
fn an_include_is_refused_with_what_to_do() {
    bad(
        &format!("{HEAD}*INCLUDE, INPUT=mesh.inp\n"),
        9,
        "*INCLUDE: dashpot reads one flat deck; paste the contents of mesh.inp here",
    );
}

/// Node and element number 0 were read, though CalculiX takes node 0 for
/// undefined (its *BOUNDARY on node 0 is an error) and crashes on element
/// 0; a deck without nodes failed only in assembly, with "no active
/// degree of freedom". Each is now refused at its line.
#[test]
fn numbers_start_at_one_and_a_deck_needs_a_node() {
    bad("*NODE\n0, 0, 0, 0\n", 2, "node number 0");
    bad(
        &format!("{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n0, 1, 2\n"),
        10,
        "element number 0",
    );
    bad("", 1, "without a *NODE card");
    bad("** a comment\n*HEADING\nempty\n", 3, "defines no node");
}

/// A deck saved by a Windows editor starts with a byte-order mark (and
/// may end its lines with CR LF): it reads like the same deck without.
#[test]
fn a_byte_order_mark_and_crlf_line_ends_are_read() {
    let deck = format!(
        "{HEAD}*ELEMENT, TYPE=T3D2, ELSET=E\n1, 1, 2\n*SOLID SECTION, ELSET=E, MATERIAL=M\n1e-4\n"
    );
    let (plain, _) = parse_inp(&deck, "plain.inp").unwrap();
    let windows = format!("\u{feff}{}", deck.replace('\n', "\r\n"));
    let (read, warnings) = parse_inp(&windows, "windows.inp").unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(read.nodes.len(), plain.nodes.len());
    assert_eq!(read.elements.len(), plain.elements.len());
    assert_eq!(read.nodes[1].x, plain.nodes[1].x);
}
