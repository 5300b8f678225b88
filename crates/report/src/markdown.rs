//! The report as Markdown (tables only; plots are in the HTML).
use std::fmt::Write;

use crate::data::{ModeKind, ModeTable, ReportData};

fn table(o: &mut String, t: &ModeTable, closed: bool) {
    if closed {
        o.push_str("| mode | f (Hz) | ζ | ζ open | Δζ | kind |\n|---:|---:|---:|---:|---:|---|\n");
    } else {
        o.push_str("| mode | f (Hz) | ζ | kind |\n|---:|---:|---:|---|\n");
    }
    for r in &t.rows {
        if r.kind == ModeKind::RigidBody {
            let _ = write!(o, "| {} | {:.6} | – |", r.index, r.frequency_hz);
        } else {
            let _ = write!(
                o,
                "| {} | {:.6} | {:.6} |",
                r.index, r.frequency_hz, r.damping_ratio
            );
        }
        if closed {
            match r.open_loop_damping_ratio {
                Some(z) => {
                    let _ = write!(o, " {:.6} | {:.6} |", z, r.damping_ratio - z);
                }
                None => o.push_str(" – | – |"),
            }
        }
        let _ = writeln!(o, " {} |", r.kind.label());
    }
    let _ = writeln!(o, "\n{}\n", t.completeness);
    if closed {
        let _ = writeln!(
            o,
            "### Real (overdamped) poles: {}\n\n{}",
            t.overdamped.len(),
            crate::data::OVERDAMPED_NOTE
        );
        if !t.overdamped.is_empty() {
            o.push_str("\n| pole | λ (1/s) | \\|λ\\|/2π (Hz) | τ = 1/\\|λ\\| (s) | kind |\n|---:|---:|---:|---:|---|\n");
            for r in &t.overdamped {
                let _ = writeln!(
                    o,
                    "| {} | {:.6e} | {:.6} | {:.6e} | {} |",
                    r.index,
                    r.real_part(),
                    r.frequency_hz,
                    1.0 / r.magnitude(),
                    r.kind.label()
                );
            }
        }
        o.push('\n');
    }
}

/// Renders the report as Markdown.
pub fn render(d: &ReportData) -> String {
    let mut o = String::new();
    let m = &d.model;
    let _ = writeln!(o, "# {}\n", d.title);
    let _ = writeln!(
        o,
        "Model `{}`: {} nodes, {} elements, {} plant DOF, {} controller DOF, total mass {:.6e} kg.\n",
        m.source, m.nodes, m.elements, m.dof, m.controller_dof, m.total_mass
    );
    if let Some(c) = &d.certificate {
        let _ = writeln!(
            o,
            "## Stability certificate\n\n**{}** — {}\n",
            c.verdict, c.reason
        );
        o.push_str("| matrix | positive | zero | negative |\n|---|---:|---:|---:|\n");
        for (name, p, z, n) in &c.inertia {
            let _ = writeln!(o, "| {name} | {p} | {z} | {n} |");
        }
        let _ = writeln!(
            o,
            "\nUncontrolled rigid-body modes: {}\n",
            c.uncontrolled_rigid_body_modes
        );
    }
    o.push_str("## Open-loop modes\n\n");
    table(&mut o, &d.open_loop, false);
    o.push_str("## Closed-loop modes\n\n");
    table(&mut o, &d.closed_loop, true);
    if !d.timings.is_empty() {
        o.push_str("## Run times\n\n| stage | s |\n|---|---:|\n");
        for (k, v) in &d.timings {
            let _ = writeln!(o, "| {k} | {v:.3} |");
        }
    }
    o
}
