//! The modal solver against analytic spectra, a dense generalized
//! eigensolver and the Sturm count.
#![allow(non_snake_case)]
mod common;
use common::*;
use dashpot_modal::{check_params, solve, ModalError, ModalParams, ParamField};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Two identical fixed-free chains of 150 masses side by side: every
/// eigenvalue is an exact pair (`exact[i]` is the `i`-th distinct one).
fn twin_chains() -> (dashpot_core::SparseMat, dashpot_core::SparseMat, Vec<f64>) {
    let (a, ma) = chain(150, 2.0, 1.0, true);
    let exact = fixed_free_eigenvalues(150, 2.0, 1.0);
    (block_diag(&a, &a), block_diag(&ma, &ma), exact)
}

/// The `count` lowest modes, solved in slices of 5.
fn in_slices_of_5(count: usize) -> ModalParams {
    ModalParams {
        count: Some(count),
        slice_modes: 5,
        ..Default::default()
    }
}

#[test]
fn fixed_free_chain_matches_the_analytic_spectrum() {
    let (n, k, m) = (400, 3.0e4, 2.0);
    let (K, M) = chain(n, k, m, true);
    let exact = fixed_free_eigenvalues(n, k, m);
    let r = solve(&K, &M, &ModalParams::lowest(20)).unwrap();
    assert_eq!(r.modes.len(), 20);
    assert_eq!((r.completeness.found, r.completeness.expected), (20, 20));
    assert_eq!(r.rigid_body_modes, 0);
    for (mode, ex) in r.modes.iter().zip(&exact) {
        assert!(
            rel(mode.eigenvalue, *ex) < 1e-10,
            "{} vs {ex}",
            mode.eigenvalue
        );
        assert!(mode.residual <= 1e-8);
        assert!(
            mode.rounding_floor < 1e-9,
            "the strict 1e-8 gate applies here"
        );
        assert!(rel_residual(&K, &M, mode.eigenvalue, &mode.vector) <= 1e-8);
        assert!((mode.generalized_mass - 1.0).abs() < 1e-10);
    }
    // the proof: λ_20 < check point < λ_21
    assert!(r.completeness.below_eigenvalue > exact[19]);
    assert!(r.completeness.below_eigenvalue < exact[20]);
    // M-orthonormal
    for i in 0..20 {
        for j in 0..i {
            let g = m_inner(&M, &r.modes[i].vector, &r.modes[j].vector);
            assert!(g.abs() < 1e-9, "φ{i}ᵀMφ{j} = {g}");
        }
    }
}

#[test]
fn free_free_chain_has_one_flagged_zero_mode() {
    let (n, k, m) = (300, 1.0e3, 0.5);
    let (K, M) = chain(n, k, m, false);
    let exact = free_free_eigenvalues(n, k, m);
    let r = solve(&K, &M, &ModalParams::lowest(8)).unwrap();
    assert_eq!(r.rigid_body_modes, 1);
    assert!(r.modes[0].rigid_body);
    assert!(r.modes[0].eigenvalue.abs() < 1e-8 * exact[1]);
    assert!(r.modes.iter().skip(1).all(|m| !m.rigid_body));
    for (mode, ex) in r.modes.iter().zip(&exact).skip(1) {
        assert!(rel(mode.eigenvalue, *ex) < 1e-10);
    }
    // the Lanczos shift (the proof's lower end, Sturm count 0)
    assert!(
        r.completeness.above_eigenvalue < 0.0,
        "free body needs a negative shift"
    );
}

