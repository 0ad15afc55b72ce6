//! A finished (or interrupted) run as an SVG timeline, like the paper's Fig. 7: actions as
//! squares at the time they started, the observation that followed as a circle, coloured by
//! what it said. Plain SVG text; no plotting stack on the robot side.

use crate::session::Report;
use std::fmt::Write;

fn colour(observation: &str) -> &'static str {
    match observation {
        "moved" | "true" => "#2e7d32",
        "not_moved" => "#c62828",
        "absent" | "false" => "#6a1b9a",
        "destroyed" => "#ef6c00",
        _ => "#616161",
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn svg(title: &str, r: &Report) -> String {
    let total = r.time_s.max(1.0);
    let (left, width, row) = (40.0, 900.0, 60.0);
    let height = 230.0;
    let x = |t: f64| left + width * t / total;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{height}" font-family="sans-serif" font-size="11">"#,
        w = left * 2.0 + width
    );
    let _ = writeln!(
        s,
        r#"<text x="{left}" y="18" font-size="13">{} - {} in {:.1} s</text>"#,
        escape(title),
        if r.success {
            "done"
        } else if r.aborted {
            "aborted"
        } else if r.finished {
            "failed"
        } else {
            "interrupted"
        },
        r.time_s
    );
    let axis = row + 40.0;
    let _ = writeln!(
        s,
        r##"<line x1="{left}" y1="{axis}" x2="{}" y2="{axis}" stroke="#000"/>"##,
        left + width
    );
    let ticks = 5;
    for i in 0..=ticks {
        let t = total * i as f64 / ticks as f64;
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{t:.0} s</text>"#,
            x(t),
            axis + 16.0
        );
    }
    let mut t = 0.0;
    for step in &r.steps {
        let (xs, xe) = (x(t), x(t + step.time_s));
        let _ = writeln!(
            s,
            r##"<rect x="{:.1}" y="{:.1}" width="10" height="10" fill="#1565c0"><title>{}</title></rect>"##,
            xs - 5.0,
            row - 5.0,
            escape(&step.what)
        );
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="5" fill="{}"><title>{}</title></circle>"#,
            xe,
            row + 15.0,
            colour(&step.observation),
            escape(&step.observation)
        );
        let _ = writeln!(
            s,
            r#"<text transform="translate({:.1},{:.1}) rotate(40)">{}: {}</text>"#,
            xs,
            axis + 28.0,
            escape(&step.what),
            escape(&step.observation)
        );
        t += step.time_s;
    }
    s.push_str("</svg>\n");
    s
}
