//! OBJ (+ MTL diffuse texture) through tobj; all groups merge into one mesh.

use std::path::Path;

use super::Mesh;
use crate::data::error::{DataError, Result};

pub(super) fn load_obj(path: &Path) -> Result<Mesh> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, materials) = tobj::load_obj(path, &options)
        .map_err(|e| DataError::invalid(path, format!("bad OBJ: {e}")))?;
    // A missing or broken MTL file only costs the texture, as in other viewers.
    let texture = materials
        .ok()
        .and_then(|m| m.into_iter().find_map(|m| m.diffuse_texture))
        .zip(path.parent())
        .map(|(name, dir)| dir.join(name));
    let mut mesh = Mesh {
        texture,
        ..Mesh::default()
    };
    let all_have = |f: fn(&tobj::Mesh) -> bool| models.iter().all(|m| f(&m.mesh));
    let (normals, colors, uvs) = (
        all_have(|m| !m.normals.is_empty()),
        all_have(|m| !m.vertex_color.is_empty()),
        all_have(|m| !m.texcoords.is_empty()),
    );
    let (mut ns, mut cs, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    for model in &models {
        let m = &model.mesh;
        let base = mesh.positions.len() as u32;
        mesh.positions
            .extend(m.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
        ns.extend(m.normals.chunks_exact(3).map(|n| [n[0], n[1], n[2]]));
        cs.extend(
            m.vertex_color
                .chunks_exact(3)
                .map(|c| [c[0], c[1], c[2]].map(unit_to_u8)),
        );
        ts.extend(m.texcoords.chunks_exact(2).map(|t| [t[0], t[1]]));
        mesh.faces.extend(
            m.indices
                .chunks_exact(3)
                .map(|f| [base + f[0], base + f[1], base + f[2]]),
        );
    }
    mesh.normals = normals.then_some(ns);
    mesh.colors = colors.then_some(cs);
    mesh.uvs = uvs.then_some(ts);
    Ok(mesh)
}

fn unit_to_u8(x: f32) -> u8 {
    (x * 255.0).round().clamp(0.0, 255.0) as u8
}
