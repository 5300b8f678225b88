//! Passivity and robustness: infinite gain margin (certified as the gains
//! scale from 1e-6 to 1e6), random noncollocated designs satisfying Eq. 15
//! give symmetric positive semidefinite Kt obeying Eq. 29, violated
//! placement and non-passive controllers are rejected with their reasons.
#![allow(non_snake_case)]

use dashpot_control::certify::{certify, certify_design, CertifyParams, Verdict};
use dashpot_control::design::{design, direct_velocity_feedback, Coupling, MatrixDesign};
use dashpot_control::instrument::{instrument, Actuator, DofRef, Quantity, Sensor};
use dashpot_control::{close_loop, ControlError, Controller};
use dashpot_core::sparse::{self, Pattern};
use dashpot_core::{DofMap, SecondOrderSystem};
use faer::Mat;
use nalgebra::{DMatrix, DVector};

/// Deterministic pseudo-random numbers in [-1, 1) (xorshift; committed seeds).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn chain(m: &[f64], k: &[f64]) -> SecondOrderSystem {
    let n = m.len();
    let mut e = Vec::new();
    let mut kt = Vec::new();
    for (i, &ki) in k.iter().enumerate().take(n) {
        e.push((i, i));
        kt.push((i, i, ki));
        if i > 0 {
            e.push((i - 1, i));
            e.push((i, i - 1));
            kt.push((i - 1, i - 1, ki));
            kt.push((i - 1, i, -ki));
            kt.push((i, i - 1, -ki));
        }
    }
    let p = Pattern::from_entries(n, e.into_iter());
    let M = p.assemble((0..n).map(|i| (i, i, m[i])));
    SecondOrderSystem::new(DofMap::scalar_chain(n), M, p.zeros(), p.assemble(kt))
}

fn dense(a: &dashpot_core::SparseMat) -> DMatrix<f64> {
    let d = a.to_dense();
    DMatrix::from_fn(d.nrows(), d.ncols(), |i, j| d[(i, j)])
}

fn spd(rng: &mut Rng, n: usize) -> Mat<f64> {
    let a = Mat::from_fn(n, n, |_, _| rng.next());
    let mut s = &a * a.transpose();
    for i in 0..n {
        s[(i, i)] += 0.5;
    }
    s
}

fn collocated_example2() -> SecondOrderSystem {
    instrument(
        &chain(&[1.0, 2.0], &[3.0, 1.5]),
        &[
            Sensor::at("x2.d", Quantity::Displacement, DofRef::label("x2")),
            Sensor::at("x2.v", Quantity::Velocity, DofRef::label("x2")),
        ],
        &[Actuator::at("f2", DofRef::label("x2"))],
    )
    .unwrap()
}

#[test]
fn infinite_gain_margin_dynamic_and_dvf() {
    let plant = collocated_example2();
    let one = |v: f64| Mat::from_fn(1, 1, |_, _| v);
    for e in -6..=6 {
        let s = 10f64.powi(e);
        // dynamic displacement controller with every gain scaled by s
        let mut d = MatrixDesign::new(1);
        d.Mc = one(0.5 * s);
        d.Dc = one(0.3 * s);
        d.Kc = one(4.0 * s);
        d.displacement.coupling = Coupling::Output(one(4.0 * s));
        let c = design(&plant, &d).unwrap();
        let cl = close_loop(&plant, &c).unwrap();
        let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
        assert_eq!(
            cert.verdict,
            Verdict::AsymptoticallyStable,
            "s = {s:e}: {}",
            cert.reason
        );
        assert_eq!(cert.mass.positive, 3);
        assert_eq!(cert.stiffness.positive, 3);
        // direct velocity feedback G = L Lᵀ Cb with L = sqrt(s)
        let c = direct_velocity_feedback(&plant, &one(s.sqrt())).unwrap();
        let cl = close_loop(&plant, &c).unwrap();
        let dt = dense(&cl.D);
        assert!((dt[(1, 1)] - s).abs() <= 1e-12 * s, "Eq. 7: D + B L Lᵀ Bᵀ");
        let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
        assert_eq!(
            cert.verdict,
            Verdict::AsymptoticallyStable,
            "DVF s = {s:e}: {}",
            cert.reason
        );
    }
}

