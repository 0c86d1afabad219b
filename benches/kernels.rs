//! Kernel throughput on the adapter in use (GFLOP/s or GB/s: criterion's
//! "elem/s" counts FLOPs or bytes, see each group's name).
//!
//!     cargo bench --bench kernels [-- <filter>]

use std::time::Duration;

mod common;
use common::*;

use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BenchmarkGroup, BenchmarkId, Criterion, SamplingMode,
    Throughput,
};
use rope_gpu::autograd::Var;
use rope_gpu::ops::batch_norm::{batch_stats, normalize, normalize_backward};
use rope_gpu::ops::conv2d::{
    conv2d, conv2d_input_grad, conv2d_weight_grad, ConvGeometry, ConvSpec, ConvTransposeSpec,
};
use rope_gpu::ops::matmul::matmul;
use rope_gpu::ops::reduce::{channel_sum, Term};
use rope_gpu::ops::resize::{
    bilinear, bilinear_backward, upsample_nearest, upsample_nearest_backward,
};
use rope_gpu::Gpu;

fn conv_benches(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("conv GFLOP/s");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    // (name, n, c, h, w, k, kernel, stride, pad)
    let shapes = [
        ("3x3 64->64 56x56 N8", 8, 64, 56, 56, 64, 3, 1, 1),
        ("HRNet 3x3 32->32 120x160 N6", 6, 32, 120, 160, 32, 3, 1, 1),
        ("stem 3->64 s2 480x640", 1, 3, 480, 640, 64, 3, 2, 1),
        ("kp head 3x3 64->64 28x28 N64", 64, 64, 28, 28, 64, 3, 1, 1),
        // the `cpu` config's own: its highest-resolution branch (2 + 2
        // images at input scale 0.5) and its keypoint heads (8 RoIs)
        ("cpu branch 3x3 16->16 60x80 N4", 4, 16, 60, 80, 16, 3, 1, 1),
        ("cpu head 3x3 32->32 28x28 N8", 8, 32, 28, 28, 32, 3, 1, 1),
    ];
    for (name, n, ci, h, w, k, ks, s, p) in shapes {
        let x = random(&gpu, &[n, ci, h, w], 1);
        let wt = random(&gpu, &[k, ci, ks, ks], 2);
        let b = random(&gpu, &[k], 3);
        let spec = ConvSpec::new(s, p);
        let geo = ConvGeometry::conv2d("bench", &x, &wt, spec).unwrap();
        let flops = 2 * n * k * geo.oh * geo.ow * ci * ks * ks;
        let dy = random(&gpu, &[n, k, geo.oh, geo.ow], 4);
        g.throughput(Throughput::Elements(flops as u64));
        g.bench_function(BenchmarkId::new("forward", name), |bch| {
            bch.iter_custom(timed(&gpu, &mut || {
                drop(conv2d(&x, &wt, Some(&b), spec).unwrap())
            }))
        });
        g.bench_function(BenchmarkId::new("input grad", name), |bch| {
            bch.iter_custom(timed(&gpu, &mut || {
                drop(conv2d_input_grad(&dy, &wt, &geo).unwrap())
            }))
        });
        g.bench_function(BenchmarkId::new("weight grad", name), |bch| {
            bch.iter_custom(timed(&gpu, &mut || {
                drop(conv2d_weight_grad(&x, &dy, &geo).unwrap())
            }))
        });
        g.throughput(Throughput::Elements(3 * flops as u64));
        g.bench_function(
            BenchmarkId::new("forward+backward (3x fwd FLOPs)", name),
            |bch| {
                bch.iter_custom(timed(&gpu, &mut || {
                    drop(conv2d(&x, &wt, Some(&b), spec).unwrap());
                    drop(conv2d_input_grad(&dy, &wt, &geo).unwrap());
                    drop(conv2d_weight_grad(&x, &dy, &geo).unwrap());
                }))
            },
        );
    }
    // ROPE's keypoint deconvolution 64 -> 11, k4 s2 p1, 28 -> 56, 64 RoIs
    let x = Var::constant(random(&gpu, &[64, 64, 28, 28], 5));
    let wt = Var::constant(random(&gpu, &[64, 11, 4, 4], 6));
    let spec = ConvTransposeSpec {
        conv: ConvSpec::new(2, 1),
        output_padding: [0, 0],
    };
    g.throughput(Throughput::Elements(
        (2 * 64 * 64 * 28 * 28 * 11 * 16) as u64,
    ));
    g.bench_function("conv_transpose 64->11 k4 s2 28->56 N64 forward", |bch| {
        bch.iter_custom(timed(&gpu, &mut || {
            drop(x.conv_transpose2d(&wt, None, spec).unwrap())
        }))
    });
    g.finish();
}

