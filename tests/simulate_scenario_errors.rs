//! `dashpot simulate` refuses bad scenario files and output paths before
//! it computes anything, and every refusal names the scenario file and the
//! line of the offending key (`FILE:LINE: message`).
mod cli_common;

use std::path::Path;

use cli_common::{dashpot, root, write, Run};

const TIME: &str = "[time]\ndt = 0.01\nduration = 0.1\n";

/// `dashpot simulate` on paper_example1 with the scenario `text`, writing
/// `dir/run.mcap` (and `dir/csv` with `csv`).
fn simulate(dir: &Path, text: &str, csv: bool) -> Run {
    let scen = write(dir, "s.toml", text);
    let model = root().join("models/paper_example1.toml");
    let mut cmd = dashpot()
        .arg("simulate")
        .arg(&model)
        .arg("--scenario")
        .arg(&scen)
        .arg("-o")
        .arg(dir.join("run.mcap"))
        .arg("-q");
    if csv {
        cmd = cmd.arg("--csv").arg(dir.join("csv"));
    }
    cmd.run().no_panic()
}

/// Asserts that `text` is refused with `s.toml:LINE: ` and every needle,
/// and that nothing was written.
#[track_caller]
fn refused_at(text: &str, line: usize, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let run = simulate(dir.path(), text, true);
    let at = format!("s.toml:{line}: ");
    let mut all = vec![at.as_str()];
    all.extend(needles);
    run.refused(&all);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n != "s.toml")
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

fn force(keys: &str) -> String {
    format!("{TIME}[[case]]\nname = \"f\"\n[[case.force]]\n{keys}")
}

#[test]
fn a_force_takes_exactly_one_locator() {
    let msg = "give exactly one of `node`, `node_set`, `dof`";
    refused_at(
        &force("node = 1\nnode_set = \"all\"\ndir = \"ux\"\nfunction = \"constant\"\n"),
        8,
        &[msg],
    );
    refused_at(
        &force("node = 1\ndof = \"x\"\ndir = \"ux\"\nfunction = \"constant\"\n"),
        8,
        &[msg],
    );
    // none: the line of `function`
    refused_at(&force("dir = \"ux\"\nfunction = \"constant\"\n"), 8, &[msg]);
    // initial values too
    refused_at(
        &format!(
            "{TIME}[[case]]\nname = \"f\"\n[case.initial]\n\
             displacement = [{{ node = 1, node_set = \"all\", dir = \"ux\", value = 0.1 }}]\n"
        ),
        7,
        &[msg],
    );
}

#[test]
fn time_function_values_are_checked_at_their_line() {
    let f = |rest: &str| force(&format!("node = 1\ndir = \"ux\"\n{rest}"));
    refused_at(
        &f("function = \"harmonic\"\nfrequency = -1.0\n"),
        10,
        &["frequency = -1", "needs frequency > 0"],
    );
    refused_at(
        &f("function = \"harmonic\"\nfrequency = nan\n"),
        10,
        &["frequency = NaN", "finite"],
    );
    refused_at(
        &f("function = \"sine_sweep\"\nf0 = 0.0\nf1 = 2.0\nduration = 0.1\n"),
        10,
        &["f0 = 0", "needs f0 > 0"],
    );
    refused_at(
        &f("function = \"sine_sweep\"\nf0 = 1.0\nf1 = -2.0\nduration = 0.1\n"),
        11,
        &["f1 = -2", "needs f1 > 0"],
    );
    refused_at(
        &f("function = \"impulse\"\nstart = -1.0\n"),
        10,
        &["start = -1", "start >= 0"],
    );
    refused_at(
        &f("function = \"impulse\"\nduration = 0.0\n"),
        10,
        &["duration = 0", "needs duration > 0"],
    );
    refused_at(
        &f("function = \"constant\"\nscale = nan\n"),
        10,
        &["scale = NaN", "finite"],
    );
    refused_at(
        &f("function = \"constant\"\nscale = 1e305\n"),
        10,
        &["scale = 1e305", "1e300"],
    );
    refused_at(
        &f("function = \"constant\"\nscale = -inf\n"),
        10,
        &["scale = -inf"],
    );
    // a key the function ignores
    refused_at(
        &f("function = \"impulse\"\nfrequency = 2.0\n"),
        10,
        &["function `impulse` takes no `frequency`"],
    );
}

