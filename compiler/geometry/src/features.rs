//! Cylindrical features of a mesh, whose axes join the direction set: a shaft in a bearing
//! or a bolt in a hole is free along that axis only, a set of measure zero.

use crate::mesh::{Mesh, V3};
use nalgebra::Matrix3;
use std::collections::BTreeMap;

/// Faces closer than this in angle belong to one smooth region.
const SMOOTH_DEG: f64 = 30.0;

/// Axes of the smoothly curved regions whose normals all lie in one plane (cylinders,
/// cones excluded): the eigenvector of least spread of the region's normals.
pub fn cylinder_axes(mesh: &Mesh) -> Vec<V3> {
    let normals: Vec<V3> = mesh.triangles.iter().map(|t| mesh.normal(*t)).collect();
    let mut edges: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
    for (f, t) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let cos_smooth = SMOOTH_DEG.to_radians().cos();
    let mut region = vec![usize::MAX; normals.len()];
    let mut axes: Vec<V3> = vec![];
    for seed in 0..normals.len() {
        if region[seed] != usize::MAX || normals[seed] == V3::zeros() {
            continue;
        }
        let mut members = vec![seed];
        region[seed] = seed;
        let mut k = 0;
        while k < members.len() {
            let f = members[k];
            k += 1;
            let t = mesh.triangles[f];
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                for &g in &edges[&(a.min(b), a.max(b))] {
                    if region[g] == usize::MAX
                        && normals[g] != V3::zeros()
                        && normals[f].dot(&normals[g]) > cos_smooth
                    {
                        region[g] = seed;
                        members.push(g);
                    }
                }
            }
        }
        if let Some(axis) = axis_of(members.iter().map(|&f| normals[f])) {
            if !axes.iter().any(|a| a.dot(&axis).abs() > 1.0 - 1e-6) {
                axes.push(axis);
            }
        }
    }
    axes
}

fn axis_of(normals: impl Iterator<Item = V3>) -> Option<V3> {
    let mut a = Matrix3::zeros();
    let mut count = 0usize;
    for n in normals {
        a += n * n.transpose();
        count += 1;
    }
    if count < 6 {
        return None;
    }
    let eig = a.symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&x, &y| eig.eigenvalues[x].total_cmp(&eig.eigenvalues[y]));
    let (least, mid) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    // Normals in one plane (least ~ 0) that really turn (mid well above 0): a cylinder.
    if least < 1e-4 * count as f64 && mid > 0.05 * count as f64 {
        let v = eig.eigenvectors.column(order[0]).into_owned();
        Some(canonical(v))
    } else {
        None
    }
}

/// The sign convention for an axis: first non-zero coordinate positive.
fn canonical(v: V3) -> V3 {
    let s = v.iter().find(|c| c.abs() > 1e-9).copied().unwrap_or(1.0);
    if s < 0.0 { -v } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsm_frontend::model::{Geometry, Placement};

    #[test]
    fn a_tilted_cylinder_yields_its_axis() {
        let m = Mesh::primitive(
            &Geometry::Cylinder {
                radius_mm: 5.0,
                length_mm: 20.0,
            },
            0.01,
        )
        .expect("cylinder")
        .placed(&Placement {
            translation_mm: [1.0, 2.0, 3.0],
            rotation_deg: [30.0, 0.0, 20.0],
        });
        let axes = cylinder_axes(&m);
        let expected = crate::mesh::rotation(&Placement {
            translation_mm: [0.0; 3],
            rotation_deg: [30.0, 0.0, 20.0],
        }) * V3::z();
        assert_eq!(axes.len(), 1, "{axes:?}");
        assert!(axes[0].dot(&expected).abs() > 1.0 - 1e-9);
    }

    #[test]
    fn a_box_has_no_cylinder() {
        let m = Mesh::primitive(
            &Geometry::Box {
                size_mm: [1.0, 2.0, 3.0],
            },
            0.01,
        )
        .expect("box");
        assert!(cylinder_axes(&m).is_empty());
    }
}
