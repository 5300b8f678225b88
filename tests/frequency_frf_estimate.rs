//! The direct FRF's per-point error estimate (`FrfInfo::error_estimate`,
//! one refinement solve `δ = P̂⁻¹(B − P X)`, read as `max |H δ| / |H|`)
//! against the TRUE error of the double-precision response, measured with
//! an extended-precision reference.
//!
//! The model is ill-conditioned the way the stations are: a chain of 100
//! masses joined by stiff springs `k_s` and held to ground by one soft
//! spring `k_g = 1` (contrast 10⁸ : 1 and 10⁶ : 1), stiffness-proportional
//! damping `D = βK` chosen so that the soft "rigid block on a spring" mode
//! has `ζ = βω₀/2 = 3·10⁻⁴` and `3·10⁻⁶` respectively. The stiff springs
//! carry the soft information in the low digits of numbers of size `k_s`:
//! forming `P(jω)` and factoring it perturbs that mode's `ω₀²` by a few
//! `ε k_s` (relative `ε k_s / k_g` times the chain's accumulation), so at
//! the resonance the response is only determined to about
//! `ε k_s / (2ζ k_g)` times that accumulation (measured: 3·10⁻⁴–3·10⁻³).
//!
//! The reference is an independent solve: a complex Thomas elimination of
//! the tridiagonal `P(jω)` in double-double arithmetic (TwoSum, TwoProd
//! with `f64::mul_add`, unit roundoff ≈ 10⁻³²), from the exact stored
//! `f64` entries of `K`, `M`, `D` and the `f64` frequency; its error is
//! ≈ 10⁻³² times the same amplification (≤ 10¹⁴ here), and it is checked
//! against the same elimination run from the other end of the chain.
//!
//! Both factorizations of the direct method are checked: the
//! complex-symmetric LDLᵀ and the pivoting LU it falls back to (whose
//! points get the same refinement step; with the LU on every point the
//! estimate tracks the true error within the same bounds). The LDLᵀ runs
//! twice: with one input (three outputs), where `δ` is solved for, and
//! with three inputs, where `H_out δ` is read as `Yᵀ(B − PX)` from
//! `Y = P̂⁻¹H_outᵀ` solved in the same block as `X`.
mod frequency_common;

use dashpot_core::sparse::{self, Pattern};
use dashpot_core::{DofMap, SecondOrderSystem};
use dashpot_frequency::frf::{direct_with, DirectSolver, Frf, FrfParams, Input, Output, Quantity};
use faer::c64;
use frequency_common::Lcg;

// ---------------------------------------------------------------------------
// double-double arithmetic (hi + lo, |lo| ≤ ulp(hi)/2)

#[derive(Clone, Copy, Debug)]
struct Dd {
    hi: f64,
    lo: f64,
}

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl Dd {
    const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };

    fn from(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }

    fn norm(hi: f64, lo: f64) -> Dd {
        let (hi, lo) = quick_two_sum(hi, lo);
        Dd { hi, lo }
    }

    fn add(self, y: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, y.hi);
        let (t, f) = two_sum(self.lo, y.lo);
        let (s, e) = quick_two_sum(s, e + t);
        Dd::norm(s, e + f)
    }

    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }

    fn sub(self, y: Dd) -> Dd {
        self.add(y.neg())
    }

    fn mul(self, y: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, y.hi);
        Dd::norm(p, e + (self.hi * y.lo + self.lo * y.hi))
    }

    fn div(self, y: Dd) -> Dd {
        let q1 = self.hi / y.hi;
        let r = self.sub(y.mul(Dd::from(q1)));
        let q2 = r.hi / y.hi;
        let r = r.sub(y.mul(Dd::from(q2)));
        let q3 = r.hi / y.hi;
        let (q, e) = quick_two_sum(q1, q2);
        Dd { hi: q, lo: e }.add(Dd::from(q3))
    }

    fn to_f64(self) -> f64 {
        self.hi + self.lo
    }
}

/// A complex number in double-double.
#[derive(Clone, Copy, Debug)]
struct Cdd {
    re: Dd,
    im: Dd,
}

impl Cdd {
    const ZERO: Cdd = Cdd {
        re: Dd::ZERO,
        im: Dd::ZERO,
    };

    fn add(self, w: Cdd) -> Cdd {
        Cdd {
            re: self.re.add(w.re),
            im: self.im.add(w.im),
        }
    }

    fn sub(self, w: Cdd) -> Cdd {
        Cdd {
            re: self.re.sub(w.re),
            im: self.im.sub(w.im),
        }
    }

    fn mul(self, w: Cdd) -> Cdd {
        Cdd {
            re: self.re.mul(w.re).sub(self.im.mul(w.im)),
            im: self.re.mul(w.im).add(self.im.mul(w.re)),
        }
    }

