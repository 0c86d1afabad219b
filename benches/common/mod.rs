//! What every GPU bench shares: the device, seeded inputs, and timing of
//! recorded work with one wait at the end.
// Each bench uses a subset of these.
#![allow(dead_code)]

use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Throughput};
use rope_gpu::ops::elementwise;
use rope_gpu::{Gpu, Tensor};

pub fn gpu() -> Gpu {
    let gpu =
        Gpu::shared().expect("a Vulkan adapter (lavapipe: apt-get install mesa-vulkan-drivers)");
    eprintln!("adapter: {}", gpu.info().info.name);
    gpu
}

/// xorshift values in [0, 1)
pub fn uniform(n: usize, seed: u32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2654435761).max(1);
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / (u32::MAX as f32 + 1.0)
        })
        .collect()
}

/// A tensor of f(u) for seeded uniform u in [0, 1).
pub fn filled(gpu: &Gpu, shape: &[usize], seed: u32, f: impl Fn(f32) -> f32) -> Tensor {
    let v: Vec<f32> = uniform(shape.iter().product(), seed)
        .into_iter()
        .map(f)
        .collect();
    Tensor::from_f32(gpu, &v, shape).unwrap()
}

/// Seeded uniform values in [-1, 1).
pub fn random(gpu: &Gpu, shape: &[usize], seed: u32) -> Tensor {
    filled(gpu, shape, seed, |u| u * 2.0 - 1.0)
}

/// Times `iters` runs of `op` recorded back to back, waiting once at the end.
pub fn timed<'a>(gpu: &'a Gpu, op: &'a mut dyn FnMut()) -> impl FnMut(u64) -> Duration + 'a {
    move |iters| {
        op();
        gpu.synchronize().unwrap();
        let start = Instant::now();
        for _ in 0..iters {
            op();
        }
        gpu.synchronize().unwrap();
        start.elapsed()
    }
}

/// The plain copy (16 M f32 through `scale_shift(1, 0)`, vec4 loads) that
/// memory-bound kernels are measured against, in the same bench run.
pub fn copy_reference(g: &mut BenchmarkGroup<WallTime>, gpu: &Gpu) {
    let n = 16 << 20;
    let x = random(gpu, &[n], 9);
    g.throughput(Throughput::Bytes((8 * n) as u64));
    g.bench_function("copy reference (scale_shift, 16 M f32)", |b| {
        b.iter_custom(timed(gpu, &mut || {
            drop(elementwise::scale_shift(&x, 1.0, 0.0).unwrap())
        }))
    });
}