#[test]
fn random_pencils_agree_with_a_dense_generalized_eigensolver() {
    for (n, seed, count) in [(120, 1, 15), (200, 7, 30), (90, 42, 40)] {
        let (K, M) = random_pencil(n, seed);
        let dense = dense_eigenvalues(&K, &M);
        let r = solve(&K, &M, &ModalParams::lowest(count)).unwrap();
        assert!(r.modes.len() >= count);
        assert_eq!(r.completeness.found, r.completeness.expected);
        for (mode, ex) in r.modes.iter().zip(&dense) {
            assert!(
                rel(mode.eigenvalue, *ex) < 1e-10,
                "n={n} seed={seed}: {} vs {ex}",
                mode.eigenvalue
            );
            assert!(rel_residual(&K, &M, mode.eigenvalue, &mode.vector) <= 1e-8);
        }
        // Sturm count agrees with the dense spectrum
        let below = dense
            .iter()
            .filter(|&&l| l < r.completeness.below_eigenvalue)
            .count();
        assert_eq!(below, r.completeness.expected);
    }
}

#[test]
fn an_exact_repeated_pair_is_found_twice() {
    // two identical decoupled chains: every eigenvalue is an exact pair
    let (K, M, exact) = twin_chains();
    // 7 cuts the 4th pair: the cluster is returned whole
    let r = solve(&K, &M, &ModalParams::lowest(7)).unwrap();
    assert_eq!(r.modes.len(), 8);
    assert_eq!((r.completeness.found, r.completeness.expected), (8, 8));
    for (i, mode) in r.modes.iter().enumerate() {
        assert!(rel(mode.eigenvalue, exact[i / 2]) < 1e-10);
    }
    for p in 0..4 {
        let g = m_inner(&M, &r.modes[2 * p].vector, &r.modes[2 * p + 1].vector);
        assert!(g.abs() < 1e-9, "pair {p} not M-orthogonal: {g}");
    }
    // the guard (8th) completes the pair: the count is taken just past it,
    // with no second Lanczos run for a 9th eigenvalue
    assert!(r.completeness.below_eigenvalue > exact[3]);
    assert!(r.completeness.below_eigenvalue < exact[3] * (1.0 + 1e-3));
    assert_eq!(r.info.lanczos_runs, 1, "{:?}", r.info);
}

#[test]
fn a_slice_boundary_on_a_pair_does_not_become_a_shift_next_to_an_eigenvalue() {
    // slices of 5: the first slice's guard (6th) completes the 3rd pair.
    // Its check point is the next slice's shift, so it must lie in a gap
    // found by Lanczos, not 10⁻⁴ above the pair (where the next operator
    // would amplify that mode ~10⁴-fold: on the ill-conditioned medium
    // station `--count 120` then failed its residual gate)
    let (K, M, exact) = twin_chains();
    let r = solve(&K, &M, &in_slices_of_5(10)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (10, 10));
    for (i, mode) in r.modes.iter().enumerate() {
        assert!(rel(mode.eigenvalue, exact[i / 2]) < 1e-10);
    }
    let last = *r.info.shifts.last().expect("shifts");
    for &s in &r.info.shifts {
        if s == last {
            continue; // the final check point may sit just past a cluster
        }
        let near = exact
            .iter()
            .map(|&l| rel(s, l))
            .fold(f64::INFINITY, f64::min);
        assert!(
            near > 1e-3,
            "shift {s:e} within {near:e} of an eigenvalue: {:?}",
            r.info.shifts
        );
    }
}

#[test]
fn a_request_completed_by_the_first_slices_cluster_ends_there() {
    // 6 asked in slices of 5 on exact pairs: the first slice's check,
    // placed past the 3rd pair, already counts 6. The solve must stop
    // there (it used to open a slice with nothing to find and search for
    // its guard until the restart budget ran out: `--count 61` on the
    // medium station)
    let (K, M, exact) = twin_chains();
    let r = solve(&K, &M, &in_slices_of_5(6)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (6, 6));
    assert_eq!(r.modes.len(), 6);
    for (i, mode) in r.modes.iter().enumerate() {
        assert!(rel(mode.eigenvalue, exact[i / 2]) < 1e-10);
    }
    assert!(
        r.completeness.below_eigenvalue > exact[2] && r.completeness.below_eigenvalue < exact[3]
    );
}

