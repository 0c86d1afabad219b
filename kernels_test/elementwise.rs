//! add / mul (same shape and per-channel broadcast), scale_shift, relu, and the
//! reductions, against f64 references. Tolerance 1e-6 relative (one or two
//! rounding steps per element); sums 1e-5 (long f32 accumulations).

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::{elementwise as ew, reduce};

const SHAPES: [[usize; 4]; 5] = [
    [1, 1, 1, 1],
    [2, 3, 5, 7],
    [3, 8, 1, 13],
    [1, 17, 9, 4],
    [3, 2, 4, 6],
];

fn channel_of(s: [usize; 4], i: usize) -> usize {
    (i / (s[2] * s[3])) % s[1]
}

#[test]
fn binary_ops_match_reference_with_and_without_broadcast() {
    let gpu = gpu();
    let mut r = rng(10);
    for s in SHAPES {
        let n: usize = s.iter().product();
        let a = random(&mut r, n);
        let b = random(&mut r, n);
        let bc = random(&mut r, s[1]);
        let (ta, tb, tbc) = (
            upload(&gpu, &a, &s),
            upload(&gpu, &b, &s),
            upload(&gpu, &bc, &[s[1]]),
        );
        let want: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
        assert_close("add", &download(&ew::add(&ta, &tb).unwrap()), &want, 1e-6);
        let want: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x * y).collect();
        assert_close("mul", &download(&ew::mul(&ta, &tb).unwrap()), &want, 1e-6);
        let want: Vec<f64> = (0..n).map(|i| a[i] + bc[channel_of(s, i)]).collect();
        assert_close(
            "add per channel",
            &download(&ew::add(&ta, &tbc).unwrap()),
            &want,
            1e-6,
        );
        let want: Vec<f64> = (0..n).map(|i| a[i] * bc[channel_of(s, i)]).collect();
        assert_close(
            "mul per channel",
            &download(&ew::mul(&ta, &tbc).unwrap()),
            &want,
            1e-6,
        );
        let want: Vec<f64> = a.iter().map(|x| 0.5 * x - 2.0).collect();
        assert_close(
            "scale_shift",
            &download(&ew::scale_shift(&ta, 0.5, -2.0).unwrap()),
            &want,
            1e-6,
        );
        let want: Vec<f64> = a.iter().map(|x| x.max(0.0)).collect();
        assert_close("relu", &download(&ew::relu(&ta).unwrap()), &want, 0.0);
    }
}

#[test]
fn elementwise_gradients_match_reference_and_finite_differences() {
    let gpu = gpu();
    let mut r = rng(11);
    for s in SHAPES {
        let n: usize = s.iter().product();
        let (a, b, bc, g) = (
            random(&mut r, n),
            random(&mut r, n),
            random(&mut r, s[1]),
            random(&mut r, n),
        );
        let mul_ref = |a: &[f64], bc: &[f64]| -> Vec<f64> {
            (0..n).map(|i| a[i] * bc[channel_of(s, i)]).collect()
        };
        // reference gradients of mul with a per-channel b
        let da: Vec<f64> = (0..n).map(|i| g[i] * bc[channel_of(s, i)]).collect();
        let mut dbc = vec![0.0; s[1]];
        (0..n).for_each(|i| dbc[channel_of(s, i)] += g[i] * a[i]);
        assert_grad_matches_fd("mul da", &|a| mul_ref(a, &bc), &a, &g, &da);
        assert_grad_matches_fd("mul db", &|bc| mul_ref(&a, bc), &bc, &g, &dbc);
        let (va, vbc) = (
            Var::param(upload(&gpu, &a, &s)),
            Var::param(upload(&gpu, &bc, &[s[1]])),
        );
        va.mul(&vbc)
            .unwrap()
            .backward_with(upload(&gpu, &g, &s))
            .unwrap();
        assert_close(
            "mul da (gpu)",
            &download(va.grad().as_ref().unwrap()),
            &da,
            1e-6,
        );
        assert_close(
            "mul db (gpu)",
            &download(vbc.grad().as_ref().unwrap()),
            &dbc,
            1e-5,
        );
        // add with broadcast: db sums the gradient per channel
        let (va, vbc) = (
            Var::param(upload(&gpu, &a, &s)),
            Var::param(upload(&gpu, &bc, &[s[1]])),
        );
        va.add(&vbc)
            .unwrap()
            .backward_with(upload(&gpu, &g, &s))
            .unwrap();
        let mut dbc = vec![0.0; s[1]];
        (0..n).for_each(|i| dbc[channel_of(s, i)] += g[i]);
        assert_close("add da", &download(va.grad().as_ref().unwrap()), &g, 0.0);
        assert_close(
            "add db",
            &download(vbc.grad().as_ref().unwrap()),
            &dbc,
            1e-5,
        );
        // same-shape mul, scale_shift, relu
        let (va, vb) = (
            Var::param(upload(&gpu, &a, &s)),
            Var::param(upload(&gpu, &b, &s)),
        );
        va.mul(&vb)
            .unwrap()
            .scale_shift(3.0, 1.0)
            .unwrap()
            .relu()
            .unwrap()
            .backward_with(upload(&gpu, &g, &s))
            .unwrap();
        let f = |a: &[f64]| -> Vec<f64> {
            (0..n).map(|i| (3.0 * a[i] * b[i] + 1.0).max(0.0)).collect()
        };
        let want: Vec<f64> = (0..n)
            .map(|i| {
                if 3.0 * a[i] * b[i] + 1.0 > 0.0 {
                    3.0 * b[i] * g[i]
                } else {
                    0.0
                }
            })
            .collect();
        assert_grad_matches_fd("relu(3ab+1) da", &f, &a, &g, &want);
        assert_close(
            "relu(3ab+1) da (gpu)",
            &download(va.grad().as_ref().unwrap()),
            &want,
            1e-6,
        );
    }
}

