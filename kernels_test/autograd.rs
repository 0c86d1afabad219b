//! The graph itself: accumulation when a value is used twice, release of
//! intermediate gradients, kept parameter gradients, no_grad, errors.

use crate::common::*;
use rope_gpu::autograd::{no_grad, Var};

#[test]
fn a_value_used_twice_accumulates_both_gradients() {
    let gpu = gpu();
    let x = Var::param(upload(&gpu, &[1.5, -2.0, 3.0], &[1, 3]));
    // y = sum(x * x + 2x) -> dy/dx = 2x + 2
    let y = x
        .mul(&x)
        .unwrap()
        .add(&x.scale_shift(2.0, 0.0).unwrap())
        .unwrap()
        .sum()
        .unwrap();
    y.backward().unwrap();
    assert_close(
        "d/dx",
        &download(x.grad().as_ref().unwrap()),
        &[5.0, -2.0, 8.0],
        1e-7,
    );
    // a second backward adds to the kept gradient
    y.backward().unwrap();
    assert_close(
        "accumulated",
        &download(x.grad().as_ref().unwrap()),
        &[10.0, -4.0, 16.0],
        1e-7,
    );
    x.zero_grad();
    assert!(x.grad().is_none());
}

#[test]
fn no_grad_records_nothing_and_constants_get_no_gradient() {
    let gpu = gpu();
    let w = Var::param(upload(&gpu, &[1.0, 2.0], &[1, 2]));
    let c = Var::constant(upload(&gpu, &[3.0, 4.0], &[1, 2]));
    let y = no_grad(|| w.mul(&c).unwrap());
    assert!(!y.requires_grad() && y.op_name().is_none());
    let z = w.mul(&c).unwrap();
    assert_eq!(z.op_name(), Some("mul"));
    z.sum().unwrap().backward().unwrap();
    assert!(c.grad().is_none());
    assert_close(
        "dw",
        &download(w.grad().as_ref().unwrap()),
        &[3.0, 4.0],
        0.0,
    );
    assert!(
        !c.mul(&c).unwrap().requires_grad(),
        "constants only: untracked"
    );
}

#[test]
fn intermediate_gradients_are_released_and_the_graph_freed() {
    // a device of its own: the shared one's pool also serves the other tests
    let gpu = rope_gpu::Gpu::new().unwrap();
    let x = Var::param(upload(&gpu, &[1.0; 64], &[1, 64]));
    let step = || {
        let y = x
            .relu()
            .unwrap()
            .scale_shift(2.0, 1.0)
            .unwrap()
            .relu()
            .unwrap()
            .mean()
            .unwrap();
        y.backward().unwrap();
        x.zero_grad();
    };
    (0..5).for_each(|_| step());
    // a steady state: after the first rounds every buffer comes from the pool
    let after_warmup = gpu.buffers_created();
    (0..5).for_each(|_| step());
    assert_eq!(
        gpu.buffers_created(),
        after_warmup,
        "steady state allocates nothing new"
    );
}

#[test]
fn backward_errors_are_clear() {
    let gpu = gpu();
    let x = Var::param(upload(&gpu, &[1.0, 2.0], &[1, 2]));
    let e = x.relu().unwrap().backward().unwrap_err().to_string();
    assert!(e.contains("one-element"), "{e}");
    let e = x
        .backward_with(upload(&gpu, &[1.0], &[1]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gradient [1]"), "{e}");
}
