//! Cross-checks of the `.inp` export against CalculiX (`ccx`).
//!
//! * Springs, dashpots and point masses are genuine elements in CalculiX
//!   (SPRING1/SPRING2/MASS), so a spring–mass model must give the same
//!   eigenfrequencies as a dense solve of our `K φ = ω² M φ` to the 7
//!   digits `ccx` prints (relative 2e-6).
//! * CalculiX *expands* T3D2 and B31 into 20-node bricks (its trusses
//!   then bend between knots, its beams have shear and section
//!   warping), so frame and truss models cannot agree to 1e-6. For a
//!   slender cantilever of square section (L/h = 100) Euler–Bernoulli
//!   theory holds, and the expanded beam's first bending frequency must
//!   agree with ours to 1 %. A truss deck must run without an error.
//!
//! * The CalculiX flavour of a station (B32R, PIPE, section densities):
//!   its lowest flexible frequencies against `dashpot modes` within 3 %,
//!   a gate that fails on a wrong section or a lost mass (see the station
//!   section below); its DASHPOTA dashpots through a ccx free decay
//!   against our damped system.
//!
//! Skipped (with a note) only when `ccx` is missing and
//! `DASHPOT_REQUIRE_EXTERNAL` is unset; with `DASHPOT_REQUIRE_EXTERNAL=1`
//! a missing `ccx` fails.
mod cli_common;
mod io_common;

use std::path::Path;
use std::process::Command;

use dashpot_core::Direction;
use dashpot_fem::spec::{load_spec_file, parse_spec};
use dashpot_fem::{
    assembly::assemble, BeamShape, Discrete, Element, ElementKind, Material, Mesh, Node, PointMass,
    Section, Support,
};
use dashpot_io::inp::{
    sections::shape_properties, write_inp_file_with, write_inp_noted, InpFlavour, InpWriteOptions,
};
use io_common::{dense, generalized_eigenvalues, have, read, root};

/// Runs `ccx -i job` in `dir`; returns the eigenvalues ω² from job.dat
/// and the log. Panics with the log when ccx reports an error.
fn run_ccx(dir: &Path, job: &str) -> (Vec<f64>, String) {
    let out = Command::new("ccx")
        .arg("-i")
        .arg(job)
        .current_dir(dir)
        .output()
        .expect("ccx runs");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "ccx failed:\n{log}");
    assert!(!log.contains("*ERROR"), "ccx reported an error:\n{log}");
    let dat = read(&dir.join(format!("{job}.dat")));
    let mut ev = Vec::new();
    let mut in_table = false;
    for line in dat.lines() {
        if line.contains("E I G E N V A L U E   O U T P U T") {
            in_table = true;
            continue;
        }
        if in_table {
            if line.contains("P A R T I C I P A T I O N") {
                break;
            }
            let f: Vec<&str> = line.split_whitespace().collect();
            if f.len() >= 3 && f[0].parse::<usize>().is_ok() {
                ev.push(f[1].parse::<f64>().expect("eigenvalue"));
            }
        }
    }
    (ev, log)
}

/// A branched spring–mass tree in 3D: masses on nodes, springs in all
/// three directions between them and to ground (no dashpots: CalculiX
/// 2.20 has DASHPOTA only, not Abaqus's DASHPOT1/DASHPOT2). Frequencies are well above 1 rad/s (CalculiX
/// shifts its Lanczos about ω² = 1).
fn spring_mass_model() -> Mesh {
    let mut m = Mesh::default();
    let n = 24;
    for i in 0..n {
        m.nodes.push(Node {
            id: i as u64 + 1,
            x: [i as f64, (i % 3) as f64, 0.0],
        });
        m.point_masses.push(PointMass {
            node: i,
            mass: 1.0 + 0.1 * i as f64,
            inertia: None,
        });
    }
    let dirs = [Direction::Ux, Direction::Uy, Direction::Uz];
    for i in 0..n {
        for (c, dir) in dirs.into_iter().enumerate() {
            if i + 1 < n {
                m.discretes.push(Discrete {
                    a: i,
                    b: Some(i + 1),
                    dir,
                    stiffness: 1e4 * (1.0 + (c + i) as f64 * 0.37),
                    damping: 0.0,
                });
            }
            if i % 5 == 0 {
                m.discretes.push(Discrete {
                    a: i,
                    b: None,
                    dir,
                    stiffness: 3e3 * (1.0 + c as f64),
                    damping: 0.0,
                });
            }
        }
        if i % 4 == 1 && i + 3 < n {
            m.discretes.push(Discrete {
                a: i,
                b: Some(i + 3),
                dir: Direction::Ux,
                stiffness: 2.2e3,
                damping: 0.0,
            });
        }
    }
    m
}

