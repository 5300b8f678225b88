//! The integration schemes against the mathematics: closed-form SDOF
//! response, Newmark's period error, exact energy balance of average
//! acceleration, HHT / generalised-α spectral radius and algorithmic
//! damping, and the central-difference stability limit.
#![allow(non_snake_case)]
use std::f64::consts::PI;

use dashpot_core::{sparse::Pattern, DofMap, SecondOrderSystem};
use dashpot_integrate::{
    IntegrateError, Integrator, LoadCase, NodalLoad, Params, Scheme, State, TimeFunction,
};

fn sdof(m: f64, d: f64, k: f64) -> SecondOrderSystem {
    let p = Pattern::from_blocks(1, std::iter::empty());
    SecondOrderSystem::new(
        DofMap::scalar_chain(1),
        p.assemble([(0, 0, m)]),
        p.assemble([(0, 0, d)]),
        p.assemble([(0, 0, k)]),
    )
}

/// Ground –k– m –k– m … (n masses, last one free), optional stiffness-
/// proportional damping `c K`, lumped or consistent-like mass coupling.
fn chain(n: usize, m: f64, k: f64, c: f64, mass_coupling: f64) -> SecondOrderSystem {
    let blocks: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
    let p = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
    let mut kt = vec![(0, 0, k)];
    let mut mt = Vec::new();
    for i in 0..n {
        mt.push((i, i, m));
    }
    for b in &blocks {
        let (i, j) = (b[0], b[1]);
        kt.extend([(i, i, k), (j, j, k), (i, j, -k), (j, i, -k)]);
        if mass_coupling != 0.0 {
            mt.extend([(i, j, mass_coupling), (j, i, mass_coupling)]);
        }
    }
    let K = p.assemble(kt.iter().copied());
    let D = p.assemble(kt.iter().map(|&(i, j, v)| (i, j, c * v)));
    SecondOrderSystem::new(DofMap::scalar_chain(n), p.assemble(mt), D, K)
}

fn run(
    sys: &SecondOrderSystem,
    scheme: Scheme,
    dt: f64,
    steps: usize,
    case: LoadCase,
) -> (Vec<f64>, Integrator) {
    let params = Params {
        scheme,
        dt,
        ..Default::default()
    };
    let mut integ = Integrator::new(sys, &params, &[case]).unwrap();
    let mut x = vec![integ.x(0)[0]];
    for _ in 0..steps {
        integ.step().unwrap();
        x.push(integ.x(0)[0]);
    }
    (x, integ)
}

fn start(x0: Vec<f64>) -> LoadCase {
    LoadCase {
        x0: Some(x0),
        ..LoadCase::named("free")
    }
}

#[test]
fn damped_sdof_matches_closed_form_with_second_order_convergence() {
    let (m, w, zeta) = (2.0, 2.0 * PI, 0.05);
    let sys = sdof(m, 2.0 * zeta * w * m, w * w * m);
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let exact = |t: f64| (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin());
    let mut errs = Vec::new();
    for steps_per_period in [100usize, 200, 400] {
        let dt = 1.0 / steps_per_period as f64;
        let (x, _) = run(
            &sys,
            Scheme::AverageAcceleration,
            dt,
            3 * steps_per_period,
            start(vec![1.0]),
        );
        let e = x
            .iter()
            .enumerate()
            .map(|(i, xi)| (xi - exact(i as f64 * dt)).abs())
            .fold(0.0, f64::max);
        errs.push(e);
    }
    assert!(errs[2] < 1e-3, "error at 400 steps/period: {:e}", errs[2]);
    for w in errs.windows(2) {
        let rate = (w[0] / w[1]).log2();
        assert!(
            (rate - 2.0).abs() < 0.1,
            "convergence rate {rate} (errors {errs:?})"
        );
    }
}

/// Numerical period of a sampled sinusoid `x_n = A cos(ω̄ n h + φ)`:
/// `x_{n+1} + x_{n−1} = 2 cos(ω̄h) x_n` for every n, so the least-squares
/// `cos(ω̄h)` over the record gives ω̄ exactly for an undamped Newmark run.
fn measured_period(x: &[f64], dt: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for i in 1..x.len() - 1 {
        num += (x[i + 1] + x[i - 1]) * x[i];
        den += 2.0 * x[i] * x[i];
    }
    let wbar = (num / den).acos() / dt;
    2.0 * PI / wbar
}

