//! Triangle meshes in millimetres, as BOP ships them: PLY (ascii or binary
//! little endian) and OBJ with an MTL diffuse texture.

mod obj;
mod ply;

use std::path::{Path, PathBuf};

use super::error::{DataError, Result};

pub use ply::{parse_ply, write_ply};

/// A triangle mesh; per-vertex attributes are either absent or one per vertex.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions in millimetres.
    pub positions: Vec<[f32; 3]>,
    /// Unit vertex normals, if the file has them (see [`Mesh::compute_normals`]).
    pub normals: Option<Vec<[f32; 3]>>,
    /// Vertex colours; alpha, when the file has it, is dropped.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Texture coordinates, origin at the bottom left of the texture as in PLY and OBJ.
    pub uvs: Option<Vec<[f32; 2]>>,
    /// Triangles as indices into the vertex arrays (polygons are fan-triangulated).
    pub faces: Vec<[u32; 3]>,
    /// The texture image, resolved relative to the mesh file.
    pub texture: Option<PathBuf>,
}

impl Mesh {
    /// Loads a `.ply` or `.obj` file (chosen by extension).
    pub fn load(path: &Path) -> Result<Mesh> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        match ext.to_ascii_lowercase().as_str() {
            "ply" => ply::parse_ply(&super::files::read_bytes(path)?, path),
            "obj" => {
                let mesh = obj::load_obj(path)?;
                mesh.validate(path)?;
                Ok(mesh)
            }
            _ => Err(DataError::invalid(
                path,
                "unknown mesh format (want .ply or .obj)",
            )),
        }
    }

    /// Checks that the mesh is non-empty, attribute arrays match the vertex
    /// count and every face index is in range; `path` names the source in errors.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let n = self.positions.len();
        if n == 0 {
            return Err(DataError::invalid(path, "empty mesh: no vertices"));
        }
        let lengths = [
            ("normals", self.normals.as_ref().map(Vec::len)),
            ("colors", self.colors.as_ref().map(Vec::len)),
            ("uvs", self.uvs.as_ref().map(Vec::len)),
        ];
        for (name, len) in lengths {
            if let Some(len) = len.filter(|&len| len != n) {
                let problem = format!("{len} {name} for {n} vertices");
                return Err(DataError::invalid(path, problem));
            }
        }
        let bad = self.faces.iter().enumerate().find_map(|(f, face)| {
            let v = face.iter().find(|&&v| v as usize >= n)?;
            Some((f, *v))
        });
        if let Some((f, v)) = bad {
            let problem = format!("face {f} uses vertex {v} but there are only {n} vertices");
            return Err(DataError::invalid(path, problem));
        }
        Ok(())
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.positions {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        (lo, hi)
    }

    /// Largest distance between two vertices, BOP's model diameter.
    /// Exact and quadratic in the vertex count (about a second at 30k vertices).
    pub fn diameter(&self) -> f64 {
        let points: Vec<[f64; 3]> = self.points_f64();
        let mut best = 0.0f64;
        for (i, a) in points.iter().enumerate() {
            for b in &points[i + 1..] {
                let d = (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2);
                best = best.max(d);
            }
        }
        best.sqrt()
    }

    /// Vertex positions in f64, the input landmark sampling and metrics want.
    pub fn points_f64(&self) -> Vec<[f64; 3]> {
        self.positions.iter().map(|p| p.map(f64::from)).collect()
    }

    /// Sets area-weighted vertex normals from the faces (replacing any).
    pub fn compute_normals(&mut self) {
        let mut sums = vec![[0.0f32; 3]; self.positions.len()];
        for face in &self.faces {
            let [a, b, c] = face.map(|v| self.positions[v as usize]);
            let n = cross(sub(b, a), sub(c, a));
            for &v in face {
                let s = &mut sums[v as usize];
                for k in 0..3 {
                    s[k] += n[k];
                }
            }
        }
        let normals = sums
            .into_iter()
            .map(|n| {
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if len > 0.0 {
                    n.map(|x| x / len)
                } else {
                    [0.0, 0.0, 1.0]
                }
            })
            .collect();
        self.normals = Some(normals);
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
