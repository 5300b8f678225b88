//! Closed loops in the integrator: the paper's Example 1 decays with the
//! damping ratio of Eq. 35 for large kc, a passive closed loop in free
//! vibration never gains energy (with plant and controller dissipation
//! accounted separately), and the digital-controller form agrees with the
//! assembled closed loop.
#![allow(non_snake_case)]
use dashpot_control::instrument::{instrument, Actuator, DofRef, Quantity, Sensor};
use dashpot_control::{close_loop, Controller};
use dashpot_core::{sparse, sparse::Pattern, DofMap, SecondOrderSystem, SparseMat};
use dashpot_integrate::{DampingPart, DigitalLoop, Integrator, LoadCase, Params, Scheme, State};

fn diag(v: &[f64]) -> SparseMat {
    let t: Vec<_> = v.iter().enumerate().map(|(i, &x)| (i, i, x)).collect();
    sparse::from_triplets(v.len(), v.len(), &t)
}

/// Example 1: m x'' + k x = u, collocated displacement sensor/actuator,
/// controller mc xc'' + dc xc' + kc xc = kc x, u = kc (xc − x) (Eq. 30–32).
fn example1(m: f64, k: f64, mc: f64, kc: f64, dc: f64) -> (SecondOrderSystem, Controller) {
    let p = Pattern::from_entries(1, std::iter::empty());
    let plant = SecondOrderSystem::new(
        DofMap::scalar_chain(1),
        p.assemble([(0, 0, m)]),
        p.zeros(),
        p.assemble([(0, 0, k)]),
    );
    let plant = instrument(
        &plant,
        &[Sensor::at("x", Quantity::Displacement, DofRef::label("x1"))],
        &[Actuator::at("f", DofRef::label("x1"))],
    )
    .unwrap();
    let one = |v: f64| sparse::from_triplets(1, 1, &[(0, 0, v)]);
    let c = Controller {
        dofs: Controller::labels(1),
        Mc: one(mc),
        Dc: one(dc),
        Kc: one(kc),
        Bc: one(kc),
        Hac: one(0.0),
        Hvc: one(0.0),
        Hdc: one(kc),
        G: one(kc),
    };
    (plant, c)
}

/// Example 3 plant (two masses, k1 to ground, k2 between) with Rayleigh
/// damping, one controller DOF on each mass (Eq. 38–40).
fn example3(damped: bool) -> (SecondOrderSystem, Controller) {
    let (m1, m2, k1, k2) = (2.0, 1.0, 400.0, 250.0);
    let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
    let K = p.assemble([(0, 0, k1 + k2), (0, 1, -k2), (1, 0, -k2), (1, 1, k2)]);
    let M = p.assemble([(0, 0, m1), (1, 1, m2)]);
    let D = if damped {
        sparse::linear_combination(&[(0.1, &M), (1e-3, &K)])
    } else {
        p.zeros()
    };
    let plant = SecondOrderSystem::new(DofMap::scalar_chain(2), M, D, K);
    let plant = instrument(
        &plant,
        &[
            Sensor::at("y1", Quantity::Displacement, DofRef::label("x1")),
            Sensor::at("y2", Quantity::Displacement, DofRef::label("x2")),
        ],
        &[
            Actuator::at("u1", DofRef::label("x1")),
            Actuator::at("u2", DofRef::label("x2")),
        ],
    )
    .unwrap();
    let (kc, mc, dc) = ([300.0, 150.0], [0.4, 0.2], [8.0, 5.0]);
    let c = Controller {
        dofs: Controller::labels(2),
        Mc: diag(&mc),
        Dc: diag(&dc),
        Kc: diag(&kc),
        Bc: diag(&kc),
        Hac: diag(&[0.0, 0.0]),
        Hvc: diag(&[0.0, 0.0]),
        Hdc: diag(&kc),
        G: diag(&kc),
    };
    (plant, c)
}

