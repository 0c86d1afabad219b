//! Nearest up-sampling and bilinear resize (align_corners = false) against f64
//! references of torch's rules, and their gradients. Tolerance 1e-6 relative
//! (bilinear: four weighted taps per element; its gradient sums a few dozen).

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::resize;

fn nearest_ref(x: &[f64], planes: usize, h: usize, w: usize, f: usize) -> Vec<f64> {
    let (oh, ow) = (h * f, w * f);
    (0..planes * oh * ow)
        .map(|i| x[((i / (oh * ow)) * h + (i / ow) % oh / f) * w + (i % ow) / f])
        .collect()
}

/// torch's area_pixel_compute_source_index with align_corners = false.
fn taps(d: usize, input: usize, output: usize) -> (usize, usize, f64) {
    let s = ((d as f64 + 0.5) * input as f64 / output as f64 - 0.5).max(0.0);
    let lo = (s as usize).min(input - 1);
    let hi = if lo < input - 1 { lo + 1 } else { lo };
    (lo, hi, s - lo as f64)
}

fn bilinear_ref(x: &[f64], planes: usize, h: usize, w: usize, oh: usize, ow: usize) -> Vec<f64> {
    (0..planes * oh * ow)
        .map(|i| {
            let (y0, y1, ly) = taps((i / ow) % oh, h, oh);
            let (x0, x1, lx) = taps(i % ow, w, ow);
            let at = |y: usize, xx: usize| x[((i / (oh * ow)) * h + y) * w + xx];
            (1.0 - ly) * ((1.0 - lx) * at(y0, x0) + lx * at(y0, x1))
                + ly * ((1.0 - lx) * at(y1, x0) + lx * at(y1, x1))
        })
        .collect()
}

#[test]
fn nearest_upsampling_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(30);
    // the vec4 forward takes output widths of multiples of 4 at factors 2, 4
    // and 8 (the 3rd, 4th, 5th and last shapes), the vec4 backward input
    // widths of multiples of 4 (the last three, factor 3 among them)
    for (n, c, h, w, f) in [
        (1, 1, 1, 1, 2),
        (2, 3, 5, 7, 2),
        (1, 4, 3, 2, 4),
        (3, 2, 6, 5, 8),
        (2, 3, 5, 8, 2),
        (1, 2, 3, 4, 3),
        (3, 1, 2, 12, 4),
    ] {
        let x = random(&mut r, n * c * h * w);
        let g = random(&mut r, n * c * h * w * f * f);
        let want = nearest_ref(&x, n * c, h, w, f);
        let v = Var::param(upload(&gpu, &x, &[n, c, h, w]));
        let y = v.upsample_nearest(f).unwrap();
        assert_close("nearest", &download(y.value()), &want, 0.0);
        y.backward_with(upload(&gpu, &g, &[n, c, h * f, w * f]))
            .unwrap();
        let numeric = numeric_vjp(&|x| nearest_ref(x, n * c, h, w, f), &x, &g);
        assert_close(
            "nearest backward",
            &download(v.grad().as_ref().unwrap()),
            &numeric,
            1e-6,
        );
    }
}

#[test]
fn bilinear_resize_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(31);
    // up x2 by the doubling kernels (widths multiple of 4: one quad, a single
    // row, interior quads), up x2 by the general kernel (odd width), odd up,
    // down, mixed, to 1x1 and from 1x1
    for (n, c, h, w, oh, ow) in [
        (3, 2, 5, 4, 10, 8),
        (1, 1, 1, 8, 2, 16),
        (2, 3, 6, 12, 12, 24),
        (2, 3, 7, 7, 14, 14),
        (1, 2, 5, 3, 13, 7),
        (2, 1, 9, 11, 4, 5),
        (1, 3, 6, 4, 3, 9),
        (1, 1, 4, 5, 1, 1),
        (1, 2, 1, 1, 3, 4),
    ] {
        let x = random(&mut r, n * c * h * w);
        let g = random(&mut r, n * c * oh * ow);
        let f = |x: &[f64]| bilinear_ref(x, n * c, h, w, oh, ow);
        let v = Var::param(upload(&gpu, &x, &[n, c, h, w]));
        let y = v.bilinear([oh, ow]).unwrap();
        assert_close(
            &format!("bilinear {h}x{w}->{oh}x{ow}"),
            &download(y.value()),
            &f(&x),
            1e-6,
        );
        y.backward_with(upload(&gpu, &g, &[n, c, oh, ow])).unwrap();
        let numeric = numeric_vjp(&f, &x, &g);
        assert_close(
            &format!("bilinear backward {h}x{w}->{oh}x{ow}"),
            &download(v.grad().as_ref().unwrap()),
            &numeric,
            1e-5,
        );
    }
}

#[test]
fn resize_rejects_bad_arguments() {
    let gpu = gpu();
    let x = upload(&gpu, &[1.0; 12], &[1, 1, 3, 4]);
    assert!(resize::upsample_nearest(&x, 0).is_err());
    assert!(resize::bilinear(&x, [0, 2]).is_err());
    assert!(resize::upsample_nearest_backward(&x, 2)
        .unwrap_err()
        .to_string()
        .contains("x2"));
}
