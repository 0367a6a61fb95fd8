//! Action distributions: a categorical reference index × independent Beta distributions for the
//! continuous parameters in `[0, 1]` (the hybrid head of the ROI-guided scheme), or the Beta
//! part alone (the accelerations of the end-to-end and shielding schemes).
//!
//! Densities and entropies are tensors (they carry gradients in the PPO update); sampling runs
//! in Rust on the CPU from a per-environment seeded generator, so rollouts are deterministic
//! whatever the device and the number of threads.

use hrl_core::{ActionSpec, HybridAction};
use rand::{Rng, RngCore};
use rand_distr::Distribution;
use tch::{Kind, Tensor};

/// Sampled parameters are kept this far inside `(0, 1)`, where the Beta log-density is finite.
pub const PARAM_EPS: f64 = 1e-6;

/// The network output split into distribution parameters, for a batch of `B` rows.
#[derive(Debug)]
pub struct ActionDist {
    /// Logits of the reference index, `[B, n_choices]`, when the action has a discrete part.
    pub logits: Option<Tensor>,
    /// Beta α per parameter, `[B, n_params]`, each > 1 (unimodal).
    pub alpha: Tensor,
    /// Beta β per parameter, `[B, n_params]`, each > 1.
    pub beta: Tensor,
}

/// Width of the actor's last layer for `spec`.
pub fn head_width(spec: &ActionSpec) -> usize {
    spec.n_choices.unwrap_or(0) + 2 * spec.n_params
}

impl ActionDist {
    /// Splits a raw `[B, head_width(spec)]` output: logits first, then α and β through
    /// `1 + softplus`.
    pub fn from_output(output: &Tensor, spec: &ActionSpec) -> Self {
        let k = spec.n_choices.unwrap_or(0) as i64;
        let p = spec.n_params as i64;
        let logits = (k > 0).then(|| output.narrow(1, 0, k));
        let alpha = output.narrow(1, k, p).softplus() + 1.0;
        let beta = output.narrow(1, k + p, p).softplus() + 1.0;
        Self {
            logits,
            alpha,
            beta,
        }
    }

    /// Log-density of the actions: `index` `[B]` (int64; ignored without a discrete part) and
    /// `params` `[B, n_params]` in `(0, 1)`. The parts are independent, so the log-densities add.
    pub fn log_prob(&self, index: &Tensor, params: &Tensor) -> Tensor {
        let x = params.clamp(PARAM_EPS, 1.0 - PARAM_EPS);
        let log_beta_fn =
            self.alpha.lgamma() + self.beta.lgamma() - (&self.alpha + &self.beta).lgamma();
        let beta_lp =
            (&self.alpha - 1.0) * x.log() + (&self.beta - 1.0) * (-&x + 1.0).log() - log_beta_fn;
        let mut lp = beta_lp.sum_dim_intlist(1, false, Kind::Float);
        if let Some(logits) = &self.logits {
            let log_p = logits.log_softmax(1, Kind::Float);
            lp += log_p.gather(1, &index.unsqueeze(1), false).squeeze_dim(1);
        }
        lp
    }

    /// Entropy of each row's distribution (the sum of the parts' entropies).
    pub fn entropy(&self) -> Tensor {
        self.entropy_and_index_entropy().0
    }

    /// [`Self::entropy`] and [`Self::index_entropy`], the index's computed once.
    pub fn entropy_and_index_entropy(&self) -> (Tensor, Option<Tensor>) {
        let params = self.params_entropy();
        match self.index_entropy() {
            Some(index) => (params + &index, Some(index)),
            None => (params, None),
        }
    }

    /// Entropy of each row's continuous parameters alone (the sum of the Betas' entropies, each
    /// ≤ 0 on `[0, 1]`: 0 is uniform).
    pub fn params_entropy(&self) -> Tensor {
        let (a, b) = (&self.alpha, &self.beta);
        let ab = a + b;
        let log_beta_fn = a.lgamma() + b.lgamma() - ab.lgamma();
        let h = log_beta_fn - (a - 1.0) * a.digamma() - (b - 1.0) * b.digamma()
            + (&ab - 2.0) * ab.digamma();
        h.sum_dim_intlist(1, false, Kind::Float)
    }

    /// Entropy of each row's reference index alone (`ln n_choices` when uniform), when the
    /// action has a discrete part.
    pub fn index_entropy(&self) -> Option<Tensor> {
        self.logits.as_ref().map(|logits| {
            let log_p = logits.log_softmax(1, Kind::Float);
            -(log_p.exp() * log_p).sum_dim_intlist(1, false, Kind::Float)
        })
    }
}

