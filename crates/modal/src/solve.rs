//! The driver: shift selection, Lanczos runs, purification, Sturm-count
//! checks and spectrum slicing.
//!
//! For the `N` lowest modes: factor `K − σ₀M` at a shift below the
//! spectrum (negative for a free-floating body, so the factorization is
//! definite and the Sturm count at σ₀ is 0); run block Lanczos until `N`
//! eigenpairs plus one guard are locked; put a check point σ_c halfway in
//! the gap after the `N`-th (never inside a cluster); factor `K − σ_cM`.
//! Its negative-pivot count `S(σ_c) − S(σ₀)` is the exact number of
//! eigenvalues in `(σ₀, σ_c)`; if more than were found, search again
//! (fresh random block, the found ones deflated) until the counts agree.
//! Bands and long requests are sliced: a check point becomes the next
//! shift, so every factorization both proves the slice below it complete
//! and drives the next one.
use std::time::Instant;

use dashpot_core::SparseMat;
use faer::Mat;
use rayon::prelude::*;

use crate::dense::sym_gen_eig;
use crate::error::{ModalError, Result};
use crate::full;
use crate::kernels::{self, par_for, view, view_mut, NodeRuns, Operand, SplitMix64};
use crate::lanczos::{self, LanczosConfig, Locked, Stats};
use crate::operator::{ShiftInvert, ShiftedPencil};
use crate::params::{
    Completeness, Conditioning, ModalInfo, ModalParams, ModalResult, Mode, Timing,
};
use crate::progress::{ModalEvent, Sink};

/// Sturm re-searches allowed before giving up with
/// [`ModalError::Incomplete`].
const MAX_STURM_RETRIES: usize = 12;

/// Lanczos breakdowns (collapsed Krylov space) retried before giving up
/// with [`ModalError::Breakdown`].
const MAX_BREAKDOWNS: usize = 3;

/// The Lanczos basis keeps `want + min(want, BASIS_EXTRA) + 2b` vectors:
/// twice the wanted count for small requests, and no more than this many
/// spare ones for large ones, where the orthogonalization (quadratic in
/// the basis) outweighs the extra restarts (medium station, alternating
/// runs: `--count 40` 2.04/1.79 → 1.70/1.48 s, 60 2.53/2.91 → 2.10/2.41 s,
/// 80 4.49/5.03 → 4.10/4.06 s, 120 5.43/5.89 → 5.14/5.10 s; a limit of 20
/// was slower than 30 at 60).
const BASIS_EXTRA: usize = 30;

/// Shift placements from Ritz estimates ([`ModalParams::refine_shift`])
/// per solve.
const MAX_RESHIFTS: usize = 8;

/// The refined shift is `−RESHIFT_FRACTION · λ̃` (λ̃ the Ritz upper bound
/// of the last wanted eigenvalue).
const RESHIFT_FRACTION: f64 = 0.1;

/// The shift from a Sturm-proven bound τ ≥ λ_want is `−PROVEN_FRACTION · τ`
/// (τ overestimates λ_want by up to the count margin of
/// [`sturm_upper_bound`]; on the medium station σ from −0.36 down to
/// −0.06 all gave 16 block steps and one restart, −0.72 gave 21 and two).
const PROVEN_FRACTION: f64 = 0.03;

/// From this many DOFs on, the first Sturm count of the shift placement
/// and the factorization at the shift it would place run concurrently
/// (below, a factorization takes milliseconds).
const SPECULATE_MIN_N: usize = 20_000;

/// Band edges closer to zero than this many times the a-priori rounding
/// level of zero eigenvalues ([`zero_level_estimate`]) are moved out of
/// the noise ([`band_edges`]). On the small and medium stations the
/// estimate is 0.4 and 0.13 of the zero modes' measured rounding floor,
/// their largest zero eigenvalue 0.06 and 0.74 of it, and the first
/// flexible eigenvalue 3·10⁷ and 160 times it.
const ZERO_EDGE: f64 = 30.0;

/// A model is flagged ill-conditioned when its first flexible eigenvalue
/// is less than this many times the zero modes' rounding floor.
const ILL_CONDITIONED_RATIO: f64 = 10.0;

