//! Exact deflation of the rigid-body modes from the stability certificate
//! (`certify_with_rigid_body`, `dashpot_control::deflate`): the bordered
//! inertia counts the uncontrolled rigid-body modes exactly, a controller
//! spring to ground breaks exactly the rigid motions it should, negative
//! stiffness is still caught, and the counts agree with a dense
//! generalized eigen solve of (Kt, Mt) on small models. One case (a stiff
//! free-free chain) has a rounding floor above the zero threshold: there
//! the two-shift count cannot decide, the deflated count can.
#![allow(non_snake_case)]

use dashpot_control::certify::{certify, certify_with_rigid_body, CertifyParams, Verdict};
use dashpot_control::deflate::null_subspace;
use dashpot_control::instrument::{instrument, DofRef};
use dashpot_control::network::{Element, ElementKind, Network, Port, GROUND};
use dashpot_control::{close_loop, Controller};
use dashpot_core::sparse;
use dashpot_core::{Direction, SecondOrderSystem, SparseMat};
use dashpot_fem::rigid::rigid_body_vectors;
use nalgebra::DMatrix;

/// A bare free-free truss-frame backbone (4 bays, 120 DOF), Rayleigh damped.
const STATION: &str = r#"
mass = "consistent"
[rayleigh]
alpha = 0.0
beta = 1.0e-4
[station]
bays = 4
bay_length = 2.5
width = 2.5
refine = 1
"#;

fn station() -> (dashpot_fem::Mesh, SecondOrderSystem) {
    let mesh = dashpot_fem::spec::parse_spec(STATION, "bare_station.toml").unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    (mesh, sys)
}

fn dense(a: &SparseMat) -> DMatrix<f64> {
    let d = a.to_dense();
    DMatrix::from_fn(d.nrows(), d.ncols(), |i, j| d[(i, j)])
}

/// Eigenvalues of `K φ = λ M φ` (dense, `M = L Lᵀ`), ascending.
fn generalized_eigenvalues(k: &SparseMat, m: &SparseMat) -> Vec<f64> {
    let l = dense(m).cholesky().expect("Mt > 0").l();
    let li = l.clone().try_inverse().unwrap();
    let a = &li * dense(k) * li.transpose();
    let a = (&a + a.transpose()) * 0.5;
    let mut ev: Vec<f64> = a.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(f64::total_cmp);
    ev
}

fn sigma(params: &CertifyParams) -> f64 {
    (2.0 * std::f64::consts::PI * params.zero_frequency_hz).powi(2)
}

/// Ports in ux, uy, uz at the nodes of `set`, each with a virtual absorber
/// (100 kg on 355 N/m, 56 N s/m to ground) and a 200 N s/m dashpot to
/// ground; `ground_springs` adds a spring of that stiffness from the
/// listed (set, direction) ports to ground.
fn network(
    mesh: &dashpot_fem::Mesh,
    sets: &[&str],
    ground_springs: &[(&str, Direction, f64)],
) -> Network {
    let mut net = Network::default();
    for set in sets {
        for &i in &mesh.node_sets[*set] {
            for d in [Direction::Ux, Direction::Uy, Direction::Uz] {
                let name = format!("{set}.{}.{d}", mesh.nodes[i].id);
                let dof = DofRef::node(mesh.nodes[i].id, d);
                net.add_absorber_port(&name, dof, 100.0, 355.0, 56.0, 200.0);
                for (s, dir, k) in ground_springs {
                    if s == set && *dir == d {
                        net.elements
                            .push(Element::new(ElementKind::Spring, &name, GROUND, *k));
                    }
                }
            }
        }
    }
    net
}

fn closed(
    mesh: &dashpot_fem::Mesh,
    plant: &SecondOrderSystem,
    net: &Network,
) -> (SecondOrderSystem, Controller) {
    let r = net.realize().unwrap();
    let inst = instrument(plant, &r.sensors, &r.actuators).unwrap();
    let cl = close_loop(&inst, &r.controller).unwrap();
    assert_eq!(cl.n(), plant.n() + r.controller.nc());
    let _ = mesh;
    (cl, r.controller)
}

