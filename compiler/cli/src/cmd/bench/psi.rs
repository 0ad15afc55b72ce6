//! `dsmc bench psi`: raw parry query rates, then psi's wall time per product and on
//! synthetic grids, as multiples of the raw shape-cast rate measured in the same run.

use dsm_geometry::assemble;
use dsm_geometry::psi::{self, Options, Solid};
use dsm_geometry::synthetic::fastener_grid;
use parry3d::math::{Isometry, Point, Vector};
use parry3d::query::{Ray, RayCast, ShapeCastOptions};
use parry3d::shape::TriMesh;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn trimesh(s: &Solid, erode: f64) -> Option<TriMesh> {
    let m = if erode > 0.0 {
        s.mesh.eroded(erode)
    } else {
        s.mesh.clone()
    };
    let v = m
        .vertices
        .iter()
        .map(|v| Point::new(v.x as f32, v.y as f32, v.z as f32))
        .collect();
    TriMesh::new(v, m.triangles.clone()).ok()
}

/// Runs `f` repeatedly for about `budget`, returning calls per second.
fn rate(budget: Duration, mut f: impl FnMut(usize)) -> f64 {
    let start = Instant::now();
    let mut n = 0;
    while start.elapsed() < budget {
        for _ in 0..64 {
            f(n);
            n += 1;
        }
    }
    n as f64 / start.elapsed().as_secs_f64()
}

/// The fastest of `runs` analyses, in seconds.
fn time_analysis(solids: &[Solid], opts: Options, runs: usize) -> f64 {
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            let _ = psi::analyze(solids, opts, &|| {});
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn load(spec: &std::path::Path, tolerance_mm: f64) -> Result<(String, Vec<Solid>), String> {
    let checked = dsm_frontend::check(spec, crate::world());
    let model = checked
        .model
        .ok_or_else(|| format!("{} does not check; run `dsmc check` on it", spec.display()))?;
    let (solids, problems) = assemble::solids(&model, crate::world(), tolerance_mm);
    if problems
        .iter()
        .any(dsm_frontend::error::CheckError::is_error)
    {
        return Err(format!("{}: its meshes do not load", spec.display()));
    }
    let name = model
        .product
        .map_or_else(|| spec.display().to_string(), |p| p.name);
    Ok((name, solids))
}

pub fn psi(specs: &[PathBuf], opts: Options) -> ExitCode {
    let (directions, tolerance) = (opts.sampled, opts.tolerance_mm);
    let products: Vec<(String, Vec<Solid>)> =
        match specs.iter().map(|s| load(s, tolerance)).collect() {
            Ok(p) => p,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
        };
    let threads = rayon::current_num_threads();
    println!(
        "## psi benchmark ({threads} threads, {directions} sampled directions, tolerance {tolerance} mm)\n"
    );

    // Raw parry queries on the first product's two largest parts (or a synthetic cell).
    let sample = products
        .first()
        .map(|p| p.1.as_slice())
        .map(<[Solid]>::to_vec)
        .unwrap_or_else(|| fastener_grid(4));
    let mut by_size: Vec<&Solid> = sample.iter().collect();
    by_size.sort_by_key(|s| std::cmp::Reverse(s.mesh.triangles.len()));
    let (big, small) = (by_size[0], by_size[by_size.len() - 1]);
    let (Some(fixed), Some(moving)) = (trimesh(big, 0.0), trimesh(small, tolerance)) else {
        eprintln!("error: the sample meshes cannot be indexed");
        return ExitCode::from(1);
    };
    let dirs = dsm_geometry::directions::fibonacci(4096);
    let (lo, hi) = big.mesh.aabb();
    let centre = (lo + hi) / 2.0;
    let far = (hi - lo).norm() as f32;
    let id = Isometry::identity();
    let rays = rate(Duration::from_millis(700), |n| {
        let d = dirs[n % dirs.len()];
        let origin = Point::new(centre.x as f32, centre.y as f32, centre.z as f32)
            - Vector::new(d.x as f32, d.y as f32, d.z as f32) * far;
        let _ = fixed.cast_ray(
            &id,
            &Ray::new(origin, Vector::new(d.x as f32, d.y as f32, d.z as f32)),
            2.0 * far,
            true,
        );
    });
    let cast_opts = ShapeCastOptions {
        max_time_of_impact: 2.0 * far,
        target_distance: 0.0,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    };
    let casts = rate(Duration::from_millis(700), |n| {
        let d = dirs[n % dirs.len()];
        let _ = parry3d::query::cast_shapes(
            &id,
            &Vector::new(d.x as f32, d.y as f32, d.z as f32),
            &moving,
            &id,
            &Vector::zeros(),
            &fixed,
            cast_opts,
        );
    });
    println!("| raw parry query (1 thread) | per second |\n|---|---|");
    println!(
        "| ray cast against `{}` ({} triangles) | {rays:.0} |",
        big.name,
        big.mesh.triangles.len()
    );
    println!(
        "| mesh-mesh shape cast `{}` ({} tri.) against `{}` | {casts:.0} |\n",
        small.name,
        small.mesh.triangles.len(),
        big.name
    );

    println!(
        "| assembly | parts | triangles | directions | wall time (s) | pair-directions per second | x raw shape casts ({threads} threads) |\n|---|---|---|---|---|---|---|"
    );
    let row = |name: &str, solids: &[Solid], opts: Options| {
        let secs = time_analysis(solids, opts, 3);
        let n = solids.len();
        let dirs = psi::analyze(solids, opts, &|| {})
            .map(|a| a.directions.len())
            .unwrap_or(0);
        let decisions = (n * n.saturating_sub(1) * dirs) as f64;
        let tris: usize = solids.iter().map(|s| s.mesh.triangles.len()).sum();
        println!(
            "| {name} | {n} | {tris} | {dirs} | {secs:.3} | {:.0} | {:.1} |",
            decisions / secs,
            decisions / secs / casts
        );
    };
    for (name, solids) in &products {
        row(name, solids, opts);
    }
    for parts in [10, 30, 100] {
        row(
            &format!("synthetic grid, {parts} parts"),
            &fastener_grid(parts),
            opts,
        );
    }
    if let Some((name, solids)) = products.first() {
        for d in [512, 8192] {
            row(
                &format!("{name}, {d} directions"),
                solids,
                Options { sampled: d, ..opts },
            );
        }
    }
    ExitCode::SUCCESS
}
