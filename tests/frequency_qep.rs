//! Damped modes by TOAR shift-invert (second-order form) agree with the
//! dense eigenvalues of the 2n×2n linearization, are the ones nearest the
//! shift, have small backward errors, and come with a consistent
//! completeness cross-check.
mod frequency_common;

use dashpot_frequency::qep::{damped_modes, qep_residual, ModeKind, QepParams, QepStatus};
use faer::c64;
use frequency_common::{dense_qep_eigenvalues, dense_undamped, grid, Damping};

/// The `count` dense eigenvalues with `Im λ >= 0` nearest `sigma`, pairs
/// counted once (as the solver reports them).
fn nearest(dense: &[c64], sigma: f64, count: usize) -> Vec<c64> {
    let mut v: Vec<c64> = dense
        .iter()
        .copied()
        .filter(|l| l.im >= -1e-9 * l.norm())
        .collect();
    v.sort_by(|a, b| (a - sigma).norm().total_cmp(&(b - sigma).norm()));
    v.truncate(count);
    v
}

fn check_against_dense(sys: &dashpot_core::SecondOrderSystem, n_modes: usize, tol: f64) {
    check_against(sys, &dense_qep_eigenvalues(sys), n_modes, tol);
}

/// As [`check_against_dense`], against a given list of all 2n eigenvalues.
fn check_against(sys: &dashpot_core::SecondOrderSystem, dense: &[c64], n_modes: usize, tol: f64) {
    let out = damped_modes(
        sys,
        &QepParams {
            n_modes,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.info.status, QepStatus::Converged, "{:?}", out.info);
    assert_eq!(out.modes.len(), n_modes);
    let want = nearest(dense, out.info.shift, n_modes);
    for (i, m) in out.modes.iter().enumerate() {
        // every computed eigenvalue is a dense eigenvalue ...
        let err = dense
            .iter()
            .map(|l| (l - m.lambda).norm())
            .fold(f64::INFINITY, f64::min)
            / m.lambda.norm();
        assert!(err < tol, "mode {i}: lambda {} off by {err:e}", m.lambda);
        // ... and the set is the one nearest the shift
        let in_set = want
            .iter()
            .any(|l| (l - m.lambda).norm() < tol * m.lambda.norm());
        assert!(
            in_set,
            "mode {i} ({}) is not among the {n_modes} nearest the shift",
            m.lambda
        );
        assert!(
            m.backward_error < 1e-12,
            "mode {i} backward error {:e}",
            m.backward_error
        );
        // the reported residual is the real one
        let r = qep_residual(sys, m.lambda, &m.vector);
        assert!((r - m.residual_norm).abs() <= 1e-12 * r.max(1e-300) + 1e-300);
        assert!((m.damping_ratio + m.lambda.re / m.lambda.norm()).abs() < 1e-14);
        assert_eq!(m.kind, ModeKind::Oscillatory);
    }
    // nothing below the largest reported |λ − σ| was missed
    let radius = out.info.completeness.search_radius;
    let inside = dense
        .iter()
        .filter(|l| l.im >= 0.0 && (*l - out.info.shift).norm() < radius * (1.0 - 1e-9))
        .count();
    assert!(
        inside < n_modes,
        "dense has {inside} eigenvalues strictly inside the search disk"
    );
}

#[test]
fn undamped_grid_matches_dense_linearization() {
    let sys = grid(12, 10, Damping::None, true, 1); // n = 240
    check_against_dense(&sys, 20, 1e-9);
}

#[test]
fn nonproportional_damping_matches_dense_linearization_n500() {
    let sys = grid(25, 10, Damping::Discrete(0.02, 2e-5), true, 2); // n = 500
    check_against_dense(&sys, 20, 1e-9);
}

#[test]
fn restarts_small_basis_still_converge_to_the_same_modes() {
    let sys = grid(15, 10, Damping::Discrete(0.05, 1e-5), true, 3); // n = 300
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 12,
            max_dim: Some(30),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.info.status, QepStatus::Converged);
    assert!(out.info.restarts > 0, "the small basis must force restarts");
    assert!(
        out.info.max_rank <= 32,
        "second-order basis rank {}",
        out.info.max_rank
    );
    let dense = dense_qep_eigenvalues(&sys);
    let want = nearest(&dense, out.info.shift, 12);
    for m in &out.modes {
        let ok = want
            .iter()
            .any(|l| (l - m.lambda).norm() < 1e-9 * m.lambda.norm());
        assert!(ok, "{} not among the 12 nearest", m.lambda);
    }
}