#[test]
fn spring_mass_frequencies_match_calculix() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let mesh = spring_mass_model();
    let sys = assemble(&mesh).unwrap();
    assert_eq!(sys.n(), 72);
    let ours = generalized_eigenvalues(&sys);
    let dir = tempfile::tempdir().unwrap();
    write_inp_file_with(
        &mesh,
        &dir.path().join("springs.inp"),
        &InpWriteOptions {
            frequencies: 8,
            ..Default::default()
        },
    )
    .unwrap();
    let (ccx, _) = run_ccx(dir.path(), "springs");
    assert_eq!(ccx.len(), 8, "eigenvalues read from springs.dat");
    let worst = ours
        .iter()
        .zip(&ccx)
        .map(|(a, b)| (a - b).abs() / a)
        .fold(0.0f64, f64::max);
    eprintln!("spring-mass model, 8 modes: worst relative ω² difference to ccx {worst:.2e}");
    for (k, (a, b)) in ours.iter().zip(&ccx).enumerate() {
        let rel = (a - b).abs() / a;
        assert!(
            rel < 2e-6,
            "mode {}: ours ω² = {a:e}, ccx {b:e}, relative {rel:e}",
            k + 1
        );
    }
}

#[test]
fn slender_cantilever_first_bending_frequency_matches_calculix() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    // steel rod, L = 2 m, square 2 cm × 2 cm (CalculiX refuses linear
    // beams of circular section), clamped at x = 0; 20 frames
    let (l, a, ne) = (2.0, 0.02, 20usize);
    let steel = Material {
        name: "STEEL".into(),
        youngs_modulus: 210e9,
        poisson_ratio: 0.3,
        density: 7850.0,
    };
    let shape = BeamShape::Rect { a, b: a };
    let (area, iy, _, _) = shape_properties(&shape).unwrap();
    let m = clamped_cantilever(l, ne, steel, shape, [0.0, 1.0, 0.0]);
    let sys = assemble(&m).unwrap();
    let ours = generalized_eigenvalues(&sys);
    // Euler–Bernoulli: ω1 = (1.875104)² sqrt(EI / (ρ A L⁴)), a double root
    let w1 = 1.875104068711961f64.powi(2) * (210e9 * iy / (7850.0 * area * l.powi(4))).sqrt();
    assert!((ours[0].sqrt() / w1 - 1.0).abs() < 1e-4 && (ours[1].sqrt() / w1 - 1.0).abs() < 1e-4);
    let dir = tempfile::tempdir().unwrap();
    write_inp_file_with(
        &m,
        &dir.path().join("rod.inp"),
        &InpWriteOptions {
            frequencies: 4,
            ..Default::default()
        },
    )
    .unwrap();
    let (ccx, _) = run_ccx(dir.path(), "rod");
    assert!(ccx.len() >= 2, "{ccx:?}");
    for k in 0..2 {
        let rel = (ccx[k].sqrt() - ours[k].sqrt()).abs() / ours[k].sqrt();
        eprintln!(
            "cantilever bending mode {}: ours ω = {:.4}, ccx {:.4}, relative {rel:.2e}",
            k + 1,
            ours[k].sqrt(),
            ccx[k].sqrt()
        );
        assert!(
            rel < 0.01,
            "bending mode {}: ours ω = {:.5}, ccx {:.5} ({rel:.2e})",
            k + 1,
            ours[k].sqrt(),
            ccx[k].sqrt()
        );
    }
}