#[test]
fn reductions_match_reference() {
    let gpu = gpu();
    let mut r = rng(12);
    for &n in &[1usize, 7, 4096, 4097, 100_000, 100_003] {
        let a = random(&mut r, n);
        let t = upload(&gpu, &a, &[n]);
        let s: f64 = a.iter().sum();
        assert_close(
            &format!("sum {n}"),
            &download(&reduce::sum(&t).unwrap()),
            &[s],
            1e-5,
        );
        assert_close(
            &format!("mean {n}"),
            &download(&reduce::mean(&t).unwrap()),
            &[s / n as f64],
            1e-5,
        );
        let v = Var::param(t);
        v.mean().unwrap().backward().unwrap();
        assert_close(
            "mean grad",
            &download(v.grad().as_ref().unwrap()),
            &vec![1.0 / n as f64; n],
            1e-6,
        );
    }
    // the last shape gives each lane of channel_reduce4 a run of several vec4
    for s in SHAPES.into_iter().chain([[2, 3, 36, 37]]) {
        let n: usize = s.iter().product();
        let (a, b) = (random(&mut r, n), random(&mut r, n));
        let m = random(&mut r, s[1]);
        let (ta, tb, tm) = (
            upload(&gpu, &a, &s),
            upload(&gpu, &b, &s),
            upload(&gpu, &m, &[s[1]]),
        );
        let mut want = [vec![0.0; s[1]], vec![0.0; s[1]], vec![0.0; s[1]]];
        for i in 0..n {
            let c = channel_of(s, i);
            want[0][c] += a[i];
            want[1][c] += a[i] * b[i];
            want[2][c] += a[i] * (b[i] - m[c]);
        }
        use reduce::Term::*;
        let terms = [Value, Product(&tb), CenteredProduct(&tb, &tm)];
        for (term, want) in terms.into_iter().zip(&want) {
            assert_close(
                "channel_sum",
                &download(&reduce::channel_sum(&ta, term, 1.0).unwrap()),
                want,
                1e-5,
            );
        }
        let both = reduce::channel_sum(&ta, ValueAndCenteredProduct(&tb, &tm), 1.0).unwrap();
        assert_close(
            "channel_sum (value, centred product)",
            &download(&both),
            &[want[0].clone(), want[2].clone()].concat(),
            1e-5,
        );
        // far from zero too, where sum x^2 - (sum x)^2 / n would cancel
        for offset in [0.0, 300.0] {
            let x: Vec<f64> = a.iter().map(|v| (v + offset) as f32 as f64).collect();
            let per_channel = (n / s[1]) as f64;
            let mut mean = vec![0.0; s[1]];
            (0..n).for_each(|i| mean[channel_of(s, i)] += x[i] / per_channel);
            let mut variance = vec![0.0; s[1]];
            (0..n).for_each(|i| {
                let c = channel_of(s, i);
                variance[c] += (x[i] - mean[c]).powi(2) / per_channel;
            });
            let moments = reduce::channel_moments(&upload(&gpu, &x, &s));
            let got = download(&moments.unwrap());
            let c = s[1];
            assert_close(&format!("mean {s:?} + {offset}"), &got[..c], &mean, 1e-5);
            assert_close(
                &format!("variance {s:?} + {offset}"),
                &got[c..],
                &variance,
                1e-5,
            );
        }
    }
}

#[test]
fn mismatched_shapes_are_errors_naming_the_op() {
    let gpu = gpu();
    let a = upload(&gpu, &[1.0; 24], &[2, 3, 4]);
    let b = upload(&gpu, &[1.0; 4], &[4]);
    let e = ew::add(&a, &b).unwrap_err().to_string();
    assert!(e.starts_with("add:") && e.contains("[2, 3, 4]"), "{e}");
    assert!(rope_gpu::Tensor::from_f32(&gpu, &[], &[0, 3])
        .unwrap_err()
        .to_string()
        .contains("no elements"));
}
