//! RoIAlign against an f64 transcription of torchvision's CPU kernel (random
//! features, boxes inside, across the borders, wholly outside, empty and
//! inverted; both aligned modes; fixed and adaptive sampling), its gradient
//! against the reference's finite differences (exact up to rounding: RoIAlign
//! is linear in the features), garbage boxes, and torchvision's goldens
//! (tools/gen_roi_goldens.py). Tolerance 1e-5 relative throughout (f32 sample
//! positions and weights; each output averages a few dozen taps, each gradient
//! element sums a few hundred).

use crate::common::*;
use rand::Rng;
use rope_gpu::autograd::Var;
use rope_gpu::ops::roi_align::{roi_align, roi_align_backward, roi_boxes, RoiAlignSpec};

const TOL: f64 = 1e-5;

/// torchvision's bilinear_interpolate along one axis: (cell, weight) x 2.
fn taps(v: f64, extent: usize) -> [(usize, f64); 2] {
    if v < -1.0 || v > extent as f64 {
        return [(0, 0.0), (0, 0.0)];
    }
    let v = v.max(0.0);
    let lo = v as usize;
    if lo >= extent - 1 {
        return [(extent - 1, 1.0), (extent - 1, 0.0)];
    }
    let l = v - lo as f64;
    [(lo, 1.0 - l), (lo + 1, l)]
}

fn roi_align_ref(x: &[f64], dims: [usize; 4], boxes: &[[f32; 5]], spec: &RoiAlignSpec) -> Vec<f64> {
    let [_, c, h, w] = dims;
    let [ph, pw] = spec.output;
    let scale = spec.spatial_scale as f64;
    let offset = if spec.aligned { 0.5 } else { 0.0 };
    let mut out = Vec::with_capacity(boxes.len() * c * ph * pw);
    for b in boxes {
        let b: Vec<f64> = b.iter().map(|&v| v as f64).collect();
        let image = b[0] as usize;
        let (start_x, start_y) = (b[1] * scale - offset, b[2] * scale - offset);
        let (mut roi_w, mut roi_h) = (
            b[3] * scale - offset - start_x,
            b[4] * scale - offset - start_y,
        );
        if !spec.aligned {
            roi_w = roi_w.max(1.0);
            roi_h = roi_h.max(1.0);
        }
        let (bin_h, bin_w) = (roi_h / ph as f64, roi_w / pw as f64);
        let grid = |size: f64, pooled: usize| {
            if spec.sampling_ratio > 0 {
                spec.sampling_ratio as i64
            } else {
                (size / pooled as f64).ceil() as i64
            }
        };
        let (grid_h, grid_w) = (grid(roi_h, ph), grid(roi_w, pw));
        let count = (grid_h * grid_w).max(1) as f64;
        for ci in 0..c {
            let plane = &x[(image * c + ci) * h * w..][..h * w];
            for by in 0..ph {
                for bx in 0..pw {
                    let mut sum = 0.0;
                    for iy in 0..grid_h.max(0) {
                        let y =
                            start_y + by as f64 * bin_h + (iy as f64 + 0.5) * bin_h / grid_h as f64;
                        for ix in 0..grid_w.max(0) {
                            let xx = start_x
                                + bx as f64 * bin_w
                                + (ix as f64 + 0.5) * bin_w / grid_w as f64;
                            for (row, wy) in taps(y, h) {
                                for (col, wx) in taps(xx, w) {
                                    sum += wy * wx * plane[row * w + col];
                                }
                            }
                        }
                    }
                    out.push(sum / count);
                }
            }
        }
    }
    out
}

/// Boxes in image coordinates over an h x w feature map at `scale`: inside,
/// across the top-left and the bottom-right borders, wholly outside, empty,
/// inverted, tiny, the full map, and `extra` random ones (some crossing).
fn test_boxes(
    r: &mut rand_chacha::ChaCha8Rng,
    n: usize,
    h: usize,
    w: usize,
    scale: f32,
    extra: usize,
) -> Vec<[f32; 5]> {
    let (ih, iw) = (h as f32 / scale, w as f32 / scale);
    let last = (n - 1) as f32;
    let mut boxes = vec![
        [0.0, 0.1 * iw, 0.2 * ih, 0.7 * iw, 0.6 * ih],
        [0.0, -0.3 * iw, -0.2 * ih, 0.3 * iw, 0.4 * ih],
        [last, 0.6 * iw, 0.5 * ih, 1.4 * iw, 1.3 * ih],
        [last, 1.5 * iw, 1.5 * ih, 2.0 * iw, 2.2 * ih],
        [0.0, 0.5 * iw, 0.5 * ih, 0.5 * iw, 0.5 * ih],
        [last, 0.6 * iw, 0.1 * ih, 0.2 * iw, 0.5 * ih],
        [last, 0.3 * iw, 0.4 * ih, 0.33 * iw, 0.45 * ih],
        [0.0, 0.0, 0.0, iw, ih],
    ];
    for _ in 0..extra {
        let mut corner = |extent: f32| r.gen_range(-0.2 * extent..1.2 * extent);
        let (xa, ya, xb, yb) = (corner(iw), corner(ih), corner(iw), corner(ih));
        let image = r.gen_range(0..n) as f32;
        boxes.push([image, xa.min(xb), ya.min(yb), xa.max(xb), ya.max(yb)]);
    }
    boxes
}

