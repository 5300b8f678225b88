//! The paper's Examples 1–4: closed-loop matrices (Eq. 32, 37, the 4×4 of
//! Example 3, Example 4 with the corrected mass matrix), the large-kc
//! limits Eq. 33 and 35 from the closed-loop eigenvalues, and the physical
//! and matrix input forms giving the same closed loop.
#![allow(non_snake_case)]

use dashpot_control::certify::{certify, CertifyParams, Verdict};
use dashpot_control::close_loop;
use dashpot_control::design::{design, Coupling, MatrixDesign};
use dashpot_control::instrument::{instrument, Actuator, DofRef, Quantity, Sensor};
use dashpot_control::network::{Element, ElementKind, Network, Port, VirtualMass};
use dashpot_core::sparse::Pattern;
use dashpot_core::DofMap;
use dashpot_core::SecondOrderSystem;
use faer::Mat;
use nalgebra::DMatrix;

/// Spring–mass chain: ground –k[0]– m[0] –k[1]– m[1] …, no plant damping.
fn chain(m: &[f64], k: &[f64]) -> SecondOrderSystem {
    let n = m.len();
    let mut e = Vec::new();
    for i in 0..n {
        e.push((i, i));
        if i + 1 < n {
            e.push((i, i + 1));
            e.push((i + 1, i));
        }
    }
    let p = Pattern::from_entries(n, e.into_iter());
    let mut kt = Vec::new();
    for (i, &ki) in k.iter().enumerate().take(n) {
        kt.push((i, i, ki));
        if i > 0 {
            kt.push((i - 1, i - 1, ki));
            kt.push((i - 1, i, -ki));
            kt.push((i, i - 1, -ki));
        }
    }
    let M = p.assemble((0..n).map(|i| (i, i, m[i])));
    SecondOrderSystem::new(DofMap::scalar_chain(n), M, p.zeros(), p.assemble(kt))
}

fn dense(a: &dashpot_core::SparseMat) -> DMatrix<f64> {
    let d = a.to_dense();
    DMatrix::from_fn(d.nrows(), d.ncols(), |i, j| d[(i, j)])
}

fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what}: shape");
    let scale = b.amax().max(1.0);
    let err = (a - b).amax();
    assert!(
        err <= 1e-14 * scale,
        "{what}: error {err:e}\n{a}\nexpected\n{b}"
    );
}

fn m1(v: f64) -> Mat<f64> {
    Mat::from_fn(1, 1, |_, _| v)
}

/// A chain plant with a displacement sensor and a force actuator on its
/// last mass `x{n}`, and the matrix-form virtual absorber of Examples 1
/// and 2 on it: Mc = mc, Dc = dc, Kc = kc, u = kc (xc − x) (Eq. 31).
fn absorber_on_last_mass(
    m: &[f64],
    k: &[f64],
    mc: f64,
    dc: f64,
    kc: f64,
) -> (SecondOrderSystem, dashpot_control::Controller) {
    let x = format!("x{}", m.len());
    let plant = instrument(
        &chain(m, k),
        &[Sensor::at(
            format!("{x}.d"),
            Quantity::Displacement,
            DofRef::label(&x),
        )],
        &[Actuator::at(format!("f{}", m.len()), DofRef::label(&x))],
    )
    .unwrap();
    let mut d = MatrixDesign::new(1);
    d.Mc = m1(mc);
    d.Dc = m1(dc);
    d.Kc = m1(kc);
    d.displacement.coupling = Coupling::Output(m1(kc));
    let c = design(&plant, &d).unwrap();
    (plant, c)
}

/// Example 1 in matrix form: displacement sensor + force on x1,
/// Mc = mc, Dc = dc, Kc = kc, Hdc = kc (Eq. 31: u = kc (xc − x)).
fn example1_matrix(m: f64, k: f64, mc: f64, dc: f64, kc: f64) -> SecondOrderSystem {
    let (plant, c) = absorber_on_last_mass(&[m], &[k], mc, dc, kc);
    // Eq. 31: Bc = kc, G = kc
    assert!((c.G.to_dense()[(0, 0)] - kc).abs() <= 1e-14 * kc);
    assert!((c.Bc.to_dense()[(0, 0)] - kc).abs() <= 1e-14 * kc);
    close_loop(&plant, &c).unwrap()
}