#[test]
fn an_eigenvalue_just_past_a_pair_is_not_missed_by_the_close_count() {
    // two identical chains (exact pairs) and a third 5e-5 stiffer: every
    // pair has a third member 5e-5 above it, outside the cluster tolerance
    // (1e-6) but inside the close check point's gap (1e-4). The count just
    // past a pair then sees it, and the search goes on until it is found
    let (a, ma) = chain(120, 2.0, 1.0, true);
    let (c, mc) = chain(120, 2.0 * (1.0 + 5e-5), 1.0, true);
    let K = block_diag(&block_diag(&a, &a), &c);
    let M = block_diag(&block_diag(&ma, &ma), &mc);
    let dense = dense_eigenvalues(&K, &M);
    for count in [4, 7] {
        let r = solve(&K, &M, &ModalParams::lowest(count)).unwrap();
        // the close count saw the third member and the search went on
        assert!(r.info.sturm_retries >= 1, "{:?}", r.info);
        assert_eq!(r.completeness.found, r.completeness.expected);
        let below = dense
            .iter()
            .filter(|&&l| l < r.completeness.below_eigenvalue)
            .count();
        assert_eq!(below, r.completeness.expected, "count {count}");
        assert_eq!(r.modes.len(), below, "count {count}");
        assert!(r.modes.len() >= count);
        for (mode, ex) in r.modes.iter().zip(&dense) {
            assert!(
                rel(mode.eigenvalue, *ex) < 1e-10,
                "{} vs {ex}",
                mode.eigenvalue
            );
        }
    }
}

#[test]
fn single_vector_lanczos_finds_triple_eigenvalues_completely() {
    // three disconnected free-free chains: a triple zero eigenvalue and
    // triple flexible eigenvalues; block size 1 sees one copy per Krylov
    // space in exact arithmetic (rounding or a Sturm re-search supplies
    // the others); the result must be complete either way
    let (a, ma) = chain(60, 1.0, 1.0, false);
    let K = block_diag(&block_diag(&a, &a), &a);
    let M = block_diag(&block_diag(&ma, &ma), &ma);
    let params = ModalParams {
        count: Some(6),
        block: 1,
        ..Default::default()
    };
    let r = solve(&K, &M, &params).unwrap();
    assert_eq!(r.modes.len(), 6);
    assert_eq!(r.rigid_body_modes, 3);
    assert_eq!((r.completeness.found, r.completeness.expected), (6, 6));
    let exact = free_free_eigenvalues(60, 1.0, 1.0);
    for mode in &r.modes[3..] {
        assert!(rel(mode.eigenvalue, exact[1]) < 1e-10);
    }
}

#[test]
fn band_requests_are_sliced_and_complete() {
    let (n, k, m) = (500, 1.0, 1.0);
    let (K, M) = chain(n, k, m, true);
    let exact = fixed_free_eigenvalues(n, k, m);
    let to_hz = |l: f64| l.sqrt() / (2.0 * std::f64::consts::PI);
    let (lo, hi) = (to_hz(exact[10]) * 0.999, to_hz(exact[45]) * 1.001);
    let params = ModalParams {
        min_freq: Some(lo),
        max_freq: Some(hi),
        slice_modes: 8,
        ..Default::default()
    };
    let r = solve(&K, &M, &params).unwrap();
    let want: Vec<f64> = exact[10..=45].to_vec();
    assert_eq!(r.modes.len(), want.len());
    assert_eq!(r.completeness.expected, want.len());
    for (mode, ex) in r.modes.iter().zip(&want) {
        assert!(rel(mode.eigenvalue, *ex) < 1e-10);
    }
    assert!(r.info.factorizations >= 4, "several slices expected");
}