#[test]
fn newmark_period_elongation_matches_theory() {
    let w = 2.0 * PI;
    let sys = sdof(1.0, 0.0, w * w);
    for (scheme, beta, series) in [
        (Scheme::AverageAcceleration, 0.25, 1.0 / 12.0),
        (Scheme::LinearAcceleration, 1.0 / 6.0, 1.0 / 24.0),
    ] {
        for omega_h in [0.1, 0.3, 0.6] {
            let dt = omega_h / w;
            let steps = (30.0 / dt) as usize;
            let (x, _) = run(&sys, scheme, dt, steps, start(vec![1.0]));
            let ratio = measured_period(&x, dt) / 1.0;
            let theory = Scheme::newmark_period_ratio(beta, omega_h);
            assert!(
                (ratio - theory).abs() < 1e-9,
                "{scheme:?} Ωh={omega_h}: measured {ratio}, exact theory {theory}"
            );
            // leading term (ωh)²·c of the period error, with O(Ω⁴) slack
            let lead = 1.0 + series * omega_h * omega_h;
            assert!(
                (ratio - lead).abs() < 0.02 * omega_h.powi(4),
                "{scheme:?} Ωh={omega_h}: {ratio} vs {lead}"
            );
        }
    }
    // average acceleration: T̄/T = Ω / (2 atan(Ω/2))
    let o: f64 = 0.3;
    assert!((Scheme::newmark_period_ratio(0.25, o) - o / (2.0 * (o / 2.0).atan())).abs() < 1e-14);
}

#[test]
fn average_acceleration_conserves_energy_without_damping() {
    let n = 60;
    let sys = chain(n, 1.0, 1e4, 0.0, 0.1);
    let x0: Vec<f64> = (0..n)
        .map(|i| ((i * 37 % 11) as f64 - 5.0) * 1e-3)
        .collect();
    // large step: the top modes have ωh ≈ 3
    let params = Params {
        dt: 0.015,
        ..Default::default()
    };
    let mut integ = Integrator::new(&sys, &params, &[start(x0)]).unwrap();
    let e0 = integ.energy(0).initial;
    assert!(e0 > 0.0);
    for _ in 0..2000 {
        integ.step().unwrap();
        let e = integ.energy(0);
        assert!(
            ((e.kinetic + e.strain) - e0).abs() < 1e-11 * e0,
            "T+U drifted: {} vs {e0}",
            e.kinetic + e.strain
        );
        assert!(e.dissipated == 0.0 && e.input == 0.0 && e.numerical == 0.0);
    }
}

/// 10 N at 3 Hz on the free end of an `n`-mass chain (the forcing of the
/// energy-balance tests).
fn tip_harmonic(n: usize) -> NodalLoad {
    NodalLoad {
        dof: n - 1,
        scale: 10.0,
        function: TimeFunction::Harmonic {
            frequency: 3.0,
            phase: 0.2,
            start: 0.0,
        },
    }
}

#[test]
fn energy_balance_is_exact_with_damping_and_forcing() {
    let n = 40;
    let sys = chain(n, 1.0, 1e4, 2e-3, 0.0);
    let case = LoadCase {
        forces: vec![
            tip_harmonic(n),
            NodalLoad {
                dof: n / 2,
                scale: 5.0,
                function: TimeFunction::Impulse {
                    start: 0.05,
                    duration: 0.02,
                },
            },
        ],
        ..LoadCase::named("forced")
    };
    let params = Params {
        dt: 2e-3,
        ..Default::default()
    };
    let mut integ = Integrator::new(&sys, &params, &[case]).unwrap();
    let mut scale = 0.0f64;
    for _ in 0..1500 {
        integ.step().unwrap();
        let e = integ.energy(0);
        scale = scale.max(e.input.abs()).max(e.kinetic + e.strain);
        assert!(
            e.balance_error.abs() < 1e-10 * scale,
            "balance {:e} vs scale {scale:e}",
            e.balance_error
        );
    }
    let e = integ.energy(0);
    assert!(e.dissipated > 0.0 && e.input != 0.0);
}

