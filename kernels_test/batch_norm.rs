//! Batch norm in training (batch statistics, running-statistic update) and
//! evaluation (running statistics) against f64 references, and its gradients.
//! Tolerance 1e-5 relative (means and variances are f32 sums).

use crate::common::*;
use rope_gpu::autograd::{BatchNormState, Var};

const EPS: f64 = 1e-5;

fn stats(x: &[f64], s: [usize; 4]) -> (Vec<f64>, Vec<f64>) {
    let per = (s[0] * s[2] * s[3]) as f64;
    let ch = |i: usize| (i / (s[2] * s[3])) % s[1];
    let mut mean = vec![0.0; s[1]];
    x.iter()
        .enumerate()
        .for_each(|(i, v)| mean[ch(i)] += v / per);
    let mut var = vec![0.0; s[1]];
    x.iter()
        .enumerate()
        .for_each(|(i, v)| var[ch(i)] += (v - mean[ch(i)]).powi(2) / per);
    (mean, var)
}

fn normalize_ref(
    x: &[f64],
    s: [usize; 4],
    gamma: &[f64],
    beta: &[f64],
    mean: &[f64],
    var: &[f64],
) -> Vec<f64> {
    let ch = |i: usize| (i / (s[2] * s[3])) % s[1];
    x.iter()
        .enumerate()
        .map(|(i, v)| (v - mean[ch(i)]) / (var[ch(i)] + EPS).sqrt() * gamma[ch(i)] + beta[ch(i)])
        .collect()
}

fn train_ref(x: &[f64], s: [usize; 4], gamma: &[f64], beta: &[f64]) -> Vec<f64> {
    let (mean, var) = stats(x, s);
    normalize_ref(x, s, gamma, beta, &mean, &var)
}

#[test]
fn batch_norm_training_matches_reference_and_updates_running_stats() {
    let gpu = gpu();
    let mut r = rng(40);
    for s in [
        [2, 3, 5, 7],
        [1, 4, 3, 3],
        [4, 1, 1, 9],
        [3, 5, 2, 1],
        [3, 2, 4, 6],
        [2, 3, 1, 8],
    ] {
        let n: usize = s.iter().product();
        let x: Vec<f64> = random(&mut r, n).iter().map(|v| 3.0 * v + 0.5).collect();
        let (gamma, beta, rm, rv, g) = (
            random(&mut r, s[1]),
            random(&mut r, s[1]),
            random(&mut r, s[1]),
            random(&mut r, s[1])
                .iter()
                .map(|v| v.abs() + 0.5)
                .collect::<Vec<_>>(),
            random(&mut r, n),
        );
        let state = BatchNormState {
            running_mean: upload(&gpu, &rm, &[s[1]]),
            running_var: upload(&gpu, &rv, &[s[1]]),
            momentum: 0.1,
            eps: EPS as f32,
        };
        let (vx, vg, vb) = (
            Var::param(upload(&gpu, &x, &s)),
            Var::param(upload(&gpu, &gamma, &[s[1]])),
            Var::param(upload(&gpu, &beta, &[s[1]])),
        );
        let y = vx.batch_norm(&vg, &vb, &state, true).unwrap();
        assert_close(
            "batch_norm train",
            &download(y.value()),
            &train_ref(&x, s, &gamma, &beta),
            1e-5,
        );
        let (mean, var) = stats(&x, s);
        let per = (s[0] * s[2] * s[3]) as f64;
        let unbiased = |v: f64| if per > 1.0 { v * per / (per - 1.0) } else { v };
        let want_rm: Vec<f64> = rm
            .iter()
            .zip(&mean)
            .map(|(r, m)| 0.9 * r + 0.1 * m)
            .collect();
        let want_rv: Vec<f64> = rv
            .iter()
            .zip(&var)
            .map(|(r, v)| 0.9 * r + 0.1 * unbiased(*v))
            .collect();
        assert_close(
            "running mean",
            &download(&state.running_mean),
            &want_rm,
            1e-5,
        );
        assert_close("running var", &download(&state.running_var), &want_rv, 1e-5);
        y.backward_with(upload(&gpu, &g, &s)).unwrap();
        let dx = numeric_vjp(&|x| train_ref(x, s, &gamma, &beta), &x, &g);
        let dgamma = numeric_vjp(&|gm| train_ref(&x, s, gm, &beta), &gamma, &g);
        let dbeta = numeric_vjp(&|b| train_ref(&x, s, &gamma, b), &beta, &g);
        assert_close(
            "batch_norm dx",
            &download(vx.grad().as_ref().unwrap()),
            &dx,
            1e-5,
        );
        assert_close(
            "batch_norm dgamma",
            &download(vg.grad().as_ref().unwrap()),
            &dgamma,
            1e-5,
        );
        assert_close(
            "batch_norm dbeta",
            &download(vb.grad().as_ref().unwrap()),
            &dbeta,
            1e-5,
        );
    }
}

#[test]
fn batch_norm_evaluation_uses_running_stats() {
    let gpu = gpu();
    let mut r = rng(41);
    // H * W = 21 takes the scalar entry points, 20 the vec4 ones
    for s in [[2, 3, 4, 5], [3, 3, 3, 7]] {
        let n: usize = s.iter().product();
        let (x, gamma, beta, rm, g) = (
            random(&mut r, n),
            random(&mut r, 3),
            random(&mut r, 3),
            random(&mut r, 3),
            random(&mut r, n),
        );
        let rv: Vec<f64> = random(&mut r, 3).iter().map(|v| v.abs() + 0.2).collect();
        let state = BatchNormState {
            running_mean: upload(&gpu, &rm, &[3]),
            running_var: upload(&gpu, &rv, &[3]),
            momentum: 0.1,
            eps: EPS as f32,
        };
        let (vx, vg, vb) = (
            Var::param(upload(&gpu, &x, &s)),
            Var::param(upload(&gpu, &gamma, &[3])),
            Var::param(upload(&gpu, &beta, &[3])),
        );
        let y = vx.batch_norm(&vg, &vb, &state, false).unwrap();
        let f = |x: &[f64], gm: &[f64], bt: &[f64]| normalize_ref(x, s, gm, bt, &rm, &rv);
        let at = |what: &str| format!("{what} {s:?}");
        assert_close(
            &at("batch_norm eval"),
            &download(y.value()),
            &f(&x, &gamma, &beta),
            1e-5,
        );
        for (name, stat, saved) in [
            ("running mean untouched", &state.running_mean, &rm),
            ("running var untouched", &state.running_var, &rv),
        ] {
            // what the upload stored, to the bit
            let stored: Vec<f64> = saved.iter().map(|&v| v as f32 as f64).collect();
            assert_close(&at(name), &download(stat), &stored, 0.0);
        }
        y.backward_with(upload(&gpu, &g, &s)).unwrap();
        assert_close(
            &at("eval dx"),
            &download(vx.grad().as_ref().unwrap()),
            &numeric_vjp(&|x| f(x, &gamma, &beta), &x, &g),
            1e-5,
        );
        assert_close(
            &at("eval dgamma"),
            &download(vg.grad().as_ref().unwrap()),
            &numeric_vjp(&|gm| f(&x, gm, &beta), &gamma, &g),
            1e-5,
        );
        assert_close(
            &at("eval dbeta"),
            &download(vb.grad().as_ref().unwrap()),
            &numeric_vjp(&|bt| f(&x, &gamma, bt), &beta, &g),
            1e-5,
        );
    }
}
