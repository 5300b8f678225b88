//! Sweep expansion: counts and values of lists, step ranges and log ranges;
//! the cartesian order; stable case ids; overrides written into the
//! generated documents; spec errors that name the key and line.
use std::path::Path;

use dashpot_batch::expand::{case_documents, case_id, expand};
use dashpot_batch::spec::{parse_range, BatchSpec, ParamValue};
use dashpot_batch::BatchError;

fn spec(text: &str) -> BatchSpec {
    BatchSpec::parse(text, Path::new("/tmp/study.toml")).unwrap()
}

fn floats(v: &[ParamValue]) -> Vec<f64> {
    v.iter()
        .map(|p| match p {
            ParamValue::Float(x) => *x,
            ParamValue::Int(i) => *i as f64,
            other => panic!("not a number: {other:?}"),
        })
        .collect()
}

#[test]
fn cartesian_product_counts_and_order() {
    let s = spec(
        r#"
        model = "station.toml"
        controller = "ctrl.toml"
        analyses = ["info", "certify"]
        [sweep.model]
        station.bays = [4, 6, 8]
        station.refinement = { start = 1, stop = 4, step = 1 }
        [sweep.controller]
        "gain" = { start = 1e-2, stop = 1e2, count = 5, log = true }
        "#,
    );
    assert_eq!(s.dimensions.len(), 3);
    assert_eq!(s.case_count(), 3 * 4 * 5);
    let cases = expand(&s).unwrap();
    assert_eq!(cases.len(), 60);
    // dimension order: [sweep.controller] then [sweep.model] keys sorted;
    // the last dimension varies fastest
    let names: Vec<String> = s.dimensions.iter().map(|d| d.name()).collect();
    assert_eq!(
        names,
        [
            "controller.gain",
            "model.station.bays",
            "model.station.refinement"
        ]
    );
    assert_eq!(cases[0].params[2].1, ParamValue::Int(1));
    assert_eq!(cases[1].params[2].1, ParamValue::Int(2));
    assert_eq!(cases[4].params[1].1, ParamValue::Int(6));
    assert_eq!(cases[4].params[2].1, ParamValue::Int(1));
    // every combination exactly once
    let mut seen = std::collections::HashSet::new();
    for c in &cases {
        let key: Vec<String> = c.params.iter().map(|(_, v)| v.canonical()).collect();
        assert!(seen.insert(key.join("|")));
        assert_eq!(c.index, cases.iter().position(|x| x.id == c.id).unwrap());
    }
    assert_eq!(seen.len(), 60);
}

#[test]
fn range_values() {
    let t = |s: &str| -> toml::Table { toml::from_str(&format!("r = {s}")).unwrap() };
    let r = |s: &str| parse_range(t(s)["r"].as_table().unwrap());
    // integer step range, inclusive
    assert_eq!(
        r("{ start = 1, stop = 7, step = 2 }").unwrap(),
        [1, 3, 5, 7].map(ParamValue::Int)
    );
    // descending
    assert_eq!(
        r("{ start = 3, stop = 1, step = -1 }").unwrap(),
        [3, 2, 1].map(ParamValue::Int)
    );
    // float step range: stop included despite rounding (0.1 * 3 != 0.3)
    let v = floats(&r("{ start = 0.1, stop = 0.5, step = 0.1 }").unwrap());
    assert_eq!(v.len(), 5);
    for (a, b) in v.iter().zip([0.1, 0.2, 0.3, 0.4, 0.5]) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    // linear count
    let v = floats(&r("{ start = 0.0, stop = 1.0, count = 5 }").unwrap());
    assert_eq!(v, [0.0, 0.25, 0.5, 0.75, 1.0]);
    // log count: decades exactly, and geometric spacing
    let v = floats(&r("{ start = 1e-2, stop = 1e2, count = 5, log = true }").unwrap());
    assert_eq!(v, [0.01, 0.1, 1.0, 10.0, 100.0]);
    let v = floats(&r("{ start = 1.0, stop = 1e6, count = 13, log = true }").unwrap());
    assert_eq!(v.len(), 13);
    for w in v.windows(2) {
        let ratio = w[1] / w[0];
        assert!((ratio - 10f64.sqrt()).abs() < 1e-9, "ratio {ratio}");
    }
    // integer log range: rounded, duplicates dropped
    assert_eq!(
        r("{ start = 1, stop = 8, count = 4, log = true }").unwrap(),
        [1, 2, 4, 8].map(ParamValue::Int)
    );
    // count 1
    assert_eq!(
        floats(&r("{ start = 2.5, stop = 9.0, count = 1 }").unwrap()),
        [2.5]
    );
    // errors
    assert!(r("{ start = 1, stop = 5 }").unwrap_err().contains("step"));
    assert!(r("{ start = 1, stop = 5, step = 0 }").is_err());
    assert!(r("{ start = 1, stop = 5, step = -1 }").is_err());
    assert!(r("{ start = 1, stop = 5, step = 1, count = 3 }").is_err());
    assert!(r("{ start = 0.0, stop = 5.0, count = 3, log = true }").is_err());
    assert!(r("{ start = 1, stop = 5, count = 0 }").is_err());
}