/// Amplification matrix of the generalised-α family for m = 1, k = ω², no
/// damping, written from the defining equations (state [x, h v, h² a]).
/// `omega_h = ∞` gives the exact limit matrix.
fn amplification(c: dashpot_integrate::Coefficients, omega_h: f64) -> nalgebra::Matrix3<f64> {
    let (am, af, b, g) = (c.alpha_m, c.alpha_f, c.beta, c.gamma);
    let o2 = omega_h * omega_h;
    // a1 h² = -[am h²a0 + Ω²(x0 + (1-af)(h v0 + (½-β) h² a0))] / ((1-am) + Ω²(1-af)β)
    let arow = if omega_h.is_infinite() {
        nalgebra::Vector3::new(-1.0 / ((1.0 - af) * b), -1.0 / b, -(0.5 - b) / b)
    } else {
        let den = (1.0 - am) + o2 * (1.0 - af) * b;
        nalgebra::Vector3::new(
            -o2 / den,
            -o2 * (1.0 - af) / den,
            -(am + o2 * (1.0 - af) * (0.5 - b)) / den,
        )
    };
    let mut a = nalgebra::Matrix3::zeros();
    // x1 = x0 + hv0 + (½-β) h²a0 + β h²a1
    // hv1 = hv0 + (1-γ) h²a0 + γ h²a1
    for j in 0..3 {
        let e = [1.0, 1.0, 0.5 - b][j];
        a[(0, j)] = e + b * arow[j];
        let f = [0.0, 1.0, 1.0 - g][j];
        a[(1, j)] = f + g * arow[j];
        a[(2, j)] = arow[j];
    }
    a
}

