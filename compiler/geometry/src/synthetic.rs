//! Synthetic assemblies of any size, for benchmarks and scaling tests: a base plate with a
//! grid of cells, each a sleeve standing on the plate, a pin through it and a cap on top.

use crate::mesh::{Mesh, V3};
use crate::psi::Solid;
use dsm_frontend::model::{Geometry, Placement};

/// About `parts` parts: one base plate and (parts - 1) / 3 cells of three parts each.
pub fn fastener_grid(parts: usize) -> Vec<Solid> {
    let cells = parts.saturating_sub(1).div_ceil(3).max(1);
    let side = (cells as f64).sqrt().ceil() as usize;
    let pitch = 25.0;
    let extent = side as f64 * pitch;
    let mut out = vec![Solid {
        name: "base".into(),
        mesh: Mesh::cuboid(
            [-pitch / 2.0, -pitch / 2.0, -5.0],
            [extent - pitch / 2.0, extent - pitch / 2.0, 0.0],
        ),
        axes: vec![],
    }];
    for c in 0..cells {
        let (x, y) = ((c % side) as f64 * pitch, (c / side) as f64 * pitch);
        let place = |z: f64| Placement {
            translation_mm: [x, y, z],
            rotation_deg: [0.0; 3],
        };
        let prim = |g: Geometry, z: f64| {
            Mesh::primitive(&g, 0.05)
                .unwrap_or_default()
                .placed(&place(z))
        };
        out.push(Solid {
            name: format!("sleeve{c}"),
            mesh: prim(
                Geometry::Tube {
                    outer_radius_mm: 8.0,
                    inner_radius_mm: 4.0,
                    length_mm: 10.0,
                },
                5.0,
            ),
            axes: vec![V3::z()],
        });
        out.push(Solid {
            name: format!("pin{c}"),
            mesh: prim(
                Geometry::Cylinder {
                    radius_mm: 4.0,
                    length_mm: 12.0,
                },
                6.0,
            ),
            axes: vec![V3::z()],
        });
        out.push(Solid {
            name: format!("cap{c}"),
            mesh: Mesh::cuboid([x - 9.0, y - 9.0, 12.0], [x + 9.0, y + 9.0, 14.0]),
            axes: vec![],
        });
    }
    out
}

/// The N-screw benchmark family as a `.dsm` spec: one lid held by screws 1..=n of
/// `examples/meshes/lid_family` (in `meshes`), each stuck with prior q; a cell that can
/// unscrew the screws or mill the lid off to reach the core.
pub fn lid_family_spec(n: usize, q: f64, meshes: &std::path::Path) -> String {
    lid_family_cell_spec(n, q, meshes, 1.0, 0.0)
}

/// [`lid_family_spec`] in a cell whose screwdriver succeeds on a free screw with
/// probability `p_success` and whose pose check reports a part that came off as not moved
/// with probability `p_fp`: the noisy family `dsmc bench planners --lids` solves with SARSOP.
pub fn lid_family_cell_spec(
    n: usize,
    q: f64,
    meshes: &std::path::Path,
    p_success: f64,
    p_fp: f64,
) -> String {
    let mesh = |name: &str| meshes.join(format!("{name}.stl")).display().to_string();
    let mut s = format!(
        "product lid_{n} {{\n  targets: [core]\n  system: cell\n}}\n\n\
         part housing {{\n  mesh: \"{}\"\n  kind: housing\n  value: 300 s\n}}\n\n\
         part core {{\n  mesh: \"{}\"\n  kind: core\n  value: 600 s\n}}\n\n\
         part lid {{\n  mesh: \"{}\"\n  kind: lid\n  value: 120 s\n}}\n\n",
        mesh("housing"),
        mesh("core"),
        mesh("lid")
    );
    for k in 1..=n {
        s += &format!(
            "part screw{k} {{\n  mesh: \"{}\"\n  kind: screw\n  value: 1 s\n}}\n\n\
             condition screw{k}_stuck {{\n  effect: stuck(screw{k})\n  prior: {q}\n}}\n\n",
            mesh(&format!("screw{k}"))
        );
    }
    s += "tool gripper {\n  motion: pull\n  separates: [core, lid]\n  pull_distance: 100 mm\n  speed: 50 mm/s\n}\n\n\
          tool mill {\n  motion: mill\n  separates: [lid]\n  feed: 4 mm/s\n}\n\n\
          system cell {\n  tools: [gripper, screwdriver, mill]\n  observers: [pose_check]\n  t_change: 20 s\n  t_place: 8 s\n}\n\n";
    s += &format!(
        "tool screwdriver {{\n  motion: unscrew\n  separates: kind(screw)\n  time: 25 s\n  p_success: {p_success}\n}}\n\n\
         observer pose_check {{\n  mode: action_feedback\n  detects: stuck\n  p_tp: 1.0\n  p_fp: {p_fp}\n}}\n"
    );
    s
}

