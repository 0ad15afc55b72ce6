//! Triangle meshes in the product frame (mm): loading STL and OBJ, tessellating primitives,
//! welding, placing, and checking that a mesh is fit for psi.

use dsm_frontend::model::{Geometry, Placement};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::BTreeMap;
use std::fmt;

pub type V3 = Vector3<f64>;

/// An indexed triangle mesh with welded vertices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<V3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Why a mesh could not be read.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshError {
    Stl(String),
    Obj(String),
    NoSuchObject {
        object: String,
        available: Vec<String>,
    },
    Empty,
    /// A coordinate that is not a number, or too large for the geometry kernel.
    OutOfRange,
    /// An OBJ face with more corners than [`MAX_POLYGON_VERTICES`], at a 1-based line.
    PolygonTooLarge {
        line: usize,
        vertices: usize,
    },
}

/// The most corners an OBJ face may have. CAD exports write triangles and quads, and
/// n-gons of a few hundred at most; the triangulation's memory grows with the corners.
pub const MAX_POLYGON_VERTICES: usize = 4096;

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::Stl(e) => write!(f, "not a readable STL file ({e})"),
            MeshError::Obj(e) => write!(f, "not a readable OBJ file ({e})"),
            MeshError::NoSuchObject { object, available } => write!(
                f,
                "the OBJ file has no object `{object}` (it has: {})",
                available.join(", ")
            ),
            MeshError::Empty => write!(f, "the mesh has no triangles"),
            MeshError::OutOfRange => write!(
                f,
                "a coordinate is not a finite number or exceeds {MAX_COORD_MM} mm"
            ),
            MeshError::PolygonTooLarge { line, vertices } => write!(
                f,
                "line {line}: a face of {vertices} corners, more than {MAX_POLYGON_VERTICES}; triangulate it on export"
            ),
        }
    }
}

/// Topological defects that make psi unreliable; reported as warnings.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Topology {
    /// Edges used by one triangle only: the mesh is not closed (containment is unknown).
    pub open_edges: usize,
    /// Edges used by more than two triangles.
    pub non_manifold_edges: usize,
    pub degenerate_triangles: usize,
    /// Edges whose two triangles run them the same way: the winding flips there.
    pub misoriented_edges: usize,
}

impl Topology {
    /// Closed, manifold and consistently wound: a solid whose inside is known.
    pub fn is_closed(&self) -> bool {
        self.open_edges == 0 && self.non_manifold_edges == 0 && self.misoriented_edges == 0
    }
}

/// Coordinates beyond this (100 km) are an input error: the kernel works in f32.
pub const MAX_COORD_MM: f64 = 1e8;

impl Mesh {
    /// Reads an ASCII or binary STL file.
    pub fn from_stl(bytes: &[u8]) -> Result<Mesh, MeshError> {
        let mut cursor = std::io::Cursor::new(bytes);
        let m = stl_io::read_stl(&mut cursor).map_err(|e| MeshError::Stl(e.to_string()))?;
        let vertices = m
            .vertices
            .iter()
            .map(|v| V3::new(v[0] as f64, v[1] as f64, v[2] as f64))
            .collect();
        let triangles = m
            .faces
            .iter()
            .map(|f| {
                [
                    f.vertices[0] as u32,
                    f.vertices[1] as u32,
                    f.vertices[2] as u32,
                ]
            })
            .collect();
        Mesh {
            vertices,
            triangles,
        }
        .checked()
    }

    /// The object names of an OBJ file, in file order, each once.
    pub fn obj_objects(text: &str) -> Result<Vec<String>, MeshError> {
        let mut names: Vec<String> = vec![];
        for m in load_obj(text)? {
            if !names.contains(&m.name) {
                names.push(m.name);
            }
        }
        Ok(names)
    }

    /// Reads an OBJ file: one object (`o` or `g`) by name, or all of it.
    pub fn from_obj(text: &str, object: Option<&str>) -> Result<Mesh, MeshError> {
        let models = load_obj(text)?;
        let mut mesh = Mesh::default();
        let mut found = false;
        for m in &models {
            if object.is_some_and(|o| o != m.name) {
                continue;
            }
            found = true;
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend(
                m.mesh
                    .positions
                    .chunks_exact(3)
                    // f64 positions (tobj's `use_f64`): a file's decimals are kept, so a
                    // part exported a metre off the origin or turned keeps its shape.
                    .map(|p| V3::new(p[0], p[1], p[2])),
            );
            mesh.triangles.extend(
                m.mesh
                    .indices
                    .chunks_exact(3)
                    .map(|t| [base + t[0], base + t[1], base + t[2]]),
            );
        }
        if let (Some(o), false) = (object, found) {
            return Err(MeshError::NoSuchObject {
                object: o.to_string(),
                available: Mesh::obj_objects(text)?,
            });
        }
        mesh.checked()
    }

