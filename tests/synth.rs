//! Synthetic datasets: rendered, written as BOP, read back by the BOP reader.

use std::process::Command;

use rope_gpu::data::bop::{BopDataset, Filter};
use rope_gpu::data::builtin::builtin;
use rope_gpu::data::camera::project;
use rope_gpu::data::synth::{synthesize, Background, SynthConfig, SynthObject};
use rope_gpu::Gpu;

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rope-gpu-synth-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn a_synthetic_dataset_reads_back_with_its_poses_masks_and_occlusion() {
    let gpu = Gpu::shared().unwrap();
    let object = builtin("mug").unwrap();
    let out = temp("mug");
    let cfg = SynthConfig {
        train: 4,
        test: 5,
        occluded_test: true,
        background: Background::Procedural,
        seed: 3,
        ..SynthConfig::default()
    };
    synthesize(
        &gpu,
        &SynthObject {
            obj_id: 1,
            mesh: &object.mesh,
            info: &object.info,
        },
        &out,
        &cfg,
    )
    .unwrap();
    let data = BopDataset::open(&out).unwrap();
    assert_eq!(data.models_info()[&1].diameter, object.info.diameter);
    let train = data.split("train", &Filter::default()).unwrap();
    let test = data.split("test", &Filter::default()).unwrap();
    assert_eq!((train.images.len(), test.images.len()), (4, 5));
    for image in &train.images {
        // render -> write -> read: the model's vertices, projected with the GT
        // pose read back, fall on the mask read back
        let mask = image.load_mask(0, false).unwrap();
        let pose = image.annotations[0].pose;
        let on_mask = object
            .mesh
            .positions
            .iter()
            .filter(|p| {
                let [u, v] = project(&image.k, &pose, p.map(f64::from));
                let (x, y) = (u.round() as i64, v.round() as i64);
                (-1..=1).any(|dy: i64| {
                    (-1..=1).any(|dx: i64| {
                        let (px, py) = (x + dx, y + dy);
                        (0..640).contains(&px)
                            && (0..480).contains(&py)
                            && mask.get_pixel(px as u32, py as u32)[0] > 0
                    })
                })
            })
            .count();
        assert!(
            on_mask as f64 >= 0.99 * object.mesh.positions.len() as f64,
            "{on_mask} of {} vertices on the mask",
            object.mesh.positions.len()
        );
        let info = image.annotations[0].info.as_ref().unwrap();
        assert!(
            info.visib_fract > 0.999,
            "nothing occludes training images: {}",
            info.visib_fract
        );
        assert!(
            image
                .load_mask(0, false)
                .unwrap()
                .pixels()
                .filter(|p| p[0] > 0)
                .count()
                > 300
        );
        let t = image.annotations[0].pose.translation;
        assert!((500.0..=1000.0).contains(&t.z));
    }
    let fractions: Vec<f64> = test
        .images
        .iter()
        .map(|i| i.annotations[0].info.as_ref().unwrap().visib_fract)
        .collect();
    let in_range = fractions
        .iter()
        .filter(|f| (0.3..=0.8).contains(*f))
        .count();
    assert!(
        in_range >= 4,
        "occluded test images should be 30-80% visible: {fractions:?}"
    );
    let rgb = test.images[0].load_rgb().unwrap();
    assert_eq!(rgb.dimensions(), (640, 480));
    // the same seed makes the same dataset
    let again = temp("mug-again");
    synthesize(
        &gpu,
        &SynthObject {
            obj_id: 1,
            mesh: &object.mesh,
            info: &object.info,
        },
        &again,
        &cfg,
    )
    .unwrap();
    let a = std::fs::read(out.join("test/000001/scene_gt.json")).unwrap();
    let b = std::fs::read(again.join("test/000001/scene_gt.json")).unwrap();
    assert_eq!(a, b);
}

#[test]
fn the_synth_command_writes_a_dataset_and_refuses_unknown_objects() {
    let out = temp("cli");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_rope-gpu"))
            .arg("synth")
            .args(args)
            .output()
            .unwrap()
    };
    let ok = run(&[
        "--object",
        "elbow",
        "--out",
        out.to_str().unwrap(),
        "--train",
        "2",
        "--test",
        "1",
        "--occluded",
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(
        out.join("train/000001/scene_gt.json").exists()
            && out.join("models/models_info.json").exists()
    );
    let bad = run(&["--object", "teapot", "--out", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && stderr.contains("teapot") && stderr.contains("elbow"),
        "{stderr}"
    );
}

#[test]
fn a_fraction_of_the_training_images_can_have_occluders() {
    let gpu = Gpu::shared().unwrap();
    let object = builtin("elbow").unwrap();
    let object = SynthObject {
        obj_id: 1,
        mesh: &object.mesh,
        info: &object.info,
    };
    let fractions = |occluded_train: f64, name: &str| -> Vec<f64> {
        let out = temp(name);
        let cfg = SynthConfig {
            train: 8,
            test: 0,
            occluded_train,
            seed: 5,
            ..SynthConfig::default()
        };
        synthesize(&gpu, &object, &out, &cfg).unwrap();
        let data = BopDataset::open(&out).unwrap();
        let train = data.split("train", &Filter::default()).unwrap();
        train
            .images
            .iter()
            .map(|i| i.annotations[0].info.as_ref().unwrap().visib_fract)
            .collect()
    };
    let all = fractions(1.0, "occluded-all");
    let in_range = all.iter().filter(|f| (0.3..=0.8).contains(*f)).count();
    assert!(
        in_range >= 7,
        "every image occluded, 30-80% visible: {all:?}"
    );
    let half = fractions(0.5, "occluded-half");
    let clear = half.iter().filter(|f| **f > 0.999).count();
    assert!(
        (2..=6).contains(&clear),
        "about half the images occluded: {half:?}"
    );
    let bad = SynthConfig {
        occluded_train: 1.5,
        ..SynthConfig::default()
    };
    let out = temp("occluded-bad");
    let err = synthesize(&gpu, &object, &out, &bad).unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains("1.5") && message.contains(&out.display().to_string()),
        "{message}"
    );
}
