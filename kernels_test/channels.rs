//! Channel concat and slice, and their gradients (exact copies).

use crate::common::*;
use rope_gpu::autograd::Var;

#[test]
fn concat_and_slice_copy_exactly_and_route_gradients() {
    let gpu = gpu();
    let mut r = rng(50);
    let (n, hw) = (3, [5, 7]);
    let sizes = [2, 5, 1];
    let parts: Vec<Vec<f64>> = sizes
        .iter()
        .map(|c| random(&mut r, n * c * hw[0] * hw[1]))
        .collect();
    let vars: Vec<Var> = parts
        .iter()
        .zip(sizes)
        .map(|(p, c)| Var::param(upload(&gpu, p, &[n, c, hw[0], hw[1]])))
        .collect();
    let refs: Vec<&Var> = vars.iter().collect();
    let cat = Var::concat(&refs).unwrap();
    assert_eq!(cat.shape(), [n, 8, 5, 7]);
    let plane = hw[0] * hw[1];
    let mut want = Vec::new();
    for img in 0..n {
        for (p, c) in parts.iter().zip(sizes) {
            want.extend_from_slice(&p[img * c * plane..(img + 1) * c * plane]);
        }
    }
    assert_close("concat", &download(cat.value()), &want, 0.0);
    // slice channels 1..6 back out, and check gradients land in the right parts
    let sl = cat.slice_channels(1, 5).unwrap();
    let want_slice: Vec<f64> = (0..n)
        .flat_map(|img| want[(img * 8 + 1) * plane..(img * 8 + 6) * plane].to_vec())
        .collect();
    assert_close("slice", &download(sl.value()), &want_slice, 0.0);
    let g = random(&mut r, n * 5 * plane);
    sl.backward_with(upload(&gpu, &g, &[n, 5, 5, 7])).unwrap();
    // channel 1 of the concat is part 0's channel 1; channels 2..6 are part 1
    let grad_of = |v: &Var| download(v.grad().as_ref().unwrap());
    let (g0, g1, g2) = (grad_of(&vars[0]), grad_of(&vars[1]), grad_of(&vars[2]));
    for img in 0..n {
        for i in 0..plane {
            assert_eq!(g0[(img * 2) * plane + i], 0.0);
            assert_eq!(g0[(img * 2 + 1) * plane + i], g[(img * 5) * plane + i]);
            assert_eq!(g2[img * plane + i], 0.0);
            for c in 0..4 {
                assert_eq!(
                    g1[(img * 5 + c) * plane + i],
                    g[(img * 5 + 1 + c) * plane + i]
                );
            }
            assert_eq!(g1[(img * 5 + 4) * plane + i], 0.0);
        }
    }
}
