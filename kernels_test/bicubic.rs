//! Bicubic resize (align_corners = false, A = -0.75, border-clamped taps)
//! against an f64 transcription of torch's upsample_bicubic2d and torch's
//! goldens (tools/gen_roi_goldens.py). Tolerance 1e-5 relative (16 weighted
//! taps per element in f32).

use crate::common::*;
use rope_gpu::ops::bicubic::bicubic;

const TOL: f64 = 1e-5;
const A: f64 = -0.75;

/// The first of the 4 source indices (unclamped) and their weights.
fn taps(d: usize, input: usize, output: usize) -> (i64, [f64; 4]) {
    let s = (d as f64 + 0.5) * input as f64 / output as f64 - 0.5;
    let t = s - s.floor();
    let near = |x: f64| ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
    let far = |x: f64| ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A;
    (
        s.floor() as i64 - 1,
        [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)],
    )
}

fn bicubic_ref(x: &[f64], planes: usize, h: usize, w: usize, oh: usize, ow: usize) -> Vec<f64> {
    let clamp = |i: i64, extent: usize| i.clamp(0, extent as i64 - 1) as usize;
    (0..planes * oh * ow)
        .map(|i| {
            let (y0, wy) = taps((i / ow) % oh, h, oh);
            let (x0, wx) = taps(i % ow, w, ow);
            let plane = &x[(i / (oh * ow)) * h * w..][..h * w];
            (0..4)
                .map(|a| {
                    let row = clamp(y0 + a as i64, h) * w;
                    wy[a]
                        * (0..4)
                            .map(|b| wx[b] * plane[row + clamp(x0 + b as i64, w)])
                            .sum::<f64>()
                })
                .sum()
        })
        .collect()
}

#[test]
fn bicubic_matches_reference() {
    let gpu = gpu();
    let mut r = rng(60);
    // ROPE's 28 -> 112 heatmap up-sampling (narrower), odd up, down, mixed,
    // to 1x1, from 1x1, the bench's 112 -> 150 x 130, equal widths; outputs at
    // least as wide as the input take the windowed entry point, the others
    // the plain one
    for (n, c, h, w, oh, ow) in [
        (1, 2, 28, 28, 112, 112),
        (1, 2, 5, 3, 13, 7),
        (2, 1, 9, 11, 4, 5),
        (1, 3, 6, 4, 3, 9),
        (1, 1, 4, 5, 1, 1),
        (1, 2, 1, 1, 3, 4),
        (2, 1, 112, 112, 150, 130),
        (1, 2, 7, 9, 5, 9),
    ] {
        let x = random(&mut r, n * c * h * w);
        let y = bicubic(&upload(&gpu, &x, &[n, c, h, w]), [oh, ow]).unwrap();
        assert_eq!(y.shape(), &[n, c, oh, ow]);
        assert_close(
            &format!("bicubic {h}x{w}->{oh}x{ow}"),
            &download(&y),
            &bicubic_ref(&x, n * c, h, w, oh, ow),
            TOL,
        );
    }
}

#[test]
fn bicubic_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("bicubic");
    assert_eq!(gold.cases(".params"), 7);
    for i in 0..gold.cases(".params") {
        let c = |s: &str| format!("case{i}.{s}");
        let size = gold.values(&c("params"));
        let (x, xs) = gold.get(&c("x"));
        let y = bicubic(&upload(&gpu, &x, &xs), [size[0] as usize, size[1] as usize]).unwrap();
        assert_close(&c("y"), &download(&y), &gold.values(&c("y")), TOL);
    }
}

#[test]
fn bicubic_rejects_bad_arguments() {
    let gpu = gpu();
    let x = upload(&gpu, &[1.0; 12], &[1, 1, 3, 4]);
    let e = bicubic(&x, [0, 2]).unwrap_err().to_string();
    assert!(e.contains("bicubic") && e.contains("[1, 1, 3, 4]"), "{e}");
    assert!(bicubic(&upload(&gpu, &[1.0; 12], &[3, 4]), [2, 2]).is_err());
}