#[test]
fn random_noncollocated_designs_satisfying_eq15_give_psd_kt() {
    let mut rng = Rng(0x9E3779B97F4A7C15);
    for trial in 0..20 {
        let n = 6;
        let m: Vec<f64> = (0..n).map(|_| 1.0 + 0.5 * rng.next()).collect();
        let k: Vec<f64> = (0..n).map(|_| 2.0 + rng.next()).collect();
        let base = chain(&m, &k);
        // 4 displacement sensors, each a random combination of 2-3 DOFs
        let ms = 4;
        let mut hd = vec![vec![0.0; n]; ms];
        let sensors: Vec<Sensor> = (0..ms)
            .map(|i| {
                let terms: Vec<(DofRef, f64)> = (0..n)
                    .filter(|j| (i + j + trial) % 3 != 0)
                    .take(3)
                    .map(|j| {
                        let c = rng.next();
                        hd[i][j] += c;
                        (DofRef::Index(j), c)
                    })
                    .collect();
                Sensor {
                    label: format!("s{i}"),
                    quantity: Quantity::Displacement,
                    terms,
                }
            })
            .collect();
        // 2 actuators with Bᵀ = Qb Hd for a random Qb: noncollocated, but Eq. 15 holds
        let p = 2;
        let actuators: Vec<Actuator> = (0..p)
            .map(|a| {
                let q: Vec<f64> = (0..ms).map(|_| rng.next()).collect();
                let terms = (0..n)
                    .map(|j| {
                        (
                            DofRef::Index(j),
                            (0..ms).map(|i| q[i] * hd[i][j]).sum::<f64>(),
                        )
                    })
                    .filter(|t| t.1 != 0.0)
                    .collect();
                Actuator {
                    label: format!("a{a}"),
                    terms,
                }
            })
            .collect();
        let plant = instrument(&base, &sensors, &actuators).unwrap();
        let nc = 3;
        let mut d = MatrixDesign::new(nc);
        d.Mc = spd(&mut rng, nc);
        d.Dc = spd(&mut rng, nc);
        d.Kc = spd(&mut rng, nc);
        let hdc = Mat::from_fn(p, nc, |_, _| rng.next());
        d.displacement.coupling = Coupling::Output(hdc);
        let c = design(&plant, &d).unwrap();
        let cl = close_loop(&plant, &c).unwrap();
        let kt = dense(&cl.K);
        assert_eq!(kt, kt.transpose(), "trial {trial}: Kt exactly symmetric");
        let ev = kt.clone().symmetric_eigenvalues();
        let scale = ev.amax();
        assert!(
            ev.min() > -1e-10 * scale,
            "trial {trial}: Kt eigenvalues {ev}"
        );
        // Eq. 29: xtᵀ Kt xt = xᵀ K x + (B̄ Hd x − xc)ᵀ Kc (B̄ Hd x − xc), B̄ = Kc⁻¹ Bc
        let kc = DMatrix::from_fn(nc, nc, |i, j| d.Kc[(i, j)]);
        let bbar = kc.clone().try_inverse().unwrap() * dense(&c.Bc);
        let hdm = dense(&plant.Hd);
        let kk = dense(&plant.K);
        for _ in 0..3 {
            let xt = DVector::from_fn(n + nc, |_, _| rng.next());
            let x = xt.rows(0, n).into_owned();
            let xc = xt.rows(n, nc).into_owned();
            let r = &bbar * &hdm * &x - &xc;
            let lhs = (xt.transpose() * &kt * &xt)[(0, 0)];
            let rhs = (x.transpose() * &kk * &x)[(0, 0)] + (r.transpose() * &kc * &r)[(0, 0)];
            assert!(
                (lhs - rhs).abs() <= 1e-10 * lhs.abs().max(1.0),
                "trial {trial}: Eq. 29 {lhs} vs {rhs}"
            );
        }
        let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
        assert_ne!(
            cert.verdict,
            Verdict::NotCertified,
            "trial {trial}: {}",
            cert.reason
        );
        assert_eq!(cert.stiffness.negative, 0);
    }
}