/// One part of a synthetic product: its name, kind, the part it is threaded on, its mesh.
pub struct SynthPart {
    pub name: String,
    pub kind: &'static str,
    pub on: Option<String>,
    pub mesh: Mesh,
}

/// A slab between `lo` and `hi` with rectangular through holes along `axis`; each hole is
/// `([u0, v0], [u1, v1])` in the two other axes (in order). Made of boxes that tile the
/// slab around the holes, row by row: square holes keep the geometry exact.
pub fn holed_slab(lo: [f64; 3], hi: [f64; 3], axis: usize, holes: &[([f64; 2], [f64; 2])]) -> Mesh {
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut vs: Vec<f64> = vec![lo[v], hi[v]];
    holes.iter().for_each(|(a, b)| vs.extend([a[1], b[1]]));
    vs.sort_by(f64::total_cmp);
    vs.dedup();
    let mut boxes = vec![];
    for w in vs.windows(2) {
        let (v0, v1) = (w[0], w[1]);
        // The holes this band crosses, in order along u; the slab between them is solid.
        let mut cuts: Vec<(f64, f64)> = holes
            .iter()
            .filter(|(a, b)| a[1] <= v0 && b[1] >= v1)
            .map(|(a, b)| (a[0], b[0]))
            .collect();
        cuts.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut start = lo[u];
        for (c0, c1) in cuts.into_iter().chain([(hi[u], hi[u])]) {
            if c0 > start {
                let (mut a, mut b) = (lo, hi);
                (a[u], b[u], a[v], b[v]) = (start, c0, v0, v1);
                boxes.push(Mesh::cuboid(a, b));
            }
            start = start.max(c1);
        }
    }
    Mesh::concat(boxes)
}

/// A row of `k` L-brackets on a plate, as AS1 has two: each bracket stands on the plate,
/// held by two bolts through its foot and the plate with a nut under the plate on each;
/// one rod runs through every bracket's upright above the bolt heads, with a nut at each
/// end. 5k + 4 parts; every hole is square with 0.1 mm clearance.
pub fn bracket_row(k: usize) -> Vec<SynthPart> {
    let k = k.max(1);
    let pitch = 60.0;
    let last = pitch * (k - 1) as f64;
    let part = |name: String, kind: &'static str, on: Option<String>, mesh: Mesh| SynthPart {
        name,
        kind,
        on,
        mesh,
    };
    let square = |cu: f64, cv: f64, half: f64| ([cu - half, cv - half], [cu + half, cv + half]);
    let bolt_xs = |j: usize| {
        let x = pitch * j as f64;
        [x - 10.0, x + 10.0]
    };
    let plate_holes: Vec<_> = (0..k)
        .flat_map(bolt_xs)
        .map(|x| square(x, 0.0, 3.0))
        .collect();
    let mut out = vec![part(
        "plate".into(),
        "plate",
        None,
        holed_slab(
            [-40.0, -20.0, -8.0],
            [last + 40.0, 20.0, 0.0],
            2,
            &plate_holes,
        ),
    )];
    for j in 0..k {
        let x = pitch * j as f64;
        let foot_holes: Vec<_> = bolt_xs(j).iter().map(|&b| square(b, 0.0, 3.0)).collect();
        let foot = holed_slab(
            [x - 16.0, -12.0, 0.0],
            [x + 16.0, 12.0, 6.0],
            2,
            &foot_holes,
        );
        // The upright's rod hole, in (y, z).
        let upright = holed_slab(
            [x - 3.0, -12.0, 6.0],
            [x + 3.0, 12.0, 46.0],
            0,
            &[([-4.0, 26.0], [4.0, 34.0])],
        );
        out.push(part(
            format!("bracket_{j}"),
            "bracket",
            None,
            Mesh::concat([foot, upright]),
        ));
        for (a, b) in bolt_xs(j).into_iter().enumerate() {
            let bolt = format!("bolt_{j}_{a}");
            let head = Mesh::cuboid([b - 5.0, -5.0, 6.0], [b + 5.0, 5.0, 10.0]);
            let shank = Mesh::cuboid([b - 2.9, -2.9, -16.0], [b + 2.9, 2.9, 6.0]);
            out.push(part(
                bolt.clone(),
                "bolt",
                None,
                Mesh::concat([head, shank]),
            ));
            let nut = holed_slab(
                [b - 5.0, -5.0, -14.0],
                [b + 5.0, 5.0, -8.0],
                2,
                &[square(b, 0.0, 3.0)],
            );
            out.push(part(format!("nut_{j}_{a}"), "nut", Some(bolt), nut));
        }
    }
    out.push(part(
        "rod".into(),
        "rod",
        None,
        Mesh::cuboid([-30.0, -3.9, 26.1], [last + 30.0, 3.9, 33.9]),
    ));
    for (name, x0, x1) in [
        ("rod_nut_a", -9.0, -3.0),
        ("rod_nut_b", last + 3.0, last + 9.0),
    ] {
        let ring = holed_slab(
            [x0, -8.0, 22.0],
            [x1, 8.0, 38.0],
            0,
            &[([-4.0, 26.0], [4.0, 34.0])],
        );
        out.push(part(name.into(), "nut", Some("rod".into()), ring));
    }
    out
}

