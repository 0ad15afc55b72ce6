//! The convex hull of points in a plane: the outline of a part seen along a direction, for
//! the milling toolpath (`dsm_builder::build::toolpath`) and the tool envelopes
//! (`envelope`).

/// The convex hull of 2-D points, counter-clockwise (Andrew's monotone chain); fewer
/// than three distinct points come back as they are.
pub fn convex_hull(mut p: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut out: Vec<(f64, f64)> = vec![];
    for pass in 0..2 {
        let start = out.len();
        let points: Vec<(f64, f64)> = if pass == 0 {
            p.clone()
        } else {
            p.iter().rev().copied().collect()
        };
        for q in points {
            while out.len() >= start + 2 && cross(out[out.len() - 2], out[out.len() - 1], q) <= 0.0
            {
                out.pop();
            }
            out.push(q);
        }
        out.pop();
    }
    out
}