fn spec(
    output: [usize; 2],
    spatial_scale: f32,
    sampling_ratio: i32,
    aligned: bool,
) -> RoiAlignSpec {
    RoiAlignSpec {
        output,
        spatial_scale,
        sampling_ratio,
        aligned,
    }
}

#[test]
fn roi_align_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(50);
    // (features, spec): ROPE's box head (7x7, aligned = false) and keypoint
    // heads (28x28, aligned = true) at scale 1/4 and sampling 2, smaller maps;
    // adaptive sampling; odd and non-square sizes; batch > 1; channel counts
    // around the backward's 8 per invocation
    let cases = [
        ([2, 3, 9, 11], spec([7, 7], 0.25, 2, false)),
        ([1, 2, 10, 12], spec([28, 28], 0.25, 2, true)),
        ([2, 3, 9, 11], spec([7, 7], 0.5, 0, false)),
        ([3, 5, 8, 7], spec([4, 6], 1.0, 0, true)),
        ([1, 1, 5, 6], spec([3, 3], 0.25, 3, false)),
        ([2, 1, 7, 5], spec([5, 3], 0.5, -1, true)),
        // more channels than one invocation's 8 of the backward, not a multiple of them
        ([2, 11, 6, 9], spec([7, 7], 0.25, 2, false)),
        ([1, 9, 5, 6], spec([14, 14], 0.25, 2, true)),
    ];
    for (dims, spec) in cases {
        let [n, c, h, w] = dims;
        let boxes = test_boxes(&mut r, n, h, w, spec.spatial_scale, 4);
        let x = random(&mut r, n * c * h * w);
        let f = |x: &[f64]| roi_align_ref(x, dims, &boxes, &spec);
        let want = f(&x);
        let g = random(&mut r, want.len());
        let what = format!("roi_align {dims:?} {spec:?}");
        let v = Var::param(upload(&gpu, &x, &dims));
        let y = v
            .roi_align(&roi_boxes(&gpu, &boxes, n).unwrap(), spec)
            .unwrap();
        assert_eq!(y.shape(), &[boxes.len(), c, spec.output[0], spec.output[1]]);
        assert_close(&what, &download(y.value()), &want, TOL);
        y.backward_with(upload(&gpu, &g, y.shape())).unwrap();
        assert_close(
            &format!("{what} backward"),
            &download(v.grad().as_ref().unwrap()),
            &numeric_vjp(&f, &x, &g),
            TOL,
        );
    }
}

#[test]
fn roi_align_garbage_boxes_pool_zeros_and_stay_in_bounds() {
    let gpu = gpu();
    let mut r = rng(51);
    let dims = [2, 2, 6, 7];
    let spec = spec([3, 4], 0.5, 0, true);
    let good = [1.0, 2.0, 1.0, 9.0, 8.0];
    let garbage = [
        [f32::NAN, 1.0, 1.0, 5.0, 5.0],
        [0.0, f32::NAN, 1.0, 5.0, 5.0],
        [1.0, f32::NEG_INFINITY, 0.0, f32::INFINITY, 5.0],
        [2.0, 1.0, 1.0, 5.0, 5.0],
        [-1.0, 1.0, 1.0, 5.0, 5.0],
        [0.0, -3e38, -3e38, 3e38, 3e38],
        [0.0, 1e30, 1e30, 1e30, 1e30],
    ];
    let mut boxes = vec![good];
    boxes.extend(garbage);
    let x = random(&mut r, dims.iter().product());
    let t = rope_gpu::Tensor::from_f32(&gpu, boxes.as_flattened(), &[boxes.len(), 5]).unwrap();
    let y = download(&roi_align(&upload(&gpu, &x, &dims), &t, &spec).unwrap());
    let per_roi = 2 * 3 * 4;
    let want = roi_align_ref(&x, dims, &[good], &spec);
    assert_close("good box among garbage", &y[..per_roi], &want, TOL);
    assert!(
        y.iter().all(|v| v.is_finite()),
        "garbage boxes gave non-finite values"
    );
    // non-finite coordinates and batch indices outside [0, N) pool nothing
    for (i, roi) in y.chunks(per_roi).enumerate().skip(1).take(5) {
        assert!(
            roi.iter().all(|&v| v == 0.0),
            "garbage box {} pooled {roi:?}",
            i - 1
        );
    }
    let g = random(&mut r, y.len());
    let dx =
        roi_align_backward(&upload(&gpu, &g, &[boxes.len(), 2, 3, 4]), &t, dims, &spec).unwrap();
    assert!(download(&dx).iter().all(|v| v.is_finite()));
}

