//! Adam and SGD updates against f64 references of torch's formulas and
//! torch.optim.Adam goldens (tools/gen_loss_goldens.py), and the learning-rate
//! schedule's values. Tolerances, relative to the largest element: parameters
//! and moments 1e-6; the update of a golden step (param after - before, ~lr)
//! 2e-3, one f32 rounding of a parameter near 1 being ~6e-4 of the update.

use crate::common::*;
use rope_gpu::autograd::{sgd_step, Adam, Var};
use rope_gpu::ops::optim::{adam_update, sgd_update, AdamConfig, LrSchedule};
use rope_gpu::Tensor;

/// torch's Adam step in f64: returns (param, m, v).
fn adam_ref(
    p: &[f64],
    g: &[f64],
    m: &[f64],
    v: &[f64],
    c: &AdamConfig,
    lr: f64,
    t: i32,
) -> [Vec<f64>; 3] {
    let (b1, b2) = (c.beta1, c.beta2);
    let step_size = lr / (1.0 - b1.powi(t));
    let sqrt_bias2 = (1.0 - b2.powi(t)).sqrt();
    let mut out = [p.to_vec(), m.to_vec(), v.to_vec()];
    for i in 0..p.len() {
        let g = g[i] + c.weight_decay * p[i];
        let mi = b1 * m[i] + (1.0 - b1) * g;
        let vi = b2 * v[i] + (1.0 - b2) * g * g;
        out[0][i] = p[i] - step_size * mi / (vi.sqrt() / sqrt_bias2 + c.eps);
        out[1][i] = mi;
        out[2][i] = vi;
    }
    out
}

#[test]
fn adam_update_matches_reference() {
    let gpu = gpu();
    let mut r = rng(50);
    for (len, weight_decay) in [(1, 0.0), (15, 0.0), (1001, 0.01)] {
        let config = AdamConfig {
            weight_decay,
            ..AdamConfig::default()
        };
        let mut state = [random(&mut r, len), vec![0.0; len], vec![0.0; len]];
        let tensors = state.clone().map(|s| upload(&gpu, &s, &[len]));
        for t in 1..=3 {
            let g = random(&mut r, len);
            let [p, m, v] = &tensors;
            let lr = 1e-3;
            adam_update(p, &upload(&gpu, &g, &[len]), m, v, &config, lr, t).unwrap();
            let [sp, sm, sv] = &state;
            state = adam_ref(sp, &g, sm, sv, &config, lr as f64, t as i32);
            for (what, got, want) in [
                ("param", p, &state[0]),
                ("m", m, &state[1]),
                ("v", v, &state[2]),
            ] {
                assert_close(
                    &format!("adam {len} step {t} {what}"),
                    &download(got),
                    want,
                    1e-6,
                );
            }
        }
    }
}

#[test]
fn adam_step_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("adam");
    assert_eq!(gold.cases(".weight_decay"), 2);
    for i in 0..2 {
        let c = |s: &str| format!("case{i}.{s}");
        let config = AdamConfig {
            weight_decay: gold.values(&c("weight_decay"))[0],
            ..AdamConfig::default()
        };
        let (mut before, shape) = gold.get(&c("param"));
        let mut moments = [vec![0.0; before.len()], vec![0.0; before.len()]];
        for s in 0..3 {
            let k = |t: &str| c(&format!("step{s}.{t}"));
            // every step starts from torch's state, so errors do not compound
            let p = upload(&gpu, &before, &shape);
            let [m, v] = moments.clone().map(|x| upload(&gpu, &x, &shape));
            let g = upload(&gpu, &gold.values(&k("grad")), &shape);
            adam_update(&p, &g, &m, &v, &config, 2e-4, s + 1).unwrap();
            let after = gold.values(&k("param"));
            let got = download(&p);
            assert_close(&k("param"), &got, &after, 1e-6);
            let delta =
                |x: &[f64]| -> Vec<f64> { x.iter().zip(&before).map(|(a, b)| a - b).collect() };
            assert_close(&k("update"), &delta(&got), &delta(&after), 2e-3);
            moments = [gold.values(&k("m")), gold.values(&k("v"))];
            assert_close(&k("m"), &download(&m), &moments[0], 1e-6);
            assert_close(&k("v"), &download(&v), &moments[1], 1e-6);
            before = after;
        }
    }
}