    fn div(self, w: Cdd) -> Cdd {
        let den = w.re.mul(w.re).add(w.im.mul(w.im));
        let num = Cdd {
            re: self.re.mul(w.re).add(self.im.mul(w.im)),
            im: self.im.mul(w.re).sub(self.re.mul(w.im)),
        };
        Cdd {
            re: num.re.div(den),
            im: num.im.div(den),
        }
    }

    fn to_c64(self) -> c64 {
        c64::new(self.re.to_f64(), self.im.to_f64())
    }
}

// ---------------------------------------------------------------------------
// the model and its reference

/// `n` masses `m_i ∈ [1, 1.5)` in a line; mass 0 on a soft spring `k_g`
/// to ground, neighbours joined by stiff springs `k_s (1 + U[0, 0.5))`;
/// `D = βK`. Tridiagonal `K`, `D`; diagonal `M`.
fn soft_stiff_chain(n: usize, k_g: f64, k_s: f64, beta: f64) -> SecondOrderSystem {
    let mut rng = Lcg(5);
    let blocks: Vec<[usize; 2]> = (0..n - 1).map(|i| [i, i + 1]).collect();
    let pattern = Pattern::from_blocks(n, blocks.iter().map(|b| &b[..]));
    let mut kt = vec![(0, 0, k_g)];
    for i in 0..n - 1 {
        let k = k_s * (1.0 + 0.5 * rng.next());
        kt.extend([(i, i, k), (i + 1, i + 1, k), (i, i + 1, -k), (i + 1, i, -k)]);
    }
    let mt: Vec<(usize, usize, f64)> = (0..n).map(|i| (i, i, 1.0 + 0.5 * rng.next())).collect();
    let k = pattern.assemble(kt);
    let m = pattern.assemble(mt);
    let d = sparse::linear_combination(&[(beta, &k)]);
    SecondOrderSystem::new(DofMap::scalar_chain(n), m, d, k)
}

/// The stored tridiagonal `P(jω) = K − ω²M + jωD` in double-double:
/// diagonal `a` and super-diagonal `b`, formed exactly from the `f64`
/// entries (each product and sum carried to ≈ 10⁻³²).
fn tridiagonal_pencil(sys: &SecondOrderSystem, w: f64) -> (Vec<Cdd>, Vec<Cdd>) {
    let n = sys.n();
    let (mut a, mut b) = (vec![Cdd::ZERO; n], vec![Cdd::ZERO; n - 1]);
    let w = Dd::from(w);
    let w2 = w.mul(w);
    let mut put = |i: usize, j: usize, z: Cdd| {
        if i == j {
            a[i] = a[i].add(z);
        } else if j == i + 1 {
            b[i] = b[i].add(z);
        } else {
            // symmetric: the lower entry must equal the upper one
            assert!(i == j + 1, "not tridiagonal: ({i}, {j})");
        }
    };
    for (i, j, v) in sparse::entries(&sys.K) {
        put(
            i,
            j,
            Cdd {
                re: Dd::from(v),
                im: Dd::ZERO,
            },
        );
    }
    for (i, j, v) in sparse::entries(&sys.M) {
        put(
            i,
            j,
            Cdd {
                re: w2.mul(Dd::from(v)).neg(),
                im: Dd::ZERO,
            },
        );
    }
    for (i, j, v) in sparse::entries(&sys.D) {
        put(
            i,
            j,
            Cdd {
                re: Dd::ZERO,
                im: w.mul(Dd::from(v)),
            },
        );
    }
    (a, b)
}

/// `P x = f` for a complex-symmetric tridiagonal `P` (diagonal `a`,
/// off-diagonal `b`) by Thomas elimination in double-double, from the top
/// (`reverse = false`) or from the bottom of the chain.
fn thomas(a: &[Cdd], b: &[Cdd], f: &[Cdd], reverse: bool) -> Vec<Cdd> {
    let n = a.len();
    // index maps so that one loop does both directions
    let at = |i: usize| if reverse { n - 1 - i } else { i };
    // off-diagonal between (permuted) rows i and i+1
    let off = |i: usize| if reverse { b[n - 2 - i] } else { b[i] };
    let mut d = vec![Cdd::ZERO; n];
    let mut y = vec![Cdd::ZERO; n];
    d[0] = a[at(0)];
    y[0] = f[at(0)];
    for i in 1..n {
        let l = off(i - 1).div(d[i - 1]);
        d[i] = a[at(i)].sub(l.mul(off(i - 1)));
        y[i] = f[at(i)].sub(l.mul(y[i - 1]));
    }
    let mut x = vec![Cdd::ZERO; n];
    x[n - 1] = y[n - 1].div(d[n - 1]);
    for i in (0..n - 1).rev() {
        x[i] = y[i].sub(off(i).mul(x[i + 1])).div(d[i]);
    }
    let mut out = vec![Cdd::ZERO; n];
    for i in 0..n {
        out[at(i)] = x[i];
    }
    out
}