fn spectral_radius(a: &nalgebra::Matrix3<f64>) -> f64 {
    a.complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

#[test]
fn hht_and_generalized_alpha_high_frequency_radius_matches_design() {
    for rho in [0.0, 0.3, 0.5, 0.8, 1.0] {
        let c = Scheme::GeneralizedAlpha { rho_inf: rho }
            .coefficients()
            .unwrap();
        let a = amplification(c, f64::INFINITY);
        // Chung–Hulbert: at Ωh → ∞ all three roots equal −ρ∞, so by
        // Cayley–Hamilton (A(∞) + ρ∞ I)³ = 0. (An eigen solver resolves
        // a triple root only to ~ε^(1/3), hence this exact check.)
        let s = a + nalgebra::Matrix3::identity() * rho;
        let cube = s * s * s;
        assert!(
            cube.norm() < 1e-12 * (1.0 + a.norm().powi(3)),
            "generalised-α ρ∞ = {rho}: (A + ρ∞ I)³ = {cube}"
        );
        // and the radius is ρ∞ to the resolution of a triple root
        assert!((spectral_radius(&a) - rho).abs() < 1e-4);
    }
    for alpha in [-0.05, -0.1, -0.3] {
        let c = Scheme::Hht { alpha }.coefficients().unwrap();
        let r = spectral_radius(&amplification(c, f64::INFINITY));
        let design = (1.0 + alpha) / (1.0 - alpha);
        // a double principal root at −ρ(∞): resolved to ~√ε
        assert!(
            (r - design).abs() < 1e-6,
            "HHT α = {alpha}: ρ(∞) = {r}, theory {design}"
        );
    }
    // Newmark average acceleration does not damp at all
    let c = Scheme::AverageAcceleration.coefficients().unwrap();
    assert!((spectral_radius(&amplification(c, 1e3)) - 1.0).abs() < 1e-12);
}

#[test]
fn simulated_numerical_damping_matches_spectral_radius() {
    let w = 2.0 * PI;
    let sys = sdof(1.0, 0.0, w * w);
    for scheme in [
        Scheme::Hht { alpha: -0.1 },
        Scheme::Hht { alpha: -0.3 },
        Scheme::GeneralizedAlpha { rho_inf: 0.5 },
        Scheme::GeneralizedAlpha { rho_inf: 0.0 },
    ] {
        for omega_h in [0.5, 2.0, 50.0] {
            let dt = omega_h / w;
            let c = scheme.coefficients().unwrap();
            let rho = spectral_radius(&amplification(c, omega_h));
            let params = Params {
                scheme,
                dt,
                ..Default::default()
            };
            let mut integ = Integrator::new(&sys, &params, &[start(vec![1.0])]).unwrap();
            let norm = |s: &Integrator| {
                (s.x(0)[0].powi(2) + (dt * s.v(0)[0]).powi(2) + (dt * dt * s.a(0)[0]).powi(2))
                    .sqrt()
            };
            // let the spurious root die out
            for _ in 0..20 {
                integ.step().unwrap();
            }
            let n0 = norm(&integ);
            let steps = if rho < 0.9 { 40 } else { 3000 };
            for _ in 0..steps {
                integ.step().unwrap();
            }
            let measured = (norm(&integ) / n0).powf(1.0 / steps as f64);
            // tolerance: the norm oscillates by a bounded factor (≤ 4) over a cycle
            let tol = 4f64.ln() / steps as f64;
            assert!(
                (measured.ln() - rho.ln()).abs() < tol.max(1e-3 * rho.ln().abs()),
                "{scheme:?} Ωh = {omega_h}: measured radius {measured}, theory {rho}"
            );
            assert!(rho < 1.0, "dissipative schemes have ρ < 1");
        }
    }
}

#[test]
fn dissipative_schemes_report_their_numerical_dissipation_and_balance_closes() {
    let n = 30;
    let sys = chain(n, 1.0, 1e4, 0.0, 0.0);
    let x0: Vec<f64> = (0..n)
        .map(|i| if i % 2 == 0 { 1e-3 } else { -1e-3 })
        .collect();
    for scheme in [
        Scheme::GeneralizedAlpha { rho_inf: 0.6 },
        Scheme::Hht { alpha: -0.2 },
    ] {
        let params = Params {
            scheme,
            dt: 0.02,
            ..Default::default()
        };
        let mut integ = Integrator::new(&sys, &params, &[start(x0.clone())]).unwrap();
        let e0 = integ.energy(0).initial;
        for _ in 0..500 {
            integ.step().unwrap();
            let e = integ.energy(0);
            // W_num is computed from the step increments, not as the
            // remainder: the balance closing checks the α-weighted equation
            assert!(
                e.balance_error.abs() < 1e-12 * e0,
                "{scheme:?}: balance {:e} of {e0:e}",
                e.balance_error
            );
        }
        let e = integ.energy(0);
        // no physical damping: the loss is all algorithmic
        assert!(e.kinetic + e.strain < 0.9 * e0);
        assert!(e.dissipated == 0.0 && e.input == 0.0);
        assert!((e.numerical - (e0 - e.kinetic - e.strain)).abs() < 1e-12 * e0);
    }
}

/// Least-squares slope of `ln y` against the step index.
fn log_slope(y: &[f64]) -> f64 {
    let n = y.len() as f64;
    let (mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let (x, l) = (i as f64, v.ln());
        sx += x;
        sy += l;
        sxx += x * x;
        sxy += x * l;
    }
    (n * sxy - sx * sy) / (n * sxx - sx * sx)
}

#[test]
fn numerical_dissipation_rate_matches_spectral_radius() {
    // undamped SDOF: the algorithmic energy loss per step is set by the
    // principal roots of the amplification matrix, |λ| = ρ(Ωh), so
    // T + U ~ ρ^{2n}; the audit's W_num must follow that rate and make up
    // the whole loss
    let w = 2.0 * PI;
    let sys = sdof(1.0, 0.0, w * w);
    for scheme in [
        Scheme::Hht { alpha: -0.3 },
        Scheme::GeneralizedAlpha { rho_inf: 0.5 },
        Scheme::GeneralizedAlpha { rho_inf: 0.0 },
    ] {
        let omega_h = 0.6;
        let dt = omega_h / w;
        let rho = spectral_radius(&amplification(scheme.coefficients().unwrap(), omega_h));
        let params = Params {
            scheme,
            dt,
            ..Default::default()
        };
        let mut integ = Integrator::new(&sys, &params, &[start(vec![1.0])]).unwrap();
        for _ in 0..20 {
            integ.step().unwrap(); // the spurious root dies out
        }
        // ten periods of the mechanical energy T + U = E_0 − W_num
        let period_steps = (2.0 * PI / omega_h).round() as usize;
        let mut mech = Vec::new();
        for _ in 0..10 * period_steps {
            integ.step().unwrap();
            let e = integ.energy(0);
            mech.push(e.initial - e.numerical);
            assert!(
                (e.initial - e.numerical - e.kinetic - e.strain).abs() < 1e-12 * e.initial,
                "{scheme:?}: W_num is not the whole loss"
            );
        }
        let slope = log_slope(&mech);
        assert!(
            (slope - 2.0 * rho.ln()).abs() < 0.02 * (2.0 * rho.ln()).abs(),
            "{scheme:?} Ωh = {omega_h}: d ln(T+U)/dn = {slope}, theory 2 ln ρ = {}",
            2.0 * rho.ln()
        );
    }
}

#[test]
fn energy_balance_closes_for_every_scheme_with_damping_and_forcing() {
    let n = 40;
    let sys = chain(n, 1.0, 1e4, 2e-3, 0.0);
    let case = LoadCase {
        x0: Some((0..n).map(|i| 1e-4 * (i as f64).sin()).collect()),
        forces: vec![
            tip_harmonic(n),
            NodalLoad {
                dof: n / 2,
                scale: 5.0,
                function: TimeFunction::SineSweep {
                    f0: 1.0,
                    f1: 20.0,
                    start: 0.0,
                    duration: 2.0,
                },
            },
        ],
        ..LoadCase::named("forced")
    };
    for (scheme, dt) in [
        (Scheme::Hht { alpha: -0.25 }, 2e-3),
        (Scheme::GeneralizedAlpha { rho_inf: 0.3 }, 2e-3),
        (Scheme::LinearAcceleration, 2e-3),
        (
            Scheme::Newmark {
                beta: 0.3,
                gamma: 0.6,
            },
            2e-3,
        ),
        (Scheme::CentralDifference, 2e-4),
    ] {
        let params = Params {
            scheme,
            dt,
            ..Default::default()
        };
        let mut integ = Integrator::new(&sys, &params, std::slice::from_ref(&case)).unwrap();
        let mut scale = 0.0f64;
        for _ in 0..(3.0 / dt) as usize {
            integ.step().unwrap();
            let e = integ.energy(0);
            scale = scale.max(e.input.abs()).max(e.kinetic + e.strain);
            assert!(
                e.balance_error.abs() < 1e-10 * scale,
                "{scheme:?}: balance {:e} vs scale {scale:e}",
                e.balance_error
            );
        }
        let e = integ.energy(0);
        assert!(e.dissipated > 0.0 && e.input != 0.0);
        if matches!(scheme, Scheme::Hht { .. } | Scheme::GeneralizedAlpha { .. }) {
            assert!(e.numerical > 0.0, "{scheme:?} dissipates: {e:?}");
        }
    }
}

#[test]
fn central_difference_limit_is_checked() {
    let (n, m, k) = (25usize, 2.0, 5e3);
    let sys = chain(n, m, k, 0.0, 0.0);
    // fixed-free uniform chain: ω_j = 2√(k/m) sin((2j−1)π / (2(2n+1)))
    let omega_max =
        2.0 * (k / m).sqrt() * ((2 * n - 1) as f64 * PI / (2.0 * (2 * n + 1) as f64)).sin();
    let exact_crit = 2.0 / omega_max;
    let (dt_crit, w_est) = dashpot_integrate::explicit::critical_step(&sys).unwrap();
    assert!(
        (w_est - omega_max).abs() < 1e-3 * omega_max,
        "ω_max estimate {w_est} vs {omega_max}"
    );
    assert!(dt_crit <= exact_crit && dt_crit > 0.97 * exact_crit);
    let params = |dt| Params {
        scheme: Scheme::CentralDifference,
        dt,
        ..Default::default()
    };
    match Integrator::new(&sys, &params(1.01 * exact_crit), &[]) {
        Err(e @ IntegrateError::Unstable { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("critical step"), "{msg}");
        }
        other => panic!("expected the stability error, got {:?}", other.map(|_| ())),
    }
    // below the limit it runs, stays bounded and tracks average acceleration
    let x0: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin() * 1e-3).collect();
    let mut cd = Integrator::new(&sys, &params(0.9 * dt_crit), &[start(x0.clone())]).unwrap();
    let e0 = cd.energy(0).initial;
    for _ in 0..5000 {
        cd.step().unwrap();
        let e = cd.energy(0);
        assert!(e.kinetic + e.strain < 2.0 * e0);
    }
    // consistent mass is refused with the DOF named
    let consistent = chain(n, m, k, 0.0, 0.2);
    match Integrator::new(&consistent, &params(1e-4), &[]) {
        Err(e @ IntegrateError::NotLumped { .. }) => assert!(e.to_string().contains("x1")),
        other => panic!("expected NotLumped, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn central_difference_sdof_matches_closed_form() {
    let w = 2.0 * PI;
    let sys = sdof(1.0, 0.0, w * w);
    let dt = 1e-3;
    let (x, _) = run(&sys, Scheme::CentralDifference, dt, 2000, start(vec![1.0]));
    let err = x
        .iter()
        .enumerate()
        .map(|(i, xi)| (xi - (w * i as f64 * dt).cos()).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-3, "central difference error {err}");
}

#[test]
fn bad_parameters_are_typed_errors() {
    let sys = sdof(1.0, 0.0, 1.0);
    for scheme in [
        Scheme::Hht { alpha: 0.2 },
        Scheme::GeneralizedAlpha { rho_inf: 1.5 },
        Scheme::Newmark {
            beta: 0.25,
            gamma: 0.3,
        },
    ] {
        let p = Params {
            scheme,
            ..Default::default()
        };
        assert!(matches!(
            Integrator::new(&sys, &p, &[]),
            Err(IntegrateError::Parameter { .. })
        ));
    }
    let p = Params {
        dt: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        Integrator::new(&sys, &p, &[]),
        Err(IntegrateError::Parameter { name: "dt", .. })
    ));
    let case = LoadCase {
        forces: vec![NodalLoad {
            dof: 3,
            scale: 1.0,
            function: TimeFunction::Constant,
        }],
        ..LoadCase::named("bad")
    };
    assert!(matches!(
        Integrator::new(&sys, &Params::default(), &[case]),
        Err(IntegrateError::DofOutOfRange { index: 3, .. })
    ));
    let e = TimeFunction::table_from_csv("t,f\n0,1\n0.5,2\nx y\n", "table.csv").unwrap_err();
    assert!(e.to_string().contains("table.csv:4"), "{e}");
}

#[test]
fn start_in_mode_k_is_the_analytic_chain_mode_and_stays_in_it() {
    let (n, m, k) = (30usize, 1.5, 2e3);
    let sys = chain(n, m, k, 0.0, 0.0);
    let modes = dashpot_integrate::modes::lowest_modes(&sys, 4, 1e-12, 300).unwrap();
    for (j, lam) in modes.lambda.iter().enumerate() {
        let exact = 4.0 * k / m
            * (((2 * j + 1) as f64) * PI / (2.0 * (2 * n + 1) as f64))
                .sin()
                .powi(2);
        assert!(
            (lam - exact).abs() < 1e-9 * exact,
            "λ_{} = {lam}, analytic {exact}",
            j + 1
        );
    }
    assert!(
        modes.residual < 1e-10,
        "backward error {:e}",
        modes.residual
    );
    let (lam3, phi) = dashpot_integrate::modes::mode_shape(&sys, 3, 0.01).unwrap();
    assert!((phi.iter().fold(0.0f64, |a, v| a.max(v.abs())) - 0.01).abs() < 1e-15);
    // a free vibration started in mode 3 keeps the mode shape
    let params = Params {
        dt: 1e-3,
        ..Default::default()
    };
    let mut integ = Integrator::new(&sys, &params, &[start(phi.clone())]).unwrap();
    let i0 = phi.iter().position(|v| v.abs() == 0.01).unwrap();
    for _ in 0..500 {
        integ.step().unwrap();
        let s = integ.x(0)[i0] / phi[i0];
        for (x, p) in integ.x(0).iter().zip(&phi) {
            assert!((x - s * p).abs() < 1e-9 * 0.01, "mode shape lost");
        }
    }
    assert!(lam3 > 0.0);
}

#[test]
fn singular_mass_start_is_accounted_on_the_first_step() {
    // a massless middle DOF: M is singular, a_0 comes from S, so the first
    // step starts off-equilibrium (r_0 ≠ 0) and carries a W_num term; the
    // balance closes to round-off and W_num stops changing after step 1
    let sys = chain(3, 1.0, 1e4, 0.0, 0.0);
    let p = Pattern::from_blocks(3, [[0usize, 1], [1, 2]].iter().map(|b| &b[..]));
    let sys = SecondOrderSystem::new(
        DofMap::scalar_chain(3),
        p.assemble([(0, 0, 1.0), (2, 2, 1.0)]),
        p.zeros(),
        sys.K.clone(),
    );
    let params = Params {
        dt: 1e-3,
        ..Default::default()
    };
    let mut integ = Integrator::new(&sys, &params, &[start(vec![1e-3, 0.0, -1e-3])]).unwrap();
    assert!(integ.info().singular_mass_start);
    let e0 = integ.energy(0).initial;
    integ.step().unwrap();
    let w1 = integ.energy(0).numerical;
    assert!(w1 != 0.0);
    for _ in 0..500 {
        integ.step().unwrap();
        let e = integ.energy(0);
        assert!(
            e.balance_error.abs() < 1e-12 * e0,
            "balance {:e} of {e0:e}",
            e.balance_error
        );
        assert_eq!(e.numerical, w1);
    }
}
