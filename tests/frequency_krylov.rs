//! Adaptive multipoint Krylov FRF (`dashpot_frequency::krylov`) on a
//! free-floating closed loop (3 undamped rigid-body modes, four virtual
//! absorbers with dashpots to virtual ground): it agrees with the direct
//! solve over a band with many resonances; its residual estimate is the
//! explicitly computed `‖P(jω)x̂ − b‖/‖b‖` (dense, independent); it is
//! exact at its expansion points; the greedy loop stops at the tolerance
//! (and reports the point cap when it cannot reach it).
mod frequency_common;

use dashpot_core::SecondOrderSystem;
use dashpot_frequency::frf::{compare, direct, FrfParams, Input, Output, Quantity};
use dashpot_frequency::krylov::{krylov, KrylovFrf, KrylovParams, KrylovStatus};
use dashpot_modal::{solve as modal_solve, ModalParams};
use faer::c64;
use frequency_common::{dense_pencil, free_grid_with_absorbers};

/// The closed loop, its inputs, and a 160-point log grid from a tenth of
/// the first flexible mode to above the 30th mode (about 27 resonances).
/// Also returns the three rigid-body modes (extra basis vectors).
fn setup() -> (SecondOrderSystem, FrfParams, Vec<Vec<f64>>) {
    let sys = free_grid_with_absorbers(&[88, 89, 45, 1]);
    let modal = modal_solve(&sys.K, &sys.M, &ModalParams::lowest(33)).unwrap();
    assert_eq!(modal.modes.iter().filter(|m| m.rigid_body).count(), 3);
    let (w1, w30) = (modal.modes[3].omega_rad_s, modal.modes[32].omega_rad_s);
    let omegas = (0..160)
        .map(|i| 0.1 * w1 * (12.0 * w30 / w1).powf(i as f64 / 159.0))
        .collect();
    let params = FrfParams {
        inputs: vec![Input::Dof(88), Input::Dof(40)],
        outputs: vec![
            Output::Dof(89, Quantity::Displacement),
            Output::Dof(88, Quantity::Acceleration),
            Output::Dof(sys.n() - 1, Quantity::Velocity),
        ],
        omegas,
    };
    let rigid = modal.modes[..3].iter().map(|m| m.vector.clone()).collect();
    (sys, params, rigid)
}

/// Every DOF's displacement as an output: the response *is* `x̂`.
fn all_dofs(sys: &SecondOrderSystem, params: &FrfParams) -> FrfParams {
    FrfParams {
        outputs: (0..sys.n())
            .map(|d| Output::Dof(d, Quantity::Displacement))
            .collect(),
        ..params.clone()
    }
}

/// `‖P(jω)x̂ − b‖/‖b‖` by a dense complex product, `x̂` read from an
/// all-DOF response.
fn dense_residual(sys: &SecondOrderSystem, h: &KrylovFrf, f: usize, i: usize) -> f64 {
    let n = sys.n();
    let p = dense_pencil(sys, c64::new(0.0, h.frf.omegas[f]));
    let Input::Dof(di) = h.frf.inputs[i] else {
        unreachable!()
    };
    let mut r2 = 0.0;
    for row in 0..n {
        let mut acc: c64 = (0..n).map(|j| p[(row, j)] * h.frf.get(f, j, i)).sum();
        if row == di {
            acc -= 1.0;
        }
        r2 += acc.norm_sqr();
    }
    r2.sqrt()
}

#[test]
fn krylov_matches_direct_over_many_resonances_within_its_certificate() {
    let (sys, params, rigid) = setup();
    let rigid: Vec<&[f64]> = rigid.iter().map(|v| &v[..]).collect();
    let reference = direct(&sys, &params).unwrap();
    for (moments, extra) in [(1, &[][..]), (2, &rigid[..])] {
        let kp = KrylovParams {
            tol: 1e-7,
            moments,
            ..Default::default()
        };
        let h = krylov(&sys, &params, extra, &kp).unwrap();
        let cmp = compare(&h.frf, &reference).unwrap();
        eprintln!(
            "moments {moments}: {} points, r = {}, max residual {:.2e} ({} explicit), error / peak {:.2e}, pointwise {:.2e}",
            h.info.points.len(),
            h.info.dimension,
            h.info.max_residual,
            h.info.explicit_checks,
            cmp.max_relative_to_peak,
            cmp.max_pointwise_relative
        );
        assert_eq!(h.info.status, KrylovStatus::Converged);
        assert!(h.info.max_residual <= 1e-7);
        // far fewer factorizations than frequencies
        assert!(
            h.info.points.len() < params.omegas.len() / 3,
            "{}",
            h.info.points.len()
        );
        assert!(
            cmp.max_relative_to_peak < 1e-6,
            "{:e}",
            cmp.max_relative_to_peak
        );
    }
}

