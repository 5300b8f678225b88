//! What several benches share: the bundled station specs with one line
//! replaced, so each bench scales a model the user can also run.
#![allow(dead_code)]
use std::path::Path;

/// The text of `models/<file>` with the first line that starts with
/// `key = ` replaced by `line` (e.g. `refine = 5`, `element_size = 0.4`).
pub fn bundled_spec_with(file: &str, key: &str, line: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let prefix = format!("{key} = ");
    let mut done = false;
    let out: Vec<String> = text
        .lines()
        .map(|l| {
            if !done && l.starts_with(&prefix) {
                done = true;
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(done, "{}: no `{key} = …` line", path.display());
    out.join("\n")
}

/// Stations from about 10³ to 10⁶ DOF, every element near a uniform length
/// (well conditioned, see models/README.md): the medium layout with one
/// element per member (1,002 DOF), then the large layout with longest
/// element 2.0 m, 0.4 m and 3.75 cm (17,748 / 92,592 / 1,003,506 DOF).
pub fn station_ladder() -> Vec<(&'static str, String)> {
    vec![
        (
            "medium_layout_r1",
            bundled_spec_with("station_medium.toml", "refine", "refine = 1"),
        ),
        (
            "large_layout_h2.0",
            bundled_spec_with("station_large.toml", "element_size", "element_size = 2.0"),
        ),
        (
            "large_layout_h0.4",
            bundled_spec_with("station_large.toml", "element_size", "element_size = 0.4"),
        ),
        (
            "station_large",
            bundled_spec_with(
                "station_large.toml",
                "element_size",
                "element_size = 0.0375",
            ),
        ),
    ]
}

/// The spec text of a bench model by name: a [`station_ladder`] entry
/// (`medium_layout_r1`, `large_layout_h2.0`, …) or a bundled model
/// (`station_medium` → `models/station_medium.toml`).
pub fn spec_text(name: &str) -> String {
    if let Some((_, text)) = station_ladder().into_iter().find(|(n, _)| *n == name) {
        return text;
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(format!("{name}.toml"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The default size ladder of the per-stage benches, about 10³ to 10⁶ DOF:
/// the two small ladder stations, the bundled medium station (99,534) and
/// the bundled large one (1,003,506).
pub const STAGE_LADDER: [&str; 4] = [
    "medium_layout_r1",
    "large_layout_h2.0",
    "station_medium",
    "station_large",
];
