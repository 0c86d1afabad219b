//! The synthetic renderer's geometry: silhouettes where the camera model puts
//! the model, with OpenCV / BOP's pixel-centre convention.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rope_gpu::data::builtin::builtin;
use rope_gpu::data::camera::{project, Pose, LINEMOD_K};
use rope_gpu::data::mesh::Mesh;
use rope_gpu::data::render::{GpuMesh, Instance, Light, Renderer, View};
use rope_gpu::Gpu;

const VIEW: View = View {
    k: LINEMOD_K,
    width: 640,
    height: 480,
    near: 10.0,
    far: 5000.0,
};
const LIGHT: Light = Light {
    direction: [0.3, -0.5, -1.0],
    ambient: 0.3,
    specular: 0.0,
    shininess: 1.0,
};

#[test]
fn every_projected_vertex_lies_on_the_silhouette() {
    let gpu = Gpu::shared().unwrap();
    let renderer = Renderer::new(&gpu).unwrap();
    for (name, axis, angle, t) in [
        ("elbow", [1.0, 0.5, 0.2], 0.7, [20.0, -30.0, 700.0]),
        ("mug", [0.1, 1.0, 0.3], 2.1, [-40.0, 25.0, 900.0]),
        ("vase", [1.0, 0.0, 0.0], -1.2, [0.0, 0.0, 600.0]),
    ] {
        let object = builtin(name).unwrap();
        let rotation =
            Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle)
                .into_inner();
        let pose = Pose::new(rotation, Vector3::from(t));
        let mesh = GpuMesh::new(&gpu, &object.mesh).unwrap();
        let r = renderer
            .render(
                &VIEW,
                &LIGHT,
                &[Instance {
                    mesh: &mesh,
                    pose,
                    id: 1,
                }],
            )
            .unwrap();
        let covered = |x: i64, y: i64| {
            (0..640).contains(&x)
                && (0..480).contains(&y)
                && r.ids.get_pixel(x as u32, y as u32)[0] == 1
        };
        let near_mask = object
            .mesh
            .positions
            .iter()
            .filter(|p| {
                let [u, v] = project(&VIEW.k, &pose, p.map(f64::from));
                let (x, y) = (u.round() as i64, v.round() as i64);
                (-1..=1).any(|dy| (-1..=1).any(|dx| covered(x + dx, y + dy)))
            })
            .count();
        let share = near_mask as f64 / object.mesh.positions.len() as f64;
        assert!(
            share >= 0.99,
            "{name}: {:.2}% of vertices within 1 px of the mask",
            100.0 * share
        );
        let lit = r
            .rgb
            .pixels()
            .zip(r.ids.pixels())
            .filter(|(c, id)| id[0] == 1 && c.0.iter().any(|&v| v > 0))
            .count();
        assert!(lit > 500, "{name}: the object is drawn in colour");
    }
}

/// A flat disk facing the camera images as a disk centred on the projection of its centre.
#[test]
fn a_fronto_parallel_disk_is_centred_on_its_projected_centre() {
    let gpu = Gpu::shared().unwrap();
    let renderer = Renderer::new(&gpu).unwrap();
    let sides = 256;
    let radius = 40.0f32;
    let mut disk = Mesh {
        positions: vec![[0.0; 3]],
        ..Mesh::default()
    };
    for i in 0..sides {
        let a = i as f32 / sides as f32 * std::f32::consts::TAU;
        disk.positions
            .push([radius * a.cos(), radius * a.sin(), 0.0]);
        disk.faces
            .push([0, 1 + i as u32, 1 + ((i + 1) % sides) as u32]);
    }
    let mesh = GpuMesh::new(&gpu, &disk).unwrap();
    for t in [
        [0.0, 0.0, 600.0],
        [31.7, -22.3, 650.0],
        [-55.1, 40.9, 800.0],
    ] {
        let pose = Pose::new(Matrix3::identity(), Vector3::from(t));
        let r = renderer
            .render(
                &VIEW,
                &LIGHT,
                &[Instance {
                    mesh: &mesh,
                    pose,
                    id: 7,
                }],
            )
            .unwrap();
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for (x, y, id) in r.ids.enumerate_pixels() {
            if id[0] == 7 {
                n += 1.0;
                sx += x as f64;
                sy += y as f64;
            }
        }
        let [u, v] = project(&VIEW.k, &pose, [0.0; 3]);
        let (cx, cy) = (sx / n, sy / n);
        assert!(n > 1000.0);
        assert!(
            (cx - u).abs() < 0.2 && (cy - v).abs() < 0.2,
            "centroid ({cx:.3}, {cy:.3}) vs projected centre ({u:.3}, {v:.3})"
        );
    }
}

#[test]
fn the_nearer_instance_hides_the_farther_one() {
    let gpu = Gpu::shared().unwrap();
    let renderer = Renderer::new(&gpu).unwrap();
    let object = builtin("vase").unwrap();
    let mesh = GpuMesh::new(&gpu, &object.mesh).unwrap();
    let far = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 900.0));
    let near = Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 500.0));
    let r = renderer
        .render(
            &VIEW,
            &LIGHT,
            &[
                Instance {
                    mesh: &mesh,
                    pose: far,
                    id: 1,
                },
                Instance {
                    mesh: &mesh,
                    pose: near,
                    id: 2,
                },
            ],
        )
        .unwrap();
    let [u, v] = project(&VIEW.k, &near, [0.0; 3]);
    assert_eq!(r.ids.get_pixel(u.round() as u32, v.round() as u32)[0], 2);
    assert!(renderer
        .render(&View { width: 0, ..VIEW }, &LIGHT, &[])
        .is_err());
}

/// A textured OBJ renders its texture (v up in texture coordinates, row 0 on top in the image).
#[test]
fn textured_meshes_show_their_texture() {
    let gpu = Gpu::shared().unwrap();
    let renderer = Renderer::new(&gpu).unwrap();
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/data/fixtures/obj/quad.obj");
    let quad = Mesh::load(&path).unwrap();
    let mesh = GpuMesh::new(&gpu, &quad).unwrap();
    let pose = Pose::new(Matrix3::identity(), Vector3::new(-50.0, -25.0, 300.0));
    let flat = Light {
        ambient: 1.0,
        ..LIGHT
    };
    let r = renderer
        .render(
            &VIEW,
            &flat,
            &[Instance {
                mesh: &mesh,
                pose,
                id: 1,
            }],
        )
        .unwrap();
    // the 2x2 texture: rows (10,20,30) (40,50,60) / (70,80,90) (100,110,120); texel centres at uv 0.25 / 0.75
    for (point, want) in [
        ([25.0, 12.5, 0.0], [70, 80, 90]),
        ([75.0, 37.5, 0.0], [40, 50, 60]),
        ([75.0, 12.5, 0.0], [100, 110, 120]),
    ] {
        let [u, v] = project(&VIEW.k, &pose, point);
        let got = r.rgb.get_pixel(u.round() as u32, v.round() as u32).0;
        assert!(
            got.iter()
                .zip(want)
                .all(|(g, w)| (*g as i32 - w).abs() <= 3),
            "at {point:?}: {got:?} vs {want:?}"
        );
    }
    let mut broken = quad.clone();
    broken.texture = Some(path.with_file_name("missing.png"));
    let e = GpuMesh::new(&gpu, &broken)
        .err()
        .expect("a missing texture")
        .to_string();
    assert!(e.contains("missing.png"), "{e}");
}
