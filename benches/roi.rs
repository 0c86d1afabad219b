//! RoIAlign and bicubic resize at ROPE's shapes, in GB/s: criterion's "B/s"
//! counts each input and output tensor once (the least traffic the op needs),
//! next to a plain copy measured in the same run.
//!
//!     cargo bench --bench roi

use std::time::Duration;

mod common;
use common::*;

use criterion::{criterion_group, criterion_main, Criterion, SamplingMode, Throughput};
use rope_gpu::ops::bicubic::bicubic;
use rope_gpu::ops::roi_align::{roi_align, roi_align_backward, roi_boxes, RoiAlignSpec};

fn roi_benches(c: &mut Criterion) {
    let gpu = gpu();
    let mut g = c.benchmark_group("roi GB/s");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1));
    copy_reference(&mut g, &gpu);

    // ROPE's keypoint heads: 128 RoIs of 32 to 256 pixels in a 640 x 480
    // image, 28 x 28 aligned bins from the 1/4-scale 32-channel map
    let features = random(&gpu, &[1, 32, 120, 160], 1);
    let u = uniform(128 * 4, 2);
    let boxes: Vec<[f32; 5]> = u
        .chunks(4)
        .map(|v| {
            let (w, h) = (32.0 + 224.0 * v[2], 32.0 + 224.0 * v[3]);
            let (x, y) = (v[0] * (640.0 - w), v[1] * (480.0 - h));
            [0.0, x, y, x + w, y + h]
        })
        .collect();
    let boxes = roi_boxes(&gpu, &boxes, 1).unwrap();
    let spec = RoiAlignSpec {
        output: [28, 28],
        spatial_scale: 0.25,
        sampling_ratio: 2,
        aligned: true,
    };
    let pooled = 128 * 32 * 28 * 28;
    let bytes = 4 * (features.numel() + boxes.numel() + pooled) as u64;
    let dy = random(&gpu, &[128, 32, 28, 28], 3);
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function(
        "roi_align 28x28 aligned, 128 RoIs of [1,32,120,160] forward",
        |b| {
            b.iter_custom(timed(&gpu, &mut || {
                drop(roi_align(&features, &boxes, &spec).unwrap())
            }))
        },
    );
    g.bench_function(
        "roi_align 28x28 aligned, 128 RoIs of [1,32,120,160] backward",
        |b| {
            b.iter_custom(timed(&gpu, &mut || {
                drop(roi_align_backward(&dy, &boxes, [1, 32, 120, 160], &spec).unwrap())
            }))
        },
    );

    // ROPE's inference heatmaps: 2 RoIs x 11 landmarks, 112 -> 150 x 130
    let maps = random(&gpu, &[2, 11, 112, 112], 4);
    g.throughput(Throughput::Bytes(4 * (22 * 112 * 112 + 22 * 150 * 130)));
    g.bench_function("bicubic [2,11,112,112] -> 150x130", |b| {
        b.iter_custom(timed(&gpu, &mut || {
            drop(bicubic(&maps, [150, 130]).unwrap())
        }))
    });
    g.finish();
}

criterion_group!(benches, roi_benches);
criterion_main!(benches);
