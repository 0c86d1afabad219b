//! Built-in objects, made procedurally (no downloads): each 100-250 mm,
//! coloured per vertex so that every region is identifiable, centred on its
//! bounding box. `elbow` and `mug` are asymmetric; `vase` is symmetric about z.

use std::f32::consts::TAU;

use super::bop::{ContinuousSymmetry, ModelInfo};
use super::mesh::Mesh;

/// The names [`builtin`] knows.
pub const BUILTIN_NAMES: [&str; 3] = ["elbow", "mug", "vase"];

/// A built-in object: its mesh (with normals and colours) and models_info entry.
#[derive(Debug, Clone)]
pub struct BuiltinObject {
    /// One of [`BUILTIN_NAMES`].
    pub name: &'static str,
    /// The mesh, mm.
    pub mesh: Mesh,
    /// Diameter, bounds and symmetries.
    pub info: ModelInfo,
}

/// A built-in object by name.
pub fn builtin(name: &str) -> Option<BuiltinObject> {
    let (name, mut mesh, symmetric) = match name {
        "elbow" => ("elbow", elbow(), false),
        "mug" => ("mug", mug(), false),
        "vase" => ("vase", vase(), true),
        _ => return None,
    };
    centre(&mut mesh);
    mesh.compute_normals();
    let mut info = ModelInfo::from_mesh(&mesh);
    if symmetric {
        info.symmetries_continuous = vec![ContinuousSymmetry {
            axis: [0.0, 0.0, 1.0],
            offset: [0.0, 0.0, 0.0],
        }];
    }
    Some(BuiltinObject { name, mesh, info })
}

/// All built-in objects, in [`BUILTIN_NAMES`] order.
pub fn builtins() -> Vec<BuiltinObject> {
    BUILTIN_NAMES.iter().filter_map(|n| builtin(n)).collect()
}

/// An L-shaped bar: a 140 mm beam with a 70 mm post on one end, coloured by
/// position so that every corner differs.
fn elbow() -> Mesh {
    let mut mesh = Mesh::default();
    add_box(&mut mesh, [-70.0, -20.0, -20.0], [70.0, 20.0, 20.0]);
    add_box(&mut mesh, [30.0, -20.0, 20.0], [70.0, 20.0, 90.0]);
    let (lo, hi) = mesh.bounds();
    let colors = mesh
        .positions
        .iter()
        .map(|p| std::array::from_fn(|a| (40.0 + 215.0 * (p[a] - lo[a]) / (hi[a] - lo[a])) as u8))
        .collect();
    mesh.colors = Some(colors);
    mesh
}

/// A closed cylindrical mug with a handle; the hue goes round the body, so
/// the colours break the symmetry the handle already breaks.
fn mug() -> Mesh {
    let (radius, height) = (40.0, 100.0);
    let mut mesh = Mesh::default();
    lathe(
        &mut mesh,
        &[[0.0, 0.0], [radius, 0.0], [radius, height], [0.0, height]],
    );
    // The handle: half a torus on the +x side, in the x-z plane.
    let (major, tube) = (28.0, 7.0);
    let centre = [radius, 0.0, height / 2.0];
    patch(&mut mesh, 24, 16, |u, v| {
        let (psi, phi) = (u * TAU, (v - 0.5) * TAU / 2.0);
        let ring = major + tube * psi.cos();
        [
            centre[0] + ring * phi.cos(),
            centre[1] + tube * psi.sin(),
            centre[2] + ring * phi.sin(),
        ]
    });
    let colors = mesh
        .positions
        .iter()
        .map(|p| {
            hsv(
                p[1].atan2(p[0]) / TAU + 0.5,
                0.8,
                0.35 + 0.65 * p[2] / height,
            )
        })
        .collect();
    mesh.colors = Some(colors);
    mesh
}

/// A vase turned about z, banded in colour by height only, so that it looks
/// the same from every angle about its axis.
fn vase() -> Mesh {
    let height = 170.0f32;
    let mut profile = vec![[0.0, 0.0]];
    profile.extend((0..=16).map(|i| {
        let z = height * i as f32 / 16.0;
        [40.0 + 14.0 * (z / height * 5.0).sin(), z]
    }));
    profile.push([0.0, height]);
    let mut mesh = Mesh::default();
    lathe(&mut mesh, &profile);
    let bands = [[200, 40, 40], [240, 200, 40], [40, 90, 200], [60, 170, 80]];
    let colors = mesh
        .positions
        .iter()
        .map(|p| bands[((p[2] / height * 8.0) as usize).min(7) % bands.len()])
        .collect();
    mesh.colors = Some(colors);
    mesh
}

/// Adds a grid of `nu` x `nv` quads over `f(u, v)`, u, v in [0, 1]; outward
/// is the direction of df/du x df/dv.
fn patch(mesh: &mut Mesh, nu: u32, nv: u32, f: impl Fn(f32, f32) -> [f32; 3]) {
    let base = mesh.positions.len() as u32;
    for j in 0..=nv {
        for i in 0..=nu {
            mesh.positions
                .push(f(i as f32 / nu as f32, j as f32 / nv as f32));
        }
    }
    let at = |i: u32, j: u32| base + j * (nu + 1) + i;
    for j in 0..nv {
        for i in 0..nu {
            mesh.faces.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            mesh.faces.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
}

/// A surface of revolution about z through the `[radius, z]` profile, going
/// from the bottom of the axis outwards and up; each profile segment is its own
/// patch so that corners stay sharp.
fn lathe(mesh: &mut Mesh, profile: &[[f32; 2]]) {
    for seg in profile.windows(2) {
        let ([r0, z0], [r1, z1]) = (seg[0], seg[1]);
        let rows = ((r1 - r0).hypot(z1 - z0) / 8.0).ceil().max(1.0) as u32;
        patch(mesh, 64, rows, |u, v| {
            let (r, z) = (r0 + (r1 - r0) * v, z0 + (z1 - z0) * v);
            let (sin, cos) = (u * TAU).sin_cos();
            [r * cos, r * sin, z]
        });
    }
}

/// An axis-aligned box, each face its own 8 x 8 patch.
fn add_box(mesh: &mut Mesh, lo: [f32; 3], hi: [f32; 3]) {
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for (side, u_axis, v_axis) in [(hi[axis], a, b), (lo[axis], b, a)] {
            // (u_axis, v_axis) is right-handed with the outward normal on the hi side, swapped on the lo side.
            patch(mesh, 8, 8, |u, v| {
                let mut p = [0.0; 3];
                p[axis] = side;
                p[u_axis] = lo[u_axis] + (hi[u_axis] - lo[u_axis]) * u;
                p[v_axis] = lo[v_axis] + (hi[v_axis] - lo[v_axis]) * v;
                p
            });
        }
    }
}

fn centre(mesh: &mut Mesh) {
    let (lo, hi) = mesh.bounds();
    let mid: [f32; 3] = std::array::from_fn(|a| (lo[a] + hi[a]) / 2.0);
    for p in &mut mesh.positions {
        for a in 0..3 {
            p[a] -= mid[a];
        }
    }
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let channel = |n: f32| {
        let k = (n + h * 6.0).rem_euclid(6.0);
        v - v * s * (k.min(4.0 - k).clamp(0.0, 1.0))
    };
    [channel(5.0), channel(3.0), channel(1.0)].map(|c| (c * 255.0).round() as u8)
}
