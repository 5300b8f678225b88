//! The one runner of the CLI tests: run the `dashpot` binary built for
//! this test target with arguments, keep its exit status, stdout and
//! stderr, and assert on them with messages that show the command line and
//! what the program printed.
//!
//! ```ignore
//! mod cli_common;
//! use cli_common::{dashpot, run};
//! let out = run(["info", &cli_common::workspace("models/paper_example1.toml")]).ok();
//! assert!(out.stdout.contains("DOF"));
//! run(["modes", "nowhere.toml"]).refused(&["nowhere.toml"]);
//! let out = dashpot().current_dir(dir).arg("report").arg(&model).run();
//! ```
#![allow(dead_code)]
use std::collections::BTreeSet;
use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

/// The workspace root (where `models/` is).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `rel` below the workspace root, as a string argument.
pub fn workspace(rel: &str) -> String {
    format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    p
}

/// A JSON file, parsed (the path in the panic message).
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The names of the entries of `dir`, sorted; none when it does not exist.
pub fn file_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The case folders of a batch output folder `out`, sorted.
pub fn case_dirs(out: &Path) -> Vec<String> {
    file_names(&out.join("cases"))
}

/// The keys of a JSON object (for exact-schema checks).
pub fn keys(v: &serde_json::Value) -> BTreeSet<&str> {
    v.as_object()
        .unwrap_or_else(|| panic!("not a JSON object: {v}"))
        .keys()
        .map(|k| k.as_str())
        .collect()
}

/// `dashpot` with its arguments, not yet run.
pub struct Dashpot {
    cmd: Command,
    args: Vec<OsString>,
}

/// The `dashpot` binary of this build, without arguments.
pub fn dashpot() -> Dashpot {
    Dashpot {
        cmd: Command::new(env!("CARGO_BIN_EXE_dashpot")),
        args: Vec::new(),
    }
}

/// `dashpot ARGS`, run to completion in the current directory.
pub fn run<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    dashpot().args(args).run()
}

impl Dashpot {
    pub fn arg(mut self, a: impl AsRef<OsStr>) -> Self {
        self.args.push(a.as_ref().to_owned());
        self.cmd.arg(a);
        self
    }

    pub fn args<I, S>(mut self, args: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: AsRef<OsStr>,
    {
        for a in args {
            self = self.arg(a);
        }
        self
    }

    /// Sets an environment variable for the run.
    pub fn env(mut self, key: &str, value: impl AsRef<OsStr>) -> Self {
        self.cmd.env(key, value);
        self
    }

    /// Runs in `dir` (relative paths in the arguments are relative to it).
    pub fn current_dir(mut self, dir: impl AsRef<Path>) -> Self {
        self.cmd.current_dir(dir);
        self
    }

    /// Runs to completion and keeps what it printed.
    pub fn run(mut self) -> Run {
        let command = self.command_line();
        let out = self
            .cmd
            .output()
            .unwrap_or_else(|e| panic!("`{command}` did not start: {e}"));
        Run {
            command,
            status: out.status,
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// Starts it in the background with its output discarded (for tests
    /// that kill it midway).
    pub fn spawn_quiet(mut self) -> Child {
        let command = self.command_line();
        self.cmd
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("`{command}` did not start: {e}"))
    }

    fn command_line(&self) -> String {
        std::iter::once("dashpot".to_string())
            .chain(self.args.iter().map(|a| a.to_string_lossy().into_owned()))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// A finished run: exit status and output.
#[derive(Debug)]
pub struct Run {
    /// The command line, for messages.
    pub command: String,
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    pub fn success(&self) -> bool {
        self.status.success()
    }

    fn shown(&self) -> String {
        format!(
            "`{}` ({}):\n--- stdout\n{}\n--- stderr\n{}",
            self.command, self.status, self.stdout, self.stderr
        )
    }

    /// Asserts exit status 0.
    #[track_caller]
    pub fn ok(self) -> Self {
        assert!(self.success(), "failed: {}", self.shown());
        self
    }

    /// Asserts a non-zero exit status.
    #[track_caller]
    pub fn failed(self) -> Self {
        assert!(!self.success(), "accepted (exit 0): {}", self.shown());
        self
    }

    /// Asserts that stderr contains every one of `needles`.
    #[track_caller]
    pub fn says(self, needles: &[&str]) -> Self {
        for n in needles {
            assert!(
                self.stderr.contains(n),
                "stderr does not say {n:?}: {}",
                self.shown()
            );
        }
        self
    }

    /// A non-zero exit whose stderr names every one of `needles`.
    #[track_caller]
    pub fn refused(self, needles: &[&str]) -> Self {
        self.failed().says(needles)
    }

    /// Asserts that stderr shows no Rust panic.
    #[track_caller]
    pub fn no_panic(self) -> Self {
        assert!(
            !self.stderr.contains("panicked"),
            "panicked: {}",
            self.shown()
        );
        self
    }
}
