//! The memory pre-flight: a model whose measured need per DOF exceeds the
//! memory the machine can give gets a warning before assembly, naming its
//! DOF, the estimate and what is available, and the run goes on
//! (`DASHPOT_MEMORY_GB` stands in for the machine's available memory).
mod cli_common;

use cli_common::{dashpot, workspace};

#[test]
fn a_model_too_large_for_the_memory_is_warned_about_and_still_runs() {
    let small = workspace("models/station_small.toml");
    // 1,842 DOF × 1.48 kB ≈ 2.7 MB to assemble, against 1 MB
    let r = dashpot()
        .args(["info", &small])
        .env("DASHPOT_MEMORY_GB", "0.001")
        .run()
        .ok();
    assert!(
        r.stderr
            .contains("station_small.toml: 1842 DOF; `info` was measured at 1.5 kB per DOF")
            && r.stderr
                .contains("about 3 MB for this model, and 1 MB are available"),
        "{}",
        r.stderr
    );
    assert!(r.stdout.contains("1842"), "{}", r.stdout);
    // modes needs more per DOF (4.1 kB): 7.6 MB against 5 MB, though the
    // model assembles in that
    let r = dashpot()
        .args(["modes", &small, "--count", "3"])
        .env("DASHPOT_MEMORY_GB", "0.005")
        .run()
        .ok();
    assert!(
        r.stderr.contains("`modes` was measured at 4.1 kB per DOF")
            && r.stderr
                .contains("about 8 MB for this model, and 5 MB are available"),
        "{}",
        r.stderr
    );
    assert!(
        r.stdout
            .contains("rigid-body modes: 6; completeness: found 6 of 6"),
        "{}",
        r.stdout
    );
    // a value that is not a size is named, and the machine's memory used
    for bad in ["abc", "-1", "0", "inf"] {
        let r = dashpot()
            .args(["info", &small])
            .env("DASHPOT_MEMORY_GB", bad)
            .run()
            .ok();
        assert!(
            r.stderr.contains(&format!(
                "DASHPOT_MEMORY_GB={bad} is not a positive number of GB; ignored"
            )) && !r.stderr.contains("lack of memory"),
            "{bad}: {}",
            r.stderr
        );
    }
    // enough memory: no word of it
    for gb in ["0.01", "100"] {
        let r = dashpot()
            .args(["modes", &small, "--count", "3"])
            .env("DASHPOT_MEMORY_GB", gb)
            .run()
            .ok();
        assert!(!r.stderr.contains("lack of memory"), "{gb}: {}", r.stderr);
    }
}