#[test]
fn rayleigh_damping_keeps_undamped_frequencies_and_sturm_counts_agree() {
    // D = αM + βK: |λ_i| = ω_i exactly and ζ_i = α/(2ω_i) + βω_i/2
    let (alpha, beta) = (0.3, 2e-4);
    let sys = grid(10, 8, Damping::Rayleigh(alpha, beta), true, 4);
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 15,
            ..Default::default()
        },
    )
    .unwrap();
    let w = dense_undamped(&sys);
    for (m, wi) in out.modes.iter().zip(&w) {
        assert!(
            (m.omega - wi).abs() < 1e-9 * wi,
            "omega {} vs undamped {}",
            m.omega,
            wi
        );
        let zeta = alpha / (2.0 * wi) + beta * wi / 2.0;
        assert!(
            (m.damping_ratio - zeta).abs() < 1e-9,
            "zeta {} vs {}",
            m.damping_ratio,
            zeta
        );
    }
    let c = &out.info.completeness;
    assert_eq!(c.consistent, Some(true), "{}", c.statement);
    assert_eq!(
        c.undamped_below.unwrap(),
        w.iter().filter(|&&x| x < c.cut).count()
    );
}

#[test]
fn free_floating_structure_uses_a_positive_shift_and_finds_rigid_modes() {
    // no grounding springs: 3 rigid-body modes (2 translations, 1 rotation)
    let sys = grid(8, 5, Damping::Discrete(0.0, 1e-4), false, 5);
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 10,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(out.info.shift > 0.0);
    let dense = dense_qep_eigenvalues(&sys);
    let flexible: Vec<_> = out.modes.iter().filter(|m| m.omega > 1e-3).collect();
    assert!(!flexible.is_empty());
    let rigid = out.modes.len() - flexible.len();
    assert!(rigid >= 3, "{rigid} rigid-body modes found");
    for m in flexible {
        let err = dense
            .iter()
            .map(|l| (l - m.lambda).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(err < 1e-8 * m.omega, "{} off by {err:e}", m.lambda);
    }
    // the cross-check's disk |λ| < r lies inside the searched one, and the
    // count of QEP eigenvalues in it is the dense linearization's count
    let c = &out.info.completeness;
    assert!(c.cut > 0.0, "{}", c.statement);
    assert!(
        c.cut <= c.search_radius - out.info.shift.abs(),
        "cut {} outside the searched disk: {}",
        c.cut,
        c.statement
    );
    let dense_below = dense.iter().filter(|l| l.norm() < c.cut).count();
    assert_eq!(c.eigenvalues_below, dense_below, "{}", c.statement);
}

#[test]
fn a_shift_inside_the_band_finds_the_modes_around_it() {
    let sys = grid(12, 8, Damping::Discrete(0.02, 1e-5), true, 6);
    let dense = dense_qep_eigenvalues(&sys);
    let mut upper: Vec<c64> = dense.iter().copied().filter(|l| l.im > 0.0).collect();
    upper.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
    let sigma = -upper[40].norm() * 0.01; // real shift; modes nearest it are still the lowest
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 8,
            shift: Some(sigma),
            ..Default::default()
        },
    )
    .unwrap();
    let want = nearest(&dense, sigma, 8);
    for m in &out.modes {
        assert!(want
            .iter()
            .any(|l| (l - m.lambda).norm() < 1e-9 * m.lambda.norm()));
    }
}

