//! Memory admission: estimate a case's peak memory from its DOF count
//! before starting it, and never start a case that does not fit in what is
//! left of the budget.
//!
//! The estimate is dominated by the sparse factor `L` of `K − σM` (or of
//! the integrator's effective matrix), fitted as a power law
//!
//! $$ \mathrm{nnz}(L) \approx c\, n^{\alpha}, \qquad
//!    \text{bytes}(n) \approx s\,\bigl(8\,\mathrm{nnz}(L) + b\,n\bigr) + b_0 $$
//!
//! (8 bytes per factor value; `b` bytes per DOF for the matrices M, D, K
//! and the Krylov/time-stepping vectors; safety factor `s`; a fixed
//! process overhead `b_0`). The default `c = 31.5`, `α = 0.94` were
//! fitted on the generated space-station family from 10^3 to 2.3·10^5 DOF
//! (AMD ordering; `benches/results/scaling.md`), and `b = 4000` bytes/DOF
//! covers the measured peak RSS of `modes` and `simulate` (≈ 3000 and
//! 5100 bytes/DOF at 2.3·10^5 and 10^6 DOF); a batch can override them in
//! `[memory]`. The runner also learns: when a finished
//! case's measured peak RSS exceeds its estimate, later estimates are
//! scaled up by the observed ratio ([`Budget::observe`]).
use std::path::Path;
use std::sync::{Condvar, Mutex};

/// The power-law factor-size model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MemoryModel {
    /// `c` in nnz(L) ≈ c n^α.
    pub nnz_l_coeff: f64,
    /// `α` in nnz(L) ≈ c n^α.
    pub nnz_l_exponent: f64,
    /// `b`: bytes per DOF besides the factor.
    pub bytes_per_dof: f64,
    /// `s`: safety factor.
    pub safety: f64,
    /// `b_0`: fixed bytes per process.
    pub base_bytes: f64,
}

impl Default for MemoryModel {
    fn default() -> Self {
        MemoryModel {
            nnz_l_coeff: 31.5,
            nnz_l_exponent: 0.94,
            bytes_per_dof: 4000.0,
            safety: 1.5,
            base_bytes: 64e6,
        }
    }
}

impl MemoryModel {
    /// Predicted nnz(L) for `n` DOF.
    pub fn nnz_l(&self, n: usize) -> f64 {
        self.nnz_l_coeff * (n.max(1) as f64).powf(self.nnz_l_exponent)
    }

    /// Predicted peak bytes of one case with `n` DOF.
    pub fn estimate_bytes(&self, n: usize) -> u64 {
        let b =
            self.safety * (8.0 * self.nnz_l(n) + self.bytes_per_dof * n as f64) + self.base_bytes;
        b.min(u64::MAX as f64) as u64
    }

    /// Least-squares fit of `log nnz(L) = log c + α log n` to measured
    /// `(n, nnz(L))` pairs; keeps the other fields. Needs two distinct `n`.
    pub fn fitted(&self, samples: &[(usize, usize)]) -> Option<MemoryModel> {
        let (c, a) = fit_power_law(
            &samples
                .iter()
                .map(|&(n, l)| (n as f64, l as f64))
                .collect::<Vec<_>>(),
        )?;
        Some(MemoryModel {
            nnz_l_coeff: c,
            nnz_l_exponent: a,
            ..*self
        })
    }
}

/// Least-squares fit of `y = c x^α` in log–log space; returns `(c, α)`.
/// `None` with fewer than two distinct positive `x`.
pub fn fit_power_law(samples: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = sxy / sxx;
    Some(((my - a * mx).exp(), a))
}

/// Memory the machine can give this process now, in bytes: `MemAvailable`
/// from `/proc/meminfo` (Linux), or the room left under the process's
/// cgroup memory limit when that is less (a container, a Slurm job with
/// `--mem`: there `MemAvailable` is the whole node's, and a budget taken
/// from it let the cgroup kill cases).
pub fn available_bytes() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024);
    match (meminfo, cgroup_room()) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Room left under the cgroup memory limit of this process (cgroup v2:
/// `memory.max − memory.current`; v1: `memory.limit_in_bytes −
/// memory.usage_in_bytes`), when there is a limit.
fn cgroup_room() -> Option<u64> {
    let cgroups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    cgroup_room_at(Path::new("/sys/fs/cgroup"), &cgroups)
}

/// [`cgroup_room`] with the cgroup file system at `root` and
/// `/proc/self/cgroup` reading `cgroups`.
fn cgroup_room_at(root: &Path, cgroups: &str) -> Option<u64> {
    let read = |dir: &Path, file: &str| -> Option<u64> {
        // v2 writes "max" for no limit, v1 a number near 2⁶³
        let v: u64 = std::fs::read_to_string(dir.join(file))
            .ok()?
            .trim()
            .parse()
            .ok()?;
        (v < 1 << 60).then_some(v)
    };
    for line in cgroups.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        let path = path.trim_start_matches('/');
        // v2: the unified hierarchy (no controller list); v1: the memory
        // controller's own hierarchy
        let (dir, limit, usage) = if controllers.is_empty() {
            (root.join(path), "memory.max", "memory.current")
        } else if controllers.split(',').any(|c| c == "memory") {
            (
                root.join("memory").join(path),
                "memory.limit_in_bytes",
                "memory.usage_in_bytes",
            )
        } else {
            continue;
        };
        if let Some(max) = read(&dir, limit) {
            return Some(max.saturating_sub(read(&dir, usage).unwrap_or(0)));
        }
    }
    None
}