/// `‖A v‖ / (‖A‖_max ‖v‖)` for every vector.
fn relative_residuals(a: &SparseMat, vs: &[Vec<f64>]) -> Vec<f64> {
    let amax = a.val().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    vs.iter()
        .map(|v| {
            let mut y = vec![0.0; a.nrows()];
            sparse::sym_matvec(a.as_ref(), v, &mut y);
            let ny = y.iter().map(|x| x * x).sum::<f64>().sqrt();
            let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            ny / (amax * nv)
        })
        .collect()
}

#[test]
fn free_free_station_deflates_its_six_rigid_body_modes_with_the_absorbers_following() {
    let (mesh, plant) = station();
    assert_eq!(plant.n(), 120);
    let rigid: Vec<Vec<f64>> = rigid_body_vectors(&mesh, &plant.dofs).into();
    let net = network(&mesh, &["backbone_end_a", "backbone_end_b"], &[]);
    let (cl, c) = closed(&mesh, &plant, &net);
    let params = CertifyParams::default();
    let cert = certify_with_rigid_body(&cl, Some(&c), Some(&rigid), &params).unwrap();
    let defl = cert.info.stiffness_deflation.as_ref().unwrap();
    assert_eq!((defl.candidates, defl.deflated), (6, 6), "{defl:?}");
    assert_eq!(cert.uncontrolled_rigid_body_modes, 6, "{}", cert.reason);
    assert_eq!(cert.stiffness.zero, 6);
    assert_eq!(cert.stiffness.negative, 0);
    assert_eq!(cert.stiffness.positive, cl.n() - 6);
    assert_eq!(cert.verdict, Verdict::Stable, "{}", cert.reason);
    assert!(
        cert.reason.contains("6 of 6 rigid-body motion(s)"),
        "{}",
        cert.reason
    );
    // the deflated vectors are null vectors of Kt to rounding, and each
    // absorber mass moves with its port (v_c = −Kc⁻¹ Kcp v_p)
    let ns = null_subspace(
        &cl.K,
        &cl.M,
        &rigid,
        params.rigid_tol,
        sigma(&params) / params.floor_margin,
    )
    .unwrap();
    for res in relative_residuals(&cl.K, &ns.vectors) {
        assert!(res < 1e-13, "‖Kt n‖ = {res:e}");
    }
    let np = plant.n();
    for v in &ns.vectors {
        for (k, port) in net.ports.iter().enumerate() {
            let DofRef::Node { node, dir } = port_dof(port) else {
                unreachable!()
            };
            let i = plant.dofs.index_of(node, dir).unwrap();
            assert!(
                (v[np + k] - v[i]).abs() <= 1e-12 * v.iter().fold(0.0f64, |m, x| m.max(x.abs())),
                "absorber {k} does not follow its port"
            );
        }
    }
    // dense cross-check: exactly 6 eigenvalues of (Kt, Mt) in (−σ, σ), none below
    let ev = generalized_eigenvalues(&cl.K, &cl.M);
    let s = sigma(&params);
    assert_eq!(
        ev.iter().filter(|l| l.abs() < s).count(),
        6,
        "{:?}",
        &ev[..8]
    );
    assert!(ev[0] > -s && ev[6] > 100.0 * s, "{:?}", &ev[..8]);
    // the two-shift count agrees here (the rounding floor is far below σ)
    let plain = certify(&cl, Some(&c), &params).unwrap();
    assert_eq!(plain.stiffness, cert.stiffness);
    assert_eq!(plain.verdict, cert.verdict);
}

fn port_dof(p: &Port) -> DofRef {
    p.terms[0].0.clone()
}