/// The upper size, 2,000 DOF, with its dense reference computed
/// block by block: eight decoupled non-proportionally damped grids of 250
/// DOF (different springs, masses and dashpots), assembled into ONE sparse
/// 2,000-DOF system. The solver sees a single matrix with eight interleaved
/// spectra; the dense eigenvalues of its 4,000×4,000 linearization are
/// exactly the union of the eight 500×500 ones (block-diagonal
/// linearization), which keeps the reference at a second instead of the
/// minutes of one 4,000×4,000 nonsymmetric eigensolve.
#[test]
fn block_diagonal_2000_dof_matches_dense_linearization_blockwise() {
    use dashpot_core::{sparse, DofMap, SecondOrderSystem};
    let blocks: Vec<SecondOrderSystem> = (0..8)
        .map(|b| {
            let d = Damping::Discrete(0.01 + 0.005 * b as f64, 1e-5 * (1 + b) as f64);
            grid(25, 5, d, true, 100 + b as u64)
        })
        .collect();
    let n: usize = blocks.iter().map(|s| s.n()).sum();
    assert_eq!(n, 2000);
    let stack = |pick: fn(&SecondOrderSystem) -> &dashpot_core::SparseMat| {
        let mut t = Vec::new();
        let mut off = 0;
        for s in &blocks {
            t.extend(sparse::entries(pick(s)).map(|(i, j, v)| (i + off, j + off, v)));
            off += s.n();
        }
        sparse::from_triplets(n, n, &t)
    };
    let sys = SecondOrderSystem::new(
        DofMap::scalar_chain(n),
        stack(|s| &s.M),
        stack(|s| &s.D),
        stack(|s| &s.K),
    );
    let dense: Vec<c64> = blocks.iter().flat_map(dense_qep_eigenvalues).collect();
    assert_eq!(dense.len(), 2 * n);
    check_against(&sys, &dense, 20, 1e-9);
}

/// The upper size with one coupled 2,000-DOF grid: its 4,000×4,000
/// dense reference eigensolve takes 5 minutes in the test profile on the
/// 2-core box (measured: passes, 319 s under load ~10), so it is opt-in:
/// `cargo test --test frequency_qep -- --ignored`. The block-diagonal test
/// above covers the size in the default run.
#[test]
#[ignore]
fn nonproportional_damping_matches_dense_linearization_n2000() {
    let sys = grid(50, 20, Damping::Discrete(0.02, 2e-5), true, 7); // n = 2000
    check_against_dense(&sys, 20, 1e-9);
}

/// A bare free-free truss-frame backbone (4 bays, 120 DOF) with Rayleigh
/// damping `alpha M + beta K`.
fn free_backbone(alpha: f64, beta: f64) -> (dashpot_fem::Mesh, dashpot_core::SecondOrderSystem) {
    let spec = format!(
        "mass = \"consistent\"\n[rayleigh]\nalpha = {alpha:e}\nbeta = {beta:e}\n\
         [station]\nbays = 4\nbay_length = 2.5\nwidth = 2.5\nrefine = 1\n"
    );
    let mesh = dashpot_fem::spec::parse_spec(&spec, "free_backbone.toml").unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    (mesh, sys)
}

/// The geometry's rigid motions accepted as null vectors of `sys.K` (and
/// extended over trailing controller DOFs), as `dashpot modes --damped`
/// takes them.
fn rigid_null_vectors(
    mesh: &dashpot_fem::Mesh,
    plant: &dashpot_core::SecondOrderSystem,
    sys: &dashpot_core::SecondOrderSystem,
) -> Vec<Vec<f64>> {
    dashpot_cli::commands::damped::rigid_null_vectors(mesh, &plant.dofs, sys).unwrap()
}