/// The shared memory budget of the running cases.
#[derive(Debug)]
pub struct Budget {
    total: u64,
    model: MemoryModel,
    state: Mutex<BudgetState>,
    freed: Condvar,
}

#[derive(Debug)]
struct BudgetState {
    reserved: u64,
    correction: f64,
    peak_reserved: u64,
}

/// What [`Budget::admit`] decided.
#[derive(Debug, PartialEq, Eq)]
pub enum Admission {
    /// The case may start; `bytes` are reserved until [`Budget::release`].
    Granted { bytes: u64 },
    /// The case can never fit in the total budget.
    TooLarge { bytes: u64, total: u64 },
}

impl Budget {
    /// A budget of `total` bytes for cases estimated by `model`.
    pub fn new(total: u64, model: MemoryModel) -> Budget {
        Budget {
            total,
            model,
            state: Mutex::new(BudgetState {
                reserved: 0,
                correction: 1.0,
                peak_reserved: 0,
            }),
            freed: Condvar::new(),
        }
    }

    /// The total budget in bytes.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// The current estimate for `n` DOF (model × learned correction).
    pub fn estimate(&self, n: usize) -> u64 {
        let c = self.state.lock().unwrap().correction;
        (self.model.estimate_bytes(n) as f64 * c) as u64
    }

    /// Blocks until a case of `n` DOF fits in what is left, then reserves
    /// its estimate. A case larger than the whole budget is refused at once.
    pub fn admit(&self, n: usize) -> Admission {
        let mut st = self.state.lock().unwrap();
        loop {
            let bytes = (self.model.estimate_bytes(n) as f64 * st.correction) as u64;
            if bytes > self.total {
                return Admission::TooLarge {
                    bytes,
                    total: self.total,
                };
            }
            if st.reserved + bytes <= self.total {
                st.reserved += bytes;
                st.peak_reserved = st.peak_reserved.max(st.reserved);
                return Admission::Granted { bytes };
            }
            st = self.freed.wait(st).unwrap();
        }
    }

    /// Returns a reservation.
    pub fn release(&self, bytes: u64) {
        let mut st = self.state.lock().unwrap();
        st.reserved = st.reserved.saturating_sub(bytes);
        drop(st);
        self.freed.notify_all();
    }

    /// Learns from a finished case: if its measured peak exceeded the
    /// reservation, scale later estimates by 1.1 × the ratio.
    pub fn observe(&self, reserved: u64, measured_peak: u64) {
        if reserved == 0 {
            return;
        }
        let ratio = measured_peak as f64 / reserved as f64;
        let mut st = self.state.lock().unwrap();
        if ratio > 1.0 {
            st.correction *= 1.1 * ratio;
            tracing::warn!(
                "a case used {:.1}× its memory estimate; later estimates are scaled by {:.2}",
                ratio,
                st.correction
            );
        }
    }

    /// Currently reserved bytes.
    pub fn reserved(&self) -> u64 {
        self.state.lock().unwrap().reserved
    }

    /// The largest sum of reservations seen (≤ total by construction).
    pub fn peak_reserved(&self) -> u64 {
        self.state.lock().unwrap().peak_reserved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_room_under_a_cgroup_limit_is_read_for_v1_and_v2() {
        let root = tempfile::tempdir().unwrap();
        let put = |dir: &str, file: &str, text: &str| {
            let d = root.path().join(dir);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(file), text).unwrap();
        };
        // v2, a Slurm job limited to 4 GB with 1 GB in use
        put("slurm/job_7", "memory.max", "4000000000\n");
        put("slurm/job_7", "memory.current", "1000000000\n");
        assert_eq!(
            cgroup_room_at(root.path(), "0::/slurm/job_7\n"),
            Some(3_000_000_000)
        );
        // v2 without a limit
        put("user", "memory.max", "max\n");
        assert_eq!(cgroup_room_at(root.path(), "0::/user\n"), None);
        // v1: the memory controller's line, not the others'
        put("memory/docker/abc", "memory.limit_in_bytes", "2000000000\n");
        put("memory/docker/abc", "memory.usage_in_bytes", "500000000\n");
        let v1 = "9:cpu,cpuacct:/docker/abc\n4:memory:/docker/abc\n0::/\n";
        assert_eq!(cgroup_room_at(root.path(), v1), Some(1_500_000_000));
        // v1 "unlimited" is a number near 2⁶³
        put(
            "memory/free",
            "memory.limit_in_bytes",
            "9223372036854771712\n",
        );
        put("memory/free", "memory.usage_in_bytes", "2622201856\n");
        assert_eq!(cgroup_room_at(root.path(), "4:memory:/free\n"), None);
    }
}
