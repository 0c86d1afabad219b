//! Detection losses (smooth-L1, BCE with logits, softmax cross-entropy) with
//! mean and sum reductions against f64 references of torch's formulas, and
//! their gradients against finite differences of those references; smooth-L1
//! and BCE also with per-element weights (some exactly zero, whose gradient
//! must be exactly zero).
//! Tolerance 1e-5 relative to the largest element (f32 exp / log, sums of up
//! to a few thousand terms). A NaN input gives a NaN loss; so does a class
//! index out of range.

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::det_loss::{self, Reduction};
use rope_gpu::Tensor;

/// Sums the terms, each times its weight, and scales the sum for a mean.
fn reduce(terms: Vec<f64>, w: &[f64], reduction: Reduction) -> f64 {
    assert_eq!(terms.len(), w.len(), "weights");
    let n = terms.len() as f64;
    let sum: f64 = terms.into_iter().zip(w).map(|(l, w)| l * w).sum();
    match reduction {
        Reduction::Mean => sum / n,
        Reduction::Sum => sum,
    }
}

fn smooth_l1_ref(x: &[f64], t: &[f64], w: &[f64], beta: f64, r: Reduction) -> f64 {
    let terms = x.iter().zip(t).map(|(x, t)| {
        let d = (x - t).abs();
        if d < beta {
            0.5 * d * d / beta
        } else {
            d - 0.5 * beta
        }
    });
    reduce(terms.collect(), w, r)
}

fn bce_ref(x: &[f64], t: &[f64], w: &[f64], r: Reduction) -> f64 {
    let terms = x
        .iter()
        .zip(t)
        .map(|(x, t)| x.max(0.0) - x * t + (1.0 + (-x.abs()).exp()).ln());
    reduce(terms.collect(), w, r)
}

fn cross_entropy_ref(x: &[f64], classes: &[usize], k: usize, r: Reduction) -> f64 {
    let terms = x.chunks(k).zip(classes).map(|(row, &c)| {
        let top = row.iter().cloned().fold(f64::MIN, f64::max);
        let lse = top + row.iter().map(|v| (v - top).exp()).sum::<f64>().ln();
        lse - row[c]
    });
    reduce(terms.collect(), &vec![1.0; classes.len()], r)
}

const REDUCTIONS: [Reduction; 2] = [Reduction::Mean, Reduction::Sum];

/// Checks loss and gradient of `var_loss` against the scalar `reference`;
/// returns the gradient.
fn check(
    what: &str,
    x: &[f64],
    shape: &[usize],
    reference: &dyn Fn(&[f64]) -> f64,
    var_loss: &dyn Fn(&Var) -> Var,
) -> Vec<f64> {
    let gpu = gpu();
    let v = Var::param(upload(&gpu, x, shape));
    let loss = var_loss(&v);
    assert_close(what, &download(loss.value()), &[reference(x)], 1e-5);
    loss.backward().unwrap();
    let f = |x: &[f64]| vec![reference(x)];
    let numeric = numeric_vjp(&f, x, &[1.0]);
    let got = download(v.grad().as_ref().unwrap());
    assert_close(&format!("{what} backward"), &got, &numeric, 1e-5);
    got
}

/// `x` with |x - t| kept away from smooth-L1's kink at beta (finite differences).
fn away_from_kink(x: &[f64], t: &[f64], beta: f64) -> Vec<f64> {
    x.iter()
        .zip(t)
        .map(|(x, t)| {
            if ((x - t).abs() - beta).abs() < 1e-3 {
                x + 0.01
            } else {
                *x
            }
        })
        .collect()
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
        let ones = vec![1.0; n];
        let (tt, pt) = (upload(&gpu, &t, &shape), upload(&gpu, &p, &shape));
        for red in REDUCTIONS {
            for beta in [1.0 / 9.0, 1.0, 0.0] {
                let x = away_from_kink(&x, &t, beta);
                let what = format!("smooth_l1 beta {beta} {shape:?} {red:?}");
                let f = |x: &[f64]| smooth_l1_ref(x, &t, &ones, beta, red);
                check(&what, &x, &shape, &f, &|v| {
                    v.smooth_l1(&tt, beta as f32, red).unwrap()
                });
            }
            let what = format!("bce {shape:?} {red:?}");
            let f = |x: &[f64]| bce_ref(x, &p, &ones, red);
            check(&what, &x, &shape, &f, &|v| {
                v.bce_with_logits(&pt, red).unwrap()
            });
        }
    }
}

