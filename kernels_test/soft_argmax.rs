//! Soft-argmax of logit maps (expected cell centre under the channel softmax,
//! in cell units) against an f64 reference, and its gradient (the reference
//! checked by finite differences), and the spread about it (inference only, no
//! gradient). Tolerance 1e-5 relative to the largest coordinate / gradient /
//! covariance element.

use crate::common::*;
use crate::softmax::{logits, softmax_ref, softmax_vjp, FD_MAX, SHAPES};
use rope_gpu::autograd::Var;
use rope_gpu::ops::soft_argmax;
use rope_gpu::DType;

fn centre(i: usize, w: usize) -> [f64; 2] {
    [(i % w) as f64 + 0.5, (i / w) as f64 + 0.5]
}

fn soft_argmax_ref(x: &[f64], h: usize, w: usize) -> Vec<f64> {
    softmax_ref(x, h * w)
        .chunks(h * w)
        .flat_map(|p| {
            (0..2).map(move |axis| {
                p.iter()
                    .enumerate()
                    .map(|(i, p)| p * centre(i, w)[axis])
                    .sum::<f64>()
            })
        })
        .collect()
}

fn soft_argmax_grad_ref(x: &[f64], g: &[f64], h: usize, w: usize) -> Vec<f64> {
    let size = h * w;
    let dp: Vec<f64> = (0..x.len())
        .map(|k| {
            let [cx, cy] = centre(k % size, w);
            let map = k / size;
            g[2 * map] * cx + g[2 * map + 1] * cy
        })
        .collect();
    softmax_vjp(x, &dp, size)
}

#[test]
fn soft_argmax_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(44);
    for (n, c, h, w) in SHAPES {
        let x = logits(&mut r, n * c * h * w);
        let g = random(&mut r, n * c * 2);
        let what = format!("soft_argmax {n}x{c}x{h}x{w}");
        let v = Var::param(upload(&gpu, &x, &[n, c, h, w]));
        let y = v.soft_argmax().unwrap();
        assert_eq!(y.shape(), [n, c, 2]);
        let want = soft_argmax_ref(&x, h, w);
        assert_close(&what, &download(y.value()), &want, 1e-5);
        y.backward_with(upload(&gpu, &g, &[n, c, 2])).unwrap();
        let grad = soft_argmax_grad_ref(&x, &g, h, w);
        if x.len() <= FD_MAX {
            let f = |x: &[f64]| soft_argmax_ref(x, h, w);
            assert_grad_matches_fd(&what, &f, &x, &g, &grad);
        }
        let got = download(v.grad().as_ref().unwrap());
        assert_close(&format!("{what} backward"), &got, &grad, 1e-5);
    }
}

/// Per map (xx, xy, yy): the covariance of the cell centre under the softmax.
fn spread_ref(x: &[f64], h: usize, w: usize) -> Vec<f64> {
    let means = soft_argmax_ref(x, h, w);
    softmax_ref(x, h * w)
        .chunks(h * w)
        .zip(means.chunks(2))
        .flat_map(|(p, m)| {
            let moment = |a: usize, b: usize| {
                p.iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let c = centre(i, w);
                        p * (c[a] - m[a]) * (c[b] - m[b])
                    })
                    .sum::<f64>()
            };
            [moment(0, 0), moment(0, 1), moment(1, 1)]
        })
        .collect()
}

#[test]
fn soft_argmax_spread_matches_reference() {
    let gpu = gpu();
    let mut r = rng(45);
    for (n, c, h, w) in SHAPES {
        let x = logits(&mut r, n * c * h * w);
        let logits = upload(&gpu, &x, &[n, c, h, w]);
        let coords = soft_argmax::soft_argmax(&logits).unwrap();
        let spread = soft_argmax::soft_argmax_spread(&logits, &coords).unwrap();
        assert_eq!(spread.shape(), [n, c, 3]);
        let what = format!("soft_argmax_spread {n}x{c}x{h}x{w}");
        assert_close(&what, &download(&spread), &spread_ref(&x, h, w), 1e-5);
    }
}

#[test]
fn spread_of_a_peak_is_zero_and_of_a_flat_map_that_of_the_uniform_grid() {
    let gpu = gpu();
    let (h, w) = (7, 9);
    let mut x = vec![-100.0; 2 * h * w];
    x[3 * w + 5] = 100.0;
    for v in &mut x[h * w..] {
        *v = 0.25;
    }
    let logits = upload(&gpu, &x, &[1, 2, h, w]);
    let spread =
        soft_argmax::soft_argmax_spread(&logits, &soft_argmax::soft_argmax(&logits).unwrap())
            .unwrap();
    // a discrete uniform over n cells has variance (n^2 - 1) / 12
    let want = [0.0, 0.0, 0.0, 80.0 / 12.0, 0.0, 48.0 / 12.0];
    assert_close("spread", &download(&spread), &want, 1e-6);
}

#[test]
fn soft_argmax_of_a_peak_is_its_cell_centre() {
    let gpu = gpu();
    let mut x = vec![-100.0; 7 * 9];
    x[3 * 9 + 5] = 100.0;
    let y = soft_argmax::soft_argmax(&upload(&gpu, &x, &[1, 1, 7, 9])).unwrap();
    assert_eq!(download(&y), [5.5, 3.5]);
    // a map of whole vec4s whose max comes late and far above the rest
    let mut x = vec![-400.0; 16 * 16];
    x[250] = 400.0;
    let y = soft_argmax::soft_argmax(&upload(&gpu, &x, &[1, 1, 16, 16])).unwrap();
    assert_eq!(download(&y), [10.5, 15.5]);
}

#[test]
fn soft_argmax_rejects_bad_shapes() {
    let gpu = gpu();
    let x = upload(&gpu, &[0.0; 12], &[1, 2, 2, 3]);
    let e = soft_argmax::soft_argmax(&upload(&gpu, &[0.0; 6], &[2, 3]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("soft_argmax"), "{e}");
    let huge = rope_gpu::Tensor::empty(&gpu, "test", &[1, 1, 4096, 2048], DType::F32).unwrap();
    let e = soft_argmax::soft_argmax(&huge).unwrap_err().to_string();
    assert!(e.contains("4096 x 2048"), "{e}");
    let coords = soft_argmax::soft_argmax(&x).unwrap();
    let wrong = upload(&gpu, &[0.0; 6], &[1, 3, 2]);
    let e = soft_argmax::soft_argmax_backward(&x, &coords, &wrong)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("soft_argmax_backward") && e.contains("[1, 3, 2]"),
        "{e}"
    );
    let e = soft_argmax::soft_argmax_spread(&x, &wrong)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("soft_argmax_spread") && e.contains("[1, 3, 2]"),
        "{e}"
    );
}
