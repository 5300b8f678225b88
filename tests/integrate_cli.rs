//! `dashpot simulate` through the binary: the digital-controller form
//! records the actuator forces u and the controller states xc on the same
//! channels as the assembled closed loop and agrees with it to first order
//! in h (CSV and MCAP); the energy account carries the numerical
//! dissipation; the scene respects `scene_max_segments` and says what it
//! dropped; `-q` silences the progress log.
mod cli_common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use cli_common::{dashpot, root};

/// `dashpot simulate ARGS`, asserted to succeed; (stdout, stderr).
fn simulate(args: &[&str]) -> (String, String) {
    let out = dashpot().arg("simulate").args(args).run().ok();
    (out.stdout, out.stderr)
}

/// Header and rows of a CSV file.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

fn scenario(dir: &Path, name: &str, dt: f64, form: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let every = (0.05 / dt).round() as usize;
    std::fs::write(
        &path,
        format!(
            "[time]\nscheme = \"average_acceleration\"\ndt = {dt}\nduration = 10.0\ncontroller = \"{form}\"\n\
             [output]\nevery = {every}\nnodes = [1]\n\
             [[case]]\nname = \"decay\"\n[case.initial]\ndisplacement = [{{ node = 1, dir = \"ux\", value = 0.1 }}]\n"
        ),
    )
    .unwrap();
    path
}

/// Messages per topic and the last message of each, from an MCAP file.
fn mcap_topics(path: &Path) -> HashMap<String, (usize, serde_json::Value)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: HashMap<String, (usize, serde_json::Value)> = HashMap::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        let e = out
            .entry(msg.channel.topic.clone())
            .or_insert((0, serde_json::Value::Null));
        e.0 += 1;
        e.1 = v;
    }
    out
}

#[test]
fn digital_form_records_u_and_xc_and_agrees_with_assembled_to_first_order() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("models/paper_example1.toml");
    let ctrl = root().join("models/controllers/paper_example1.toml");
    let mut errors = Vec::new();
    for dt in [2e-3, 1e-3] {
        let mut runs = Vec::new();
        for form in ["assembled", "digital"] {
            let tag = format!("{form}_{dt}");
            let scen = scenario(dir.path(), &tag, dt, form);
            let mcap = dir.path().join(format!("{tag}.mcap"));
            let csvdir = dir.path().join(&tag);
            simulate(&[
                model.to_str().unwrap(),
                "--controller",
                ctrl.to_str().unwrap(),
                "--scenario",
                scen.to_str().unwrap(),
                "-o",
                mcap.to_str().unwrap(),
                "--csv",
                csvdir.to_str().unwrap(),
                "-q",
            ]);
            // MCAP: the same channels in both forms, with their schemas
            let topics = mcap_topics(&mcap);
            for t in ["/actuators", "/controller", "/nodes", "/energy", "/sensors"] {
                assert!(topics.contains_key(t), "{form}: no {t} in {topics:?}");
            }
            assert_eq!(topics["/actuators"].0, topics["/nodes"].0);
            let energy = &topics["/energy"].1;
            assert!(energy["numerical"].is_number());
            runs.push((csvdir, topics));
        }
        let (a, d) = (&runs[0], &runs[1]);
        // the last MCAP messages carry the same fields
        for t in ["/actuators", "/controller"] {
            let (ka, kd): (Vec<_>, Vec<_>) = (
                a.1[t].1.as_object().unwrap().keys().collect(),
                d.1[t].1.as_object().unwrap().keys().collect(),
            );
            assert_eq!(ka, kd, "{t}: fields differ");
        }
        let mut err = 0.0f64;
        for group in ["actuators", "controller", "nodes"] {
            let (ha, ra) = csv(&a.0.join(format!("{group}.csv")));
            let (hd, rd) = csv(&d.0.join(format!("{group}.csv")));
            assert_eq!(ha, hd, "{group}: headers differ");
            assert!(ha.len() >= 2);
            assert_eq!(ra.len(), rd.len());
            let scale = ra
                .iter()
                .flat_map(|r| r[1..].iter())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "{group} is all zero");
            for (x, y) in ra.iter().zip(&rd) {
                assert!((x[0] - y[0]).abs() < 1e-9, "times differ");
                for (p, q) in x[1..].iter().zip(&y[1..]) {
                    err = err.max((p - q).abs() / scale);
                }
            }
        }
        errors.push(err);
    }
    // the digital form (zero-order hold, one-sample delay) is first order
    let rate = (errors[0] / errors[1]).log2();
    assert!(
        errors[1] < 2e-2 && (rate - 1.0).abs() < 0.25,
        "relative differences {errors:?}, rate {rate}"
    );
}

#[test]
fn scene_budget_is_respected_and_the_log_says_what_was_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("s.toml");
    std::fs::write(
        &scen,
        "[time]\nscheme = \"hht\"\nalpha = -0.1\ndt = 0.01\nduration = 0.05\n\
         [output]\nevery = 1\nscene_every = 1\nscene_max_segments = 300\n\
         [[case]]\nname = \"free\"\n[case.initial]\nvelocity = [{ node_set = \"wing1_tip\", dir = \"uz\", value = 0.01 }]\n",
    )
    .unwrap();
    let mcap = dir.path().join("s.mcap");
    let model = root().join("models/station_small.toml");
    let (stdout, stderr) = simulate(&[
        model.to_str().unwrap(),
        "--scenario",
        scen.to_str().unwrap(),
        "-o",
        mcap.to_str().unwrap(),
    ]);
    assert!(
        stderr.contains("scene:") && stderr.contains("budget 300"),
        "{stderr}"
    );
    assert!(stderr.contains("dropped"), "{stderr}");
    // progress lines when stderr is not a terminal
    assert!(stderr.contains("step 5/5"), "{stderr}");
    assert!(stdout.contains("numerical"), "{stdout}");
    let topics = mcap_topics(&mcap);
    let (count, scene) = &topics["/scene"];
    assert_eq!(*count, 6);
    let lines = scene["entities"][0]["lines"].as_array().unwrap();
    let points: usize = lines
        .iter()
        .map(|l| l["points"].as_array().unwrap().len())
        .sum();
    assert!(points > 0 && points <= 2 * 300, "{points} points");
    // -q: no log, no progress
    let (_, quiet) = simulate(&[
        model.to_str().unwrap(),
        "--scenario",
        scen.to_str().unwrap(),
        "-o",
        mcap.to_str().unwrap(),
        "-q",
    ]);
    assert!(quiet.trim().is_empty(), "-q printed: {quiet}");
}