#[test]
fn weighted_smooth_l1_and_bce_match_reference() {
    let gpu = gpu();
    let mut r = rng(62);
    // the last shape spans several workgroups
    for shape in [vec![1], vec![7, 4], vec![3, 5, 9], vec![2, 9, 31]] {
        let n: usize = shape.iter().product();
        let x: Vec<f64> = random(&mut r, n).iter().map(|v| v * 3.0).collect();
        let t = random(&mut r, n);
        let p: Vec<f64> = t.iter().map(|v| (v + 1.0) / 2.0).collect();
        // random weights of both signs, every third one exactly zero
        let w: Vec<f64> = random(&mut r, n)
            .iter()
            .enumerate()
            .map(|(i, v)| if i % 3 == 1 { 0.0 } else { v * 2.0 })
            .collect();
        let (tt, pt, wt) = (
            upload(&gpu, &t, &shape),
            upload(&gpu, &p, &shape),
            upload(&gpu, &w, &shape),
        );
        let zero_grad_where_unweighted = |what: &str, grad: &[f64]| {
            for (i, (g, w)) in grad.iter().zip(&w).enumerate() {
                assert!(*w != 0.0 || *g == 0.0, "{what}: gradient {g} at {i}");
            }
        };
        for red in REDUCTIONS {
            for beta in [1.0 / 9.0, 1.0, 0.0] {
                let x = away_from_kink(&x, &t, beta);
                let what = format!("weighted smooth_l1 beta {beta} {shape:?} {red:?}");
                let f = |x: &[f64]| smooth_l1_ref(x, &t, &w, beta, red);
                let grad = check(&what, &x, &shape, &f, &|v| {
                    v.weighted_smooth_l1(&tt, &wt, beta as f32, red).unwrap()
                });
                zero_grad_where_unweighted(&what, &grad);
            }
            let what = format!("weighted bce {shape:?} {red:?}");
            let f = |x: &[f64]| bce_ref(x, &p, &w, red);
            let grad = check(&what, &x, &shape, &f, &|v| {
                v.weighted_bce_with_logits(&pt, &wt, red).unwrap()
            });
            zero_grad_where_unweighted(&what, &grad);
        }
    }
}

/// The use the weights are for: an RPN's loss over its sampled anchors as the
/// unweighted mean over those anchors gathered, and weights of one as no
/// weights, bit for bit.
#[test]
fn weighted_losses_select_a_subset() {
    let gpu = gpu();
    let mut r = rng(63);
    let (anchors, sampled) = (1001, 256);
    let x: Vec<f64> = random(&mut r, anchors).iter().map(|v| v * 3.0).collect();
    let t: Vec<f64> = random(&mut r, anchors)
        .iter()
        .map(|v| (v + 1.0) / 2.0)
        .collect();
    let picked: Vec<usize> = (0..sampled).map(|i| (i * 389 + 17) % anchors).collect();
    let mut w = vec![0.0; anchors];
    for &i in &picked {
        w[i] = 1.0 / sampled as f64;
    }
    let gather = |v: &[f64]| -> Vec<f64> { picked.iter().map(|&i| v[i]).collect() };
    let up = |v: &[f64]| upload(&gpu, v, &[v.len()]);
    let (tt, wt, ones) = (up(&t), up(&w), up(&vec![1.0; anchors]));
    let (sub_t, sub_x) = (up(&gather(&t)), gather(&x));
    type Loss<'a> = &'a dyn Fn(&Var, &Tensor, Option<&Tensor>, Reduction) -> Var;
    let smooth: Loss = &|v, t, w, red| match w {
        Some(w) => v.weighted_smooth_l1(t, w, 1.0 / 9.0, red).unwrap(),
        None => v.smooth_l1(t, 1.0 / 9.0, red).unwrap(),
    };
    let bce: Loss = &|v, t, w, red| match w {
        Some(w) => v.weighted_bce_with_logits(t, w, red).unwrap(),
        None => v.bce_with_logits(t, red).unwrap(),
    };
    let run = |loss: Loss, x: &[f64], t: &Tensor, w: Option<&Tensor>, red| {
        let v = Var::param(up(x));
        let l = loss(&v, t, w, red);
        l.backward().unwrap();
        let grad = download(v.grad().as_ref().unwrap());
        (download(l.value()), grad)
    };
    for (name, loss) in [("smooth_l1", smooth), ("bce", bce)] {
        let (l, g) = run(loss, &x, &tt, Some(&wt), Reduction::Sum);
        let (sub_l, sub_g) = run(loss, &sub_x, &sub_t, None, Reduction::Mean);
        assert_close(&format!("{name} subset"), &l, &sub_l, 1e-5);
        assert_close(
            &format!("{name} subset backward"),
            &gather(&g),
            &sub_g,
            1e-5,
        );
        let mut others = g.iter().zip(&w).filter(|(_, w)| **w == 0.0);
        assert!(
            others.all(|(g, _)| *g == 0.0),
            "{name}: gradient off the subset"
        );
        for red in REDUCTIONS {
            let plain = run(loss, &x, &tt, None, red);
            let one = run(loss, &x, &tt, Some(&ones), red);
            assert_eq!(plain, one, "{name} {red:?}: weights of one");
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
        let l = det_loss::elementwise_loss(loss, &x, &t, None, mean).unwrap();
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

#[test]
fn weighted_losses_reject_bad_weights() {
    let gpu = gpu();
    let x = upload(&gpu, &[0.0; 6], &[2, 3]);
    let w = upload(&gpu, &[1.0; 6], &[3, 2]);
    let mean = Reduction::Mean;
    let v = Var::param(x.clone());
    let e = v
        .weighted_smooth_l1(&x, &w, 1.0, mean)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("smooth_l1") && e.contains("[2, 3]") && e.contains("weights [3, 2]"),
        "{e}"
    );
    let e = v
        .weighted_bce_with_logits(&x, &w, mean)
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("bce_logits") && e.contains("weights [3, 2]"),
        "{e}"
    );
    let smooth = det_loss::Elementwise::SmoothL1 { beta: 1.0 };
    let grad = upload(&gpu, &[1.0], &[1]);
    let e = det_loss::elementwise_loss_backward(smooth, &x, &x, Some(&w), mean, &grad)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("smooth_l1_backward") && e.contains("weights [3, 2]"),
        "{e}"
    );
    let ints = Tensor::from_u32(&gpu, &[1; 6], &[2, 3]).unwrap();
    let e = v
        .weighted_bce_with_logits(&x, &ints, mean)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("bce_logits") && e.contains("F32"), "{e}");
}