/// The response to a unit force at DOF `inp`, eliminated from both ends
/// (top-down, bottom-up), rounded to `c64`.
fn reference(sys: &SecondOrderSystem, w: f64, inp: usize) -> (Vec<c64>, Vec<c64>) {
    let (a, b) = tridiagonal_pencil(sys, w);
    let mut f = vec![Cdd::ZERO; sys.n()];
    f[inp] = Cdd {
        re: Dd::from(1.0),
        im: Dd::ZERO,
    };
    let round = |x: Vec<Cdd>| x.into_iter().map(Cdd::to_c64).collect::<Vec<_>>();
    (
        round(thomas(&a, &b, &f, false)),
        round(thomas(&a, &b, &f, true)),
    )
}

/// Where the reference `|x_out|` peaks near `w0` (ternary search over
/// `w0 (1 ± 50ζ)`, which holds one isolated resonance).
fn reference_peak(sys: &SecondOrderSystem, w0: f64, zeta: f64, inp: usize, out: usize) -> f64 {
    let mag = |w: f64| reference(sys, w, inp).0[out].norm();
    let (mut lo, mut hi) = (w0 * (1.0 - 50.0 * zeta), w0 * (1.0 + 50.0 * zeta));
    for _ in 0..100 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if mag(m1) < mag(m2) {
            lo = m1;
        } else {
            hi = m2;
        }
    }
    0.5 * (lo + hi)
}

/// `max_{o,i} |H_oi − H_oi^ref| / |H_oi^ref|` at frequency index `f`
/// (`reference[i]`: the response to input `i`).
fn true_error(h: &Frf, f: usize, reference: &[Vec<c64>], outs: &[usize]) -> f64 {
    let mut worst = 0.0f64;
    for (i, r) in reference.iter().enumerate() {
        for (o, &dof) in outs.iter().enumerate() {
            worst = worst.max((h.get(f, o, i) - r[dof]).norm() / r[dof].norm());
        }
    }
    worst
}

/// Points of the grid, in this order: [`BAND`] around the peak (index
/// [`PEAK`] is the peak), [`OFF`] multiples of ω₀, [`GOOD`] multiples of
/// the stiff band's top.
const BAND: [f64; 11] = [-5.0, -2.0, -1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0, 2.0, 5.0];
const PEAK: usize = 5;
const OFF: [f64; 3] = [0.01, 0.3, 30.0];
const GOOD: [f64; 2] = [0.5, 3.0];

/// The checks on `(true error, estimate)` per point (module docs and the
/// test's for the bounds); `Err` names the first that fails.
fn verdict(errors: &[(f64, f64)]) -> Result<(), String> {
    let tracks = |(t, e): (f64, f64)| t / 10.0 <= e && e <= 100.0 * t + 1e-12;
    // the peak: wrong in double precision, and the estimate says so
    let (t, e) = errors[PEAK];
    if t <= 1e-6 {
        return Err(format!("peak: true error only {t:e}"));
    }
    if !tracks((t, e)) {
        return Err(format!("peak: true {t:e}, estimate {e:e}"));
    }
    // over the band, the largest against the largest
    let band = &errors[..BAND.len()];
    let band_true = band.iter().map(|x| x.0).fold(0.0, f64::max);
    let band_est = band.iter().map(|x| x.1).fold(0.0, f64::max);
    if !(0.25..=4.0).contains(&(band_est / band_true)) {
        return Err(format!("band: estimate {band_est:e} vs true {band_true:e}"));
    }
    // off the resonance: the quasi-static rounding floor and above it
    for (k, &(t, e)) in errors[BAND.len()..][..OFF.len()].iter().enumerate() {
        if !tracks((t, e)) {
            return Err(format!("{} w0: true {t:e}, estimate {e:e}", OFF[k]));
        }
    }
    // well conditioned: right to rounding, and the estimate says so
    for (k, &(t, e)) in errors[BAND.len() + OFF.len()..].iter().enumerate() {
        if !(t < 1e-12 && e < 1e-12) {
            return Err(format!("{} w_top: true {t:e}, estimate {e:e}", GOOD[k]));
        }
    }
    Ok(())
}

