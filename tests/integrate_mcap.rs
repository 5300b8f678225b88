//! The MCAP output read back with the mcap crate's reader: channels,
//! schemas, message counts, non-decreasing log times, message contents
//! equal to the simulated state, the Foxglove SceneUpdate layout, and the
//! CSV histories.
#![allow(non_snake_case)]
use std::collections::{BTreeMap, HashMap};

use dashpot_core::{sparse, sparse::Pattern, Channel, DofMap, SecondOrderSystem};
use dashpot_integrate::output::{CsvRecorder, McapRecorder};
use dashpot_integrate::{
    run, LoadCase, NodalLoad, OutputGroup, Params, SceneGeometry, SceneInfo, State, TimeFunction,
};

/// A 3-node cantilever of springs along x with uz DOFs only, a sensor on
/// the tip.
fn tiny() -> (SecondOrderSystem, SceneGeometry) {
    let n = 3;
    let p = Pattern::from_blocks(n, [[0usize, 1], [1, 2]].iter().map(|b| &b[..]));
    let k = 100.0;
    let K = p.assemble([
        (0, 0, 2.0 * k),
        (0, 1, -k),
        (1, 0, -k),
        (1, 1, 2.0 * k),
        (1, 2, -k),
        (2, 1, -k),
        (2, 2, k),
    ]);
    let M = p.assemble((0..n).map(|i| (i, i, 1.0)));
    let mut sys = SecondOrderSystem::new(DofMap::scalar_chain(n), M, p.zeros(), K);
    sys.Hd = sparse::from_triplets(1, n, &[(0, 2, 1.0)]);
    sys.Hv = sparse::from_triplets(1, n, &[(0, 2, 0.0)]);
    sys.Ha = sparse::empty(1, n);
    sys.sensors = vec![Channel::new("tip uz")];
    let geom = SceneGeometry {
        nodes: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
        ],
        translations: vec![
            [None, None, None],
            [None, None, Some(0)],
            [None, None, Some(1)],
            [None, None, Some(2)],
        ],
        edges: vec![[0, 1], [1, 2], [2, 3]],
        reference: true,
        scale: 10.0,
        every: 3,
        frame_id: "world".into(),
    };
    (sys, geom)
}

