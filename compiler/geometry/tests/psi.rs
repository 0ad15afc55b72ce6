//! psi on geometry whose free directions are known exactly.

use dsm_frontend::model::{Geometry, Placement};
use dsm_geometry::mesh::{Mesh, V3, rotation};
use dsm_geometry::psi::{Analysis, Options, Solid, analyze};

const OPTS: Options = Options {
    sampled: 600,
    tolerance_mm: 0.1,
};

fn solid(name: &str, mesh: Mesh) -> Solid {
    Solid {
        name: name.into(),
        mesh,
        axes: vec![],
    }
}

fn prim(g: Geometry, at: [f64; 3]) -> Mesh {
    Mesh::primitive(&g, 0.01)
        .expect("primitive")
        .placed(&Placement {
            translation_mm: at,
            rotation_deg: [0.0; 3],
        })
}

fn run(solids: &[Solid], opts: Options) -> Analysis {
    analyze(solids, opts, &|| {}).expect("analysis")
}

/// Rotates every solid (and its axes) by the same rotation.
fn rotate(solids: Vec<Solid>, deg: [f64; 3]) -> (Vec<Solid>, nalgebra::Rotation3<f64>) {
    let p = Placement {
        translation_mm: [0.0; 3],
        rotation_deg: deg,
    };
    let r = rotation(&p);
    let out = solids
        .into_iter()
        .map(|s| Solid {
            axes: s.axes.iter().map(|a| r * a).collect(),
            mesh: s.mesh.placed(&p),
            name: s.name,
        })
        .collect();
    (out, r)
}

/// The free directions of `i` against `j`, checked against `expected` wherever a direction
/// is farther than `margin` (radians) from the boundary `on_boundary` reports.
fn assert_free_set(
    a: &Analysis,
    i: usize,
    j: usize,
    expected: impl Fn(V3) -> bool,
    margin: impl Fn(V3) -> bool,
) {
    for k in 0..a.directions.len() {
        let d = a.directions.get(k);
        if margin(d) {
            continue;
        }
        assert_eq!(
            a.pair(i, j).get(k),
            expected(d),
            "{} vs {} along {d:?} ({:?})",
            a.names[i],
            a.names[j],
            a.directions.origins[k]
        );
    }
}

fn stacked_boxes() -> Vec<Solid> {
    vec![
        solid("bottom", Mesh::cuboid([0.0; 3], [10.0, 10.0, 10.0])),
        solid("top", Mesh::cuboid([0.0, 0.0, 10.0], [10.0, 10.0, 20.0])),
    ]
}

#[test]
fn stacked_boxes_the_top_leaves_through_the_upper_hemisphere() {
    for (solids, r) in [
        (stacked_boxes(), nalgebra::Rotation3::identity()),
        rotate(stacked_boxes(), [31.0, -47.0, 112.0]),
    ] {
        let a = run(&solids, OPTS);
        let up = r * V3::z();
        // Sliding along the contact face is free; anything into it is blocked.
        assert_free_set(
            &a,
            1,
            0,
            |d| d.dot(&up) >= 0.0,
            |d| d.dot(&up).abs() < 0.02 && d.dot(&up) < 0.0,
        );
        assert_free_set(
            &a,
            0,
            1,
            |d| d.dot(&up) <= 0.0,
            |d| d.dot(&up).abs() < 0.02 && d.dot(&up) > 0.0,
        );
        assert_eq!(a.contacts, [(0, 1)]);
    }
    let a = run(&stacked_boxes(), OPTS);
    for axis in ["+x", "-x", "+y", "-y", "+z"] {
        let k = a
            .directions
            .vectors
            .iter()
            .position(|_| true)
            .and_then(|_| (0..6).find(|&k| a.directions.name(k) == Some(axis)))
            .expect("axis");
        assert!(a.pair(1, 0).get(k), "top must be free along {axis}");
    }
    assert!(!a.pair(1, 0).get(5), "top cannot move into the bottom box");
}

