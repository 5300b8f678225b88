//! Paper Examples 1 and 4: closed-loop poles from the QEP solver equal the
//! roots of det(λ²Mt + λDt + Kt) (a quartic, solved by the eigenvalues of
//! its companion matrix); the large-kc limits Eq. 33 (ωn → sqrt(k/(m+mc)))
//! and Eq. 35 (ζ → dc / (2 sqrt(k (m+mc)))).
mod frequency_common;

use dashpot_core::sparse::Pattern;
use dashpot_core::{DofMap, SecondOrderSystem};
use dashpot_frequency::qep::{damped_modes, QepParams};
use faer::c64;
use frequency_common::roots;

fn two_dof(m: [[f64; 2]; 2], d: [[f64; 2]; 2], k: [[f64; 2]; 2]) -> SecondOrderSystem {
    let p = Pattern::from_blocks(2, [[0usize, 1]].iter().map(|b| &b[..]));
    let mk =
        |a: [[f64; 2]; 2]| p.assemble((0..2).flat_map(|i| (0..2).map(move |j| (i, j, a[i][j]))));
    SecondOrderSystem::new(DofMap::scalar_chain(2), mk(m), mk(d), mk(k))
}

/// Coefficients (highest first) of det(λ²M + λD + K) for 2×2 matrices.
fn char_poly(m: [[f64; 2]; 2], d: [[f64; 2]; 2], k: [[f64; 2]; 2]) -> [f64; 5] {
    // entries are quadratics a2 λ² + a1 λ + a0
    let q = |i: usize, j: usize| [m[i][j], d[i][j], k[i][j]];
    let mul = |a: [f64; 3], b: [f64; 3]| {
        let mut r = [0.0; 5];
        for (p, x) in a.iter().enumerate() {
            for (s, y) in b.iter().enumerate() {
                r[p + s] += x * y;
            }
        }
        r
    };
    let a = mul(q(0, 0), q(1, 1));
    let b = mul(q(0, 1), q(1, 0));
    [
        a[0] - b[0],
        a[1] - b[1],
        a[2] - b[2],
        a[3] - b[3],
        a[4] - b[4],
    ]
}

fn check_poles(m: [[f64; 2]; 2], d: [[f64; 2]; 2], k: [[f64; 2]; 2]) {
    let sys = two_dof(m, d, k);
    let out = damped_modes(
        &sys,
        &QepParams {
            n_modes: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let r = roots(&char_poly(m, d, k));
    let mut found: Vec<c64> = Vec::new();
    for md in &out.modes {
        found.push(md.lambda);
        if md.lambda.im != 0.0 {
            found.push(md.lambda.conj());
        }
    }
    // every root is a computed pole and vice versa
    for root in &r {
        let e = found
            .iter()
            .map(|l| (l - root).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            e <= 1e-9 * root.norm().max(1.0),
            "root {root} not found (closest {e:e}); poles {found:?}"
        );
    }
    for l in &found {
        let e = r
            .iter()
            .map(|x| (l - x).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(e <= 1e-9 * l.norm().max(1.0), "pole {l} is not a root");
    }
    // asymptotic stability for dc > 0 (Eq. 12 with SPD matrices)
    if d[1][1] > 0.0 {
        assert!(found.iter().all(|l| l.re < 0.0), "{found:?}");
    }
}

#[test]
fn example1_poles_are_roots_of_the_characteristic_quartic() {
    for &(m, k, mc, kc, dc) in &[
        (1.0, 1.0, 0.1, 0.2, 0.05),
        (2.0, 8.0, 0.5, 3.0, 0.7),
        (1.0, 100.0, 0.05, 4.5, 0.3),
    ] {
        check_poles(
            [[m, 0.0], [0.0, mc]],
            [[0.0, 0.0], [0.0, dc]],
            [[k + kc, -kc], [-kc, kc]],
        );
    }
}

#[test]
fn example4_poles_are_roots_of_the_characteristic_quartic() {
    // acceleration feedback: Mt = [[m+mc, mc], [mc, mc]], Dt = diag(0, dc), Kt = diag(k, kc)
    for &(m, k, mc, kc, dc) in &[(1.0, 1.0, 0.1, 0.2, 0.05), (3.0, 12.0, 0.6, 1.0, 0.4)] {
        check_poles(
            [[m + mc, mc], [mc, mc]],
            [[0.0, 0.0], [0.0, dc]],
            [[k, 0.0], [0.0, kc]],
        );
    }
}

#[test]
fn eq33_and_eq35_limits_for_stiff_virtual_spring() {
    let (m, k, mc, dc) = (1.0f64, 4.0f64, 0.25f64, 0.3f64);
    let wn = (k / (m + mc)).sqrt(); // Eq. 33
    let zeta = dc / (2.0 * (k * (m + mc)).sqrt()); // Eq. 35
    let mut prev = (f64::INFINITY, f64::INFINITY);
    for kc in [1e1, 1e2, 1e3, 1e4, 1e5] {
        let sys = two_dof(
            [[m, 0.0], [0.0, mc]],
            [[0.0, 0.0], [0.0, dc]],
            [[k + kc, -kc], [-kc, kc]],
        );
        let out = damped_modes(
            &sys,
            &QepParams {
                n_modes: 1,
                ..Default::default()
            },
        )
        .unwrap();
        let low = &out.modes[0];
        let err = (
            (low.omega - wn).abs() / wn,
            (low.damping_ratio - zeta).abs() / zeta,
        );
        // the errors fall monotonically (like 1/kc) towards the limits
        assert!(
            err.0 < prev.0 && err.1 < prev.1,
            "kc {kc}: {err:?} after {prev:?}"
        );
        prev = err;
    }
    assert!(prev.0 < 1e-4 && prev.1 < 1e-4, "{prev:?}");
}