#[test]
fn initial_values_are_checked_at_their_line() {
    let init = |rest: &str| format!("{TIME}[[case]]\nname = \"f\"\n[case.initial]\n{rest}");
    refused_at(
        &init("displacement = [{ node = 1, dir = \"ux\", value = inf }]\n"),
        7,
        &["value = inf", "finite"],
    );
    refused_at(
        &init("velocity = [\n  { node = 1, dir = \"ux\", value = 1e301 },\n]\n"),
        8,
        &["value = 1e301"],
    );
    refused_at(
        &init("mode = 1\namplitude = nan\n"),
        8,
        &["amplitude = NaN"],
    );
    refused_at(&init("amplitude = 2.0\n"), 7, &["`amplitude` needs `mode`"]);
}

#[test]
fn output_keys_and_cases_are_checked() {
    let case = "[[case]]\nname = \"f\"\n";
    refused_at(
        &format!("{TIME}[output]\nevery = 0\n{case}"),
        5,
        &["every must be at least 1"],
    );
    refused_at(
        &format!("{TIME}[output]\nscene_scale = nan\n{case}"),
        5,
        &["scene_scale = NaN"],
    );
    refused_at(
        &format!("{TIME}[output]\nscene_scale = -2.0\n{case}"),
        5,
        &["scene_scale = -2", ">= 0"],
    );
    // no case at all: nothing to blame but the file
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), TIME, false).refused(&["s.toml: no load case", "[[case]]"]);
    // the same name twice
    refused_at(
        &format!("{TIME}{case}\n[[case]]\nname = \"f\"\n"),
        8,
        &["case name \"f\" used twice (first at line 5)"],
    );
    // names that write the same files
    refused_at(
        &format!("{TIME}[[case]]\nname = \"a b\"\n[[case]]\nname = \"a_b\"\n"),
        7,
        &["both become `a_b`"],
    );
}

#[test]
fn scheme_parameters_are_checked_at_their_line() {
    let t = |scheme: &str, key: &str| {
        format!(
            "[time]\nscheme = \"{scheme}\"\ndt = 0.01\nduration = 0.1\n{key}\n[[case]]\nname = \"f\"\n"
        )
    };
    refused_at(
        &t("average_acceleration", "alpha = 0.5"),
        5,
        &["scheme `average_acceleration` takes no `alpha`"],
    );
    refused_at(
        &t("hht", "rho_inf = 0.5"),
        5,
        &["scheme `hht` takes no `rho_inf` (its parameters: alpha)"],
    );
    refused_at(
        &t("generalized_alpha", "rho_inf = 2.0"),
        5,
        &["invalid parameter rho_inf = 2"],
    );
    refused_at(
        &t("hht", "alpha = 0.5"),
        5,
        &["invalid parameter alpha = 0.5: HHT"],
    );
    refused_at(
        &t("newmark", "beta = 0.0"),
        5,
        &["invalid parameter beta = 0"],
    );
    refused_at(
        &t("newmark", "gamma = 0.1"),
        5,
        &["invalid parameter gamma = 0.1"],
    );
}

#[test]
fn a_step_count_beyond_the_limit_is_refused_at_once() {
    let started = std::time::Instant::now();
    refused_at(
        "[time]\nduration = 0.1\ndt = 1e-300\n[[case]]\nname = \"f\"\n",
        3,
        &["1.000e299 steps", "limit of 1e9 steps"],
    );
    assert!(started.elapsed().as_secs() < 60);
}

