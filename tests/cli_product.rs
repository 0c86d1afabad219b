//! The product commands (`infer`, `eval`, `demo`) on one tiny rendered
//! dataset and one tiny, barely trained model made here: the plumbing and the
//! files written, not accuracy. Bad input must exit non-zero with a message
//! naming the problem, never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use serde_json::Value;

const TEST_IMAGES: usize = 3;

struct Fixture {
    root: PathBuf,
    data: PathBuf,
    weights: PathBuf,
}

impl Fixture {
    fn image(&self, id: usize) -> PathBuf {
        self.data.join(format!("test/000001/rgb/{id:06}.png"))
    }

    fn scene_camera(&self) -> PathBuf {
        self.data.join("test/000001/scene_camera.json")
    }

    /// A fresh folder for one test's outputs.
    fn out(&self, name: &str) -> PathBuf {
        let dir = self.root.join(name);
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }
}

fn rope_gpu(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rope-gpu"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn succeeds(args: &[&str]) -> String {
    let out = rope_gpu(args);
    assert!(
        out.status.success(),
        "{args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs a command that must fail cleanly; its stderr must contain every `needle`.
fn fails_naming(args: &[&str], needles: &[&str]) {
    let out = rope_gpu(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: no {needle:?} in:\n{stderr}"
        );
    }
}

fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// `eval` of `weights` on object `obj` of the dataset `data`, quietly.
fn eval_args<'a>(data: &'a Path, obj: &'a str, weights: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "eval",
        "--data",
        s(data),
        "--obj",
        obj,
        "--weights",
        s(weights),
        "--out",
        s(out),
        "--quiet",
    ]
}

/// Renders the built-in elbow's BOP dataset into `out`.
fn synth_elbow(out: &Path, train: &str, test: &str, extra: &[&str]) {
    let mut args = vec![
        "synth",
        "--object",
        "elbow",
        "--out",
        s(out),
        "--train",
        train,
        "--test",
        test,
    ];
    args.extend(extra);
    succeeds(&args);
}

/// The shared dataset (train 4, test 3 images of the elbow) and tiny weights
/// after one training step, made once per test run.
fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = std::env::temp_dir().join(format!("rope-gpu-product-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (data, run) = (root.join("data"), root.join("run"));
        let test = TEST_IMAGES.to_string();
        synth_elbow(&data, "4", &test, &[]);
        succeeds(&[
            "train",
            "--data",
            s(&data),
            "--obj",
            "1",
            "--config",
            "tiny",
            "--steps",
            "1",
            "--out",
            s(&run),
            "--validation-images",
            "1",
            "--crop",
            "320x240",
            "--quiet",
        ]);
        Fixture {
            weights: run.join("weights.safetensors"),
            root,
            data,
        }
    })
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn infer_writes_json_and_an_overlay_per_image() {
    let f = fixture();
    let out = f.out("infer");
    let (a, b) = (f.image(0), f.image(1));
    let model = f.data.join("models/obj_000001.ply");
    let stdout = succeeds(&[
        "infer",
        "--weights",
        s(&f.weights),
        "--image",
        s(&a),
        s(&b),
        "--scene-camera",
        s(&f.scene_camera()),
        "--model",
        s(&model),
        "--out",
        s(&out),
    ]);
    assert_eq!(stdout.lines().count(), 2, "{stdout}");
    let scene_camera = read_json(&f.scene_camera());
    for (id, image) in [(0, &a), (1, &b)] {
        let stem = format!("{id:06}");
        let json = read_json(&out.join(format!("{stem}.json")));
        assert_eq!(json["image"], s(image));
        assert_eq!(json["obj_id"], 1);
        assert_eq!(
            json["camera"]["fx"],
            scene_camera[id.to_string()]["cam_K"][0]
        );
        for stage in ["network", "filter", "pnp", "total"] {
            assert!(json["timings_ms"][stage].as_f64().unwrap() >= 0.0, "{json}");
        }
        let status = json["status"].as_str().unwrap();
        assert!(["ok", "no_detection", "no_valid_pose"].contains(&status));
        if status == "no_detection" {
            assert!(json["detection"].is_null() && json["pose"].is_null());
        } else {
            assert_eq!(json["detection"]["bbox"].as_array().unwrap().len(), 4);
            let heads = json["landmarks"].as_array().unwrap();
            assert_eq!(heads.len(), 2, "the full model's heads 1 and 2");
            assert!(heads.iter().all(|h| h.as_array().unwrap().len() == 11));
            let spreads = json["spreads"].as_array().unwrap();
            assert_eq!(spreads.len(), 2, "a spread per head and landmark");
            for spread in spreads.iter().flat_map(|h| h.as_array().unwrap()) {
                let [xx, _, yy] = [0, 1, 2].map(|k| spread[k].as_f64().unwrap());
                assert!(xx >= 0.0 && yy >= 0.0, "{spread}");
            }
            assert!(!json["kept"].as_array().unwrap().is_empty());
        }
        if status == "ok" {
            let pose = &json["pose"];
            assert_eq!(pose["rotation"].as_array().unwrap().len(), 9);
            assert_eq!(pose["translation"].as_array().unwrap().len(), 3);
            assert!(pose["translation"][2].as_f64().unwrap() > 0.0);
            assert!(pose["inlier_count"].as_u64().unwrap() >= 4);
        } else {
            assert!(json["pose"].is_null());
        }
        assert_eq!(json["method"], "spec");
        let overlay = image::open(out.join(format!("{stem}_overlay.png"))).unwrap();
        let input = image::open(image).unwrap();
        assert_eq!(
            (overlay.width(), overlay.height()),
            (input.width(), input.height())
        );
    }
    // An explicit camera is the one recorded.
    let out = f.out("infer-camera");
    succeeds(&[
        "infer",
        "--weights",
        s(&f.weights),
        "--image",
        s(&a),
        "--camera",
        "600,610.5,320,240",
        "--out",
        s(&out),
    ]);
    let json = read_json(&out.join("000000.json"));
    assert_eq!(json["camera"]["fy"], 610.5);
    assert_eq!(json["camera"]["cx"], 320.0);
}

