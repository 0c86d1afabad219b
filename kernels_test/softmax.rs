//! Channel softmax against an f64 reference, and its gradient (the reference
//! gradient checked by finite differences). Tolerance 1e-5 relative to the
//! largest probability / gradient element: f32 exp, sums of up to 12544 terms.

use crate::common::*;
use rope_gpu::autograd::Var;
use rope_gpu::ops::softmax;

/// (n, c, h, w): single pixel, odd, a column, batch > 1, ROPE's 112 x 112
/// maps; sizes that are multiples of 4 run the vec4 kernels, with rows (of 7
/// and 2) that a vec4 straddles among them.
pub const SHAPES: [(usize, usize, usize, usize); 8] = [
    (1, 1, 1, 1),
    (2, 3, 5, 7),
    (1, 2, 17, 1),
    (3, 1, 16, 16),
    (1, 2, 112, 112),
    (2, 2, 4, 7),
    (1, 1, 8, 2),
    // several vec4s per lane, each lane's pixels wrapping rows at odd offsets
    (2, 1, 20, 9),
];

/// Finite differences are checked where they stay cheap.
pub const FD_MAX: usize = 512;

/// Logits in [-8, 8): peaked enough that the max shift matters.
pub fn logits(r: &mut rand_chacha::ChaCha8Rng, n: usize) -> Vec<f64> {
    random(r, n).iter().map(|v| v * 8.0).collect()
}

pub fn softmax_ref(x: &[f64], size: usize) -> Vec<f64> {
    x.chunks(size)
        .flat_map(|map| {
            let top = map.iter().cloned().fold(f64::MIN, f64::max);
            let e: Vec<f64> = map.iter().map(|v| (v - top).exp()).collect();
            let sum: f64 = e.iter().sum();
            e.into_iter().map(move |v| v / sum)
        })
        .collect()
}

/// d/dx sum(g * softmax(x)), per map.
pub fn softmax_vjp(x: &[f64], g: &[f64], size: usize) -> Vec<f64> {
    let p = softmax_ref(x, size);
    p.chunks(size)
        .zip(g.chunks(size))
        .flat_map(|(p, g)| {
            let dot: f64 = p.iter().zip(g).map(|(a, b)| a * b).sum();
            p.iter()
                .zip(g)
                .map(move |(p, g)| p * (g - dot))
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn channel_softmax_and_gradient_match_reference() {
    let gpu = gpu();
    let mut r = rng(40);
    for (n, c, h, w) in SHAPES {
        let size = h * w;
        let x = logits(&mut r, n * c * size);
        let g = random(&mut r, x.len());
        let what = format!("softmax {n}x{c}x{h}x{w}");
        let v = Var::param(upload(&gpu, &x, &[n, c, h, w]));
        let y = v.channel_softmax().unwrap();
        assert_close(&what, &download(y.value()), &softmax_ref(&x, size), 1e-5);
        y.backward_with(upload(&gpu, &g, &[n, c, h, w])).unwrap();
        let want = softmax_vjp(&x, &g, size);
        if x.len() <= FD_MAX {
            assert_grad_matches_fd(&what, &|x| softmax_ref(x, size), &x, &g, &want);
        }
        let got = download(v.grad().as_ref().unwrap());
        assert_close(&format!("{what} backward"), &got, &want, 1e-5);
    }
}

#[test]
fn channel_softmax_rejects_bad_shapes() {
    let gpu = gpu();
    let x = upload(&gpu, &[1.0; 12], &[3, 4]);
    let e = softmax::channel_softmax(&x).unwrap_err().to_string();
    assert!(e.contains("channel_softmax") && e.contains("[3, 4]"), "{e}");
    let p = upload(&gpu, &[0.5; 4], &[1, 1, 2, 2]);
    let g = upload(&gpu, &[1.0; 4], &[1, 1, 4, 1]);
    let e = softmax::channel_softmax_backward(&p, &g)
        .unwrap_err()
        .to_string();
    assert!(e.contains("channel_softmax_backward"), "{e}");
}
