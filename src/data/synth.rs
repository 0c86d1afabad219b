//! Synthetic BOP datasets of one object: random poses over the view sphere,
//! rendered on the GPU over black, procedural or user backgrounds, with random
//! occluders between camera and object for occluded sets.

use std::path::{Path, PathBuf};

use image::{GrayImage, Rgb, RgbImage};
use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::data::bop::{
    gt_info_from_masks, BopWriter, CameraInfo, Frame, FrameAnnotation, ModelInfo,
};
use crate::data::builtin::builtins;
use crate::data::camera::{Mat3, Pose, LINEMOD_K};
use crate::data::error::{DataError, Result};
use crate::data::mesh::Mesh;
use crate::data::render::{GpuMesh, Instance, Light, Renderer, View};
use crate::gpu::Gpu;

/// What goes behind the object.
#[derive(Clone, Debug, PartialEq)]
pub enum Background {
    Black,
    /// Random colour gradients and rectangles.
    Procedural,
    /// Random images from a folder (png / jpg), resized to the image size.
    Folder(PathBuf),
}

/// How a synthetic dataset is made.
#[derive(Clone, Debug)]
pub struct SynthConfig {
    pub train: usize,
    pub test: usize,
    /// Put occluders in front of the object in the test split.
    pub occluded_test: bool,
    /// Fraction of training images, in [0, 1], with occluders in front of the
    /// object: the cluttered scenes real training sets have.
    pub occluded_train: f64,
    /// Visible fraction an occluded image must reach, [min, max].
    pub visib_range: [f64; 2],
    /// Object distance range, mm.
    pub distance: [f64; 2],
    pub k: Mat3,
    pub width: u32,
    pub height: u32,
    pub background: Background,
    pub seed: u64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            train: 100,
            test: 20,
            occluded_test: false,
            occluded_train: 0.0,
            visib_range: [0.3, 0.8],
            distance: [500.0, 1000.0],
            k: LINEMOD_K,
            width: 640,
            height: 480,
            background: Background::Black,
            seed: 0,
        }
    }
}

/// Splits written: train and test, one scene each.
pub const SPLITS: [&str; 2] = ["train", "test"];

/// A uniformly random rotation (view sphere and in-plane angle) and a depth
/// and image position that keep the object's bounding sphere inside the image.
fn sample_pose(rng: &mut ChaCha8Rng, cfg: &SynthConfig, radius: f64) -> Pose {
    let q = Vector4::from_fn(|_, _| gaussian(rng));
    let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from_vector(q))
        .to_rotation_matrix()
        .into_inner();
    let z = rng.gen_range(cfg.distance[0]..=cfg.distance[1]);
    let (fx, fy, cx, cy) = (cfg.k[0][0], cfg.k[1][1], cfg.k[0][2], cfg.k[1][2]);
    let margin = |f: f64, extent: u32| (radius * f / z).min(extent as f64 / 2.0);
    let (mx, my) = (margin(fx, cfg.width), margin(fy, cfg.height));
    let u = rng.gen_range(mx..=(cfg.width as f64 - mx).max(mx));
    let v = rng.gen_range(my..=(cfg.height as f64 - my).max(my));
    Pose::new(
        rotation,
        Vector3::new((u - cx) * z / fx, (v - cy) * z / fy, z),
    )
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.gen(), rng.gen());
    (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A box with flat faces (24 vertices, so each face has its own normal) of one colour.
fn cuboid(size: [f32; 3], color: [u8; 3]) -> Mesh {
    let h = size.map(|s| s / 2.0);
    let mut mesh = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            let base = mesh.positions.len() as u32;
            for (da, db) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = [0.0; 3];
                p[axis] = sign * h[axis];
                p[a] = da * h[a];
                p[b] = db * h[b];
                mesh.positions.push(p);
            }
            mesh.faces.push([base, base + 1, base + 2]);
            mesh.faces.push([base, base + 2, base + 3]);
        }
    }
    mesh.compute_normals();
    mesh.colors = Some(vec![color; mesh.positions.len()]);
    mesh
}

/// A background of random gradients and rectangles.
fn procedural(rng: &mut ChaCha8Rng, w: u32, h: u32) -> RgbImage {
    let c0: [f32; 3] = std::array::from_fn(|_| rng.gen_range(0.0..255.0));
    let c1: [f32; 3] = std::array::from_fn(|_| rng.gen_range(0.0..255.0));
    let angle: f32 = rng.gen_range(0.0..std::f32::consts::TAU);
    let (ca, sa) = (angle.cos(), angle.sin());
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let t = (((x as f32 * ca + y as f32 * sa) / (w.max(h) as f32)) * 0.5 + 0.5).clamp(0.0, 1.0);
        Rgb(std::array::from_fn(|i| (c0[i] + (c1[i] - c0[i]) * t) as u8))
    });
    for _ in 0..rng.gen_range(3..12) {
        let color = Rgb(std::array::from_fn(|_| rng.gen::<u8>()));
        let (x0, y0) = (rng.gen_range(0..w), rng.gen_range(0..h));
        let (rw, rh) = (rng.gen_range(1..=w / 3), rng.gen_range(1..=h / 3));
        for y in y0..(y0 + rh).min(h) {
            for x in x0..(x0 + rw).min(w) {
                img.put_pixel(x, y, color);
            }
        }
    }
    img
}

fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| DataError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            matches!(
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_lowercase)
                    .as_deref(),
                Some("png" | "jpg" | "jpeg")
            )
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DataError::invalid(dir, "no png or jpg background images"));
    }
    Ok(files)
}

/// The object to render: id, mesh and its models_info entry.
pub struct SynthObject<'a> {
    pub obj_id: u32,
    pub mesh: &'a Mesh,
    pub info: &'a ModelInfo,
}

/// Writes a BOP dataset (models, camera, train and test scenes) under `out`.
pub fn synthesize(gpu: &Gpu, object: &SynthObject, out: &Path, cfg: &SynthConfig) -> Result<()> {
    if !(0.0..=1.0).contains(&cfg.occluded_train) {
        return Err(DataError::Invalid {
            path: out.to_path_buf(),
            problem: format!(
                "the fraction of occluded training images must be in [0, 1], not {}",
                cfg.occluded_train
            ),
        });
    }
    let renderer = Renderer::new(gpu)?;
    let writer = BopWriter::create(out)?;
    writer.write_camera(&CameraInfo {
        cx: cfg.k[0][2],
        cy: cfg.k[1][2],
        fx: cfg.k[0][0],
        fy: cfg.k[1][1],
        width: cfg.width,
        height: cfg.height,
        depth_scale: 1.0,
    })?;
    writer.write_models(&[(object.obj_id, object.mesh, object.info)])?;
    let backgrounds = match &cfg.background {
        Background::Folder(dir) => list_images(dir)?,
        _ => Vec::new(),
    };
    let target = GpuMesh::new(gpu, object.mesh)?;
    let others = occluder_meshes(object.mesh);
    let others = others
        .iter()
        .map(|m| GpuMesh::new(gpu, m))
        .collect::<crate::error::Result<Vec<_>>>()?;
    let view = View {
        k: cfg.k,
        width: cfg.width,
        height: cfg.height,
        near: 10.0,
        far: (cfg.distance[1] * 3.0) as f32,
    };
    let radius = object.info.diameter / 2.0;
    for (split, count) in SPLITS.iter().zip([cfg.train, cfg.test]) {
        let occluded_test = *split == "test" && cfg.occluded_test;
        let occluded_fraction = match *split {
            "test" if occluded_test => 1.0,
            "test" => 0.0,
            _ => cfg.occluded_train,
        };
        let scene = writer.scene(split, 1, "png")?;
        let mut rng = ChaCha8Rng::seed_from_u64(
            cfg.seed ^ if occluded_test { 0x0cc1 } else { 0 } ^ (*split == "test") as u64,
        );
        let write_error = std::sync::Mutex::new(None);
        rayon::scope(|s| -> Result<()> {
            for im_id in 0..count as u32 {
                let light = Light {
                    direction: [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), -1.0],
                    ambient: rng.gen_range(0.2..0.5),
                    specular: if rng.gen_bool(0.5) {
                        rng.gen_range(0.0..0.4)
                    } else {
                        0.0
                    },
                    shininess: rng.gen_range(5.0..50.0),
                };
                let pose = sample_pose(&mut rng, cfg, radius);
                // drawn only for a fraction strictly between 0 and 1, so that
                // all-or-none splits render as they always have
                let occlude = match occluded_fraction {
                    f if f <= 0.0 => false,
                    f if f >= 1.0 => true,
                    f => rng.gen_bool(f),
                };
                let alone = renderer.render(
                    &view,
                    &light,
                    &[Instance {
                        mesh: &target,
                        pose,
                        id: 1,
                    }],
                )?;
                let mut scene_render = alone.ids.clone();
                let mut rgb = alone.rgb;
                if occlude {
                    let (ids, colour) = occluded(
                        &renderer, &view, &light, &target, pose, &others, radius, cfg, &mut rng,
                        &alone.ids,
                    )?;
                    scene_render = ids;
                    rgb = colour;
                }
                let background = match &cfg.background {
                    Background::Black => None,
                    Background::Procedural => Some(procedural(&mut rng, cfg.width, cfg.height)),
                    Background::Folder(_) => {
                        let path = &backgrounds[rng.gen_range(0..backgrounds.len())];
                        let img = image::open(path).map_err(|e| DataError::Image {
                            path: path.clone(),
                            source: e,
                        })?;
                        Some(image::imageops::resize(
                            &img.to_rgb8(),
                            cfg.width,
                            cfg.height,
                            image::imageops::FilterType::Triangle,
                        ))
                    }
                };
                if let Some(bg) = background {
                    for (p, (b, id)) in rgb.pixels_mut().zip(bg.pixels().zip(scene_render.pixels()))
                    {
                        if id[0] == 0 {
                            *p = *b;
                        }
                    }
                }
                let mask = binary(&alone.ids, |v| v == 1);
                let visible = binary(&scene_render, |v| v == 1);
                let (scene, k, write_error) = (&scene, cfg.k, &write_error);
                // PNG encoding runs on the worker pool while the next image renders
                s.spawn(move |_| {
                    let info = gt_info_from_masks(&mask, &visible);
                    let annotation = FrameAnnotation {
                        obj_id: object.obj_id,
                        pose,
                        info,
                        mask: Some(&mask),
                        mask_visib: Some(&visible),
                    };
                    if let Err(e) = scene.write_frame(&Frame {
                        im_id,
                        rgb: &rgb,
                        k,
                        annotations: vec![annotation],
                    }) {
                        write_error.lock().unwrap().get_or_insert(e);
                    }
                });
            }
            Ok(())
        })?;
        if let Some(e) = write_error.into_inner().unwrap() {
            return Err(e);
        }
        scene.finish()?;
    }
    Ok(())
}