/// A block with a round hole of radius r, depth `depth` from the top (z = 10); `through`
/// removes the bottom. The peg fills the hole with zero clearance and sticks out.
fn peg_in_hole(through: bool, peg_radius: f64) -> Vec<Solid> {
    let wall = prim(
        Geometry::Tube {
            outer_radius_mm: 15.0,
            inner_radius_mm: 5.0,
            length_mm: 10.0,
        },
        [0.0, 0.0, 5.0],
    );
    let block = if through {
        wall
    } else {
        Mesh::concat([
            wall,
            prim(
                Geometry::Cylinder {
                    radius_mm: 15.0,
                    length_mm: 4.0,
                },
                [0.0, 0.0, -2.0],
            ),
        ])
    };
    let peg = prim(
        Geometry::Cylinder {
            radius_mm: peg_radius,
            length_mm: 14.0,
        },
        [0.0, 0.0, 7.0],
    );
    vec![
        solid("block", block),
        Solid {
            name: "peg".into(),
            mesh: peg,
            axes: vec![V3::z()],
        },
    ]
}

fn within(d: V3, axis: V3, deg: f64) -> bool {
    d.dot(&axis) > deg.to_radians().cos()
}

#[test]
fn peg_in_a_blind_hole_leaves_along_its_axis_only() {
    for (solids, r) in [
        (peg_in_hole(false, 5.0), nalgebra::Rotation3::identity()),
        rotate(peg_in_hole(false, 5.0), [12.0, 70.0, -33.0]),
    ] {
        let a = run(&solids, OPTS);
        let axis = r * V3::z();
        let free: Vec<V3> = a.pair(1, 0).ones().map(|k| a.directions.get(k)).collect();
        assert!(
            free.iter().all(|d| within(*d, axis, 1.0)),
            "free beyond the axis: {free:?}"
        );
        assert!(
            free.iter().any(|d| within(*d, axis, 1e-6)),
            "the axis itself must be free"
        );
        // The block, against the peg, leaves along -axis only.
        let back: Vec<V3> = a.pair(0, 1).ones().map(|k| a.directions.get(k)).collect();
        assert!(
            back.iter().all(|d| within(*d, -axis, 1.0)) && !back.is_empty(),
            "{back:?}"
        );
        assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    }
}

#[test]
fn peg_in_a_through_hole_leaves_both_ways() {
    let a = run(&peg_in_hole(true, 5.0), OPTS);
    let free: Vec<V3> = a.pair(1, 0).ones().map(|k| a.directions.get(k)).collect();
    assert!(
        free.iter()
            .all(|d| within(*d, V3::z(), 1.0) || within(*d, -V3::z(), 1.0)),
        "{free:?}"
    );
    assert!(a.pair(1, 0).get(4) && a.pair(1, 0).get(5), "+z and -z free");
}

#[test]
fn interference_below_the_tolerance_is_absorbed_and_above_it_reported() {
    // A peg 0.05 mm too large for its hole: tessellated CAD's fake interference.
    let a = run(&peg_in_hole(true, 5.05), OPTS);
    assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    assert!(
        a.pair(1, 0).get(4) && a.pair(1, 0).get(5),
        "the fit is free along its axis"
    );
    let strict = run(
        &peg_in_hole(true, 5.05),
        Options {
            tolerance_mm: 0.02,
            ..OPTS
        },
    );
    assert_eq!(strict.interferences.len(), 1);
    let depth = strict.interferences[0].depth_mm;
    assert!((0.04..0.07).contains(&depth), "depth {depth}");
    assert!(
        !strict.pair(1, 0).any(),
        "interpenetrating parts are blocked every way"
    );
}

/// A lid on a housing, held by four screws whose shanks pass through holes in the lid
/// and whose heads sit on it.
fn lid_with_screws() -> Vec<Solid> {
    let housing = Mesh::cuboid([0.0, 0.0, 0.0], [40.0, 40.0, 10.0]);
    // The lid, 40 x 40 x 2 on top, with 2 x 2 square holes centred at (5, 5) etc., as a grid of boxes.
    let cuts = [0.0, 4.0, 6.0, 34.0, 36.0, 40.0];
    let hole = |x: usize, y: usize| (x == 1 || x == 3) && (y == 1 || y == 3);
    let mut cells = vec![];
    for x in 0..5 {
        for y in 0..5 {
            if !hole(x, y) {
                cells.push(Mesh::cuboid(
                    [cuts[x], cuts[y], 10.0],
                    [cuts[x + 1], cuts[y + 1], 12.0],
                ));
            }
        }
    }
    let mut solids = vec![solid("housing", housing), solid("lid", Mesh::concat(cells))];
    for (k, (x, y)) in [(5.0, 5.0), (35.0, 5.0), (5.0, 35.0), (35.0, 35.0)]
        .into_iter()
        .enumerate()
    {
        let shank = Mesh::cuboid([x - 1.0, y - 1.0, 10.0], [x + 1.0, y + 1.0, 12.0]);
        let head = Mesh::cuboid([x - 2.0, y - 2.0, 12.0], [x + 2.0, y + 2.0, 13.0]);
        solids.push(solid(
            &format!("screw{}", k + 1),
            Mesh::concat([shank, head]),
        ));
    }
    solids
}