#[test]
fn truss_deck_runs_in_calculix() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    // a pinned tetrahedral truss: CalculiX expands the bars into bricks
    // joined by knots, so only "it runs and finds positive modes" is
    // checked here (see the module docs)
    let mut m = Mesh::default();
    for (i, x) in [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ]
    .into_iter()
    .enumerate()
    {
        m.nodes.push(Node {
            id: i as u64 + 1,
            x,
        });
    }
    m.materials.push(Material {
        name: "AL".into(),
        youngs_modulus: 70e9,
        poisson_ratio: 0.3,
        density: 2700.0,
    });
    m.sections.push(Section::Truss {
        material: 0,
        area: 1e-4,
        mass_per_length: 0.0,
    });
    for (k, (a, b)) in [(0, 1), (0, 2), (0, 3), (1, 2), (2, 3), (1, 3)]
        .into_iter()
        .enumerate()
    {
        m.elements.push(Element {
            id: k as u64 + 1,
            kind: ElementKind::Truss3d2,
            nodes: [a, b],
            section: 0,
        });
    }
    m.supports.push(Support {
        node: 0,
        dirs: vec![Direction::Ux, Direction::Uy, Direction::Uz],
    });
    m.supports.push(Support {
        node: 1,
        dirs: vec![Direction::Uy, Direction::Uz],
    });
    m.supports.push(Support {
        node: 2,
        dirs: vec![Direction::Uz],
    });
    let dir = tempfile::tempdir().unwrap();
    write_inp_file_with(
        &m,
        &dir.path().join("tet.inp"),
        &InpWriteOptions {
            frequencies: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let (ccx, _) = run_ccx(dir.path(), "tet");
    assert!(!ccx.is_empty() && ccx.iter().all(|w| *w > 0.0), "{ccx:?}");
}

// ---------------------------------------------------------------------
// Station decks in the CalculiX flavour (`--flavour calculix`): B32R
// beams with PIPE sections, non-structural mass as a section density,
// rotary inertia on satellite masses. CalculiX expands each B32R into a quadratic
// 20-node brick, so its station is a different discretisation of the
// same structure whose frequencies converge from above as the B32R
// divisions per frame grow. Measured (2026-12-13): station_small's lowest
// flexible mode sits above the Hermite frames' by 9 % with one B32R per
// frame, 2.1 % with two, 1.25 % with four (the default; worst of the 10
// lowest 1.3 %); the mini station below has a backbone mode at +11 %,
// +3.4 %, +1.45 % with 2, 4, 8 divisions (so it runs with 8). The gate is
// 3 % in frequency: a wrong section or a lost non-structural mass moves
// them by far more (checked on the mini station, so the gate can fail).

/// Relative frequency gate for CalculiX's brick-expanded station against
/// dashpot's Hermite frames (see above).
const STATION_TOL: f64 = 0.03;

/// ω² of the flexible modes that `dashpot modes MODEL --count N --json`
/// reports, ascending.
fn dashpot_modes(model: &Path, count: usize, dir: &Path) -> Vec<f64> {
    let json = dir.join(format!(
        "{}.json",
        model.file_stem().unwrap().to_string_lossy()
    ));
    cli_common::dashpot()
        .arg("modes")
        .arg(model)
        .args(["--count", &count.to_string(), "-q", "--json"])
        .arg(&json)
        .run()
        .ok();
    let v: serde_json::Value = serde_json::from_str(&read(&json)).unwrap();
    let modes = v["modes"].as_array().expect("modes");
    assert_eq!(modes.len(), count);
    modes
        .iter()
        .filter(|m| !m["rigid_body"].as_bool().unwrap())
        .map(|m| m["eigenvalue"].as_f64().unwrap())
        .collect()
}

/// ccx's eigenvalues without the 6 rigid-body ones of a free-free model
/// (checked to be rounding-level against the first flexible one: below
/// 10⁻³ of it; measured up to 1.7e-4 on station_small with stiff
/// rotary-inertia links).
fn flexible(ccx: &[f64], rigid: usize) -> Vec<f64> {
    assert!(ccx.len() > rigid, "{ccx:?}");
    let first = ccx[rigid];
    for (k, w) in ccx[..rigid].iter().enumerate() {
        assert!(
            w.abs() < 1e-3 * first,
            "ccx mode {}: ω² = {w:e} is not a rigid-body mode (first flexible {first:e})",
            k + 1
        );
    }
    ccx[rigid..].to_vec()
}

/// Worst relative frequency difference of the first `n` sorted modes
/// (sorted eigenvalues of two nearby problems are compared pairwise: each
/// moves by at most the perturbation, whatever the mode order).
fn worst_frequency_difference(ours: &[f64], ccx: &[f64], n: usize, what: &str) -> f64 {
    assert!(
        ours.len() >= n && ccx.len() >= n,
        "{what}: {ours:?} {ccx:?}"
    );
    let mut worst = 0.0f64;
    for k in 0..n {
        let (a, b) = (ours[k].sqrt(), ccx[k].sqrt());
        let rel = (b - a) / a;
        eprintln!(
            "{what} flexible mode {}: dashpot {:.6} Hz, ccx {:.6} Hz, relative {rel:+.2e}",
            k + 1,
            a / (2.0 * std::f64::consts::PI),
            b / (2.0 * std::f64::consts::PI),
        );
        worst = worst.max(rel.abs());
    }
    worst
}

/// Writes `mesh` as a CalculiX deck `dir/job.inp` (`divisions` B32R per
/// frame) asking for `nev` modes, runs ccx, returns its eigenvalues and
/// the writer's notes.
fn ccx_modes(
    mesh: &Mesh,
    dir: &Path,
    job: &str,
    nev: usize,
    divisions: usize,
) -> (Vec<f64>, Vec<String>) {
    let opts = InpWriteOptions {
        frequencies: nev,
        flavour: InpFlavour::Calculix,
        calculix_beam_divisions: divisions,
    };
    let path = dir.join(format!("{job}.inp"));
    let (text, notes) = write_inp_noted(mesh, &opts, &path.display().to_string()).unwrap();
    std::fs::write(&path, text).unwrap();
    let (ev, _) = run_ccx(dir, job);
    assert_eq!(ev.len(), nev, "{job}: eigenvalues read from {job}.dat");
    (ev, notes)
}

/// The same mesh without rotary inertia.
fn without_rotary_inertia(mesh: &Mesh) -> Mesh {
    let mut m = mesh.clone();
    for p in &mut m.point_masses {
        p.inertia = None;
    }
    m
}

#[test]
fn small_station_calculix_deck_lowest_flexible_modes_match_dashpot_modes() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let spec = root().join("models/station_small.toml");
    let mesh = load_spec_file(&spec).unwrap();
    assert!(mesh.point_masses.iter().any(|p| p.inertia.is_some()));
    let dir = tempfile::tempdir().unwrap();
    let n = 10;
    // CalculiX side: the deck `dashpot generate --flavour calculix` writes
    // (default 4 B32R per frame), asking ccx for 6 + n modes instead of
    // the default 10
    let stderr = cli_common::dashpot()
        .arg("generate")
        .arg(&spec)
        .arg("-o")
        .arg(dir.path().join("station.inp"))
        .args(["--flavour", "calculix"])
        .run()
        .ok()
        .stderr;
    assert!(
        !stderr.contains("dropped"),
        "the docked vehicle's rotary inertia is carried, not dropped: {stderr}"
    );
    let deck = read(&dir.path().join("station.inp"));
    assert!(deck.contains("TYPE=B32R") && deck.contains("SECTION=PIPE"));
    assert!(deck.contains("ELSET=DP_ROT_LINK"), "satellite links");
    assert!(!deck.contains("ROTARYI") && !deck.contains("NONSTRUCTURAL"));
    let deck = deck.replacen("*FREQUENCY\n10\n", &format!("*FREQUENCY\n{}\n", 6 + n), 1);
    std::fs::write(dir.path().join("station.inp"), deck).unwrap();
    let (ccx, _) = run_ccx(dir.path(), "station");
    assert_eq!(ccx.len(), 6 + n, "eigenvalues read from station.dat");
    let ccx = flexible(&ccx, 6);
    // dashpot side: `dashpot modes` on the spec
    let ours = dashpot_modes(&spec, 6 + n, dir.path());
    let worst = worst_frequency_difference(&ours, &ccx, n, "station_small");
    eprintln!(
        "station_small: worst relative frequency difference to ccx over {n} flexible modes {worst:.2e} (gate {STATION_TOL})"
    );
    assert!(
        worst < STATION_TOL,
        "station_small: ccx and dashpot modes differ by {worst:.2e} in frequency (gate {STATION_TOL})"
    );
    // what the satellites carry, in dashpot itself: the station without
    // the docked vehicle's rotary inertia
    let deck = dir.path().join("station_no_inertia.inp");
    write_inp_file_with(
        &without_rotary_inertia(&mesh),
        &deck,
        &InpWriteOptions::default(),
    )
    .unwrap();
    let bare = dashpot_modes(&deck, 6 + n, dir.path());
    let shift = (0..n)
        .map(|k| (ours[k].sqrt() - bare[k].sqrt()).abs() / ours[k].sqrt())
        .fold(0.0f64, f64::max);
    eprintln!(
        "station_small: the docked vehicle's rotary inertia moves the lowest {n} flexible frequencies by at most {shift:.2e}"
    );
}