fn matmul_benches(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("matmul GFLOP/s");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    for (name, m, k, n) in [
        ("1024^3", 1024, 1024, 1024),
        ("linear 1568->1024, 512 RoIs", 512, 1568, 1024),
    ] {
        let a = random(&gpu, &[m, k], 7);
        let b = random(&gpu, &[k, n], 8);
        g.throughput(Throughput::Elements((2 * m * k * n) as u64));
        g.bench_function(name, |bch| {
            bch.iter_custom(timed(&gpu, &mut || {
                drop(matmul(&a, &b, false, false, None).unwrap())
            }))
        });
    }
    g.finish();
}

fn memory_benches(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("memory GB/s");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    copy_reference(&mut g, &gpu);
    // the cpu config's stem output (4 images at 240x320 in, 16 x 120x160 out)
    let shape = [4, 16, 120, 160];
    let bytes = (shape.iter().product::<usize>() * 4) as u64;
    let (x, gy) = (random(&gpu, &shape, 10), random(&gpu, &shape, 11));
    let gamma = random(&gpu, &[16], 12);
    let beta = random(&gpu, &[16], 13);
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function("channel_sum 4x16x120x160 (read)", |bch| {
        bch.iter_custom(timed(&gpu, &mut || {
            drop(channel_sum(&x, Term::Value, 1.0).unwrap())
        }))
    });
    // statistics (1 read) + normalise (read + write)
    g.throughput(Throughput::Bytes(3 * bytes));
    g.bench_function("batch_norm train forward 4x16x120x160", |bch| {
        bch.iter_custom(timed(&gpu, &mut || {
            let stats = batch_stats(&x, 1e-5).unwrap();
            drop(normalize(&x, &gamma, &beta, &stats).unwrap())
        }))
    });
    let stats = batch_stats(&x, 1e-5).unwrap();
    // two reductions over (g, x) + the gradient pass (2 reads + write)
    g.throughput(Throughput::Bytes(7 * bytes));
    g.bench_function("batch_norm train backward 4x16x120x160", |bch| {
        bch.iter_custom(timed(&gpu, &mut || {
            drop(normalize_backward(&gy, &x, &gamma, &stats).unwrap())
        }))
    });
    resize_benches(&mut g, &gpu);
    g.finish();
}

/// Up-sampling at ROPE's shapes: HRNet-W32's fusion of its second branch
/// into the first (nearest x2, batch 6) and the keypoint heads' bilinear x2
/// (56 -> 112 for 64 RoIs). Bytes: the small side once, the large side once.
fn resize_benches(g: &mut BenchmarkGroup<WallTime>, gpu: &Gpu) {
    let fusion = random(gpu, &[6, 64, 60, 80], 14);
    let fusion_grad = random(gpu, &[6, 64, 120, 160], 15);
    g.throughput(Throughput::Bytes((fusion.numel() * 4 * 5) as u64));
    g.bench_function("upsample_nearest x2 6x64x60x80", |bch| {
        bch.iter_custom(timed(gpu, &mut || {
            drop(upsample_nearest(&fusion, 2).unwrap())
        }))
    });
    g.bench_function("upsample_nearest x2 backward 6x64x60x80", |bch| {
        bch.iter_custom(timed(gpu, &mut || {
            drop(upsample_nearest_backward(&fusion_grad, 2).unwrap())
        }))
    });
    let logits = random(gpu, &[64, 11, 56, 56], 16);
    let logits_grad = random(gpu, &[64, 11, 112, 112], 17);
    g.throughput(Throughput::Bytes((logits.numel() * 4 * 5) as u64));
    g.bench_function("bilinear x2 64x11x56x56", |bch| {
        bch.iter_custom(timed(gpu, &mut || {
            drop(bilinear(&logits, [112, 112]).unwrap())
        }))
    });
    g.bench_function("bilinear x2 backward 64x11x56x56", |bch| {
        bch.iter_custom(timed(gpu, &mut || {
            drop(bilinear_backward(&logits_grad, [56, 56]).unwrap())
        }))
    });
}

criterion_group!(benches, conv_benches, matmul_benches, memory_benches);
criterion_main!(benches);