#[test]
fn a_lid_is_blocked_until_its_screws_are_out() {
    let a = run(&lid_with_screws(), OPTS);
    let all = vec![true; a.len()];
    let lid = a.index("lid").expect("lid");
    assert!(
        !a.removable(lid, &all).any(),
        "the lid cannot leave while screwed"
    );
    for s in 1..=4 {
        let screw = a.index(&format!("screw{s}")).expect("screw");
        let free = a.removable(screw, &all);
        assert!(free.get(4), "screw{s} leaves along +z");
        assert!(
            free.ones()
                .all(|k| within(a.directions.get(k), V3::z(), 1.0)),
            "screw{s} only along its axis"
        );
        assert_eq!(a.best_pull(screw, &all), Some(4));
    }
    let present: Vec<bool> = a.names.iter().map(|n| !n.starts_with("screw")).collect();
    let free = a.removable(lid, &present);
    assert!(
        free.get(4) && free.get(0),
        "without screws the lid lifts and slides"
    );
    assert!(!free.get(5), "but not into the housing");
    assert_eq!(
        a.best_pull(lid, &present),
        Some(4),
        "pull straight up, the most clearance"
    );
    // The heads block the lid along +z.
    assert_eq!(
        a.blockers(lid, 4)
            .iter()
            .map(|&j| a.names[j].as_str())
            .collect::<Vec<_>>(),
        ["screw1", "screw2", "screw3", "screw4"]
    );
}

#[test]
fn an_l_in_the_corner_of_another_leaves_through_a_quarter_sphere() {
    // 20 mm deep in y, so the tolerance band around the boundary stays thin (tol / depth).
    let l1 = Mesh::concat([
        Mesh::cuboid([0.0, 0.0, 0.0], [10.0, 20.0, 30.0]),
        Mesh::cuboid([10.0, 0.0, 20.0], [30.0, 20.0, 30.0]),
    ]);
    let l2 = Mesh::concat([
        Mesh::cuboid([10.0, 0.0, 0.0], [30.0, 20.0, 10.0]),
        Mesh::cuboid([10.0, 0.0, 10.0], [20.0, 20.0, 20.0]),
    ]);
    for (solids, r) in [
        (
            vec![solid("gamma", l1.clone()), solid("ell", l2.clone())],
            nalgebra::Rotation3::identity(),
        ),
        rotate(
            vec![solid("gamma", l1), solid("ell", l2)],
            [-20.0, 15.0, 40.0],
        ),
    ] {
        let a = run(&solids, OPTS);
        let (x, z) = (r * V3::x(), r * V3::z());
        let edge = |d: V3| d.dot(&x).abs() < 0.05 || d.dot(&z).abs() < 0.05;
        assert_free_set(&a, 1, 0, |d| d.dot(&x) >= 0.0 && d.dot(&z) <= 0.0, edge);
        // psi_ij(d) = psi_ji(-d): the relation is antisymmetric in direction.
        assert_free_set(&a, 0, 1, |d| d.dot(&x) <= 0.0 && d.dot(&z) >= 0.0, edge);
    }
}

#[test]
fn a_part_enclosed_in_a_box_is_never_free() {
    let walls = [
        ([0.0, 0.0, 0.0], [10.0, 10.0, 1.0]),
        ([0.0, 0.0, 9.0], [10.0, 10.0, 10.0]),
        ([0.0, 0.0, 1.0], [1.0, 10.0, 9.0]),
        ([9.0, 0.0, 1.0], [10.0, 10.0, 9.0]),
        ([1.0, 0.0, 1.0], [9.0, 1.0, 9.0]),
        ([1.0, 9.0, 1.0], [9.0, 10.0, 9.0]),
    ];
    let shell = Mesh::concat(walls.map(|(lo, hi)| Mesh::cuboid(lo, hi)));
    let a = run(
        &[
            solid("box", shell),
            solid("inside", Mesh::cuboid([3.0; 3], [6.0; 3])),
        ],
        OPTS,
    );
    assert!(!a.pair(1, 0).any(), "an enclosed part has no way out");
    assert!(!a.pair(0, 1).any(), "nor does the box, through its content");
}