#[test]
fn singular_lumped_mass_excludes_infinite_eigenvalues() {
    // chain whose odd DOFs are massless: eliminate them statically to get
    // the reference (K_mm − K_m0 K_00⁻¹ K_0m, M_mm), solved densely
    let n = 81;
    let (K, _) = chain(n, 5.0, 1.0, true);
    let mdiag: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.5 } else { 0.0 }).collect();
    let M = sym_from(
        n,
        &mdiag
            .iter()
            .enumerate()
            .map(|(i, &v)| (i, i, v))
            .collect::<Vec<_>>(),
    );
    let kd = K.to_dense();
    let massed: Vec<usize> = (0..n).filter(|i| i % 2 == 0).collect();
    let free: Vec<usize> = (0..n).filter(|i| i % 2 == 1).collect();
    // massless DOFs are decoupled from each other here: K_00 is diagonal
    let nm = massed.len();
    let mut cond = Vec::new();
    for a in 0..nm {
        for b in a..nm {
            let (i, j) = (massed[a], massed[b]);
            let mut v = kd[(i, j)];
            for &f in &free {
                v -= kd[(i, f)] * kd[(f, j)] / kd[(f, f)];
            }
            if v != 0.0 {
                cond.push((a, b, v));
            }
        }
    }
    let Kc = sym_from(nm, &cond);
    let Mc = sym_from(nm, &(0..nm).map(|i| (i, i, 1.5)).collect::<Vec<_>>());
    let dense = dense_eigenvalues(&Kc, &Mc);
    let r = solve(&K, &M, &ModalParams::lowest(12)).unwrap();
    assert_eq!(r.completeness.found, r.completeness.expected);
    for (mode, ex) in r.modes.iter().zip(&dense) {
        assert!(
            rel(mode.eigenvalue, *ex) < 1e-10,
            "{} vs {ex}",
            mode.eigenvalue
        );
        assert!(rel_residual(&K, &M, mode.eigenvalue, &mode.vector) <= 1e-8);
        assert!((m_inner(&M, &mode.vector, &mode.vector) - 1.0).abs() < 1e-10);
    }
    // asking for more than the finite spectrum returns all of it, proven
    let all = solve(&K, &M, &ModalParams::lowest(60)).unwrap();
    assert_eq!(all.modes.len(), nm);
    assert_eq!(all.completeness.expected, nm);
}

#[test]
fn negative_stiffness_is_reported_not_returned() {
    let (mut K, M) = chain(50, 1.0, 1.0, true);
    // a negative spring to ground at the tip makes K indefinite
    let n = K.nrows();
    let p = dashpot_core::Pattern::of(&K)
        .position(n - 1, n - 1)
        .unwrap();
    K.val_mut()[p] -= 10.0;
    match solve(&K, &M, &ModalParams::lowest(3)) {
        Err(ModalError::NegativeEigenvalues { count, .. }) => assert_eq!(count, 1),
        other => panic!("expected NegativeEigenvalues, got {other:?}"),
    }
}