/// A straight cantilever of length `l` along x: `ne` frame elements of
/// one `shape` in `material`, section `orientation` vector, clamped at
/// node 0 (all six DOF).
fn clamped_cantilever(
    l: f64,
    ne: usize,
    material: Material,
    shape: BeamShape,
    orientation: [f64; 3],
) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..=ne {
        m.nodes.push(Node {
            id: i as u64 + 1,
            x: [l * i as f64 / ne as f64, 0.0, 0.0],
        });
    }
    m.materials.push(material);
    let (area, iy, iz, j) = shape_properties(&shape).unwrap();
    m.sections.push(Section::Beam {
        material: 0,
        area,
        iy,
        iz,
        j,
        orientation,
        mass_per_length: 0.0,
        shape,
    });
    for i in 0..ne {
        m.elements.push(Element {
            id: i as u64 + 1,
            kind: ElementKind::Frame3d2,
            nodes: [i, i + 1],
            section: 0,
        });
    }
    m.supports.push(Support {
        node: 0,
        dirs: Direction::ALL.to_vec(),
    });
    m
}

/// An aluminium pipe cantilever (r = 0.1 m, t = 4 mm) of length `l` and
/// `ne` frame elements, section `orientation` vector, clamped at node 0.
fn pipe_cantilever(l: f64, ne: usize, orientation: [f64; 3]) -> Mesh {
    let aluminium = Material {
        name: "AL".into(),
        youngs_modulus: 70e9,
        poisson_ratio: 0.33,
        density: 2700.0,
    };
    let shape = BeamShape::Pipe { r: 0.1, t: 0.004 };
    clamped_cantilever(l, ne, aluminium, shape, orientation)
}

