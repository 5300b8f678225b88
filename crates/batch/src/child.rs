//! The real analyses: each runs the `dashpot` binary as a child process on
//! the case's generated files, with `--json` output, and measures the
//! child's peak resident memory with `wait4` (`ru_maxrss`). A child
//! process isolates memory and crashes: a case that aborts or is killed by
//! the kernel's OOM killer is a failed case, not a failed batch.
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::runner::{Analysis, AnalysisFailure, AnalysisOutput, CaseJob};
use crate::spec::AnalysisKind;

/// How a child process ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ChildExit {
    /// Exited with this code.
    Code(i32),
    /// Killed by this signal (9 is often the OOM killer).
    Signal(i32),
    /// Killed by us after the timeout.
    TimedOut,
}

/// A finished child: how it ended, its peak RSS and wall time.
#[derive(Clone, Debug)]
pub struct ChildRun {
    pub exit: ChildExit,
    pub peak_rss_bytes: u64,
    pub wall: Duration,
}

/// Runs `cmd` to completion, reaping it with `wait4` to read its peak RSS
/// (`ru_maxrss`, KiB on Linux). With a timeout, polls and kills the child
/// once it is exceeded.
pub fn run_child(mut cmd: Command, timeout: Option<Duration>) -> std::io::Result<ChildRun> {
    let t0 = Instant::now();
    let mut child = cmd.spawn()?;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: rusage is plain data; zeroed is a valid value.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let mut timed_out = false;
    loop {
        let flags = if timeout.is_some() { libc::WNOHANG } else { 0 };
        // SAFETY: pid is our own child, not yet reaped; pointers are valid.
        let r = unsafe { libc::wait4(pid, &mut status, flags, &mut usage) };
        if r == pid {
            break;
        }
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() == std::io::ErrorKind::Interrupted {
                continue;
            }
            return Err(e);
        }
        // r == 0: still running (WNOHANG)
        if let Some(t) = timeout {
            if t0.elapsed() > t && !timed_out {
                timed_out = true;
                let _ = child.kill();
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let exit = if timed_out {
        ChildExit::TimedOut
    } else if libc::WIFEXITED(status) {
        ChildExit::Code(libc::WEXITSTATUS(status))
    } else if libc::WIFSIGNALED(status) {
        ChildExit::Signal(libc::WTERMSIG(status))
    } else {
        ChildExit::Code(-1)
    };
    Ok(ChildRun {
        exit,
        peak_rss_bytes: (usage.ru_maxrss.max(0) as u64) * 1024,
        wall: t0.elapsed(),
    })
}

/// Makes the child end (by `SIGTERM`) when the batch that started it
/// does. Without it, a batch killed by `kill PID` or a scheduler left its
/// running analyses behind as orphans, computing on and writing into
/// their case folders after the batch was gone, and racing a `--resume`
/// run started into the same folder. `SIGTERM` lets a `simulate` child
/// remove its partial outputs; the case has no `result.json`, so
/// `--resume` runs it again. The signal is sent when the thread that
/// spawned the child ends, and that thread waits for the child in
/// [`run_child`], so it fires only when the whole batch goes.
#[cfg(target_os = "linux")]
pub fn end_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid, prctl and getppid are async-signal-safe and the
    // closure allocates nothing, as `pre_exec` requires.
    let parent = unsafe { libc::getpid() };
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the batch ended between fork and prctl: do not start
            if libc::getppid() != parent {
                return Err(std::io::Error::from(std::io::ErrorKind::Interrupted));
            }
            Ok(())
        });
    }
}

/// Elsewhere a child outlives a killed batch (no `PR_SET_PDEATHSIG`).
#[cfg(not(target_os = "linux"))]
pub fn end_with_parent(_cmd: &mut Command) {}

/// The last `n` non-empty lines of a log file (the child's error message).
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// One analysis run through the `dashpot` binary.
#[derive(Clone, Debug)]
pub struct ChildAnalysis {
    /// The `dashpot` executable (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    pub kind: AnalysisKind,
    /// Extra arguments from the batch spec's `[args]`.
    pub args: Vec<String>,
    /// `--threads` for the child (cores / jobs), so parallel cases do not
    /// oversubscribe the machine.
    pub threads: Option<usize>,
    pub timeout: Option<Duration>,
}