/// The estimate follows the true error where the double-precision answer
/// is wrong (at the soft resonance, and on the quasi-static rounding floor
/// below it), and stays at rounding level where the answer is right; the
/// same checks reject an estimate that is always 0, always tiny, or always
/// large.
///
/// Bounds, from measurements of these two models and of the same models
/// with 29 other seeds each (11 points within ±5ζ of the peak, 4 off it):
/// - estimate / true error at one point: median 1.0; 0.29–5.8 at the
///   peak, 0.16–21 at the off-resonance points. It is not a bound either
///   way: it misses the rounding of forming `P(jω)` (not in the residual),
///   and a true error that happens to cancel makes it look large (0.09–110×
///   at single band points, which is why the band is checked by its
///   maximum). Asserted: `true/10 ≤ estimate ≤ 100·true + 1e-12` at the
///   peak and at the off-resonance points.
/// - band maximum of the estimate / band maximum of the true error:
///   0.57–2.4 (k_s/k_g = 10⁸), 0.86–1.27 (10⁶). Asserted: within [1/4, 4].
/// - the true error at the peak: 10⁻⁴–4·10⁻³. Asserted: > 10⁻⁶.
/// - between and above the stiff modes, true error and estimate are both
///   ≤ 3·10⁻¹⁴. Asserted: both < 10⁻¹².
#[test]
fn error_estimate_tracks_the_true_error_of_an_ill_conditioned_resonance() {
    let n = 100;
    let k_g = 1.0;
    // (stiff/soft contrast, ζ of the soft mode): ε k_s / (2ζ k_g) ≈ 10⁻⁵
    // in both, times the chain's accumulation
    for (contrast, zeta) in [(1e8, 3e-4), (1e6, 3e-6)] {
        let k_s = contrast * k_g;
        // the soft mode: the whole chain as a rigid block on k_g
        let mass: f64 = sparse::entries(&soft_stiff_chain(n, k_g, k_s, 0.0).M)
            .map(|e| e.2)
            .sum();
        let w0 = (k_g / mass).sqrt();
        let sys = soft_stiff_chain(n, k_g, k_s, 2.0 * zeta / w0);
        let (inp, outs) = (n - 1, [n - 1, 0, n / 2]);
        let wp = reference_peak(&sys, w0, zeta, inp, n - 1);
        // the highest stiff mode is below 2 sqrt(max k / min m)
        let w_top = 2.0 * (1.5 * k_s).sqrt();
        let omegas: Vec<f64> = BAND
            .iter()
            .map(|t| wp * (1.0 + t * zeta))
            .chain(OFF.iter().map(|c| c * w0))
            .chain(GOOD.iter().map(|c| c * w_top))
            .collect();
        // one input and three outputs: the LDLᵀ path solves again for
        // δ; three inputs: it solves for Y = P̂⁻¹H_outᵀ with X and reads
        // H_out δ as Yᵀ(B − PX)
        for (ins, solver) in [
            (vec![inp], DirectSolver::Ldlt),
            (vec![inp, 0, n / 2], DirectSolver::Ldlt),
            (vec![inp], DirectSolver::Lu),
        ] {
            let params = FrfParams {
                inputs: ins.iter().map(|&i| Input::Dof(i)).collect(),
                outputs: outs
                    .iter()
                    .map(|&o| Output::Dof(o, Quantity::Displacement))
                    .collect(),
                omegas: omegas.clone(),
            };
            let h = direct_with(&sys, &params, solver).unwrap();
            let lu_points = if solver == DirectSolver::Lu {
                omegas.len()
            } else {
                0
            };
            assert_eq!(h.info.lu_fallbacks, lu_points, "{:?}", h.info);
            let mut errors = Vec::new();
            for (f, &w) in omegas.iter().enumerate() {
                let mut refs = Vec::new();
                for &i in &ins {
                    let (top_down, bottom_up) = reference(&sys, w, i);
                    // the reference is determined: the other elimination order agrees
                    for &d in &outs {
                        let dev = (top_down[d] - bottom_up[d]).norm() / top_down[d].norm();
                        assert!(dev < 1e-14, "reference at {w}: orders differ by {dev:e}");
                    }
                    refs.push(top_down);
                }
                let t = true_error(&h, f, &refs, &outs);
                let e = h.info.error_estimate[f];
                eprintln!("{solver:?} k_s/k_g {contrast:e}, zeta {zeta:e}: omega {w:.9e}: true {t:.2e}, estimate {e:.2e}");
                errors.push((t, e));
            }
            let case = format!(
                "{solver:?}, inputs {ins:?}: k_s/k_g = {contrast:e}, zeta = {zeta:e}, peak at {wp} rad/s"
            );
            if let Err(why) = verdict(&errors) {
                panic!("{case}: {why}");
            }
            // the checks can fail: an estimate that is always 0, always tiny or
            // always "not determined" does not pass them
            for fake in [0.0, 1e-13, 1e-3, 1.0] {
                let faked: Vec<(f64, f64)> = errors.iter().map(|&(t, _)| (t, fake)).collect();
                assert!(
                    verdict(&faked).is_err(),
                    "{case}: a constant estimate {fake:e} passes"
                );
            }
        }
    }
}
