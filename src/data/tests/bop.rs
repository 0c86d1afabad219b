use std::collections::BTreeSet;

use image::{GrayImage, Luma};

use super::{assert_names, copy_dir, fixture, noisy_image, scratch};
use crate::data::bop::{
    gt_info_from_masks, read_id_list, BopDataset, BopWriter, Filter, Frame, FrameAnnotation,
};
use crate::data::builtin::builtin;
use crate::data::camera::{Pose, LINEMOD_K};

#[test]
fn miniature_dataset_reads_exactly() {
    let root = fixture("bop_mini");
    let dataset = BopDataset::open(&root).unwrap();
    assert_eq!(dataset.splits().unwrap(), ["test", "train"]);
    let camera = dataset.camera().unwrap().unwrap();
    assert_eq!((camera.width, camera.height, camera.fy), (4, 3, 501.0));
    let info = &dataset.models_info()[&2];
    assert_eq!(info.diameter, 30.0);
    assert_eq!(info.symmetries_continuous[0].axis, [0.0, 0.0, 1.0]);
    assert_eq!(info.symmetries_discrete[0][5], -1.0);
    assert!(!dataset.models_info()[&1].is_symmetric() && info.is_symmetric());
    assert_eq!(dataset.load_model(1).unwrap().faces.len(), 2);

    let test = dataset.split("test", &Filter::default()).unwrap();
    assert_eq!(test.images.len(), 2);
    assert_eq!(test.instances, [(0, 0), (0, 1), (1, 0)]);
    let image = &test.images[1];
    assert_eq!((image.scene_id, image.im_id), (1, 3));
    assert_eq!(
        image.k,
        [[510.0, 0.0, 2.5], [0.0, 511.0, 1.0], [0.0, 0.0, 1.0]]
    );
    assert_eq!(image.depth_scale, Some(0.1));
    let (first, second) = test.instance(1);
    assert_eq!((first.im_id, second.gt_index, second.obj_id), (0, 1, 2));
    assert_eq!(
        second.pose,
        Pose::from_bop(
            &[0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            &[10.5, -20.25, 800.0]
        )
    );
    let gt_info = second.info.as_ref().unwrap();
    assert_eq!(
        (
            gt_info.bbox_visib,
            gt_info.px_count_all,
            gt_info.visib_fract
        ),
        ([-1; 4], 12, 0.0)
    );

    let rgb = first.load_rgb().unwrap();
    assert_eq!(rgb.dimensions(), (4, 3));
    assert_eq!(rgb.get_pixel(3, 2).0, [110, 102, 197]);
    let mask = first.load_mask(0, false).unwrap();
    let visible = first.load_mask(0, true).unwrap();
    assert_eq!(
        (
            mask.get_pixel(1, 2)[0],
            visible.get_pixel(1, 2)[0],
            mask.get_pixel(0, 0)[0]
        ),
        (255, 0, 0)
    );

    let train = dataset.split("train", &Filter::default()).unwrap();
    let gray = train.images[0].load_rgb().unwrap();
    assert_eq!(gray.get_pixel(2, 1).0, [100, 100, 100]);
    assert!(train.images[0].annotations[0].info.is_none());
}

#[test]
fn filters_select_annotations() {
    let dataset = BopDataset::open(fixture("bop_mini")).unwrap();
    let count = |filter: Filter| dataset.split("test", &filter).unwrap().instances.len();
    assert_eq!(
        count(Filter {
            obj_id: Some(1),
            ..Filter::default()
        }),
        2
    );
    assert_eq!(
        count(Filter {
            visib_fract: Some(0.5..=1.0),
            ..Filter::default()
        }),
        2
    );
    // The lower end counts too (0.0, object 2; the range above kept 1.0).
    assert_eq!(
        count(Filter {
            visib_fract: Some(0.0..=0.7),
            ..Filter::default()
        }),
        2
    );
    assert_eq!(
        count(Filter {
            visib_fract: Some(0.3..=0.8),
            obj_id: Some(1),
            ..Filter::default()
        }),
        1
    );
    assert_eq!(
        count(Filter {
            visib_fract: Some(0.9..=1.0),
            obj_id: Some(2),
            ..Filter::default()
        }),
        0
    );
    let ids = read_id_list(&fixture("bop_mini/training_range.txt")).unwrap();
    assert_eq!(ids, BTreeSet::from([3, 7]));
    let only_3 = dataset
        .split(
            "test",
            &Filter {
                image_ids: Some(ids),
                ..Filter::default()
            },
        )
        .unwrap();
    assert_eq!((only_3.images.len(), only_3.images[0].im_id), (1, 3));
    assert_eq!(
        count(Filter {
            scene_ids: Some(BTreeSet::from([2])),
            ..Filter::default()
        }),
        0
    );
}

#[test]
fn bad_dataset_files_are_errors_naming_the_file() {
    let root = scratch("bad-bop");
    copy_dir(&fixture("bop_mini"), &root);
    let scene = root.join("test/000001");

    let rgb = scene.join("rgb/000003.png");
    std::fs::remove_file(&rgb).unwrap();
    let split = BopDataset::open(&root)
        .unwrap()
        .split("test", &Filter::default())
        .unwrap();
    assert_names(
        split.images[1].load_rgb().unwrap_err(),
        &rgb,
        "no such file",
    );

    let first = scene.join("rgb/000000.png");
    let bytes = std::fs::read(&first).unwrap();
    std::fs::write(&first, &bytes[..bytes.len() / 2]).unwrap();
    assert_names(split.images[0].load_rgb().unwrap_err(), &first, "bad image");

    let gt = scene.join("scene_gt.json");
    std::fs::write(&gt, "{\"0\": [{\"obj_id\": 1, \"cam_R_m2c\": [1, 0]").unwrap();
    let dataset = BopDataset::open(&root).unwrap();
    assert_names(
        dataset.split("test", &Filter::default()).unwrap_err(),
        &gt,
        "malformed JSON",
    );
    std::fs::write(&gt, "{\"zero\": []}").unwrap();
    assert_names(
        dataset.split("test", &Filter::default()).unwrap_err(),
        &gt,
        "malformed JSON",
    );

    let list = root.join("training_range.txt");
    std::fs::write(&list, "1\nseven\n").unwrap();
    assert_names(
        read_id_list(&list).unwrap_err(),
        &list,
        "'seven' is not an image id",
    );

    let info = root.join("models/models_info.json");
    std::fs::write(&info, "[]").unwrap();
    assert_names(
        BopDataset::open(&root).unwrap_err(),
        &info,
        "malformed JSON",
    );
}

#[test]
fn written_dataset_reads_back() {
    let root = scratch("bop-roundtrip");
    let writer = BopWriter::create(&root).unwrap();
    let object = builtin("mug").unwrap();
    writer
        .write_models(&[(7, &object.mesh, &object.info)])
        .unwrap();
    let mut mask = GrayImage::new(32, 24);
    for (x, y, p) in mask.enumerate_pixels_mut() {
        if (4..20).contains(&x) && (3..15).contains(&y) {
            *p = Luma([1]);
        }
    }
    let visible = GrayImage::from_fn(32, 24, |x, y| {
        Luma([if x < 12 { mask.get_pixel(x, y)[0] } else { 0 }])
    });
    let info = gt_info_from_masks(&mask, &visible);
    assert_eq!(
        (info.bbox_obj, info.bbox_visib),
        ([4, 3, 16, 12], [4, 3, 8, 12])
    );
    assert_eq!(
        (info.px_count_all, info.px_count_visib, info.visib_fract),
        (192, 96, 0.5)
    );
    let pose = Pose::from_bop(
        &[0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0],
        &[1.5, -2.0, 700.25],
    );
    let images = [noisy_image(32, 24, 1), noisy_image(32, 24, 2)];
    let (mask, visible) = (&mask, &visible);
    for (split, ext) in [("train_synt", "png"), ("test", "jpg")] {
        let scene = writer.scene(split, 3, ext).unwrap();
        std::thread::scope(|s| {
            for (i, rgb) in images.iter().enumerate() {
                let (scene, info) = (&scene, info.clone());
                s.spawn(move || {
                    let annotations = vec![FrameAnnotation {
                        obj_id: 7,
                        pose,
                        info,
                        mask: Some(mask),
                        mask_visib: Some(visible),
                    }];
                    let frame = Frame {
                        im_id: 10 * i as u32,
                        rgb,
                        k: LINEMOD_K,
                        annotations,
                    };
                    scene.write_frame(&frame).unwrap();
                });
            }
        });
        scene.finish().unwrap();
    }

    let dataset = BopDataset::open(&root).unwrap();
    assert_eq!(dataset.models_info()[&7], object.info);
    let model = dataset.load_model(7).unwrap();
    assert_eq!(
        (model.positions, model.colors),
        (object.mesh.positions, object.mesh.colors)
    );
    assert_eq!(dataset.splits().unwrap(), ["test", "train_synt"]);
    for split in ["train_synt", "test"] {
        let split = dataset.split(split, &Filter::default()).unwrap();
        assert_eq!(
            split.images.iter().map(|i| i.im_id).collect::<Vec<_>>(),
            [0, 10]
        );
        let (image, a) = split.instance(1);
        assert_eq!(
            (image.scene_id, image.k, a.obj_id, a.pose, a.info.as_ref()),
            (3, LINEMOD_K, 7, pose, Some(&info))
        );
        let rgb = image.load_rgb().unwrap();
        if image.rgb_path.extension().unwrap() == "png" {
            assert_eq!(rgb, images[1]);
        }
        assert_eq!(image.load_mask(0, true).unwrap().get_pixel(5, 5)[0], 255);
    }
}
