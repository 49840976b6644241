//! Random processes of the realism knobs: Gaussian samples and first-order Gauss-Markov noise.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// A standard normal sample (Box-Muller).
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    // u1 in (0, 1] so the logarithm is finite.
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// First-order Gauss-Markov process `dx = -x/tau dt + sigma sqrt(2/tau) dW`, stationary with
/// standard deviation `sigma` and correlation time `tau`, stepped exactly:
/// `x' = a x + sigma sqrt(1 - a^2) n` with `a = exp(-dt/tau)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussMarkov {
    /// Current value.
    pub value: f64,
    sigma: f64,
    tau_s: f64,
}

impl GaussMarkov {
    /// A process at 0 with standard deviation `sigma` and correlation time `tau_s` (s).
    pub fn new(sigma: f64, tau_s: f64) -> GaussMarkov {
        GaussMarkov {
            value: 0.0,
            sigma,
            tau_s,
        }
    }

    /// True when the process can move (sigma > 0).
    pub fn active(&self) -> bool {
        self.sigma > 0.0
    }

    /// Advances by `dt_s` and returns the new value.
    pub fn step(&mut self, dt_s: f64, rng: &mut ChaCha8Rng) -> f64 {
        if self.sigma > 0.0 {
            let a = (-dt_s / self.tau_s).exp();
            self.value = a * self.value + self.sigma * (1.0 - a * a).sqrt() * normal(rng);
        }
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn statistics_match() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = normal(&mut rng);
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");

        let mut gm = GaussMarkov::new(0.5, 0.1);
        let dt = 0.01;
        let (mut s2, mut lag) = (0.0, 0.0);
        let mut prev = gm.value;
        for _ in 0..n {
            let x = gm.step(dt, &mut rng);
            s2 += x * x;
            lag += x * prev;
            prev = x;
        }
        let var = s2 / n as f64;
        assert!((var.sqrt() - 0.5).abs() < 0.03, "sigma {}", var.sqrt());
        // Lag-one correlation exp(-dt/tau).
        let rho = lag / s2;
        assert!((rho - (-0.1f64).exp()).abs() < 0.02, "rho {rho}");
    }
}
