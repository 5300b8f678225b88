//! The memory pre-flight: before a model is assembled, its DOF count and
//! the peak memory the running command was measured to need per DOF give
//! an estimate, and a model that will not fit in what the machine can
//! give gets a warning naming both numbers. Without it a model too large
//! for the machine ran until the kernel killed it, with no message at all
//! (`Killed`, status 137).
//!
//! The figures are the peak resident memory per DOF measured on the
//! 10⁶-DOF station (`benches/results/scaling.md`, session 12, and the
//! session-15 `compare_scipy.sh` run); at that size memory grows linearly
//! with the DOF count, so the estimate is `bytes per DOF × n`. It is a
//! warning, not a refusal: the figure is a measurement on one model
//! family, and the run may still fit.
use std::path::Path;
use std::sync::OnceLock;

/// Peak resident bytes per DOF of reading and assembling a model: what
/// `info` needs, and the least any command needs.
pub const ASSEMBLY_BYTES_PER_DOF: f64 = 1480.0;

/// What the command this process runs needs, per DOF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Need {
    /// The command as the user typed it (`modes`, `modes --damped`).
    pub command: &'static str,
    /// Peak resident bytes per DOF, measured at 10⁶ DOF; `None` where no
    /// measurement exists (the estimate is then the assembly's).
    pub bytes_per_dof: Option<f64>,
}

impl Need {
    /// `info`: read and assemble (1,413 MiB at 1,003,506 DOF).
    pub const INFO: Need = Need::measured("info", ASSEMBLY_BYTES_PER_DOF);
    /// `modes --count 20`: 3.84 GiB at 1,003,506 DOF (3.35 GiB in session 12).
    pub const MODES: Need = Need::measured("modes", 4110.0);
    /// `modes --damped`, 20 closed-loop modes: 4,254 MiB at 1,003,530 DOF.
    pub const DAMPED: Need = Need::measured("modes --damped", 4450.0);
    /// `certify`: 3,379 MiB at 1,003,556 closed-loop DOF.
    pub const CERTIFY: Need = Need::measured("certify", 3530.0);
    /// `simulate`, 20 steps of one load case: 5,706 MiB at 1,003,506 DOF.
    pub const SIMULATE: Need = Need::measured("simulate", 5960.0);

    const fn measured(command: &'static str, bytes_per_dof: f64) -> Need {
        Need {
            command,
            bytes_per_dof: Some(bytes_per_dof),
        }
    }

    /// A command with no measurement of its own.
    pub const fn unmeasured(command: &'static str) -> Need {
        Need {
            command,
            bytes_per_dof: None,
        }
    }
}

static NEED: OnceLock<Need> = OnceLock::new();

/// Records what the running command needs (once per process, by the
/// dispatch); [`check`] reads it.
pub fn set_need(need: Need) {
    let _ = NEED.set(need);
}

/// Memory dashpot may count on: `DASHPOT_MEMORY_GB` when set, else what
/// the machine can give now ([`dashpot_batch::memory::available_bytes`]:
/// `MemAvailable`, or less under a cgroup limit).
pub fn available_bytes() -> Option<u64> {
    if let Ok(v) = std::env::var("DASHPOT_MEMORY_GB") {
        match v.trim().parse::<f64>() {
            Ok(gb) if gb > 0.0 && gb.is_finite() => return Some((gb * 1e9) as u64),
            _ => tracing::warn!(
                "DASHPOT_MEMORY_GB={v} is not a positive number of GB; ignored (the machine's available memory is used)"
            ),
        }
    }
    dashpot_batch::memory::available_bytes()
}

/// The estimate for a model of `n` DOF and what to say when it exceeds
/// `available` bytes (`None`: it fits, or nothing is known).
pub fn verdict(model: &Path, n: usize, need: Need, available: Option<u64>) -> Option<String> {
    let available = available? as f64;
    let (per_dof, how) = match need.bytes_per_dof {
        Some(b) => (b, format!("`{}` was measured at", need.command)),
        None => (
            ASSEMBLY_BYTES_PER_DOF,
            format!(
                "reading and assembling a model alone (before `{}` starts) was measured at",
                need.command
            ),
        ),
    };
    let estimate = per_dof * n as f64;
    (estimate > available).then(|| {
        format!(
            "{}: {n} DOF; {how} {:.1} kB per DOF at 10⁶ DOF, about {} for this model, and {} are available: the system will probably stop dashpot for lack of memory (a coarser model, e.g. a larger `element_size`, or a machine with more memory)",
            model.display(),
            per_dof / 1e3,
            bytes(estimate),
            bytes(available)
        )
    })
}

/// `3.2 GB`, or `740 MB` below a gigabyte.
fn bytes(b: f64) -> String {
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else {
        format!("{:.0} MB", b / 1e6)
    }
}

/// Warns (once, on stderr) when a model of `n` DOF will probably not fit
/// in memory for the command this process runs.
pub fn check(model: &Path, n: usize) {
    let need = NEED.get().copied().unwrap_or(Need::unmeasured("dashpot"));
    if let Some(message) = verdict(model, n, need, available_bytes()) {
        tracing::warn!("{message}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_warns_exactly_when_its_estimate_exceeds_what_is_available() {
        let p = Path::new("m.toml");
        let n = 1_000_000;
        // modes: 4.11 GB for 10⁶ DOF
        assert!(verdict(p, n, Need::MODES, Some(5_000_000_000)).is_none());
        let w = verdict(p, n, Need::MODES, Some(4_000_000_000)).expect("a warning");
        assert!(
            w.starts_with("m.toml: 1000000 DOF; `modes` was measured at 4.1 kB per DOF")
                && w.contains("about 4.1 GB for this model, and 4.0 GB are available"),
            "{w}"
        );
        // a command without a measurement is held to the assembly's need
        assert!(verdict(p, n, Need::unmeasured("frf"), Some(2_000_000_000)).is_none());
        let w = verdict(p, n, Need::unmeasured("frf"), Some(1_000_000_000)).expect("a warning");
        assert!(
            w.contains("before `frf` starts")
                && w.contains("about 1.5 GB for this model, and 1.0 GB are"),
            "{w}"
        );
        // nothing known: no warning
        assert!(verdict(p, usize::MAX / 2, Need::SIMULATE, None).is_none());
    }
}
