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
          tool screwdriver {\n  motion: unscrew\n  separates: kind(screw)\n  time: 25 s\n}\n\n\
          tool mill {\n  motion: mill\n  separates: [lid]\n  feed: 4 mm/s\n}\n\n\
          observer pose_check {\n  mode: action_feedback\n  detects: stuck\n  p_tp: 1.0\n  p_fp: 0.0\n}\n\n\
          system cell {\n  tools: [gripper, screwdriver, mill]\n  observers: [pose_check]\n  t_change: 20 s\n  t_place: 8 s\n}\n";
    s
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