/// A clamped pipe cantilever with a tip mass and rotary inertia
/// J = (1, 1, 2) kg m² about the global axes: the CalculiX deck carries J
/// by satellite masses on stiff links. Its bending pair splits (Iy ≠ Iz
/// at the tip) and its torsion mode is set by Jx; with J dropped the
/// bending frequencies would rise by 4.8 % and 2.4 %, past the gate.
#[test]
fn calculix_rotary_inertia_on_satellites_matches_dashpot_modes() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let (l, ne) = (2.0, 10usize);
    let mut m = pipe_cantilever(l, ne, [0.0, 1.0, 0.0]);
    m.point_masses.push(PointMass {
        node: ne,
        mass: 8.0,
        inertia: Some([1.0, 1.0, 2.0]),
    });
    let dir = tempfile::tempdir().unwrap();
    let deck = dir.path().join("tip.inp");
    write_inp_file_with(&m, &deck, &InpWriteOptions::default()).unwrap();
    let ours = dashpot_modes(&deck, 4, dir.path());
    let (ccx, notes) = ccx_modes(&m, dir.path(), "tip_ccx", 4, 4);
    assert!(notes.is_empty(), "{notes:?}");
    let worst = worst_frequency_difference(&ours, &ccx, 4, "tip inertia");
    let bare_deck = dir.path().join("tip_bare.inp");
    write_inp_file_with(
        &without_rotary_inertia(&m),
        &bare_deck,
        &InpWriteOptions::default(),
    )
    .unwrap();
    let bare = dashpot_modes(&bare_deck, 2, dir.path());
    let dropped = (0..2)
        .map(|k| (bare[k].sqrt() - ours[k].sqrt()).abs() / ours[k].sqrt())
        .fold(0.0f64, f64::max);
    eprintln!(
        "tip inertia: ccx with satellites vs dashpot {worst:.2e}; dropping J would move the bending pair by {dropped:.2e} (gate {STATION_TOL})"
    );
    assert!(
        dropped > STATION_TOL,
        "the check must see the inertia: {dropped:.2e}"
    );
    assert!(
        worst < STATION_TOL,
        "ccx with satellite masses: {worst:.2e}"
    );
}