/// Above 20,000 DOF the first Sturm count of the shift placement and the
/// factorization at the shift it would place run side by side on two
/// threads. That must not change the answer: the same free-free chain on
/// one thread and on two gives the analytic spectrum and the same shift,
/// and the two-thread run lists the concurrent shift among its
/// factorizations.
#[test]
fn the_concurrent_factorizations_change_nothing_but_the_wall_time() {
    let (n, k, m) = (25_000, 1.0e3, 0.5);
    let (K, M) = chain(n, k, m, false);
    let exact = free_free_eigenvalues(n, k, m);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| solve(&K, &M, &ModalParams::lowest(8)).unwrap())
    };
    let (one, two) = (run(1), run(2));
    for r in [&one, &two] {
        assert_eq!((r.completeness.found, r.completeness.expected), (8, 8));
        assert_eq!(r.rigid_body_modes, 1);
        for (mode, ex) in r.modes.iter().zip(&exact).skip(1) {
            assert!(
                rel(mode.eigenvalue, *ex) < 1e-8,
                "{} vs {ex}",
                mode.eigenvalue
            );
        }
    }
    assert_eq!(
        one.completeness.above_eigenvalue,
        two.completeness.above_eigenvalue
    );
    // the guess and the shift it would place, factored as a pair first
    // (on one thread the guess alone comes first)
    let guess = ModalParams::default().auto_shift * (2.0 * k * (n - 1) as f64) / (m * n as f64);
    let close = |s: f64, t: f64| (s - t).abs() <= 1e-12 * t.abs();
    assert!(close(two.info.shifts[0], guess), "{:?}", two.info.shifts);
    assert!(
        close(two.info.shifts[1], -0.03 * guess),
        "{:?}",
        two.info.shifts
    );
    assert!(close(one.info.shifts[0], guess), "{:?}", one.info.shifts);
    assert!(
        !close(one.info.shifts[1], -0.03 * guess),
        "{:?}",
        one.info.shifts
    );
    // the final count: on two threads factored beside purification at a
    // tentative point, which the check accepted (no extra factorization);
    // on both, the proof's point lies between the 8th and 9th eigenvalue
    // (here the guess does not prove a bound, so the pair's second
    // factorization is spent; the counts that follow are the same shifts)
    let (s1, s2) = (&one.info.shifts, &two.info.shifts);
    assert_eq!(s2.len(), s1.len() + 1, "{s1:?} {s2:?}");
    assert_eq!(s2[0], s1[0]);
    assert_eq!(s2[2..s2.len() - 1], s1[1..s1.len() - 1], "{s1:?} {s2:?}");
    for r in [&one, &two] {
        let upper = r.completeness.below_eigenvalue;
        assert_eq!(*r.info.shifts.last().unwrap(), upper);
        assert!(
            exact[7] < upper && upper < exact[8],
            "{upper} vs {:?}",
            &exact[7..9]
        );
    }
    assert!(two.completeness.below_eigenvalue > one.completeness.below_eigenvalue);
}

/// Band edges inside the rounding noise of the zero eigenvalues: the
/// six rigid-body modes of six disconnected stiff free-free chains are
/// all returned, each once (`M`-orthonormal), for an upper edge at 0 Hz
/// and for a band [0, 10⁻⁹ Hz]; an edge above the noise but below the
/// first flexible mode gives the same six.
#[test]
fn band_edges_inside_the_zero_noise_return_every_rigid_body_mode_once() {
    let (a, ma) = chain(40, 1.0e9, 1.0e-3, false);
    let (mut K, mut M) = (a.clone(), ma.clone());
    for _ in 1..6 {
        K = block_diag(&K, &a);
        M = block_diag(&M, &ma);
    }
    let first_flexible = free_free_eigenvalues(40, 1.0e9, 1.0e-3)[1];
    let to_hz = |l: f64| l.sqrt() / (2.0 * std::f64::consts::PI);
    for (lo, hi) in [
        (None, 0.0),
        (Some(0.0), 1e-9),
        (None, to_hz(first_flexible) * 0.5),
    ] {
        let params = ModalParams {
            min_freq: lo,
            max_freq: Some(hi),
            ..Default::default()
        };
        let r = solve(&K, &M, &params).unwrap();
        assert_eq!(r.modes.len(), 6, "band ({lo:?}, {hi}) Hz");
        assert_eq!(r.rigid_body_modes, 6, "band ({lo:?}, {hi}) Hz");
        assert_eq!(r.completeness.found, r.completeness.expected);
        assert!(r.completeness.below_eigenvalue < first_flexible);
        for i in 0..6 {
            for j in 0..=i {
                let g = m_inner(&M, &r.modes[i].vector, &r.modes[j].vector);
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-8, "φ{i}ᵀMφ{j} = {g}");
            }
        }
    }
}

