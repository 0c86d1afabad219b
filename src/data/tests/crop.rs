use super::{noisy_image, rng};
use crate::data::augment::apply;
use crate::data::camera::{Pose, LINEMOD_K};
use crate::data::crop::crop_around_box;
use crate::data::landmarks::gt_box;
use crate::data::sample::Sample;

fn sample(width: u32, height: u32, landmarks_2d: Vec<[f64; 2]>) -> Sample {
    let mut sample = Sample::new(
        noisy_image(width, height, 5),
        LINEMOD_K,
        Pose::identity(),
        &[],
        1,
    );
    sample.bbox = gt_box(&landmarks_2d, width, height);
    sample.landmarks_2d = landmarks_2d;
    sample.warp = [[0.9, 0.1, 3.0], [-0.1, 0.9, 7.0]];
    sample
}

/// The window's offset in the source image, read off the composed warp.
fn offset(before: &Sample, after: &Sample) -> [f64; 2] {
    let p = [11.0, 13.0];
    let (a, b) = (apply(&before.warp, p), apply(&after.warp, p));
    [a[0] - b[0], a[1] - b[1]]
}

#[test]
fn a_window_holds_the_box_and_moves_everything_with_it() {
    let landmarks = vec![[150.0, 90.5], [190.2, 140.0], [171.0, 101.0]];
    let whole = sample(321, 241, landmarks.clone());
    let mut starts = std::collections::BTreeSet::new();
    for seed in 0..40 {
        let out = crop_around_box(whole.clone(), [97, 81], &mut rng(seed));
        assert_eq!(out.image.dimensions(), (97, 81));
        let [x0, y0] = offset(&whole, &out);
        assert_eq!([x0, y0], [x0.round(), y0.round()], "seed {seed}");
        starts.insert((x0 as u32, y0 as u32));
        for (x, y, p) in out.image.enumerate_pixels() {
            assert_eq!(p, whole.image.get_pixel(x + x0 as u32, y + y0 as u32));
        }
        for (a, b) in out.landmarks_2d.iter().zip(&landmarks) {
            assert_eq!(*a, [b[0] - x0, b[1] - y0]);
        }
        let [x1, y1, x2, y2] = whole.bbox;
        assert_eq!(
            out.bbox,
            [x1 - x0, y1 - y0, x2 - x0, y2 - y0],
            "seed {seed}: box clipped"
        );
        assert_eq!(
            (out.k, out.pose, out.obj_id),
            (whole.k, whole.pose, whole.obj_id)
        );
    }
    // the box is 71 x 80 px, so 27 x 2 windows hold it; the draws spread over them
    assert!(starts.len() > 15, "{starts:?}");
}

#[test]
fn boxes_on_the_image_border_keep_the_window_inside() {
    let (w, h) = (160, 120);
    let far = sample(w, h, vec![[130.0, 100.0], [170.0, 130.0]]);
    let near = sample(w, h, vec![[-5.0, -9.0], [20.0, 12.0]]);
    for seed in 0..20 {
        for (s, start) in [(&far, [w - 64, h - 48]), (&near, [0, 0])] {
            let out = crop_around_box(s.clone(), [64, 48], &mut rng(seed));
            assert_eq!(out.image.dimensions(), (64, 48));
            // the boxes (x 115..=159, y 85..=119; x 0..=35, y 0..=27) fit
            // only in the windows at the image's corners
            let [x0, y0] = offset(s, &out);
            assert_eq!([x0, y0], start.map(f64::from), "seed {seed}");
            let [x1, y1, x2, y2] = s.bbox;
            assert_eq!(out.bbox, [x1 - x0, y1 - y0, x2 - x0, y2 - y0]);
        }
    }
}

#[test]
fn a_box_larger_than_the_window_gets_it_centred_and_a_larger_window_changes_nothing() {
    let whole = sample(200, 150, vec![[40.0, 30.0], [160.0, 120.0]]);
    // the box is x 25..=175, y 15..=135: its centre (100, 75)
    let out = crop_around_box(whole.clone(), [65, 49], &mut rng(1));
    assert_eq!(offset(&whole, &out), [68.0, 51.0]);
    assert_eq!(out.bbox, [0.0, 0.0, 64.0, 48.0]);
    // at a corner it is centred on the part of the box within the image
    // (x 0..=115, y 0..=105)
    let corner = sample(200, 150, vec![[2.0, 1.0], [100.0, 90.0]]);
    let out = crop_around_box(corner.clone(), [64, 48], &mut rng(1));
    assert_eq!(offset(&corner, &out), [26.0, 29.0]);
    for size in [[200, 150], [640, 480]] {
        assert_eq!(crop_around_box(whole.clone(), size, &mut rng(1)), whole);
    }
    let narrow = crop_around_box(whole.clone(), [64, 480], &mut rng(1));
    assert_eq!(narrow.image.dimensions(), (64, 150));
}