    fn checked(self) -> Result<Mesh, MeshError> {
        let n = self.vertices.len() as u32;
        if self.triangles.is_empty() || self.triangles.iter().flatten().any(|&i| i >= n) {
            return Err(MeshError::Empty);
        }
        self.in_range()?;
        Ok(self)
    }

    /// Every coordinate finite and within [`MAX_COORD_MM`].
    pub fn in_range(&self) -> Result<(), MeshError> {
        let ok = self
            .vertices
            .iter()
            .flat_map(|v| v.iter())
            .all(|c| c.is_finite() && c.abs() <= MAX_COORD_MM);
        if ok {
            Ok(())
        } else {
            Err(MeshError::OutOfRange)
        }
    }

    /// A primitive solid, centred on the origin with its axis along +z. `chord_mm` bounds
    /// the distance between a circle and its polygon.
    pub fn primitive(g: &Geometry, chord_mm: f64) -> Option<Mesh> {
        Some(match *g {
            Geometry::Box { size_mm } => boxed(V3::from(size_mm) / 2.0),
            Geometry::Cylinder {
                radius_mm,
                length_mm,
            } => {
                let n = segments(radius_mm, chord_mm);
                extrude_annulus(None, radius_mm, length_mm, n)
            }
            Geometry::Tube {
                outer_radius_mm,
                inner_radius_mm,
                length_mm,
            } => {
                let n = segments(outer_radius_mm, chord_mm);
                extrude_annulus(Some(inner_radius_mm), outer_radius_mm, length_mm, n)
            }
            Geometry::Mesh { .. } | Geometry::Step { .. } => return None,
        })
    }