#[test]
fn example1_eq32_closed_loop_matrices() {
    let (m, k, mc, dc, kc) = (2.0, 3.0, 0.7, 0.25, 11.0);
    let cl = example1_matrix(m, k, mc, dc, kc);
    assert_close(
        &dense(&cl.M),
        &DMatrix::from_row_slice(2, 2, &[m, 0.0, 0.0, mc]),
        "Mt",
    );
    assert_close(
        &dense(&cl.D),
        &DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, dc]),
        "Dt",
    );
    assert_close(
        &dense(&cl.K),
        &DMatrix::from_row_slice(2, 2, &[k + kc, -kc, -kc, kc]),
        "Kt",
    );
    assert_eq!(cl.dofs.label(1), "xc1");
    // "always stable, asymptotically stable for dc > 0"
    let cert = certify(&cl, None, &CertifyParams::default()).unwrap();
    assert_eq!(
        cert.verdict,
        Verdict::AsymptoticallyStable,
        "{}",
        cert.reason
    );
    let cl0 = example1_matrix(m, k, mc, 0.0, kc);
    let cert0 = certify(&cl0, None, &CertifyParams::default()).unwrap();
    assert_eq!(cert0.verdict, Verdict::Stable, "{}", cert0.reason);
}

/// Eigenvalues of M x'' + D x' + K x = 0 from the (small, dense) companion form.
fn eigenvalues(cl: &SecondOrderSystem) -> Vec<nalgebra::Complex<f64>> {
    let (m, d, k) = (dense(&cl.M), dense(&cl.D), dense(&cl.K));
    let n = m.nrows();
    let minv = m.try_inverse().unwrap();
    let mut a = DMatrix::zeros(2 * n, 2 * n);
    a.view_mut((0, n), (n, n))
        .copy_from(&DMatrix::identity(n, n));
    a.view_mut((n, 0), (n, n)).copy_from(&(-&minv * k));
    a.view_mut((n, n), (n, n)).copy_from(&(-&minv * d));
    a.complex_eigenvalues().iter().copied().collect()
}

#[test]
fn example1_large_kc_limits_eq33_eq35() {
    let (m, k, mc, dc): (f64, f64, f64, f64) = (1.0, 4.0, 0.5, 0.2);
    let wn = (k / (m + mc)).sqrt(); // Eq. 33
    let zeta = dc / (2.0 * (k * (m + mc)).sqrt()); // Eq. 35
    let mut errors = Vec::new();
    for kc in [1e3, 1e5, 1e7] {
        let cl = example1_matrix(m, k, mc, dc, kc);
        let ev = eigenvalues(&cl);
        // the slow pair is the one with the smallest modulus
        let slow = ev
            .iter()
            .filter(|l| l.im > 0.0)
            .min_by(|a, b| a.norm().partial_cmp(&b.norm()).unwrap())
            .copied()
            .unwrap();
        let w = slow.norm();
        let z = -slow.re / w;
        errors.push(((w - wn).abs() / wn, (z - zeta).abs() / zeta));
    }
    let (ew, ez) = errors[2];
    assert!(ew < 1e-6 && ez < 1e-5, "kc = 1e7: errors {ew:e} {ez:e}");
    // and the error shrinks as kc grows (the limit is approached, not hit by accident)
    assert!(
        errors[0].0 > errors[1].0 && errors[1].0 > errors[2].0,
        "{errors:?}"
    );
    assert!(
        errors[0].1 > errors[1].1 && errors[1].1 > errors[2].1,
        "{errors:?}"
    );
}

#[test]
fn example2_eq37() {
    let (m1_, m2, k1, k2, mc, dc, kc) = (1.5, 0.8, 3.0, 2.0, 0.4, 0.3, 7.0);
    let (plant, c) = absorber_on_last_mass(&[m1_, m2], &[k1, k2], mc, dc, kc);
    let cl = close_loop(&plant, &c).unwrap();
    #[rustfmt::skip]
    let kt = DMatrix::from_row_slice(3, 3, &[
        k1 + k2, -k2, 0.0,
        -k2, k2 + kc, -kc,
        0.0, -kc, kc]);
    assert_close(&dense(&cl.K), &kt, "Kt (Eq. 37)");
    assert_close(
        &dense(&cl.M),
        &DMatrix::from_diagonal(&nalgebra::dvector![m1_, m2, mc]),
        "Mt",
    );
    assert_close(
        &dense(&cl.D),
        &DMatrix::from_diagonal(&nalgebra::dvector![0.0, 0.0, dc]),
        "Dt",
    );
}

