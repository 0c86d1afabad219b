//! conv2d and conv_transpose2d: forward, input gradient and weight gradient
//! against f64 references; the references against finite differences.
//! Tolerance: 1e-5 relative to the largest reference value (f32 accumulation
//! over at most a few hundred products stays far below it).

use crate::common::*;
use rope_gpu::ops::conv2d::*;

const TOL: f64 = 1e-5;

#[derive(Clone, Copy, Debug)]
struct Case {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    kh: usize,
    kw: usize,
    stride: [usize; 2],
    pad: [usize; 2],
    dil: [usize; 2],
}

impl Case {
    fn spec(&self) -> ConvSpec {
        ConvSpec {
            stride: self.stride,
            padding: self.pad,
            dilation: self.dil,
        }
    }
    fn out(&self) -> [usize; 2] {
        let o = |i: usize, k: usize, a: usize| {
            (i + 2 * self.pad[a] - self.dil[a] * (k - 1) - 1) / self.stride[a] + 1
        };
        [o(self.h, self.kh, 0), o(self.w, self.kw, 1)]
    }
}

/// Calls `visit(n, k, c, oy, ox, ky, kx, iy, ix)` for every tap that lands inside the input.
fn for_each_tap(c: &Case, mut visit: impl FnMut([usize; 9])) {
    let [oh, ow] = c.out();
    for n in 0..c.n {
        for k in 0..c.k {
            for ch in 0..c.c {
                for oy in 0..oh {
                    for ox in 0..ow {
                        for ky in 0..c.kh {
                            for kx in 0..c.kw {
                                let iy =
                                    (oy * c.stride[0] + ky * c.dil[0]) as isize - c.pad[0] as isize;
                                let ix =
                                    (ox * c.stride[1] + kx * c.dil[1]) as isize - c.pad[1] as isize;
                                if iy >= 0 && ix >= 0 && (iy as usize) < c.h && (ix as usize) < c.w
                                {
                                    visit([n, k, ch, oy, ox, ky, kx, iy as usize, ix as usize]);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

struct Idx(Case);
impl Idx {
    fn x(&self, n: usize, ch: usize, y: usize, x: usize) -> usize {
        ((n * self.0.c + ch) * self.0.h + y) * self.0.w + x
    }
    fn w(&self, k: usize, ch: usize, ky: usize, kx: usize) -> usize {
        ((k * self.0.c + ch) * self.0.kh + ky) * self.0.kw + kx
    }
    fn y(&self, n: usize, k: usize, y: usize, x: usize) -> usize {
        let [oh, ow] = self.0.out();
        ((n * self.0.k + k) * oh + y) * ow + x
    }
}

fn conv_ref(c: &Case, x: &[f64], w: &[f64], b: &[f64]) -> Vec<f64> {
    let [oh, ow] = c.out();
    let id = Idx(*c);
    let mut y: Vec<f64> = (0..c.n * c.k * oh * ow)
        .map(|i| b[(i / (oh * ow)) % c.k])
        .collect();
    for_each_tap(c, |[n, k, ch, oy, ox, ky, kx, iy, ix]| {
        y[id.y(n, k, oy, ox)] += x[id.x(n, ch, iy, ix)] * w[id.w(k, ch, ky, kx)];
    });
    y
}

fn conv_input_grad_ref(c: &Case, dy: &[f64], w: &[f64]) -> Vec<f64> {
    let id = Idx(*c);
    let mut dx = vec![0.0; c.n * c.c * c.h * c.w];
    for_each_tap(c, |[n, k, ch, oy, ox, ky, kx, iy, ix]| {
        dx[id.x(n, ch, iy, ix)] += dy[id.y(n, k, oy, ox)] * w[id.w(k, ch, ky, kx)];
    });
    dx
}

fn conv_weight_grad_ref(c: &Case, x: &[f64], dy: &[f64]) -> Vec<f64> {
    let id = Idx(*c);
    let mut dw = vec![0.0; c.k * c.c * c.kh * c.kw];
    for_each_tap(c, |[n, k, ch, oy, ox, ky, kx, iy, ix]| {
        dw[id.w(k, ch, ky, kx)] += dy[id.y(n, k, oy, ox)] * x[id.x(n, ch, iy, ix)];
    });
    dw
}

fn cases() -> Vec<Case> {
    let base = Case {
        n: 2,
        c: 3,
        h: 7,
        w: 5,
        k: 5,
        kh: 3,
        kw: 3,
        stride: [1, 1],
        pad: [1, 1],
        dil: [1, 1],
    };
    vec![
        base,
        Case {
            n: 1,
            c: 1,
            h: 1,
            w: 1,
            k: 1,
            kh: 1,
            kw: 1,
            pad: [0, 0],
            ..base
        },
        Case {
            n: 3,
            c: 6,
            h: 9,
            w: 11,
            k: 17,
            stride: [2, 2],
            ..base
        },
        Case {
            n: 2,
            c: 4,
            h: 8,
            w: 6,
            k: 3,
            kh: 1,
            kw: 1,
            pad: [0, 0],
            ..base
        },
        Case {
            n: 1,
            c: 2,
            h: 10,
            w: 9,
            k: 7,
            kh: 2,
            kw: 4,
            stride: [1, 2],
            pad: [0, 1],
            ..base
        },
        Case {
            n: 2,
            c: 3,
            h: 9,
            w: 8,
            k: 4,
            dil: [2, 2],
            pad: [2, 2],
            ..base
        },
        Case {
            n: 1,
            c: 5,
            h: 13,
            w: 12,
            k: 9,
            kh: 7,
            kw: 7,
            stride: [2, 2],
            pad: [3, 3],
            ..base
        },
        Case {
            n: 2,
            c: 33,
            h: 6,
            w: 7,
            k: 20,
            ..base
        },
        // 3x3 stride 1 padding 1 (the row-segment kernels: lanes of 8
        // pixels x 16 channels, or x 32 for more than 16 output channels):
        // three 16-channel and two 32-channel blocks, a row narrower than a
        // block, whole 8-pixel blocks over more than one workgroup, and a
        // partial last block with a partial 16-channel block over two
        // workgroups
        Case {
            n: 3,
            c: 17,
            h: 5,
            w: 12,
            k: 33,
            ..base
        },
        Case {
            n: 2,
            c: 2,
            h: 1,
            w: 3,
            k: 1,
            ..base
        },
        Case {
            n: 2,
            c: 5,
            h: 20,
            w: 16,
            k: 40,
            ..base
        },
        Case {
            n: 2,
            c: 3,
            h: 20,
            w: 21,
            k: 12,
            ..base
        },
    ]
}

#[test]
fn conv2d_forward_and_gradients_match_reference() {
    for gpu in gpus() {
        let mut r = rng(1);
        for c in cases() {
            let [oh, ow] = c.out();
            let x = random(&mut r, c.n * c.c * c.h * c.w);
            let w = random(&mut r, c.k * c.c * c.kh * c.kw);
            let b = random(&mut r, c.k);
            let dy = random(&mut r, c.n * c.k * oh * ow);
            let (tx, tw, tb) = (
                upload(&gpu, &x, &[c.n, c.c, c.h, c.w]),
                upload(&gpu, &w, &[c.k, c.c, c.kh, c.kw]),
                upload(&gpu, &b, &[c.k]),
            );
            let tdy = upload(&gpu, &dy, &[c.n, c.k, oh, ow]);
            let y = conv2d(&tx, &tw, Some(&tb), c.spec()).unwrap();
            assert_eq!(y.shape(), [c.n, c.k, oh, ow], "{c:?}");
            assert_close(
                &format!("conv2d {c:?}"),
                &download(&y),
                &conv_ref(&c, &x, &w, &b),
                TOL,
            );
            let g = ConvGeometry::conv2d("test", &tx, &tw, c.spec()).unwrap();
            let dx = conv2d_input_grad(&tdy, &tw, &g).unwrap();
            assert_close(
                &format!("conv2d dx {c:?}"),
                &download(&dx),
                &conv_input_grad_ref(&c, &dy, &w),
                TOL,
            );
            let dw = conv2d_weight_grad(&tx, &tdy, &g).unwrap();
            assert_close(
                &format!("conv2d dw {c:?}"),
                &download(&dw),
                &conv_weight_grad_ref(&c, &x, &dy),
                TOL,
            );
        }
    }
}

#[test]
fn conv2d_reference_gradients_match_finite_differences() {
    let mut r = rng(2);
    for c in cases().into_iter().filter(|c| c.n * c.c * c.h * c.w < 400) {
        let [oh, ow] = c.out();
        let x = random(&mut r, c.n * c.c * c.h * c.w);
        let w = random(&mut r, c.k * c.c * c.kh * c.kw);
        let b = vec![0.0; c.k];
        let dy = random(&mut r, c.n * c.k * oh * ow);
        assert_grad_matches_fd(
            "conv2d dx",
            &|x| conv_ref(&c, x, &w, &b),
            &x,
            &dy,
            &conv_input_grad_ref(&c, &dy, &w),
        );
        assert_grad_matches_fd(
            "conv2d dw",
            &|w| conv_ref(&c, &x, w, &b),
            &w,
            &dy,
            &conv_weight_grad_ref(&c, &x, &dy),
        );
    }
}

/// A transposed convolution is the input gradient of the conv2d from its output
/// shape back to its input shape: its forward, input gradient and weight
/// gradient are conv_input_grad_ref, conv_ref and conv_weight_grad_ref of that
/// conv (with weight [in, out, kh, kw] read as the conv's [k, c, kh, kw]).
#[test]
fn conv_transpose2d_matches_reference() {
    for gpu in gpus() {
        let mut r = rng(3);
        // (n, in, h, w, out, k, stride, pad, output_padding, dilation)
        let cases = [
            (2, 5, 4, 3, 3, 4, 2, 1, 0, 1),
            (1, 64 / 8, 7, 7, 11, 4, 2, 1, 0, 1),
            (3, 3, 5, 6, 4, 3, 2, 1, 1, 1),
            (1, 2, 3, 5, 3, 3, 1, 0, 0, 2),
            (2, 4, 6, 5, 2, 5, 3, 2, 2, 1),
        ];
        for (n, cin, h, w, cout, k, s, p, op, d) in cases {
            let spec = ConvTransposeSpec {
                conv: ConvSpec {
                    stride: [s; 2],
                    padding: [p; 2],
                    dilation: [d; 2],
                },
                output_padding: [op; 2],
            };
            let oh = (h - 1) * s + d * (k - 1) + op + 1 - 2 * p;
            let ow = (w - 1) * s + d * (k - 1) + op + 1 - 2 * p;
            let conv = Case {
                n,
                c: cout,
                h: oh,
                w: ow,
                k: cin,
                kh: k,
                kw: k,
                stride: [s; 2],
                pad: [p; 2],
                dil: [d; 2],
            };
            assert_eq!(conv.out(), [h, w]);
            let x = random(&mut r, n * cin * h * w);
            let wt = random(&mut r, cin * cout * k * k);
            let b = random(&mut r, cout);
            let dy = random(&mut r, n * cout * oh * ow);
            let (tx, tw, tb) = (
                upload(&gpu, &x, &[n, cin, h, w]),
                upload(&gpu, &wt, &[cin, cout, k, k]),
                upload(&gpu, &b, &[cout]),
            );
            let y = conv_transpose2d(&tx, &tw, Some(&tb), spec).unwrap();
            assert_eq!(y.shape(), [n, cout, oh, ow]);
            let mut want = conv_input_grad_ref(&conv, &x, &wt);
            want.iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v += b[(i / (oh * ow)) % cout]);
            assert_close("conv_transpose2d", &download(&y), &want, TOL);
            let g = conv_transpose_geometry(&tx, &tw, spec).unwrap();
            let tdy = upload(&gpu, &dy, &[n, cout, oh, ow]);
            let dx = conv_transpose2d_input_grad(&tdy, &tw, &g).unwrap();
            let zero = vec![0.0; cin];
            assert_close(
                "conv_transpose2d dx",
                &download(&dx),
                &conv_ref(&conv, &dy, &wt, &zero),
                TOL,
            );
            let dw = conv_transpose2d_weight_grad(&tx, &tdy, &g).unwrap();
            assert_close(
                "conv_transpose2d dw",
                &download(&dw),
                &conv_weight_grad_ref(&conv, &dy, &x),
                TOL,
            );
        }
    }
}

#[test]
fn conv_rejects_bad_shapes_with_clear_errors() {
    for gpu in gpus() {
        let x = upload(&gpu, &[1.0; 2 * 3 * 4 * 4], &[2, 3, 4, 4]);
        let w = upload(&gpu, &[1.0; 5 * 2 * 3 * 3], &[5, 2, 3, 3]);
        let e = conv2d(&x, &w, None, ConvSpec::new(1, 1))
            .unwrap_err()
            .to_string();
        assert!(e.contains("conv2d") && e.contains("3 channels"), "{e}");
        let w7 = upload(&gpu, &[1.0; 5 * 3 * 7 * 7], &[5, 3, 7, 7]);
        let e = conv2d(&x, &w7, None, ConvSpec::new(1, 0))
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not fit"), "{e}");
        let flat = upload(&gpu, &[1.0; 4], &[4]);
        assert!(conv2d(&flat, &w, None, ConvSpec::new(1, 1))
            .unwrap_err()
            .to_string()
            .contains("NCHW"));
    }
}
