//! The documented JSON of `dsmc analyze` (docs/geometry.md): stable field names.

use crate::directions::AXIS_NAMES;
use crate::psi::{Analysis, Bits};
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Serialize)]
pub struct Report {
    pub format: u32,
    pub tolerance_mm: f64,
    /// The whole direction set, unit vectors; the first six are +x, -x, +y, -y, +z, -z.
    pub directions: Vec<[f64; 3]>,
    pub direction_origins: Vec<crate::directions::Origin>,
    pub parts: Vec<PartReport>,
    /// Ordered pairs in which `fixed` blocks `moving` in at least one direction; every
    /// ordered pair not listed is free in every direction.
    pub pairs: Vec<PairReport>,
    /// The liaison graph: parts in contact (or interpenetrating), by name.
    pub liaisons: Vec<[String; 2]>,
    pub interferences: Vec<InterferenceReport>,
}

#[derive(Serialize)]
pub struct PartReport {
    pub name: String,
    /// Directions along which the part leaves the assembly as it stands (all others present).
    pub free: Vec<[f64; 3]>,
    pub free_axes: Vec<&'static str>,
    /// The pull direction: the free direction with most clearance.
    pub pull: Option<[f64; 3]>,
    /// For each axis direction, the parts in the way.
    pub blocked_by: BTreeMap<&'static str, Vec<String>>,
}

#[derive(Serialize)]
pub struct PairReport {
    pub moving: String,
    pub fixed: String,
    pub free: Vec<[f64; 3]>,
    pub free_axes: Vec<&'static str>,
}

#[derive(Serialize)]
pub struct InterferenceReport {
    pub a: String,
    pub b: String,
    pub depth_mm: f64,
}

fn round(v: [f64; 3]) -> [f64; 3] {
    v.map(|c| {
        let r = (c * 1e6).round() / 1e6;
        if r == 0.0 { 0.0 } else { r }
    })
}

fn vectors(a: &Analysis, bits: &Bits) -> Vec<[f64; 3]> {
    bits.ones()
        .map(|k| round(a.directions.vectors[k]))
        .collect()
}

fn axes(bits: &Bits) -> Vec<&'static str> {
    (0..6)
        .filter(|&k| bits.get(k))
        .map(|k| AXIS_NAMES[k])
        .collect()
}

pub fn report(a: &Analysis) -> Report {
    let n = a.len();
    let all = vec![true; n];
    let parts = (0..n)
        .map(|i| {
            let free = a.removable(i, &all);
            let blocked_by = (0..6)
                .map(|k| {
                    (
                        AXIS_NAMES[k],
                        a.blockers(i, k)
                            .into_iter()
                            .map(|j| a.names[j].clone())
                            .collect(),
                    )
                })
                .collect();
            PartReport {
                name: a.names[i].clone(),
                free: vectors(a, &free),
                free_axes: axes(&free),
                pull: a.best_pull(i, &all).map(|k| round(a.directions.vectors[k])),
                blocked_by,
            }
        })
        .collect();
    let full = Bits::new(a.directions.len(), true);
    let pairs = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .filter(|&(i, j)| i != j && *a.pair(i, j) != full)
        .map(|(i, j)| PairReport {
            moving: a.names[i].clone(),
            fixed: a.names[j].clone(),
            free: vectors(a, a.pair(i, j)),
            free_axes: axes(a.pair(i, j)),
        })
        .collect();
    Report {
        format: 1,
        tolerance_mm: a.tolerance_mm,
        directions: a.directions.vectors.iter().map(|v| round(*v)).collect(),
        direction_origins: a.directions.origins.clone(),
        parts,
        pairs,
        liaisons: a
            .contacts
            .iter()
            .map(|&(i, j)| [a.names[i].clone(), a.names[j].clone()])
            .collect(),
        interferences: a
            .interferences
            .iter()
            .map(|x| InterferenceReport {
                a: a.names[x.a].clone(),
                b: a.names[x.b].clone(),
                depth_mm: (x.depth_mm * 1e6).round() / 1e6,
            })
            .collect(),
    }
}