#[test]
fn a_part_inside_another_solid_is_an_interference() {
    let a = run(
        &[
            solid("block", Mesh::cuboid([0.0; 3], [10.0; 3])),
            solid("inner", Mesh::cuboid([4.0; 3], [6.0; 3])),
        ],
        OPTS,
    );
    assert_eq!(a.interferences.len(), 1);
    assert!(
        (a.interferences[0].depth_mm - 4.0).abs() < 1e-3,
        "{:?}",
        a.interferences
    );
    assert!(!a.pair(1, 0).any());
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let solids = lid_with_screws();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool")
        .install(|| run(&solids, OPTS));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool")
        .install(|| run(&solids, OPTS));
    assert_eq!(one.psi, two.psi);
    assert_eq!(one.directions.vectors, two.directions.vectors);
}

#[test]
fn the_shortcuts_never_change_an_answer() {
    use dsm_geometry::psi::analyze_unaccelerated;
    let opts = Options {
        sampled: 48,
        tolerance_mm: 0.1,
    };
    for solids in [lid_with_screws(), peg_in_hole(false, 5.0), stacked_boxes()] {
        assert_eq!(
            run(&solids, opts).psi,
            analyze_unaccelerated(&solids, opts).expect("analysis").psi
        );
    }
    for product in ["motor_one_lid", "motor_two_lids", "angle_grinder"] {
        let (solids, _) = dsm_geometry::assemble::solids(
            &example_model(product),
            &dsm_frontend::source::FsProvider,
            opts.tolerance_mm,
        );
        assert_eq!(
            run(&solids, opts).psi,
            analyze_unaccelerated(&solids, opts).expect("analysis").psi,
            "on {product}'s meshes"
        );
    }
}

fn example_model(name: &str) -> dsm_frontend::model::Model {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/{name}.dsm"));
    let checked = dsm_frontend::check(&path, &dsm_frontend::source::FsProvider);
    checked
        .model
        .unwrap_or_else(|| panic!("{name} checks: {:?}", checked.errors))
}

#[test]
fn shortcuts_agree_on_thin_inside_out_and_open_meshes() {
    use dsm_geometry::psi::analyze_unaccelerated;
    let opts = Options {
        sampled: 64,
        tolerance_mm: 0.1,
    };
    let thin = solid("foil", Mesh::cuboid([0.0, 0.0, 10.0], [10.0, 10.0, 10.05]));
    let inside_out = solid(
        "flipped",
        Mesh::cuboid([0.0, 0.0, 10.05], [10.0, 10.0, 12.0]).flipped(),
    );
    let mut open = Mesh::cuboid([0.0; 3], [10.0, 10.0, 10.0]).flipped();
    open.triangles.pop();
    let solids = vec![solid("open", open), thin, inside_out];
    assert_eq!(
        run(&solids, opts).psi,
        analyze_unaccelerated(&solids, opts).expect("analysis").psi
    );
    let warned = dsm_geometry::assemble::thin_parts(&solids, &[None, None, None], 0.1);
    let names: Vec<String> = warned.iter().map(|w| w.diagnostic().message).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    assert!(names[0].contains("`foil`"), "{names:?}");
}

#[test]
fn an_open_inside_out_box_is_oriented_before_erosion() {
    let mut open = Mesh::cuboid([0.0; 3], [10.0, 10.0, 10.0]).flipped();
    open.triangles.pop();
    let a = run(
        &[
            solid("open", open),
            solid("top", Mesh::cuboid([0.0, 0.0, 10.0], [10.0, 10.0, 20.0])),
        ],
        OPTS,
    );
    assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    assert!(a.pair(1, 0).get(4), "the top box lifts off");
}

/// The free directions of `i` against `j` among those of the set within 1e-3 (the set's
/// merging distance) of the plane normal to `n`: the in-plane directions of a contact face,
/// or the axes the set kept in their place.
fn in_plane(a: &Analysis, i: usize, j: usize, n: V3) -> (usize, usize) {
    let (mut all, mut free) = (0, 0);
    for k in 0..a.directions.len() {
        if a.directions.get(k).dot(&n).abs() < 1e-3 {
            all += 1;
            free += usize::from(a.pair(i, j).get(k));
        }
    }
    (all, free)
}

