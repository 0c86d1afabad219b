//! JSD heatmap loss (ROPE-SPEC section 2) against an f64 reference and the
//! dsntnn-style PyTorch goldens (tools/gen_loss_goldens.py), with its gradient
//! w.r.t. the logits (the reference gradient checked by finite differences).
//! Tolerances, relative to the largest element: loss 1e-5, gradient 1e-4
//! (f32 logs of values down to 1e-24 summed over up to 12544 pixels);
//! goldens 1e-5 / 1e-4 likewise.
//! Defined edge cases: no valid map gives loss 0 and a zero gradient; targets
//! are used as given (no renormalisation, so a map summing to 2 is allowed);
//! a NaN in a valid map's logits or targets gives a NaN loss, in an invalid
//! map it is ignored.

use crate::common::*;
use crate::softmax::{logits, softmax_ref, softmax_vjp, FD_MAX, SHAPES};
use rope_gpu::autograd::Var;
use rope_gpu::ops::jsd;
use rope_gpu::{Gpu, Tensor};

const EPS: f64 = 1e-24;

fn jsd_terms(p: f64, g: f64) -> f64 {
    let lm = (0.5 * (p + g) + EPS).ln();
    0.5 * (p * ((p + EPS).ln() - lm) + g * ((g + EPS).ln() - lm))
}

fn valid_count(mask: &[bool]) -> f64 {
    mask.iter().filter(|&&v| v).count().max(1) as f64
}

fn jsd_ref(x: &[f64], t: &[f64], mask: &[bool], size: usize) -> f64 {
    let p = softmax_ref(x, size);
    let total: f64 = (0..mask.len())
        .filter(|&m| mask[m])
        .map(|m| {
            (m * size..(m + 1) * size)
                .map(|i| jsd_terms(p[i], t[i]))
                .sum::<f64>()
        })
        .sum();
    total / valid_count(mask)
}

fn jsd_grad_ref(x: &[f64], t: &[f64], mask: &[bool], size: usize) -> Vec<f64> {
    let p = softmax_ref(x, size);
    let dp: Vec<f64> = p
        .iter()
        .zip(t)
        .map(|(&p, &g)| {
            let m = 0.5 * (p + g);
            0.5 * ((p + EPS).ln() - (m + EPS).ln() + p / (p + EPS) - m / (m + EPS))
        })
        .collect();
    let scale = 1.0 / valid_count(mask);
    softmax_vjp(x, &dp, size)
        .iter()
        .enumerate()
        .map(|(i, d)| if mask[i / size] { d * scale } else { 0.0 })
        .collect()
}

/// Random positive distributions per map, times `total`.
fn targets(r: &mut rand_chacha::ChaCha8Rng, n: usize, size: usize, total: f64) -> Vec<f64> {
    let raw: Vec<f64> = random(r, n).iter().map(|v| v + 1.0).collect();
    raw.chunks(size)
        .flat_map(|m| {
            let s: f64 = m.iter().sum();
            m.iter().map(move |v| (v / s * total) as f32 as f64)
        })
        .collect()
}

/// The mask as u32 or f32 values.
fn mask_tensor(gpu: &Gpu, mask: &[bool], as_f32: bool) -> Tensor {
    if !as_f32 {
        let m: Vec<u32> = mask.iter().map(|&v| v as u32).collect();
        Tensor::from_u32(gpu, &m, &[mask.len()]).unwrap()
    } else {
        let m: Vec<f64> = mask.iter().map(|&v| v as u8 as f64).collect();
        upload(gpu, &m, &[mask.len()])
    }
}

#[test]
fn jsd_loss_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(41);
    for (case, (n, c, h, w)) in SHAPES.into_iter().enumerate() {
        let (maps, size) = (n * c, h * w);
        let x = logits(&mut r, maps * size);
        // the last case's targets sum to 2 per map: used as given
        let total = if case == SHAPES.len() - 1 { 2.0 } else { 1.0 };
        let t = targets(&mut r, maps * size, size, total);
        // every third map invalid, but never all
        let mask: Vec<bool> = (0..maps).map(|m| m % 3 != 2 || maps == 1).collect();
        let what = format!("jsd {n}x{c}x{h}x{w}");
        let shape = [n, c, h, w];
        let v = Var::param(upload(&gpu, &x, &shape));
        let loss = v
            .jsd_loss(
                &upload(&gpu, &t, &shape),
                &mask_tensor(&gpu, &mask, case % 2 == 1),
            )
            .unwrap();
        let want = jsd_ref(&x, &t, &mask, size);
        assert_close(&what, &download(loss.value()), &[want], 1e-5);
        loss.backward().unwrap();
        let grad = jsd_grad_ref(&x, &t, &mask, size);
        if x.len() <= FD_MAX {
            let f = |x: &[f64]| vec![jsd_ref(x, &t, &mask, size)];
            assert_grad_matches_fd(&what, &f, &x, &[1.0], &grad);
        }
        let got = download(v.grad().as_ref().unwrap());
        assert_close(&format!("{what} backward"), &got, &grad, 1e-4);
    }
}

