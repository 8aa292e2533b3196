//! Vertices of a binary STL file (for convex-hull collisions of mesh URDFs).

use nalgebra::Vector3;
use std::path::Path;

/// The largest mesh file read (the G1's biggest is under 2 MB).
pub const MAX_STL_BYTES: u64 = 64 << 20;

/// Reads every triangle vertex of a binary STL file, in metres as stored.
/// Only a regular file of at most [`MAX_STL_BYTES`] is read (a mesh path
/// naming `/dev/zero` read for ever).
pub fn read_vertices(path: &Path) -> Result<Vec<Vector3<f64>>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    if meta.len() > MAX_STL_BYTES {
        return Err(format!(
            "{} bytes, more than the {MAX_STL_BYTES} a mesh may have",
            meta.len()
        ));
    }
    let data = std::fs::read(path).map_err(|e| e.to_string())?;
    if data.len() < 84 {
        return Err("shorter than an STL header".into());
    }
    let count = u32::from_le_bytes([data[80], data[81], data[82], data[83]]) as usize;
    if Some(data.len()) != count.checked_mul(50).and_then(|n| n.checked_add(84)) {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 23: a URDF mesh at `/dev/zero` read for ever.
    #[test]
    fn issue_23_a_mesh_that_is_a_device_is_refused() {
        let err = read_vertices(Path::new("/dev/zero")).unwrap_err();
        assert!(err.contains("not a regular file"), "{err}");
    }
}
