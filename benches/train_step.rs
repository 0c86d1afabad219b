//! One training step of the whole model (N = 2 clean + 2 OBA images, 640x480,
//! and the same cut to 320x240 crops as `train --crop` does)
//! on the `cpu` config: time per step, the GEMM FLOPs it records (every
//! convolution, transposed convolution and matmul, forward and both
//! gradients) and the GFLOP/s they make. With ROPE_BENCH_FAITHFUL=1 it also
//! runs one step of the faithful config (1 + 1 images) once and reports its
//! FLOPs, time and device memory. With ROPE_PROFILE=1 it prints the time per
//! kernel of one step instead of timing steps (profiling serialises the device),
//! and the GFLOP/s the GEMM-shaped kernels reach alone, against which the
//! timed step's GFLOP/s is judged.

use std::collections::BTreeMap;
use std::time::Instant;

use criterion::Criterion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rope_gpu::autograd::Adam;
use rope_gpu::data::bop::{BopDataset, Filter};
use rope_gpu::data::builtin::builtin;
use rope_gpu::data::crop::crop_around_box;
use rope_gpu::data::loader::{BopSource, SampleSource};
use rope_gpu::data::oba::{oba_copy, ObaConfig};
use rope_gpu::data::sample::Sample;
use rope_gpu::data::synth::{synthesize, Background, SynthConfig, SynthObject};
use rope_gpu::gpu::{format_profile, PROFILE_ENV};
use rope_gpu::model::input::prepare;
use rope_gpu::model::{ImageTargets, ObjectModel, Rope, RopeConfig};
use rope_gpu::nn::Module;
use rope_gpu::ops::optim::AdamConfig;
use rope_gpu::shaders::{self, Shader};
use rope_gpu::Gpu;

mod common;

/// The kernel families that do the FLOPs `Gpu::flops` counts.
const GEMM_SHADERS: [&Shader; 5] = [
    &shaders::CONV2D,
    &shaders::CONV2D_SUBGROUP,
    &shaders::CONV3X3_ROWS,
    &shaders::MATMUL,
    &shaders::MATMUL_SUBGROUP,
];

/// `clean` rendered samples, cut to `crop` if given, followed by their OBA copies.
fn batch(gpu: &Gpu, clean: usize, crop: Option<[u32; 2]>) -> Vec<Sample> {
    let object = builtin("elbow").unwrap();
    let dir = std::env::temp_dir().join(format!("rope-gpu-bench-step-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = SynthConfig {
        train: clean,
        test: 0,
        background: Background::Procedural,
        ..SynthConfig::default()
    };
    let obj = SynthObject {
        obj_id: 1,
        mesh: &object.mesh,
        info: &object.info,
    };
    synthesize(gpu, &obj, &dir, &cfg).unwrap();
    let dataset = BopDataset::open(&dir).unwrap();
    let landmarks = ObjectModel::from_dataset(&dataset, 1, 11)
        .unwrap()
        .landmarks_3d;
    let split = dataset.split("train", &Filter::default()).unwrap();
    let source = BopSource::new(split, BTreeMap::from([(1, landmarks)]), None, false).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let clean: Vec<Sample> = (0..clean)
        .map(|i| {
            let sample = source.sample(i, &mut rng).unwrap();
            match crop {
                Some(size) => crop_around_box(sample, size, &mut rng),
                None => sample,
            }
        })
        .collect();
    let copies: Vec<Sample> = clean
        .iter()
        .map(|s| oba_copy(s, &ObaConfig::default(), &mut rng))
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    clean.into_iter().chain(copies).collect()
}

/// A whole step: upload, losses, readback of the parts, backward, Adam.
fn step(model: &Rope, adam: &mut Adam, samples: &[Sample], seed: u64) {
    let gpu = Gpu::shared().unwrap();
    let images: Vec<_> = samples.iter().map(|s| &s.image).collect();
    let input = prepare(&gpu, &images, model.config.input_scale).unwrap();
    let targets: Vec<ImageTargets> = samples
        .iter()
        .map(|s| ImageTargets::from_sample(s, input.scale))
        .collect();
    let losses = model
        .losses(&input, &targets, &mut ChaCha8Rng::seed_from_u64(seed))
        .unwrap();
    for (_, part) in &losses.parts {
        part.value().item().unwrap();
    }
    losses.total().unwrap().backward().unwrap();
    let params: Vec<_> = model.parameters().into_iter().map(|(_, v)| v).collect();
    adam.step(&params, 2e-4).unwrap();
    params.iter().for_each(|p| p.zero_grad());
    gpu.synchronize().unwrap();
}

fn report(name: &str, gpu: &Gpu, model: &Rope, samples: &[Sample]) -> f64 {
    let mut adam = Adam::new(AdamConfig::default());
    step(model, &mut adam, samples, 0);
    let (flops, start) = (gpu.flops(), Instant::now());
    step(model, &mut adam, samples, 1);
    let seconds = start.elapsed().as_secs_f64();
    let gflop = (gpu.flops() - flops) as f64 / 1e9;
    eprintln!(
        "{name}: {} images, {gflop:.1} GFLOP per step ({:.2} per image), {seconds:.2} s, {:.2} GFLOP/s, pool {:.0} MiB",
        samples.len(),
        gflop / samples.len() as f64,
        gflop / seconds,
        gpu.pool_bytes() as f64 / (1 << 20) as f64
    );
    gflop
}

fn main() {
    let gpu = common::gpu();
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    let samples = batch(&gpu, 2, None);
    let model = Rope::new(&gpu, &RopeConfig::cpu(), 0).unwrap();
    report("cpu config", &gpu, &model, &samples);
    if std::env::var_os(PROFILE_ENV).is_some() {
        // a warm optimiser: its state is zero-filled on its first step only
        let mut adam = Adam::new(AdamConfig::default());
        step(&model, &mut adam, &samples, 2);
        gpu.take_profile();
        let flops = gpu.flops();
        step(&model, &mut adam, &samples, 3);
        let gflop = (gpu.flops() - flops) as f64 / 1e9;
        let rows = gpu.take_profile();
        eprintln!("{}", format_profile(&rows));
        // the step's FLOPs over the time its GEMM-shaped kernels (with their
        // packing passes) take alone: what the step would reach with no
        // other kernel and no overhead between them
        let gemm: f64 = rows
            .iter()
            .filter(|r| GEMM_SHADERS.iter().any(|s| s.name == r.shader))
            .map(|r| r.seconds)
            .sum();
        eprintln!(
            "GEMM-shaped kernels alone: {gflop:.1} GFLOP in {:.0} ms = {:.2} GFLOP/s",
            gemm * 1e3,
            gflop / gemm
        );
        return;
    }
    let mut adam = Adam::new(AdamConfig::default());
    let mut seed = 0;
    c.bench_function("train_step/cpu/2+2", |b| {
        b.iter(|| {
            seed += 1;
            step(&model, &mut adam, &samples, seed)
        })
    });
    let cropped = batch(&gpu, 2, Some([320, 240]));
    c.bench_function("train_step/cpu/2+2 cropped to 320x240", |b| {
        b.iter(|| {
            seed += 1;
            step(&model, &mut adam, &cropped, seed)
        })
    });
    if std::env::var("ROPE_BENCH_FAITHFUL").is_ok() {
        let samples = batch(&gpu, 1, None);
        let model = Rope::new(&gpu, &RopeConfig::faithful(), 0).unwrap();
        report("faithful config", &gpu, &model, &samples);
    }
    c.final_summary();
}
