use std::collections::BTreeMap;

use super::{fixture, noisy_image};
use crate::data::bop::{BopDataset, BopWriter, Filter, Frame, FrameAnnotation, GtInfo};
use crate::data::camera::Pose;
use crate::data::loader::{BopSource, Loader, LoaderConfig, SampleSource};
use crate::data::oba::ObaConfig;

fn small_dataset() -> std::path::PathBuf {
    let root = super::scratch("loader");
    let writer = BopWriter::create(&root).unwrap();
    let scene = writer.scene("train", 1, "png").unwrap();
    for im_id in 0..7 {
        let pose = Pose::new(
            nalgebra::Matrix3::identity(),
            nalgebra::Vector3::new(im_id as f64, 0.0, 1500.0),
        );
        let info = GtInfo {
            bbox_obj: [0; 4],
            bbox_visib: [0; 4],
            px_count_all: 1,
            px_count_valid: 1,
            px_count_visib: 1,
            visib_fract: 1.0,
        };
        let rgb = noisy_image(160, 120, im_id as u64);
        let annotations = vec![FrameAnnotation {
            obj_id: 1,
            pose,
            info,
            mask: None,
            mask_visib: None,
        }];
        scene
            .write_frame(&Frame {
                im_id,
                rgb: &rgb,
                k: [[300.0, 0.0, 80.0], [0.0, 300.0, 60.0], [0.0, 0.0, 1.0]],
                annotations,
            })
            .unwrap();
    }
    scene.finish().unwrap();
    root
}

fn landmarks() -> BTreeMap<u32, Vec<[f64; 3]>> {
    BTreeMap::from([(
        1,
        vec![[-40.0, -30.0, 0.0], [40.0, 30.0, 10.0], [10.0, -20.0, -5.0]],
    )])
}

fn source(root: &std::path::Path) -> BopSource {
    let split = BopDataset::open(root)
        .unwrap()
        .split("train", &Filter::default())
        .unwrap();
    BopSource::new(split, landmarks(), Some(Default::default()), false).unwrap()
}

#[test]
fn batches_are_doubled_and_independent_of_threads() {
    let root = small_dataset();
    let collect = |workers| {
        let config = LoaderConfig {
            batch_size: 3,
            seed: 42,
            workers,
            prefetch: 2,
            ..LoaderConfig::default()
        };
        let loader = Loader::new(source(&root), config).unwrap();
        assert_eq!(loader.batches_per_epoch(), 3);
        loader.epoch(1).map(Result::unwrap).collect::<Vec<_>>()
    };
    let one = collect(1);
    assert_eq!(one, collect(2));
    assert_eq!(one.iter().map(Vec::len).collect::<Vec<_>>(), [6, 6, 2]);
    for batch in &one {
        let n = batch.len() / 2;
        for (clean, copy) in batch[..n].iter().zip(&batch[n..]) {
            assert_eq!(
                (clean.origin, &clean.landmarks_2d, clean.bbox),
                (copy.origin, &copy.landmarks_2d, copy.bbox)
            );
            assert_ne!(clean.image, copy.image);
        }
    }
    // Every instance once per epoch, in a seeded order that changes by epoch.
    let loader = Loader::new(
        source(&root),
        LoaderConfig {
            seed: 42,
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let mut order = loader.order(1);
    assert_ne!(order, loader.order(2));
    order.sort();
    assert_eq!(order, (0..7).collect::<Vec<_>>());
}

#[test]
fn crops_are_cut_before_the_oba_copies() {
    let root = small_dataset();
    let loader = Loader::new(
        source(&root),
        LoaderConfig {
            batch_size: 3,
            crop: Some([96, 80]),
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    for batch in loader.epoch(0).map(Result::unwrap) {
        let n = batch.len() / 2;
        for (clean, copy) in batch[..n].iter().zip(&batch[n..]) {
            assert_eq!(clean.image.dimensions(), (96, 80));
            // the copy blacks out what lies outside the cut image's box
            let [x1, y1, x2, y2] = clean.bbox.map(|v| v as u32);
            let inside = |x, y| (x1..=x2).contains(&x) && (y1..=y2).contains(&y);
            let (mut kept, mut outside) = (0, 0);
            for (x, y, p) in copy.image.enumerate_pixels() {
                if !inside(x, y) {
                    assert_eq!(p.0, [0; 3], "({x}, {y}) outside {:?}", clean.bbox);
                    outside += 1;
                } else if p == clean.image.get_pixel(x, y) {
                    kept += 1;
                }
            }
            assert!(kept > 0 && outside > 0, "{kept} kept, {outside} outside");
        }
    }
}

#[test]
fn oba_off_means_no_copies() {
    let root = small_dataset();
    let config = LoaderConfig {
        batch_size: 4,
        oba: ObaConfig::disabled(),
        shuffle: false,
        ..LoaderConfig::default()
    };
    let loader = Loader::new(source(&root), config).unwrap();
    let batches: Vec<_> = loader.epoch(0).map(Result::unwrap).collect();
    assert_eq!(batches.iter().map(Vec::len).collect::<Vec<_>>(), [4, 3]);
    assert_eq!(batches[0][1].origin, (1, 1, 0));
}

#[test]
fn missing_landmarks_and_images_are_errors() {
    let split = BopDataset::open(fixture("bop_mini"))
        .unwrap()
        .split("test", &Filter::default())
        .unwrap();
    assert!(BopSource::new(split.clone(), landmarks(), None, false)
        .unwrap_err()
        .to_string()
        .contains("object 2"));
    let root = super::scratch("loader-missing");
    super::copy_dir(&fixture("bop_mini"), &root);
    let missing = root.join("test/000001/rgb/000000.png");
    std::fs::remove_file(&missing).unwrap();
    let split = BopDataset::open(&root)
        .unwrap()
        .split(
            "test",
            &Filter {
                obj_id: Some(1),
                ..Filter::default()
            },
        )
        .unwrap();
    let source = BopSource::new(split, landmarks(), None, false).unwrap();
    assert_eq!(source.len(), 2);
    let loader = Loader::new(
        source,
        LoaderConfig {
            shuffle: false,
            ..LoaderConfig::default()
        },
    )
    .unwrap();
    let err = loader.epoch(0).next().unwrap().unwrap_err();
    super::assert_names(err, &missing, "no such file");
}