impl ChildAnalysis {
    /// The command line (without the executable) for `job`. The JSON output
    /// goes to `<dir>/<name>.json`.
    pub fn arguments(&self, job: &CaseJob<'_>) -> Vec<String> {
        let p = |x: &Path| x.display().to_string();
        let json = p(&job.dir.join(format!("{}.json", self.kind.name())));
        let model = p(job.model);
        let mut a: Vec<String> = Vec::new();
        if let Some(t) = self.threads {
            a.extend(["--threads".into(), t.to_string()]);
        }
        let ctrl = |a: &mut Vec<String>| {
            if let Some(c) = job.controller {
                a.extend(["--controller".into(), p(c)]);
            }
        };
        match self.kind {
            AnalysisKind::Info => a.extend(["info".into(), model, "--json".into(), json]),
            AnalysisKind::Modes => a.extend(["modes".into(), model, "--json".into(), json]),
            AnalysisKind::Damped => {
                a.extend(["modes".into(), model]);
                ctrl(&mut a);
                a.extend(["--damped".into(), "--json".into(), json]);
            }
            AnalysisKind::Certify => {
                a.extend(["certify".into(), model]);
                ctrl(&mut a);
                a.extend(["--json".into(), json]);
            }
            AnalysisKind::Simulate => {
                a.extend(["simulate".into(), model]);
                ctrl(&mut a);
                if let Some(s) = job.scenario {
                    a.extend(["--scenario".into(), p(s)]);
                }
                a.extend(["-o".into(), p(&job.dir.join("run.mcap"))]);
            }
            AnalysisKind::Report => {
                a.extend(["report".into(), model]);
                ctrl(&mut a);
                a.extend([
                    "-o".into(),
                    p(&job.dir.join("report.html")),
                    "--json".into(),
                    json,
                ]);
            }
        }
        a.extend(self.args.iter().cloned());
        a
    }

    /// Whether this analysis writes a JSON file.
    fn writes_json(&self) -> bool {
        !matches!(self.kind, AnalysisKind::Simulate)
    }
}

impl Analysis for ChildAnalysis {
    fn name(&self) -> &str {
        self.kind.name()
    }

    fn run(&self, job: &CaseJob<'_>) -> Result<AnalysisOutput, AnalysisFailure> {
        let json_path = job.dir.join(format!("{}.json", self.kind.name()));
        let log_path = job.dir.join(format!("{}.log", self.kind.name()));
        let _ = std::fs::remove_file(&json_path); // never read a stale output
        let log = File::create(&log_path)
            .map_err(|e| AnalysisFailure::new(format!("{}: {e}", log_path.display())))?;
        let log2 = log
            .try_clone()
            .map_err(|e| AnalysisFailure::new(format!("{}: {e}", log_path.display())))?;
        let mut cmd = Command::new(&self.exe);
        end_with_parent(&mut cmd);
        cmd.args(self.arguments(job))
            .stdin(Stdio::null())
            .stdout(Stdio::from(log))
            .stderr(Stdio::from(log2))
            .env("NO_COLOR", "1");
        let run = run_child(cmd, self.timeout)
            .map_err(|e| AnalysisFailure::new(format!("cannot run {}: {e}", self.exe.display())))?;
        let peak = Some(run.peak_rss_bytes);
        // a JSON the child wrote before failing (e.g. a `not certified`
        // certificate) still goes into the summary
        let written = || -> Option<serde_json::Value> {
            serde_json::from_str(&std::fs::read_to_string(&json_path).ok()?).ok()
        };
        let fail = |what: String| AnalysisFailure {
            message: {
                let t = tail(&log_path, 3);
                if t.is_empty() {
                    what
                } else {
                    format!("{what}: {t}")
                }
            },
            peak_rss_bytes: peak,
            json: written(),
        };
        match run.exit {
            ChildExit::Code(0) => {}
            ChildExit::Code(c) => return Err(fail(format!("exit code {c}"))),
            ChildExit::Signal(s) => {
                let hint = if s == libc::SIGKILL {
                    " (SIGKILL: out of memory?)"
                } else {
                    ""
                };
                return Err(fail(format!("killed by signal {s}{hint}")));
            }
            ChildExit::TimedOut => {
                return Err(fail(format!(
                    "timed out after {:.0} s",
                    self.timeout.unwrap_or_default().as_secs_f64()
                )))
            }
        }
        let json = if self.writes_json() {
            let text = std::fs::read_to_string(&json_path)
                .map_err(|e| fail(format!("no JSON output {}: {e}", json_path.display())))?;
            Some(
                serde_json::from_str(&text)
                    .map_err(|e| fail(format!("bad JSON in {}: {e}", json_path.display())))?,
            )
        } else {
            None
        };
        Ok(AnalysisOutput {
            json,
            peak_rss_bytes: peak,
        })
    }
}
