//! Any bytes as an STL or OBJ mesh, and what psi's preparation does with what reads: a
//! polygon past its corner cap, non-finite or out-of-range coordinates and empty meshes are
//! errors; orientation and erosion of whatever reads never panic.
#![no_main]

use dsm_geometry::mesh::Mesh;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let stl = Mesh::from_stl(data);
    let obj = std::str::from_utf8(data)
        .ok()
        .map(|t| Mesh::from_obj(t, None));
    for mesh in [stl.ok(), obj.and_then(Result::ok)].into_iter().flatten() {
        if mesh.triangles.len() > 2_000 {
            continue;
        }
        let oriented = mesh.weld(1e-9).oriented();
        let _ = oriented.eroded(0.05);
    }
});