    /// Merges vertices closer than `eps` (STL stores every triangle's corners apart) and
    /// drops triangles that collapse.
    pub fn weld(&self, eps: f64) -> Mesh {
        let key = |v: &V3| {
            (
                (v.x / eps).round() as i64,
                (v.y / eps).round() as i64,
                (v.z / eps).round() as i64,
            )
        };
        let mut index: BTreeMap<(i64, i64, i64), u32> = BTreeMap::new();
        let mut vertices = vec![];
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|v| {
                *index.entry(key(v)).or_insert_with(|| {
                    vertices.push(*v);
                    vertices.len() as u32 - 1
                })
            })
            .collect();
        let triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .map(|t| t.map(|i| remap[i as usize]))
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            // Slivers (a corner within `eps` of the line through the other two, as files
            // store at T-junctions) add no surface, only spurious ray and contact hits. The
            // test is on the height, a length, not on the area: a sliver written rotated
            // (coordinates rounded off the axes) has a height of the rounding, and an area
            // test of eps^2 would keep it there but drop it when stored axis-aligned.
            .filter(|t| {
                let [a, b, c] = t.map(|i| vertices[i as usize]);
                let longest = (b - a).norm().max((c - b).norm()).max((a - c).norm());
                (b - a).cross(&(c - a)).norm() > eps * longest
            })
            .collect();
        Mesh {
            vertices,
            triangles,
        }
        .compacted()
    }

    /// Drops vertices no triangle uses (they would widen bounds and cast stray rays).
    fn compacted(self) -> Mesh {
        let mut new_index = vec![u32::MAX; self.vertices.len()];
        let mut vertices = vec![];
        for &i in self.triangles.iter().flatten() {
            if new_index[i as usize] == u32::MAX {
                new_index[i as usize] = vertices.len() as u32;
                vertices.push(self.vertices[i as usize]);
            }
        }
        let triangles = self
            .triangles
            .iter()
            .map(|t| t.map(|i| new_index[i as usize]))
            .collect();
        Mesh {
            vertices,
            triangles,
        }
    }

    /// Several meshes as one part (touching components stay separate shells).
    pub fn concat(parts: impl IntoIterator<Item = Mesh>) -> Mesh {
        let mut out = Mesh::default();
        for m in parts {
            let base = out.vertices.len() as u32;
            out.vertices.extend(m.vertices);
            out.triangles
                .extend(m.triangles.iter().map(|t| t.map(|i| i + base)));
        }
        out
    }

    /// An axis-aligned box between two corners.
    pub fn cuboid(lo: [f64; 3], hi: [f64; 3]) -> Mesh {
        let (lo, hi) = (V3::from(lo), V3::from(hi));
        let mut m = boxed((hi - lo) / 2.0);
        let c = (lo + hi) / 2.0;
        m.vertices.iter_mut().for_each(|v| *v += c);
        m
    }

    pub fn scaled(mut self, factor: f64) -> Mesh {
        self.vertices.iter_mut().for_each(|v| *v *= factor);
        self
    }

    /// Moves the mesh from its own frame into the product frame.
    pub fn placed(mut self, p: &Placement) -> Mesh {
        let r = rotation(p);
        let t = V3::from(p.translation_mm);
        self.vertices.iter_mut().for_each(|v| *v = r * *v + t);
        self
    }

    /// The rigid motion `x -> r x + t` that takes this mesh onto `other` vertex for vertex,
    /// if both have the same triangles and every vertex lands within `eps` of its
    /// counterpart: one shell placed several times in an assembly. The motion is read off
    /// three well-spread vertices and checked on all of them; mirror images do not count.
    pub fn motion_onto(&self, other: &Mesh, eps: f64) -> Option<(Matrix3<f64>, V3)> {
        if self.vertices.len() != other.vertices.len() || self.triangles != other.triangles {
            return None;
        }
        let a = &self.vertices;
        let a0 = *a.first()?;
        let far = |score: &dyn Fn(&V3) -> f64| {
            (0..a.len()).fold((0, 0.0), |(best, s), k| {
                let x = score(&a[k]);
                if x > s { (k, x) } else { (best, s) }
            })
        };
        let (i1, _) = far(&|v| (v - a0).norm());
        let e = (a[i1] - a0).try_normalize(1e-12)?;
        let (i2, _) = far(&|v| (v - a0).cross(&e).norm());
        let frame = |m: &Mesh| -> Option<Matrix3<f64>> {
            let o = m.vertices[0];
            let x = (m.vertices[i1] - o).try_normalize(1e-12)?;
            let w = m.vertices[i2] - o;
            let y = (w - x * w.dot(&x)).try_normalize(1e-12)?;
            Some(Matrix3::from_columns(&[x, y, x.cross(&y)]))
        };
        let r = frame(other)? * frame(self)?.transpose();
        let t = other.vertices[0] - r * a0;
        a.iter()
            .zip(&other.vertices)
            .all(|(p, q)| (r * p + t - q).norm() <= eps)
            .then_some((r, t))
    }

    pub fn normal(&self, t: [u32; 3]) -> V3 {
        let [a, b, c] = t.map(|i| self.vertices[i as usize]);
        (b - a)
            .cross(&(c - a))
            .try_normalize(1e-300)
            .unwrap_or_else(V3::zeros)
    }

    pub fn aabb(&self) -> (V3, V3) {
        let mut lo = V3::repeat(f64::INFINITY);
        let mut hi = V3::repeat(f64::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// Edge use counts: what makes a mesh closed and manifold.
    pub fn topology(&self) -> Topology {
        // Every edge use as (undirected edge, runs a < b), sorted: an edge's uses are one run.
        let mut uses: Vec<(u64, bool)> = Vec::with_capacity(3 * self.triangles.len());
        let mut degenerate = 0;
        for t in &self.triangles {
            if self.normal(*t) == V3::zeros() {
                degenerate += 1;
            }
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                uses.push((((a.min(b) as u64) << 32) | a.max(b) as u64, a < b));
            }
        }
        uses.sort_unstable();
        let mut topology = Topology {
            open_edges: 0,
            non_manifold_edges: 0,
            degenerate_triangles: degenerate,
            misoriented_edges: 0,
        };
        for run in uses.chunk_by(|x, y| x.0 == y.0) {
            let forward = run.iter().filter(|u| u.1).count();
            match run.len() {
                1 => topology.open_edges += 1,
                2 if forward != 1 => topology.misoriented_edges += 1,
                2 => {}
                _ => topology.non_manifold_edges += 1,
            }
        }
        topology
    }

    /// Signed volume; negative when the triangles face inwards.
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Flips every triangle, for meshes stored inside out.
    pub fn flipped(mut self) -> Mesh {
        self.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        self
    }
}

