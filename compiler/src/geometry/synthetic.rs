//! Synthetic assemblies of any size, for benchmarks and scaling tests: a base plate with a
//! grid of cells, each a sleeve standing on the plate, a pin through it and a cap on top.

use super::mesh::{Mesh, V3};
use super::psi::Solid;
use crate::model::{Geometry, Placement};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_comes_apart_cap_pin_sleeve() {
        let solids = fastener_grid(4);
        assert_eq!(solids.len(), 4);
        let a = crate::geometry::psi::analyze(
            &solids,
            crate::geometry::psi::Options {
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