/// A parameter whose gradient is `g` (through a graph, as in training).
fn set_grad(param: &Var, g: &[f64]) {
    param.zero_grad();
    let y = param.scale_shift(1.0, 0.0).unwrap();
    y.backward_with(upload(param.value().gpu(), g, param.shape()))
        .unwrap();
}

#[test]
fn adam_optimiser_steps_parameters_with_gradients_only() {
    let gpu = gpu();
    let mut r = rng(51);
    let config = AdamConfig::default();
    let a0 = random(&mut r, 15);
    let b0 = random(&mut r, 4);
    let a = Var::param(upload(&gpu, &a0, &[3, 5]));
    let b = Var::param(upload(&gpu, &b0, &[4]));
    let mut adam = Adam::new(config);
    let mut want = [a0, vec![0.0; 15], vec![0.0; 15]];
    for t in 1..=2 {
        let g = random(&mut r, 15);
        set_grad(&a, &g);
        adam.step(&[a.clone(), b.clone()], 2e-4).unwrap();
        let [p, m, v] = &want;
        want = adam_ref(p, &g, m, v, &config, 2e-4, t);
        assert_close("adam param", &download(a.value()), &want[0], 1e-6);
    }
    assert_eq!(download(b.value()), b0, "no gradient, no update");
    let e = adam.step(&[a], 2e-4).unwrap_err().to_string();
    assert!(e.contains("adam") && e.contains("1 parameters"), "{e}");
}

#[test]
fn sgd_matches_reference() {
    let gpu = gpu();
    let mut r = rng(52);
    let (p0, g) = (random(&mut r, 37), random(&mut r, 37));
    let want: Vec<f64> = p0
        .iter()
        .zip(&g)
        .map(|(p, g)| p - 0.1f32 as f64 * (g + 0.01f32 as f64 * p))
        .collect();
    let p = upload(&gpu, &p0, &[37]);
    sgd_update(&p, &upload(&gpu, &g, &[37]), 0.1, 0.01).unwrap();
    assert_close("sgd", &download(&p), &want, 1e-6);
    let v = Var::param(upload(&gpu, &p0, &[37]));
    set_grad(&v, &g);
    sgd_step(std::slice::from_ref(&v), 0.1, 0.01).unwrap();
    assert_close("sgd_step", &download(v.value()), &want, 1e-6);
}

#[test]
fn optimiser_updates_reject_mismatched_tensors() {
    let gpu = gpu();
    let p = upload(&gpu, &[1.0; 6], &[6]);
    let g = upload(&gpu, &[1.0; 6], &[2, 3]);
    let e = sgd_update(&p, &g, 0.1, 0.0).unwrap_err().to_string();
    assert!(e.contains("sgd") && e.contains("[2, 3]"), "{e}");
    let m = Tensor::zeros(&gpu, &[6]).unwrap();
    let e = adam_update(&p, &g, &m, &m, &AdamConfig::default(), 0.1, 1)
        .unwrap_err()
        .to_string();
    assert!(e.contains("adam"), "{e}");
}

#[test]
fn rope_schedule_warms_up_then_decays() {
    let s = LrSchedule::rope(500, &[60, 120, 170]);
    assert_eq!(s.warmup_iters, 499);
    let close =
        |got: f32, want: f64| assert!((got as f64 - want).abs() <= 1e-6 * want, "{got} vs {want}");
    close(s.lr(0, 0), 2e-7);
    let alpha = 250.0 / 499.0;
    close(s.lr(0, 250), 2e-4 * (1e-3 * (1.0 - alpha) + alpha));
    close(s.lr(0, 499), 2e-4);
    close(s.lr(1, 0), 2e-4);
    close(s.lr(59, 499), 2e-4);
    close(s.lr(60, 0), 2e-4 * 0.2);
    close(s.lr(120, 3), 2e-4 * 0.04);
    close(s.lr(199, 0), 2e-4 * 0.008);
    assert_eq!(LrSchedule::rope(5000, &[]).warmup_iters, 1000);
    // one iteration per epoch: no warm-up, no division by zero
    close(LrSchedule::rope(1, &[]).lr(0, 0), 2e-4);
}