pub fn rotation(p: &Placement) -> Rotation3<f64> {
    let [rx, ry, rz] = p.rotation_deg.map(f64::to_radians);
    Rotation3::from_axis_angle(&V3::z_axis(), rz)
        * Rotation3::from_axis_angle(&V3::y_axis(), ry)
        * Rotation3::from_axis_angle(&V3::x_axis(), rx)
}

fn segments(radius: f64, chord: f64) -> usize {
    let ratio = (1.0 - chord / radius).clamp(-1.0, 1.0);
    let n = (std::f64::consts::PI / ratio.acos()).ceil();
    (n as usize).clamp(16, 256).next_multiple_of(4)
}

fn boxed(h: V3) -> Mesh {
    let vertices = (0..8)
        .map(|k| {
            V3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh {
        vertices,
        triangles,
    }
}

/// A cylinder (`inner: None`) or a tube along z, centred, with outward-facing triangles.
fn extrude_annulus(inner: Option<f64>, outer: f64, length: f64, n: usize) -> Mesh {
    let (z0, z1) = (-length / 2.0, length / 2.0);
    let ring = |r: f64, z: f64| -> Vec<V3> {
        (0..n)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n as f64;
                V3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    };
    let mut vertices = [ring(outer, z0), ring(outer, z1)].concat();
    let n32 = n as u32;
    let (ob, ot) = (0, n32);
    let mut triangles = vec![];
    let next = |k: u32| (k + 1) % n32;
    for k in 0..n32 {
        triangles.push([ob + k, ob + next(k), ot + next(k)]);
        triangles.push([ob + k, ot + next(k), ot + k]);
    }
    match inner {
        None => {
            let (cb, ct) = (vertices.len() as u32, vertices.len() as u32 + 1);
            vertices.push(V3::new(0.0, 0.0, z0));
            vertices.push(V3::new(0.0, 0.0, z1));
            for k in 0..n32 {
                triangles.push([cb, ob + next(k), ob + k]);
                triangles.push([ct, ot + k, ot + next(k)]);
            }
        }
        Some(r) => {
            let (ib, it) = (vertices.len() as u32, vertices.len() as u32 + n32);
            vertices.extend(ring(r, z0));
            vertices.extend(ring(r, z1));
            for k in 0..n32 {
                triangles.push([ib + k, it + next(k), ib + next(k)]);
                triangles.push([ib + k, it + k, it + next(k)]);
                triangles.push([ob + k, ib + k, ib + next(k)]);
                triangles.push([ob + k, ib + next(k), ob + next(k)]);
                triangles.push([ot + k, ot + next(k), it + next(k)]);
                triangles.push([ot + k, it + next(k), it + k]);
            }
        }
    }
    Mesh {
        vertices,
        triangles,
    }
}

fn load_obj(text: &str) -> Result<Vec<tobj::Model>, MeshError> {
    // Sized before the loader triangulates (and copies) each face.
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() == Some("f") {
            let vertices = words.take(MAX_POLYGON_VERTICES + 1).count();
            if vertices > MAX_POLYGON_VERTICES {
                return Err(MeshError::PolygonTooLarge {
                    line: i + 1,
                    vertices: line.split_whitespace().count() - 1,
                });
            }
        }
    }
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut reader = std::io::BufReader::new(text.as_bytes());
    let (models, _) =
        tobj::load_obj_buf(&mut reader, &opts, |_| Err(tobj::LoadError::OpenFileFailed))
            .map_err(|e| MeshError::Obj(e.to_string()))?;
    Ok(models)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_obj_face_with_too_many_corners_is_refused_with_its_line() {
        let n = 1_000_000;
        let mut obj = String::from("o big\n");
        for k in 0..n {
            let a = k as f64 * std::f64::consts::TAU / n as f64;
            obj += &format!("v {} {} 0\n", a.cos(), a.sin());
        }
        obj += "f";
        for k in 1..=n {
            obj += &format!(" {k}");
        }
        obj += "\n";
        assert_eq!(
            Mesh::from_obj(&obj, None).err(),
            Some(MeshError::PolygonTooLarge {
                line: n + 2,
                vertices: n
            })
        );
    }

    #[test]
    fn primitives_are_closed_and_outward() {
        for g in [
            Geometry::Box {
                size_mm: [1.0, 2.0, 3.0],
            },
            Geometry::Cylinder {
                radius_mm: 5.0,
                length_mm: 10.0,
            },
            Geometry::Tube {
                outer_radius_mm: 5.0,
                inner_radius_mm: 4.0,
                length_mm: 10.0,
            },
        ] {
            let m = Mesh::primitive(&g, 0.01).expect("primitive");
            assert!(m.topology().is_closed(), "{g:?}: {:?}", m.topology());
            assert!(m.volume() > 0.0, "{g:?} faces inwards");
        }
        let b = Mesh::primitive(
            &Geometry::Box {
                size_mm: [1.0, 2.0, 3.0],
            },
            0.01,
        )
        .expect("box");
        assert!((b.volume() - 6.0).abs() < 1e-12);
    }

    #[test]
    fn erosion_moves_every_face_by_the_distance() {
        let b = Mesh::primitive(
            &Geometry::Box {
                size_mm: [2.0, 4.0, 6.0],
            },
            0.01,
        )
        .expect("box");
        let e = b.eroded(0.1);
        assert!(
            (e.volume() - 1.8 * 3.8 * 5.8).abs() < 1e-9,
            "{}",
            e.volume()
        );
        let t = Mesh::primitive(
            &Geometry::Tube {
                outer_radius_mm: 5.0,
                inner_radius_mm: 4.0,
                length_mm: 10.0,
            },
            0.001,
        )
        .expect("tube");
        let (lo, hi) = t.eroded(0.1).aabb();
        assert!((hi.z - 4.9).abs() < 1e-9 && (lo.z + 4.9).abs() < 1e-9);
        // The bore grows: the inner wall moves away from the axis.
        let inner_min = t
            .eroded(0.1)
            .vertices
            .iter()
            .map(|v| (v.x * v.x + v.y * v.y).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!(inner_min > 4.0, "{inner_min}");
    }

    #[test]
    fn welding_joins_stl_corners() {
        let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let m = Mesh::from_stl(stl.as_bytes()).expect("stl").weld(1e-6);
        assert_eq!((m.vertices.len(), m.triangles.len()), (4, 2));
        assert_eq!(m.topology().open_edges, 4);
    }

    #[test]
    fn obj_objects_by_name() {
        let obj =
            "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no b\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 4 5 6\n";
        assert_eq!(Mesh::obj_objects(obj).expect("obj"), ["a", "b"]);
        let b = Mesh::from_obj(obj, Some("b")).expect("b");
        assert_eq!(b.vertices.iter().map(|v| v.z).sum::<f64>(), 3.0);
        assert!(matches!(
            Mesh::from_obj(obj, Some("c")),
            Err(MeshError::NoSuchObject { .. })
        ));
    }
}

#[cfg(test)]
mod defects {
    use super::*;

    #[test]
    fn welding_drops_vertices_no_triangle_uses() {
        let mut m = Mesh::cuboid([0.0; 3], [1.0; 3]);
        // A degenerate facet far away collapses when welded and must leave no vertex behind.
        let base = m.vertices.len() as u32;
        m.vertices.extend([
            V3::new(50.0, 50.0, 5.0),
            V3::new(50.0, 50.0, 5.0),
            V3::new(50.0, 50.0, 5.0),
        ]);
        m.triangles.push([base, base + 1, base + 2]);
        let w = m.weld(1e-9);
        assert_eq!(w.vertices.len(), 8);
        assert!((w.aabb().1 - V3::new(1.0, 1.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn a_flipped_face_makes_a_mesh_not_closed() {
        let mut m = Mesh::cuboid([0.0; 3], [1.0; 3]);
        m.triangles[0].swap(1, 2);
        let t = m.topology();
        assert!(t.misoriented_edges > 0 && !t.is_closed(), "{t:?}");
    }

    #[test]
    fn non_finite_coordinates_are_refused() {
        let stl = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1e39 0\nendloop\nendfacet\nendsolid t\n";
        assert!(matches!(
            Mesh::from_stl(stl.as_bytes()),
            Err(MeshError::OutOfRange) | Err(MeshError::Stl(_))
        ));
    }
}
