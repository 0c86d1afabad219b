//! Layers' state-dict names, and safetensors save / load with its errors.

use std::collections::BTreeMap;

use rope_gpu::nn::{join, load, save, BatchNorm2d, Conv2d, Entry, Init, InitRng, Linear, Module};
use rope_gpu::ops::conv2d::ConvSpec;
use rope_gpu::Gpu;

struct Tiny {
    conv: Conv2d,
    bn: BatchNorm2d,
    fc: Linear,
}

impl Tiny {
    fn new(gpu: &Gpu, seed: u64) -> Tiny {
        let mut rng = InitRng::new(seed);
        Tiny {
            conv: Conv2d::new(
                gpu,
                [3, 4],
                3,
                ConvSpec::new(1, 1),
                Init::KaimingNormalFanOut,
                Some(Init::Normal { std: 0.1 }),
                &mut rng,
            )
            .unwrap(),
            bn: BatchNorm2d::new(gpu, 4).unwrap(),
            fc: Linear::new(gpu, 4 * 5 * 5, 7, true, &mut rng).unwrap(),
        }
    }
}

impl Module for Tiny {
    fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
        self.conv.visit(&join(prefix, "conv"), f);
        self.bn.visit(&join(prefix, "bn"), f);
        self.fc.visit(&join(prefix, "fc"), f);
    }
}

fn values(m: &dyn Module) -> BTreeMap<String, Vec<f32>> {
    let mut out = BTreeMap::new();
    m.visit("", &mut |name, e| {
        out.insert(name, e.tensor().to_vec().unwrap());
    });
    out
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rope-gpu-nn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn names_follow_torchs_state_dict() {
    let gpu = Gpu::shared().unwrap();
    let names: Vec<String> = values(&Tiny::new(&gpu, 1)).into_keys().collect();
    let want = [
        "bn.bias",
        "bn.running_mean",
        "bn.running_var",
        "bn.weight",
        "conv.bias",
        "conv.weight",
        "fc.bias",
        "fc.weight",
    ];
    assert_eq!(names, want);
    assert_eq!(
        Tiny::new(&gpu, 1).parameters().len(),
        6,
        "running statistics are not parameters"
    );
}

#[test]
fn save_then_load_restores_every_tensor_and_the_metadata() {
    let gpu = Gpu::shared().unwrap();
    let a = Tiny::new(&gpu, 1);
    let b = Tiny::new(&gpu, 2);
    assert_ne!(values(&a), values(&b));
    let path = temp("tiny.safetensors");
    let meta = BTreeMap::from([("config".to_string(), "{\"width\": 4}".to_string())]);
    save(&path, &a, &meta).unwrap();
    assert!(
        !path.with_extension("safetensors.tmp").exists(),
        "written through a temporary file"
    );
    let state = load(&path).unwrap();
    assert_eq!(state.metadata.get("config"), meta.get("config"));
    state.apply(&b).unwrap();
    assert_eq!(values(&a), values(&b));
}

#[test]
fn bad_files_are_errors_that_name_the_file_and_the_problem() {
    let gpu = Gpu::shared().unwrap();
    let model = Tiny::new(&gpu, 3);
    let path = temp("good.safetensors");
    save(&path, &model, &BTreeMap::new()).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let truncated = temp("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = load(&truncated).err().expect("truncated file").to_string();
    assert!(
        e.contains("truncated.safetensors") && e.contains("not a valid safetensors"),
        "{e}"
    );
    let e = load(&temp("missing.safetensors"))
        .err()
        .expect("missing file")
        .to_string();
    assert!(e.contains("missing.safetensors"), "{e}");
    // a model of another shape
    let mut rng = InitRng::new(0);
    let other = Linear::new(&gpu, 3, 2, true, &mut rng).unwrap();
    struct Fc(Linear);
    impl Module for Fc {
        fn visit<'a>(&'a self, prefix: &str, f: &mut dyn FnMut(String, Entry<'a>)) {
            self.0.visit(&join(prefix, "fc"), f);
        }
    }
    let e = load(&path)
        .unwrap()
        .apply(&Fc(other))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("good.safetensors") && e.contains("fc.") && e.contains("the model expects"),
        "{e}"
    );
    let right = Linear::new(&gpu, 100, 7, true, &mut rng).unwrap();
    let e = load(&path)
        .unwrap()
        .apply(&Fc(right))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("does not have") && e.contains("conv.weight"),
        "{e}"
    );
}