#[test]
fn example1_large_kc_decays_with_eq35_damping_ratio() {
    let (m, k, mc, dc) = (1.0, 4.0, 0.5, 0.15);
    for kc in [1e3, 1e4] {
        let (plant, c) = example1(m, k, mc, kc, dc);
        let cl = close_loop(&plant, &c).unwrap();
        let wn = (k / (m + mc)).sqrt(); // Eq. 33
        let zeta35 = dc / (2.0 * (k * (m + mc)).sqrt()); // Eq. 35
                                                         // start in the slow mode: plant and virtual mass displaced together
        let case = LoadCase {
            x0: Some(vec![1.0, 1.0]),
            ..LoadCase::named("decay")
        };
        let period = 2.0 * std::f64::consts::PI / wn;
        let dt = period / 2000.0;
        let params = Params {
            dt,
            ..Default::default()
        };
        let mut integ = Integrator::new(&cl, &params, &[case]).unwrap();
        // successive maxima of x
        let mut peaks = Vec::new();
        let (mut x_prev2, mut x_prev) = (f64::NAN, integ.x(0)[0]);
        for _ in 0..(8.0 * period / dt) as usize {
            integ.step().unwrap();
            let x = integ.x(0)[0];
            if x_prev > x_prev2 && x_prev >= x && x_prev > 0.0 {
                peaks.push(x_prev);
            }
            x_prev2 = x_prev;
            x_prev = x;
        }
        assert!(peaks.len() >= 5, "peaks {peaks:?}");
        let cycles = (peaks.len() - 1) as f64;
        let delta = (peaks[0] / peaks[peaks.len() - 1]).ln() / cycles; // log decrement
        let zeta =
            delta / (4.0 * std::f64::consts::PI * std::f64::consts::PI + delta * delta).sqrt();
        assert!(
            (zeta - zeta35).abs() < 0.02 * zeta35,
            "kc = {kc}: measured ζ = {zeta}, Eq. 35 gives {zeta35}"
        );
    }
}

#[test]
fn passive_closed_loop_free_vibration_never_gains_energy() {
    let (plant, c) = example3(true);
    let cl = close_loop(&plant, &c).unwrap();
    // the controller dashpots: Dt minus the plant's D padded to nt
    let nt = cl.n();
    let plant_d: Vec<_> = sparse::entries(&plant.D).collect();
    let plant_d = sparse::from_triplets(nt, nt, &plant_d);
    let ctrl_d = sparse::linear_combination(&[(1.0, &cl.D), (-1.0, &plant_d)]);
    for scheme in [
        Scheme::AverageAcceleration,
        Scheme::GeneralizedAlpha { rho_inf: 0.7 },
        Scheme::Hht { alpha: -0.1 },
    ] {
        let params = Params {
            scheme,
            dt: 2e-3,
            damping_parts: vec![DampingPart {
                name: "controller".into(),
                matrix: ctrl_d.clone(),
            }],
            ..Default::default()
        };
        let case = LoadCase {
            x0: Some(vec![0.01, -0.02, 0.0, 0.005]),
            v0: Some(vec![0.3, 0.1, -0.2, 0.0]),
            ..LoadCase::named("free")
        };
        let mut integ = Integrator::new(&cl, &params, &[case]).unwrap();
        let e0 = integ.energy(0).initial;
        let mut prev = e0;
        for _ in 0..3000 {
            integ.step().unwrap();
            let e = integ.energy(0);
            let now = e.kinetic + e.strain;
            assert!(
                now <= prev + 1e-13 * e0,
                "{scheme:?}: energy grew from {prev} to {now}"
            );
            prev = now;
        }
        let e = integ.energy(0);
        let plant_part = e.dissipated - e.dissipated_parts[0];
        assert!(
            e.dissipated_parts[0] > 0.0 && plant_part > 0.0,
            "both dashpots dissipate: {e:?}"
        );
        assert!(
            prev < 0.05 * e0,
            "{scheme:?}: asymptotically stable loop decays ({prev} of {e0})"
        );
        // the balance closes to round-off for every scheme: the
        // algorithmic loss is its own term, zero for average acceleration
        assert!(
            e.balance_error.abs() < 1e-12 * e0,
            "{scheme:?}: balance {:e} of {e0:e}",
            e.balance_error
        );
        if scheme == Scheme::AverageAcceleration {
            assert_eq!(e.numerical, 0.0);
        } else {
            // this loop decays through its dashpots within a few periods;
            // the algorithmic part is small and, against the mid-step
            // physical dissipation, not sign-definite (the scheme takes D
            // at v_{n+1-αf}): measured −7.6e-5 E_0 for ρ∞ = 0.7
            assert!(e.numerical.abs() < 1e-3 * e0, "{scheme:?}: {e:?}");
        }
    }
}