#[test]
fn boxes_face_to_face_slide_along_the_face_at_any_angle() {
    // Two 20 x 20 x 60 mm boxes side by side, turned 1 degree about the vertical, and a
    // seeded general rotation a metre from the origin: every in-plane direction of the set
    // is free for each against the other, and moving into the face is blocked.
    for deg in [[0.0, 0.0, 1.0], [31.0, -47.0, 112.0], [0.0, 0.0, 0.01]] {
        let p = Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: deg,
        };
        let r = rotation(&p);
        let solids = vec![
            solid("a", Mesh::cuboid([0.0; 3], [20.0, 20.0, 60.0]).placed(&p)),
            solid(
                "b",
                Mesh::cuboid([20.0, 0.0, 0.0], [40.0, 20.0, 60.0]).placed(&p),
            ),
        ];
        let a = run(&solids, OPTS);
        let n = r * V3::x();
        let (all, free) = in_plane(&a, 1, 0, n);
        assert!(
            all >= 4,
            "{deg:?}: the face's directions are in the set ({all})"
        );
        assert_eq!(free, all, "{deg:?}: b slides along the face");
        assert_eq!(in_plane(&a, 0, 1, n), (all, all), "{deg:?}: a slides too");
        // Straight into the face (the set's nearest direction, within its merging distance).
        let into = (0..a.directions.len())
            .min_by(|&x, &y| {
                let d = |k: usize| (a.directions.get(k) + n).norm();
                d(x).total_cmp(&d(y))
            })
            .expect("directions");
        assert!((a.directions.get(into) + n).norm() < 1e-3);
        assert!(!a.pair(1, 0).get(into), "{deg:?}: b into a");
    }
}

#[test]
fn a_t_bar_in_a_c_channel_slides_along_the_channel_at_any_angle() {
    // A C-channel (a base and two lips over a slot) and a T-bar in it with 0.05 mm play
    // under the tolerance: the only way out is along the channel, whose direction is not
    // an axis once rotated - it comes from the contact normals' cross products.
    let channel = Mesh::concat([
        Mesh::cuboid([0.0, 0.0, 0.0], [30.0, 100.0, 5.0]),
        Mesh::cuboid([0.0, 0.0, 5.0], [5.0, 100.0, 15.0]),
        Mesh::cuboid([25.0, 0.0, 5.0], [30.0, 100.0, 15.0]),
        Mesh::cuboid([0.0, 0.0, 15.0], [10.0, 100.0, 20.0]),
        Mesh::cuboid([20.0, 0.0, 15.0], [30.0, 100.0, 20.0]),
    ]);
    let bar = Mesh::concat([
        Mesh::cuboid([5.05, 10.0, 5.05], [24.95, 90.0, 14.95]),
        Mesh::cuboid([10.05, 10.0, 14.95], [19.95, 90.0, 25.0]),
    ]);
    for deg in [[0.0; 3], [17.0, 63.0, -140.0]] {
        let p = Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: deg,
        };
        let r = rotation(&p);
        let solids = vec![
            solid("channel", channel.clone().placed(&p)),
            solid("bar", bar.clone().placed(&p)),
        ];
        let a = run(&solids, OPTS);
        let along = r * V3::y();
        let free: Vec<V3> = a.pair(1, 0).ones().map(|k| a.directions.get(k)).collect();
        assert!(!free.is_empty(), "{deg:?}: the bar can leave");
        for d in &free {
            assert!(
                d.dot(&along).abs() > 0.999,
                "{deg:?}: free along {d:?}, off the channel"
            );
        }
        for s in [1.0, -1.0] {
            assert!(
                free.iter().any(|d| (d - along * s).norm() < 1e-6),
                "{deg:?}: free exactly along the channel ({s})"
            );
        }
    }
}