#[test]
fn case_ids_are_stable() {
    let a = spec(
        r#"
        model = "m.toml"
        analyses = ["info"]
        [sweep.model]
        a = [1, 2]
        b = [0.5, 1.5]
        "#,
    );
    let b = spec(
        r#"
        model = "m.toml"
        analyses = ["info"]
        [sweep.model]
        b = [0.5, 1.5, 2.5]
        a = [3, 1, 2]
        "#,
    );
    let ca = expand(&a).unwrap();
    let cb = expand(&b).unwrap();
    assert_eq!(ca.len(), 4);
    assert_eq!(cb.len(), 9);
    // every case of the smaller sweep keeps its id in the larger one
    for c in &ca {
        let same = cb.iter().find(|d| d.params == c.params).unwrap();
        assert_eq!(same.id, c.id);
    }
    // ids differ between cases, and 1 and 1.0 are different values
    let i1 = case_id(&[("model.a".into(), ParamValue::Int(1))]);
    let f1 = case_id(&[("model.a".into(), ParamValue::Float(1.0))]);
    assert_ne!(i1, f1);
    assert!(i1.starts_with('c') && i1.len() == 13);
    // a batch without sweeps is one case
    let single = spec("model = \"m.toml\"\nanalyses = [\"info\"]\n");
    assert_eq!(expand(&single).unwrap().len(), 1);
}

#[test]
fn overrides_land_in_the_generated_documents() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("m.toml"),
        "[station]\nbays = 4\nlength = 2.5\n\n[[station.wings]]\nspan = 10.0\n\n[[station.wings]]\nspan = 12.0\n",
    )
    .unwrap();
    let text = r#"
        model = "m.toml"
        analyses = ["info"]
        [sweep.model]
        station.bays = [6, 8]
        station.length = [3]
        "station.wings.1.span" = [20]
        station.new_key = ["lumped"]
    "#;
    let s = BatchSpec::parse(text, &dir.path().join("study.toml")).unwrap();
    let cases = expand(&s).unwrap();
    assert_eq!(cases.len(), 2);
    let docs = case_documents(&cases[1], &s.dimensions).unwrap();
    let doc: toml::Table = toml::from_str(&docs.model).unwrap();
    let st = doc["station"].as_table().unwrap();
    assert_eq!(st["bays"].as_integer(), Some(8));
    // an integer given for a float key stays a float
    assert_eq!(st["length"].as_float(), Some(3.0));
    let wings = st["wings"].as_array().unwrap();
    assert_eq!(wings[0]["span"].as_float(), Some(10.0));
    assert_eq!(wings[1]["span"].as_float(), Some(20.0));
    assert_eq!(st["new_key"].as_str(), Some("lumped"));

    // `*` sets a key in every element of an array
    let star = BatchSpec::parse(
        "model = \"m.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"station.wings.*.span\" = [7.5]\n",
        &dir.path().join("study.toml"),
    )
    .unwrap();
    let c = expand(&star).unwrap();
    let doc: toml::Table =
        toml::from_str(&case_documents(&c[0], &star.dimensions).unwrap().model).unwrap();
    for w in doc["station"]["wings"].as_array().unwrap() {
        assert_eq!(w["span"].as_float(), Some(7.5));
    }

    // an index past the end is an error naming the key
    let bad = BatchSpec::parse(
        "model = \"m.toml\"\nanalyses = [\"info\"]\n[sweep.model]\n\"station.wings.5.span\" = [1.0]\n",
        &dir.path().join("study.toml"),
    )
    .unwrap();
    let c = expand(&bad).unwrap();
    let e = case_documents(&c[0], &bad.dimensions)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("station.wings.5.span") && e.contains("out of range"),
        "{e}"
    );
}

