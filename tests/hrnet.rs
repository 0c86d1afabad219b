//! The HRNet backbone: output shape, torch state-dict names and size of W32,
//! and a whole-network gradient check against central finite differences.

use rope_gpu::autograd::Var;
use rope_gpu::model::{Hrnet, HrnetConfig, StageConfig};
use rope_gpu::nn::{InitRng, Module};
use rope_gpu::{Gpu, Tensor};

fn tiny() -> HrnetConfig {
    let stage = |widths: &[usize]| StageConfig {
        modules: 1,
        blocks: 1,
        widths: widths.to_vec(),
    };
    HrnetConfig {
        stem_width: 8,
        layer1_blocks: 1,
        layer1_planes: 4,
        stages: vec![stage(&[4, 8]), stage(&[4, 8, 12])],
    }
}

fn noise(n: usize, seed: u32, scale: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2654435761) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            ((s as f32 / u32::MAX as f32) * 2.0 - 1.0) * scale
        })
        .collect()
}

#[test]
fn the_output_is_the_stride_4_branch() {
    let gpu = Gpu::shared().unwrap();
    let net = Hrnet::new(&gpu, &tiny(), &mut InitRng::new(1)).unwrap();
    let x = Var::constant(
        Tensor::from_f32(&gpu, &noise(2 * 3 * 32 * 64, 1, 1.0), &[2, 3, 32, 64]).unwrap(),
    );
    let y = net.forward(&x, true).unwrap();
    assert_eq!(y.shape(), [2, 4, 8, 16]);
    assert!(y.value().to_vec().unwrap().iter().all(|v| v.is_finite()));
}

#[test]
fn w32_has_torchs_names_and_size() {
    let gpu = Gpu::shared().unwrap();
    let net = Hrnet::new(&gpu, &HrnetConfig::w32(), &mut InitRng::new(1)).unwrap();
    let params = net.parameters();
    let count: usize = params.iter().map(|(_, v)| v.value().numel()).sum();
    // pose HRNet-W32 has 28.5 M parameters with its 1x1 final layer (32 x 17 + 17)
    assert!(
        (28_400_000..28_600_000).contains(&count),
        "{count} parameters"
    );
    let names: Vec<&str> = params.iter().map(|(n, _)| n.as_str()).collect();
    for name in [
        "conv1.weight",
        "bn2.bias",
        "layer1.0.downsample.0.weight",
        "layer1.3.conv3.weight",
        "transition1.0.0.weight",
        "transition1.1.0.0.weight",
        "transition3.3.0.1.weight",
        "stage2.0.branches.0.0.conv1.weight",
        "stage3.3.fuse_layers.0.2.0.weight",
        "stage3.0.fuse_layers.2.0.1.0.weight",
        "stage4.2.branches.3.3.bn2.weight",
    ] {
        assert!(names.contains(&name), "no {name}");
    }
    assert!(
        !names
            .iter()
            .any(|n| n.starts_with("stage4.2.fuse_layers.1")),
        "the last module outputs one branch"
    );
}

#[test]
fn gradients_match_finite_differences_through_the_whole_network() {
    let gpu = Gpu::shared().unwrap();
    let net = Hrnet::new(&gpu, &tiny(), &mut InitRng::new(2)).unwrap();
    // larger weights than HRNet's std 0.001, so f32 differences are well above rounding
    for (i, (_, p)) in net.parameters().iter().enumerate() {
        let t = p.value();
        if t.shape().len() == 4 {
            t.write_f32(&noise(t.numel(), 100 + i as u32, 0.4)).unwrap();
        }
    }
    let x = Var::constant(
        Tensor::from_f32(&gpu, &noise(2 * 3 * 32 * 32, 3, 1.0), &[2, 3, 32, 32]).unwrap(),
    );
    let probe = Var::constant(
        Tensor::from_f32(&gpu, &noise(2 * 4 * 8 * 8, 4, 1.0), &[2, 4, 8, 8]).unwrap(),
    );
    let loss = |net: &Hrnet| -> f64 {
        net.forward(&x, true)
            .unwrap()
            .mul(&probe)
            .unwrap()
            .sum()
            .unwrap()
            .value()
            .item()
            .unwrap() as f64
    };
    net.forward(&x, true)
        .unwrap()
        .mul(&probe)
        .unwrap()
        .sum()
        .unwrap()
        .backward()
        .unwrap();
    let params = net.parameters();
    let checked = [
        // (name, tolerance). Every ReLU downstream of the stem adds kinks, so
        // finite differences for the earliest layers converge slowly (conv1:
        // 10% off at h = 1e-3, 6% at 3e-4) while later parts agree to about
        // 1e-4; the kernels' own gradients are checked tightly in kernels_test.
        ("conv1.weight", 0.1),
        ("bn1.weight", 0.1),
        ("layer1.0.conv2.weight", 0.1),
        ("transition1.1.0.0.weight", 0.1),
        ("stage2.0.branches.1.0.conv1.weight", 5e-3),
        ("stage2.0.fuse_layers.0.1.0.weight", 5e-3),
        ("stage2.0.fuse_layers.1.0.0.0.weight", 5e-3),
        ("transition2.2.0.0.weight", 5e-3),
        ("stage3.0.branches.0.0.bn2.bias", 5e-3),
    ];
    // directional derivatives along a random direction per tensor: summed over
    // all its elements, the change stands well above f32 rounding of the loss
    for (k, (name, tolerance)) in checked.iter().enumerate() {
        let p = &params
            .iter()
            .find(|(n, _)| n == *name)
            .unwrap_or_else(|| panic!("no {name}"))
            .1;
        let grad = p.grad().as_ref().unwrap().to_vec().unwrap();
        let original = p.value().to_vec().unwrap();
        let direction = noise(original.len(), 500 + k as u32, 1.0);
        let analytic: f64 = grad
            .iter()
            .zip(&direction)
            .map(|(g, d)| (g * d) as f64)
            .sum();
        let h = 3e-4f32;
        let moved = |sign: f32| -> Vec<f32> {
            original
                .iter()
                .zip(&direction)
                .map(|(w, d)| w + sign * h * d)
                .collect()
        };
        p.value().write_f32(&moved(1.0)).unwrap();
        let up = loss(&net);
        p.value().write_f32(&moved(-1.0)).unwrap();
        let down = loss(&net);
        p.value().write_f32(&original).unwrap();
        let numeric = (up - down) / (2.0 * h as f64);
        let err = (analytic - numeric).abs() / numeric.abs().max(analytic.abs());
        assert!(
            err < *tolerance,
            "{name}: analytic {analytic} vs numeric {numeric}"
        );
    }
}
