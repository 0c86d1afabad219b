//! The runtime: shader validation, poisoning, batching and errors.

use crate::common::*;
use rope_gpu::gpu::reflect;
use rope_gpu::shaders::ALL;
use rope_gpu::{Error, Tensor};

#[test]
fn every_shader_parses_and_validates_with_naga() {
    assert!(ALL.len() >= 8);
    for shader in ALL {
        let entries = reflect(shader).unwrap_or_else(|e| panic!("{e}"));
        assert!(!entries.is_empty(), "{} has no entry point", shader.name);
    }
}

#[test]
fn shader_directory_and_registry_agree() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            e.unwrap()
                .path()
                .file_stem()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    files.sort();
    let mut registered: Vec<String> = ALL
        .iter()
        .flat_map(|s| [Some(s.name), s.prelude])
        .flatten()
        .map(str::to_string)
        .collect();
    registered.sort();
    registered.dedup();
    assert_eq!(
        files, registered,
        "every shaders/*.wgsl is registered (or a prelude) in src/shaders.rs"
    );
}

#[test]
fn poisoned_buffers_read_back_as_nan() {
    let gpu = gpu();
    let t = Tensor::empty(&gpu, "test", &[3, 5], rope_gpu::DType::F32).unwrap();
    assert!(t.to_vec().unwrap().iter().all(|v| v.is_nan()));
}

#[test]
fn many_ops_share_a_few_submissions() {
    // a device of its own, so other tests' submissions do not count
    let gpu = rope_gpu::Gpu::new().unwrap();
    let x = upload(&gpu, &[1.0; 1000], &[1000]);
    gpu.synchronize().unwrap();
    let (d0, s0) = gpu.dispatch_counts();
    let mut y = x.clone();
    for _ in 0..100 {
        y = rope_gpu::ops::elementwise::scale_shift(&y, 1.0, 1.0).unwrap();
    }
    let v = y.to_vec().unwrap();
    assert_eq!(v[999], 101.0);
    let (d1, s1) = gpu.dispatch_counts();
    assert_eq!(d1 - d0, 100);
    assert_eq!(
        s1 - s0,
        1,
        "100 dispatches and a readback in one submission"
    );
}

#[test]
fn oversized_tensors_are_refused_before_reaching_the_gpu() {
    let gpu = gpu();
    let limit = gpu.max_binding_bytes();
    let elements = (limit / 4 + 1) as usize;
    match Tensor::empty(&gpu, "huge", &[elements], rope_gpu::DType::F32) {
        Err(Error::TooLarge { op: "huge", .. }) => {}
        other => panic!("expected TooLarge, got {other:?}"),
    }
}

#[test]
fn dtype_mismatch_is_an_error() {
    let gpu = gpu();
    let t = Tensor::from_u32(&gpu, &[1, 2, 3], &[3]).unwrap();
    assert_eq!(t.to_vec_u32().unwrap(), vec![1, 2, 3]);
    assert!(t.to_vec().unwrap_err().to_string().contains("expected F32"));
    assert!(rope_gpu::ops::elementwise::relu(&t).is_err());
}

#[test]
fn lavapipe_runs_the_subgroup_kernels_and_the_portable_device_does_not() {
    let [fast, portable] = gpus();
    if fast.info().info.name.contains("llvmpipe") {
        assert!(fast.subgroup8(), "lavapipe has 8-lane subgroups");
    }
    assert!(!portable.subgroup8());
}
