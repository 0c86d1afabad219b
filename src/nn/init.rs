//! Parameter initialisations (torch's rules), sampled on the host from a seeded
//! generator so a model is the same for the same seed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The seeded generator every initialisation draws from.
pub struct InitRng(ChaCha8Rng);

impl InitRng {
    pub fn new(seed: u64) -> Self {
        InitRng(ChaCha8Rng::seed_from_u64(seed))
    }

    fn normal(&mut self) -> f64 {
        // Box-Muller; 1 - u keeps the logarithm finite
        let u: f64 = self.0.gen();
        let v: f64 = self.0.gen();
        (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// How a tensor starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    Zeros,
    Ones,
    Normal {
        std: f64,
    },
    /// torch.nn.init.kaiming_normal_(mode = "fan_out", nonlinearity = "relu"):
    /// std = sqrt(2 / fan_out), fan_out = dim 0 x the receptive field (torch's
    /// rule also for transposed-convolution weights, whose dim 0 is the input).
    KaimingNormalFanOut,
    /// U(-1/sqrt(fan_in), 1/sqrt(fan_in)): torch's default for Linear and Conv
    /// weights (kaiming_uniform with a = sqrt(5)) and their biases; `fan_in`
    /// is given because a bias does not know it.
    TorchDefault {
        fan_in: usize,
    },
}

impl Init {
    pub fn sample(&self, shape: &[usize], rng: &mut InitRng) -> Vec<f32> {
        let n: usize = shape.iter().product();
        let receptive: usize = shape.iter().skip(2).product();
        match *self {
            Init::Zeros => vec![0.0; n],
            Init::Ones => vec![1.0; n],
            Init::Normal { std } => (0..n).map(|_| (rng.normal() * std) as f32).collect(),
            Init::KaimingNormalFanOut => {
                let std = (2.0 / (shape[0] * receptive) as f64).sqrt();
                (0..n).map(|_| (rng.normal() * std) as f32).collect()
            }
            Init::TorchDefault { fan_in } => {
                let bound = 1.0 / (fan_in as f64).sqrt();
                (0..n)
                    .map(|_| rng.0.gen_range(-bound..bound) as f32)
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn std_of(v: &[f32]) -> f64 {
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        (v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
    }

    #[test]
    fn initialisations_have_torchs_scales_and_are_seeded() {
        let mut rng = InitRng::new(1);
        let w = Init::KaimingNormalFanOut.sample(&[64, 32, 3, 3], &mut rng);
        let want = (2.0f64 / (64.0 * 9.0)).sqrt();
        assert!(
            (std_of(&w) / want - 1.0).abs() < 0.05,
            "{} vs {want}",
            std_of(&w)
        );
        let w = Init::Normal { std: 0.001 }.sample(&[32, 32, 3, 3], &mut rng);
        assert!((std_of(&w) / 0.001 - 1.0).abs() < 0.05);
        let b = Init::TorchDefault { fan_in: 100 }.sample(&[1000], &mut rng);
        assert!(b.iter().all(|&x| x.abs() <= 0.1) && std_of(&b) > 0.05);
        let again = Init::KaimingNormalFanOut.sample(&[64, 32, 3, 3], &mut InitRng::new(1));
        assert_eq!(
            again,
            Init::KaimingNormalFanOut.sample(&[64, 32, 3, 3], &mut InitRng::new(1))
        );
    }
}