/// A station small enough for several ccx runs: 8 bays, two 6-panel
/// wings with blanket mass, a docked mass (no module).
const MINI_STATION: &str = r#"
mass = "consistent"
[station]
bays = 8
bay_length = 2.5
width = 2.5
refine = 1
[station.backbone_tube]
radius = 0.1
thickness = 0.004
[[station.wing]]
name = "wing1"
end = "a"
side = "+y"
length = 15.0
panels = 6
blanket_mass = 300.0
[[station.wing]]
name = "wing2"
end = "b"
side = "-y"
length = 15.0
panels = 6
blanket_mass = 300.0
[[station.docking]]
at = "backbone_mid"
mass = 5000.0
"#;

#[test]
fn calculix_station_gate_fails_on_a_wrong_section_or_a_lost_mass() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let mesh = parse_spec(MINI_STATION, "mini_station.toml").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let n = 6;
    let deck = dir.path().join("mini.inp");
    write_inp_file_with(&mesh, &deck, &InpWriteOptions::default()).unwrap();
    let ours = dashpot_modes(&deck, 6 + n, dir.path());
    let (ccx, notes) = ccx_modes(&mesh, dir.path(), "mini", 6 + n, 8);
    assert!(notes.is_empty(), "{notes:?}");
    let right = worst_frequency_difference(&ours, &flexible(&ccx, 6), n, "mini station");
    assert!(right < STATION_TOL, "correct deck: {right:.2e}");
    // a wrong section: every pipe wall 30 % thinner in the deck
    let mut thin = mesh.clone();
    for s in &mut thin.sections {
        if let Section::Beam {
            area,
            iy,
            iz,
            j,
            shape,
            ..
        } = s
        {
            if let BeamShape::Pipe { r, t } = *shape {
                *shape = BeamShape::Pipe { r, t: 0.7 * t };
                (*area, *iy, *iz, *j) = shape_properties(shape).unwrap();
            }
        }
    }
    let (ccx, _) = ccx_modes(&thin, dir.path(), "mini_thin", 6 + n, 8);
    let wrong = worst_frequency_difference(&ours, &flexible(&ccx, 6), n, "thin walls");
    // a lost non-structural mass: the blanket mass left out
    let mut light = mesh.clone();
    for s in &mut light.sections {
        if let Section::Beam {
            mass_per_length, ..
        } = s
        {
            *mass_per_length = 0.0;
        }
    }
    let (ccx, _) = ccx_modes(&light, dir.path(), "mini_light", 6 + n, 8);
    let lost = worst_frequency_difference(&ours, &flexible(&ccx, 6), n, "no blanket mass");
    eprintln!(
        "mini station: correct deck {right:.2e}, 30 % thinner walls {wrong:.2e}, non-structural mass lost {lost:.2e} (gate {STATION_TOL})"
    );
    assert!(
        wrong > STATION_TOL,
        "the gate misses a wrong section: {wrong:.2e}"
    );
    assert!(
        lost > STATION_TOL,
        "the gate misses a lost mass: {lost:.2e}"
    );
}

// ---------------------------------------------------------------------
// Dashpots in the CalculiX flavour: DASHPOTA to a fixed helper node
// (grounded), directly between two nodes lying along the direction, and
// on a helper tied by *EQUATION when they do not. *FREQUENCY ignores
// damping, so the check is a free decay: ccx's direct *DYNAMIC
// integration of the written deck against our M x'' + D x' + K x = 0
// (dense RK4 with a 100× smaller step). With the dashpots lost the
// response would differ by far more than the gate (checked).

