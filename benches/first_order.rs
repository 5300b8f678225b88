//! The paper's point, measured: the same closed-loop stability question on
//! the same station + controller, answered
//!
//! (a) in second-order sparse form — the certificate (LDLᵀ inertia of Mt,
//!     Kt, semidefiniteness of Dt) and the 20 lowest damped modes of
//!     (λ² Mt + λ Dt + Kt) φ = 0 by shift-invert on P(σ) = σ²Mt + σDt + Kt;
//! (b) the way a classic tool does it — the dense 2n×2n state matrix
//!     A = [[0, I], [−Mt⁻¹Kt, −Mt⁻¹Dt]] and all its eigenvalues, dense
//!     (faer), stability read off max Re λ with a tolerance.
//!
//! Each (path, size) runs in a child process (this bench re-executed with
//! `--child`), which reports its own wall times and peak RSS (VmHWM), so the
//! memory figures are per path. Sizes grow by the station's bays and member
//! refinement; (b) runs up to `FIRST_ORDER_MAX_DENSE` DOF (default 4000)
//! and is extrapolated beyond with its fitted exponents; (a) goes on to
//! `FIRST_ORDER_MAX_SPARSE` (default 300000).
//!
//! ```text
//! cargo bench --bench first_order            # writes benches/results/first_order.{csv,md}
//! FIRST_ORDER_MAX_SPARSE=2000 FIRST_ORDER_MERGE=1 cargo bench --bench first_order
//!                                              # reruns the sizes up to 2,000 DOF only, merged
//!                                              # into the committed table by DOF
//! python3 benches/first_order.py             # plots benches/results/first_order.svg
//! ```
//! The lowest damped poles of (a) and (b) are compared where both ran
//! (`max_pole_rel_diff`): the two paths must agree.
#![allow(non_snake_case)]
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use dashpot_control::certify::{certify_design, CertifyParams};
use dashpot_control::controller::close_loop;
use dashpot_control::spec::{load_controller_file, NodeSets};
use dashpot_core::SecondOrderSystem;
use dashpot_frequency::qep::{damped_modes, QepParams};
use faer::linalg::solvers::Solve;
use faer::Mat;
use serde_json::{json, Value};

const MODES: usize = 20;