#[test]
fn residual_estimate_is_the_explicit_residual_and_certifies_the_error() {
    let (sys, params, rigid) = setup();
    let rigid: Vec<&[f64]> = rigid.iter().map(|v| &v[..]).collect();
    let params = all_dofs(&sys, &params);
    // a loose tolerance leaves residuals well above rounding to compare
    let kp = KrylovParams {
        tol: 1e-2,
        ..Default::default()
    };
    for extra in [&[][..], &rigid[..]] {
        let h = krylov(&sys, &params, extra, &kp).unwrap();
        assert_eq!(h.info.status, KrylovStatus::Converged);
        let mut checked = 0;
        for f in 0..params.omegas.len() {
            for i in 0..2 {
                let (est, exact) = (h.residual(f, i), dense_residual(&sys, &h, f, i));
                let floor = h.floors[f * 2 + i];
                // the Gram evaluation agrees with it to its rounding floor
                assert!(
                    (est - exact).abs() <= floor + 1e-9 * exact,
                    "f = {f}, input {i}: estimate {est:e}, explicit {exact:e}, floor {floor:e}"
                );
                // and the loop certified it
                assert!(exact <= 1.0001e-2, "certified residual exceeded: {exact:e}");
                checked += usize::from(exact > 1e-6);
            }
        }
        eprintln!(
            "{} extra vectors: {} points, r = {}, max Gram floor {:.2e}, {} explicit, {checked} residuals > 1e-6",
            extra.len(),
            h.info.points.len(),
            h.info.dimension,
            h.info.max_gram_floor,
            h.info.explicit_checks
        );
        // the comparison is not vacuous: many residuals are well above zero
        assert!(checked > 30, "{checked}");
        if !extra.is_empty() {
            // with the exact rigid motions in V the Gram value is sharp
            // (measured: the floor model is 15–50× above the actual Gram
            // error here, i.e. conservative)
            assert!(h.info.max_gram_floor < 1e-4, "{:e}", h.info.max_gram_floor);
        }
    }
}

#[test]
fn krylov_is_exact_at_its_expansion_points() {
    let (sys, params, _) = setup();
    let kp = KrylovParams {
        tol: 1e-2,
        ..Default::default()
    };
    let h = krylov(&sys, &params, &[], &kp).unwrap();
    let n = sys.n();
    let mut seen = 0;
    for (f, &w) in params.omegas.iter().enumerate() {
        if !h.info.points.contains(&w) {
            continue;
        }
        seen += 1;
        let s = c64::new(0.0, w);
        let x = dense_pencil(&sys, s).partial_piv_lu();
        let mut b = faer::Mat::<c64>::zeros(n, 2);
        b[(88, 0)] = c64::new(1.0, 0.0);
        b[(40, 1)] = c64::new(1.0, 0.0);
        let x = faer::linalg::solvers::Solve::solve(&x, &b);
        for i in 0..2 {
            let want = [x[(89, i)], s * s * x[(88, i)], s * x[(n - 1, i)]];
            for (o, w) in want.iter().enumerate() {
                let got = h.frf.get(f, o, i);
                assert!(
                    (got - w).norm() <= 1e-9 * w.norm(),
                    "H[{o}][{i}] at point {f}: {got} vs dense {w}"
                );
            }
            // the residual reported there is zero to its rounding floor
            let floor = h.floors[f * 2 + i];
            assert!(
                h.residual(f, i) <= floor + 1e-9,
                "{:e} (floor {floor:e})",
                h.residual(f, i)
            );
        }
    }
    assert_eq!(seen, h.info.points.len());
    // the loose tolerance is not met everywhere by interpolation alone
    assert!(h.info.max_residual > 1e-6);
}

#[test]
fn greedy_stops_at_the_tolerance_and_reports_the_point_cap() {
    let (sys, params, _) = setup();
    let run = |tol: f64, max_points: usize| {
        krylov(
            &sys,
            &params,
            &[],
            &KrylovParams {
                tol,
                max_points,
                ..Default::default()
            },
        )
        .unwrap()
    };
    let loose = run(1e-4, 100);
    let tight = run(1e-7, 100);
    for (h, tol) in [(&loose, 1e-4), (&tight, 1e-7)] {
        assert_eq!(h.info.status, KrylovStatus::Converged);
        assert!(h.info.max_residual <= tol);
        // it stopped at the first step that met the tolerance
        let steps = &h.info.steps;
        assert!(steps.len() >= 2);
        assert!(steps[steps.len() - 2].worst_residual > tol);
        // a step adds max(points_per_step = 4, points / 2) points
        assert!(steps
            .windows(2)
            .all(|s| s[1].points > s[0].points
                && s[1].points <= s[0].points + 4.max(s[0].points / 2)));
    }
    assert!(tight.info.points.len() > loose.info.points.len());
    let capped = run(1e-10, 10);
    assert_eq!(capped.info.status, KrylovStatus::PointLimit);
    assert_eq!(capped.info.points.len(), 10);
    assert!(capped.info.max_residual > 1e-10);
}

#[test]
fn bad_krylov_parameters_are_typed_errors() {
    let (sys, params, _) = setup();
    for kp in [
        KrylovParams {
            tol: 0.0,
            ..Default::default()
        },
        KrylovParams {
            moments: 3,
            ..Default::default()
        },
    ] {
        let e = krylov(&sys, &params, &[], &kp).unwrap_err().to_string();
        assert!(e.contains("tol") || e.contains("moments"), "{e}");
    }
    let short = vec![0.0; 3];
    let e = krylov(&sys, &params, &[&short], &KrylovParams::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 entries"), "{e}");
}