/// Three masses in x, on springs and dashpots to ground and to each
/// other; node 2 sits off the x line of node 1 (the *EQUATION path), node
/// 3 on the x line of node 2 (the direct path).
fn dashpot_chain() -> Mesh {
    let mut m = Mesh::default();
    for (i, x) in [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]]
        .into_iter()
        .enumerate()
    {
        m.nodes.push(Node {
            id: i as u64 + 1,
            x,
        });
    }
    for (node, mass) in [(0, 2.0), (1, 1.5), (2, 1.0)] {
        m.point_masses.push(PointMass {
            node,
            mass,
            inertia: None,
        });
    }
    for (a, b, k, c) in [
        (0, None, 800.0, 4.0),
        (0, Some(1), 500.0, 3.0),
        (1, Some(2), 300.0, 2.0),
    ] {
        m.discretes.push(Discrete {
            a,
            b,
            dir: Direction::Ux,
            stiffness: k,
            damping: c,
        });
    }
    m
}

/// `x(t)` at `times` of `M x'' + D x' + K x = 0`, `x(0) = 0`,
/// `x'(0) = v0`, by classical RK4 with step `h`.
fn free_decay(
    m: &nalgebra::DMatrix<f64>,
    d: &nalgebra::DMatrix<f64>,
    k: &nalgebra::DMatrix<f64>,
    v0: &nalgebra::DVector<f64>,
    times: &[f64],
    h: f64,
) -> Vec<nalgebra::DVector<f64>> {
    let minv = m.clone().try_inverse().unwrap();
    let f = |x: &nalgebra::DVector<f64>, v: &nalgebra::DVector<f64>| -(&minv * (d * v + k * x));
    let (mut x, mut v, mut t) = (v0 * 0.0, v0.clone(), 0.0);
    let mut out = Vec::new();
    for &target in times {
        while t < target - 1e-12 {
            let s = h.min(target - t);
            let (k1x, k1v) = (v.clone(), f(&x, &v));
            let (x2, v2) = (&x + &k1x * (s / 2.0), &v + &k1v * (s / 2.0));
            let (k2x, k2v) = (v2.clone(), f(&x2, &v2));
            let (x3, v3) = (&x + &k2x * (s / 2.0), &v + &k2v * (s / 2.0));
            let (k3x, k3v) = (v3.clone(), f(&x3, &v3));
            let (x4, v4) = (&x + &k3x * s, &v + &k3v * s);
            let (k4x, k4v) = (v4.clone(), f(&x4, &v4));
            x += (k1x + &k2x * 2.0 + &k3x * 2.0 + k4x) * (s / 6.0);
            v += (k1v + &k2v * 2.0 + &k3v * 2.0 + k4v) * (s / 6.0);
            t += s;
        }
        out.push(x.clone());
    }
    out
}

