//! matmul with every transpose combination and bias, linear and its gradients.
//! Tolerance 1e-5 relative (K up to a few hundred f32 products).

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::matmul::{matmul, transpose};

fn reference(a: &[f64], b: &[f64], m: usize, k: usize, n: usize, ta: bool, tb: bool) -> Vec<f64> {
    let at = |i: usize, j: usize| if ta { a[j * m + i] } else { a[i * k + j] };
    let bt = |i: usize, j: usize| if tb { b[j * k + i] } else { b[i * n + j] };
    (0..m * n)
        .map(|e| (0..k).map(|q| at(e / n, q) * bt(q, e % n)).sum())
        .collect()
}

// (m, k, n): the subgroup kernel takes operands untouched where k is a
// multiple of 32 and n of 8 (no transposes), packs them otherwise; 70 x 136
// outputs span several 64 x 64 workgroup tiles both ways.
const SIZES: [(usize, usize, usize); 7] = [
    (1, 1, 1),
    (7, 5, 3),
    (33, 17, 65),
    (64, 128, 32),
    (5, 300, 9),
    (70, 64, 136),
    (129, 33, 8),
];

#[test]
fn matmul_matches_reference_for_all_transposes() {
    for gpu in gpus() {
        let mut r = rng(20);
        for (m, k, n) in SIZES {
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                let a = random(&mut r, m * k);
                let b = random(&mut r, k * n);
                let bias = random(&mut r, n);
                let ashape = if ta { [k, m] } else { [m, k] };
                let bshape = if tb { [n, k] } else { [k, n] };
                let (tea, teb, tbias) = (
                    upload(&gpu, &a, &ashape),
                    upload(&gpu, &b, &bshape),
                    upload(&gpu, &bias, &[n]),
                );
                let y = matmul(&tea, &teb, ta, tb, Some(&tbias)).unwrap();
                let mut want = reference(&a, &b, m, k, n, ta, tb);
                want.iter_mut()
                    .enumerate()
                    .for_each(|(i, v)| *v += bias[i % n]);
                assert_close(
                    &format!("matmul {m}x{k}x{n} {ta} {tb}"),
                    &download(&y),
                    &want,
                    1e-5,
                );
            }
        }
    }
}

#[test]
fn transpose_matches_reference() {
    for gpu in gpus() {
        let mut r = rng(21);
        let (b, m, n) = (3, 5, 7);
        let a = random(&mut r, b * m * n);
        let t = transpose(&upload(&gpu, &a, &[b, m, n])).unwrap();
        assert_eq!(t.shape(), [b, n, m]);
        let want: Vec<f64> = (0..b * m * n)
            .map(|i| a[(i / (m * n)) * m * n + (i % m) * n + (i / m) % n])
            .collect();
        assert_close("transpose", &download(&t), &want, 0.0);
    }
}

#[test]
fn linear_gradients_match_reference_and_finite_differences() {
    for gpu in gpus() {
        let mut r = rng(22);
        for (rows, inp, out) in [(1, 1, 1), (6, 9, 5), (13, 32, 17)] {
            let (x, w, b, g) = (
                random(&mut r, rows * inp),
                random(&mut r, out * inp),
                random(&mut r, out),
                random(&mut r, rows * out),
            );
            let f = |x: &[f64], w: &[f64], b: &[f64]| -> Vec<f64> {
                let mut y = reference(x, w, rows, inp, out, false, true);
                y.iter_mut().enumerate().for_each(|(i, v)| *v += b[i % out]);
                y
            };
            let dx = reference(&g, &w, rows, out, inp, false, false);
            let dw = reference(&g, &x, out, rows, inp, true, false);
            let db: Vec<f64> = (0..out)
                .map(|j| (0..rows).map(|i| g[i * out + j]).sum())
                .collect();
            assert_grad_matches_fd("linear dx", &|x| f(x, &w, &b), &x, &g, &dx);
            assert_grad_matches_fd("linear dw", &|w| f(&x, w, &b), &w, &g, &dw);
            assert_grad_matches_fd("linear db", &|b| f(&x, &w, b), &b, &g, &db);
            let (vx, vw, vb) = (
                Var::param(upload(&gpu, &x, &[rows, inp])),
                Var::param(upload(&gpu, &w, &[out, inp])),
                Var::param(upload(&gpu, &b, &[out])),
            );
            let y = vx.linear(&vw, Some(&vb)).unwrap();
            assert_close("linear", &download(y.value()), &f(&x, &w, &b), 1e-5);
            y.backward_with(upload(&gpu, &g, &[rows, out])).unwrap();
            assert_close(
                "linear dx (gpu)",
                &download(vx.grad().as_ref().unwrap()),
                &dx,
                1e-5,
            );
            assert_close(
                "linear dw (gpu)",
                &download(vw.grad().as_ref().unwrap()),
                &dw,
                1e-5,
            );
            assert_close(
                "linear db (gpu)",
                &download(vb.grad().as_ref().unwrap()),
                &db,
                1e-5,
            );
        }
    }
}

#[test]
fn matmul_transposed_gradients_match_reference() {
    for gpu in gpus() {
        let mut r = rng(23);
        let (m, k, n) = (6, 11, 4);
        for (ta, tb) in [(true, false), (false, true), (true, true)] {
            let (a, b, g) = (
                random(&mut r, m * k),
                random(&mut r, k * n),
                random(&mut r, m * n),
            );
            let ashape = if ta { [k, m] } else { [m, k] };
            let bshape = if tb { [n, k] } else { [k, n] };
            let da = numeric_vjp(&|a| reference(a, &b, m, k, n, ta, tb), &a, &g);
            let db = numeric_vjp(&|b| reference(&a, b, m, k, n, ta, tb), &b, &g);
            let (va, vb) = (
                Var::param(upload(&gpu, &a, &ashape)),
                Var::param(upload(&gpu, &b, &bshape)),
            );
            va.matmul(&vb, ta, tb, None)
                .unwrap()
                .backward_with(upload(&gpu, &g, &[m, n]))
                .unwrap();
            assert_close(
                "matmul da",
                &download(va.grad().as_ref().unwrap()),
                &da,
                1e-5,
            );
            assert_close(
                "matmul db",
                &download(vb.grad().as_ref().unwrap()),
                &db,
                1e-5,
            );
        }
    }
}
