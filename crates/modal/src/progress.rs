//! Progress of a modal solve, as events: the CLI turns them into a
//! terminal spinner; without an observer they become `tracing` log lines
//! (Lanczos cycles at most every [`LOG_EVERY`] seconds). The crate does not
//! draw anything itself.
use std::fmt;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Seconds between two logged Lanczos cycles when no observer is set.
pub const LOG_EVERY: f64 = 2.0;

/// One step of a modal solve.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ModalEvent {
    /// Fill-reducing ordering and symbolic analysis of `K − σM` started.
    Ordering { dof: usize },
    /// The symbolic analysis is done.
    Ordered {
        nnz_l: usize,
        flops: f64,
        seconds: f64,
    },
    /// `LDLᵀ(K − σM)` was factored: `below` eigenvalues lie below σ.
    Factored {
        sigma: f64,
        below: usize,
        seconds: f64,
    },
    /// σ lay far below the wanted eigenvalues, or at the zero modes'
    /// rounding level (`estimate`: Ritz upper bound of the last wanted
    /// one); the Lanczos shift moves to `to`.
    Reshift { from: f64, to: f64, estimate: f64 },
    /// One Lanczos restart cycle (Rayleigh–Ritz) at σ.
    Iteration {
        sigma: f64,
        basis: usize,
        converged: usize,
        wanted: usize,
        locked_total: usize,
        worst_residual: f64,
    },
    /// A Sturm check: `expected` eigenvalues in `(lower, sigma)`, `found`.
    SturmCheck {
        lower: f64,
        sigma: f64,
        expected: usize,
        found: usize,
    },
    /// The solve ended: `found` of `expected` below `below`.
    Done {
        found: usize,
        expected: usize,
        below: f64,
        seconds: f64,
    },
}

impl fmt::Display for ModalEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ModalEvent::Ordering { dof } => write!(f, "{dof} DOF, ordering K − σM"),
            ModalEvent::Ordered {
                nnz_l,
                flops,
                seconds,
            } => write!(
                f,
                "ordered in {seconds:.2} s: nnz(L) = {nnz_l}, {flops:.3e} flops per factorization"
            ),
            ModalEvent::Factored {
                sigma,
                below,
                seconds,
            } => write!(
                f,
                "factored K − σM at σ = {sigma:.6e} in {seconds:.2} s: {below} eigenvalue(s) below"
            ),
            ModalEvent::Reshift { from, to, estimate } => write!(
                f,
                "σ = {from:.4e} is badly placed for the wanted eigenvalues (Ritz bound {estimate:.4e}): Lanczos shift moved to {to:.4e}"
            ),
            ModalEvent::Iteration {
                sigma,
                basis,
                converged,
                wanted,
                locked_total,
                worst_residual,
            } => write!(
                f,
                "Lanczos at σ = {sigma:.4e}: basis {basis}, {converged} of {wanted} converged ({locked_total} locked), worst residual {worst_residual:.1e}"
            ),
            ModalEvent::SturmCheck {
                lower,
                sigma,
                expected,
                found,
            } => write!(
                f,
                "Sturm check at σ = {sigma:.6e}: {expected} expected, {found} found in ({lower:.4e}, {sigma:.4e})"
            ),
            ModalEvent::Done {
                found,
                expected,
                below,
                seconds,
            } => write!(
                f,
                "found {found} of {expected} eigenvalues below λ = {below:.6e} in {seconds:.2} s"
            ),
        }
    }
}

/// An observer of [`ModalEvent`]s (called on the solving thread).
#[derive(Clone)]
pub struct Progress(pub Arc<dyn Fn(&ModalEvent) + Send + Sync>);

impl Progress {
    /// Wraps a closure.
    pub fn new(f: impl Fn(&ModalEvent) + Send + Sync + 'static) -> Self {
        Progress(Arc::new(f))
    }
}

impl fmt::Debug for Progress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Progress(..)")
    }
}

/// Where the solver sends its events: the observer, or rate-limited log
/// lines.
pub(crate) struct Sink {
    observer: Option<Progress>,
    last_cycle_log: Mutex<Option<Instant>>,
}

impl Sink {
    pub fn new(observer: Option<Progress>) -> Self {
        Sink {
            observer,
            last_cycle_log: Mutex::new(None),
        }
    }

    pub fn emit(&self, e: &ModalEvent) {
        if let Some(p) = &self.observer {
            (p.0)(e);
            return;
        }
        if let ModalEvent::Iteration { .. } = e {
            let mut last = self
                .last_cycle_log
                .lock()
                .unwrap_or_else(|p| p.into_inner());
            let now = Instant::now();
            match *last {
                Some(t) if now - t < Duration::from_secs_f64(LOG_EVERY) => {
                    tracing::debug!("modal: {e}");
                    return;
                }
                _ => *last = Some(now),
            }
        }
        tracing::info!("modal: {e}");
    }
}