/// The distribution parameters of one row, copied to the CPU, to sample from in Rust.
#[derive(Debug, Clone, Copy)]
pub struct RowParams<'a> {
    /// Logits (empty without a discrete part).
    pub logits: &'a [f32],
    /// Beta α per parameter.
    pub alpha: &'a [f32],
    /// Beta β per parameter.
    pub beta: &'a [f32],
}

impl RowParams<'_> {
    /// A sampled action, or with `deterministic` the most likely one (the arg-max index and
    /// each Beta's mode), written into `action`.
    pub fn choose(&self, deterministic: bool, rng: &mut dyn RngCore, action: &mut HybridAction) {
        action.index = if self.logits.is_empty() {
            0
        } else if deterministic {
            argmax(self.logits)
        } else {
            sample_categorical(self.logits, rng)
        };
        action.params.clear();
        for (&a, &b) in self.alpha.iter().zip(self.beta) {
            let (a, b) = (f64::from(a), f64::from(b));
            let x = if deterministic {
                beta_mode(a, b)
            } else {
                match rand_distr::Beta::new(a, b) {
                    Ok(dist) => dist.sample(rng),
                    // Only for parameters that are not finite numbers > 0, which 1 + softplus
                    // rules out unless the network diverged: fall back to the middle.
                    Err(_) => 0.5,
                }
            };
            action.params.push(x.clamp(PARAM_EPS, 1.0 - PARAM_EPS));
        }
    }
}

/// The mode of Beta(a, b) for a, b ≥ 1 (the mean where the mode is not unique).
pub fn beta_mode(a: f64, b: f64) -> f64 {
    let denominator = a + b - 2.0;
    if denominator > 1e-9 {
        ((a - 1.0) / denominator).clamp(0.0, 1.0)
    } else {
        a / (a + b)
    }
}

fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in values.iter().enumerate() {
        if *v > values[best] {
            best = i;
        }
    }
    best
}