/// A block with a deep narrow pocket, screwed to a base at the pocket's bottom (the test
/// of tool reach): the base (60 x 60 x 8 mm) under the block (40 x 40 x 40 mm), whose
/// square pocket is 10 mm wide and 34 mm deep; the screw's 8 mm head sits on the pocket's
/// floor, its shank through the floor into the base (square holes, 0.1 mm clearance).
/// The screw comes out only along +z, up the pocket; the block only once it is out.
pub fn pocket() -> Vec<SynthPart> {
    let square = |half: f64| ([-half, -half], [half, half]);
    let part = |name: &str, kind: &'static str, mesh: Mesh| SynthPart {
        name: name.into(),
        kind,
        on: None,
        mesh,
    };
    let floor = holed_slab([-20.0, -20.0, 0.0], [20.0, 20.0, 6.0], 2, &[square(3.0)]);
    let walls = holed_slab([-20.0, -20.0, 6.0], [20.0, 20.0, 40.0], 2, &[square(5.0)]);
    let head = Mesh::cuboid([-4.0, -4.0, 6.0], [4.0, 4.0, 10.0]);
    let shank = Mesh::cuboid([-2.9, -2.9, -6.0], [2.9, 2.9, 6.0]);
    vec![
        part(
            "base",
            "base",
            holed_slab([-30.0, -30.0, -8.0], [30.0, 30.0, 0.0], 2, &[square(3.0)]),
        ),
        part("block", "bracket", Mesh::concat([floor, walls])),
        part("screw", "screw", Mesh::concat([head, shank])),
    ]
}

/// The pocket as a `.dsm` spec whose meshes are `{meshes}/{part}.stl`, every part placed by
/// `placement` (e.g. `"  rotate: [10, 20, 30] deg\n  at: [1000, 0, 0] mm\n"`, or empty):
/// the base clamped, the block wanted; a gripper, a slim driver (6 mm across) that fits
/// the pocket, a wide one (14 mm) that does not, and a mill. Systems: `slim` and `wide`
/// (gripper, that driver, mill) and `wide_only` (gripper and the wide driver).
pub fn pocket_spec(meshes: &str, placement: &str) -> String {
    let mut s = String::from(
        "// A screw at the bottom of a deep narrow pocket (dsm_geometry::synthetic::pocket).\n\
         product pocket {\n  targets: [block]\n  fixed: [base]\n  system: slim\n}\n\n",
    );
    for (name, kind, value) in [
        ("base", "base", 0),
        ("block", "bracket", 300),
        ("screw", "screw", 1),
    ] {
        s += &format!(
            "part {name} {{\n  mesh: \"{meshes}/{name}.stl\"\n{placement}  kind: {kind}\n  value: {value} s\n}}\n\n"
        );
    }
    s + "tool gripper {\n  motion: pull\n  separates: kind(bracket)\n  speed: 50 mm/s\n}\n\n\
         tool slim_driver {\n  motion: unscrew\n  separates: kind(screw)\n  time: 10 s\n  reach: cylinder(diameter: 6 mm, length: 150 mm)\n}\n\n\
         tool wide_driver {\n  motion: unscrew\n  separates: kind(screw)\n  time: 10 s\n  reach: cylinder(diameter: 14 mm, length: 150 mm)\n}\n\n\
         tool mill {\n  motion: mill\n  separates: kind(screw)\n  time: 60 s\n}\n\n\
         observer feel {\n  mode: action_feedback\n  detects: stuck\n}\n\n\
         system slim {\n  tools: [gripper, slim_driver, mill]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}\n\n\
         system wide {\n  tools: [gripper, wide_driver, mill]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}\n\n\
         system wide_only {\n  tools: [gripper, wide_driver]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}\n\n\
         scenario nominal {}\n"
}

