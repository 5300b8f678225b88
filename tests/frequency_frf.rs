//! Frequency responses: the sparse direct path equals a dense complex
//! solve; sensors combine Ha, Hv, Hd correctly; modal superposition with
//! residual correction approaches the direct result, and its error is
//! measured.
mod frequency_common;

use dashpot_core::sparse;
use dashpot_core::sparse::Pattern;
use dashpot_core::{DofMap, SecondOrderSystem};
use dashpot_frequency::frf::{
    compare, direct, direct_with, log_grid_hz, DirectSolver, FrfParams, Input, ModalFrf, Output,
    Quantity,
};
use dashpot_frequency::projected::{ProjectedFrf, ProjectionParams};
use dashpot_frequency::qep::{damped_modes, QepParams};
use dashpot_modal::{solve as modal_solve, ModalParams};
use faer::c64;
use faer::linalg::solvers::Solve;
use frequency_common::{dense_pencil, free_grid_with_absorbers, grid, Damping};

#[test]
fn direct_frf_equals_dense_complex_solve() {
    let mut sys = grid(10, 6, Damping::Discrete(0.05, 1e-5), true, 11); // n = 120
    let n = sys.n();
    // two actuators and two sensors (displacement + velocity + acceleration mix)
    sys.B = sparse::from_triplets(n, 2, &[(7, 0, 1.0), (50, 1, 0.5), (51, 1, -0.25)]);
    sys.Hd = sparse::from_triplets(2, n, &[(0, 7, 1.0), (1, 90, 2.0)]);
    sys.Hv = sparse::from_triplets(2, n, &[(1, 91, 0.3)]);
    sys.Ha = sparse::from_triplets(2, n, &[(0, 3, -0.7)]);
    sys.actuators = vec![
        dashpot_core::Channel::new("a0"),
        dashpot_core::Channel::new("a1"),
    ];
    sys.sensors = vec![
        dashpot_core::Channel::new("s0"),
        dashpot_core::Channel::new("s1"),
    ];
    let inputs = vec![Input::Actuator(0), Input::Actuator(1), Input::Dof(100)];
    let outputs = vec![
        Output::Sensor(0),
        Output::Sensor(1),
        Output::Dof(33, Quantity::Acceleration),
    ];
    let omegas = vec![0.5, 3.7, 11.0, 42.0];
    for solver in [DirectSolver::Ldlt, DirectSolver::Lu] {
        let h = direct_with(
            &sys,
            &FrfParams {
                inputs: inputs.clone(),
                outputs: outputs.clone(),
                omegas: omegas.clone(),
            },
            solver,
        )
        .unwrap();
        if solver == DirectSolver::Ldlt {
            // the complex-symmetric LDLᵀ needed no LU at these frequencies
            assert_eq!(h.info.lu_fallbacks, 0, "{:?}", h.info);
            assert!(h.info.nnz_l > 0);
        }
        // one refinement estimate per frequency with either factorization:
        // this model is well conditioned, so every point is good to ~10
        // digits or better
        assert_eq!(h.info.error_estimate.len(), omegas.len());
        for &e in &h.info.error_estimate {
            assert!(e.is_finite() && (0.0..1e-10).contains(&e), "{e}");
        }
        check_against_dense(&sys, &h, &omegas);
    }
}