#[test]
fn a_round_peg_with_a_tight_fit_leaves_along_its_axis() {
    // 0.05 mm radial clearance, both tessellated at 0.01 mm chords, at the default 0.1 mm
    // tolerance: free along the axis (up and, through the hole, down), in no other axis.
    for (solids, r) in [
        (peg_in_hole(true, 4.95), nalgebra::Rotation3::identity()),
        rotate(peg_in_hole(true, 4.95), [23.0, -71.0, 5.0]),
    ] {
        let a = run(&solids, OPTS);
        let axis = r * V3::z();
        assert!(a.interferences.is_empty(), "{:?}", a.interferences);
        for s in [1.0, -1.0] {
            let k = a
                .directions
                .vectors
                .iter()
                .position(|v| (V3::from(*v) - axis * s).norm() < 1e-6)
                .expect("the axis is in the set");
            assert!(a.pair(1, 0).get(k), "the peg leaves along {s} axis");
        }
        assert!(
            a.pair(1, 0)
                .ones()
                .all(|k| within(a.directions.get(k), axis, 3.0)
                    || within(a.directions.get(k), -axis, 3.0))
        );
    }
}

#[test]
fn cubes_meeting_along_an_edge_or_at_a_corner_touch_but_do_not_interfere() {
    // Voxel pieces of burr puzzles meet like this; plain and rotated a metre out.
    for other in [[10.0, 10.0, 0.0], [10.0, 10.0, 10.0]] {
        for deg in [[0.0; 3], [12.0, -33.0, 71.0]] {
            let p = Placement {
                translation_mm: [870.0, -640.0, 1130.0],
                rotation_deg: deg,
            };
            let r = rotation(&p);
            let solids = vec![
                solid("a", Mesh::cuboid([0.0; 3], [10.0, 10.0, 10.0]).placed(&p)),
                solid(
                    "b",
                    Mesh::cuboid(other, [other[0] + 10.0, other[1] + 10.0, other[2] + 10.0])
                        .placed(&p),
                ),
            ];
            let a = run(&solids, OPTS);
            assert!(
                a.interferences.is_empty(),
                "{other:?} {deg:?}: {:?}",
                a.interferences
            );
            // b leaves away from a (from centre to centre), and in most directions.
            let away = (r * V3::from(other)).normalize();
            let k = (0..a.directions.len())
                .max_by(|&x, &y| {
                    a.directions
                        .get(x)
                        .dot(&away)
                        .total_cmp(&a.directions.get(y).dot(&away))
                })
                .expect("directions");
            assert!(
                a.pair(1, 0).get(k),
                "{other:?} {deg:?}: b leaves away from a"
            );
            assert!(
                a.pair(1, 0).count() > a.directions.len() / 2,
                "{other:?} {deg:?}"
            );
        }
    }
}

#[test]
fn a_cube_slides_out_of_a_notch_whose_cubes_meet_along_an_edge() {
    // One part of two voxels meeting only along an edge (the erosion mitre cannot offset
    // that edge sideways: its faces have opposite normals); a cube in the notch they form
    // touches both and slides out along the edge, plain and rotated.
    let notch = Mesh::concat([
        Mesh::cuboid([0.0, 0.0, 0.0], [10.0, 10.0, 10.0]),
        Mesh::cuboid([10.0, 10.0, 0.0], [20.0, 20.0, 10.0]),
    ]);
    let cube = Mesh::cuboid([10.0, 0.0, 0.0], [20.0, 10.0, 10.0]);
    for deg in [[0.0; 3], [40.0, 25.0, -130.0]] {
        let p = Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: deg,
        };
        let r = rotation(&p);
        let solids = vec![
            solid("notch", notch.clone().weld(1e-9).placed(&p)),
            solid("cube", cube.clone().placed(&p)),
        ];
        let a = run(&solids, OPTS);
        assert!(a.interferences.is_empty(), "{deg:?}: {:?}", a.interferences);
        // Along the edge, and sliding off each face it touches.
        for axis in [V3::z(), -V3::z(), V3::x(), -V3::y()] {
            let want = (r * axis).normalize();
            let k = (0..a.directions.len())
                .max_by(|&x, &y| {
                    a.directions
                        .get(x)
                        .dot(&want)
                        .total_cmp(&a.directions.get(y).dot(&want))
                })
                .expect("directions");
            assert!(
                a.directions.get(k).dot(&want) > 1.0 - 1e-9,
                "{deg:?}: {axis:?} is in the set"
            );
            assert!(
                a.pair(1, 0).get(k),
                "{deg:?}: the cube leaves along {axis:?}"
            );
        }
    }
}

