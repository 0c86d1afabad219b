//! Pretrained backbone weights (`model::pretrained`): a converted file loads
//! bit for bit, under our names or HRNet's with its classification head
//! skipped; a missing, foreign or wrong-shaped tensor, or another width, is
//! an error that names the file and the tensor and leaves the model as it was.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rope_gpu::autograd::Var;
use rope_gpu::model::pretrained::load_backbone;
use rope_gpu::model::{Rope, RopeConfig};
use rope_gpu::nn::Module;
use rope_gpu::{Gpu, Tensor};
use safetensors::tensor::TensorView;
use safetensors::Dtype;

/// Name -> (shape, values), as a safetensors file holds them.
type Tensors = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rope-gpu-pretrained-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn noise(n: usize, seed: u32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(2654435761) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as f32 / u32::MAX as f32 * 2.0 - 1.0
        })
        .collect()
}

/// Every tensor of `model`, downloaded.
fn tensors(model: &Rope) -> Tensors {
    let mut out = Tensors::new();
    model.visit("", &mut |name, entry| {
        let t = entry.tensor();
        out.insert(name, (t.shape().to_vec(), t.to_vec().unwrap()));
    });
    out
}

/// What the converter writes for a backbone shaped as `model`'s: its names,
/// new random values everywhere (positive variances), so that running
/// statistics are checked too.
fn converted(model: &Rope) -> Tensors {
    tensors(model)
        .into_iter()
        .filter(|(name, _)| name.starts_with("backbone."))
        .enumerate()
        .map(|(i, (name, (shape, values)))| {
            let mut v = noise(values.len(), i as u32 + 7);
            if name.ends_with("running_var") {
                v.iter_mut().for_each(|x| *x = 0.5 + x.abs());
            }
            (name, (shape, v))
        })
        .collect()
}

fn write(name: &str, tensors: &Tensors) -> PathBuf {
    let path = temp(name);
    let views = tensors.iter().map(|(name, (shape, values))| {
        let bytes = bytemuck::cast_slice(values);
        (
            name,
            TensorView::new(Dtype::F32, shape.clone(), bytes).unwrap(),
        )
    });
    std::fs::write(&path, safetensors::serialize(views, &None).unwrap()).unwrap();
    path
}

fn tiny(gpu: &Gpu, seed: u64) -> Rope {
    Rope::new(gpu, &RopeConfig::tiny(), seed).unwrap()
}

fn error(model: &Rope, path: &Path) -> String {
    load_backbone(model, path)
        .expect_err("an error")
        .to_string()
}

#[test]
fn a_converted_backbone_loads_bit_for_bit_and_nothing_else_changes() {
    let gpu = Gpu::shared().unwrap();
    let (a, b) = (tiny(&gpu, 1), tiny(&gpu, 2));
    let file = converted(&a);
    let path = write("converted.safetensors", &file);
    let before = tensors(&a);
    let report = load_backbone(&a, &path).unwrap();
    assert_eq!((report.loaded, report.skipped), (file.len(), 0));
    for (name, (shape, values)) in tensors(&a) {
        let expected = file.get(&name).unwrap_or(&before[&name]);
        assert_eq!(shape, expected.0, "{name}");
        assert!(
            values
                .iter()
                .zip(&expected.1)
                .all(|(x, y)| x.to_bits() == y.to_bits()),
            "{name} differs"
        );
    }

    // Two differently seeded models with the same loaded backbone compute the
    // same features, with batch statistics and with the loaded running ones.
    load_backbone(&b, &path).unwrap();
    let input =
        Var::constant(Tensor::from_f32(&gpu, &noise(2 * 3 * 32 * 32, 3), &[2, 3, 32, 32]).unwrap());
    for training in [true, false] {
        let features = |m: &Rope| {
            m.features(&input, training)
                .unwrap()
                .value()
                .to_vec()
                .unwrap()
        };
        assert_eq!(features(&a), features(&b), "training {training}");
    }
}

#[test]
fn hrnet_names_load_and_the_classification_head_is_skipped() {
    let gpu = Gpu::shared().unwrap();
    let model = tiny(&gpu, 1);
    let mut file: Tensors = converted(&model)
        .into_iter()
        .map(|(name, t)| (name.strip_prefix("backbone.").unwrap().to_string(), t))
        .collect();
    let backbone = file.len();
    // cls_hrnet's head, and the last module's fusion into the second branch
    // (tiny's last module is stage2.0), which only the head reads.
    for name in [
        "classifier.weight",
        "incre_modules.0.0.conv1.weight",
        "stage2.0.fuse_layers.1.0.0.0.weight",
    ] {
        file.insert(name.into(), (vec![2], vec![1.0, 2.0]));
    }
    let path = write("hrnet_names.safetensors", &file);
    let report = load_backbone(&model, &path).unwrap();
    assert_eq!((report.loaded, report.skipped), (backbone, 3));
    let loaded = tensors(&model);
    assert_eq!(loaded["backbone.conv1.weight"].1, file["conv1.weight"].1);
}

#[test]
fn a_missing_foreign_or_wrong_shaped_tensor_is_an_error_that_changes_nothing() {
    let gpu = Gpu::shared().unwrap();
    let model = tiny(&gpu, 1);
    let before = tensors(&model);
    let good = converted(&model);
    let name = "backbone.stage2.0.branches.1.0.conv1.weight";

    let mut missing = good.clone();
    missing.remove(name);
    let e = error(&model, &write("missing.safetensors", &missing));
    assert!(
        e.contains("missing.safetensors") && e.contains(&format!("no tensor {name}")),
        "{e}"
    );

    let mut wrong = good.clone();
    wrong.insert(name.into(), (vec![8, 8, 1, 1], vec![0.0; 64]));
    let e = error(&model, &write("wrong.safetensors", &wrong));
    assert!(
        e.contains("wrong.safetensors")
            && e.contains(&format!(
                "{name} is [8, 8, 1, 1], the model expects [8, 8, 3, 3]"
            )),
        "{e}"
    );

    let mut foreign = good.clone();
    foreign.insert("rpn.head.conv.weight".into(), (vec![1], vec![0.0]));
    let e = error(&model, &write("foreign.safetensors", &foreign));
    assert!(
        e.contains("1 tensors the model does not have") && e.contains("rpn.head.conv.weight"),
        "{e}"
    );

    let mut twice = good.clone();
    twice.insert("conv1.weight".into(), good["backbone.conv1.weight"].clone());
    let e = error(&model, &write("twice.safetensors", &twice));
    assert!(e.contains("backbone.conv1.weight twice"), "{e}");

    assert!(tensors(&model) == before, "a failed load changed the model");
}

#[test]
fn a_backbone_of_another_width_is_an_error() {
    let gpu = Gpu::shared().unwrap();
    // As W48 is to W32: the same stem and layer 1, wider branches.
    let mut config = RopeConfig::tiny();
    config.backbone.stages[0].widths = vec![6, 12];
    let wide = Rope::new(&gpu, &config, 1).unwrap();
    let path = write("wide.safetensors", &converted(&wide));
    let e = error(&tiny(&gpu, 1), &path);
    assert!(
        e.contains("wide.safetensors")
            && e.contains(
                "backbone.transition1.0.0.weight is [6, 8, 3, 3], the model expects [4, 8, 3, 3]"
            ),
        "{e}"
    );
}
