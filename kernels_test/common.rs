//! Shared helpers of the kernel suite: the device (poisoned allocations), seeded
//! random inputs, comparisons with stated tolerances and finite differences.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rope_gpu::autograd::Var;
use rope_gpu::gpu::GpuOptions;
use rope_gpu::{Gpu, Tensor};
use safetensors::{Dtype, SafeTensors};

/// The shared device with poisoning on: every buffer an op allocates starts as
/// NaN, so an output element a kernel forgets to write fails the comparison.
pub fn gpu() -> Gpu {
    let gpu = Gpu::shared().expect(
        "the kernel suite needs a Vulkan adapter (lavapipe: apt-get install mesa-vulkan-drivers)",
    );
    gpu.set_poison(true);
    gpu
}

/// The shared device and a second one restricted to the portable kernels: ops
/// with adapter-specific variants are checked on both.
pub fn gpus() -> [Gpu; 2] {
    static PORTABLE: std::sync::OnceLock<Gpu> = std::sync::OnceLock::new();
    let portable = PORTABLE.get_or_init(|| {
        let gpu = Gpu::with_options(GpuOptions {
            portable_only: true,
        })
        .expect("a Vulkan adapter");
        gpu.set_poison(true);
        gpu
    });
    [gpu(), portable.clone()]
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform values in [-1, 1), never all zero, exactly representable in f32 so
/// that the f64 references see the very inputs the kernels see.
pub fn random(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.gen_range(-1.0f32..1.0) as f64).collect()
}

pub fn upload(gpu: &Gpu, data: &[f64], shape: &[usize]) -> Tensor {
    let v: Vec<f32> = data.iter().map(|&x| x as f32).collect();
    Tensor::from_f32(gpu, &v, shape).unwrap()
}

pub fn download(t: &Tensor) -> Vec<f64> {
    t.to_vec().unwrap().into_iter().map(f64::from).collect()
}

/// Max error relative to the reference's scale: max|a - b| / max(max|b|, floor).
pub fn rel_error(got: &[f64], want: &[f64]) -> f64 {
    assert_eq!(got.len(), want.len(), "length");
    let scale = want.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-6);
    got.iter()
        .zip(want)
        .map(|(g, w)| {
            if g.is_finite() {
                (g - w).abs()
            } else {
                f64::INFINITY
            }
        })
        .fold(0f64, f64::max)
        / scale
}

/// Asserts `got` matches `want` within `tol` relative error (NaN or inf fails).
#[track_caller]
pub fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64) {
    let e = rel_error(got, want);
    assert!(e <= tol, "{what}: relative error {e:.3e} > {tol:.1e}");
}

/// Vector-Jacobian product by central differences: d/dx sum(g * f(x)).
pub fn numeric_vjp(f: &dyn Fn(&[f64]) -> Vec<f64>, x: &[f64], g: &[f64]) -> Vec<f64> {
    let h = 1e-6;
    let loss = |x: &[f64]| f(x).iter().zip(g).map(|(a, b)| a * b).sum::<f64>();
    let mut xp = x.to_vec();
    (0..x.len())
        .map(|i| {
            xp[i] = x[i] + h;
            let up = loss(&xp);
            xp[i] = x[i] - h;
            let down = loss(&xp);
            xp[i] = x[i];
            (up - down) / (2.0 * h)
        })
        .collect()
}

/// Checks an analytic reference gradient against finite differences (in f64).
#[track_caller]
pub fn assert_grad_matches_fd(
    what: &str,
    f: &dyn Fn(&[f64]) -> Vec<f64>,
    x: &[f64],
    g: &[f64],
    analytic: &[f64],
) {
    assert_close(
        &format!("{what} vs finite differences"),
        analytic,
        &numeric_vjp(f, x, g),
        1e-6,
    );
}

/// A file of kernels_test/golden/ (written by the tools/gen_*_goldens.py scripts).
pub struct Golden {
    bytes: Vec<u8>,
}

impl Golden {
    pub fn open(name: &str) -> Golden {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("kernels_test/golden")
            .join(format!("{name}.safetensors"));
        Golden {
            bytes: std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
        }
    }
    /// Number of cases, counted by a key every case has (`.params`, ...).
    pub fn cases(&self, key: &str) -> usize {
        let st = SafeTensors::deserialize(&self.bytes).unwrap();
        st.names()
            .iter()
            .filter(|n| n.starts_with("case") && n.ends_with(key))
            .count()
    }
    /// (values as f64, shape)
    pub fn get(&self, name: &str) -> (Vec<f64>, Vec<usize>) {
        let st = SafeTensors::deserialize(&self.bytes).unwrap();
        let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        let values = match t.dtype() {
            Dtype::F32 => t
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()) as f64)
                .collect(),
            Dtype::I64 => t
                .data()
                .chunks_exact(8)
                .map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f64)
                .collect(),
            d => panic!("{name}: unexpected dtype {d:?}"),
        };
        (values, t.shape().to_vec())
    }
    pub fn var(&self, gpu: &rope_gpu::Gpu, name: &str) -> Var {
        let (v, s) = self.get(name);
        Var::param(upload(gpu, &v, &s))
    }
    pub fn values(&self, name: &str) -> Vec<f64> {
        self.get(name).0
    }
}