/// The parts' meshes in memory as ASCII STL, at `{meshes}/{part}.stl` (where the
/// `*_spec` functions point), for a spec to be added beside them.
pub fn in_memory(parts: &[SynthPart], meshes: &str) -> dsm_frontend::source::MemProvider {
    parts
        .iter()
        .fold(dsm_frontend::source::MemProvider::default(), |m, p| {
            m.with(
                format!("{meshes}/{}.stl", p.name),
                ascii_stl(&p.name, &p.mesh),
            )
        })
}

/// ASCII STL of a mesh, for specs written to memory or disk.
pub fn ascii_stl(name: &str, m: &Mesh) -> String {
    use std::fmt::Write;
    let mut s = format!("solid {name}\n");
    for t in &m.triangles {
        let n = m.normal(*t);
        let _ = writeln!(s, "facet normal {} {} {}\nouter loop", n.x, n.y, n.z);
        for &i in t {
            let v = m.vertices[i as usize];
            let _ = writeln!(s, "vertex {} {} {}", v.x, v.y, v.z);
        }
        s += "endloop\nendfacet\n";
    }
    s + &format!("endsolid {name}\n")
}

/// The bracket row as a `.dsm` spec whose meshes are `{meshes}/{part}.stl`: the plate
/// clamped, bracket 0 wanted, every nut possibly rusted on (one scenario per prior in
/// `priors`, named `q<percent>`); a gripper, a wrench and a nut splitter (a fixed time
/// per nut, whatever the way in).
pub fn bracket_row_spec(parts: &[SynthPart], meshes: &str, priors: &[f64]) -> String {
    let mut s = String::from(
        "product bracket_row {\n  targets: [bracket_0]\n  fixed: [plate]\n  system: cell\n}\n\n",
    );
    for p in parts {
        s += &format!(
            "part {} {{\n  mesh: \"{meshes}/{}.stl\"\n  kind: {}\n",
            p.name, p.name, p.kind
        );
        if let Some(on) = &p.on {
            s += &format!("  on: {on}\n");
        }
        let value = if p.name == "bracket_0" { 600 } else { 1 };
        s += &format!("  value: {value} s\n}}\n\n");
    }
    let nuts: Vec<&str> = parts
        .iter()
        .filter(|p| p.on.is_some())
        .map(|p| p.name.as_str())
        .collect();
    for n in &nuts {
        s += &format!("condition {n}_rusted {{\n  effect: stuck({n})\n}}\n\n");
    }
    for q in priors {
        s += &format!("scenario q{} {{\n", (q * 100.0).round());
        for n in &nuts {
            s += &format!("  {n}_rusted: {q}\n");
        }
        s += "}\n\n";
    }
    s + "tool gripper {\n  motion: pull\n  separates: any\n  except: kind(nut)\n  speed: 50 mm/s\n}\n\n\
         tool wrench {\n  motion: unscrew\n  separates: [kind(nut), kind(bolt)]\n  time: 12 s\n}\n\n\
         tool splitter {\n  motion: cut\n  separates: kind(nut)\n  time: 40 s\n}\n\n\
         observer torque {\n  mode: action_feedback\n  detects: stuck\n  p_tp: 1.0\n  p_fp: 0.0\n}\n\n\
         system cell {\n  tools: [gripper, wrench, splitter]\n  observers: [torque]\n  t_change: 10 s\n  t_place: 5 s\n}\n"
}

/// The one-cover family of many doubts: a cover screwed onto a clamped tray by `n` screws
/// in two rows along its long sides, over a core (the target) in the tray's cavity. Each
/// screw's shank passes through square holes in the cover and the tray's wall and floor
/// (0.1 mm clearance); its head sits on the cover. The core leaves upwards once the cover
/// is off; the cover once every screw is out, or by a cut. `n` >= 1 parts `screw1..=n`.
pub fn cover(n: usize) -> Vec<SynthPart> {
    covers(1, n)
}

