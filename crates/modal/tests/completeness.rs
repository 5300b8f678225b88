//! A short list is never returned as complete: a Lanczos run whose Krylov
//! space collapses numerically is retried or reported, and "found k of k"
//! with fewer modes than requested needs a Sturm count of the whole finite
//! spectrum. And the automatic placement of the Lanczos shift from Ritz
//! estimates (too far below, or at the rounding level of the zero modes).
#![allow(non_snake_case)]
mod common;
use common::*;
use dashpot_modal::{solve, ModalError, ModalParams};

/// Three disconnected free–free chains: a triple zero eigenvalue and
/// triple flexible ones (λ₂ = 4·10⁶ sin²(π/120) ≈ 2.74·10³).
fn three_chains() -> (dashpot_core::SparseMat, dashpot_core::SparseMat) {
    let (a, ma) = chain(60, 1.0e6, 1.0, false);
    let K = block_diag(&block_diag(&a, &a), &a);
    let M = block_diag(&block_diag(&ma, &ma), &ma);
    (K, M)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn a_shift_at_the_zero_modes_rounding_level_never_yields_a_short_complete_list() {
    // σ = −1e-9 sits at the rounding level of the zero eigenvalues
    // (ε·k/m ≈ 1e-9): OP amplifies them by ~10¹² over the flexible modes,
    // every new Lanczos direction is rounding noise, and the run used to
    // report an "exhausted" space: 3 modes came back as "found 3 of 3"
    // for a request of 8. Without shift placement the solver must now
    // either deliver all 8 or fail with a typed error.
    let (K, M) = three_chains();
    let exact = free_free_eigenvalues(60, 1.0e6, 1.0);
    for block in [1, 2, 3] {
        let params = ModalParams {
            count: Some(8),
            block,
            shift: Some(-1e-9),
            refine_shift: false,
            ..Default::default()
        };
        match solve(&K, &M, &params) {
            Ok(r) => {
                assert!(
                    r.modes.len() >= 8,
                    "block {block}: short list {}",
                    r.modes.len()
                );
                assert_eq!(r.completeness.found, r.completeness.expected);
                for m in &r.modes[3..] {
                    assert!(rel(m.eigenvalue, exact[1 + (m.index - 4) / 3]) < 1e-10);
                }
            }
            Err(
                ModalError::Breakdown { .. }
                | ModalError::Residual { .. }
                | ModalError::Incomplete { .. }
                | ModalError::NoConvergence { .. },
            ) => {}
            Err(e) => panic!("block {block}: unexpected error {e}"),
        }
    }
}

#[test]
fn the_lanczos_shift_is_moved_off_the_zero_modes_rounding_level() {
    // the same bad starting shift, with placement (the default): the
    // first Rayleigh–Ritz shows |σ| ≪ λ̃ and σ moves to −λ̃/10 (count 0
    // kept), and the answer is complete and accurate
    let (K, M) = three_chains();
    let exact = free_free_eigenvalues(60, 1.0e6, 1.0);
    for (shift, block) in [(-1e-9, 1), (-1e-9, 3), (-1e-6, 2), (-1e-8, 3)] {
        let params = ModalParams {
            count: Some(8),
            block,
            shift: Some(shift),
            ..Default::default()
        };
        let r = solve(&K, &M, &params).unwrap_or_else(|e| panic!("σ {shift:e} b {block}: {e}"));
        assert_eq!(r.modes.len(), 9, "the triple at 8 is returned whole");
        assert_eq!((r.completeness.found, r.completeness.expected), (9, 9));
        assert_eq!(r.rigid_body_modes, 3);
        assert!(r.info.reshifts >= 1, "σ {shift:e}: {:?}", r.info.shifts);
        let used = *r
            .info
            .shifts
            .last()
            .map(|_| &r.completeness.above_eigenvalue)
            .unwrap();
        assert!(
            used < 0.0 && -used > 1e-3 * exact[1] && -used < exact[1] * 10.0,
            "{used}"
        );
        for m in &r.modes[3..] {
            assert!(rel(m.eigenvalue, exact[1 + (m.index - 4) / 3]) < 1e-10);
            assert!(rel_residual(&K, &M, m.eigenvalue, &m.vector) <= 1e-8);
        }
        // three zero modes, well separated from λ₂: conditioning is fine
        let c = r
            .info
            .conditioning
            .as_ref()
            .expect("zero and flexible modes");
        assert!(!c.ill_conditioned && c.ratio > 1e6, "{c:?}");
        assert!(c.largest_zero_eigenvalue <= 4.0 * c.rounding_floor);
    }
}

#[test]
fn a_far_automatic_shift_is_moved_next_to_the_wanted_modes() {
    // stiff ground springs on half the DOFs make tr K / tr M (and the
    // automatic shift −1e-12·tr K/tr M) large against the low modes of the
    // soft half; placement (Sturm counts bracketing λ_11, the guard)
    // brings σ next to the wanted ones
    let (a, ma) = chain(200, 1.0, 1.0, true);
    let (b, mb) = chain(200, 1.0e14, 1.0, true);
    let K = block_diag(&a, &b);
    let M = block_diag(&ma, &mb);
    let exact = fixed_free_eigenvalues(200, 1.0, 1.0);
    let trace = |x: &dashpot_core::SparseMat| dashpot_core::sparse::diagonal(x).iter().sum::<f64>();
    let automatic = ModalParams::default().auto_shift * trace(&K) / trace(&M);
    assert!(
        automatic > 100.0 * exact[10],
        "the automatic shift is far: {automatic}"
    );
    let r = solve(&K, &M, &ModalParams::lowest(10)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (10, 10));
    assert!(r.info.reshifts >= 1);
    let sigma = r.completeness.above_eigenvalue;
    assert!(sigma < 0.0 && -sigma < exact[10], "σ = {sigma}");
    for (m, ex) in r.modes.iter().zip(&exact) {
        assert!(rel(m.eigenvalue, *ex) < 1e-10, "{} vs {ex}", m.eigenvalue);
    }
}

#[test]
fn asking_for_more_than_a_tiny_spectrum_returns_all_of_it_proven() {
    // 5 DOF, 10 requested: the Sturm count just above the 5th equals the
    // rank of M, so the whole finite spectrum is proven found
    let (K, M) = chain(5, 2.0, 1.0, true);
    let exact = fixed_free_eigenvalues(5, 2.0, 1.0);
    let r = solve(&K, &M, &ModalParams::lowest(10)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (5, 5));
    for (m, ex) in r.modes.iter().zip(&exact) {
        assert!(rel(m.eigenvalue, *ex) < 1e-10);
    }
}

#[test]
fn a_short_list_the_sturm_count_cannot_prove_is_an_error() {
    // M = blocks [[1, 1], [1, 1]]: rank 2 with no zero diagonal entry, so
    // the diagonal bounds the finite spectrum by 4 while only 2 exist.
    // Asking for 4 exhausts the space after 2; no Sturm count can show
    // that nothing lies above them, so this is not "found 2 of 2".
    let (K, _) = chain(4, 3.0, 1.0, true);
    let M = sym_from(
        4,
        &[
            (0, 0, 1.0),
            (0, 1, 1.0),
            (1, 1, 1.0),
            (2, 2, 1.0),
            (2, 3, 1.0),
            (3, 3, 1.0),
        ],
    );
    match solve(&K, &M, &ModalParams::lowest(4)) {
        Err(ModalError::Unproven {
            found, rank_bound, ..
        }) => assert_eq!((found, rank_bound), (2, 4)),
        other => panic!("expected Unproven, got {other:?}"),
    }
    // asking for what exists is fine
    let r = solve(&K, &M, &ModalParams::lowest(2)).unwrap();
    assert_eq!((r.completeness.found, r.completeness.expected), (2, 2));
}

/// Free–free chain of three masses `m` joined by two springs `k`.
fn free_chain3(m: [f64; 3], k: f64) -> (dashpot_core::SparseMat, dashpot_core::SparseMat) {
    let K = sym_from(
        3,
        &[
            (0, 0, k),
            (0, 1, -k),
            (1, 1, 2.0 * k),
            (1, 2, -k),
            (2, 2, k),
        ],
    );
    let M = sym_from(3, &[(0, 0, m[0]), (1, 1, m[1]), (2, 2, m[2])]);
    (K, M)
}

/// The two flexible eigenvalues of [`free_chain3`]: the roots of
/// m₁m₂m₃ λ² − k (m₁m₂ + 2m₁m₃ + m₂m₃) λ + k² (m₁ + m₂ + m₃) = 0
/// (det(K − λM) = −λ · that quadratic).
fn free_chain3_flexible(m: [f64; 3], k: f64) -> [f64; 2] {
    let a = m[0] * m[1] * m[2];
    let b = -k * (m[0] * m[1] + 2.0 * m[0] * m[2] + m[1] * m[2]);
    let c = k * k * (m[0] + m[1] + m[2]);
    let d = (b * b - 4.0 * a * c).sqrt();
    // the small root without cancellation
    let big = (-b + d) / (2.0 * a);
    [c / (a * big), big]
}

#[test]
fn a_tiny_free_chain_returns_its_lowest_modes_for_every_count() {
    // 3 DOF free–free chains: one rigid mode (λ = 0) and two flexible
    // ones. The model is smaller than the Lanczos block plus the request,
    // so the shift placement must still move σ off the zero modes'
    // rounding level (it once stayed there: "the Sturm count proves 3 …
    // only 2 were found", or residuals of 1e-1).
    for (m, k) in [
        ([1.0, 1.0, 1.0], 1.0),
        ([5.0, 5.0, 5.0], 1.0e3),
        ([5.0, 5.0, 5.0], 1.0e-3),
        ([1.0, 2.0, 3.0], 1.0e3),
        ([1.0, 2.0, 3.0], 1.0e6),
        ([100.0, 1.0, 0.01], 1.0),
        ([100.0, 1.0, 0.01], 1.0e6),
        // failed until session 4 (the bracketing of small models)
        ([100.0, 1.0, 0.01], 1.0e3),
    ] {
        let (K, M) = free_chain3(m, k);
        let flex = free_chain3_flexible(m, k);
        if m == [1.0; 3] {
            // the uniform chain: k/m and 3k/m
            assert!(rel(flex[0], 1.0) < 1e-14 && rel(flex[1], 3.0) < 1e-14);
        }
        for count in 1..=4usize {
            let r = solve(&K, &M, &ModalParams::lowest(count))
                .unwrap_or_else(|e| panic!("m {m:?}, k {k}, count {count}: {e}"));
            let want = count.min(3);
            assert_eq!(r.modes.len(), want, "m {m:?}, k {k}, count {count}");
            assert_eq!(
                (r.completeness.found, r.completeness.expected),
                (want, want),
                "m {m:?}, k {k}, count {count}"
            );
            assert_eq!(r.rigid_body_modes, 1, "m {m:?}, k {k}, count {count}");
            assert!(r.modes[0].rigid_body);
            assert!(r.modes[0].eigenvalue.abs() < 1e-10 * flex[0]);
            for (mode, ex) in r.modes.iter().skip(1).zip(&flex) {
                assert!(!mode.rigid_body);
                assert!(
                    rel(mode.eigenvalue, *ex) < 1e-10,
                    "m {m:?}, k {k}, count {count}: {} vs {ex}",
                    mode.eigenvalue
                );
                assert!(mode.residual <= 1e-8);
            }
        }
    }
}

#[test]
fn a_two_mass_free_chain_returns_both_modes() {
    // masses m1, m2 and one spring k: λ = 0 and k (1/m1 + 1/m2); until
    // session 4 the automatic shift (auto_shift · tr K/tr M = 5e-13 here)
    // stayed twelve decades below λ₂ and "no more could be generated"
    for k in [1.0, 10.0, 1e3, 1e6] {
        let (m1, m2) = (3.0, 1.0);
        let K = sym_from(2, &[(0, 0, k), (0, 1, -k), (1, 1, k)]);
        let M = sym_from(2, &[(0, 0, m1), (1, 1, m2)]);
        let flex = k * (1.0 / m1 + 1.0 / m2);
        for count in 1..=3usize {
            let r = solve(&K, &M, &ModalParams::lowest(count))
                .unwrap_or_else(|e| panic!("k {k}, count {count}: {e}"));
            let want = count.min(2);
            assert_eq!(
                (r.completeness.found, r.completeness.expected),
                (want, want),
                "k {k}, count {count}"
            );
            assert!(r.modes[0].rigid_body && r.modes[0].eigenvalue.abs() < 1e-10 * flex);
            if want == 2 {
                assert!(
                    rel(r.modes[1].eigenvalue, flex) < 1e-10,
                    "k {k}: {} vs {flex}",
                    r.modes[1].eigenvalue
                );
            }
        }
    }
}

#[test]
fn most_of_a_small_spectrum_is_solved_densely_and_proven() {
    // three free–free chains of 60: 180 finite eigenvalues in exact
    // triples. Asking for all of them (or more than half) takes the
    // dense path; the Sturm count still proves the list, clusters stay
    // whole, and every eigenvalue matches the analytic one
    let (K, M) = three_chains();
    let exact = free_free_eigenvalues(60, 1.0e6, 1.0);
    for (count, returned) in [(180, 180), (100, 102), (400, 180)] {
        let r = solve(&K, &M, &ModalParams::lowest(count)).unwrap();
        assert!(r.info.dense, "count {count}: Lanczos was used");
        assert_eq!(r.modes.len(), returned, "count {count}");
        assert_eq!(r.completeness.found, r.completeness.expected);
        assert_eq!(r.completeness.expected, returned);
        assert_eq!(r.rigid_body_modes, 3);
        for m in &r.modes {
            let want = exact[(m.index - 1) / 3];
            if m.rigid_body {
                assert!(m.eigenvalue.abs() < 1e-6, "{}", m.eigenvalue);
            } else {
                assert!(
                    rel(m.eigenvalue, want) < 1e-10,
                    "{} vs {want}",
                    m.eigenvalue
                );
            }
            assert!(rel_residual(&K, &M, m.eigenvalue, &m.vector) < 1e-8 || m.rigid_body);
            assert!((m_inner(&M, &m.vector, &m.vector) - 1.0).abs() < 1e-12);
        }
    }
    // a few modes of the same model stay with Lanczos
    let r = solve(&K, &M, &ModalParams::lowest(12)).unwrap();
    assert!(!r.info.dense);
}
