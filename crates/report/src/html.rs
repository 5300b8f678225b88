//! The self-contained HTML report.
use std::fmt::Write;

use crate::data::{ModeKind, ModeTable, ReportData};
use crate::plots;

/// Escapes text for HTML element content and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ddd;padding:.25em .6em;text-align:right}\
th{background:#f4f4f4}td.l,th.l{text-align:left}.verdict{font-size:1.2em;font-weight:bold;padding:.5em;border-radius:4px;display:inline-block}\
.ok{background:#e3f6e3;color:#1b5e20}.warn{background:#fff4d6;color:#7a5a00}.bad{background:#fde2e2;color:#8b0000}\
.note{color:#666;font-size:.9em}svg{max-width:100%;height:auto}";

fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e-3 && v.abs() < 1e5 {
        format!("{v:.6}")
    } else {
        format!("{v:.4e}")
    }
}

fn mode_table(out: &mut String, t: &ModeTable, closed: bool) {
    let _ = write!(
        out,
        "<table><tr><th>mode</th><th>f (Hz)</th><th>ζ</th>{}<th class=\"l\">kind</th></tr>",
        if closed {
            "<th>ζ open</th><th>Δζ</th>"
        } else {
            ""
        }
    );
    for r in &t.rows {
        let rigid = r.kind == ModeKind::RigidBody;
        let zeta = if rigid {
            "–".into()
        } else {
            num(r.damping_ratio)
        };
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{zeta}</td>",
            r.index,
            num(r.frequency_hz),
        );
        if closed {
            match r.open_loop_damping_ratio {
                Some(z) => {
                    let _ = write!(
                        out,
                        "<td>{}</td><td>{}</td>",
                        num(z),
                        num(r.damping_ratio - z)
                    );
                }
                None => out.push_str("<td>–</td><td>–</td>"),
            }
        }
        let _ = write!(out, "<td class=\"l\">{}</td></tr>", r.kind.label());
    }
    out.push_str("</table>");
    let _ = write!(out, "<p class=\"note\">{}</p>", escape(&t.completeness));
    if closed {
        overdamped_table(out, t);
    }
}

/// The real (overdamped) poles of a closed-loop table, apart from its
/// modes, with their count.
fn overdamped_table(out: &mut String, t: &ModeTable) {
    let _ = write!(
        out,
        "<h3>Real (overdamped) poles: {}</h3><p class=\"note\">{}</p>",
        t.overdamped.len(),
        escape(crate::data::OVERDAMPED_NOTE)
    );
    if t.overdamped.is_empty() {
        return;
    }
    out.push_str("<table><tr><th>pole</th><th>λ (1/s)</th><th>|λ|/2π (Hz)</th><th>τ = 1/|λ| (s)</th><th class=\"l\">kind</th></tr>");
    for r in &t.overdamped {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>",
            r.index,
            num(r.real_part()),
            num(r.frequency_hz),
            num(1.0 / r.magnitude()),
            r.kind.label()
        );
    }
    out.push_str("</table>");
}

/// Renders the whole report as one HTML document with inline CSS and SVG.
pub fn render(d: &ReportData) -> String {
    let mut o = String::new();
    let _ = write!(
        o,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"/><title>{}</title><style>{STYLE}</style></head><body>",
        escape(&d.title)
    );
    let _ = write!(o, "<h1>{}</h1>", escape(&d.title));

    let m = &d.model;
    o.push_str("<h2>Model</h2><table>");
    let rows: [(&str, String); 9] = [
        ("source", escape(&m.source)),
        ("nodes", m.nodes.to_string()),
        ("elements", m.elements.to_string()),
        ("plant DOF", m.dof.to_string()),
        ("controller DOF", m.controller_dof.to_string()),
        ("non-zeros of K", m.nnz.to_string()),
        ("total mass (kg)", num(m.total_mass)),
        (
            "centre of mass (m)",
            format!(
                "({}, {}, {})",
                num(m.centre_of_mass[0]),
                num(m.centre_of_mass[1]),
                num(m.centre_of_mass[2])
            ),
        ),
        (
            "actuators / sensors",
            format!("{} / {}", m.actuators.len(), m.sensors.len()),
        ),
    ];
    for (k, v) in rows {
        let _ = write!(
            o,
            "<tr><th class=\"l\">{k}</th><td class=\"l\">{v}</td></tr>"
        );
    }
    o.push_str("</table>");

    if let Some(c) = &d.certificate {
        let class = match c.verdict.as_str() {
            "asymptotically stable" => "ok",
            "stable" => "warn",
            _ => "bad",
        };
        let _ = write!(
            o,
            "<h2>Stability certificate</h2><p><span class=\"verdict {class}\">{}</span></p><p>{}</p>",
            escape(&c.verdict),
            escape(&c.reason)
        );
        o.push_str("<table><tr><th class=\"l\">matrix</th><th>positive</th><th>zero</th><th>negative</th></tr>");
        for (name, p, z, n) in &c.inertia {
            let _ = write!(
                o,
                "<tr><td class=\"l\">{}</td><td>{p}</td><td>{z}</td><td>{n}</td></tr>",
                escape(name)
            );
        }
        let _ = write!(
            o,
            "</table><p>uncontrolled rigid-body modes: {}</p>",
            c.uncontrolled_rigid_body_modes
        );
    }

    o.push_str("<h2>Open-loop modes</h2>");
    mode_table(&mut o, &d.open_loop, false);
    o.push_str("<h2>Closed-loop modes</h2>");
    mode_table(&mut o, &d.closed_loop, true);

    o.push_str("<h2>Poles</h2>");
    o.push_str(&plots::s_plane(&d.open_poles, &d.closed_poles));

    if !d.frf.is_empty() {
        o.push_str("<h2>Frequency responses</h2>");
        for c in &d.frf {
            o.push_str(&plots::frf(c));
        }
    }
    if !d.mode_shapes.is_empty() {
        o.push_str("<h2>Mode shapes</h2>");
        for s in &d.mode_shapes {
            o.push_str(&plots::mode_shape(s));
        }
    }
    if !d.controller_matrices.is_empty() {
        o.push_str("<h2>Controller (to implement)</h2>");
        for mtx in &d.controller_matrices {
            let _ = write!(
                o,
                "<h3>{} ({}×{})</h3>",
                escape(&mtx.name),
                mtx.rows,
                mtx.cols
            );
            if mtx.rows * mtx.cols <= 60 * 60 {
                o.push_str("<table>");
                for row in mtx.dense() {
                    o.push_str("<tr>");
                    for v in row {
                        let _ = write!(o, "<td>{}</td>", num(v));
                    }
                    o.push_str("</tr>");
                }
                o.push_str("</table>");
            } else {
                let _ = write!(
                    o,
                    "<p class=\"note\">{} non-zeros; too large to print (see the JSON output)</p>",
                    mtx.entries.len()
                );
            }
        }
    }
    if !d.timings.is_empty() {
        o.push_str("<h2>Run times</h2><table><tr><th class=\"l\">stage</th><th>seconds</th></tr>");
        for (k, v) in &d.timings {
            let _ = write!(
                o,
                "<tr><td class=\"l\">{}</td><td>{v:.3}</td></tr>",
                escape(k)
            );
        }
        o.push_str("</table>");
    }
    o.push_str("</body></html>\n");
    o
}