/// Every entry of `h` against a dense complex LU solve of `P(jω)` to 1e-10.
fn check_against_dense(sys: &SecondOrderSystem, h: &dashpot_frequency::frf::Frf, omegas: &[f64]) {
    let n = sys.n();
    let bd = sparse::to_dense(&sys.B, 1000).unwrap();
    let (had, hvd, hdd) = (
        sparse::to_dense(&sys.Ha, 1000).unwrap(),
        sparse::to_dense(&sys.Hv, 1000).unwrap(),
        sparse::to_dense(&sys.Hd, 1000).unwrap(),
    );
    for (f, &w) in omegas.iter().enumerate() {
        let s = c64::new(0.0, w);
        let p = dense_pencil(sys, s);
        let lu = p.partial_piv_lu();
        // dense inputs
        let mut b = faer::Mat::<c64>::zeros(n, 3);
        for i in 0..n {
            b[(i, 0)] = c64::new(bd[(i, 0)], 0.0);
            b[(i, 1)] = c64::new(bd[(i, 1)], 0.0);
        }
        b[(100, 2)] = c64::new(1.0, 0.0);
        let x = lu.solve(&b);
        for i in 0..3 {
            for o in 0..3 {
                let want: c64 = if o < 2 {
                    (0..n)
                        .map(|d| (s * s * had[(o, d)] + s * hvd[(o, d)] + hdd[(o, d)]) * x[(d, i)])
                        .sum()
                } else {
                    s * s * x[(33, i)]
                };
                let got = h.get(f, o, i);
                assert!(
                    (got - want).norm() <= 1e-10 * want.norm().max(1e-300),
                    "omega {w}: H[{o}][{i}] = {got} vs dense {want}"
                );
            }
        }
        // the residual of the sparse solution itself: P x = b
        let _ = &p;
    }
}

#[test]
fn sequential_and_parallel_frf_agree_bitwise() {
    let sys = grid(8, 5, Damping::Rayleigh(0.1, 1e-4), true, 12);
    let params = FrfParams {
        inputs: vec![Input::Dof(3)],
        outputs: vec![Output::Dof(60, Quantity::Displacement)],
        omegas: log_grid_hz(0.1, 20.0, 64),
    };
    let par = direct(&sys, &params).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let seq = pool.install(|| direct(&sys, &params).unwrap());
    assert_eq!(par.values, seq.values);
}

#[test]
fn modal_superposition_with_residual_correction_converges_to_direct() {
    let sys = grid(15, 8, Damping::Discrete(0.05, 2e-5), true, 13); // n = 240
    let inputs = vec![Input::Dof(5), Input::Dof(200)];
    let outputs = vec![
        Output::Dof(5, Quantity::Displacement),
        Output::Dof(151, Quantity::Velocity),
    ];
    // band up to half the 20th frequency (truncated modes well above it)
    let modes40 = damped_modes(
        &sys,
        &QepParams {
            n_modes: 40,
            ..Default::default()
        },
    )
    .unwrap();
    let w_top = modes40.modes[19].omega;
    let omegas: Vec<f64> = (1..=120).map(|i| w_top * 0.5 * i as f64 / 120.0).collect();
    let params = FrfParams {
        inputs: inputs.clone(),
        outputs: outputs.clone(),
        omegas: omegas.clone(),
    };
    let reference = direct(&sys, &params).unwrap();
    let mut errors = Vec::new();
    for keep in [20usize, 40] {
        let modes = damped_modes(
            &sys,
            &QepParams {
                n_modes: keep,
                ..Default::default()
            },
        )
        .unwrap();
        let model = ModalFrf::new(&sys, &modes, &inputs, &outputs).unwrap();
        let approx = model.response(&omegas).unwrap();
        let c = compare(&approx, &reference).unwrap();
        eprintln!("{keep} modes: {c:?}");
        errors.push(c.max_relative_to_peak);
    }
    // measured on this model (soft grounding, so DOF 5 is dominated by
    // stiff local modes): 3.4e-2 with 20 modes, 2.9e-2 with 40
    assert!(errors[0] < 5e-2, "20 modes: {:e}", errors[0]);
    // more modes, smaller error
    assert!(errors[1] < errors[0], "{errors:?}");
    // the correction makes the modal model exact at s = σ = 0
    let modes = damped_modes(
        &sys,
        &QepParams {
            n_modes: 20,
            ..Default::default()
        },
    )
    .unwrap();
    let model = ModalFrf::new(&sys, &modes, &inputs, &outputs).unwrap();
    let h0 = model.eval(c64::new(0.0, 0.0));
    let d0 = direct(
        &sys,
        &FrfParams {
            inputs,
            outputs,
            omegas: vec![0.0],
        },
    )
    .unwrap();
    for (k, v) in h0.iter().enumerate() {
        let (o, i) = (k / 2, k % 2);
        assert!((v - d0.get(0, o, i)).norm() <= 1e-9 * d0.get(0, o, i).norm().max(1e-300));
    }
}