#[test]
fn digital_controller_agrees_with_assembled_closed_loop() {
    let (plant, c) = example3(true);
    let cl = close_loop(&plant, &c).unwrap();
    let horizon: f64 = 1.0;
    let mut errors = Vec::new();
    let mut u_errors = Vec::new();
    for dt in [1e-3, 5e-4, 2.5e-4] {
        let steps = (horizon / dt).round() as usize;
        let params = Params {
            dt,
            ..Default::default()
        };
        let mut assembled = Integrator::new(
            &cl,
            &params,
            &[LoadCase {
                x0: Some(vec![0.01, -0.02, 0.0, 0.0]),
                ..LoadCase::named("a")
            }],
        )
        .unwrap();
        let mut dig = DigitalLoop::new(
            &plant,
            &c,
            &params,
            &[LoadCase {
                x0: Some(vec![0.01, -0.02]),
                ..LoadCase::named("d")
            }],
        )
        .unwrap();
        let mut err = 0.0f64;
        let mut scale = 0.0f64;
        let (mut uerr, mut uscale) = (0.0f64, 0.0f64);
        for _ in 0..steps {
            assembled.step().unwrap();
            dig.step().unwrap();
            for i in 0..2 {
                err = err.max((assembled.x(0)[i] - dig.x(0)[i]).abs());
                scale = scale.max(assembled.x(0)[i].abs());
            }
            // controller states too, as recorded (State::controller_states)
            let xc = dig.controller_states(0).unwrap();
            assert_eq!(xc.len(), 2);
            for (a, d) in assembled.x(0)[2..].iter().zip(xc) {
                err = err.max((a - d).abs());
            }
            // and the actuator forces: assembled u = Hdc xc − G Hd x
            // (Eq. 21; here kc_i (xc_i − x_i)) against the digital u_n
            let u = dig.actuator_forces(0).unwrap();
            for (i, kc) in [300.0, 150.0].iter().enumerate() {
                let ua = kc * (assembled.x(0)[2 + i] - assembled.x(0)[i]);
                uerr = uerr.max((ua - u[i]).abs());
                uscale = uscale.max(ua.abs());
            }
        }
        errors.push(err / scale);
        u_errors.push(uerr / uscale);
    }
    for w in u_errors.windows(2) {
        let rate = (w[0] / w[1]).log2();
        assert!(
            (rate - 1.0).abs() < 0.25,
            "actuator forces: first-order agreement expected, rate {rate} ({u_errors:?})"
        );
    }
    assert!(u_errors[2] < 1e-2, "actuator forces differ by {u_errors:?}");
    assert!(
        errors[2] < 5e-3,
        "relative difference at dt = 2.5e-4: {}",
        errors[2]
    );
    for w in errors.windows(2) {
        let rate = (w[0] / w[1]).log2();
        assert!(
            (rate - 1.0).abs() < 0.2,
            "first-order agreement expected, rate {rate} ({errors:?})"
        );
    }
}

#[test]
fn digital_form_refuses_acceleration_feedback() {
    let (plant, mut c) = example3(false);
    c.Hac = diag(&[1.0, 0.0]);
    let r = DigitalLoop::new(&plant, &c, &Params::default(), &[]);
    assert!(matches!(
        r,
        Err(dashpot_integrate::IntegrateError::Controller(_))
    ));
}

/// The digital form's zero-order hold changes the held force at every
/// sample, so the average-acceleration shortcut `W_num = 0` (which needs
/// the pointwise residual of the step before to vanish for the force of
/// this step) does not apply: the sampled controller's energy exchange
/// shows as numerical work and the balance closes to round-off, for
/// every scheme. Before, average acceleration (the default scheme, and
/// that of models/scenarios/paper_example1_digital.toml) skipped that
/// term and reported a balance error of 15 % of the initial energy.
#[test]
fn the_digital_forms_energy_balance_closes_for_every_scheme() {
    let (plant, c) = example1(1.0, 1.0, 0.5, 10.0, 0.3);
    let x0 = 0.1f64;
    let e0 = 0.5 * x0 * x0;
    let mut numerical = Vec::new();
    for scheme in [
        Scheme::AverageAcceleration,
        Scheme::LinearAcceleration,
        Scheme::GeneralizedAlpha { rho_inf: 0.8 },
    ] {
        let params = Params {
            scheme,
            dt: 1e-3,
            ..Default::default()
        };
        let mut dig = DigitalLoop::new(
            &plant,
            &c,
            &params,
            &[LoadCase {
                x0: Some(vec![x0]),
                ..LoadCase::named("decay")
            }],
        )
        .unwrap();
        for _ in 0..10_000 {
            dig.step().unwrap();
        }
        let e = dig.energy(0);
        assert!(
            e.balance_error.abs() < 1e-12 * e0,
            "{scheme:?}: balance error {:e} of E0 = {e0:e}: {e:?}",
            e.balance_error
        );
        numerical.push(e.numerical);
    }
    // the hold's energy exchange is a property of the sampling, nearly
    // the same for every implicit scheme at this step
    assert!(numerical[0] != 0.0, "{numerical:?}");
    assert!(
        (numerical[0] - numerical[1]).abs() < 0.05 * numerical[1].abs(),
        "{numerical:?}"
    );
}