/// Checks a deflated run against the dense eigenvalues of the
/// linearization: every elastic (and Krylov-found) eigenvalue is a dense
/// one to `1e-8`, no mode has `Re λ > 0`, every backward error is small, and
/// the dense spectrum has as many eigenvalues near each rigid pole as the
/// run reports there. Returns the modes.
fn check_deflated(
    sys: &dashpot_core::SecondOrderSystem,
    rigid: Vec<Vec<f64>>,
    n_modes: usize,
) -> dashpot_frequency::QepResult {
    let out = damped_modes(
        sys,
        &QepParams {
            n_modes,
            rigid_body: rigid,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.info.status, QepStatus::Converged, "{:?}", out.info);
    assert_eq!(out.modes.len(), n_modes);
    let dense = dense_qep_eigenvalues(sys);
    let scale = dense.iter().map(|l| l.norm()).fold(0.0, f64::max);
    for (i, m) in out.modes.iter().enumerate() {
        assert!(
            m.real <= 1e-12 * m.omega,
            "mode {i}: spurious Re λ = {:e} > 0 ({})",
            m.real,
            m.lambda
        );
        assert!(
            m.backward_error < 1e-11,
            "mode {i} ({}) backward error {:e}",
            m.lambda,
            m.backward_error
        );
        let r = qep_residual(sys, m.lambda, &m.vector);
        assert!((r - m.residual_norm).abs() <= 1e-12 * (1.0 + r));
        if m.lambda.norm() == 0.0 {
            // the dense λ = 0 cluster: rounding-level, not resolved better
            // than about sqrt(ε)·scale by the dense solver
            continue;
        }
        let err = dense
            .iter()
            .map(|l| (l - m.lambda).norm())
            .fold(f64::INFINITY, f64::min);
        // a sixfold rigid pole (−α) is resolved by the dense solver only to
        // ~1e-8 here (measured 9.2e-9 at −0.05); ours is exact to rounding
        // (checked by the callers against the closed form)
        let tol = if m.rigid_body {
            1e-7 * m.lambda.norm().max(1.0)
        } else {
            1e-8 * m.lambda.norm()
        };
        assert!(
            err < tol,
            "mode {i}: lambda {} off dense by {err:e}",
            m.lambda
        );
    }
    // nothing skipped: the dense eigenvalues (Im λ ≥ 0) outside the zero
    // cluster and inside the claimed search disk |λ − σ| < radius are as
    // many as the reported ones there
    let zero_cut = 1e-5 * scale.sqrt();
    let sigma = out.info.shift;
    let radius = out.info.completeness.search_radius * 0.999;
    let inside = |l: c64| l.im >= 0.0 && l.norm() > zero_cut && (l - sigma).norm() < radius;
    // (the dense solver may split a multiple real eigenvalue into a pair
    // λ ± iδ with δ ~ 1e-8 |λ|: both count, as the real eigenvalues they are)
    let dense_inside: Vec<c64> = dense
        .iter()
        .map(|l| {
            if l.im.abs() < 1e-6 * l.norm() {
                c64::new(l.re, 0.0)
            } else {
                *l
            }
        })
        .filter(|l| inside(*l))
        .collect();
    let ours_inside: Vec<c64> = out
        .modes
        .iter()
        .map(|m| m.lambda)
        .filter(|l| inside(*l))
        .collect();
    assert_eq!(
        dense_inside.len(),
        ours_inside.len(),
        "modes skipped in |λ − {sigma}| < {radius}: dense {dense_inside:?}, ours {ours_inside:?}"
    );
    // the dense solver sees the deflated zeros as a cluster at rounding level
    let zeros = out.modes.iter().filter(|m| m.lambda.norm() == 0.0).count();
    let double = out.info.deflation.as_ref().is_some_and(|d| !d.coupled)
        && out
            .modes
            .iter()
            .filter(|m| m.rigid_body)
            .all(|m| m.lambda.norm() == 0.0);
    let dense_zeros = dense
        .iter()
        .filter(|l| l.norm() < 1e-5 * scale.sqrt())
        .count();
    assert_eq!(dense_zeros, if double { 2 * zeros } else { zeros });
    out
}

/// Free-free backbone with the station controller's pattern (at both end
/// faces: an absorber on every port, 56 N s/m from the absorber mass and
/// 200 N s/m from the port to virtual ground): the dashpots to ground
/// couple the rigid motions to the elastic ones. λ = 0 is deflated six
/// times exactly, the six damped partners and the elastic modes come from
/// the deflated Krylov iteration and match the dense eigenvalues, and no
/// mode has a positive real part.
#[test]
fn free_free_closed_loop_deflates_rigid_motions_without_spurious_unstable_poles() {
    use dashpot_control::instrument::{instrument, DofRef};
    use dashpot_control::network::Network;
    use dashpot_core::Direction;
    let (mesh, plant) = free_backbone(0.0, 1e-4);
    let mut net = Network::default();
    for set in ["backbone_end_a", "backbone_end_b"] {
        for &i in &mesh.node_sets[set] {
            for d in [Direction::Ux, Direction::Uy, Direction::Uz] {
                let name = format!("{set}.{}.{d}", mesh.nodes[i].id);
                let dof = DofRef::node(mesh.nodes[i].id, d);
                net.add_absorber_port(&name, dof, 100.0, 355.0, 56.0, 200.0);
            }
        }
    }
    let r = net.realize().unwrap();
    let inst = instrument(&plant, &r.sensors, &r.actuators).unwrap();
    let closed = dashpot_control::close_loop(&inst, &r.controller).unwrap();
    assert_eq!(closed.n(), 144);
    let rigid = rigid_null_vectors(&mesh, &inst, &closed);
    assert_eq!(rigid.len(), 6);
    let out = check_deflated(&closed, rigid, 24);
    let d = out.info.deflation.as_ref().unwrap();
    assert!(d.coupled && d.motions == 6, "{d:?}");
    assert!(d.stiffness_residual < 1e-12, "{d:?}");
    let zeros: Vec<_> = out
        .modes
        .iter()
        .filter(|m| m.lambda.norm() == 0.0)
        .collect();
    assert_eq!(zeros.len(), 6);
    assert!(zeros
        .iter()
        .all(|m| m.rigid_body && m.backward_error < 1e-14));
    // the damped partners within reach (the three translations, decaying
    // at ≈ 1.12 1/s through the dashpots to ground): real, negative, mostly
    // rigid, found by the Krylov iteration (checked against dense above)
    let partners: Vec<_> = out
        .modes
        .iter()
        .filter(|m| m.rigid_body && m.lambda.norm() > 0.0)
        .collect();
    assert_eq!(partners.len(), 3);
    assert!(partners
        .iter()
        .all(|m| m.lambda.im == 0.0 && m.lambda.re < 0.0 && m.rigid_fraction > 0.99));
}

/// Free-free backbone alone: with `D = αM + βK` the rigid poles are exactly
/// `λ = 0` and `λ = −α` (six each, from the projected problem on span(R));
/// with `α = 0` they are `λ = 0` twice, reported once per motion. The
/// elastic modes match the dense eigenvalues either way.
#[test]
fn rayleigh_damped_free_free_rigid_poles_are_zero_and_minus_alpha_exactly() {
    for alpha in [0.05, 0.0] {
        let (mesh, plant) = free_backbone(alpha, 1e-4);
        let rigid = rigid_null_vectors(&mesh, &plant, &plant);
        assert_eq!(rigid.len(), 6);
        let out = check_deflated(&plant, rigid, 20);
        let d = out.info.deflation.as_ref().unwrap();
        assert!(!d.coupled && d.motions == 6, "{d:?}");
        let rig: Vec<_> = out.modes.iter().filter(|m| m.rigid_body).collect();
        let zeros = rig.iter().filter(|m| m.lambda.norm() == 0.0).count();
        assert_eq!(zeros, 6, "alpha = {alpha}");
        let minus_alpha = rig
            .iter()
            .filter(|m| m.lambda.norm() > 0.0)
            .filter(|m| (m.lambda.re + alpha).abs() <= 1e-11 * alpha && m.lambda.im == 0.0)
            .count();
        assert_eq!(
            minus_alpha,
            if alpha > 0.0 { 6 } else { 0 },
            "alpha = {alpha}"
        );
        assert_eq!(rig.len(), zeros + minus_alpha);
        // and no elastic mode is taken for a rigid one
        assert!(out
            .modes
            .iter()
            .filter(|m| !m.rigid_body)
            .all(|m| m.omega > 1.0));
    }
}

#[test]
fn overdamped_modes_straddle_their_undamped_circle_and_the_cross_check_allows_for_them() {
    // D = αM with α large enough that the lowest modes are overdamped:
    // ζ_i = α/(2ω_i) > 1 for ω_i < α/2. Each such mode gives two real
    // eigenvalues with λ₁λ₂ = ω_i², one on either side of |λ| = ω_i, so the
    // count inside the cut is no longer 2 per undamped frequency
    let probe = grid(10, 8, Damping::Rayleigh(0.0, 0.0), true, 4);
    let w = dense_undamped(&probe);
    let alpha = 3.0 * w[2];
    let sys = grid(10, 8, Damping::Rayleigh(alpha, 0.0), true, 4);
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 12,
            ..Default::default()
        },
    )
    .unwrap();
    let c = &out.info.completeness;
    assert!(c.cut > 0.0, "{}", c.statement);
    let dense = dense_qep_eigenvalues(&sys);
    let inside: Vec<&c64> = dense.iter().filter(|l| l.norm() < c.cut).collect();
    let real_inside = inside
        .iter()
        .filter(|l| l.im.abs() <= 1e-9 * l.norm())
        .count();
    assert_eq!(c.eigenvalues_below, inside.len(), "{}", c.statement);
    assert_eq!(c.real_below, real_inside, "{}", c.statement);
    assert!(
        c.real_below > 0,
        "the case must have overdamped eigenvalues inside: {}",
        c.statement
    );
    let u = c.undamped_below.unwrap();
    // a real partner outside the disk: two per undamped frequency fails
    assert_ne!(2 * u, c.eigenvalues_below, "{}", c.statement);
    assert_eq!(u, w.iter().filter(|&&x| x < c.cut).count());
    assert_eq!(c.consistent, Some(true), "{}", c.statement);
}