/// `k` covers side by side over one long core, 2 mm apart, each screwed down by `n` screws
/// as in [`cover`]: the core leaves once every cover is off. With `k` = 1 the parts are
/// `cover` and `screw1..=n`; otherwise `cover1..=k` and screw `j` of cover `c` is
/// `screw{c}_{j}`.
pub fn covers(k: usize, n: usize) -> Vec<SynthPart> {
    let (k, n) = (k.max(1), n.max(1));
    let pitch = 10.0;
    let per_row = n.div_ceil(2);
    let segment = pitch * per_row as f64 + 12.0;
    let length = segment * k as f64;
    let width = 40.0;
    // Screw j of cover c: along the long sides, within its cover's segment.
    let at = |c: usize, j: usize| {
        let x = segment * c as f64 + 6.0 + pitch * (j / 2) as f64 + pitch / 2.0;
        let y = if j.is_multiple_of(2) {
            3.0
        } else {
            width - 3.0
        };
        (x, y)
    };
    let hole = |c: usize, j: usize| {
        let (x, y) = at(c, j);
        ([x - 1.0, y - 1.0], [x + 1.0, y + 1.0])
    };
    let all: Vec<([f64; 2], [f64; 2])> = (0..k)
        .flat_map(|c| (0..n).map(move |j| (c, j)))
        .map(|(c, j)| hole(c, j))
        .collect();
    let mut wall_holes = all.clone();
    wall_holes.push(([6.0, 6.0], [length - 6.0, width - 6.0]));
    let floor = holed_slab([0.0, 0.0, -10.0], [length, width, 0.0], 2, &all);
    let wall = holed_slab([0.0, 0.0, 0.0], [length, width, 20.0], 2, &wall_holes);
    let part = |name: String, kind: &'static str, mesh: Mesh| SynthPart {
        name,
        kind,
        on: None,
        mesh,
    };
    let mut parts = vec![
        part("tray".into(), "base", Mesh::concat([floor, wall])),
        part(
            "core".into(),
            "core",
            Mesh::cuboid([6.1, 6.1, 0.0], [length - 6.1, width - 6.1, 19.9]),
        ),
    ];
    let cover_name = |c: usize| {
        if k == 1 {
            "cover".to_string()
        } else {
            format!("cover{}", c + 1)
        }
    };
    let screw_name = |c: usize, j: usize| {
        if k == 1 {
            format!("screw{}", j + 1)
        } else {
            format!("screw{}_{}", c + 1, j + 1)
        }
    };
    for c in 0..k {
        let holes: Vec<_> = (0..n).map(|j| hole(c, j)).collect();
        // Neighbouring covers 2 mm apart: each can be lifted or cut on its own.
        let x0 = segment * c as f64 + if c == 0 { 0.0 } else { 1.0 };
        let x1 = segment * (c + 1) as f64 - if c + 1 == k { 0.0 } else { 1.0 };
        parts.push(part(
            cover_name(c),
            "cover",
            holed_slab([x0, 0.0, 20.0], [x1, width, 24.0], 2, &holes),
        ));
    }
    for c in 0..k {
        for j in 0..n {
            let (x, y) = at(c, j);
            let head = Mesh::cuboid([x - 2.5, y - 2.5, 24.0], [x + 2.5, y + 2.5, 27.0]);
            let shank = Mesh::cuboid([x - 0.9, y - 0.9, -6.0], [x + 0.9, y + 0.9, 24.0]);
            parts.push(part(screw_name(c, j), "screw", Mesh::concat([head, shank])));
        }
    }
    parts
}

/// The prior of screw k (1-based) of the cover family: distinct, 0.5-8 %, spread by the
/// golden ratio so that no two are equal and their order is not the screws'.
pub fn cover_prior(k: usize) -> f64 {
    let frac = (k as f64 * 0.618_033_988_749_895).fract();
    ((0.005 + 0.075 * frac) * 1e4).round() / 1e4
}

/// The cover family as a `.dsm` spec whose meshes are `{meshes}/{part}.stl`: the tray
/// clamped, the core wanted (1000 s), screw k stuck with [`cover_prior`]; a gripper, a screwdriver
/// (8 s a screw) and a mill that cuts the cover away (60 s and its 600 s of value); an
/// ideal check of whether a part moved.
pub fn cover_spec(parts: &[SynthPart], meshes: &str) -> String {
    covers_spec(parts, meshes, &CoversSpec::default())
}

