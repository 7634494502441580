//! Exploration noise.

use crate::config::NoiseKind;
use rand::Rng;
use rand_distr::StandardNormal;

/// Noise process state. The OU process is `x ← x − θ·x + σ·N(0, 1)` per step (dt = 1, as in
/// Lillicrap et al.'s implementation), reset to 0 at every episode start.
#[derive(Debug, Clone, PartialEq)]
pub struct Noise {
    pub kind: NoiseKind,
    pub theta: f64,
    pub state: f64,
}

impl Noise {
    pub fn new(kind: NoiseKind, theta: f64) -> Self {
        Noise {
            kind,
            theta,
            state: 0.0,
        }
    }

    pub fn reset(&mut self) {
        self.state = 0.0;
    }

    /// The next noise sample with scale `sigma`.
    pub fn sample<R: Rng + ?Sized>(&mut self, sigma: f64, rng: &mut R) -> f64 {
        match self.kind {
            NoiseKind::None => 0.0,
            NoiseKind::Gaussian => {
                let z: f64 = rng.sample(StandardNormal);
                sigma * z
            }
            NoiseKind::Ou => {
                let z: f64 = rng.sample(StandardNormal);
                self.state += -self.theta * self.state + sigma * z;
                self.state
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ou_is_correlated_and_gaussian_is_not() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut lag1 = |kind| {
            let mut n = Noise::new(kind, 0.15);
            let xs: Vec<f64> = (0..20_000).map(|_| n.sample(0.2, &mut rng)).collect();
            let m = xs.iter().sum::<f64>() / xs.len() as f64;
            let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>();
            let c = xs.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<f64>();
            (c / v, (v / xs.len() as f64).sqrt())
        };
        let (r_ou, sd_ou) = lag1(NoiseKind::Ou);
        let (r_g, sd_g) = lag1(NoiseKind::Gaussian);
        assert!((r_ou - 0.85).abs() < 0.03, "{r_ou}");
        // Stationary sd of OU: σ / sqrt(1 − (1−θ)²) ≈ 0.38.
        assert!(
            (sd_ou - 0.2 / (1.0f64 - 0.85 * 0.85).sqrt()).abs() < 0.03,
            "{sd_ou}"
        );
        assert!(r_g.abs() < 0.03 && (sd_g - 0.2).abs() < 0.01);
        let mut n = Noise::new(NoiseKind::None, 0.15);
        assert_eq!(n.sample(0.3, &mut rng), 0.0);
    }
}