#[test]
fn eval_writes_the_report_and_one_bop_row_per_posed_image() {
    let f = fixture();
    let out = f.out("eval");
    let mut args = eval_args(&f.data, "1", &f.weights, &out);
    args.extend(["--overlays", "1"]);
    let stdout = succeeds(&args);
    assert!(
        stdout.contains("ADD(-S)") && stdout.contains("filtered"),
        "{stdout}"
    );
    let json = read_json(&out.join("eval.json"));
    assert_eq!(json["images"], TEST_IMAGES);
    assert_eq!(json["summary"]["objects"][0]["images"], TEST_IMAGES);
    let scores = &json["summary"]["objects"][0]["scores"];
    for metric in [
        "add_or_add_s",
        "add_s",
        "auc_add_or_add_s",
        "projection_2d",
        "rotation_translation",
    ] {
        assert!(scores[metric].is_number(), "{metric}: {json}");
    }
    let sources = json["landmark_sources"].as_array().unwrap();
    assert_eq!(sources.len(), 4, "head 1, head 2, filtered, weighted");
    assert_eq!(json["pose_method"], "spec");
    for key in ["detected_percent", "valid_pose_percent"] {
        assert!(json[key].is_number());
    }
    assert!(json["timings_ms"]["network"].as_f64().unwrap() > 0.0);
    // Each image's error, null as a failure, gives the summary's AUC again.
    let per_image = json["per_image"].as_array().unwrap();
    let ids: Vec<(u64, u64)> = per_image
        .iter()
        .map(|e| {
            (
                e["scene_id"].as_u64().unwrap(),
                e["im_id"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        ids,
        (0..TEST_IMAGES as u64).map(|i| (1, i)).collect::<Vec<_>>()
    );
    let errors: Vec<f64> = per_image
        .iter()
        .map(|e| e["add_or_add_s_mm"].as_f64().unwrap_or(f64::INFINITY))
        .collect();
    let config = &json["summary"]["config"];
    let auc = rope_gpu::eval::auc(
        &errors,
        config["auc_max_mm"].as_f64().unwrap(),
        config["auc_steps"].as_u64().unwrap() as usize,
    );
    assert_eq!(auc, scores["auc_add_or_add_s"].as_f64().unwrap());

    let csv = std::fs::read_to_string(out.join("results_bop.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(rope_gpu::eval::BOP_CSV_HEADER),
        "header first"
    );
    let rows: Vec<&str> = lines.collect();
    // Images without a pose have no row (BOP counts a missing row as a failure).
    let posed = json["valid_pose_percent"].as_f64().unwrap() * TEST_IMAGES as f64 / 100.0;
    assert_eq!(rows.len(), posed.round() as usize);
    let mut ids: Vec<&str> = rows.iter().map(|r| r.split(',').nth(1).unwrap()).collect();
    ids.dedup();
    assert_eq!(ids.len(), rows.len(), "one row per image");
    // An image has a finite error exactly when it has a pose.
    for (image, error) in errors.iter().enumerate() {
        let posed = ids.contains(&image.to_string().as_str());
        assert_eq!(error.is_finite(), posed, "image {image}: {error}");
    }
    assert!(rope_gpu::eval::read_bop_csv(&out.join("results_bop.csv")).is_ok());
    assert_eq!(std::fs::read_dir(out.join("overlays")).unwrap().count(), 1);

    // The other method's pose is the one evaluated, and its row is the summary's.
    let out = f.out("eval-uncertainty");
    let mut args = eval_args(&f.data, "1", &f.weights, &out);
    args.extend(["--pose", "uncertainty"]);
    succeeds(&args);
    let weighted = read_json(&out.join("eval.json"));
    assert_eq!(weighted["pose_method"], "uncertainty");
    assert_eq!(
        weighted["summary"]["objects"][0]["scores"]["add_or_add_s"],
        sources[3]["add_or_add_s"]
    );
    assert_eq!(weighted["landmark_sources"], json["landmark_sources"]);
}

#[test]
fn eval_keeps_only_the_visible_fractions_asked_for() {
    let f = fixture();
    let data = f.out("visib-data");
    synth_elbow(&data, "0", "6", &["--occluded"]);
    let info = read_json(&data.join("test/000001/scene_gt_info.json"));
    let mut fractions: Vec<f64> = info
        .as_object()
        .unwrap()
        .values()
        .map(|gts| gts[0]["visib_fract"].as_f64().unwrap())
        .collect();
    fractions.sort_by(f64::total_cmp);
    // From the lowest fraction to the middle one: some images in, some out.
    let (low, middle) = (fractions[0], fractions[fractions.len() / 2]);
    let expected = fractions.iter().filter(|&&v| v <= middle).count();
    assert!(expected < fractions.len(), "{fractions:?}");
    let range = format!("{low}-{middle}");
    let out = f.out("visib");
    let mut args = eval_args(&data, "1", &f.weights, &out);
    args.extend(["--visib", &range]);
    let stdout = succeeds(&args);
    assert!(
        stdout.contains(&format!("{expected} images with visib_fract {range}")),
        "{stdout}"
    );
    let json = read_json(&out.join("eval.json"));
    assert_eq!(json["images"], expected);
    assert_eq!(json["visib_fract"], serde_json::json!([low, middle]));

    // The fixture's test images are whole, so an occluded range leaves none.
    let mut args = eval_args(&f.data, "1", &f.weights, &out);
    args.extend(["--visib", "0.3-0.8"]);
    fails_naming(&args, &["no images of object 1", "visib_fract 0.3-0.8"]);
    for (range, problem) in [
        ("0.3", "no '-' between the lowest and the highest"),
        ("0.3-1.5", "'1.5' is not a fraction from 0 to 1"),
        (
            "0.8-0.3",
            "the lowest fraction 0.8 is above the highest 0.3",
        ),
    ] {
        let mut args = eval_args(&f.data, "1", &f.weights, &out);
        args.extend(["--visib", range]);
        fails_naming(&args, &["--visib", problem]);
    }
}

#[test]
fn demo_renders_and_evaluates_both_sets() {
    let f = fixture();
    let out = f.out("demo");
    let stdout = succeeds(&[
        "demo",
        "--weights",
        s(&f.weights),
        "--images",
        "2",
        "--overlays",
        "1",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert!(
        stdout.contains("== elbow clean ==") && stdout.contains("== elbow occluded =="),
        "{stdout}"
    );
    for set in ["clean", "occluded"] {
        assert_eq!(
            read_json(&out.join(format!("eval_{set}/eval.json")))["images"],
            2
        );
        assert!(out.join(format!("eval_{set}/results_bop.csv")).is_file());
        assert!(out
            .join(format!("overlays/{set}_000001_000000.png"))
            .is_file());
    }
}

#[test]
fn demo_without_weights_says_which_file_and_how_to_train() {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("weights/vase.safetensors");
    if shipped.exists() {
        return; // shipped weights: nothing missing to report
    }
    let dir = fixture().out("no-weights");
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rope-gpu"))
        .args(["demo", "--object", "vase", "--out", s(&dir.join("demo"))])
        .current_dir(&dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("vase.safetensors") && stderr.contains("rope-gpu train"),
        "{stderr}"
    );
}

/// A safetensors file holding `tensors` with `metadata`.
fn write_safetensors(
    path: &Path,
    tensors: Vec<(String, safetensors::tensor::TensorView<'_>)>,
    metadata: std::collections::HashMap<String, String>,
) {
    let bytes = safetensors::tensor::serialize(tensors, &Some(metadata)).unwrap();
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn bad_input_is_a_clear_error() {
    let f = fixture();
    let dir = f.out("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out");
    let image = f.image(0);
    let infer = |weights: &Path, image: &Path, extra: &[&str], needles: &[&str]| {
        let mut args = vec![
            "infer",
            "--weights",
            s(weights),
            "--image",
            s(image),
            "--out",
            s(&out),
        ];
        args.extend(extra);
        fails_naming(&args, needles);
    };

    let missing = dir.join("no-such-image.png");
    infer(&f.weights, &missing, &[], &["no-such-image.png"]);

    let corrupt = dir.join("corrupt.png");
    std::fs::write(&corrupt, b"this is not a png").unwrap();
    infer(&f.weights, &corrupt, &[], &["corrupt.png", "bad image"]);

    infer(
        &f.weights,
        &image,
        &["--camera", "1,2,x"],
        &["--camera", "'x' is not a number"],
    );
    infer(&f.weights, &image, &["--camera", "1,2,3"], &["expected 4"]);

    let other_image = dir.join("000077.png");
    std::fs::copy(&image, &other_image).unwrap();
    let scene_camera = f.scene_camera();
    infer(
        &f.weights,
        &other_image,
        &["--scene-camera", s(&scene_camera)],
        &["scene_camera.json", "no entry for image 77"],
    );

    let bytes = std::fs::read(&f.weights).unwrap();
    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    infer(&truncated, &image, &[], &["truncated.safetensors"]);

    // A safetensors file that is not a rope-gpu model at all.
    let foreign = dir.join("foreign.safetensors");
    let one = 1.0f32.to_le_bytes();
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![1], &one);
    write_safetensors(
        &foreign,
        vec![("weight".into(), view.unwrap())],
        [("format".to_string(), "pt".to_string())].into(),
    );
    infer(
        &foreign,
        &image,
        &[],
        &["foreign.safetensors", "not a rope-gpu weights file"],
    );
    // ... nor a config to train as
    let train_fails = |flag: &str, value: &str, needles: &[&str]| {
        fails_naming(
            &[
                "train",
                "--data",
                s(&f.data),
                "--obj",
                "1",
                flag,
                value,
                "--out",
                s(&out),
            ],
            needles,
        )
    };
    train_fails(
        "--config",
        s(&foreign),
        &["foreign.safetensors", "not a rope-gpu weights file"],
    );
    // ... and a crop that is no size
    for (crop, problem) in [
        ("320", "no 'x' between the width and the height"),
        ("320x0", "the height must be at least 1 pixel"),
        ("wide x240", "the width 'wide' is not a whole number"),
    ] {
        train_fails("--crop", crop, &["--crop", problem]);
    }

    // The tiny model's tensors under another config's name.
    let parsed = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut metadata = header.metadata().clone().unwrap();
    metadata.insert(
        "rope_config".into(),
        rope_gpu::model::RopeConfig::cpu().to_json(),
    );
    let other_config = dir.join("other-config.safetensors");
    write_safetensors(&other_config, parsed.tensors(), metadata);
    infer(
        &other_config,
        &image,
        &[],
        &["other-config.safetensors", "the model expects"],
    );

    fails_naming(
        &eval_args(&f.data, "99", &f.weights, &out),
        &["models_info.json", "object 99 is not in the dataset"],
    );

    // Weights of another object under the same id: the elbow's on the
    // built-in mug, and on a dataset whose object 1 is another size.
    fails_naming(
        &[
            "demo",
            "--object",
            "mug",
            "--weights",
            s(&f.weights),
            "--out",
            s(&out),
            "--quiet",
        ],
        &[
            "weights.safetensors",
            "the built-in mug",
            "weights of another object",
        ],
    );
    let other_object = dir.join("other-object");
    std::fs::create_dir_all(other_object.join("models")).unwrap();
    std::fs::write(
        other_object.join("models/models_info.json"),
        r#"{"1": {"diameter": 100.0}}"#,
    )
    .unwrap();
    fails_naming(
        &eval_args(&other_object, "1", &f.weights, &out),
        &["models_info.json", "100.0 mm", "weights of another object"],
    );
}
