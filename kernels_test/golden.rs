//! PyTorch goldens (written by tools/gen_torch_goldens.py) for the semantics
//! ROPE inherits: conv_transpose2d, bilinear resize with align_corners = false,
//! batch norm in training and evaluation. Tolerance 1e-5 relative.

use crate::common::*;
use rope_gpu::autograd::{BatchNormState, Var};
use rope_gpu::ops::conv2d::{ConvSpec, ConvTransposeSpec};

const TOL: f64 = 1e-5;

fn grad(v: &Var) -> Vec<f64> {
    download(v.grad().as_ref().expect("gradient"))
}

#[test]
fn conv_transpose2d_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("conv_transpose2d");
    assert_eq!(gold.cases(".params"), 4);
    for i in 0..gold.cases(".params") {
        let c = |s: &str| format!("case{i}.{s}");
        let p: Vec<usize> = gold
            .values(&c("params"))
            .iter()
            .map(|&v| v as usize)
            .collect();
        let spec = ConvTransposeSpec {
            conv: ConvSpec::new(p[0], p[1]).with_dilation(p[3]),
            output_padding: [p[2]; 2],
        };
        let (x, w, b) = (
            gold.var(&gpu, &c("x")),
            gold.var(&gpu, &c("w")),
            gold.var(&gpu, &c("b")),
        );
        let y = x.conv_transpose2d(&w, Some(&b), spec).unwrap();
        let (want, shape) = gold.get(&c("y"));
        assert_eq!(y.shape(), &shape[..]);
        assert_close(&c("y"), &download(y.value()), &want, TOL);
        let (g, gs) = gold.get(&c("g"));
        y.backward_with(upload(&gpu, &g, &gs)).unwrap();
        assert_close(&c("dx"), &grad(&x), &gold.values(&c("dx")), TOL);
        assert_close(&c("dw"), &grad(&w), &gold.values(&c("dw")), TOL);
        assert_close(&c("db"), &grad(&b), &gold.values(&c("db")), TOL);
    }
}

#[test]
fn bilinear_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("bilinear");
    assert_eq!(gold.cases(".params"), 5);
    for i in 0..gold.cases(".params") {
        let c = |s: &str| format!("case{i}.{s}");
        let size = gold.values(&c("params"));
        let x = gold.var(&gpu, &c("x"));
        let y = x.bilinear([size[0] as usize, size[1] as usize]).unwrap();
        assert_close(&c("y"), &download(y.value()), &gold.values(&c("y")), TOL);
        let (g, gs) = gold.get(&c("g"));
        y.backward_with(upload(&gpu, &g, &gs)).unwrap();
        assert_close(&c("dx"), &grad(&x), &gold.values(&c("dx")), TOL);
    }
}

#[test]
fn batch_norm_matches_torch() {
    let gpu = gpu();
    let gold = Golden::open("batch_norm");
    assert_eq!(gold.cases(".gamma"), 2);
    for i in 0..gold.cases(".gamma") {
        let c = |s: &str| format!("case{i}.{s}");
        let (rm, cs) = gold.get(&c("running_mean_before"));
        let state = BatchNormState {
            running_mean: upload(&gpu, &rm, &cs),
            running_var: upload(&gpu, &gold.values(&c("running_var_before")), &cs),
            momentum: 0.1,
            eps: 1e-5,
        };
        let (x, gamma, beta) = (
            gold.var(&gpu, &c("x")),
            gold.var(&gpu, &c("gamma")),
            gold.var(&gpu, &c("beta")),
        );
        let y = x.batch_norm(&gamma, &beta, &state, true).unwrap();
        assert_close(
            &c("y_train"),
            &download(y.value()),
            &gold.values(&c("y_train")),
            TOL,
        );
        assert_close(
            &c("running_mean"),
            &download(&state.running_mean),
            &gold.values(&c("running_mean_after")),
            TOL,
        );
        assert_close(
            &c("running_var"),
            &download(&state.running_var),
            &gold.values(&c("running_var_after")),
            TOL,
        );
        let (g, gs) = gold.get(&c("g"));
        y.backward_with(upload(&gpu, &g, &gs)).unwrap();
        assert_close(&c("dx"), &grad(&x), &gold.values(&c("dx")), TOL);
        assert_close(&c("dgamma"), &grad(&gamma), &gold.values(&c("dgamma")), TOL);
        assert_close(&c("dbeta"), &grad(&beta), &gold.values(&c("dbeta")), TOL);
        let y_eval = x.batch_norm(&gamma, &beta, &state, false).unwrap();
        assert_close(
            &c("y_eval"),
            &download(y_eval.value()),
            &gold.values(&c("y_eval")),
            TOL,
        );
    }
}
