//! `dashpot batch` and `dashpot export` through the real binary: a sweep of
//! the paper's Example 1 gives f1 = 1/(2π√m) per case and a certified
//! closed loop; a case with a bad parameter fails alone; shards merge to the
//! whole batch; SIGKILL of the batch process midway then `--resume` runs
//! every unfinished case once and leaves finished ones untouched; the PETSc
//! export reads back to the assembled K, M, D.
mod cli_common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use cli_common::{case_dirs, dashpot, root, run};

/// A batch over Example 1 written into `dir`: plant mass × controller dashpot.
fn write_batch(dir: &Path, masses: &str, dashpots: &str) -> PathBuf {
    let m = root().join("models");
    let text = format!(
        "name = \"ex1\"\nmodel = {:?}\ncontroller = {:?}\nanalyses = [\"info\", \"modes\", \"certify\", \"damped\"]\n[args]\nmodes = [\"--count\", \"1\"]\ndamped = [\"--count\", \"2\"]\n[sweep.model]\n\"chain.masses.0\" = {masses}\n[sweep.controller]\n\"dashpot.0.c\" = {dashpots}\n",
        m.join("paper_example1.toml").display().to_string(),
        m.join("controllers/paper_example1.toml").display().to_string(),
    );
    let p = dir.join("ex1.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn rows(csv: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    (
        header,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// The smallest damping ratio `ζ = −Re λ / |λ|` of the closed loop of
/// models/controllers/paper_example1.toml on a plant of mass `m` (k = 1):
/// `Mt = diag(m, 0.5)`, `Kt = [[11, −10], [−10, 10]]`, `Dt = diag(0, c)`;
/// roots of `det(λ²Mt + λDt + Kt)` from the eigenvalues of the 4×4
/// companion matrix (nalgebra, dense: independent of dashpot's TOAR).
fn example1_min_damping_ratio(m: f64, c: f64) -> f64 {
    let (mc, kc, k) = (0.5, 10.0, 1.0);
    // det = (mλ² + k + kc)(mcλ² + cλ + kc) − kc² = a4λ⁴ + a3λ³ + a2λ² + a1λ + a0
    let a = [
        m * mc,
        m * c,
        m * kc + mc * (k + kc),
        c * (k + kc),
        (k + kc) * kc - kc * kc,
    ];
    let mut comp = nalgebra::Matrix4::<f64>::zeros();
    for j in 0..4 {
        comp[(0, j)] = -a[j + 1] / a[0];
    }
    for i in 1..4 {
        comp[(i, i - 1)] = 1.0;
    }
    comp.complex_eigenvalues()
        .iter()
        .map(|l| -l.re / l.norm())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn example1_sweep_gives_analytic_frequencies_and_certificates() {
    let dir = tempfile::tempdir().unwrap();
    let batch = write_batch(dir.path(), "[1.0, 2.0, 4.0]", "[0.1, 1.0]");
    let out = dir.path().join("out");
    run([
        "batch",
        batch.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ])
    .ok();
    let (h, r) = rows(&out.join("summary.csv"));
    assert_eq!(r.len(), 6);
    let (m, c, zeta) = (
        col(&h, "model.chain.masses.0"),
        col(&h, "controller.dashpot.0.c"),
        col(&h, "min_damping_ratio"),
    );
    let (f1, dof, verdict, status, peak) = (
        col(&h, "f1_hz"),
        col(&h, "dof"),
        col(&h, "verdict"),
        col(&h, "status"),
        col(&h, "peak_rss_mb"),
    );
    for row in &r {
        assert_eq!(row[status], "ok");
        assert_eq!(row[dof], "1");
        let mass: f64 = row[m].parse().unwrap();
        let f: f64 = row[f1].parse().unwrap();
        // plant alone: k = 1 N/m, ω = sqrt(k/m)
        let exact = 1.0 / (2.0 * std::f64::consts::PI * mass.sqrt());
        assert!(
            (f - exact).abs() < 1e-9 * exact,
            "m = {mass}: f1 = {f}, exact {exact}"
        );
        assert_eq!(row[verdict], "asymptotically stable");
        // min ζ of the closed loop (from the `damped` analysis) against the
        // roots of its characteristic polynomial
        let c: f64 = row[c].parse().unwrap();
        let exact = example1_min_damping_ratio(mass, c);
        let z: f64 = row[zeta].parse().unwrap();
        assert!(
            (z - exact).abs() < 1e-8,
            "m = {mass}, c = {c}: min ζ = {z}, exact {exact}"
        );
        // a child's peak RSS was measured
        assert!(row[peak].parse::<f64>().unwrap() > 1.0);
    }
    // --list prints the same cases, one line each
    let l = run(["batch", batch.to_str().unwrap(), "--list"]).ok();
    assert_eq!(l.stdout.lines().count(), 6);
}

#[test]
fn a_bad_case_fails_alone_and_shards_merge() {
    let dir = tempfile::tempdir().unwrap();
    // a negative plant mass is a user error in that case only
    let batch = write_batch(dir.path(), "[1.0, -1.0, 3.0]", "[0.5]");
    let out = dir.path().join("out");
    for i in 0..2 {
        let o = run([
            "batch",
            batch.to_str().unwrap(),
            "--shard",
            &format!("{i}/2"),
            "--out",
            out.to_str().unwrap(),
        ]);
        let shard_csv = out.join(format!("summary.shard-{i}-of-2.csv"));
        assert!(shard_csv.exists());
        // shard 0 holds cases 0 and 2 (fine), shard 1 the bad case 1
        assert_eq!(o.success(), i == 0, "{o:?}");
    }
    let merged = dir.path().join("merged");
    run([
        "batch",
        "--merge",
        out.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ])
    .ok();
    let (h, r) = rows(&merged.join("summary.csv"));
    assert_eq!(r.len(), 3);
    let (status, m, err) = (
        col(&h, "status"),
        col(&h, "model.chain.masses.0"),
        col(&h, "error"),
    );
    for row in &r {
        if row[m] == "-1.0" {
            assert_eq!(row[status], "failed");
            assert!(row[err].contains("info"), "{}", row[err]);
        } else {
            assert_eq!(row[status], "ok");
        }
    }
}

#[test]
fn sigkill_then_resume_loses_nothing_and_repeats_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let batch = write_batch(
        dir.path(),
        "{ start = 1.0, stop = 4.0, count = 7 }",
        "[0.1, 0.2, 0.4, 0.8]",
    );
    let out = dir.path().join("out");
    let mut child = dashpot()
        .args([
            "batch",
            batch.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .spawn_quiet();
    let results = |out: &Path| -> Vec<(String, String)> {
        let Ok(rd) = std::fs::read_dir(out.join("cases")) else {
            return vec![];
        };
        let mut v: Vec<(String, String)> = rd
            .filter_map(|e| {
                let p = e.ok()?.path().join("result.json");
                let text = std::fs::read_to_string(&p).ok()?;
                Some((
                    p.parent()?.file_name()?.to_string_lossy().into_owned(),
                    text,
                ))
            })
            .collect();
        v.sort();
        v
    };
    let t0 = Instant::now();
    while results(&out).len() < 3 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    std::thread::sleep(Duration::from_millis(300)); // orphaned analyses end
    let before = results(&out);
    assert!(before.len() >= 3, "{} results", before.len());
    let o = run([
        "batch",
        batch.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--resume",
    ])
    .ok();
    let stdout = &o.stdout;
    let after = results(&out);
    assert_eq!(after.len(), 28);
    // finished cases untouched (same bytes: not run again) ...
    for (id, text) in &before {
        let now = &after.iter().find(|(i, _)| i == id).unwrap().1;
        assert_eq!(text, now, "case {id} was redone");
    }
    // ... and the run says how many it skipped and ran
    let expected = format!(
        "({} run now, {} already done)",
        28 - before.len(),
        before.len()
    );
    assert!(stdout.contains(&expected), "{stdout} / {expected}");
    let (h, r) = rows(&out.join("summary.csv"));
    assert_eq!(r.len(), 28);
    let status = col(&h, "status");
    assert!(r.iter().all(|row| row[status] == "ok"));
}

#[test]
fn petsc_export_reads_back_to_the_assembled_matrices() {
    let dir = tempfile::tempdir().unwrap();
    let model = root().join("models/paper_example2.toml");
    let out = dir.path().join("petsc");
    run([
        "export",
        model.to_str().unwrap(),
        "--format",
        "petsc",
        "-o",
        out.to_str().unwrap(),
    ])
    .ok();
    let mesh = dashpot_fem::spec::load_spec_file(&model).unwrap();
    let sys = dashpot_fem::assembly::assemble(&mesh).unwrap();
    for (name, a) in [("K", &sys.K), ("M", &sys.M), ("D", &sys.D)] {
        let back = dashpot_io::petsc::read_petsc_mat(&out.join(format!("{name}.petsc"))).unwrap();
        let ea: Vec<_> = dashpot_core::sparse::entries(a).collect();
        let eb: Vec<_> = dashpot_core::sparse::entries(&back).collect();
        assert_eq!(ea, eb, "{name}");
    }
    // the closed loop with a controller: more DOF, still symmetric
    let ctrl = root().join("models/controllers/paper_example2.toml");
    let out2 = dir.path().join("closed");
    run([
        "export",
        model.to_str().unwrap(),
        "--controller",
        ctrl.to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
    ])
    .ok();
    let kt = dashpot_io::petsc::read_petsc_mat(&out2.join("K.petsc")).unwrap();
    assert!(kt.nrows() > sys.n());
    assert!(dashpot_core::sparse::max_asymmetry(&kt)
        .is_none_or(|(_, _, a, b)| (a - b).abs() <= 1e-12 * a.abs().max(b.abs())));
    // a bad model is an error naming the file, not a panic
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[chain]\nmasses = [1.0]\nbogus = 3\n").unwrap();
    run([
        "export",
        bad.to_str().unwrap(),
        "-o",
        dir.path().join("x").to_str().unwrap(),
    ])
    .refused(&["bad.toml", "bogus"]);
}

/// A one-analysis (`info`) study over Example 1 in `dir/{file}`: fast
/// cases. `sweep` is the `[sweep.model]` body.
fn write_info_batch(dir: &Path, file: &str, name: &str, sweep: &str) -> PathBuf {
    let m = root().join("models");
    let text = format!(
        "name = {name:?}\nmodel = {:?}\ncontroller = {:?}\nanalyses = [\"info\"]\n[sweep.model]\n{sweep}\n",
        m.join("paper_example1.toml").display().to_string(),
        m.join("controllers/paper_example1.toml").display().to_string(),
    );
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_used_output_folder_refuses_another_study() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_info_batch(
        dir.path(),
        "a.toml",
        "masses",
        "\"chain.masses.0\" = [1.0, 2.0, 3.0]",
    );
    let b = write_info_batch(
        dir.path(),
        "b.toml",
        "springs",
        "\"chain.link.0.k\" = [5.0, 6.0]",
    );
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    run(["batch", a.to_str().unwrap(), "--out", o]).ok();
    let before = case_dirs(&out);
    assert_eq!(before.len(), 3);
    let summary = std::fs::read(out.join("summary.csv")).unwrap();
    // another study: refused before anything is written, naming the
    // folder, both studies and what to do
    run(["batch", b.to_str().unwrap(), "--out", o])
        .refused(&[
            o,
            "another study",
            "`masses`",
            "`springs`",
            "model.chain.link.0.k",
            "--out",
        ])
        .no_panic();
    run([
        "batch",
        b.to_str().unwrap(),
        "--out",
        o,
        "--resume",
        "--shard",
        "1/2",
    ])
    .refused(&[o, "another study"]);
    assert_eq!(case_dirs(&out), before);
    assert_eq!(std::fs::read(out.join("summary.csv")).unwrap(), summary);
    // the same study again (resumed): its finished cases are kept
    let r = run(["batch", a.to_str().unwrap(), "--out", o, "--resume"]).ok();
    assert!(
        r.stdout.contains("(0 run now, 3 already done)"),
        "{}",
        r.stdout
    );
    // a fresh folder takes the other study
    let fresh = dir.path().join("fresh");
    run([
        "batch",
        b.to_str().unwrap(),
        "--out",
        fresh.to_str().unwrap(),
    ])
    .ok();
    assert_eq!(case_dirs(&fresh).len(), 2);
    // and merging the two studies' folders is refused, naming both
    let merged = dir.path().join("merged");
    run([
        "batch",
        "--merge",
        o,
        fresh.to_str().unwrap(),
        "--out",
        merged.to_str().unwrap(),
    ])
    .refused(&[
        o,
        fresh.to_str().unwrap(),
        "different studies",
        "model.chain.masses.0",
        "model.chain.link.0.k",
    ])
    .no_panic();
    assert!(!merged.exists());
}

#[test]
fn list_checks_the_cases_as_a_run_would() {
    let dir = tempfile::tempdir().unwrap();
    let base = root().join("models/paper_example1.toml");
    let base = base.to_str().unwrap();
    // a negative mass fails the model's validation
    let bad = write_info_batch(
        dir.path(),
        "bad.toml",
        "bad",
        "\"chain.masses.0\" = [1.0, -2.0, 3.0]",
    );
    let l = run(["batch", bad.to_str().unwrap(), "--list"])
        .refused(&[
            "model.chain.masses.0=-2.0",
            base,
            "masses[0]",
            "must be positive",
            "1 of 3 cases",
        ])
        .no_panic();
    assert_eq!(l.stdout.lines().count(), 3, "{}", l.stdout);
    assert!(
        !l.stderr.contains("=1.0)"),
        "a valid case reported: {}",
        l.stderr
    );
    // an override that cannot be applied fails the case at setup
    let bad = write_info_batch(
        dir.path(),
        "bad2.toml",
        "bad2",
        "\"chain.masses.3\" = [1.0]",
    );
    run(["batch", bad.to_str().unwrap(), "--list"]).refused(&[
        "setup",
        base,
        "cannot set `chain.masses.3`",
        "out of range",
    ]);
    // a controller value the controller spec refuses
    let ctrl = dir.path().join("ctrl.toml");
    let m = root().join("models");
    std::fs::write(
        &ctrl,
        format!(
            "model = {:?}\ncontroller = {:?}\nanalyses = [\"certify\"]\n[sweep.controller]\n\"dashpot.0.c\" = [0.5, -1.0]\n",
            m.join("paper_example1.toml").display().to_string(),
            m.join("controllers/paper_example1.toml").display().to_string(),
        ),
    )
    .unwrap();
    let c = run(["batch", ctrl.to_str().unwrap(), "--list"]).refused(&[
        "controller.dashpot.0.c=-1.0",
        "controllers/paper_example1.toml",
        "1 of 2 cases",
    ]);
    assert!(!c.stderr.contains("=0.5)"), "{}", c.stderr);
    // a valid study lists with exit 0 and nothing on stderr
    let good = write_info_batch(
        dir.path(),
        "good.toml",
        "good",
        "\"chain.masses.0\" = [1.0, 2.0]",
    );
    let g = run(["batch", good.to_str().unwrap(), "--list"]).ok();
    assert_eq!(g.stdout.lines().count(), 2);
    assert!(!g.stderr.contains("error"), "{}", g.stderr);
}

#[test]
fn verbose_batch_logs_each_case() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_info_batch(dir.path(), "a.toml", "v", "\"chain.masses.0\" = [1.0, 2.0]");
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    // without -v: no line per case
    let quiet = run(["batch", a.to_str().unwrap(), "--out", o]).ok();
    assert!(!quiet.stderr.contains("case "), "{}", quiet.stderr);
    let ids = case_dirs(&out);
    assert_eq!(ids.len(), 2);
    // -v: started and finished with its time, per case
    std::fs::remove_dir_all(&out).unwrap();
    let v = run(["-v", "batch", a.to_str().unwrap(), "--out", o]).ok();
    for id in &ids {
        assert!(
            v.stderr
                .contains(&format!("case {id} (model.chain.masses.0=")),
            "{}",
            v.stderr
        );
    }
    assert_eq!(v.stderr.matches(": started").count(), 2, "{}", v.stderr);
    assert_eq!(v.stderr.matches(": ok in ").count(), 2, "{}", v.stderr);
    assert!(
        v.stderr.contains("(info "),
        "per-analysis time: {}",
        v.stderr
    );
    // resumed: skipped cases are said so
    let r = run(["batch", a.to_str().unwrap(), "--out", o, "--resume", "-v"]).ok();
    assert_eq!(
        r.stderr.matches("skipped, already ok").count(),
        2,
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains(": started"), "{}", r.stderr);
    // a failed case: the warning always, its time with -v
    let bad = write_info_batch(
        dir.path(),
        "bad.toml",
        "b",
        "\"chain.masses.0\" = [1.0, -1.0]",
    );
    let out = dir.path().join("bad");
    let plain = run([
        "batch",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .failed();
    assert_eq!(
        plain.stderr.matches(" failed: size: info").count(),
        1,
        "{}",
        plain.stderr
    );
    assert!(!plain.stderr.contains(": failed in "), "{}", plain.stderr);
    std::fs::remove_dir_all(&out).unwrap();
    let v = run([
        "-v",
        "batch",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .failed();
    assert_eq!(
        v.stderr.matches(" failed: size: info").count(),
        1,
        "{}",
        v.stderr
    );
    assert_eq!(
        v.stderr.matches("=-1.0): failed in ").count(),
        1,
        "{}",
        v.stderr
    );
    assert_eq!(v.stderr.matches(": ok in ").count(), 1, "{}", v.stderr);
}

/// `-q`: only errors on stderr. The header line and the progress bar were
/// printed anyway; the default run still prints the header.
#[test]
fn quiet_batch_prints_nothing_but_errors() {
    let dir = tempfile::tempdir().unwrap();
    let a = write_info_batch(dir.path(), "q.toml", "q", "\"chain.masses.0\" = [1.0, 2.0]");
    let out = dir.path().join("q");
    let o = out.to_str().unwrap();
    let quiet = run(["-q", "batch", a.to_str().unwrap(), "--out", o]).ok();
    assert!(quiet.stderr.is_empty(), "{}", quiet.stderr);
    assert_eq!(case_dirs(&out).len(), 2);
    std::fs::remove_dir_all(&out).unwrap();
    let plain = run(["batch", a.to_str().unwrap(), "--out", o]).ok();
    assert!(
        plain.stderr.contains("batch q: 2 cases"),
        "{}",
        plain.stderr
    );
}

/// An `info` study over a copy of Example 1's model in `dir/model.toml`
/// (its spring stiffness `k`), swept over the first mass.
fn write_copied_model_batch(dir: &Path, k: &str) -> PathBuf {
    let model = std::fs::read_to_string(root().join("models/paper_example1.toml")).unwrap();
    let model = model.replace("k = 1.0", &format!("k = {k}"));
    assert!(model.contains(&format!("k = {k}")));
    std::fs::write(dir.join("model.toml"), model).unwrap();
    let p = dir.join("copied.toml");
    std::fs::write(
        &p,
        "name = \"copied\"\nmodel = \"model.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"chain.masses.0\" = [1.0, 2.0]\n",
    )
    .unwrap();
    p
}

#[test]
fn a_used_output_folder_refuses_the_same_keys_over_another_model() {
    let dir = tempfile::tempdir().unwrap();
    let batch = write_copied_model_batch(dir.path(), "1.0");
    let b = batch.to_str().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    run(["batch", b, "--out", o]).ok();
    let before = case_dirs(&out);
    assert_eq!(before.len(), 2);
    let summary = std::fs::read(out.join("summary.csv")).unwrap();
    let plan = std::fs::read(out.join("plan.json")).unwrap();
    // the base model edited: the same keys, another model. Refused before
    // anything is written, naming the base file
    write_copied_model_batch(dir.path(), "4.0");
    for extra in [&[][..], &["--resume", "--shard", "1/2"][..]] {
        run(["batch", b, "--out", o].iter().chain(extra))
            .refused(&[
                o,
                "another study",
                "base model model.toml",
                "content differs",
            ])
            .no_panic();
    }
    assert_eq!(case_dirs(&out), before);
    assert_eq!(std::fs::read(out.join("summary.csv")).unwrap(), summary);
    assert_eq!(std::fs::read(out.join("plan.json")).unwrap(), plan);
    // a fresh folder takes it; merging the two folders is refused
    let fresh = dir.path().join("fresh");
    let f = fresh.to_str().unwrap();
    run(["batch", b, "--out", f]).ok();
    let merged = dir.path().join("merged");
    let m = merged.to_str().unwrap();
    run(["batch", "--merge", o, f, "--out", m])
        .refused(&[o, f, "different studies", "base model model.toml"])
        .no_panic();
    assert!(!merged.exists());

    // a plan.json of an earlier dashpot (no base files): taken on its
    // sweep keys, with a warning, and resumed
    write_copied_model_batch(dir.path(), "1.0");
    let mut old: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("plan.json")).unwrap()).unwrap();
    old.as_object_mut().unwrap().remove("base_files").unwrap();
    std::fs::write(out.join("plan.json"), old.to_string()).unwrap();
    let r = run(["batch", b, "--out", o, "--resume"])
        .ok()
        .says(&["plan.json does not record the base files", "unknown"]);
    assert!(
        r.stdout.contains("(0 run now, 2 already done)"),
        "{}",
        r.stdout
    );
    let now: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("plan.json")).unwrap()).unwrap();
    assert_eq!(now["base_files"][0]["path"], "model.toml");
    // and the same study resumes without a warning
    let r = run(["batch", b, "--out", o, "--resume"]).ok();
    assert!(!r.stderr.contains("WARN"), "{}", r.stderr);
}

#[test]
fn a_run_with_another_shard_count_removes_the_old_shard_summaries() {
    let dir = tempfile::tempdir().unwrap();
    let batch = write_info_batch(
        dir.path(),
        "s.toml",
        "s",
        "\"chain.masses.0\" = [1.0, 2.0, 3.0, 4.0]",
    );
    let b = batch.to_str().unwrap();
    let out = dir.path().join("res");
    let o = out.to_str().unwrap();
    for i in 0..2 {
        run(["batch", b, "--out", o, "--shard", &format!("{i}/2")]).ok();
    }
    assert!(out.join("summary.shard-1-of-2.json").exists());
    let r = run(["batch", b, "--out", o, "--shard", "0/3", "--resume"])
        .ok()
        .says(&[
            "removed 4 stale summary file(s)",
            "summary.shard-0-of-2.csv",
            "summary.shard-1-of-2.json",
        ]);
    assert!(r.stdout.contains("already done"), "{}", r.stdout);
    for i in 0..2 {
        for ext in ["csv", "json"] {
            let stale = out.join(format!("summary.shard-{i}-of-2.{ext}"));
            assert!(!stale.exists(), "{} left", stale.display());
        }
    }
    assert!(out.join("summary.shard-0-of-3.csv").exists());
    // the help says so
    let help = run(["batch", "--help"]).ok();
    let text = help.stdout.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        text.contains(
            "A run with n shards removes the summary.shard-*-of-m.* files of any other count m"
        ),
        "{}",
        help.stdout
    );
}

/// `--merge` of a folder that does not exist, or of a file, names it and
/// says what --merge takes, before reading any folder and without writing
/// the merged output (it said `nodir/cases: No such file or directory`).
#[test]
fn merge_names_a_missing_or_non_folder_input() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("notes.txt");
    std::fs::write(&file, "not a batch folder").unwrap();
    let missing = dir.path().join("nodir");
    let merged = dir.path().join("merged");
    for (input, says) in [(&missing, "no such folder"), (&file, "not a folder")] {
        run([
            "batch",
            "--merge",
            input.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ])
        .refused(&[input.to_str().unwrap(), says, "plan.json and cases/"])
        .no_panic();
        assert!(!merged.exists(), "{}", input.display());
    }
}

/// `--merge` and `--list` run no case, so the options of a run are
/// refused with them, by name and before anything is read or written
/// (`--merge … --jobs 8`, `--list --resume` were silently ignored); the
/// options each does use still work (`--list --shard`).
#[test]
fn merge_and_list_refuse_the_options_of_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let batch = write_batch(dir.path(), "[1.0]", "[0.1]");
    let b = batch.to_str().unwrap();
    let out = dir.path().join("out");
    let o = out.to_str().unwrap();
    // --merge of a folder that does not exist: the option is named first
    let missing = dir.path().join("nodir");
    let m = missing.to_str().unwrap();
    for (extra, says) in [
        (
            &["--jobs", "2"][..],
            "--jobs 2: applies to a run of the batch",
        ),
        (
            &["--memory-gb", "4"][..],
            "--memory-gb 4: applies to a run of the batch",
        ),
    ] {
        run(["batch", "--merge", m, "--out", o]
            .into_iter()
            .chain(extra.iter().copied()))
        .refused(&[
            says,
            "--merge merges the results of earlier runs and runs no case",
        ])
        .no_panic();
    }
    for (extra, says) in [
        (
            &["--jobs", "1"][..],
            "--jobs 1: applies to a run of the batch",
        ),
        (
            &["--memory-gb", "4"][..],
            "--memory-gb 4: applies to a run of the batch",
        ),
        (&["--resume"][..], "--resume: applies to a run of the batch"),
        (
            &["--resume", "--retry-failed"][..],
            "--resume: applies to a run of the batch",
        ),
        (
            &["--out", o][..],
            "applies to a run of the batch and --merge",
        ),
    ] {
        run(["batch", b, "--list"]
            .into_iter()
            .chain(extra.iter().copied()))
        .refused(&[
            says,
            "--list lists and checks the cases, runs none and writes nothing",
        ])
        .no_panic();
    }
    assert!(!out.exists());
    // the defaults are not options given; --shard is --list's own
    run(["batch", b, "--list", "--shard", "0/1"]).ok();
    assert!(!out.exists());
}
