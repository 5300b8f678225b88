//! Options every command shares, and output paths that cannot be written:
//! refused with a message, nothing left behind.
mod cli_common;
use cli_common::{run, workspace};

#[test]
fn thread_counts_outside_one_to_256_are_refused_before_any_work() {
    let model = workspace("models/paper_example1.toml");
    for bad in ["0", "5000", "100000"] {
        run(["--threads", bad, "info", &model])
            .refused(&["--threads"])
            .no_panic();
    }
    run(["--threads", "1", "info", &model]).ok();
}

/// `--json DIR` where DIR is an existing directory: the finished
/// temporary file cannot be renamed onto it, and must not stay behind.
#[test]
fn a_json_path_that_is_a_directory_fails_and_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("out.json");
    std::fs::create_dir(&target).unwrap();
    let model = workspace("models/paper_example1.toml");
    let t = target.to_str().unwrap();
    run(["-q", "info", &model, "--json", t]).failed().no_panic();
    run(["-q", "modes", &model, "--count", "1", "--json", t])
        .failed()
        .no_panic();
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "out.json")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// `report --frf-points` takes 2 to 100000 (0 and 1 were silently 2).
#[test]
fn report_frf_points_outside_two_to_100000_are_refused() {
    for bad in ["0", "1", "100001"] {
        run(["report", "--frf-points", bad])
            .refused(&["--frf-points"])
            .no_panic();
    }
}
