//! Vertices of a binary STL file (for convex-hull collisions of mesh URDFs).

use nalgebra::Vector3;
use std::path::Path;

/// Reads every triangle vertex of a binary STL file, in metres as stored.
pub fn read_vertices(path: &Path) -> Result<Vec<Vector3<f64>>, String> {
    let data = std::fs::read(path).map_err(|e| e.to_string())?;
    if data.len() < 84 {
        return Err("shorter than an STL header".into());
    }
    let count = u32::from_le_bytes([data[80], data[81], data[82], data[83]]) as usize;
    if data.len() != 84 + 50 * count {
        return Err(format!(
            "not a binary STL ({} bytes for {count} triangles; ASCII STL is not supported)",
            data.len()
        ));
    }
    let f = |o: usize| f32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]) as f64;
    let mut out = Vec::with_capacity(3 * count);
    for t in 0..count {
        let base = 84 + 50 * t + 12;
        for v in 0..3 {
            let o = base + 12 * v;
            out.push(Vector3::new(f(o), f(o + 4), f(o + 8)));
        }
    }
    Ok(out)
}