#[test]
fn a_controller_spring_to_ground_holds_exactly_the_rigid_motions_it_touches() {
    let (mesh, plant) = station();
    let rigid: Vec<Vec<f64>> = rigid_body_vectors(&mesh, &plant.dofs).into();
    let params = CertifyParams::default();
    let s = sigma(&params);
    // one x spring at each of the 4 end-a nodes: holds Tx and the rotations
    // that move those nodes in x (Ry, Rz about the end face); leaves Ty, Tz,
    // Rx — 3 free rigid motions
    for (springs, free) in [
        (vec![("backbone_end_a", Direction::Ux, 1e5)], 3),
        (
            vec![
                ("backbone_end_a", Direction::Ux, 1e5),
                ("backbone_end_a", Direction::Uy, 1e5),
                ("backbone_end_a", Direction::Uz, 1e5),
            ],
            0,
        ),
    ] {
        let net = network(&mesh, &["backbone_end_a"], &springs);
        let (cl, c) = closed(&mesh, &plant, &net);
        let cert = certify_with_rigid_body(&cl, Some(&c), Some(&rigid), &params).unwrap();
        let defl = cert.info.stiffness_deflation.as_ref().unwrap();
        assert_eq!(defl.deflated, free, "{defl:?}");
        assert_eq!(cert.uncontrolled_rigid_body_modes, free, "{}", cert.reason);
        assert_eq!(cert.stiffness.zero, free);
        assert_eq!(cert.stiffness.negative, 0);
        // the broken directions are far above the acceptance threshold
        for r in &defl.residuals[free..] {
            assert!(*r > 1e3 * defl.threshold, "{defl:?}");
        }
        let ev = generalized_eigenvalues(&cl.K, &cl.M);
        assert_eq!(ev.iter().filter(|l| l.abs() < s).count(), free);
        assert!(ev[free] > s, "held rigid modes above the threshold");
        if free > 0 {
            assert_eq!(cert.verdict, Verdict::Stable, "{}", cert.reason);
        } else {
            // Kt > 0; Dt (Rayleigh + dashpots) is checked densely
            assert_ne!(cert.verdict, Verdict::NotCertified, "{}", cert.reason);
            assert!(
                !cert.reason.contains("rigid-body motion"),
                "{}",
                cert.reason
            );
        }
    }
}

/// Free-free chain of `n` unit masses on springs `k` (x DOFs only).
fn chain(n: usize, k: f64) -> (dashpot_fem::Mesh, SecondOrderSystem) {
    let mut spec = format!("[chain]\nmasses = [{}]\n", vec!["1.0"; n].join(", "));
    for i in 1..n {
        spec.push_str(&format!(
            "[[chain.link]]\na = {i}\nb = {}\nk = {k:e}\n",
            i + 1
        ));
    }
    let mesh = dashpot_fem::spec::parse_spec(&spec, "chain.toml").unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    (mesh, sys)
}

/// `K += k (e_i − e_j)(e_i − e_j)ᵀ` (or `k e_i e_iᵀ` when `j` is None).
fn add_spring(sys: &mut SecondOrderSystem, i: usize, j: Option<usize>, k: f64) {
    let n = sys.n();
    let mut t = vec![(i, i, k)];
    if let Some(j) = j {
        t.extend([(j, j, k), (i, j, -k), (j, i, -k)]);
    }
    let extra = sparse::from_triplets(n, n, &t);
    sys.K = sparse::linear_combination(&[(1.0, &sys.K), (1.0, &extra)]);
}

#[test]
fn negative_stiffness_is_still_caught_with_and_without_deflation() {
    let params = CertifyParams::default();
    let s = sigma(&params);
    // (a) a negative link between two masses: the rigid translation stays a
    // null vector, the complement has one negative eigenvalue
    let (mesh, mut sys) = chain(20, 100.0);
    let rigid: Vec<Vec<f64>> = rigid_body_vectors(&mesh, &sys.dofs).into();
    add_spring(&mut sys, 9, Some(10), -150.0);
    let ev = generalized_eigenvalues(&sys.K, &sys.M);
    assert_eq!(ev.iter().filter(|l| **l < -s).count(), 1, "{:?}", &ev[..3]);
    let cert = certify_with_rigid_body(&sys, None, Some(&rigid), &params).unwrap();
    let defl = cert.info.stiffness_deflation.as_ref().unwrap();
    assert_eq!((defl.candidates, defl.deflated), (1, 1), "{defl:?}");
    assert_eq!(cert.stiffness.negative, 1, "{:?}", cert.stiffness);
    assert_eq!(cert.stiffness.zero, 1);
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason.contains("negative eigenvalue") && cert.reason.contains("complement"),
        "{}",
        cert.reason
    );
    // (b) a negative spring to ground: breaks the rigid translation, caught
    // by the two-shift count on the whole of Kt
    let (_, mut sys) = chain(20, 100.0);
    add_spring(&mut sys, 0, None, -5.0);
    let cert = certify_with_rigid_body(&sys, None, Some(&rigid), &params).unwrap();
    assert_eq!(cert.info.stiffness_deflation.as_ref().unwrap().deflated, 0);
    assert_eq!(cert.stiffness.negative, 1, "{:?}", cert.stiffness);
    assert_eq!(cert.verdict, Verdict::NotCertified, "{}", cert.reason);
    assert!(
        cert.reason.contains("diverges statically"),
        "{}",
        cert.reason
    );
}