#[test]
fn roi_align_rejects_bad_arguments() {
    let gpu = gpu();
    let x = upload(&gpu, &[1.0; 24], &[1, 2, 3, 4]);
    let s = spec([2, 2], 1.0, 2, false);
    let err = |b: &rope_gpu::Tensor, s: &RoiAlignSpec| roi_align(&x, b, s).unwrap_err().to_string();
    let four = upload(&gpu, &[0.0; 8], &[2, 4]);
    assert!(
        err(&four, &s).contains("[R > 0, 5], got [2, 4]"),
        "{}",
        err(&four, &s)
    );
    // boxes of another rank are an error on both sides, not an index panic
    let flat = upload(&gpu, &[0.0; 5], &[5]);
    assert!(err(&flat, &s).contains("got [5]"), "{}", err(&flat, &s));
    let backward_err = |g: &[f64], g_shape: &[usize], b: &rope_gpu::Tensor| {
        let e = roi_align_backward(&upload(&gpu, g, g_shape), b, [1, 2, 3, 4], &s)
            .unwrap_err()
            .to_string();
        assert!(e.contains("roi_align_backward"), "{e}");
        e
    };
    let e = backward_err(&[0.0; 8], &[1, 2, 2, 2], &flat);
    assert!(e.contains("got [5]"), "{e}");
    let ok = roi_boxes(&gpu, &[[0.0, 0.0, 0.0, 2.0, 2.0]], 1).unwrap();
    assert!(err(&ok, &spec([0, 2], 1.0, 2, false)).contains("roi_align"));
    assert!(err(&ok, &spec([2, 2], 1.0, 1000, false)).contains("sampling_ratio"));
    assert!(err(&ok, &spec([2, 2], f32::NAN, 2, false)).contains("spatial_scale"));
    let e = backward_err(&[0.0; 4], &[1, 1, 2, 2], &ok);
    assert!(e.contains("[1, 2, 2, 2]"), "{e}");
    let e = roi_boxes(&gpu, &[[1.0, 0.0, 0.0, 2.0, 2.0]], 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("batch index 1 outside a batch of 1"), "{e}");
    assert!(roi_boxes(&gpu, &[[0.5, 0.0, 0.0, 2.0, 2.0]], 2).is_err());
    assert!(roi_boxes(&gpu, &[[0.0, f32::NAN, 0.0, 2.0, 2.0]], 1)
        .unwrap_err()
        .to_string()
        .contains("not finite"));
}

#[test]
fn roi_align_matches_torchvision() {
    let gpu = gpu();
    let gold = Golden::open("roi_align");
    assert_eq!(gold.cases(".params"), 5);
    for i in 0..gold.cases(".params") {
        let c = |s: &str| format!("case{i}.{s}");
        let p = gold.values(&c("params"));
        let spec = spec(
            [p[0] as usize, p[1] as usize],
            gold.values(&c("scale"))[0] as f32,
            p[2] as i32,
            p[3] != 0.0,
        );
        let (b, bs) = gold.get(&c("boxes"));
        let x = gold.var(&gpu, &c("x"));
        let y = x.roi_align(&upload(&gpu, &b, &bs), spec).unwrap();
        assert_close(&c("y"), &download(y.value()), &gold.values(&c("y")), TOL);
        let (g, gs) = gold.get(&c("g"));
        y.backward_with(upload(&gpu, &g, &gs)).unwrap();
        assert_close(
            &c("dx"),
            &download(x.grad().as_ref().unwrap()),
            &gold.values(&c("dx")),
            TOL,
        );
    }
}

#[test]
fn roi_align_samples_exactly_on_the_border_clamp_like_torchvision() {
    let gpu = gpu();
    let mut r = rng(52);
    let dims = [1, 2, 4, 5];
    let spec = spec([1, 2], 1.0, 2, true);
    // samples at exactly -1 (clamped to cell 0 with full weight) and at exactly
    // the extent (clamped to the last cell), and just outside (no weight)
    let boxes = [
        [0.0, -1.5, -1.5, 2.5, 2.5],
        [0.0, 1.5, 1.5, 9.5, 5.5],
        [0.0, -1.6, -1.6, 2.4, 2.4],
    ];
    let x = random(&mut r, 40);
    let f = |x: &[f64]| roi_align_ref(x, dims, &boxes, &spec);
    let g = random(&mut r, boxes.len() * 4);
    let v = Var::param(upload(&gpu, &x, &dims));
    let y = v
        .roi_align(&roi_boxes(&gpu, &boxes, 1).unwrap(), spec)
        .unwrap();
    assert_close("border samples", &download(y.value()), &f(&x), TOL);
    y.backward_with(upload(&gpu, &g, y.shape())).unwrap();
    let dx = download(v.grad().as_ref().unwrap());
    assert_close(
        "border samples backward",
        &dx,
        &numeric_vjp(&f, &x, &g),
        TOL,
    );
}