#[test]
fn calculix_dashpota_free_decay_matches_our_damped_system() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let mesh = dashpot_chain();
    let sys = assemble(&mesh).unwrap();
    assert_eq!(sys.n(), 3);
    let dir = tempfile::tempdir().unwrap();
    let opts = InpWriteOptions {
        flavour: InpFlavour::Calculix,
        ..Default::default()
    };
    let (text, notes) = write_inp_noted(&mesh, &opts, "decay.inp").unwrap();
    assert!(notes.is_empty(), "{notes:?}");
    assert!(text.contains("TYPE=DASHPOTA") && text.contains("*EQUATION"));
    // the writer's *FREQUENCY step replaced by a free decay from a kick
    // on node 3: x'(0) = 1 m/s
    let model = &text[..text.find("*STEP").unwrap()];
    let (dt, t_end, every) = (1e-3, 1.0, 50usize);
    let deck = format!(
        "{model}*NSET, NSET=DECAY\n1, 2, 3\n*INITIAL CONDITIONS, TYPE=VELOCITY\n3, 1, 1.0\n\
         *STEP, INC=100000\n*DYNAMIC, DIRECT\n{dt:e}, {t_end:e}\n\
         *NODE PRINT, NSET=DECAY, FREQUENCY={every}\nU\n*END STEP\n"
    );
    std::fs::write(dir.path().join("decay.inp"), deck).unwrap();
    let out = Command::new("ccx")
        .args(["-i", "decay"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && !log.contains("*ERROR"), "{log}");
    // ccx's table: "displacements (vx,vy,vz) for set DECAY and time t",
    // a blank line, then "node ux uy uz" lines
    let dat = read(&dir.path().join("decay.dat"));
    let mut times = Vec::new();
    let mut ccx: Vec<[f64; 3]> = Vec::new();
    let mut lines = dat.lines().peekable();
    while let Some(line) = lines.next() {
        if let Some(rest) = line
            .trim()
            .strip_prefix("displacements (vx,vy,vz) for set DECAY and time")
        {
            times.push(rest.trim().parse::<f64>().unwrap());
            let mut x = [f64::NAN; 3];
            while let Some(l) = lines.peek() {
                let f: Vec<&str> = l.split_whitespace().collect();
                if l.trim().is_empty() {
                    lines.next();
                    continue;
                }
                match f[0].parse::<usize>() {
                    Ok(node) if (1..=3).contains(&node) && f.len() == 4 => {
                        x[node - 1] = f[1].parse().unwrap();
                        lines.next();
                    }
                    _ => break,
                }
            }
            ccx.push(x);
        }
    }
    assert_eq!(
        times.len(),
        (t_end / dt) as usize / every,
        "{} prints",
        times.len()
    );
    let (m, d, k) = (dense(&sys.M), dense(&sys.D), dense(&sys.K));
    // dashpot's DOF order → node order
    let idx: Vec<usize> = (0..3)
        .map(|node| sys.dofs.index_of(node as u64 + 1, Direction::Ux).unwrap())
        .collect();
    let mut v0 = nalgebra::DVector::zeros(3);
    v0[idx[2]] = 1.0;
    let exact = free_decay(&m, &d, &k, &v0, &times, dt / 100.0);
    let undamped = free_decay(&m, &(&d * 0.0), &k, &v0, &times, dt / 100.0);
    let scale = exact
        .iter()
        .flat_map(|x| x.iter().map(|v| v.abs()))
        .fold(0.0f64, f64::max);
    let mut worst = 0.0f64;
    let mut lost = 0.0f64;
    for (s, x) in ccx.iter().enumerate() {
        for node in 0..3 {
            worst = worst.max((x[node] - exact[s][idx[node]]).abs() / scale);
            lost = lost.max((undamped[s][idx[node]] - exact[s][idx[node]]).abs() / scale);
        }
    }
    eprintln!(
        "free decay, {} prints to t = {t_end} s: ccx vs our damped system {worst:.2e} of the peak, undamped vs damped {lost:.2e}",
        times.len()
    );
    assert!(
        lost > 0.2,
        "the dashpots must matter in this check: {lost:.2e}"
    );
    assert!(
        worst < 1e-2,
        "ccx free decay differs by {worst:.2e} of the peak"
    );
}

/// Dashpots on beam nodes (which CalculiX expands): the deck runs, and
/// the *EQUATION-tied helper leaves the structure free — ccx's undamped
/// frequencies with the dashpots equal those without (damping does not
/// enter *FREQUENCY; a helper that constrained the beam would raise them).
/// The B32R corner and mid-nodes at 0.05 m spacing also exercise the
/// 20-character field limit of CalculiX's reader.
#[test]
fn calculix_dashpots_on_beam_nodes_leave_the_frequencies_unchanged() {
    if !have("ccx", &["-v"], "CalculiX") {
        return;
    }
    let (l, ne) = (2.0, 10usize);
    let m = pipe_cantilever(l, ne, [0.0, 0.0, 1.0]);
    let dir = tempfile::tempdir().unwrap();
    let (free, _) = ccx_modes(&m, dir.path(), "beam", 6, 4);
    let mut damped = m.clone();
    for (a, b, dir) in [
        (4, Some(ne), Direction::Uy),
        (ne, None, Direction::Uz),
        (2, Some(6), Direction::Ux),
    ] {
        damped.discretes.push(Discrete {
            a,
            b,
            dir,
            stiffness: 0.0,
            damping: 50.0,
        });
    }
    let (with, _) = ccx_modes(&damped, dir.path(), "beam_dashpots", 6, 4);
    let text = read(&dir.path().join("beam_dashpots.inp"));
    assert_eq!(
        text.matches("TYPE=DASHPOTA").count(),
        3,
        "three dashpot groups"
    );
    assert_eq!(
        text.matches("*EQUATION").count(),
        1,
        "one tied helper (Uy, off-line)"
    );
    for (k, (a, b)) in free.iter().zip(&with).enumerate() {
        assert!(
            (a - b).abs() <= 1e-6 * a,
            "mode {}: ω² {a:e} without dashpots, {b:e} with",
            k + 1
        );
    }
}
