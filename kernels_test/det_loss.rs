//! Detection losses (smooth-L1, BCE with logits, softmax cross-entropy) with
//! mean and sum reductions against f64 references of torch's formulas, and
//! their gradients against finite differences of those references.
//! Tolerance 1e-5 relative to the largest element (f32 exp / log, sums of up
//! to a few thousand terms). A NaN input gives a NaN loss; so does a class
//! index out of range.

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::det_loss::{self, Reduction};
use rope_gpu::Tensor;

fn reduce(terms: Vec<f64>, reduction: Reduction) -> f64 {
    let n = terms.len() as f64;
    let sum: f64 = terms.into_iter().sum();
    match reduction {
        Reduction::Mean => sum / n,
        Reduction::Sum => sum,
    }
}

fn smooth_l1_ref(x: &[f64], t: &[f64], beta: f64, r: Reduction) -> f64 {
    let terms = x.iter().zip(t).map(|(x, t)| {
        let d = (x - t).abs();
        if d < beta {
            0.5 * d * d / beta
        } else {
            d - 0.5 * beta
        }
    });
    reduce(terms.collect(), r)
}

fn bce_ref(x: &[f64], t: &[f64], r: Reduction) -> f64 {
    let terms = x
        .iter()
        .zip(t)
        .map(|(x, t)| x.max(0.0) - x * t + (1.0 + (-x.abs()).exp()).ln());
    reduce(terms.collect(), r)
}

fn cross_entropy_ref(x: &[f64], classes: &[usize], k: usize, r: Reduction) -> f64 {
    let terms = x.chunks(k).zip(classes).map(|(row, &c)| {
        let top = row.iter().cloned().fold(f64::MIN, f64::max);
        let lse = top + row.iter().map(|v| (v - top).exp()).sum::<f64>().ln();
        lse - row[c]
    });
    reduce(terms.collect(), r)
}

const REDUCTIONS: [Reduction; 2] = [Reduction::Mean, Reduction::Sum];

/// Checks loss and gradient of `var_loss` against the scalar `reference`.
fn check(
    what: &str,
    x: &[f64],
    shape: &[usize],
    reference: &dyn Fn(&[f64]) -> f64,
    var_loss: &dyn Fn(&Var) -> Var,
) {
    let gpu = gpu();
    let v = Var::param(upload(&gpu, x, shape));
    let loss = var_loss(&v);
    assert_close(what, &download(loss.value()), &[reference(x)], 1e-5);
    loss.backward().unwrap();
    let f = |x: &[f64]| vec![reference(x)];
    let numeric = numeric_vjp(&f, x, &[1.0]);
    let got = download(v.grad().as_ref().unwrap());
    assert_close(&format!("{what} backward"), &got, &numeric, 1e-5);
}

#[test]
fn smooth_l1_and_bce_match_reference() {
    let gpu = gpu();
    let mut r = rng(60);
    for shape in [vec![1], vec![7, 4], vec![3, 5, 9]] {
        let n: usize = shape.iter().product();
        let x: Vec<f64> = random(&mut r, n).iter().map(|v| v * 3.0).collect();
        let t = random(&mut r, n);
        // BCE targets are probabilities
        let p: Vec<f64> = t.iter().map(|v| (v + 1.0) / 2.0).collect();
        let (tt, pt) = (upload(&gpu, &t, &shape), upload(&gpu, &p, &shape));
        for red in REDUCTIONS {
            for beta in [1.0 / 9.0, 1.0, 0.0] {
                // keep |x - t| away from the kink at beta for finite differences
                let x: Vec<f64> = x
                    .iter()
                    .zip(&t)
                    .map(|(x, t)| {
                        if ((x - t).abs() - beta).abs() < 1e-3 {
                            x + 0.01
                        } else {
                            *x
                        }
                    })
                    .collect();
                let what = format!("smooth_l1 beta {beta} {shape:?} {red:?}");
                let f = |x: &[f64]| smooth_l1_ref(x, &t, beta, red);
                check(&what, &x, &shape, &f, &|v| {
                    v.smooth_l1(&tt, beta as f32, red).unwrap()
                });
            }
            let what = format!("bce {shape:?} {red:?}");
            let f = |x: &[f64]| bce_ref(x, &p, red);
            check(&what, &x, &shape, &f, &|v| {
                v.bce_with_logits(&pt, red).unwrap()
            });
        }
    }
}

