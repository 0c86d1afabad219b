//! Throughput of ROPE's heatmap losses, soft-argmax and optimiser at the real
//! shapes, in GB/s of the tensor bytes each op must read and write (criterion's
//! "elem/s" counts bytes), next to a plain copy measured in the same run.
//!
//!     cargo bench --bench losses [-- <filter>]

use std::time::Duration;

mod common;
use common::*;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode, Throughput};
use rope_gpu::autograd::Var;
use rope_gpu::ops::optim::{adam_update, AdamConfig};
use rope_gpu::ops::{jsd, soft_argmax, softmax};
use rope_gpu::Tensor;

fn loss_benches(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("losses GB/s");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .measurement_time(Duration::from_secs(6))
        .warm_up_time(Duration::from_secs(1));

    copy_reference(&mut g, &gpu);

    // ROPE's keypoint head: 128 RoIs x 11 landmarks of 112 x 112 logits
    let shape = [128, 11, 112, 112];
    let bytes = (shape.iter().product::<usize>() * 4) as u64;
    let logits = filled(&gpu, &shape, 1, |u| u * 16.0 - 8.0);
    // a target distribution per map (its exact shape does not change the cost)
    let targets = softmax::channel_softmax(&filled(&gpu, &shape, 2, |u| u)).unwrap();
    let mask = Tensor::from_u32(&gpu, &[1; 128 * 11], &[128 * 11]).unwrap();
    g.throughput(Throughput::Bytes(2 * bytes));
    g.bench_function("channel softmax forward 128x11x112x112", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(softmax::channel_softmax(&logits).unwrap())
        }))
    });
    // forward reads logits and targets, backward those and writes the gradient
    g.throughput(Throughput::Bytes(5 * bytes));
    g.bench_function("softmax + JSD forward+backward 128x11x112x112", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            let v = Var::param(logits.clone());
            v.jsd_loss(&targets, &mask).unwrap().backward().unwrap();
        }))
    });
    g.throughput(Throughput::Bytes(2 * bytes));
    g.bench_function("JSD forward 128x11x112x112", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(jsd::jsd_loss(&logits, &targets, &mask).unwrap())
        }))
    });

    // inference: two heads of 11 maps
    let small = filled(&gpu, &[2, 11, 112, 112], 3, |u| u * 16.0 - 8.0);
    let small_bytes = (small.numel() * 4) as u64;
    // forward reads the logits, backward reads them and writes the gradient
    g.throughput(Throughput::Bytes(3 * small_bytes));
    g.bench_function("soft-argmax forward+backward 2x11x112x112", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            let v = Var::param(small.clone());
            let y = v.soft_argmax().unwrap();
            let ones = Tensor::full(&gpu, y.shape(), 1.0).unwrap();
            y.backward_with(ones).unwrap();
        }))
    });
    g.throughput(Throughput::Bytes(small_bytes));
    g.bench_function("soft-argmax forward 2x11x112x112", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(soft_argmax::soft_argmax(&small).unwrap())
        }))
    });

    // inference's box-sized maps (a 141 px box takes the scalar entry points);
    // the spread is counted by the logits it must read, once
    let boxed = filled(&gpu, &[2, 11, 141, 141], 4, |u| u * 16.0 - 8.0);
    let coords = soft_argmax::soft_argmax(&boxed).unwrap();
    g.throughput(Throughput::Bytes((boxed.numel() * 4) as u64));
    g.bench_function("soft-argmax forward 2x11x141x141", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(soft_argmax::soft_argmax(&boxed).unwrap())
        }))
    });
    g.bench_function("soft-argmax spread 2x11x141x141", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(soft_argmax::soft_argmax_spread(&boxed, &coords).unwrap())
        }))
    });

    // 30 M parameters as three tensors; reads param, grad, m, v, writes three
    let tensors: Vec<[Tensor; 4]> = (0..3)
        .map(|i| [0, 1, 2, 3].map(|k| filled(&gpu, &[10_000_000], 10 * i + k, |u| u)))
        .collect();
    g.throughput(Throughput::Bytes(30_000_000 * 28));
    let config = AdamConfig::default();
    let mut step = 0;
    g.bench_function("Adam 30 M parameters", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            step += 1;
            for [p, grad, m, v] in &tensors {
                adam_update(p, grad, m, v, &config, 2e-4, step).unwrap();
            }
        }))
    });
    g.finish();
}

criterion_group!(benches, loss_benches);
criterion_main!(benches);