#[test]
fn random_acceleration_designs_give_pd_mt() {
    let mut rng = Rng(12345);
    for trial in 0..10 {
        let n = 5;
        let base = chain(&[1.0; 5], &[1.0; 5]);
        let sensors: Vec<Sensor> = (0..3)
            .map(|i| Sensor {
                label: format!("a{i}"),
                quantity: Quantity::Acceleration,
                terms: vec![(DofRef::Index(i), 1.0), (DofRef::Index(i + 2), rng.next())],
            })
            .collect();
        // actuators collocated with two of the sensors
        let actuators: Vec<Actuator> = sensors[..2]
            .iter()
            .map(|s| Actuator {
                label: format!("f{}", s.label),
                terms: s.terms.clone(),
            })
            .collect();
        let plant = instrument(&base, &sensors, &actuators).unwrap();
        let mut d = MatrixDesign::new(2);
        d.Mc = spd(&mut rng, 2);
        d.Dc = spd(&mut rng, 2);
        d.Kc = spd(&mut rng, 2);
        d.acceleration.coupling = Coupling::Output(Mat::from_fn(2, 2, |_, _| rng.next()));
        let c = design(&plant, &d).unwrap();
        let cl = close_loop(&plant, &c).unwrap();
        let mt = dense(&cl.M);
        assert_eq!(mt, mt.transpose());
        let ev = mt.symmetric_eigenvalues();
        assert!(ev.min() > 0.0, "trial {trial}: Eq. 46 Mt > 0: {ev}");
        assert_eq!(
            dense(&cl.K),
            {
                let mut k = DMatrix::zeros(n + 2, n + 2);
                k.view_mut((0, 0), (n, n)).copy_from(&dense(&plant.K));
                k.view_mut((n, n), (2, 2))
                    .copy_from(&DMatrix::from_fn(2, 2, |i, j| {
                        0.5 * (d.Kc[(i, j)] + d.Kc[(j, i)])
                    }));
                k
            },
            "Eq. 47: Kt = diag(K, Kc)"
        );
    }
}