fn spec_err(text: &str) -> (usize, String, String) {
    match BatchSpec::parse(text, Path::new("study.toml")).unwrap_err() {
        BatchError::Spec {
            line, key, message, ..
        } => (line, key, message),
        BatchError::Toml { line, message, .. } => (line, String::new(), message),
        other => panic!("unexpected error {other}"),
    }
}

#[test]
fn errors_name_key_and_line() {
    // unknown top-level key
    let (line, _, msg) = spec_err("model = \"m.toml\"\nanalyses = [\"info\"]\nmodle = 3\n");
    assert_eq!(line, 3);
    assert!(msg.contains("modle"), "{msg}");
    // unknown analysis
    let (line, key, msg) = spec_err("model = \"m.toml\"\n\nanalyses = [\"info\", \"modez\"]\n");
    assert_eq!((line, key.as_str()), (3, "analyses"));
    assert!(msg.contains("modez"), "{msg}");
    // bad range on line 5
    let (line, key, msg) = spec_err(
        "model = \"m.toml\"\nanalyses = [\"info\"]\n[sweep.model]\nstation.bays = [4]\nstation.refinement = { start = 1, stop = 4, stpe = 1 }\n",
    );
    assert_eq!(line, 5);
    assert_eq!(key, "sweep.model.station.refinement");
    assert!(msg.contains("stpe"), "{msg}");
    // certify without a controller
    let (line, _, msg) = spec_err("model = \"m.toml\"\nanalyses = [\"certify\"]\n");
    assert_eq!(line, 2);
    assert!(msg.contains("controller"), "{msg}");
    // a sweep target that does not exist
    let (line, key, _) =
        spec_err("model = \"m.toml\"\nanalyses = [\"info\"]\n[sweep.modle]\na = [1]\n");
    assert_eq!(key, "sweep.modle");
    assert!(line >= 3, "line {line}");
    // duplicate values
    let (_, _, msg) =
        spec_err("model = \"m.toml\"\nanalyses = [\"info\"]\n[sweep.model]\na = [1, 2, 1]\n");
    assert!(msg.contains("twice"), "{msg}");
    // [args] for an analysis not requested
    let (line, key, _) = spec_err(
        "model = \"m.toml\"\nanalyses = [\"info\"]\n[args]\nmodes = [\"--count\", \"3\"]\n",
    );
    assert_eq!((line, key.as_str()), (4, "args.modes"));
}

/// `Shard::size` counts the positions `Shard::contains` takes (it sets
/// how many jobs a shard can use).
#[test]
fn a_shard_size_is_the_number_of_positions_it_contains() {
    for count in 1..7 {
        for index in 0..count {
            let shard = dashpot_batch::Shard::new(index, count).unwrap();
            for total in 0..25 {
                let held = (0..total).filter(|&p| shard.contains(p)).count();
                assert_eq!(shard.size(total), held, "{index}/{count} of {total}");
            }
        }
    }
}