/// The built-in objects other than `object`, to occlude it with: never a
/// second copy of it, which, unannotated, would be a right detection scored
/// as wrong.
fn occluder_meshes(object: &Mesh) -> Vec<Mesh> {
    builtins()
        .into_iter()
        .map(|b| b.mesh)
        .filter(|m| m != object)
        .collect()
}

fn binary(ids: &GrayImage, keep: impl Fn(u8) -> bool) -> GrayImage {
    GrayImage::from_fn(ids.width(), ids.height(), |x, y| {
        image::Luma([if keep(ids.get_pixel(x, y)[0]) { 255 } else { 0 }])
    })
}

/// Renders the object with 1-3 occluders between it and the camera, retrying
/// placements until the visible fraction falls in the configured range.
#[allow(clippy::too_many_arguments)]
fn occluded(
    renderer: &Renderer,
    view: &View,
    light: &Light,
    target: &GpuMesh,
    pose: Pose,
    others: &[GpuMesh],
    radius: f64,
    cfg: &SynthConfig,
    rng: &mut ChaCha8Rng,
    alone: &GrayImage,
) -> Result<(GrayImage, RgbImage)> {
    let full = alone.pixels().filter(|p| p[0] == 1).count().max(1) as f64;
    let mut best: Option<(f64, GrayImage, RgbImage)> = None;
    for _ in 0..20 {
        let boxes: Vec<GpuMesh> = (0..rng.gen_range(1..=2))
            .map(|_| {
                let size = std::array::from_fn(|_| rng.gen_range(0.3..0.9) * radius as f32);
                GpuMesh::new(
                    renderer.gpu(),
                    &cuboid(size, std::array::from_fn(|_| rng.gen())),
                )
            })
            .collect::<crate::error::Result<_>>()?;
        let mut meshes: Vec<&GpuMesh> = boxes.iter().collect();
        if !others.is_empty() && rng.gen_bool(0.5) {
            meshes.push(&others[rng.gen_range(0..others.len())]);
        }
        let mut instances = vec![Instance {
            mesh: target,
            pose,
            id: 1,
        }];
        for (i, mesh) in meshes.into_iter().enumerate() {
            let depth = pose.translation.z * rng.gen_range(0.55..0.85);
            let shift =
                Vector3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 0.0) * radius;
            let centre = (pose.translation + shift) * (depth / pose.translation.z);
            let spin = UnitQuaternion::from_quaternion(nalgebra::Quaternion::from_vector(
                Vector4::from_fn(|_, _| gaussian(rng)),
            ));
            let rotation: Matrix3<f64> = spin.to_rotation_matrix().into_inner();
            instances.push(Instance {
                mesh,
                pose: Pose::new(rotation, centre),
                id: 2 + i as u8,
            });
        }
        let r = renderer.render(view, light, &instances)?;
        let fract = r.ids.pixels().filter(|p| p[0] == 1).count() as f64 / full;
        let inside = (cfg.visib_range[0]..=cfg.visib_range[1]).contains(&fract);
        let distance = |f: f64| (f - (cfg.visib_range[0] + cfg.visib_range[1]) / 2.0).abs();
        if inside
            || best
                .as_ref()
                .is_none_or(|(f, _, _)| distance(fract) < distance(*f))
        {
            best = Some((fract, r.ids, r.rgb));
        }
        if inside {
            break;
        }
    }
    let (_, ids, rgb) = best.expect("at least one try");
    Ok((ids, rgb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_built_in_object_is_never_its_own_occluder() {
        let all = builtins();
        for object in &all {
            let others = occluder_meshes(&object.mesh);
            assert_eq!(others.len(), all.len() - 1);
            assert!(!others.contains(&object.mesh));
        }
        let user_mesh = cuboid([10.0, 20.0, 30.0], [1, 2, 3]);
        assert_eq!(occluder_meshes(&user_mesh).len(), all.len());
    }
}