#[test]
fn violated_placement_is_rejected_naming_actuator_and_sensor() {
    // displacement sensor on x1, actuator on x2: Bᵀ is not in the row space of Hd
    let plant = instrument(
        &chain(&[1.0, 1.0], &[1.0, 1.0]),
        &[Sensor::at(
            "x1.d",
            Quantity::Displacement,
            DofRef::label("x1"),
        )],
        &[Actuator::at("f2", DofRef::label("x2"))],
    )
    .unwrap();
    let mut d = MatrixDesign::new(1);
    d.Mc = Mat::from_fn(1, 1, |_, _| 1.0);
    d.Kc = Mat::from_fn(1, 1, |_, _| 1.0);
    d.displacement.coupling = Coupling::Output(Mat::from_fn(1, 1, |_, _| 1.0));
    let err = design(&plant, &d).unwrap_err();
    assert!(matches!(err, ControlError::Placement { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("Eq. 15")
            && msg.contains("actuator `f2`")
            && msg.contains("displacement sensor at x2"),
        "{msg}"
    );
    // velocity feedback: Eq. 5 with no velocity sensor at all
    let err = direct_velocity_feedback(&plant, &Mat::from_fn(1, 1, |_, _| 1.0))
        .unwrap_err()
        .to_string();
    assert!(err.contains("Eq. 5") && err.contains("f2"), "{err}");
}

#[test]
fn non_passive_controllers_are_not_certified() {
    let plant = collocated_example2();
    let one = |v: f64| sparse::from_triplets(1, 1, &[(0, 0, v)]);
    let row = |a: f64, b: f64| sparse::from_triplets(1, 2, &[(0, 0, a), (0, 1, b)]);
    // (a) non-reciprocal coupling: Bc ≠ Hdcᵀ Qb
    let c = Controller {
        dofs: Controller::labels(1),
        Mc: one(1.0),
        Dc: one(0.5),
        Kc: one(2.0),
        Bc: row(5.0, 0.0),
        Hac: one(0.0),
        Hvc: one(0.0),
        Hdc: one(2.0),
        G: row(2.0, 0.0),
    };
    let (cert, closed) = certify_design(&plant, &c, &CertifyParams::default()).unwrap();
    assert!(closed.is_none());
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason.contains("not symmetric") && cert.reason.contains("Kt"),
        "{}",
        cert.reason
    );
    // (b) Kc negative (symmetric coupling, but a negative virtual spring)
    let c = Controller {
        Kc: one(-2.0),
        Bc: row(2.0, 0.0),
        ..c
    };
    let (cert, _) = certify_design(&plant, &c, &CertifyParams::default()).unwrap();
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(
        cert.reason.starts_with("Kc is not positive definite"),
        "{}",
        cert.reason
    );
    assert!(
        cert.stiffness.negative > 0,
        "the inertia sees it too: {:?}",
        cert.stiffness
    );
    // (c) negative direct velocity gain: Dt indefinite
    let c = Controller::static_feedback(row(0.0, -1.0));
    let (cert, _) = certify_design(&plant, &c, &CertifyParams::default()).unwrap();
    assert_eq!(cert.verdict, Verdict::NotCertified);
    assert!(cert.reason.contains("Dt has 1 negative"), "{}", cert.reason);
}

#[test]
fn free_floating_plant_keeps_its_rigid_body_mode() {
    // two free masses joined by a spring: one rigid-body mode. Neither the
    // acceleration design nor the B̄-form displacement design holds it (Eq. 29:
    // x rigid, xc = B̄ Hd x has zero energy); a direct displacement gain (a
    // virtual spring to ground) does.
    let p = Pattern::from_entries(2, [(0, 1), (1, 0)].into_iter());
    let k = p.assemble([(0, 0, 1.0), (0, 1, -1.0), (1, 0, -1.0), (1, 1, 1.0)]);
    let m = p.assemble([(0, 0, 1.0), (1, 1, 1.0)]);
    let base = SecondOrderSystem::new(DofMap::scalar_chain(2), m, p.zeros(), k);
    let one = |v: f64| Mat::from_fn(1, 1, |_, _| v);
    for (quantity, ground, expect_rigid) in [
        (Quantity::Acceleration, false, 1),
        (Quantity::Displacement, false, 1),
        (Quantity::Displacement, true, 0),
    ] {
        let plant = instrument(
            &base,
            &[Sensor::at("s", quantity, DofRef::label("x1"))],
            &[Actuator::at("f", DofRef::label("x1"))],
        )
        .unwrap();
        let mut d = MatrixDesign::new(1);
        d.Mc = one(0.5);
        d.Dc = one(0.2);
        d.Kc = one(3.0);
        let part = match quantity {
            Quantity::Acceleration => &mut d.acceleration,
            _ => &mut d.displacement,
        };
        part.coupling = Coupling::Output(one(if quantity == Quantity::Acceleration {
            0.5
        } else {
            3.0
        }));
        if ground {
            part.direct = Some(one(0.7));
        }
        let c = design(&plant, &d).unwrap();
        let cl = close_loop(&plant, &c).unwrap();
        let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
        assert_eq!(
            cert.uncontrolled_rigid_body_modes, expect_rigid,
            "{quantity:?}: {}",
            cert.reason
        );
        let want = if expect_rigid > 0 {
            Verdict::Stable
        } else {
            Verdict::AsymptoticallyStable
        };
        assert_eq!(
            cert.verdict, want,
            "{quantity:?} ground={ground}: {}",
            cert.reason
        );
    }
}

#[test]
fn sparse_path_counts_rigid_body_modes_above_the_dense_limit() {
    // free-free chain of 3000 unit masses and springs: exactly one rigid-body
    // mode; k = 1e4 puts the lowest flexible mode near 0.017 Hz, above the 1 mHz threshold
    let n = 3000;
    let mut k = vec![1e4; n];
    k[0] = 0.0; // no spring to ground: free-free
    let base = chain(&vec![1.0; n], &k);
    let plant = instrument(
        &base,
        &[Sensor::at("v", Quantity::Velocity, DofRef::Index(n - 1))],
        &[Actuator::at("f", DofRef::Index(n - 1))],
    )
    .unwrap();
    let c = direct_velocity_feedback(&plant, &Mat::from_fn(1, 1, |_, _| 2.0)).unwrap();
    let cl = close_loop(&plant, &c).unwrap();
    let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
    assert_eq!(cert.mass.positive, n);
    assert_eq!(cert.stiffness.zero, 1, "{:?}", cert.stiffness);
    assert_eq!(cert.stiffness.negative, 0);
    assert_eq!(cert.uncontrolled_rigid_body_modes, 1);
    assert_eq!(cert.damping.positive, 1, "rank-one DVF: {:?}", cert.damping);
    assert_eq!(cert.verdict, Verdict::Stable, "{}", cert.reason);
    // grounded and with mass-proportional damping: Kt > 0, Dt > 0
    let mut base = chain(&vec![1.0; n], &vec![1e4; n]);
    base.D = base.M.clone();
    let plant = instrument(
        &base,
        &[Sensor::at("v", Quantity::Velocity, DofRef::Index(n - 1))],
        &[Actuator::at("f", DofRef::Index(n - 1))],
    )
    .unwrap();
    let cl = close_loop(&plant, &c).unwrap();
    let cert = certify(&cl, Some(&c), &CertifyParams::default()).unwrap();
    assert_eq!(
        cert.verdict,
        Verdict::AsymptoticallyStable,
        "{}",
        cert.reason
    );
    assert!(cert.reason.contains("pervasive"), "{}", cert.reason);
}