fn example3_physical(
    m: [f64; 2],
    k: [f64; 2],
    mc: [f64; 2],
    dc: [f64; 2],
    kc: [f64; 2],
) -> SecondOrderSystem {
    let net = Network {
        ports: vec![
            Port::at("p1", DofRef::label("x1")),
            Port::at("p2", DofRef::label("x2")),
        ],
        masses: vec![
            VirtualMass {
                name: "xc1".into(),
                mass: mc[0],
                relative_to: None,
            },
            VirtualMass {
                name: "xc2".into(),
                mass: mc[1],
                relative_to: None,
            },
        ],
        elements: vec![
            Element::new(ElementKind::Spring, "p1", "xc1", kc[0]),
            Element::new(ElementKind::Spring, "p2", "xc2", kc[1]),
            Element::new(ElementKind::Dashpot, "xc1", "ground", dc[0]),
            Element::new(ElementKind::Dashpot, "xc2", "ground", dc[1]),
        ],
    };
    let r = net.realize().unwrap();
    let plant = instrument(&chain(&m, &k), &r.sensors, &r.actuators).unwrap();
    close_loop(&plant, &r.controller).unwrap()
}

#[test]
fn example3_4x4_both_forms() {
    let (m, k, mc, dc, kc) = ([1.0, 2.0], [3.0, 5.0], [0.5, 0.25], [0.1, 0.2], [6.0, 9.0]);
    let phys = example3_physical(m, k, mc, dc, kc);
    #[rustfmt::skip]
    let kt = DMatrix::from_row_slice(4, 4, &[
        k[0] + k[1] + kc[0], -k[1], -kc[0], 0.0,
        -k[1], k[1] + kc[1], 0.0, -kc[1],
        -kc[0], 0.0, kc[0], 0.0,
        0.0, -kc[1], 0.0, kc[1]]);
    assert_close(&dense(&phys.K), &kt, "Kt (Example 3)");
    assert_close(
        &dense(&phys.M),
        &DMatrix::from_diagonal(&nalgebra::dvector![m[0], m[1], mc[0], mc[1]]),
        "Mt",
    );
    assert_close(
        &dense(&phys.D),
        &DMatrix::from_diagonal(&nalgebra::dvector![0.0, 0.0, dc[0], dc[1]]),
        "Dt",
    );
    // matrix form (Eq. 38-39): Kc = diag(kc), Hdc = diag(kc)
    let plant = instrument(
        &chain(&m, &k),
        &[
            Sensor::at("p1.d", Quantity::Displacement, DofRef::label("x1")),
            Sensor::at("p2.d", Quantity::Displacement, DofRef::label("x2")),
        ],
        &[
            Actuator::at("p1", DofRef::label("x1")),
            Actuator::at("p2", DofRef::label("x2")),
        ],
    )
    .unwrap();
    let diag = |a: [f64; 2]| Mat::from_fn(2, 2, |i, j| if i == j { a[i] } else { 0.0 });
    let mut d = MatrixDesign::new(2);
    d.Mc = diag(mc);
    d.Dc = diag(dc);
    d.Kc = diag(kc);
    d.displacement.coupling = Coupling::Output(diag(kc));
    let mat = close_loop(&plant, &design(&plant, &d).unwrap()).unwrap();
    for (a, b, w) in [
        (&mat.M, &phys.M, "Mt"),
        (&mat.D, &phys.D, "Dt"),
        (&mat.K, &phys.K, "Kt"),
    ] {
        assert_close(&dense(a), &dense(b), w);
    }
    let cert = certify(&phys, None, &CertifyParams::default()).unwrap();
    assert_eq!(
        cert.verdict,
        Verdict::AsymptoticallyStable,
        "{}",
        cert.reason
    );
}