#[test]
fn cross_entropy_matches_reference() {
    let gpu = gpu();
    let mut r = rng(61);
    // (rows, classes): ROPE's box classifier has 1 + objects classes
    for (rows, k) in [(1, 1), (5, 2), (37, 16), (300, 3)] {
        let x: Vec<f64> = random(&mut r, rows * k).iter().map(|v| v * 4.0).collect();
        let classes: Vec<usize> = (0..rows).map(|i| (i * 7 + 3) % k).collect();
        let as_u32: Vec<u32> = classes.iter().map(|&c| c as u32).collect();
        let as_i32: Vec<i32> = classes.iter().map(|&c| c as i32).collect();
        let targets = [
            Tensor::from_u32(&gpu, &as_u32, &[rows]).unwrap(),
            Tensor::from_i32(&gpu, &as_i32, &[rows]).unwrap(),
        ];
        for (red, ct) in REDUCTIONS.into_iter().zip(&targets) {
            let what = format!("cross_entropy {rows}x{k} {red:?} {:?}", ct.dtype());
            let f = |x: &[f64]| cross_entropy_ref(x, &classes, k, red);
            check(&what, &x, &[rows, k], &f, &|v| {
                v.cross_entropy(ct, red).unwrap()
            });
        }
    }
}

#[test]
fn detection_losses_propagate_nan_and_bad_classes() {
    let gpu = gpu();
    let x = upload(&gpu, &[0.5, f64::NAN, 1.0, 2.0], &[2, 2]);
    let t = upload(&gpu, &[0.0; 4], &[2, 2]);
    let mean = Reduction::Mean;
    let smooth = det_loss::Elementwise::SmoothL1 { beta: 1.0 };
    let bce = det_loss::Elementwise::BceWithLogits;
    for loss in [smooth, bce] {
        let l = det_loss::elementwise_loss(loss, &x, &t, mean).unwrap();
        assert!(l.item().unwrap().is_nan(), "{loss:?}");
    }
    let ok = upload(&gpu, &[0.5, 0.1, 1.0, 2.0], &[2, 2]);
    for bad in [
        Tensor::from_u32(&gpu, &[0, 2], &[2]).unwrap(),
        Tensor::from_i32(&gpu, &[-1, 1], &[2]).unwrap(),
    ] {
        let l = det_loss::cross_entropy(&ok, &bad, mean).unwrap();
        assert!(l.item().unwrap().is_nan(), "class out of range");
    }
}

#[test]
fn detection_losses_reject_bad_shapes() {
    let gpu = gpu();
    let x = upload(&gpu, &[0.0; 6], &[2, 3]);
    let t = upload(&gpu, &[0.0; 6], &[3, 2]);
    let mean = Reduction::Mean;
    let e = Var::param(x.clone())
        .smooth_l1(&t, 1.0, mean)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("smooth_l1") && e.contains("[3, 2]"), "{e}");
    assert!(Var::param(x.clone()).smooth_l1(&x, -1.0, mean).is_err());
    let e = Var::param(x.clone())
        .bce_with_logits(&t, mean)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("bce_logits"), "{e}");
    let classes = Tensor::from_u32(&gpu, &[0, 1, 2], &[3]).unwrap();
    let e = det_loss::cross_entropy(&x, &classes, mean)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cross_entropy") && e.contains("[3]"), "{e}");
    let floats = upload(&gpu, &[0.0, 1.0], &[2]);
    assert!(det_loss::cross_entropy(&x, &floats, mean).is_err());
}