#[test]
fn output_paths_are_checked_before_the_run() {
    let ok = format!("{TIME}[[case]]\nname = \"f\"\n");
    // -o an existing directory
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("run.mcap")).unwrap();
    simulate(dir.path(), &ok, false).refused(&["run.mcap", "is a directory"]);
    let left: Vec<_> = std::fs::read_dir(dir.path().join("run.mcap"))
        .unwrap()
        .collect();
    assert!(left.is_empty());
    // the same path for the MCAP file and the CSV folder
    let dir = tempfile::tempdir().unwrap();
    let scen = write(dir.path(), "s.toml", &ok);
    let out = dashpot()
        .current_dir(dir.path())
        .arg("simulate")
        .arg(root().join("models/paper_example1.toml"))
        .arg("--scenario")
        .arg(&scen)
        .args(["-o", "x", "--csv", "./x", "-q"])
        .run();
    out.refused(&["must be different paths"]);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["s.toml"], "left behind");
    // and a good scenario still runs
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), &ok, true).ok();
    assert!(dir.path().join("run.mcap").is_file());
    assert!(dir.path().join("csv/energy.csv").is_file());
}

/// With `scene_every = 0` the MCAP file has no scene, so the scene's other
/// keys did nothing: they are refused at their line.
#[test]
fn scene_keys_without_a_scene_are_refused() {
    let case = "[[case]]\nname = \"f\"\n";
    for key in ["scene_scale = 10.0", "scene_max_segments = 100"] {
        let name = key.split(' ').next().unwrap();
        refused_at(
            &format!("{TIME}[output]\nscene_every = 0\n{key}\n{case}"),
            6,
            &[
                &format!("{name} applies to the MCAP file's 3D scene"),
                "scene_every = 0 writes none",
            ],
        );
    }
    // with a scene they apply
    let dir = tempfile::tempdir().unwrap();
    simulate(
        dir.path(),
        &format!("{TIME}[output]\nscene_every = 1\nscene_scale = 10.0\n{case}"),
        false,
    )
    .ok();
}

/// `controller = "digital"` without `--controller` is refused at its line
/// before the model is read (here a model that does not exist).
#[test]
fn a_digital_form_without_a_controller_is_refused_before_the_model_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let scen = write(
        dir.path(),
        "s.toml",
        "[time]\ndt = 0.01\nduration = 0.1\ncontroller = \"digital\"\n[[case]]\nname = \"f\"\n",
    );
    dashpot()
        .arg("simulate")
        .arg(dir.path().join("missing.toml"))
        .arg("--scenario")
        .arg(&scen)
        .arg("-o")
        .arg(dir.path().join("run.mcap"))
        .run()
        .refused(&["s.toml:4: digital controller form needs --controller"])
        .no_panic();
}

/// A load frequency above the Nyquist frequency 1/(2 dt) is sampled at
/// fewer than two points per period (the run sees an aliased, lower
/// frequency): the run goes ahead, with a warning at that key's line; a
/// frequency below it gets none.
#[test]
fn a_load_frequency_above_the_nyquist_frequency_is_warned_about_at_its_line() {
    // dt = 0.01 s: Nyquist 50 Hz
    for (keys, line, warned) in [
        ("function = \"harmonic\"\nfrequency = 80.0\n", 10, true),
        ("function = \"harmonic\"\nfrequency = 5.0\n", 10, false),
        (
            "function = \"sine_sweep\"\nf0 = 1.0\nf1 = 120.0\nduration = 0.1\n",
            11,
            true,
        ),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let text = force(&format!("node = 1\ndir = \"ux\"\n{keys}"));
        let scen = write(dir.path(), "s.toml", &text);
        let run = dashpot()
            .arg("simulate")
            .arg(root().join("models/paper_example1.toml"))
            .arg("--scenario")
            .arg(&scen)
            .arg("-o")
            .arg(dir.path().join("run.mcap"))
            .run()
            .no_panic()
            .ok();
        let at = format!("s.toml:{line}: ");
        assert_eq!(
            run.stderr.contains("Nyquist"),
            warned,
            "{keys}: {}",
            run.stderr
        );
        if warned {
            assert!(run.stderr.contains(&at), "{keys}: {}", run.stderr);
        }
        assert!(dir.path().join("run.mcap").exists(), "{keys}: no recording");
    }
}