#[test]
fn mcap_file_reads_back_with_schemas_counts_and_times() {
    let (sys, geom) = tiny();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let cases = [
        LoadCase {
            forces: vec![NodalLoad {
                dof: 2,
                scale: 1.0,
                function: TimeFunction::Step { start: 0.0 },
            }],
            ..LoadCase::named("step")
        },
        LoadCase {
            x0: Some(vec![0.0, 0.0, 0.01]),
            ..LoadCase::named("free")
        },
    ];
    let params = Params {
        dt: 1e-3,
        ..Default::default()
    };
    let mut integ = dashpot_integrate::Integrator::new(&sys, &params, &cases).unwrap();
    let groups = vec![
        OutputGroup::sensors(&sys).unwrap(),
        OutputGroup::dofs("nodes", &["n3 uz".into()], &[2], sys.n()).unwrap(),
    ];
    let mut mcap_rec = McapRecorder::create(
        &path,
        &integ,
        groups.clone(),
        &[],
        Some(geom.clone()),
        &BTreeMap::new(),
    )
    .unwrap();
    let csv_dir = dir.path().join("csv");
    let mut csv_rec = CsvRecorder::create(&csv_dir, &integ, groups, &[]).unwrap();
    // nothing is in place before finish
    assert!(!path.exists());
    let (steps, every) = (100usize, 10usize);
    let info = run(
        &mut integ,
        steps,
        every,
        &mut [&mut mcap_rec, &mut csv_rec],
        &mut |_, _| std::ops::ControlFlow::Continue(()),
    )
    .unwrap();
    assert_eq!(info.records, steps / every + 1);
    let last_x = integ.x(0)[2];

    let bytes = std::fs::read(&path).unwrap();
    let mut counts: HashMap<String, usize> = HashMap::new();
    let mut last_time: HashMap<String, u64> = HashMap::new();
    let mut schemas: HashMap<String, (String, String)> = HashMap::new();
    let mut last_sensor = None;
    let mut first_scene = None;
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        let topic = msg.channel.topic.clone();
        assert_eq!(msg.channel.message_encoding, "json");
        let schema = msg
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        schemas.insert(
            topic.clone(),
            (schema.name.clone(), schema.encoding.clone()),
        );
        let t = last_time.entry(topic.clone()).or_insert(0);
        assert!(msg.log_time >= *t, "log times must not decrease on {topic}");
        *t = msg.log_time;
        *counts.entry(topic.clone()).or_insert(0) += 1;
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        if topic == "/step/sensors" {
            last_sensor = Some(v.clone());
        }
        if topic == "/free/scene" && first_scene.is_none() {
            first_scene = Some(v);
        }
    }
    let records = steps / every + 1;
    let scenes = records.div_ceil(3);
    for case in ["step", "free"] {
        assert_eq!(counts[&format!("/{case}/sensors")], records);
        assert_eq!(counts[&format!("/{case}/nodes")], records);
        assert_eq!(counts[&format!("/{case}/energy")], records);
        assert_eq!(counts[&format!("/{case}/scene")], scenes);
        assert_eq!(
            schemas[&format!("/{case}/scene")],
            ("foxglove.SceneUpdate".into(), "jsonschema".into())
        );
        assert_eq!(schemas[&format!("/{case}/energy")].1, "jsonschema");
    }
    assert_eq!(counts.len(), 8);
    // final log time = simulated end time in ns
    assert_eq!(
        last_time["/step/sensors"],
        (steps as f64 * 1e-3 * 1e9).round() as u64
    );
    // message content equals the state
    let s = last_sensor.unwrap();
    assert!((s["tip_uz"].as_f64().unwrap() - last_x).abs() <= 1e-15 * last_x.abs().max(1.0));
    // SceneUpdate layout: LINE_LIST with two points per element
    let scene = first_scene.unwrap();
    let ent = &scene["entities"][0];
    assert_eq!(ent["frame_id"], "world");
    assert!(ent["timestamp"]["sec"].is_u64() && ent["timestamp"]["nsec"].is_u64());
    let lines = ent["lines"].as_array().unwrap();
    let deformed = lines.last().unwrap();
    assert_eq!(deformed["type"], 2);
    let pts = deformed["points"].as_array().unwrap();
    assert_eq!(pts.len(), 2 * geom.edges.len());
    // first record of the free case: tip displaced 0.01 × scale 10 in z
    assert!((pts[5]["z"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    assert!(
        deformed["thickness"].as_f64().unwrap() > 0.0 && deformed["color"]["a"].as_f64().is_some()
    );
    // summary: statistics agree
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count as usize, counts.values().sum::<usize>());
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));

    // CSV: header + one row per record, same values
    let text = std::fs::read_to_string(csv_dir.join("step_sensors.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t,tip_uz");
    assert_eq!(lines.len(), records + 1);
    let last: Vec<f64> = lines[records]
        .split(',')
        .map(|f| f.parse().unwrap())
        .collect();
    assert!(
        (last[0] - 0.1).abs() < 1e-12 && (last[1] - last_x).abs() <= 1e-15 * last_x.abs().max(1.0)
    );
    assert!(csv_dir.join("free_energy.csv").exists());
}

#[test]
fn failed_run_leaves_no_output() {
    let (sys, _) = tiny();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let integ = dashpot_integrate::Integrator::new(&sys, &Params::default(), &[]).unwrap();
    {
        let _rec =
            McapRecorder::create(&path, &integ, vec![], &[], None, &BTreeMap::new()).unwrap();
        // dropped without finish (an error mid-run)
    }
    assert!(!path.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "temporary file removed"
    );
}

/// A square lattice of `j × j` joints in the plane z = 0, each member
/// between neighbouring joints refined into `s` elements, plus one closed
/// ring of `ring` elements whose nodes all have two neighbours. Returns
/// nodes, elements, the joint node indices and the member count (the
/// corners of the lattice bend by 90°: joints).
/// Nodes, elements, joints, member count.
type Lattice = (Vec<[f64; 3]>, Vec<[usize; 2]>, Vec<usize>, usize);

