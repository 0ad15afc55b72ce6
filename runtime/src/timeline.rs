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

/// Width of a label in px at font size 11 (sans-serif averages about 0.56 em per character):
/// what sizes the picture so that no label is cut off.
fn label_px(text: &str) -> f64 {
    6.2 * text.chars().count() as f64
}

/// The labels' anchors: each at its step's start, pushed right past the previous one when
/// steps start (nearly) together, as start readings do.
fn label_xs(starts: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(starts.len());
    for &x in starts {
        let x = out.last().map_or(x, |&prev| x.max(prev + LABEL_GAP));
        out.push(x);
    }
    out
}

/// The least distance between two rotated labels' anchors, px (one line of text).
const LABEL_GAP: f64 = 13.0;

pub fn svg(title: &str, r: &Report) -> String {
    let total = r.time_s.max(1.0);
    let (left, width, row) = (40.0, 900.0, 60.0);
    let x = |t: f64| left + width * t / total;
    let axis = row + 40.0;
    let labels: Vec<String> = r
        .steps
        .iter()
        .map(|st| format!("{}: {}", st.what, st.observation))
        .collect();
    let mut starts = vec![];
    let mut t = 0.0;
    for step in &r.steps {
        starts.push(x(t));
        t += step.time_s;
    }
    let anchors = label_xs(&starts);
    let (sin, cos) = 40f64.to_radians().sin_cos();
    // Labels run down and right at 40 degrees from their anchor: the picture grows to hold
    // the longest and the rightmost.
    let below = labels.iter().map(|l| label_px(l) * sin).fold(0.0, f64::max);
    let right = anchors
        .iter()
        .zip(&labels)
        .map(|(a, l)| a + label_px(l) * cos + 12.0)
        .fold(left * 2.0 + width, f64::max);
    let height = (axis + 28.0 + below + 16.0).max(230.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{height:.0}" font-family="sans-serif" font-size="11">"#,
        w = right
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
    for (k, step) in r.steps.iter().enumerate() {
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
            r#"<text transform="translate({:.1},{:.1}) rotate(40)">{}</text>"#,
            anchors[k],
            axis + 28.0,
            escape(&labels[k])
        );
        t += step.time_s;
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::{LABEL_GAP, label_xs};

    #[test]
    fn labels_of_steps_that_start_together_do_not_overlap() {
        let xs = label_xs(&[40.0, 40.0, 40.0, 300.0, 305.0]);
        assert_eq!(
            xs,
            [
                40.0,
                40.0 + LABEL_GAP,
                40.0 + 2.0 * LABEL_GAP,
                300.0,
                300.0 + LABEL_GAP
            ]
        );
    }
}
