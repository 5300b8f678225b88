//! How `dashpot` meets the signals a user sends it (Unix only).
//!
//! - A `simulate` stopped by a signal (`kill`, Ctrl-C, a closed
//!   terminal) leaves neither its MCAP/CSV files nor their temporary
//!   `.NAME.tmp-PID` files behind (they were left, one per output, as big
//!   as the run had got), says where it stopped, and ends by the signal.
//! - An `export` stopped the same way leaves neither its staging folder
//!   `.DIR.tmp-PID` (168 MB on the large station) nor a partial `DIR`,
//!   and an existing `DIR` keeps its files.
//! - Output into a closed pipe (`dashpot frf … | head -1`) ends the
//!   process quietly, as `cat` does, instead of panicking with "failed
//!   printing to stdout: Broken pipe".
#![cfg(unix)]
mod cli_common;

use std::os::unix::process::ExitStatusExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use cli_common::{file_names, root, write};

#[test]
fn a_terminated_simulation_removes_its_partial_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("models/paper_example1.toml");
    // 5e8 steps of a 1-DOF oscillator: minutes, so it is stopped midway
    let scen = write(
        dir.path(),
        "long.toml",
        "[time]\ndt = 1e-6\nduration = 500.0\n[output]\nnodes = [1]\n\
         [[case]]\nname = \"decay\"\n[case.initial]\n\
         displacement = [{ node = 1, dir = \"ux\", value = 0.1 }]\n",
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_dashpot"))
        .arg("simulate")
        .arg(&model)
        .arg("--scenario")
        .arg(&scen)
        .args(["-o", "run.mcap", "--csv", "csv"])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // wait until the run streams into its temporary files
    let tmp = dir.path().join(format!(".run.mcap.tmp-{}", child.id()));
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
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let mut child = child;
    let t1 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t1.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("still running 60 s after SIGTERM");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(15), "{:?}: {stderr}", out.status);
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