/// What [`covers_spec`] declares beyond the parts.
#[derive(Clone, Debug)]
pub struct CoversSpec {
    /// Each cover's value (what cutting it loses), seconds.
    pub cover_value_s: f64,
    /// The prior that the core is glued to the tray (a condition only its own attempt
    /// reveals), if any.
    pub glued: Option<f64>,
    /// How often the check of whether a part moved errs (both ways); 0 for an ideal one.
    pub check_error: f64,
    /// The screwdriver's chance of turning a free screw out (below 1: it slips).
    pub screwdriver_success: f64,
}

impl Default for CoversSpec {
    fn default() -> Self {
        CoversSpec {
            cover_value_s: 600.0,
            glued: None,
            check_error: 0.0,
            screwdriver_success: 1.0,
        }
    }
}

/// The spec of [`covers`] (or [`cover`]): the tray clamped, the core wanted (1000 s),
/// screw k (counted over all covers) stuck with [`cover_prior`]; a gripper, a screwdriver
/// (8 s a screw) and a mill that cuts a cover away (60 s and its value); a check of
/// whether a part moved; what `extra` adds (glue, errors, slips).
pub fn covers_spec(parts: &[SynthPart], meshes: &str, extra: &CoversSpec) -> String {
    let screws: Vec<&str> = parts
        .iter()
        .filter(|p| p.kind == "screw")
        .map(|p| p.name.as_str())
        .collect();
    let covers = parts.iter().filter(|p| p.kind == "cover").count();
    let n = screws.len();
    let mut s = if covers == 1 {
        format!(
            "// A cover held by {n} screws, each with its own doubt (dsm_geometry::synthetic::cover).\n\
             product cover_{n} {{\n  targets: [core]\n  fixed: [tray]\n  system: cell\n}}\n\n"
        )
    } else {
        format!(
            "// {covers} covers held by {} screws each, each screw with its own doubt (dsm_geometry::synthetic::covers).\n\
             product covers_{covers}x{} {{\n  targets: [core]\n  fixed: [tray]\n  system: cell\n}}\n\n",
            n / covers,
            n / covers
        )
    };
    for p in parts {
        let value = match p.kind {
            "core" => 1000.0,
            "cover" => extra.cover_value_s,
            "screw" => 1.0,
            _ => 0.0,
        };
        s += &format!(
            "part {} {{\n  mesh: \"{meshes}/{}.stl\"\n  kind: {}\n  value: {value} s\n}}\n\n",
            p.name, p.name, p.kind
        );
    }
    for (k, name) in screws.iter().enumerate() {
        s += &format!(
            "condition {name}_stuck {{\n  effect: stuck({name})\n  prior: {}\n}}\n\n",
            cover_prior(k + 1)
        );
    }
    if let Some(q) = extra.glued {
        s += &format!(
            "condition core_glued {{\n  effect: stuck(core, with: tray)\n  prior: {q}\n}}\n\n"
        );
    }
    let slip = if extra.screwdriver_success < 1.0 {
        format!("\n  p_success: {}", extra.screwdriver_success)
    } else {
        String::new()
    };
    let e = extra.check_error;
    let cover = if covers == 1 { "cover" } else { "kind(cover)" };
    s + &format!(
        "tool gripper {{\n  motion: pull\n  separates: [core, {cover}]\n  time: 4 s\n}}\n\n"
    ) + &format!(
        "tool screwdriver {{\n  motion: unscrew\n  separates: kind(screw)\n  time: 8 s{slip}\n}}\n\n"
    ) + &format!("tool mill {{\n  motion: mill\n  separates: [{cover}]\n  time: 60 s\n}}\n\n")
        + &format!(
            "observer feel {{\n  mode: action_feedback\n  detects: stuck\n  p_tp: {:?}\n  p_fp: {e:?}\n}}\n\n",
            1.0 - e
        )
        + "system cell {\n  tools: [gripper, screwdriver, mill]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_comes_apart_cap_pin_sleeve() {
        let solids = fastener_grid(4);
        assert_eq!(solids.len(), 4);
        let a = crate::psi::analyze(
            &solids,
            crate::psi::Options {
                sampled: 64,
                tolerance_mm: 0.1,
            },
            &|| {},
        )
        .expect("analysis");
        let all = [true; 4];
        assert!(a.removable(3, &all).get(4), "the cap lifts first");
        assert!(!a.removable(2, &all).any(), "the pin is under the cap");
        assert!(
            a.removable(2, &[true, true, true, false]).get(4),
            "then the pin, along +z"
        );
    }
}