#[test]
fn example4_acceleration_feedback_corrected_mass_matrix() {
    let (m, k, mc, dc, kc) = (2.0, 5.0, 0.75, 0.3, 4.0);
    // matrix form, the paper's choice Bbar = −Ha = 1 (the sensor reads −x'')
    let plant = instrument(
        &chain(&[m], &[k]),
        &[Sensor {
            label: "a".into(),
            quantity: Quantity::Acceleration,
            terms: vec![(DofRef::label("x1"), -1.0)],
        }],
        &[Actuator::at("f", DofRef::label("x1"))],
    )
    .unwrap();
    let mut d = MatrixDesign::new(1);
    d.Mc = m1(mc);
    d.Dc = m1(dc);
    d.Kc = m1(kc);
    d.acceleration.coupling = Coupling::Bbar(m1(1.0));
    let c = design(&plant, &d).unwrap();
    // u = −mc (xc'' + x''): Hac = −mc, and −G y = −G (−x'') = −mc x''  ⇒  G = −mc
    assert!((c.Hac.to_dense()[(0, 0)] + mc).abs() < 1e-15);
    assert!((c.G.to_dense()[(0, 0)] + mc).abs() < 1e-15);
    let cl = close_loop(&plant, &c).unwrap();
    // corrected: lower-right entry mc (printed m)
    assert_close(
        &dense(&cl.M),
        &DMatrix::from_row_slice(2, 2, &[m + mc, mc, mc, mc]),
        "Mt",
    );
    assert_close(
        &dense(&cl.D),
        &DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, dc]),
        "Dt",
    );
    assert_close(
        &dense(&cl.K),
        &DMatrix::from_row_slice(2, 2, &[k, 0.0, 0.0, kc]),
        "Kt",
    );
    // physical form: mc relative to the plant mass, spring and dashpot between them
    let net = Network {
        ports: vec![Port::at("m", DofRef::label("x1"))],
        masses: vec![VirtualMass {
            name: "xc".into(),
            mass: mc,
            relative_to: Some("m".into()),
        }],
        elements: vec![
            Element::new(ElementKind::Spring, "xc", "m", kc),
            Element::new(ElementKind::Dashpot, "xc", "m", dc),
        ],
    };
    let r = net.realize().unwrap();
    assert_eq!(r.sensors.len(), 1, "acceleration sensing only");
    assert_eq!(r.sensors[0].quantity, Quantity::Acceleration);
    let p2 = instrument(&chain(&[m], &[k]), &r.sensors, &r.actuators).unwrap();
    let cl2 = close_loop(&p2, &r.controller).unwrap();
    for (a, b, w) in [
        (&cl.M, &cl2.M, "Mt"),
        (&cl.D, &cl2.D, "Dt"),
        (&cl.K, &cl2.K, "Kt"),
    ] {
        assert_close(&dense(a), &dense(b), w);
    }
    let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
    assert_eq!(
        cert.verdict,
        Verdict::AsymptoticallyStable,
        "{}",
        cert.reason
    );
}

#[test]
fn example1_physical_equals_matrix_form() {
    let (m, k, mc, dc, kc) = (2.0, 3.0, 0.7, 0.25, 11.0);
    let net = Network {
        ports: vec![Port::at("m", DofRef::label("x1"))],
        masses: vec![VirtualMass {
            name: "xc1".into(),
            mass: mc,
            relative_to: None,
        }],
        elements: vec![
            Element::new(ElementKind::Spring, "m", "xc1", kc),
            Element::new(ElementKind::Dashpot, "xc1", "ground", dc),
        ],
    };
    let r = net.realize().unwrap();
    let plant = instrument(&chain(&[m], &[k]), &r.sensors, &r.actuators).unwrap();
    let phys = close_loop(&plant, &r.controller).unwrap();
    let mat = example1_matrix(m, k, mc, dc, kc);
    for (a, b, w) in [
        (&mat.M, &phys.M, "Mt"),
        (&mat.D, &phys.D, "Dt"),
        (&mat.K, &phys.K, "Kt"),
    ] {
        assert_close(&dense(a), &dense(b), w);
    }
    // the controller matrices too (same sensor and actuator)
    let c = &r.controller;
    for (a, b) in [
        (c.Kc.to_dense()[(0, 0)], kc),
        (c.Hdc.to_dense()[(0, 0)], kc),
        (c.Bc.to_dense()[(0, 0)], kc),
        (c.G.to_dense()[(0, 0)], kc),
    ] {
        assert_eq!(a, b);
    }
}
