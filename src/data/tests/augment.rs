use image::{Rgb, RgbImage};

use super::{noisy_image, rng};
use crate::data::augment::{apply, augment, AugmentConfig};
use crate::data::camera::{Pose, LINEMOD_K};
use crate::data::oba::{oba_copy, occlude_and_blackout, ObaConfig};
use crate::data::sample::{Sample, IDENTITY};

/// Only the geometric operations, always all of them.
fn geometry_only() -> AugmentConfig {
    AugmentConfig {
        ops: [6, 6],
        brightness_mul: [1.0, 1.0],
        brightness_add: [0.0, 0.0],
        hue_mul: [1.0, 1.0],
        saturation_mul: [1.0, 1.0],
        gamma: [1.0, 1.0],
        ..AugmentConfig::default()
    }
}

fn sample_with_landmarks(image: RgbImage, landmarks_2d: Vec<[f64; 2]>) -> Sample {
    let mut sample = Sample::new(image, LINEMOD_K, Pose::identity(), &[], 1);
    sample.bbox =
        crate::data::landmarks::gt_box(&landmarks_2d, sample.image.width(), sample.image.height());
    sample.landmarks_2d = landmarks_2d;
    sample
}

/// A soft white dot centred at `at`.
fn dot_image(width: u32, height: u32, at: [f64; 2]) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        let d2 = (x as f64 - at[0]).powi(2) + (y as f64 - at[1]).powi(2);
        let v = (250.0 * (-d2 / (2.0 * 1.5 * 1.5)).exp()).round() as u8;
        Rgb([v, v, v])
    })
}

fn centroid(image: &RgbImage) -> [f64; 2] {
    let (mut sum, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for (x, y, p) in image.enumerate_pixels() {
        let v = p[0] as f64;
        sum += v;
        sx += v * x as f64;
        sy += v * y as f64;
    }
    [sx / sum, sy / sum]
}

#[test]
fn a_dot_stays_under_its_warped_landmark() {
    let (w, h) = (200, 150);
    let landmarks = vec![[83.3, 61.7], [120.0, 90.0], [70.0, 95.0], [125.0, 55.0]];
    for seed in 0..12 {
        let mut sample = sample_with_landmarks(dot_image(w, h, landmarks[0]), landmarks.clone());
        sample.synthetic = seed % 3 == 0;
        let out = augment(sample, &geometry_only(), &mut rng(seed));
        assert_ne!(out.warp, IDENTITY, "seed {seed} fell back");
        assert_eq!(out.landmarks_2d[0], apply(&out.warp, landmarks[0]));
        let [cx, cy] = centroid(&out.image);
        let [lx, ly] = out.landmarks_2d[0];
        assert!(
            (cx - lx).hypot(cy - ly) < 0.25,
            "seed {seed}: dot at {cx:.2},{cy:.2}, landmark at {lx:.2},{ly:.2}"
        );
        // The box follows the landmarks and stays 10 px inside.
        assert_eq!(
            out.bbox,
            crate::data::landmarks::gt_box(&out.landmarks_2d, w, h)
        );
        assert!(
            out.bbox[0] >= 10.0 - 0.5 && out.bbox[2] <= w as f64 - 11.0 + 0.5,
            "seed {seed}: {:?}",
            out.bbox
        );
    }
}

#[test]
fn leaving_the_image_falls_back_to_the_original() {
    let image = noisy_image(80, 60, 3);
    let corners = vec![[0.0, 0.0], [79.0, 59.0]];
    let config = AugmentConfig {
        scale: [1.1, 1.2],
        ..geometry_only()
    };
    let sample = sample_with_landmarks(image, corners);
    for seed in 0..5 {
        assert_eq!(augment(sample.clone(), &config, &mut rng(seed)), sample);
    }
}

#[test]
fn augmentation_is_deterministic_and_changes_colours() {
    let sample = sample_with_landmarks(noisy_image(96, 72, 4), vec![[40.0, 30.0], [55.0, 42.0]]);
    let config = AugmentConfig::default();
    let a = augment(sample.clone(), &config, &mut rng(9));
    let b = augment(sample.clone(), &config, &mut rng(9));
    assert_eq!(a, b);
    let colour_only = AugmentConfig {
        ops: [6, 6],
        rotate_deg: 0.0,
        scale: [1.0, 1.0],
        margin: 1e9,
        ..config
    };
    let c = augment(sample.clone(), &colour_only, &mut rng(9));
    assert_eq!(
        (c.landmarks_2d.clone(), c.warp),
        (sample.landmarks_2d.clone(), IDENTITY)
    );
    assert_ne!(c.image, sample.image);
}

fn inside(bbox: [f64; 4], x: u32, y: u32) -> bool {
    (bbox[0]..=bbox[2]).contains(&(x as f64)) && (bbox[1]..=bbox[3]).contains(&(y as f64))
}

#[test]
fn oba_keeps_targets_and_touches_only_the_box() {
    let image = noisy_image(120, 90, 5);
    let sample = sample_with_landmarks(
        image.clone(),
        vec![[40.0, 30.0], [70.0, 55.0], [52.5, 47.2]],
    );
    assert_eq!(sample.bbox, [25.0, 15.0, 85.0, 70.0]);
    let mut occluded_somewhere = false;
    for seed in 0..20 {
        let copy = oba_copy(&sample, &ObaConfig::default(), &mut rng(seed));
        assert_eq!(
            (&copy.landmarks_2d, copy.bbox, copy.obj_id),
            (&sample.landmarks_2d, sample.bbox, sample.obj_id)
        );
        for (x, y, p) in copy.image.enumerate_pixels() {
            if inside(sample.bbox, x, y) {
                occluded_somewhere |= p != image.get_pixel(x, y);
            } else {
                assert_eq!(
                    p.0,
                    [0, 0, 0],
                    "seed {seed}: ({x}, {y}) outside the box is not black"
                );
            }
        }
    }
    assert!(occluded_somewhere);
}

#[test]
fn oba_parameters_are_obeyed() {
    let image = noisy_image(120, 90, 6);
    let bbox = [30.0, 20.0, 69.0, 59.0];
    let changed = |config: &ObaConfig, seed| {
        let out = occlude_and_blackout(&image, bbox, config, &mut rng(seed));
        let inside_px = (30..70).flat_map(|x| (20..60).map(move |y| (x, y)));
        inside_px
            .filter(|&(x, y)| out.get_pixel(x, y) != image.get_pixel(x, y))
            .count() as f64
            / 1600.0
    };
    let never = ObaConfig {
        probability: 0.0,
        ..ObaConfig::default()
    };
    let every_cell = ObaConfig {
        probability: 1.0,
        cell_probability: [1.0, 1.0],
        ..ObaConfig::default()
    };
    for seed in 0..5 {
        assert_eq!(changed(&never, seed), 0.0);
        assert!(changed(&every_cell, seed) > 0.95);
        assert!(
            changed(
                &ObaConfig {
                    noise_fraction: 1.0,
                    ..every_cell.clone()
                },
                seed
            ) > 0.95
        );
    }
    // A box covering the whole image leaves no patch outside it: noise instead, no panic.
    let out = occlude_and_blackout(&image, [0.0, 0.0, 119.0, 89.0], &every_cell, &mut rng(0));
    assert_ne!(out, image);
}
