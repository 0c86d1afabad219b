//! Data pipeline speed: load (PNG decode) + augment + OBA of 640x480 LINEMOD-
//! sized samples on the loader's worker pool. Target: >= 50 samples/s on 2 cores.

use std::collections::BTreeMap;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use image::{Rgb, RgbImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rope_gpu::data::augment::{augment, AugmentConfig};
use rope_gpu::data::bop::{BopDataset, BopWriter, Filter, Frame, FrameAnnotation, GtInfo};
use rope_gpu::data::builtin::builtin;
use rope_gpu::data::camera::{Pose, LINEMOD_K};
use rope_gpu::data::loader::{BopSource, Loader, LoaderConfig, SampleSource};
use rope_gpu::data::oba::{oba_copy, ObaConfig};

const IMAGES: u32 = 24;

/// Photo-like content: smooth shading plus sensor-like noise, so that PNG
/// decoding costs about what it costs on real LINEMOD frames.
fn photo(seed: u64) -> RgbImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    RgbImage::from_fn(640, 480, |x, y| {
        let base = [x / 3, y / 2, (x + y) / 5].map(|v| (v % 200) as i32);
        Rgb(base.map(|v| (v + rng.gen_range(0..24)).clamp(0, 255) as u8))
    })
}

fn dataset() -> (std::path::PathBuf, Vec<[f64; 3]>) {
    let root = std::env::temp_dir().join("rope-gpu-bench-data");
    let _ = std::fs::remove_dir_all(&root);
    let writer = BopWriter::create(&root).unwrap();
    let scene = writer.scene("train", 1, "png").unwrap();
    let info = GtInfo {
        bbox_obj: [0; 4],
        bbox_visib: [0; 4],
        px_count_all: 1,
        px_count_valid: 1,
        px_count_visib: 1,
        visib_fract: 1.0,
    };
    for im_id in 0..IMAGES {
        let rgb = photo(im_id as u64);
        let pose = Pose::from_bop(
            &[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0],
            &[20.0, -10.0, 700.0],
        );
        let annotations = vec![FrameAnnotation {
            obj_id: 1,
            pose,
            info: info.clone(),
            mask: None,
            mask_visib: None,
        }];
        scene
            .write_frame(&Frame {
                im_id,
                rgb: &rgb,
                k: LINEMOD_K,
                annotations,
            })
            .unwrap();
    }
    scene.finish().unwrap();
    // Stand-ins for the 11 FPS landmarks: vertices spread over the mesh.
    let mesh = builtin("mug").unwrap().mesh;
    let step = mesh.positions.len() / 11;
    let landmarks = mesh
        .points_f64()
        .into_iter()
        .step_by(step)
        .take(11)
        .collect();
    (root, landmarks)
}

fn bench(c: &mut Criterion) {
    let (root, landmarks) = dataset();
    let split = BopDataset::open(&root)
        .unwrap()
        .split("train", &Filter::default())
        .unwrap();
    let source = BopSource::new(
        split,
        BTreeMap::from([(1, landmarks)]),
        Some(AugmentConfig::default()),
        false,
    )
    .unwrap();

    let mut group = c.benchmark_group("data");
    group.sample_size(10);
    group.throughput(Throughput::Elements(1));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    group.bench_function("load+augment 1 thread", |b| {
        b.iter(|| {
            black_box(
                source
                    .sample(rng.gen_range(0..IMAGES as usize), &mut rng)
                    .unwrap(),
            )
        })
    });
    let sample = source.sample(0, &mut rng).unwrap();
    group.bench_function("augment 1 thread", |b| {
        b.iter(|| black_box(augment(sample.clone(), &AugmentConfig::default(), &mut rng)))
    });
    group.bench_function("oba copy 1 thread", |b| {
        b.iter(|| black_box(oba_copy(&sample, &ObaConfig::default(), &mut rng)))
    });

    let config = LoaderConfig {
        batch_size: 3,
        workers: 2,
        prefetch: 2,
        ..LoaderConfig::default()
    };
    let loader = Loader::new(source, config).unwrap();
    group.throughput(Throughput::Elements(IMAGES as u64));
    let mut epoch = 0;
    group.bench_function("loader epoch (load+augment+OBA, 2 workers)", |b| {
        b.iter(|| {
            epoch += 1;
            let samples: usize = loader.epoch(epoch).map(|batch| batch.unwrap().len()).sum();
            assert_eq!(samples, 2 * IMAGES as usize);
        })
    });
    group.finish();
}

/// Rendering alone (GPU raster + readback), no image encoding: images/s.
fn render(c: &mut Criterion) {
    use rope_gpu::data::render::{GpuMesh, Instance, Light, Renderer, View};
    let gpu = rope_gpu::Gpu::shared().expect("a Vulkan adapter");
    let renderer = Renderer::new(&gpu).unwrap();
    let object = builtin("mug").unwrap();
    let mesh = GpuMesh::new(&gpu, &object.mesh).unwrap();
    let view = View {
        k: LINEMOD_K,
        width: 640,
        height: 480,
        near: 10.0,
        far: 3000.0,
    };
    let light = Light {
        direction: [0.3, -0.4, -1.0],
        ambient: 0.3,
        specular: 0.2,
        shininess: 20.0,
    };
    let pose = Pose::new(
        nalgebra::Matrix3::identity(),
        nalgebra::Vector3::new(10.0, -5.0, 700.0),
    );
    let mut g = c.benchmark_group("render");
    g.throughput(Throughput::Elements(1));
    g.bench_function("640x480 mug (images/s)", |b| {
        b.iter(|| {
            black_box(
                renderer
                    .render(
                        &view,
                        &light,
                        &[Instance {
                            mesh: &mesh,
                            pose,
                            id: 1,
                        }],
                    )
                    .unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench, render);
criterion_main!(benches);