#[test]
fn stiff_chain_rounding_floor_above_the_threshold_is_decided_only_by_deflation() {
    // k = 1e14 N/m on unit masses: ε·tr K/tr M ≈ 0.04 rad²/s², above
    // σ_K = (2π·10 mHz)² ≈ 0.004, while the first flexible mode is at
    // λ₁ = 4k sin²(π/2n) ≈ 2e10
    let n = 200;
    let (mesh, sys) = chain(n, 1e14);
    let rigid: Vec<Vec<f64>> = rigid_body_vectors(&mesh, &sys.dofs).into();
    let params = CertifyParams::default();
    let s = sigma(&params);
    let cert = certify_with_rigid_body(&sys, None, Some(&rigid), &params).unwrap();
    assert!(
        cert.info.stiffness_floor > s,
        "{:e}",
        cert.info.stiffness_floor
    );
    assert_eq!(cert.stiffness.zero, 1, "{:?}", cert.stiffness);
    assert_eq!(cert.stiffness.negative, 0);
    assert_eq!(cert.uncontrolled_rigid_body_modes, 1);
    assert_eq!(cert.verdict, Verdict::Stable, "{}", cert.reason);
    assert!(cert.reason.contains("deflated exactly"), "{}", cert.reason);
    eprintln!("deflated: {}", cert.reason);
    // the two-shift count says so instead of guessing
    let plain = certify(&sys, None, &params).unwrap();
    eprintln!("two-shift: {} ({:?})", plain.reason, plain.stiffness);
    assert!(
        plain.reason.contains("rounding floor") && plain.reason.contains("not 100x below"),
        "{}",
        plain.reason
    );
    assert_eq!(plain.verdict, Verdict::NotCertified);
    assert!(
        plain.reason.contains("singular to working precision")
            || plain.reason.contains("may be rounding"),
        "{}",
        plain.reason
    );
}

#[test]
fn wrong_length_rigid_vectors_are_a_dimension_error() {
    let (_, sys) = chain(5, 1.0);
    let bad = vec![vec![1.0; 7]];
    let err = certify_with_rigid_body(&sys, None, Some(&bad), &CertifyParams::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("rigid-body vector"), "{err}");
}

/// A chain from the fem spec: unit masses (`n`), `links` (1-based node
/// ids, `None` = ground).
fn chain_links(
    n: usize,
    links: &[(usize, Option<usize>, f64)],
) -> (dashpot_fem::Mesh, SecondOrderSystem) {
    let mut spec = format!("[chain]\nmasses = [{}]\n", vec!["1.0"; n].join(", "));
    for (a, b, k) in links {
        spec.push_str(&format!("[[chain.link]]\na = {a}\nk = {k:e}\n"));
        if let Some(b) = b {
            spec.push_str(&format!("b = {b}\n"));
        }
    }
    let mesh = dashpot_fem::spec::parse_spec(&spec, "chain.toml").unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    (mesh, sys)
}

fn stiff_links(n: usize, k: f64) -> Vec<(usize, Option<usize>, f64)> {
    (1..n).map(|i| (i, Some(i + 1), k)).collect()
}