/// Solves `K φ = λ M φ` for the modes requested by `params`.
///
/// `K` symmetric positive semidefinite (singular for a free-floating
/// structure), `M` symmetric positive semidefinite (singular for lumped
/// frames: the infinite eigenvalues are excluded), both `n × n` with both
/// triangles stored. No dense `n × n` matrix is formed: the work is one
/// sparse LDLᵀ per shift, block triangular solves, `M` products and
/// tall-skinny dense products with the `n × O(N)` basis.
pub fn solve(K: &SparseMat, M: &SparseMat, params: &ModalParams) -> Result<ModalResult> {
    let t_total = Instant::now();
    crate::params::check_params(params).map_err(ModalError::Request)?;
    let sink = Sink::new(params.progress.clone());
    let n = K.nrows();
    // K and M with their node runs found once, for every block product
    let (k_ops, m_ops) = (NodeRuns::new(K), NodeRuns::new(M));
    tracing::debug!(
        "modal: block products read K in runs of {}, M in runs of {} (0: entry by entry)",
        k_ops.run_length(),
        m_ops.run_length()
    );
    // a Lanczos block holds at most one vector per DOF (the default of 6
    // on a 2-DOF model, or `--block 100000`, which would otherwise
    // allocate n × block buffers)
    let clamped;
    let params = if params.block > n {
        clamped = ModalParams {
            block: n.max(1),
            ..params.clone()
        };
        &clamped
    } else {
        params
    };
    let dk = dashpot_core::sparse::diagonal(K);
    let dm = dashpot_core::sparse::diagonal(M);
    let tr_m: f64 = dm.iter().sum();
    let tr_k: f64 = dk.iter().sum();
    if tr_m.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(ModalError::NoMass);
    }
    let scale = if tr_k > 0.0 { tr_k / tr_m } else { 1.0 };
    // eigenvalues below this need no accuracy relative to |λ| (Lanczos)
    let lambda_floor = params.auto_shift * scale;
    // M ⪰ 0: a zero diagonal entry is a zero row, so n minus their number
    // bounds rank(M), the number of finite eigenvalues
    let rank_bound = n - dm.iter().filter(|&&d| d == 0.0).count();
    let bracket = bracket_budget(n, &dk, &dm, K, M);
    sink.emit(&ModalEvent::Ordering { dof: n });
    let pencil = ShiftedPencil::new(K, M)?;
    let mut info = ModalInfo {
        dof: n,
        nnz_l: pencil.symbolic().nnz_l(),
        flops: pencil.symbolic().flops(),
        spectrum_scale: scale,
        block: params.block,
        rank_bound,
        ..Default::default()
    };
    info.time.ordering = pencil.ordering_seconds;
    sink.emit(&ModalEvent::Ordered {
        nnz_l: info.nnz_l,
        flops: info.flops,
        seconds: info.time.ordering,
    });
    // a factorization done: counted, its σ listed, its time added
    let record = |op: &ShiftInvert, seconds: f64, info: &mut ModalInfo| {
        info.factorizations += 1;
        info.shifts.push(op.sigma());
        info.time.factorization += seconds;
        sink.emit(&ModalEvent::Factored {
            sigma: op.sigma(),
            below: op.count_below(),
            seconds: op.factor_seconds,
        });
    };
    let factor = |sigma: f64, info: &mut ModalInfo| -> Result<ShiftInvert> {
        let op = pencil.factor(sigma)?;
        record(&op, op.factor_seconds, info);
        Ok(op)
    };

    let two_pi = 2.0 * std::f64::consts::PI;
    let (lam_lo, lam_hi) = band_edges(params, K, M);

    // lowest modes with the automatic shift: place σ from a Sturm bound
    // of λ_want (guard included) straight away, with the automatic
    // shift's size `auto_shift·tr(K)/tr(M)` as the first guess; a count 0
    // at the placed σ is the proof's lower end, so the factorization at
    // the automatic σ is not needed. Failing that (no bound within the
    // budget, or rounding-level zero modes below the placed σ), the
    // automatic shift below and the Ritz check of the first run place it.
    let early_want =
        (params.refine_shift && lam_lo.is_none() && lam_hi.is_none() && params.shift.is_none())
            .then_some(params.count)
            .flatten()
            .map(|c| c.min(params.slice_modes) + 1);
    let mut placed_early = None;
    if let Some(want) = early_want {
        let guess = params.auto_shift * scale;
        // The first count (at the guess) and the factorization the
        // placement makes when that count already proves a bound (at
        // σ = −PROVEN_FRACTION·guess) run side by side. A guess the count
        // does not confirm costs the second core's work, not time.
        let spec_sigma = -PROVEN_FRACTION * guess;
        let mut first: Option<Result<ShiftInvert>> = None;
        let mut spec: Option<ShiftInvert> = None;
        if n >= SPECULATE_MIN_N && rayon::current_num_threads() >= 2 {
            let t = Instant::now();
            let (at_guess, at_spec) =
                rayon::join(|| pencil.factor(guess), || pencil.factor(spec_sigma));
            // the wall time of the pair, split between the two
            let half = 0.5 * t.elapsed().as_secs_f64();
            for op in [&at_guess, &at_spec].into_iter().flatten() {
                record(op, half, &mut info);
            }
            first = Some(at_guess);
            spec = at_spec.ok();
        }
        let bound = sturm_upper_bound(guess, want.min(rank_bound), 0, bracket, |t| {
            match first.take() {
                Some(r) if t == guess => r.map(|o| o.count_below()),
                _ => factor(t, &mut info).map(|o| o.count_below()),
            }
        })?;
        if let Some(bound) = bound {
            let placed = match spec.take() {
                Some(o) if bound == guess => Ok(o),
                _ => factor(-PROVEN_FRACTION * bound, &mut info),
            };
            match placed {
                Ok(o) if o.count_below() == 0 => {
                    sink.emit(&ModalEvent::Reshift {
                        from: -guess,
                        to: o.sigma(),
                        estimate: bound,
                    });
                    info.reshifts += 1;
                    placed_early = Some(o);
                }
                Ok(_) | Err(ModalError::Core(dashpot_core::CoreError::ZeroPivot { .. })) => {}
                Err(e) => return Err(e),
            }
        }
    }
    let early_attempted = early_want.is_some();
    let early_placed = placed_early.is_some();

    // the lower bound σ₀ and its Sturm count
    let mut op = match (lam_lo, params.shift) {
        (Some(lo), _) => factor(lo, &mut info)?,
        (None, Some(s)) => {
            let op = factor(s, &mut info)?;
            if op.count_below() > 0 {
                return Err(ModalError::Params(format!(
                    "the shift σ = {s:e} lies above {} eigenvalue(s); the lowest modes need σ below the spectrum (use a band lower edge instead)",
                    op.count_below()
                )));
            }
            op
        }
        (None, None) if early_want.is_some() && placed_early.is_some() => {
            placed_early.take().expect("checked")
        }
        (None, None) => {
            // σ = −a·tr(K)/tr(M), a = auto_shift·100^j, raised while
            // rounding in the nearly singular K − σM shows as negative (or
            // exactly zero) pivots; a negative count that survives
            // 1e-6·scale is a genuinely negative stiffness. tr(K)/tr(M)
            // only sets units and grows under refinement: see
            // `ModalParams::shift` for the large-model limitation.
            let mut a = params.auto_shift;
            let op = loop {
                match factor(-a * scale, &mut info) {
                    Ok(op) if op.count_below() == 0 || a >= 1e-6 => break op,
                    Ok(_) | Err(ModalError::Core(dashpot_core::CoreError::ZeroPivot { .. }))
                        if a < 1e-6 =>
                    {
                        a = (a * 100.0).min(1e-6);
                    }
                    Ok(op) => break op,
                    Err(e) => return Err(e),
                }
            };
            if op.count_below() > 0 {
                return Err(ModalError::NegativeEigenvalues {
                    count: op.count_below(),
                    sigma: op.sigma(),
                });
            }
            op
        }
    };
    let mut sigma0 = op.sigma();
    let base = op.count_below();
    // with no lower band edge the Sturm count at σ₀ is 0: nothing genuine
    // lies below it, but rounding-level zero eigenvalues may, so the first
    // interval is open to −∞
    let open_below = lam_lo.is_none();
    let floor_of = |sigma: f64, sigma0: f64| {
        if open_below && sigma == sigma0 {
            f64::NEG_INFINITY
        } else {
            sigma
        }
    };

    // the goal: how many eigenvalues above σ₀
    let mut hi_op = None;
    let mut band_total = None;
    if let Some(hi) = lam_hi {
        let op_hi = factor(hi, &mut info)?;
        let total = op_hi.count_below().saturating_sub(base);
        band_total = Some(total);
        hi_op = Some(op_hi);
        tracing::debug!("modal: the Sturm count proves {total} eigenvalue(s) in the band");
    }
    let goal = match (params.count, band_total) {
        (Some(c), Some(t)) => c.min(t),
        (Some(c), None) => c,
        (None, Some(t)) => t,
        (None, None) => 10,
    };
    // a Sturm count at σ₀ that reaches the bound on the number of finite
    // eigenvalues proves that none lies above σ₀
    let goal = if base >= rank_bound {
        tracing::info!(
            "modal: all {base} finite eigenvalue(s) lie below σ = {:.4e}: no mode above the band's lower edge",
            sigma0
        );
        0
    } else {
        goal
    };
    let band_full = band_total == Some(goal);
    let b = params.block.max(1);
    let basis_for = |want: usize, boost: usize| {
        params.basis.unwrap_or_else(|| {
            (want + want.min(BASIS_EXTRA) + 2 * b)
                .max(want + 4 * b)
                .max(20)
        }) * boost
    };
    // shift placement from the spectrum: lowest-modes requests only (a
    // band's lower edge is where the user wants the shift)
    let mut far_check = open_below && params.refine_shift && !early_placed;
    let mut bracketed = early_attempted;
    // σ → −fraction·λ̃ (λ̃ a bound of λ_want), backing off ×10 towards `from`
    // while rounding-level zero modes show below it (the count must stay
    // `base`); moving away from zero needs one try (the count can only
    // drop). `None`: σ stays.
    let place_shift = |estimate: f64,
                       fraction: f64,
                       from: f64,
                       info: &mut ModalInfo|
     -> Result<Option<ShiftInvert>> {
        let mut cand = -fraction * estimate;
        let away = cand < from;
        while away || cand > from {
            match factor(cand, info) {
                Ok(o) if o.count_below() == base => {
                    sink.emit(&ModalEvent::Reshift {
                        from,
                        to: o.sigma(),
                        estimate,
                    });
                    return Ok(Some(o));
                }
                Ok(_) | Err(ModalError::Core(dashpot_core::CoreError::ZeroPivot { .. }))
                    if !away =>
                {
                    cand *= 10.0
                }
                Ok(_) | Err(ModalError::Core(dashpot_core::CoreError::ZeroPivot { .. })) => {
                    return Ok(None)
                }
                Err(e) => return Err(e),
            }
        }
        Ok(None)
    };
    let mut breakdowns = 0usize;
    let mut boost = 1usize;

    let mut locked = Locked::default();
    let mut stats = Stats::default();
    let mut bufs = lanczos::Buffers::default();
    let mut rng = SplitMix64::new(params.seed);
    let mut sigma_cur = sigma0;
    let mut count_cur = base;
    let mut exhausted = false;
    let mut final_check = None;

    if goal == 0 {
        final_check = Some((lam_hi.unwrap_or(sigma0), base));
    }
    // most of a small model's finite spectrum: the dense pencil (see
    // `full`), proven by the same Sturm count; Lanczos if it disagrees
    let dense_wanted = n <= full::DENSE_MAX
        && open_below
        && base == 0
        && lam_hi.is_none()
        && goal as f64 >= full::DENSE_FRACTION * rank_bound as f64;
    if final_check.is_none() && dense_wanted {
        let t = Instant::now();
        if let Some(all) = full::finite_spectrum(K, M, sigma0, params.rigid_tol) {
            info.dense = true;
            let lam = &all.lambda;
            let zero_level = all.zero_level.iter().copied().fold(0.0, f64::max);
            let t_end = cluster_end(lam, goal.min(lam.len()), params, zero_level);
            let sigma_c = (t_end > 0).then(|| check_point_after(lam, t_end, sigma0, lambda_floor));
            stats.orth_seconds += t.elapsed().as_secs_f64();
            if let Some(sigma_c) = sigma_c {
                let op_c = factor(sigma_c, &mut info)?;
                let expected = op_c.count_below() - base;
                let got = lam.iter().filter(|&&l| l < op_c.sigma()).count();
                sink.emit(&ModalEvent::SturmCheck {
                    lower: sigma0,
                    sigma: op_c.sigma(),
                    expected,
                    found: got,
                });
                if got == expected {
                    if t_end < goal && op_c.count_below() < rank_bound {
                        // fewer finite eigenvalues than asked, and no count
                        // reaches the bound on their number: as for Lanczos,
                        // a short list is not called complete
                        return Err(ModalError::Unproven {
                            found: expected,
                            wanted: goal,
                            upper: op_c.sigma(),
                            count: op_c.count_below(),
                            rank_bound,
                        });
                    }
                    final_check = Some((op_c.sigma(), op_c.count_below()));
                    locked = all;
                } else {
                    tracing::warn!(
                        "modal: the dense solve found {got} eigenvalue(s) below σ = {:.4e}, the Sturm count {expected}: solving by Lanczos instead",
                        op_c.sigma()
                    );
                    info.dense = false;
                }
            }
        }
    }
    'slices: while final_check.is_none() {
        let first_slice = sigma_cur == sigma0;
        let found_below_cur = count_cur - base;
        let remaining = goal.saturating_sub(found_below_cur);
        if remaining == 0 && !first_slice && lam_hi.is_none() {
            // the last slice's check already proved the whole request
            // below σ_cur (its cluster ran past the slice's target: e.g.
            // 61 asked in slices of 60, and the check after the 60th,
            // placed past a pair, counted 61). A further slice would have
            // no target and search for a guard without end
            final_check = Some((sigma_cur, count_cur));
            break 'slices;
        }
        let last_slice = remaining <= params.slice_modes;
        let target = remaining.min(params.slice_modes);
        // a guard eigenvalue beyond the target gives the gap for σ_c
        let need_above = if last_slice && band_full {
            target
        } else {
            target + 1
        };
        let mut extra = 0usize;
        let mut retries = 0usize;
        let mut check: Option<ShiftInvert> = None;
        // a check point just past a cluster that reaches the last found
        // eigenvalue was tried (once per slice)
        let mut close_tried = false;
        loop {
            let above = found_above(&locked, floor_of(sigma_cur, sigma0));
            let want = need_above.saturating_sub(above.len()).max(extra);
            if want > 0 && !exhausted && far_check && first_slice && locked.len() == 0 && !bracketed
            {
                // before any Lanczos work: the automatic σ's own size as
                // the first guess of λ_want, refined by Sturm counts; a
                // proven bound places σ without an iteration (else the
                // Ritz check of the first run does, below)
                bracketed = true;
                let finite = rank_bound.saturating_sub(base);
                if let Some(bound) =
                    sturm_upper_bound(-op.sigma(), want.min(finite), base, bracket, |t| {
                        factor(t, &mut info).map(|o| o.count_below())
                    })?
                {
                    if let Some(o) = place_shift(bound, PROVEN_FRACTION, op.sigma(), &mut info)? {
                        op = o;
                        info.reshifts += 1;
                        sigma0 = op.sigma();
                        sigma_cur = sigma0;
                        far_check = false;
                    }
                }
            }
            if want > 0 && !exhausted {
                let cfg = LanczosConfig {
                    block: b,
                    basis: basis_for(want, boost),
                    tol: params.tol,
                    floor: lambda_floor.max(op.sigma().abs() * 1e-3),
                    max_restarts: params.max_restarts,
                    rank_bound,
                    far_check: far_check && first_slice && locked.len() == 0,
                    far_at: 2 * b,
                    accept_invariant: breakdowns >= MAX_BREAKDOWNS,
                };
                info.basis = info.basis.max(cfg.basis);
                info.lanczos_runs += 1;
                let old = locked.len();
                let out = lanczos::run(
                    &mut op,
                    &m_ops,
                    &mut locked,
                    want,
                    &cfg,
                    &mut rng,
                    &mut stats,
                    &sink,
                    &mut bufs,
                )?;
                if let Some(estimate) = out.reshift {
                    // σ far below (or at the zero level of) the wanted
                    // eigenvalues: the Ritz bound is loose (or of an
                    // eigenvalue below the want-th), so bracket λ_want
                    // with Sturm counts and move σ to a tenth of it
                    let finite = rank_bound.saturating_sub(base);
                    let bound =
                        sturm_upper_bound(estimate, want.min(finite), base, bracket, |t| {
                            factor(t, &mut info).map(|o| o.count_below())
                        })?;
                    let (est, fraction) = match bound {
                        Some(b) => (b, PROVEN_FRACTION),
                        None => (estimate, RESHIFT_FRACTION),
                    };
                    match place_shift(est, fraction, op.sigma(), &mut info)? {
                        Some(o) => {
                            op = o;
                            info.reshifts += 1;
                            sigma0 = op.sigma();
                            sigma_cur = sigma0;
                            // after a proven bound σ is neither far nor
                            // near; after a Ritz estimate check again
                            far_check = bound.is_none() && info.reshifts < MAX_RESHIFTS;
                        }
                        None => far_check = false,
                    }
                    continue;
                }
                if let Some(spanned) = out.breakdown {
                    // the Krylov space collapsed (OP amplifies a few
                    // directions by ~1/ε): keep what converged, retry with
                    // a fresh block and a larger basis, and on the lowest
                    // slice also move σ 100× further below (count stays 0)
                    info.breakdowns += 1;
                    purify(
                        &mut op,
                        &k_ops,
                        &m_ops,
                        &mut locked,
                        old,
                        params.rigid_tol,
                        &mut stats,
                    );
                    if breakdowns >= MAX_BREAKDOWNS {
                        return Err(ModalError::Breakdown {
                            sigma: op.sigma(),
                            spanned,
                            rank_bound,
                            found: found_above(&locked, floor_of(sigma_cur, sigma0)).len(),
                            wanted: need_above,
                        });
                    }
                    breakdowns += 1;
                    tracing::debug!(
                        "modal: Lanczos at σ = {:.4e} found no new direction after {spanned} vectors (rank bound {rank_bound}); retrying",
                        op.sigma()
                    );
                    boost *= 2;
                    if first_slice && open_below && op.sigma() < 0.0 {
                        let o = factor(100.0 * op.sigma(), &mut info)?;
                        if o.count_below() == base {
                            op = o;
                            sigma0 = op.sigma();
                            sigma_cur = sigma0;
                        }
                    }
                    continue;
                }
                far_check = false;
                exhausted |= out.exhausted;
                // the basis is not needed before the next run (if any):
                // free it, so purification and the residuals do not add
                // to the Lanczos peak (3·n·basis values)
                bufs = lanczos::Buffers::default();
                // the check point below is placed from the purified λ; on
                // the last slice of a large model a tentative one, from the
                // Lanczos λ and three quarters into the same gap, is
                // factored while purification runs, and serves as the
                // check if it still lies in the gap at or above the final
                // point (`sigma_matches`, the test any cached check passes)
                let tentative = (last_slice
                    && !band_full
                    && check.is_none()
                    && n >= SPECULATE_MIN_N
                    && rayon::current_num_threads() >= 2)
                    .then(|| {
                        let above = found_above(&locked, floor_of(sigma_cur, sigma0));
                        let zero_level = locked.zero_level.iter().copied().fold(0.0, f64::max);
                        let t = cluster_end(&above, target.min(above.len()), params, zero_level);
                        (t > 0 && t < above.len())
                            .then(|| above[t - 1] + 0.75 * (above[t] - above[t - 1]))
                    })
                    .flatten();
                let t0 = Instant::now();
                let (purified, c) = rayon::join(
                    || {
                        let t = Instant::now();
                        let (op, locked) = (&mut op, &mut locked);
                        purify(
                            op,
                            &k_ops,
                            &m_ops,
                            locked,
                            old,
                            params.rigid_tol,
                            &mut stats,
                        );
                        t.elapsed().as_secs_f64()
                    },
                    || tentative.map(|s| pencil.factor(s)),
                );
                // a tentative factorization that failed (a zero pivot) is
                // dropped: the check proper is factored below
                if let Some(Ok(c)) = c {
                    // the factorization is charged the wall time it added
                    // to purification's, so the parts still sum to the
                    // solve time
                    record(
                        &c,
                        (t0.elapsed().as_secs_f64() - purified).max(0.0),
                        &mut info,
                    );
                    check = Some(c);
                }
            }
            let above = found_above(&locked, floor_of(sigma_cur, sigma0));
            let zero_level = locked.zero_level.iter().copied().fold(0.0, f64::max);
            // the check point σ_c and its factorization
            let (sigma_c, is_final) = if last_slice && band_full {
                (lam_hi.expect("band"), true)
            } else {
                let tgt = target.min(above.len());
                if tgt == 0 {
                    if exhausted {
                        // no finite eigenvalue above σ: the count must agree
                        let s = sigma_cur + sigma_cur.abs().max(scale);
                        (s, true)
                    } else {
                        extra = 1;
                        continue;
                    }
                } else {
                    let t = cluster_end(&above, tgt, params, zero_level);
                    if t < above.len() {
                        (
                            check_point_after(&above, t, sigma_cur, lambda_floor),
                            last_slice,
                        )
                    } else if exhausted {
                        (check_point_after(&above, t, sigma_cur, lambda_floor), true)
                    } else if !close_tried
                        && last_slice
                        && above[t - 1].abs() > zero_level.max(lambda_floor)
                    {
                        // the guard is in a cluster with the last wanted
                        // one (an exact pair of a symmetric structure) and
                        // nothing beyond the cluster was found: count just
                        // past it. One factorization instead of a Lanczos
                        // run for the next eigenvalue; if an unseen one
                        // lies below the point the count says so and the
                        // search goes on as for any missing eigenvalue.
                        // Last slice only: a check point becomes the next
                        // slice's shift, and this one sits 10⁻⁴ from an
                        // eigenvalue (the next run's operator would amplify
                        // that mode by ~10⁴/λ and spoil the others'
                        // residuals: `--count 120` on the medium station)
                        close_tried = true;
                        (close_check_point(above[t - 1], params), true)
                    } else {
                        extra = 1 + (t - tgt);
                        continue;
                    }
                }
            };
            let op_c = match (&check, is_final && band_full) {
                (_, true) => hi_op.take().map(Ok).unwrap_or_else(|| {
                    // already taken on an earlier pass: reuse the cached check
                    check
                        .take()
                        .ok_or_else(|| ModalError::Params("internal: band check lost".into()))
                })?,
                (Some(c), false) if c.sigma() == sigma_c || sigma_matches(c, &above, sigma_c) => {
                    check.take().expect("checked")
                }
                _ => factor(sigma_c, &mut info)?,
            };
            let expected = op_c.count_below() - count_cur;
            let upper = op_c.sigma();
            let got = above.iter().filter(|&&l| l < upper).count();
            sink.emit(&ModalEvent::SturmCheck {
                lower: sigma_cur,
                sigma: upper,
                expected,
                found: got,
            });
            if got == expected {
                if is_final {
                    let total = op_c.count_below() - base;
                    if exhausted && !band_full && total < goal && op_c.count_below() < rank_bound {
                        // every direction was spanned, but only a count
                        // of all finite eigenvalues proves there are no
                        // more above `upper`
                        return Err(ModalError::Unproven {
                            found: total,
                            wanted: goal,
                            upper,
                            count: op_c.count_below(),
                            rank_bound,
                        });
                    }
                    final_check = Some((upper, op_c.count_below()));
                    break 'slices;
                }
                sigma_cur = upper;
                count_cur = op_c.count_below();
                op = op_c;
                continue 'slices;
            }
            if got > expected {
                return Err(ModalError::Inconsistent {
                    expected,
                    found: got,
                    lower: sigma_cur,
                    upper,
                });
            }
            retries += 1;
            info.sturm_retries += 1;
            if retries > MAX_STURM_RETRIES || exhausted {
                return Err(ModalError::Incomplete {
                    expected,
                    found: got,
                    lower: sigma_cur,
                    upper,
                });
            }
            tracing::debug!(
                "modal: {} eigenvalue(s) missing below σ = {upper:.4e}; searching again",
                expected - got
            );
            extra = expected - got + 1;
            check = Some(op_c);
        }
    }
    let (upper, count_upper) = final_check.expect("loop ends with a check");

    // assemble the result: everything found in (σ₀, upper)
    let mut idx: Vec<usize> = (0..locked.len())
        .filter(|&i| locked.lambda[i] > floor_of(sigma0, sigma0) && locked.lambda[i] < upper)
        .collect();
    idx.sort_by(|&a, &c| locked.lambda[a].total_cmp(&locked.lambda[c]));
    let norm1 = |a: &SparseMat| -> f64 {
        (0..a.ncols())
            .map(|j| a.val_of_col(j).iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let (nk, nm) = (norm1(K), norm1(M));
    let mut modes = Vec::with_capacity(idx.len());
    // zero modes: max ε‖|K||φ|‖/‖Mφ‖ and max |λ|
    let mut zero_floor: Option<(f64, f64)> = None;
    // K Φ, M Φ, |K||Φ|, |M||Φ| for blocks of modes: one pass over K and
    // one over M per block (each with its absolute values), instead of
    // one per mode and product
    const CHUNK: usize = 8;
    let mut scratch = Vec::new();
    // the K products only for vectors purification did not form them for
    // (the buffers are sized on first use: n × 8 values each)
    let mut prods: [Vec<f64>; 4] = Default::default();
    let mut staged = Vec::new();
    for (chunk_no, chunk) in idx.chunks(CHUNK).enumerate() {
        let k = chunk.len();
        // the chunk's vectors: in place when they lie in order in `locked`
        let i0 = chunk[0];
        let phis: &[f64] = if chunk.iter().enumerate().all(|(c, &i)| i == i0 + c) {
            &locked.vecs[i0 * n..(i0 + k) * n]
        } else {
            staged.clear();
            for &i in chunk {
                kernels::par_extend_from(&mut staged, &locked.vecs[i * n..(i + 1) * n]);
            }
            &staged
        };
        let [kp, mp, ak, am] = &mut prods;
        let pair = |a, y: &mut [f64], y_abs: &mut [f64], scratch: &mut Vec<f64>| {
            kernels::sym_and_abs_matmat(a, phis, (&mut y[..n * k], &mut y_abs[..n * k]), k, scratch)
        };
        // K Φ and |K||Φ| as purification formed them (one pass over K
        // fewer), else here
        let stored = chunk
            .iter()
            .all(|&i| locked.has_k.get(i).copied().unwrap_or(false));
        let width = n * CHUNK.min(idx.len());
        let sized = |v: &mut Vec<f64>| {
            if v.len() < width {
                kernels::par_grow(v, width);
            }
        };
        if !stored {
            sized(kp);
            sized(ak);
            pair(&k_ops, kp, ak, &mut scratch);
        }
        sized(mp);
        sized(am);
        pair(&m_ops, mp, am, &mut scratch);
        let (kp, mp, ak, am) = (&*kp, &*mp, &*ak, &*am);
        // the modes of the chunk on all threads (a few passes over n each)
        let done: Vec<(Mode, Option<f64>)> = chunk
            .par_iter()
            .enumerate()
            .map(|(c, &i)| {
                let col = c * n..(c + 1) * n;
                let (kphi, abs_k) = if stored {
                    let at = i * n..(i + 1) * n;
                    (&locked.kvecs[at.clone()], &locked.kabs[at])
                } else {
                    (&kp[col.clone()], &ak[col.clone()])
                };
                let (phi, mphi, abs_m) = (&phis[col.clone()], &mp[col.clone()], &am[col]);
                let lambda = locked.lambda[i];
                let gm = kernels::dot(phi, mphi);
                let (nkphi, nmphi, nabs_k) = (
                    kernels::norm2(kphi),
                    kernels::norm2(mphi),
                    kernels::norm2(abs_k),
                );
                let res_norm = kernels::residual_norm(kphi, mphi, lambda);
                let rigid = lambda.abs() * nmphi <= params.rigid_tol * f64::EPSILON * nabs_k;
                let level = rigid.then(|| f64::EPSILON * nabs_k / nmphi);
                let rounding_floor = if rigid {
                    f64::EPSILON
                } else {
                    kernels::rounding_floor(abs_k, abs_m, lambda, nkphi + lambda.abs() * nmphi)
                };
                let residual = if rigid {
                    res_norm / ((nk + lambda.abs() * nm) * kernels::norm2(phi))
                } else {
                    res_norm / (nkphi + lambda.abs() * nmphi)
                };
                let omega = lambda.max(0.0).sqrt();
                let mode = Mode {
                    index: chunk_no * CHUNK + c + 1,
                    eigenvalue: lambda,
                    omega_rad_s: omega,
                    frequency_hz: omega / two_pi,
                    rigid_body: rigid,
                    generalized_mass: gm,
                    residual,
                    rounding_floor,
                    vector: phi.to_vec(),
                };
                (mode, level)
            })
            .collect();
        for (mode, level) in done {
            if let Some(level) = level {
                let (f, l) = zero_floor.unwrap_or((0.0, 0.0));
                zero_floor = Some((f.max(level), l.max(mode.eigenvalue.abs())));
            }
            modes.push(mode);
        }
    }
    if let Some(bad) = modes.iter().find(|m| {
        m.residual.is_nan() || m.residual > params.residual_tol.max(10.0 * m.rounding_floor)
    }) {
        return Err(ModalError::Residual {
            mode: bad.index,
            eigenvalue: bad.eigenvalue,
            residual: bad.residual,
            tol: params.residual_tol,
        });
    }
    let expected = count_upper - base;
    let completeness = Completeness {
        below_eigenvalue: upper,
        above_eigenvalue: sigma0,
        expected,
        found: modes.len(),
    };
    if completeness.found != expected {
        return Err(ModalError::Incomplete {
            expected,
            found: completeness.found,
            lower: sigma0,
            upper,
        });
    }
    info.solves = stats.solve_columns;
    info.block_solves = stats.block_solves;
    info.matvecs = stats.matvec_columns;
    info.restarts = stats.restarts;
    info.time = Timing {
        ordering: info.time.ordering,
        factorization: info.time.factorization,
        solves: stats.solve_seconds,
        orthogonalization: stats.orth_seconds,
        total: t_total.elapsed().as_secs_f64(),
    };
    let rigid_body_modes = modes.iter().filter(|m| m.rigid_body).count();
    // the first flexible eigenvalue: returned, or the lowest locked one
    // above the returned modes that is a proven eigenpair: not at its
    // rounding level, and with a passing residual (with fewer modes asked
    // for than a free body has, σ sits at the zero modes' rounding level
    // and a pair locked above them can be a mixture of zero modes, its λ
    // no eigenvalue: the small station's --count 2 locked 1.2e-4 where
    // the Sturm counts show none below 3.6e-2)
    let proven = |i: usize| {
        let (l, col) = (locked.lambda[i], i * n..(i + 1) * n);
        if l < upper
            || l.abs() <= locked.zero_level[i]
            || !locked.has_k.get(i).copied().unwrap_or(false)
        {
            return false;
        }
        let kphi = &locked.kvecs[col.clone()];
        let mphi = &locked.mvecs[col];
        let denom = kernels::norm2(kphi) + l.abs() * kernels::norm2(mphi);
        kernels::residual_norm(kphi, mphi, l) <= params.residual_tol * denom
    };
    let first_flexible = modes
        .iter()
        .find(|m| !m.rigid_body)
        .map(|m| m.eigenvalue)
        .or_else(|| {
            (0..locked.len())
                .filter(|&i| proven(i))
                .map(|i| locked.lambda[i])
                .min_by(f64::total_cmp)
        });
    if let (Some((floor, largest)), Some(first)) = (zero_floor, first_flexible) {
        let ratio = first / floor;
        let c = Conditioning {
            rounding_floor: floor,
            largest_zero_eigenvalue: largest,
            first_flexible_eigenvalue: first,
            ratio,
            ill_conditioned: ratio < ILL_CONDITIONED_RATIO,
        };
        if c.ill_conditioned {
            tracing::warn!(
                "modal: ill-conditioned model: the zero modes' rounding floor ε‖|K||φ|‖/‖Mφ‖ = {floor:.3e} (largest zero eigenvalue {largest:.3e}) is within {ILL_CONDITIONED_RATIO}× of the first flexible eigenvalue {first:.3e} (ratio {ratio:.2}): rigid-body and flexible modes cannot be told apart reliably in double precision"
            );
        }
        info.conditioning = Some(c);
    }
    sink.emit(&ModalEvent::Done {
        found: completeness.found,
        expected: completeness.expected,
        below: upper,
        seconds: info.time.total,
    });
    Ok(ModalResult {
        modes,
        rigid_body_modes,
        completeness,
        info,
    })
}

/// An a-priori estimate of the rounding level of zero eigenvalues,
/// `ε ‖|K| 𝟙‖₂ / ‖|M| 𝟙‖₂`: the size of `ε |K||φ| / |Mφ|` that the
/// computed zero modes show, for a vector `𝟙` of the same smoothness as a
/// rigid-body motion. Below about this level a Sturm count cannot tell a
/// zero eigenvalue from a small one of either sign.
fn zero_level_estimate(K: &SparseMat, M: &SparseMat) -> f64 {
    let abs_row_sums = |a: &SparseMat| -> f64 {
        (0..a.ncols())
            .map(|j| a.val_of_col(j).iter().map(|v| v.abs()).sum::<f64>().powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let (k1, m1) = (abs_row_sums(K), abs_row_sums(M));
    if m1 > 0.0 {
        f64::EPSILON * k1 / m1
    } else {
        0.0
    }
}

/// The band edges in eigenvalue units, moved out of the rounding noise of
/// the zero eigenvalues (`|λ| ≲` [`ZERO_EDGE`] times
/// [`zero_level_estimate`]): there a Sturm count splits
/// the rigid-body modes at random, and the slices placed inside the noise
/// find some of them more than once. An upper edge inside the noise is
/// raised above it (`--max-freq 0` asks for the rigid-body modes: all of
/// them are returned), a lower edge inside it is dropped (the band starts
/// at the bottom of the spectrum, zero modes included). The estimate, a
/// pass over `K` and `M`, is made only when a band edge is given.
fn band_edges(params: &ModalParams, K: &SparseMat, M: &SparseMat) -> (Option<f64>, Option<f64>) {
    if params.min_freq.is_none() && params.max_freq.is_none() {
        return (None, None);
    }
    let two_pi = 2.0 * std::f64::consts::PI;
    let hz = |l: f64| l.max(0.0).sqrt() / two_pi;
    let noise = ZERO_EDGE * zero_level_estimate(K, M);
    let lam_lo = params.min_freq.map(|f| (two_pi * f).powi(2)).filter(|&lo| {
        let inside = lo < noise;
        if inside {
            tracing::info!(
                "modal: min-freq {:.3e} Hz is inside the rounding noise of zero eigenvalues (|λ| ≲ {noise:.3e}, {:.3e} Hz): the band starts at the bottom of the spectrum",
                hz(lo),
                hz(noise)
            );
        }
        !inside
    });
    let lam_hi = params.max_freq.map(|f| {
        let hi = (two_pi * f).powi(2);
        if hi < noise {
            tracing::info!(
                "modal: max-freq {:.3e} Hz is inside the rounding noise of zero eigenvalues (|λ| ≲ {noise:.3e}): the band edge is raised to {:.3e} Hz, so no rigid-body mode is cut off",
                hz(hi),
                hz(noise)
            );
            noise
        } else {
            hi
        }
    });
    (lam_lo, lam_hi)
}

/// Sturm counts at most this many times per shift placement.
const MAX_BRACKET: usize = 4;

/// Models up to this many DOF bracket λ_want thoroughly: a count costs
/// microseconds there, and their automatic shift (`auto_shift · tr K/tr M`)
/// can sit twelve decades below the spectrum.
const SMALL_MODEL: usize = 2_000;

/// The bracketing budget: counts, the largest τ worth a count (for
/// small models `10³ Σ K_ii/M_ii`, which is `10³ tr(M⁻¹K)` ≥ `10³ λ_max`
/// for a diagonal M), and the smallest τ a descent counts at (small
/// models: the rounding noise of zero eigenvalues, [`ZERO_EDGE`] times
/// [`zero_level_estimate`]; below it a free-floating model's counts are
/// its rigid-body modes split at random, and a `want` inside their cluster
/// kept the descent going ×10⁻³ to underflow: `--count 2` on the small
/// station took 303 factorizations instead of 3). The estimate is global
/// (a stiff part raises it above a soft part's genuine eigenvalues), so a
/// descent stops there only where its count stayed flat.
fn bracket_budget(
    n: usize,
    dk: &[f64],
    dm: &[f64],
    K: &SparseMat,
    M: &SparseMat,
) -> (usize, f64, f64) {
    if n <= SMALL_MODEL {
        let top: f64 = dk
            .iter()
            .zip(dm)
            .filter(|(_, &m)| m > 0.0)
            .map(|(&k, &m)| k.abs() / m)
            .sum();
        (
            60,
            1e3 * top.max(f64::MIN_POSITIVE),
            ZERO_EDGE * zero_level_estimate(K, M),
        )
    } else {
        (MAX_BRACKET, f64::INFINITY, 0.0)
    }
}

/// A Sturm-proven upper bound of λ_want from a rough estimate `est`:
/// `count(τ)` (the negative pivots of `LDLᵀ(K − τM)`) is the exact number
/// of eigenvalues below τ, so `count(τ) − base ≥ want` proves
/// `λ_want < τ`. τ moves on a log–log secant of the counts (first step
/// `N ∝ λ^{1/2}`, the beam-like Weyl law of frame structures) towards a
/// count of `1.25 · want`, and stops at the first proven bound with a
/// count at most `2 · want` (at most [`MAX_BRACKET`] counts). `None`:
/// no proven bound within the budget (the shift placement then falls
/// back to Ritz estimates; completeness is proven later either way).
fn sturm_upper_bound(
    est: f64,
    want: usize,
    base: usize,
    (budget, tau_max, tau_min): (usize, f64, f64),
    mut count: impl FnMut(f64) -> Result<usize>,
) -> Result<Option<f64>> {
    // a budget above MAX_BRACKET (small models, where a count costs
    // nothing) searches from a guess any number of decades off: ×10³ steps
    // while nothing is counted, down by 10³ from a first proven bound, then
    // bisection until the bound is within 4× of a count below `want`
    let thorough = budget > MAX_BRACKET;
    if !(est > 0.0 && est.is_finite()) || want == 0 {
        return Ok(None);
    }
    let target = 1.25 * want as f64;
    // (τ, count above base) of the last count below / at or above want
    let mut lo: Option<(f64, usize)> = None;
    // the count of a plateau seen below want (flat from one τ to a larger
    // one): modes below every τ tried
    let mut zero_floor: Option<usize> = None;
    let mut hi: Option<(f64, usize)> = None;
    // the count of the bound before `hi` (a descent's plateau)
    let mut prev_hi: Option<usize> = None;
    let mut tau = est;
    for _ in 0..budget {
        // beyond the top of the finite spectrum the counts of a singular
        // M are rounding (−τM swamps K)
        if !tau.is_finite() || tau > tau_max {
            break;
        }
        let c = match count(tau) {
            Ok(c) => c.saturating_sub(base),
            Err(ModalError::Core(dashpot_core::CoreError::ZeroPivot { .. })) => {
                tau *= 1.01;
                continue;
            }
            Err(e) => return Err(e),
        };
        tracing::debug!("modal: Sturm count {c} below τ = {tau:.4e} (want {want})");
        if c >= want {
            prev_hi = hi.map(|(_, c)| c);
            hi = Some((tau, c));
            let tight = !thorough || lo.is_some_and(|(tl, _)| tau <= 4.0 * tl);
            if c <= 2 * want && tight {
                break;
            }
        } else {
            if lo.is_some_and(|(_, cp)| cp == c) {
                zero_floor = Some(c);
            }
            lo = Some((tau, c));
            // a count below `want` close enough under the bound makes it
            // tight too (before, only a new bound was tested: with the
            // wanted eigenvalue just below the bound every bisection point
            // counted too few, and a 1-DOF model with λ = 1 spent all 60
            // counts of its budget creeping up on 1)
            if hi.is_some_and(|(th, ch)| ch <= 2 * want && th <= 4.0 * tau) {
                break;
            }
        }
        tau = match (lo, hi) {
            (Some((tl, cl)), Some((th, ch))) => {
                let mid = (tl * th).sqrt();
                if cl == 0 {
                    mid
                } else {
                    let p = (ch as f64 / cl as f64).ln() / (th / tl).ln();
                    let t = tl * (target / cl as f64).powf(1.0 / p);
                    if t > tl && t < th {
                        t
                    } else {
                        mid
                    }
                }
            }
            // a count unchanged over three decades, and below them only
            // the rounding of zero eigenvalues: the wanted one is in the
            // zero cluster; keep the proven bound
            (None, Some((_, ch))) if thorough && tau * 1e-3 < tau_min && prev_hi == Some(ch) => {
                break
            }
            (None, Some(_)) if thorough => tau * 1e-3,
            (None, Some((th, ch))) => th * (target / ch as f64).powi(2),
            (Some((tl, 0)), None) if thorough => tl * 1e3,
            (Some((tl, cl)), None) => {
                // counts that stayed flat from an earlier, smaller τ are
                // modes below every τ tried (the zero modes): the λ^{1/2}
                // law applies to the count above that floor (without it
                // six zero modes make the steps ×19, ×14, … and the
                // budget ends with no bound)
                let floor = zero_floor.unwrap_or(0);
                let above = (cl - floor.min(cl)).max(1) as f64;
                tl * ((target - floor as f64).max(1.0) / above).powi(2).max(4.0)
            }
            (None, None) => unreachable!("one side is set"),
        };
    }
    Ok(hi.map(|(t, _)| t))
}

/// Found eigenvalues above σ, ascending.
fn found_above(locked: &Locked, sigma: f64) -> Vec<f64> {
    let mut v: Vec<f64> = locked
        .lambda
        .iter()
        .copied()
        .filter(|&l| l > sigma)
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Two eigenvalues are one cluster when relatively close, or both at the
/// rounding level of zero.
fn in_cluster(a: f64, b: f64, p: &ModalParams, zero_level: f64) -> bool {
    (a.abs() <= zero_level && b.abs() <= zero_level)
        || (b - a).abs() <= p.cluster_tol * a.abs().max(b.abs())
}

/// The end of the cluster that the first `t` of the ascending `lam` would
/// split: `t` moved up while `lam[t]` is in a cluster with `lam[t − 1]`.
fn cluster_end(lam: &[f64], mut t: usize, p: &ModalParams, zero_level: f64) -> usize {
    while t > 0 && t < lam.len() && in_cluster(lam[t - 1], lam[t], p, zero_level) {
        t += 1;
    }
    t
}

/// The Sturm check point after the first `t ≥ 1` of the ascending `lam`:
/// halfway in the gap to the next one, or beyond the last by its distance
/// from `from` (at least `floor`).
fn check_point_after(lam: &[f64], t: usize, from: f64, floor: f64) -> f64 {
    if t < lam.len() {
        0.5 * (lam[t - 1] + lam[t])
    } else {
        let last = lam[t - 1];
        last + (last - from).abs().max(floor)
    }
}

/// Relative distance, in units of the cluster tolerance, of the check point
/// [`close_check_point`] puts past the last found eigenvalue.
const CLOSE_GAP: f64 = 100.0;

/// A Sturm check point just above `last` (the end of a cluster no found
/// eigenvalue follows, well above the zero modes' rounding level):
/// `CLOSE_GAP · cluster_tol` beyond it relatively, far outside the
/// cluster and close enough that an eigenvalue below it is unlikely.
fn close_check_point(last: f64, p: &ModalParams) -> f64 {
    last * (1.0 + CLOSE_GAP * p.cluster_tol)
}

/// A cached check factorization stays valid while it still sits in a gap
/// between found eigenvalues, at or above the proposed check point.
fn sigma_matches(c: &ShiftInvert, above: &[f64], sigma_c: f64) -> bool {
    let s = c.sigma();
    s >= sigma_c && !above.iter().any(|&l| l > sigma_c && l <= s)
}

/// Purification and Rayleigh–Ritz of the eigenpairs locked since `from`:
/// `Φ = OP Y · diag(λ − σ)` (one inverse-iteration step, which also removes
/// any component in the null space of a singular `M`), then the projected
/// pencil `(ΦᵀKΦ, ΦᵀMΦ)` gives M-orthonormal vectors and the final λ.
fn purify(
    op: &mut ShiftInvert,
    K: &dyn Operand,
    M: &dyn Operand,
    locked: &mut Locked,
    from: usize,
    rigid_tol: f64,
    stats: &mut Stats,
) {
    let n = M.matrix().nrows();
    let k = locked.len() - from;
    if k == 0 {
        return;
    }
    let par = par_for(n);
    let t = Instant::now();
    // OP Y = (K − σM)⁻¹ (M Y), with M Y kept beside Y
    let mut phi = kernels::par_to_vec(&locked.mvecs[from * n..]);
    let mut scratch = Vec::new();
    let ts = Instant::now();
    op.solve_block(&mut phi, n, k);
    let solve_seconds = ts.elapsed().as_secs_f64();
    stats.solve_seconds += solve_seconds;
    stats.solve_columns += k;
    stats.block_solves += 1;
    let sigma = op.sigma();
    let d: Vec<f64> = (0..k).map(|c| locked.lambda[from + c] - sigma).collect();
    for (c, &s) in d.iter().enumerate() {
        kernels::scale(s, &mut phi[c * n..(c + 1) * n]);
    }
    let mut mp = vec![0.0; n * k];
    kernels::sym_matmat(M, &phi, &mut mp, k, &mut scratch);
    stats.matvec_columns += k;
    // ΦᵀKΦ needs no K product: (K − σM) OP Y = M Y, so with Φ = OP Y · D
    // (D = diag(λ − σ)) K Φ = M Y D + σ M Φ and
    // ΦᵀKΦ = (ΦᵀM Y) D + σ ΦᵀMΦ, exact up to the solve's backward error,
    // the order of the rounding of a K product (the returned modes'
    // residuals are checked with K itself)
    let mut a = Mat::<f64>::zeros(k, k);
    let mut bm = Mat::<f64>::zeros(k, k);
    kernels::inner(
        view(&phi, n, k),
        view(&locked.mvecs[from * n..], n, k),
        a.as_mut(),
        par,
    );
    kernels::inner(view(&phi, n, k), view(&mp, n, k), bm.as_mut(), par);
    for j in 0..k {
        for i in 0..k {
            a[(i, j)] = a[(i, j)] * d[j] + sigma * bm[(i, j)];
        }
    }
    match sym_gen_eig(&a, &bm) {
        Some((mu, u)) => {
            kernels::combine(
                view(&phi, n, k),
                u.as_ref(),
                view_mut(&mut locked.vecs[from * n..], n, k),
                par,
            );
            // M Φ U: the images stay consistent with the refined vectors
            kernels::combine(
                view(&mp, n, k),
                u.as_ref(),
                view_mut(&mut locked.mvecs[from * n..], n, k),
                par,
            );
            locked.lambda[from..].copy_from_slice(&mu);
            // K Y and |K||Y| of the refined vectors in one pass over K:
            // the zero level of each, rigid_tol·ε‖|K||φ|‖/‖Mφ‖, now, and
            // the result's residuals later (kept beside Y)
            let len = locked.len();
            kernels::par_grow(&mut locked.kvecs, n * len);
            kernels::par_grow(&mut locked.kabs, n * len);
            locked.has_k.resize(len, false);
            let rows = from * n..len * n;
            kernels::sym_and_abs_matmat(
                K,
                &locked.vecs[rows.clone()],
                (&mut locked.kvecs[rows.clone()], &mut locked.kabs[rows]),
                k,
                &mut scratch,
            );
            stats.matvec_columns += k;
            for c in 0..k {
                let col = (from + c) * n..(from + c + 1) * n;
                locked.zero_level[from + c] =
                    kernels::zero_level(rigid_tol, &locked.kabs[col.clone()], &locked.mvecs[col]);
                locked.has_k[from + c] = true;
            }
        }
        None => {
            tracing::warn!("modal: purified block not M-definite; keeping the Lanczos vectors");
        }
    }
    stats.orth_seconds += t.elapsed().as_secs_f64() - solve_seconds;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The Sturm count of the spectrum λ_j = j², j = 1, 2, …: the number
    /// of eigenvalues strictly below τ.
    fn squares_below(tau: f64) -> usize {
        (1..).take_while(|&j| ((j * j) as f64) < tau).count()
    }

    /// A model whose one eigenvalue λ = 1 is the first bound the ×10³
    /// steps from 10⁻¹² reach (the 1-DOF paper example 1): the bisection
    /// points below it count 0, and the bound is kept once one of them
    /// lies within 4× of it.
    #[test]
    fn a_bound_just_above_the_wanted_eigenvalue_is_kept_without_creeping_up_on_it() {
        let mut calls = 0;
        let tau = sturm_upper_bound(1e-12, 1, 0, (60, 1e3, 0.0), |t| {
            calls += 1;
            Ok(usize::from(t >= 1.0))
        })
        .unwrap()
        .expect("a proven bound");
        assert!((1.0..1.0 + 1e-12).contains(&tau), "τ = {tau}");
        // 10⁻¹², 10⁻⁹, 10⁻⁶, 10⁻³, 1, then 0.032, 0.18, 0.42 (≥ 1/4)
        assert_eq!(calls, 8);
    }

    #[test]
    fn sturm_bracketing_proves_a_bound_with_a_bounded_margin() {
        // from far above, far below, on the bound and from a loose guess
        for (est, want) in [(1e6, 21), (3.0, 21), (441.5, 21), (50.0, 5), (1e3, 1)] {
            let mut calls = 0;
            let tau = sturm_upper_bound(est, want, 0, (MAX_BRACKET, f64::INFINITY, 0.0), |t| {
                calls += 1;
                Ok(squares_below(t))
            })
            .unwrap()
            .unwrap_or_else(|| panic!("no bound from {est} for {want}"));
            let c = squares_below(tau);
            // proven: λ_want = want² < τ; and not loose by more than 2×
            assert!(tau > (want * want) as f64, "{est}, {want}: τ = {tau}");
            assert!(c >= want && c <= 2 * want, "{est}, {want}: count {c}");
            assert!(calls <= MAX_BRACKET);
        }
        // six zero modes under every count flatten the λ^{1/2} law: from
        // 10⁻⁵ λ_want the counts 6, 6, 7, … crept up by ×19, ×19, ×14 and
        // ended the budget with no bound; the law on the count above the
        // plateau reaches one
        let rigid = |t: f64| 6 + squares_below(t);
        let mut calls = 0;
        let tau = sturm_upper_bound(4e-3, 21, 0, (MAX_BRACKET, f64::INFINITY, 0.0), |t| {
            calls += 1;
            Ok(rigid(t))
        })
        .unwrap()
        .expect("a proven bound despite the zero modes");
        assert!(rigid(tau) >= 21 && tau > 15.0 * 15.0, "τ = {tau}");
        assert!(calls <= MAX_BRACKET);
        // counts above a base (eigenvalues below σ₀) are what count
        let tau = sturm_upper_bound(1e4, 10, 3, (MAX_BRACKET, f64::INFINITY, 0.0), |t| {
            Ok(squares_below(t))
        })
        .unwrap()
        .unwrap();
        assert!(squares_below(tau) >= 13 && squares_below(tau) <= 23);
        // a guess twenty decades off is not bracketed within the budget:
        // no bound is claimed
        assert_eq!(
            sturm_upper_bound(1e-20, 21, 0, (MAX_BRACKET, f64::INFINITY, 0.0), |t| Ok(
                squares_below(t)
            ))
            .unwrap(),
            None
        );
        // the thorough budget of small models finds it from any decade, and
        // within 4× of λ_want (a spectrum with a gap: 1, 4, …, 441, then 10⁶)
        let gapped = |t: f64| squares_below(t.min(450.0)) + usize::from(t > 1e6);
        for est in [1e-20, 1e-3, 1e8] {
            let tau = sturm_upper_bound(est, 21, 0, (60, 1e9, 0.0), |t| Ok(gapped(t)))
                .unwrap()
                .unwrap_or_else(|| panic!("no bound from {est}"));
            assert!(tau > 441.0 && tau <= 4.0 * 441.0, "{est}: τ = {tau}");
        }
    }

    /// A free-floating model asked for fewer modes than its six zero
    /// modes: every count above the rounding of zero eigenvalues is at
    /// least `want`, and below it rounding still counts five or six. The
    /// descent ×10⁻³, flat into the floor, stops with its proven bound;
    /// before, it went on to the budget's end (60 counts, τ ≈ 10⁻¹⁸⁰),
    /// three times per solve. Counts that still fall below the floor (a
    /// soft part under a stiff one, whose rounding level the global
    /// estimate is) are followed down as before.
    #[test]
    fn a_descent_stops_at_the_rounding_floor_of_zero_modes() {
        let free = |t: f64| if t > 1e-9 { 6 } else { 5 } + squares_below(t);
        let mut calls = 0;
        let tau = sturm_upper_bound(1e-3, 3, 0, (60, 1e9, 1e-7), |t| {
            calls += 1;
            Ok(free(t))
        })
        .unwrap()
        .expect("a proven bound");
        assert!(free(tau) >= 3 && tau >= 1e-7, "τ = {tau}");
        assert!(calls <= 3, "{calls} counts");
        // λ_j = 10⁻⁴ j², all of the wanted ones below the floor 1
        let soft = |t: f64| squares_below(t * 1e4);
        let tau = sturm_upper_bound(1e3, 11, 0, (60, 1e9, 1.0), |t| Ok(soft(t)))
            .unwrap()
            .expect("a proven bound");
        assert!(tau > 121e-4 && soft(tau) <= 22, "τ = {tau}");
    }
}