fn lattice(j: usize, s: usize, ring: usize) -> Lattice {
    let mut nodes = Vec::new();
    let mut joints = Vec::new();
    for a in 0..j {
        for b in 0..j {
            joints.push(nodes.len());
            nodes.push([a as f64, b as f64, 0.0]);
        }
    }
    let mut elements = Vec::new();
    let mut members = 0;
    for a in 0..j {
        for b in 0..j {
            for (da, db) in [(1usize, 0usize), (0, 1)] {
                if a + da >= j || b + db >= j {
                    continue;
                }
                members += 1;
                let (p, q) = (joints[a * j + b], joints[(a + da) * j + b + db]);
                let mut prev = p;
                for k in 1..s {
                    let t = k as f64 / s as f64;
                    let id = nodes.len();
                    nodes.push([a as f64 + t * da as f64, b as f64 + t * db as f64, 0.0]);
                    elements.push([prev, id]);
                    prev = id;
                }
                elements.push([prev, q]);
            }
        }
    }
    let first = nodes.len();
    for k in 0..ring {
        let phi = 2.0 * std::f64::consts::PI * k as f64 / ring as f64;
        nodes.push([phi.cos(), phi.sin(), 5.0]);
        elements.push([first + k, first + (k + 1) % ring]);
    }
    (nodes, elements, joints, members + usize::from(ring > 0))
}

#[test]
fn scene_draws_members_within_the_segment_budget() {
    // 400 ring elements bend by 0.9° each: one closed member
    let (j, s, ring) = (30, 8, 400);
    let (nodes, mut elements, joints, members) = lattice(j, s, ring);
    let nel = elements.len();
    // a duplicated element and a reversed duplicate are drawn once
    elements.push(elements[0]);
    elements.push([elements[1][1], elements[1][0]]);
    let translations: Vec<[Option<usize>; 3]> =
        (0..nodes.len()).map(|i| [None, None, Some(i)]).collect();
    let build = |budget: usize| {
        SceneGeometry::from_elements(
            nodes.clone(),
            translations.clone(),
            &elements,
            budget,
            1.0,
            1,
            "world",
        )
    };
    let on_member = |g: &SceneGeometry, [a, b]: [usize; 2]| {
        // both ends on one straight lattice line (same x or same y) or on the ring
        let (p, q) = (g.nodes[a], g.nodes[b]);
        p[2] == q[2] && (p[2] == 5.0 || p[0] == q[0] || p[1] == q[1])
    };
    // everything fits twice: all elements, with the undeformed reference
    let (g, info) = build(2 * nel);
    assert_eq!(info.elements, nel);
    assert_eq!(info.members, members);
    assert_eq!((info.segments, info.stride, info.reference), (nel, 1, true));
    // fits once: deformed only, every element
    let (g1, info) = build(nel + 10);
    assert_eq!(
        (info.segments, info.stride, info.reference),
        (nel, 1, false)
    );
    assert!(!g1.reference);
    let mut e1: Vec<[usize; 2]> = g1
        .edges
        .iter()
        .map(|&[a, b]| [a.min(b), a.max(b)])
        .collect();
    let mut e0: Vec<[usize; 2]> = g.edges.clone();
    e1.sort_unstable();
    e0.sort_unstable();
    assert_eq!(e0, e1, "same segments, grouped by member");
    // decimated: the smallest stride that fits, every joint kept
    let budget = 5000;
    let (g, info) = build(budget);
    assert!(info.segments <= budget && info.members_drawn == members);
    assert!(info.stride > 1);
    let count = |k: usize| (members - 1) * s.div_ceil(k) + ring.div_ceil(k);
    assert_eq!(info.segments, count(info.stride));
    assert!(
        count(info.stride - 1) > budget,
        "stride is the smallest that fits"
    );
    let drawn: std::collections::HashSet<usize> = g.edges.iter().flatten().copied().collect();
    assert!(
        joints.iter().all(|v| drawn.contains(v)),
        "every joint drawn"
    );
    assert!(g.edges.iter().all(|&e| on_member(&g, e)));
    // fewer segments than members: a subset of members as chords, said so
    let (g, info) = build(500);
    assert!(info.segments <= 500 && info.members_drawn < members);
    assert_eq!(info.members_drawn, g.edges.len());
    assert!(g.edges.iter().all(|&e| on_member(&g, e)));
    let summary = info.summary();
    assert!(summary.contains("dropped"), "{summary}");
    // the scene message carries exactly the budgeted points, no reference
    let mut buf = String::new();
    let x = vec![0.0; nodes.len()];
    g.scene_update(&mut buf, 0.5, "c", &x);
    let v: serde_json::Value = serde_json::from_str(&buf).unwrap();
    let lines = v["entities"][0]["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 1);
    assert_eq!(
        lines[0]["points"].as_array().unwrap().len(),
        2 * info.segments
    );
    let _: &SceneInfo = &info;
}