/// A station with the backbone and the four solar-array wings of the
/// bundled stations (the controller's wing-root ports), `bays` bays of
/// 2.5 m and `refine` frame elements per member.
fn station_spec(bays: usize, refine: usize) -> String {
    let mut s = format!(
        "mass = \"consistent\"\n[rayleigh]\nalpha = 0.0\nbeta = 1.0e-4\n\n[station]\nbays = {bays}\nbay_length = 2.5\nwidth = 2.5\nrefine = {refine}\n"
    );
    for (name, end, side) in [
        ("wing1", "a", "+y"),
        ("wing2", "a", "-y"),
        ("wing3", "b", "+y"),
        ("wing4", "b", "-y"),
    ] {
        s.push_str(&format!(
            "\n[[station.wing]]\nname = \"{name}\"\nend = \"{end}\"\nside = \"{side}\"\nlength = 35.0\npanels = 14\nblanket_mass = 500.0\n"
        ));
    }
    s
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Plant and controller of a size.
fn build(
    bays: usize,
    refine: usize,
) -> (SecondOrderSystem, dashpot_control::controller::Controller) {
    let mesh = dashpot_fem::spec::parse_spec(&station_spec(bays, refine), "first_order station")
        .expect("station spec");
    let sets: NodeSets = mesh
        .node_sets
        .iter()
        .map(|(name, idx)| {
            (
                name.clone(),
                idx.iter().map(|&i| mesh.nodes[i].id).collect(),
            )
        })
        .collect::<BTreeMap<_, _>>();
    let plant = dashpot_fem::assembly::assemble(&mesh).expect("assembly");
    let spec = load_controller_file(&root().join("models/controllers/station.toml"), &sets)
        .expect("controller spec");
    spec.build(plant).expect("controller fits")
}

fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// Lowest `MODES` oscillatory poles (Im λ > 0, |λ| above the rigid-body
/// level), sorted by |λ|.
fn lowest_poles(mut p: Vec<(f64, f64)>, floor: f64) -> Vec<(f64, f64)> {
    p.retain(|&(re, im)| im > 0.0 && (re * re + im * im).sqrt() > floor);
    p.sort_by(|a, b| (a.0.hypot(a.1)).total_cmp(&b.0.hypot(b.1)));
    p.truncate(MODES);
    p
}

fn child_sparse(bays: usize, refine: usize) -> Value {
    let t = Instant::now();
    let (plant, controller) = build(bays, refine);
    let t_build = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let (cert, closed) =
        certify_design(&plant, &controller, &CertifyParams::default()).expect("certify");
    let t_cert = t.elapsed().as_secs_f64();
    let closed = match closed {
        Some(c) => c,
        None => close_loop(&plant, &controller).expect("close loop"),
    };
    let t = Instant::now();
    let rigid = cert.uncontrolled_rigid_body_modes;
    let qep = damped_modes(
        &closed,
        &QepParams {
            n_modes: MODES + rigid,
            ..Default::default()
        },
    )
    .expect("damped modes");
    let t_qep = t.elapsed().as_secs_f64();
    let poles = lowest_poles(
        qep.modes.iter().map(|m| (m.real, m.imag)).collect(),
        2.0 * std::f64::consts::PI * 1e-3,
    );
    let min_zeta = poles
        .iter()
        .map(|&(re, im)| -re / re.hypot(im))
        .fold(f64::INFINITY, f64::min);
    json!({
        "path": "sparse", "dof": closed.n(), "build_s": t_build, "certify_s": t_cert,
        "qep_s": t_qep, "answer_s": t_cert + t_qep,
        "verdict": cert.verdict.to_string(), "uncontrolled_rigid_body_modes": rigid,
        "min_zeta": min_zeta, "poles": poles, "peak_rss_bytes": peak_rss_bytes(),
        "factor_nnz": qep.info.factor_nnz,
    })
}

fn child_dense(bays: usize, refine: usize) -> Value {
    let (plant, controller) = build(bays, refine);
    let closed = close_loop(&plant, &controller).expect("close loop");
    drop(plant);
    let n = closed.n();
    let t0 = Instant::now();
    let dense =
        |a: &dashpot_core::SparseMat| dashpot_core::sparse::to_dense(a, usize::MAX).unwrap();
    let (M, D, K) = (dense(&closed.M), dense(&closed.D), dense(&closed.K));
    drop(closed);
    let lu = M.partial_piv_lu();
    let mik = lu.solve(&K);
    let mid = lu.solve(&D);
    drop((M, D, K));
    let mut A = Mat::<f64>::zeros(2 * n, 2 * n);
    for i in 0..n {
        A[(i, n + i)] = 1.0;
    }
    for j in 0..n {
        for i in 0..n {
            A[(n + i, j)] = -mik[(i, j)];
            A[(n + i, n + j)] = -mid[(i, j)];
        }
    }
    drop((mik, mid));
    let t_form = t0.elapsed().as_secs_f64();
    let t = Instant::now();
    let eig = A.eigenvalues().expect("dense eigenvalues");
    let t_eig = t.elapsed().as_secs_f64();
    let scale = eig.iter().map(|z| z.re.hypot(z.im)).fold(0.0, f64::max);
    // what a classic tool must do: call max Re λ ≤ tol "stable"; rigid-body
    // (defective λ = 0) eigenvalues scatter by ~sqrt(eps)·|λ|max
    let tol = 1e-7 * scale;
    let unstable = eig.iter().filter(|z| z.re > tol).count();
    let marginal = eig.iter().filter(|z| z.re.abs() <= tol).count();
    let max_re = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    let verdict = if unstable > 0 {
        "unstable"
    } else if marginal > 0 {
        "stable"
    } else {
        "asymptotically stable"
    };
    let poles = lowest_poles(
        eig.iter().map(|z| (z.re, z.im)).collect(),
        2.0 * std::f64::consts::PI * 1e-3,
    );
    let min_zeta = poles
        .iter()
        .map(|&(re, im)| -re / re.hypot(im))
        .fold(f64::INFINITY, f64::min);
    json!({
        "path": "dense", "dof": n, "form_s": t_form, "eig_s": t_eig, "answer_s": t_form + t_eig,
        "verdict": verdict, "max_re": max_re, "tol": tol, "marginal_eigenvalues": marginal,
        "min_zeta": min_zeta, "poles": poles, "peak_rss_bytes": peak_rss_bytes(),
    })
}

fn run_child(path: &str, bays: usize, refine: usize) -> Option<Value> {
    let exe = std::env::current_exe().unwrap();
    let out = Command::new(exe)
        .args(["--child", path, &bays.to_string(), &refine.to_string()])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "{path} bays={bays} refine={refine} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
}

fn fit(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .map(|p| (p.0.ln(), p.1.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = sxy / sxx;
    Some(((my - a * mx).exp(), a))
}

fn env_usize(k: &str, d: usize) -> usize {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        let path = &args[i + 1];
        let bays: usize = args[i + 2].parse().unwrap();
        let refine: usize = args[i + 3].parse().unwrap();
        let v = match path.as_str() {
            "sparse" => child_sparse(bays, refine),
            _ => child_dense(bays, refine),
        };
        println!("{v}");
        return;
    }
    if args.iter().any(|a| a == "--list" || a == "--test") {
        return; // `cargo test --benches` / `--list`: nothing to run
    }
    let max_dense = env_usize("FIRST_ORDER_MAX_DENSE", 4000);
    let max_sparse = env_usize("FIRST_ORDER_MAX_SPARSE", 300_000);
    // (bays, refine): DOF from ~600 to ~3e5
    let sizes: [(usize, usize); 11] = [
        (4, 1),
        (10, 1),
        (20, 1),
        (30, 1),
        (40, 1),
        (40, 2),
        (40, 4),
        (40, 10),
        (40, 30),
        (40, 60),
        (40, 120),
    ];
    let results_dir = root().join("benches/results");
    std::fs::create_dir_all(&results_dir).unwrap();
    let mut rows: Vec<(Value, Option<Value>)> = Vec::new();
    for &(bays, refine) in &sizes {
        let Some(s) = run_child("sparse", bays, refine) else {
            continue;
        };
        let n = s["dof"].as_u64().unwrap() as usize;
        if n > max_sparse {
            break;
        }
        eprintln!(
            "n = {n}: sparse {:.3} s, {:.0} MB, {}",
            s["answer_s"].as_f64().unwrap(),
            s["peak_rss_bytes"].as_f64().unwrap() / 1e6,
            s["verdict"]
        );
        let d = (n <= max_dense)
            .then(|| run_child("dense", bays, refine))
            .flatten();
        if let Some(d) = &d {
            eprintln!(
                "n = {n}: dense  {:.3} s, {:.0} MB, {}",
                d["answer_s"].as_f64().unwrap(),
                d["peak_rss_bytes"].as_f64().unwrap() / 1e6,
                d["verdict"]
            );
        }
        rows.push((s, d));
    }
    // agreement of the lowest poles where both ran
    let pole_diff = |s: &Value, d: &Value| -> f64 {
        let ps = s["poles"].as_array().unwrap();
        let pd = d["poles"].as_array().unwrap();
        ps.iter()
            .zip(pd)
            .map(|(a, b)| {
                let (ar, ai) = (a[0].as_f64().unwrap(), a[1].as_f64().unwrap());
                let (br, bi) = (b[0].as_f64().unwrap(), b[1].as_f64().unwrap());
                (ar - br).hypot(ai - bi) / ar.hypot(ai)
            })
            .fold(0.0, f64::max)
    };
    let mut csv = String::from(
        "dof,sparse_s,sparse_certify_s,sparse_qep_s,sparse_peak_mb,sparse_verdict,sparse_min_zeta,dense_s,dense_eig_s,dense_peak_mb,dense_verdict,dense_min_zeta,max_pole_rel_diff\n",
    );
    for (s, d) in &rows {
        let g = |v: &Value, k: &str| v[k].as_f64().map(|x| format!("{x:.6}")).unwrap_or_default();
        let mb = |v: &Value| format!("{:.1}", v["peak_rss_bytes"].as_f64().unwrap_or(0.0) / 1e6);
        csv.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            s["dof"],
            g(s, "answer_s"),
            g(s, "certify_s"),
            g(s, "qep_s"),
            mb(s),
            s["verdict"].as_str().unwrap_or(""),
            g(s, "min_zeta"),
            d.as_ref().map(|d| g(d, "answer_s")).unwrap_or_default(),
            d.as_ref().map(|d| g(d, "eig_s")).unwrap_or_default(),
            d.as_ref().map(mb).unwrap_or_default(),
            d.as_ref().and_then(|d| d["verdict"].as_str()).unwrap_or(""),
            d.as_ref().map(|d| g(d, "min_zeta")).unwrap_or_default(),
            d.as_ref()
                .map(|d| format!("{:.2e}", pole_diff(s, d)))
                .unwrap_or_default(),
        ));
    }
    // FIRST_ORDER_MERGE=1: a partial run (e.g. FIRST_ORDER_MAX_SPARSE=2000
    // for the small sizes) replaces its rows of the committed CSV by DOF and
    // keeps the others; the fits below use the merged table
    let csv_path = results_dir.join("first_order.csv");
    if std::env::var_os("FIRST_ORDER_MERGE").is_some() {
        let old = std::fs::read_to_string(&csv_path).unwrap_or_default();
        let key = |l: &str| l.split(',').next().and_then(|d| d.parse::<u64>().ok());
        let mut merged: BTreeMap<u64, String> = old
            .lines()
            .skip(1)
            .filter_map(|l| Some((key(l)?, l.to_string())))
            .collect();
        for l in csv.lines().skip(1) {
            merged.insert(key(l).expect("dof column"), l.to_string());
        }
        let header = csv.lines().next().unwrap().to_string();
        csv = std::iter::once(header)
            .chain(merged.into_values())
            .map(|l| l + "\n")
            .collect();
    }
    std::fs::write(&csv_path, &csv).unwrap();
    // fits and the extrapolation of (b), from the table: (dof, s, bytes)
    let column_pts = |t: usize, mb: usize| -> Vec<(f64, f64, f64)> {
        csv.lines()
            .skip(1)
            .filter_map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                let v = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok());
                Some((v(0)?, v(t)?, v(mb)? * 1e6))
            })
            .collect()
    };
    let dense_pts = column_pts(7, 9);
    let sparse_pts = column_pts(1, 4);
    // fit the top half of each path's sizes (the dense path's O(n³) regime):
    // column 1 = time, column 2 = memory
    let fit_top = |p: &[(f64, f64, f64)], memory: bool| {
        let pts: Vec<(f64, f64)> = p[p.len() / 2..]
            .iter()
            .map(|q| (q.0, if memory { q.2 } else { q.1 }))
            .collect();
        fit(&pts)
    };
    let (dt, dm) = (fit_top(&dense_pts, false), fit_top(&dense_pts, true));
    let (st, sm) = (fit_top(&sparse_pts, false), fit_top(&sparse_pts, true));
    let mut md = String::new();
    md.push_str("# Closed-loop stability: second-order sparse vs first-order dense\n\n");
    md.push_str(&format!(
        "Machine: {} ({} cores), measured with `cargo bench --bench first_order`. Station backbone + 4 wings, bundled station controller (24 ports at the wing roots). (a) = certificate + {MODES} lowest damped modes (shift-invert on P(σ), second-order form); (b) = dense 2n×2n state matrix eigenvalues (faer), formation included. Peak memory is each child process's VmHWM.\n\n",
        std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())).unwrap_or_default(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)
    ));
    md.push_str("| DOF | (a) s | (a) MB | (a) verdict | (a) min ζ | (b) s | (b) MB | (b) verdict | (b) min ζ | max rel. pole diff |\n|---:|---:|---:|---|---:|---:|---:|---|---:|---:|\n");
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            f[0], f[1], f[4], f[5], f[6], f[7], f[9], f[10], f[11], f[12]
        ));
    }
    let show = |name: &str, f: Option<(f64, f64)>, unit: &str| match f {
        Some((c, a)) => format!("- {name}: {c:.3e} · n^{a:.2} {unit}\n"),
        None => format!("- {name}: not enough points\n"),
    };
    md.push_str("\nFitted on the upper half of each path's sizes:\n\n");
    md.push_str(&show("(a) time", st, "s"));
    md.push_str(&show("(a) memory", sm, "bytes"));
    md.push_str(&show("(b) time", dt, "s"));
    md.push_str(&show("(b) memory", dm, "bytes"));
    if let (Some((ct, at)), Some((cm, am))) = (dt, dm) {
        md.push_str("\nExtrapolated (b), not run:\n\n| DOF | time | memory |\n|---:|---:|---:|\n");
        for n in [1e4, 1e5, 1e6] {
            md.push_str(&format!(
                "| {:.0e} | {:.2e} s | {:.2e} GB |\n",
                n,
                ct * f64::powf(n, at),
                cm * f64::powf(n, am) / 1e9
            ));
        }
        md.push_str(&format!(
            "\n(b) alone needs 8·(2n)² bytes for A: {:.1} GB at n = 10^5, {:.0} GB at n = 10^6.\n",
            8.0 * 4e10 / 1e9,
            8.0 * 4e12 / 1e9
        ));
    }
    std::fs::write(results_dir.join("first_order.md"), md).unwrap();
    eprintln!("wrote {}", results_dir.join("first_order.md").display());
}