/// A lower band edge above the whole spectrum: the Sturm count there
/// reaches the number of finite eigenvalues, which proves the band empty
/// (with or without a count), instead of Lanczos searching for modes
/// that do not exist.
#[test]
fn a_band_above_the_spectrum_is_proven_empty() {
    let (n, k, m) = (50, 4.0, 1.0);
    let (K, M) = chain(n, k, m, true);
    let top = *fixed_free_eigenvalues(n, k, m).last().unwrap();
    let above = 2.0 * top.sqrt() / (2.0 * std::f64::consts::PI);
    for count in [None, Some(3)] {
        let params = ModalParams {
            min_freq: Some(above),
            count,
            ..Default::default()
        };
        let r = solve(&K, &M, &params).unwrap();
        assert!(r.modes.is_empty(), "count {count:?}");
        assert_eq!((r.completeness.found, r.completeness.expected), (0, 0));
    }
}

/// A block wider than the model is cut to one vector per DOF (it used to
/// allocate `n × block` buffers: `--block 100000` ran out of memory).
#[test]
fn a_block_wider_than_the_model_is_cut_to_the_model() {
    let (n, k, m) = (10, 1.0, 1.0);
    let (K, M) = chain(n, k, m, true);
    let exact = fixed_free_eigenvalues(n, k, m);
    let params = ModalParams {
        block: 1_000_000_000,
        ..ModalParams::lowest(3)
    };
    let r = solve(&K, &M, &params).unwrap();
    assert_eq!(r.info.block, n);
    for (mode, ex) in r.modes.iter().zip(&exact) {
        assert!(rel(mode.eigenvalue, *ex) < 1e-10);
    }
}

/// A request the solver refuses names the field at fault
/// (`ParamError::field`), so that a caller can name it its own way (the
/// CLI's options) from the one check; `solve` returns the same error.
/// Before, the check returned a message only, which the CLI repeated
/// check by check to name its options.
#[test]
fn a_refused_request_names_its_field() {
    let lowest = ModalParams::lowest;
    for (params, field, message) in [
        (
            lowest(0),
            ParamField::Count,
            "count 0: ask for at least 1 mode",
        ),
        (
            ModalParams {
                count: Some(0),
                max_freq: Some(1.0),
                ..Default::default()
            },
            ParamField::Count,
            "count 0: ask for at least 1 mode",
        ),
        (
            ModalParams {
                min_freq: Some(-1.0),
                ..lowest(3)
            },
            ParamField::MinFreq,
            "min-freq -1: must be a finite frequency ≥ 0 Hz",
        ),
        (
            ModalParams {
                max_freq: Some(f64::NAN),
                ..Default::default()
            },
            ParamField::MaxFreq,
            "max-freq NaN: must be a finite frequency ≥ 0 Hz",
        ),
        (
            ModalParams {
                min_freq: Some(1.0),
                max_freq: Some(0.5),
                ..Default::default()
            },
            ParamField::Band,
            "min-freq 1 Hz, max-freq 0.5 Hz: empty band; need min-freq < max-freq (Hz)",
        ),
        (
            ModalParams {
                tol: 0.1,
                ..lowest(3)
            },
            ParamField::Tol,
            "tol 0.1: must be in (0, 1e-2)",
        ),
        (
            ModalParams {
                block: 0,
                ..lowest(3)
            },
            ParamField::Block,
            "block 0: the block size must be at least 1",
        ),
        (
            ModalParams {
                slice_modes: 0,
                ..lowest(3)
            },
            ParamField::SliceModes,
            "slice_modes 0: must be at least 1",
        ),
        (
            ModalParams {
                shift: Some(f64::INFINITY),
                ..lowest(3)
            },
            ParamField::Shift,
            "shift inf: must be finite",
        ),
    ] {
        let e = check_params(&params).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert_eq!(e.to_string(), message);
        let (K, M) = chain(5, 1.0, 1.0, true);
        match solve(&K, &M, &params) {
            Err(ModalError::Request(r)) => assert_eq!(r, e),
            other => panic!("{message}: expected ModalError::Request, got {other:?}"),
        }
    }
    check_params(&lowest(3)).unwrap();
}