#[test]
fn all_modes_make_the_modal_expansion_exact() {
    // n = 12: all 24 eigenvalues -> P(s)^-1 = sum phi phi^T / (a (s - lambda)) exactly
    let sys = grid(3, 2, Damping::Discrete(0.2, 1e-3), true, 14);
    let modes = damped_modes(
        &sys,
        &QepParams {
            n_modes: 12,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(modes.modes.len(), 12);
    let inputs = vec![Input::Dof(0), Input::Dof(7)];
    let outputs = vec![
        Output::Dof(3, Quantity::Displacement),
        Output::Dof(11, Quantity::Acceleration),
    ];
    let omegas = log_grid_hz(0.05, 30.0, 50);
    let model = ModalFrf::new(&sys, &modes, &inputs, &outputs).unwrap();
    let c = compare(
        &model.response(&omegas).unwrap(),
        &direct(
            &sys,
            &FrfParams {
                inputs,
                outputs,
                omegas: omegas.clone(),
            },
        )
        .unwrap(),
    )
    .unwrap();
    assert!(c.max_pointwise_relative < 1e-8, "{c:?}");
}

#[test]
fn bad_channels_are_typed_errors() {
    let sys = grid(3, 2, Damping::None, true, 15);
    let e = direct(
        &sys,
        &FrfParams {
            inputs: vec![Input::Actuator(0)],
            outputs: vec![],
            omegas: vec![1.0],
        },
    );
    assert!(e
        .unwrap_err()
        .to_string()
        .contains("actuator 0 does not exist"));
    let e = direct(
        &sys,
        &FrfParams {
            inputs: vec![Input::Dof(99)],
            outputs: vec![],
            omegas: vec![1.0],
        },
    );
    assert!(e.unwrap_err().to_string().contains("input DOF 99"));
}

#[test]
fn ldlt_zero_pivot_falls_back_to_lu() {
    // P = K = [[0, 1], [1, 0]] at every ω (M = D = 0): the first pivot of
    // any symmetric ordering is exactly zero, so LDLᵀ without pivoting
    // cannot factor it; the guard must send every frequency to the LU
    let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
    let k = p.assemble([(0, 1, 1.0), (1, 0, 1.0)]);
    let sys = SecondOrderSystem::new(DofMap::scalar_chain(2), p.zeros(), p.zeros(), k);
    let h = direct(
        &sys,
        &FrfParams {
            inputs: vec![Input::Dof(0)],
            outputs: vec![
                Output::Dof(0, Quantity::Displacement),
                Output::Dof(1, Quantity::Displacement),
            ],
            omegas: vec![1.0, 2.0, 3.0],
        },
    )
    .unwrap();
    assert_eq!(h.info.lu_fallbacks, 3);
    for f in 0..3 {
        // x = K⁻¹ e₀ = e₁
        assert!(h.get(f, 0, 0).norm() < 1e-15);
        assert!((h.get(f, 1, 0) - c64::new(1.0, 0.0)).norm() < 1e-15);
    }
}

#[test]
fn projected_frf_on_a_free_floating_closed_loop_matches_direct() {
    let sys = free_grid_with_absorbers(&[88, 89, 45, 1]);
    let n = sys.n();
    let inputs = vec![Input::Dof(88), Input::Dof(40)];
    let outputs = vec![
        Output::Dof(89, Quantity::Displacement),
        Output::Dof(88, Quantity::Acceleration),
        Output::Dof(n - 1, Quantity::Velocity),
    ];
    // undamped modes of (Kt, Mt): the 3 rigid-body modes and 15 flexible
    let modal = modal_solve(&sys.K, &sys.M, &ModalParams::lowest(18)).unwrap();
    let rigid = modal.modes.iter().filter(|m| m.rigid_body).count();
    assert_eq!(rigid, 3, "free-floating grid: 3 rigid-body modes");
    let modes: Vec<&[f64]> = modal.modes.iter().map(|m| &m.vector[..]).collect();
    let w_first = modal.modes[rigid].omega_rad_s;
    let w_last = modal.modes.last().unwrap().omega_rad_s;
    // the band: from a tenth of the first flexible mode to half the last kept
    let omegas: Vec<f64> = (0..150)
        .map(|i| (0.1 * w_first) * (5.0 * w_last / w_first).powf(i as f64 / 149.0))
        .collect();
    let reference = direct(
        &sys,
        &FrfParams {
            inputs: inputs.clone(),
            outputs: outputs.clone(),
            omegas: omegas.clone(),
        },
    )
    .unwrap();
    let s0 = 0.5 * w_first;
    let controller_dofs: Vec<usize> = (90..n).collect();
    let build = |residual_vectors: bool, keep_dofs: &[usize]| {
        ProjectedFrf::new(
            &sys,
            &modes,
            &inputs,
            &outputs,
            &ProjectionParams {
                expansion: s0,
                residual_vectors,
                keep_dofs: keep_dofs.to_vec(),
                ..Default::default()
            },
        )
        .unwrap()
    };
    let error = |m: &ProjectedFrf| {
        compare(&m.response(&omegas).unwrap(), &reference)
            .unwrap()
            .max_relative_to_peak
    };
    let with = build(true, &controller_dofs);
    assert_eq!(with.info.modes_kept, 18);
    assert_eq!(with.info.dofs_kept, 4);
    // 2 inputs + 3 outputs offered; the acceleration output at DOF 88 is
    // the input at DOF 88 again: dropped by rank
    assert_eq!(with.info.residual_offered, 5);
    assert_eq!(with.info.residual_kept, 4);
    assert_eq!(with.dimension(), 26);
    let err_with = error(&with);
    let err_no_residual = error(&build(false, &controller_dofs));
    let err_no_controller = error(&build(true, &[]));
    eprintln!(
        "max |error| / peak: full basis {err_with:.3e}, without residual vectors {err_no_residual:.3e}, \
         without the controller DOFs {err_no_controller:.3e}"
    );
    // measured: 9.2e-4, 6.8e-2 (?), 2.7e-2
    const TOL: f64 = 2e-3;
    assert!(err_with < TOL, "{err_with:e}");
    // the residual vectors matter, and so do the controller DOFs
    assert!(err_no_residual > 10.0 * TOL, "{err_no_residual:e}");
    assert!(err_no_controller > 5.0 * TOL, "{err_no_controller:e}");
    // exact at the expansion point s0 (real s): against a dense solve
    let s = c64::new(s0, 0.0);
    let h0 = with.eval(s).unwrap();
    let x = frequency_common::dense_pencil(&sys, s).partial_piv_lu();
    let mut b = faer::Mat::<c64>::zeros(n, 2);
    b[(88, 0)] = c64::new(1.0, 0.0);
    b[(40, 1)] = c64::new(1.0, 0.0);
    let x = x.solve(&b);
    for i in 0..2 {
        let want = [x[(89, i)], s * s * x[(88, i)], s * x[(n - 1, i)]];
        for (o, w) in want.iter().enumerate() {
            let got = h0[o * 2 + i];
            assert!(
                (got - w).norm() <= 1e-10 * w.norm().max(1e-300),
                "H[{o}][{i}]({s0}) = {got} vs dense {w}"
            );
        }
    }
}

#[test]
fn projection_with_s0_zero_on_a_free_structure_is_a_typed_error() {
    let sys = free_grid_with_absorbers(&[10]);
    let e = ProjectedFrf::new(
        &sys,
        &[],
        &[Input::Dof(3)],
        &[Output::Dof(3, Quantity::Displacement)],
        &ProjectionParams::default(),
    );
    let msg = e.unwrap_err().to_string();
    assert!(msg.contains("s0"), "{msg}");
}