/// Cells of `SIDE`-mm voxels as one mesh per piece, one vertex per grid point (so cells of
/// one piece that meet at an edge share it, as voxel exports do), placed by `p`.
fn voxel_piece(cells: &[[i32; 3]], p: &Placement) -> Mesh {
    const SIDE: f64 = 10.0;
    let set: std::collections::BTreeSet<[i32; 3]> = cells.iter().copied().collect();
    let mut faces = vec![];
    for c in &set {
        let lo = c.map(|x| x as f64 * SIDE);
        let hi = c.map(|x| (x + 1) as f64 * SIDE);
        faces.push(Mesh::cuboid(lo, hi));
    }
    // Whole cubes, welded: inner faces come in opposite pairs and are dropped below.
    let all = Mesh::concat(faces).weld(1e-9);
    let mut seen = std::collections::BTreeMap::new();
    for t in &all.triangles {
        let mut k = *t;
        k.sort_unstable();
        *seen.entry(k).or_insert(0) += 1;
    }
    let triangles = all
        .triangles
        .iter()
        .filter(|t| {
            let mut k = **t;
            k.sort_unstable();
            seen[&k] == 1
        })
        .copied()
        .collect();
    Mesh {
        vertices: all.vertices,
        triangles,
    }
    .placed(p)
}

/// Edge and vertex contact is contact (issue 15, item 4): exactly the directions that
/// move one box into the other are blocked - those with a negative component along every
/// axis the contact separates them by - plain and under a seeded rotation a metre out, and
/// nothing is an interference.
#[test]
fn boxes_meeting_along_an_edge_or_at_a_vertex_are_blocked_exactly_into_each_other() {
    for (other, axes) in [
        ([10.0, 10.0, 0.0], vec![0usize, 1]),
        ([10.0, 10.0, 10.0], vec![0, 1, 2]),
        ([10.0, 0.0, 10.0], vec![0, 2]),
    ] {
        for deg in [[0.0; 3], [-151.3, 48.2, 17.9], [0.7, -0.3, 1.0]] {
            let p = Placement {
                translation_mm: [870.0, -640.0, 1130.0],
                rotation_deg: deg,
            };
            let r = rotation(&p);
            let hi = |o: [f64; 3]| [o[0] + 10.0, o[1] + 10.0, o[2] + 10.0];
            let solids = vec![
                solid("a", Mesh::cuboid([0.0; 3], [10.0; 3]).placed(&p)),
                solid("b", Mesh::cuboid(other, hi(other)).placed(&p)),
            ];
            let a = run(&solids, OPTS);
            assert!(
                a.interferences.is_empty(),
                "{other:?} {deg:?}: {:?}",
                a.interferences
            );
            assert_eq!(a.contacts, vec![(0, 1)], "{other:?} {deg:?}: they touch");
            // b moving along d (in a's frame: r^-1 d) runs into a exactly when it moves
            // towards a along every separating axis; within 1 degree of the boundary the
            // tolerance decides.
            let local = |d: V3| r.inverse() * d;
            let expected = |d: V3| {
                let l = local(d);
                !axes.iter().all(|&k| l[k] < 0.0)
            };
            let margin = |d: V3| {
                let l = local(d);
                axes.iter().any(|&k| l[k].abs() < 0.02)
            };
            assert_free_set(&a, 1, 0, expected, margin);
            assert_free_set(&a, 0, 1, |d| expected(-d), |d| margin(-d));
        }
    }
}