fn sample_categorical(logits: &[f32], rng: &mut dyn RngCore) -> usize {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let weights: Vec<f64> = logits.iter().map(|l| f64::from(l - max).exp()).collect();
    let total: f64 = weights.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return 0;
    }
    let mut u = rng.random::<f64>() * total;
    for (i, w) in weights.iter().enumerate() {
        if u < *w {
            return i;
        }
        u -= w;
    }
    weights.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use statrs_free::*;

    /// Direct (scalar, f64) formulas to check the tensor code against.
    mod statrs_free {
        pub fn ln_gamma(x: f64) -> f64 {
            // Lanczos approximation (g = 7, n = 9), accurate to ~1e-13 for x > 0.
            const G: [f64; 9] = [
                0.999_999_999_999_809_9,
                676.520_368_121_885_1,
                -1_259.139_216_722_402_8,
                771.323_428_777_653_1,
                -176.615_029_162_140_6,
                12.507_343_278_686_905,
                -0.138_571_095_265_720_12,
                9.984_369_578_019_572e-6,
                1.505_632_735_149_311_6e-7,
            ];
            let x = x - 1.0;
            let mut a = G[0];
            let t = x + 7.5;
            for (i, g) in G.iter().enumerate().skip(1) {
                a += g / (x + i as f64);
            }
            0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
        }

        pub fn beta_ln_pdf(x: f64, a: f64, b: f64) -> f64 {
            (a - 1.0) * x.ln() + (b - 1.0) * (1.0 - x).ln() - ln_gamma(a) - ln_gamma(b)
                + ln_gamma(a + b)
        }
    }

    fn spec() -> ActionSpec {
        ActionSpec {
            n_choices: Some(3),
            n_params: 2,
        }
    }

    #[test]
    fn hybrid_log_prob_is_the_sum_of_the_parts() {
        // One row: logits, then the α and β pre-activations.
        let raw = [0.3_f32, -1.0, 2.0, 0.5, -0.2, 1.5, 0.1];
        let output = Tensor::from_slice(&raw).view([1, 7]);
        let dist = ActionDist::from_output(&output, &spec());
        let index = Tensor::from_slice(&[2_i64]);
        let x = [0.25_f64, 0.8];
        let params = Tensor::from_slice(&[x[0] as f32, x[1] as f32]).view([1, 2]);
        let lp = dist.log_prob(&index, &params).double_value(&[0]);

        let softplus = |v: f32| (1.0 + f64::from(v).exp()).ln();
        let logits: Vec<f64> = raw[..3].iter().map(|v| f64::from(*v)).collect();
        let log_z = logits.iter().map(|l| l.exp()).sum::<f64>().ln();
        let (a0, a1) = (1.0 + softplus(raw[3]), 1.0 + softplus(raw[4]));
        let (b0, b1) = (1.0 + softplus(raw[5]), 1.0 + softplus(raw[6]));
        let expected = (logits[2] - log_z) + beta_ln_pdf(x[0], a0, b0) + beta_ln_pdf(x[1], a1, b1);
        assert!((lp - expected).abs() < 1e-4, "{lp} vs {expected}");
    }

    #[test]
    fn entropy_matches_a_numerical_integral() {
        let raw = [0.3_f32, -1.0, 2.0, 0.5, -0.2, 1.5, 0.1];
        let output = Tensor::from_slice(&raw).view([1, 7]);
        let dist = ActionDist::from_output(&output, &spec());
        let h = dist.entropy().double_value(&[0]);

        let softplus = |v: f32| (1.0 + f64::from(v).exp()).ln();
        let logits: Vec<f64> = raw[..3].iter().map(|v| f64::from(*v)).collect();
        let log_z = logits.iter().map(|l| l.exp()).sum::<f64>().ln();
        let h_cat: f64 = logits
            .iter()
            .map(|l| -(l - log_z).exp() * (l - log_z))
            .sum();
        // −∫ f ln f by the midpoint rule.
        let beta_entropy = |a: f64, b: f64| {
            let n = 200_000;
            (0..n)
                .map(|i| {
                    let x = (i as f64 + 0.5) / n as f64;
                    let lf = beta_ln_pdf(x, a, b);
                    -lf.exp() * lf / n as f64
                })
                .sum::<f64>()
        };
        let expected = h_cat
            + beta_entropy(1.0 + softplus(raw[3]), 1.0 + softplus(raw[5]))
            + beta_entropy(1.0 + softplus(raw[4]), 1.0 + softplus(raw[6]));
        assert!((h - expected).abs() < 1e-4, "{h} vs {expected}");
        let h_index = dist.index_entropy().map(|t| t.double_value(&[0]));
        assert!(
            h_index.is_some_and(|v| (v - h_cat).abs() < 1e-5),
            "{h_index:?} vs {h_cat}"
        );
        let h_params = dist.params_entropy().double_value(&[0]);
        assert!(
            (h_params + h_cat - h).abs() < 1e-5,
            "{h_params} + {h_cat} vs {h}"
        );
        // Without a discrete part there is no index entropy.
        let continuous = ActionSpec {
            n_choices: None,
            ..spec()
        };
        let no_index = ActionDist::from_output(&output.narrow(1, 3, 4), &continuous);
        assert!(no_index.index_entropy().is_none());
    }

    #[test]
    fn sampling_is_seeded_and_follows_the_distribution() {
        let logits = [0.0_f32, 1.0, -1.0];
        let (alpha, beta) = ([3.0_f32, 1.5], [2.0_f32, 4.0]);
        let row = RowParams {
            logits: &logits,
            alpha: &alpha,
            beta: &beta,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut action = HybridAction::default();
        let n = 20_000;
        let mut counts = [0usize; 3];
        let mut mean = 0.0;
        for _ in 0..n {
            row.choose(false, &mut rng, &mut action);
            counts[action.index] += 1;
            mean += action.params[0] / n as f64;
            assert!(action.params.iter().all(|p| (0.0..=1.0).contains(p)));
        }
        let z: f64 = logits.iter().map(|l| f64::from(*l).exp()).sum();
        for (i, c) in counts.iter().enumerate() {
            let p = f64::from(logits[i]).exp() / z;
            assert!((*c as f64 / n as f64 - p).abs() < 0.02, "{counts:?}");
        }
        assert!(
            (mean - 0.6).abs() < 0.01,
            "Beta(3, 2) mean is 0.6, got {mean}"
        );
        // Same seed, same actions.
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut x, mut y) = (HybridAction::default(), HybridAction::default());
        row.choose(false, &mut a, &mut x);
        row.choose(false, &mut b, &mut y);
        assert_eq!(x, y);
        // Deterministic: arg-max index and the Beta modes (a−1)/(a+b−2).
        row.choose(true, &mut a, &mut x);
        assert_eq!(x.index, 1);
        assert!((x.params[0] - 2.0 / 3.0).abs() < 1e-6);
        assert!((x.params[1] - 0.5 / 3.5).abs() < 1e-6);
    }
}