#[test]
fn jsd_loss_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("jsd");
    assert_eq!(gold.cases(".loss"), 3);
    for i in 0..gold.cases(".loss") {
        let c = |s: &str| format!("case{i}.{s}");
        let x = gold.var(&gpu, &c("logits"));
        let (t, shape) = gold.get(&c("targets"));
        let mask = upload(&gpu, &gold.values(&c("mask")), &[shape[0] * shape[1]]);
        let loss = x.jsd_loss(&upload(&gpu, &t, &shape), &mask).unwrap();
        let want = gold.values(&c("loss"));
        assert_close(&c("loss"), &download(loss.value()), &want, 1e-5);
        loss.backward().unwrap();
        let got = download(x.grad().as_ref().unwrap());
        assert_close(&c("dlogits"), &got, &gold.values(&c("dlogits")), 1e-4);
    }
}

#[test]
fn jsd_loss_without_valid_maps_is_zero_with_zero_gradient() {
    let gpu = gpu();
    let mut r = rng(42);
    let x = logits(&mut r, 2 * 3 * 20);
    let t = targets(&mut r, x.len(), 20, 1.0);
    for as_f32 in [false, true] {
        let v = Var::param(upload(&gpu, &x, &[2, 3, 4, 5]));
        let mask = mask_tensor(&gpu, &[false; 6], as_f32);
        let loss = v.jsd_loss(&upload(&gpu, &t, &[2, 3, 4, 5]), &mask).unwrap();
        assert_eq!(loss.value().item().unwrap(), 0.0);
        loss.backward().unwrap();
        assert!(download(v.grad().as_ref().unwrap())
            .iter()
            .all(|&g| g == 0.0));
    }
}

#[test]
fn jsd_loss_propagates_nan_of_valid_maps_only() {
    let gpu = gpu();
    let mut r = rng(43);
    let shape = [1, 2, 3, 3];
    let x = logits(&mut r, 18);
    let t = targets(&mut r, 18, 9, 1.0);
    let loss_of = |x: &[f64], t: &[f64], mask: &[bool]| {
        let l = jsd::jsd_loss(
            &upload(&gpu, x, &shape),
            &upload(&gpu, t, &shape),
            &mask_tensor(&gpu, mask, false),
        );
        l.unwrap().loss.item().unwrap()
    };
    let mut bad_x = x.clone();
    bad_x[12] = f64::NAN;
    assert!(loss_of(&bad_x, &t, &[true, true]).is_nan());
    assert!(loss_of(&bad_x, &t, &[true, false]).is_finite());
    let mut bad_t = t.clone();
    bad_t[3] = f64::NAN;
    assert!(loss_of(&x, &bad_t, &[true, true]).is_nan());
}

#[test]
fn jsd_loss_rejects_bad_inputs() {
    let gpu = gpu();
    let x = upload(&gpu, &[0.0; 24], &[2, 3, 2, 2]);
    let mask = Tensor::from_u32(&gpu, &[1; 6], &[6]).unwrap();
    let wrong_t = upload(&gpu, &[0.25; 24], &[2, 3, 4, 1]);
    let e = jsd::jsd_loss(&x, &wrong_t, &mask)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("jsd_loss") && e.contains("[2, 3, 4, 1]"), "{e}");
    let t = upload(&gpu, &[0.25; 24], &[2, 3, 2, 2]);
    let short = Tensor::from_u32(&gpu, &[1; 5], &[5]).unwrap();
    let e = jsd::jsd_loss(&x, &t, &short).err().unwrap().to_string();
    assert!(e.contains("mask [5]"), "{e}");
    let ints = Tensor::from_i32(&gpu, &[1; 6], &[6]).unwrap();
    assert!(jsd::jsd_loss(&x, &t, &ints).is_err());
    let flat = upload(&gpu, &[0.0; 24], &[6, 4]);
    assert!(jsd::jsd_loss(&flat, &t, &mask).is_err());
}