/// Burr-puzzle-like pieces: an L of three voxels and a bar of two whose voxels meet only
/// along an edge, and a third piece resting face to face on the L. The bar leaves along
/// every direction that does not run into the L; nothing interferes.
#[test]
fn voxel_pieces_meeting_along_an_edge_are_in_contact_not_interfering() {
    let l_cells = [[0, 0, 0], [1, 0, 0], [1, 0, 1]];
    // Meets the L's cells [1,0,0] and [1,0,1] only along the edge x = 20, y = 10.
    let bar_cells = [[2, 1, 0], [2, 1, 1]];
    // On the L's foot, against its upright.
    let top_cells = [[0, 0, 1]];
    for deg in [[0.0; 3], [33.0, -71.0, 12.5]] {
        let p = Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: deg,
        };
        let r = rotation(&p);
        let solids = vec![
            solid("l", voxel_piece(&l_cells, &p)),
            solid("bar", voxel_piece(&bar_cells, &p)),
            solid("top", voxel_piece(&top_cells, &p)),
        ];
        let a = run(&solids, OPTS);
        assert!(a.interferences.is_empty(), "{deg:?}: {:?}", a.interferences);
        assert!(
            a.contacts.contains(&(0, 1)),
            "{deg:?}: the bar touches the L"
        );
        let local = |d: V3| r.inverse() * d;
        // The bar runs into the L only moving -x and -y at once (both span z 0..20, so
        // any z component still starts into the L along the shared edge).
        assert_free_set(
            &a,
            1,
            0,
            |d| {
                let l = local(d);
                !(l.x < 0.0 && l.y < 0.0)
            },
            |d| {
                let l = local(d);
                l.x.abs() < 0.02 || l.y.abs() < 0.02
            },
        );
        // The top rests on the L: blocked straight down, free straight up.
        let up = (0..a.directions.len())
            .max_by(|&x, &y| {
                let dx = local(a.directions.get(x)).z;
                let dy = local(a.directions.get(y)).z;
                dx.total_cmp(&dy)
            })
            .expect("directions");
        assert!(a.pair(2, 0).get(up), "{deg:?}: the top lifts off");
        assert!(
            !a.pair(2, 0).get(up ^ 1),
            "{deg:?}: the top cannot sink into the L"
        );
    }
}

/// An interference is reported only beyond the tolerance, with its depth and both parts.
#[test]
fn overlapping_boxes_are_an_interference_only_beyond_the_tolerance() {
    for (overlap, reported) in [(0.05, false), (0.09, false), (0.3, true), (2.0, true)] {
        for deg in [[0.0; 3], [21.0, -8.0, 133.0]] {
            let p = Placement {
                translation_mm: [870.0, -640.0, 1130.0],
                rotation_deg: deg,
            };
            let solids = vec![
                solid("a", Mesh::cuboid([0.0; 3], [10.0; 3]).placed(&p)),
                solid(
                    "b",
                    Mesh::cuboid([10.0 - overlap, 2.0, 2.0], [20.0, 8.0, 8.0]).placed(&p),
                ),
            ];
            let a = run(&solids, OPTS);
            assert_eq!(
                a.interferences.len(),
                reported as usize,
                "overlap {overlap} {deg:?}: {:?}",
                a.interferences
            );
            if let Some(i) = a.interferences.first() {
                assert_eq!((i.a, i.b), (0, 1));
                assert!(
                    (i.depth_mm - overlap).abs() < 1e-3,
                    "overlap {overlap} {deg:?}: depth {}",
                    i.depth_mm
                );
                assert!(!a.pair(0, 1).any() && !a.pair(1, 0).any());
            } else {
                // Absorbed: b still leaves along +x, away from a, and slides along the face.
                let r = rotation(&p);
                for (axis, free) in [(V3::x(), true), (V3::z(), true), (-V3::x(), false)] {
                    let want = r * axis;
                    let k = (0..a.directions.len())
                        .max_by(|&x, &y| {
                            let (dx, dy) = (a.directions.get(x), a.directions.get(y));
                            dx.dot(&want).total_cmp(&dy.dot(&want))
                        })
                        .expect("directions");
                    assert_eq!(
                        a.pair(1, 0).get(k),
                        free,
                        "overlap {overlap} {deg:?} {axis:?}"
                    );
                }
            }
        }
    }
}

/// A part repeated in the assembly is judged once, and every copy is warned about; a thick
/// part next to it is cleared without eroding it.
#[test]
fn every_copy_of_a_thin_part_is_warned_about() {
    let foil = Mesh::cuboid([0.0, 0.0, 0.0], [10.0, 10.0, 0.05]);
    let r = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 2.0);
    let moved = Mesh {
        vertices: foil
            .vertices
            .iter()
            .map(|v| r * v + V3::new(400.0, -250.0, 90.0))
            .collect(),
        triangles: foil.triangles.clone(),
    };
    let block = Mesh::cuboid([20.0, 0.0, 0.0], [30.0, 10.0, 10.0]);
    let solids = vec![
        solid("foil_1", foil),
        solid("block", block),
        solid("foil_2", moved),
    ];
    let warned = dsm_geometry::assemble::thin_parts(&solids, &[None, None, None], 0.1);
    let messages: Vec<String> = warned.iter().map(|w| w.diagnostic().message).collect();
    assert_eq!(messages.len(), 2, "{messages:?}");
    assert!(messages[0].contains("`foil_1`") && messages[1].contains("`foil_2`"));
}
