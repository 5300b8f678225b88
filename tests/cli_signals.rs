//! How `dashpot` meets the signals a user sends it (Unix only).
//!
//! - A `simulate` stopped by a signal (`kill`, Ctrl-C, a closed
//!   terminal) leaves neither its MCAP/CSV files nor their temporary
//!   `.NAME.tmp-PID` files behind (they were left, one per output, as big
//!   as the run had got), says where it stopped, and ends by the signal.
//! - An `export` stopped the same way leaves neither its staging folder
//!   `.DIR.tmp-PID` (168 MB on the large station) nor a partial `DIR`,
//!   and an existing `DIR` keeps its files.
//! - A second signal ends a run at once, by its default action; a signal
//!   the process was started with ignored (as under `nohup`) stays
//!   ignored.
//! - Output into a closed pipe (`dashpot frf … | head -1`) ends the
//!   process quietly, as `cat` does, instead of panicking with "failed
//!   printing to stdout: Broken pipe".
#![cfg(unix)]
mod cli_common;

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cli_common::{file_names, root, write};

/// Starts a `simulate` of 5·10⁸ steps of a 1-DOF oscillator (minutes)
/// in `dir` with its MCAP and CSV outputs, the signals in `dispositions`
/// set to theirs (`SIG_DFL`, `SIG_IGN`) in the child before the `exec`,
/// and returns it once it streams into its temporary `.run.mcap.tmp-PID`.
fn long_simulation(
    dir: &std::path::Path,
    dispositions: &'static [(libc::c_int, libc::sighandler_t)],
) -> Child {
    let model = root().join("models/paper_example1.toml");
    let scen = write(
        dir,
        "long.toml",
        "[time]\ndt = 1e-6\nduration = 500.0\n[output]\nnodes = [1]\n\
         [[case]]\nname = \"decay\"\n[case.initial]\n\
         displacement = [{ node = 1, dir = \"ux\", value = 0.1 }]\n",
    );
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_dashpot"));
    // SAFETY: `signal` is async-signal-safe, as a `pre_exec` closure must be
    unsafe {
        cmd.pre_exec(move || {
            for &(sig, disposition) in dispositions {
                libc::signal(sig, disposition);
            }
            Ok(())
        });
    }
    let mut child = cmd
        .arg("simulate")
        .arg(&model)
        .arg("--scenario")
        .arg(&scen)
        .args(["-o", "run.mcap", "--csv", "csv"])
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // wait until the run streams into its temporary files
    let tmp = dir.join(format!(".run.mcap.tmp-{}", child.id()));
    let t0 = Instant::now();
    while !tmp.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no {} after 60 s",
            tmp.display()
        );
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// Sends `sig` (`-TERM`, …) to `child`.
fn send(child: &Child, sig: &str) {
    let sent = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success(), "kill {sig}");
}

/// Waits up to 60 s for `child` to end (killing it after that).
fn wait_end(mut child: Child) -> (std::process::ExitStatus, String) {
    let t1 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t1.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("still running 60 s after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (out.status, stderr)
}

#[test]
fn a_terminated_simulation_removes_its_partial_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let child = long_simulation(dir.path(), &[]);
    std::thread::sleep(Duration::from_millis(300));
    let stderr = terminate(child);
    assert!(
        stderr.contains("interrupted after step") && stderr.contains("nothing written"),
        "{stderr}"
    );
    let left: Vec<String> = file_names(dir.path())
        .into_iter()
        .chain(file_names(&dir.path().join("csv")))
        .filter(|n| n != "long.toml" && n != "csv")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// A signal the process ignored when it started (as `nohup` does with
/// SIGHUP; here SIGTERM) stays ignored while a run catches the others:
/// the run goes on.
#[test]
fn a_signal_ignored_at_start_stays_ignored_during_a_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = long_simulation(dir.path(), &[(libc::SIGTERM, libc::SIG_IGN)]);
    send(&child, "-TERM");
    std::thread::sleep(Duration::from_millis(500));
    let still = child.try_wait().unwrap();
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        still.is_none(),
        "the run ended on an ignored SIGTERM: {still:?}"
    );
}

/// A second signal ends the run at once, by its own default action: the
/// run gets no chance to say where it stopped. The run is stopped
/// (SIGSTOP) so that SIGINT and SIGTERM are both pending when it goes on
/// (SIGINT set to its default in the child: a test runner started in the
/// background ignores it, and its children would inherit that).
#[test]
fn a_second_signal_ends_a_simulation_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let child = long_simulation(dir.path(), &[(libc::SIGINT, libc::SIG_DFL)]);
    for sig in ["-STOP", "-INT", "-TERM", "-CONT"] {
        send(&child, sig);
    }
    let (status, stderr) = wait_end(child);
    // Linux delivers the lower-numbered signal first; either way the
    // second one ends it
    assert!(
        matches!(status.signal(), Some(2 | 15)),
        "{status:?}: {stderr}"
    );
    assert!(!stderr.contains("interrupted after step"), "{stderr}");
}

#[test]
fn output_into_a_closed_pipe_ends_quietly() {
    let model = root().join("models/station_small.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dashpot"))
        .arg("frf")
        .arg(&model)
        .args(["--input", "101:uz", "--output", "101:uz", "--points", "20"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // close the reading end before the model is even assembled
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?}: {stderr}", out.status);
}

/// Sends SIGTERM (not SIGINT: a test runner started in the background
/// may ignore SIGINT, and its children would inherit that) and waits for
/// the process to end, without a panic and by that signal; returns its
/// stderr.
fn terminate(child: Child) -> String {
    send(&child, "-TERM");
    let (status, stderr) = wait_end(child);
    assert_eq!(status.signal(), Some(15), "{status:?}: {stderr}");
    stderr
}

/// Starts `export` of the medium station into `out` and terminates it as
/// soon as its staging folder appears (the Matrix Market files of 10⁵ DOF
/// take about half a second to write, so the signal lands mid-write).
fn interrupted_export(dir: &std::path::Path) {
    let model = root().join("models/station_medium.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_dashpot"))
        .arg("export")
        .arg(&model)
        .args(["--format", "mtx", "-o", "out"])
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let staging = dir.join(format!(".out.tmp-{}", child.id()));
    let t0 = Instant::now();
    while !staging.exists() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no staging folder");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the export ended early"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let stderr = terminate(child);
    assert!(
        stderr.contains("export interrupted by signal 15: nothing written"),
        "{stderr}"
    );
}

#[test]
fn a_terminated_export_leaves_no_staging_folder_and_no_partial_output() {
    let dir = tempfile::tempdir().unwrap();
    interrupted_export(dir.path());
    let left = file_names(dir.path());
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn a_terminated_export_into_an_existing_folder_leaves_its_files_as_they_were() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    write(&out, "K.mtx", "old K");
    write(&out, "notes.txt", "mine");
    interrupted_export(dir.path());
    assert_eq!(file_names(dir.path()), ["out"]);
    assert_eq!(file_names(&out), ["K.mtx", "notes.txt"]);
    assert_eq!(std::fs::read_to_string(out.join("K.mtx")).unwrap(), "old K");
}
