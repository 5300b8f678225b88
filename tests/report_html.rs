//! The HTML report is well-formed XML (so any browser parses it the same
//! way), self-contained (no URL, no external resource) and carries the
//! numbers it was given.
use dashpot_report::*;

fn sample() -> ReportData {
    ReportData {
        title: "Station <medium> & controller".into(),
        model: ModelSection {
            source: "models/station_medium.toml".into(),
            nodes: 3,
            elements: 2,
            dof: 18,
            nnz: 100,
            total_mass: 1234.5,
            centre_of_mass: [1.0, 2.0, 3.0],
            controller_dof: 2,
            actuators: vec!["a1".into()],
            sensors: vec!["s1".into()],
        },
        certificate: Some(CertificateSection {
            verdict: "asymptotically stable".into(),
            reason: "Mt > 0, Kt > 0, Dt > 0".into(),
            inertia: vec![("Mt".into(), 20, 0, 0)],
            uncontrolled_rigid_body_modes: 0,
        }),
        open_loop: ModeTable {
            rows: vec![ModeRow {
                index: 1,
                frequency_hz: 0.123456,
                damping_ratio: 0.0,
                open_loop_damping_ratio: None,
                kind: ModeKind::Elastic,
            }],
            overdamped: Vec::new(),
            completeness: "found 1 of 1".into(),
        },
        closed_loop: ModeTable {
            rows: vec![ModeRow {
                index: 1,
                frequency_hz: 0.120001,
                damping_ratio: 0.05,
                open_loop_damping_ratio: Some(0.0),
                kind: ModeKind::Elastic,
            }],
            // a virtual mass on a strong dashpot: λ = −2π · 0.5 /s
            overdamped: vec![ModeRow {
                index: 1,
                frequency_hz: 0.5,
                damping_ratio: 1.0,
                open_loop_damping_ratio: None,
                kind: ModeKind::Overdamped,
            }],
            completeness: "searched |λ| < 10".into(),
        },
        open_poles: vec![(0.0, 0.7757)],
        closed_poles: vec![(-0.0377, 0.754)],
        frf: vec![FrfCurve {
            label: "a1 → s1".into(),
            frequency_hz: vec![0.01, 0.1, 1.0],
            open: vec![1.0, 10.0, 0.1],
            closed: vec![1.0, 3.0, 0.1],
        }],
        mode_shapes: vec![ModeShape {
            title: "mode 1".into(),
            undeformed: vec![[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]],
            deformed: vec![[[0.0, 0.0, 0.1], [1.0, 0.0, -0.1]]],
        }],
        controller_matrices: vec![NamedMatrix {
            name: "Kc".into(),
            rows: 2,
            cols: 2,
            entries: vec![(0, 0, 5.0), (1, 1, 7.0)],
        }],
        timings: vec![("modes".into(), 1.5)],
    }
}

#[test]
fn html_report_is_well_formed_and_self_contained() {
    let page = html::render(&sample());
    let doc = roxmltree::Document::parse_with_options(
        &page,
        roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        },
    )
    .expect("report must be well-formed XML");
    for needle in [
        "http:", "https:", "src=", "url(", "@import", "<link", "<script",
    ] {
        assert!(
            !page.contains(needle),
            "report refers outside itself: {needle}"
        );
    }
    // the escaped title survives as text
    let title = doc
        .descendants()
        .find(|n| n.has_tag_name("title"))
        .and_then(|n| n.text())
        .unwrap();
    assert_eq!(title, "Station <medium> & controller");
    // one inline svg per plot: s-plane + 1 FRF + 1 mode shape
    let svgs = doc.descendants().filter(|n| n.has_tag_name("svg")).count();
    assert_eq!(svgs, 3);
    // numbers given appear, and the change in damping is computed
    assert!(page.contains("0.123456"));
    assert!(page.contains("0.050000"));
    assert!(page.contains("asymptotically stable"));
    // the real pole is listed apart from the modes, with its count
    let h3 = doc
        .descendants()
        .filter(|n| n.has_tag_name("h3"))
        .filter_map(|n| n.text())
        .filter(|t| t.contains("overdamped"))
        .collect::<Vec<_>>();
    assert_eq!(h3, ["Real (overdamped) poles: 1"]);
    assert!(page.contains("<td>-3.141593</td><td>0.500000</td><td>0.318310</td>"));
}

#[test]
fn markdown_report_has_the_mode_tables() {
    let md = markdown::render(&sample());
    assert!(md.contains("| 1 | 0.123456 | 0.000000 | elastic |"));
    assert!(md.contains("| 1 | 0.120001 | 0.050000 | 0.000000 | 0.050000 | elastic |"));
    // the real pole in its own table under the closed-loop one, counted
    let at = md
        .find("### Real (overdamped) poles: 1")
        .expect("the real poles' heading");
    assert!(at > md.find("## Closed-loop modes").unwrap());
    assert!(
        md[at..].contains("| 1 | -3.141593e0 | 0.500000 | 3.183099e-1 | overdamped (real pole) |")
    );
}