#[test]
fn every_rounding_limited_not_certified_reason() {
    let params = CertifyParams::default();
    // (a) a genuine negative spring to ground on a stiff chain whose
    // rounding floor (4.4e-4) is not 100x below σ_K (3.9e-3), no rigid
    // vector survives: the count cannot tell rounding from divergence
    let (mesh, mut sys) = chain(200, 1e12);
    let rigid: Vec<Vec<f64>> = rigid_body_vectors(&mesh, &sys.dofs).into();
    add_spring(&mut sys, 0, None, -1e3);
    let cert = certify_with_rigid_body(&sys, None, Some(&rigid), &params).unwrap();
    assert_eq!(cert.stiffness.negative, 1, "{:?}", cert.stiffness);
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason.contains("may be rounding of rigid-body modes"),
        "{}",
        cert.reason
    );
    // (b) the same for Dt: a stiff dashpot chain (floor 4.4e-7 vs σ_D =
    // 1e-7) with a negative dashpot to ground, on a grounded Kt > 0
    let mut grounded = stiff_links(200, 1.0);
    grounded.push((1, None, 1.0));
    let (_, mut sys) = chain_links(200, &grounded);
    let (_, dsys) = chain(200, 1e9);
    sys.D = dsys.K;
    let mut tmp = SecondOrderSystem::new(
        sys.dofs.clone(),
        sys.M.clone(),
        sys.D.clone(),
        sys.D.clone(),
    );
    add_spring(&mut tmp, 0, None, -100.0);
    sys.D = tmp.K;
    let cert = certify(&sys, None, &params).unwrap();
    assert_eq!(cert.damping.negative, 1, "{:?}", cert.damping);
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason.contains("Dt has 1 negative pivot") && cert.reason.contains("may be rounding"),
        "{}",
        cert.reason
    );
}

#[test]
fn controller_blocks_and_mass_that_are_not_definite_are_not_certified() {
    use dashpot_control::instrument::{Actuator, Quantity, Sensor};
    // Example 1's plant and controller with one block made indefinite
    let p = sparse::Pattern::from_entries(1, std::iter::empty());
    let plant = SecondOrderSystem::new(
        dashpot_core::DofMap::scalar_chain(1),
        p.assemble([(0, 0, 1.0)]),
        p.zeros(),
        p.assemble([(0, 0, 4.0)]),
    );
    let plant = instrument(
        &plant,
        &[Sensor::at("x", Quantity::Displacement, DofRef::label("x1"))],
        &[Actuator::at("f", DofRef::label("x1"))],
    )
    .unwrap();
    let one = |v: f64| sparse::from_triplets(1, 1, &[(0, 0, v)]);
    let base = Controller {
        dofs: Controller::labels(1),
        Mc: one(0.5),
        Dc: one(0.3),
        Kc: one(10.0),
        Bc: one(10.0),
        Hac: one(0.0),
        Hvc: one(0.0),
        Hdc: one(10.0),
        G: one(10.0),
    };
    let params = CertifyParams::default();
    let ok = certify(&close_loop(&plant, &base).unwrap(), Some(&base), &params).unwrap();
    assert_eq!(ok.verdict, Verdict::AsymptoticallyStable, "{}", ok.reason);
    for (c, expect) in [
        (
            Controller {
                Mc: one(-0.5),
                ..base.clone()
            },
            "Mc is not positive definite",
        ),
        (
            Controller {
                Dc: one(-0.3),
                ..base.clone()
            },
            "Dc is not positive semidefinite",
        ),
    ] {
        let cert = certify(&close_loop(&plant, &c).unwrap(), Some(&c), &params).unwrap();
        assert_eq!(cert.verdict, Verdict::NotCertified);
        assert!(cert.reason.starts_with(expect), "{}", cert.reason);
    }
    // a closed loop whose Mt is indefinite (no controller given)
    let p2 = sparse::Pattern::from_entries(2, std::iter::empty());
    let bad = SecondOrderSystem::new(
        dashpot_core::DofMap::scalar_chain(2),
        p2.assemble([(0, 0, 1.0), (1, 1, -1.0)]),
        p2.zeros(),
        p2.assemble([(0, 0, 1.0), (1, 1, 1.0)]),
    );
    let cert = certify(&bad, None, &params).unwrap();
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason
            .starts_with("Mt is not positive definite (1 negative"),
        "{}",
        cert.reason
    );
}
