//! Action distributions: a categorical reference index × independent distributions for the
//! continuous parameters in `[0, 1]` (the hybrid head of the ROI-guided scheme), or the
//! continuous part alone (the accelerations of the end-to-end and shielding schemes). The
//! continuous part is a Beta per parameter, or a Gaussian in a normalised space mapped to
//! `[0, 1]` by clipping (RLlib's, as MARLlib ran it) or by a tanh squash ([`ParamDist`]).
//!
//! Densities, entropies and KL divergences are tensors (they carry gradients in the PPO
//! update); sampling runs in Rust on the CPU from a per-environment seeded generator, so
//! rollouts are deterministic whatever the device and the number of threads. What the rollout
//! stores and the log-density is evaluated on is the *raw* sample (the Beta's value in
//! `(0, 1)`, the Gaussian's unbounded `z`); [`ParamDist::to_unit`] maps it to what the
//! environment receives.

use hrl_core::{ActionSpec, HybridAction};
use rand::{Rng, RngCore};
use rand_distr::{Distribution, StandardNormal};
use tch::{Kind, Tensor};

use crate::ParamDist;

/// Sampled Beta parameters are kept this far inside `(0, 1)`, where the log-density is finite.
pub const PARAM_EPS: f64 = 1e-6;

/// The Gaussians' log-std is held in this range in densities, entropies and sampling (far
/// outside anything a policy uses; it keeps a diverging network finite).
pub const LOG_STD_RANGE: (f64, f64) = (-20.0, 5.0);

impl ParamDist {
    /// What the environment receives for the raw sample `raw`, in `[0, 1]`.
    pub fn to_unit(self, raw: f64) -> f64 {
        match self {
            ParamDist::Beta => raw.clamp(PARAM_EPS, 1.0 - PARAM_EPS),
            ParamDist::ClippedGaussian => ((raw + 1.0) * 0.5).clamp(0.0, 1.0),
            ParamDist::TanhGaussian => ((raw.tanh() + 1.0) * 0.5).clamp(0.0, 1.0),
        }
    }
}

/// The network output split into distribution parameters, for a batch of `B` rows.
#[derive(Debug)]
pub struct ActionDist {
    /// The continuous part's family.
    pub kind: ParamDist,
    /// Logits of the reference index, `[B, n_choices]`, when the action has a discrete part.
    pub logits: Option<Tensor>,
    /// `[B, n_params]`: Beta α (each > 1, unimodal) or the Gaussian's mean.
    pub first: Tensor,
    /// `[B, n_params]`: Beta β (each > 1) or the Gaussian's log-std (within [`LOG_STD_RANGE`]).
    pub second: Tensor,
}

/// Width of the actor's last layer for `spec`.
pub fn head_width(spec: &ActionSpec) -> usize {
    spec.n_choices.unwrap_or(0) + 2 * spec.n_params
}

const HALF_LN_TAU: f64 = 0.918_938_533_204_672_7;

impl ActionDist {
    /// Splits a raw `[B, head_width(spec)]` output: logits first, then α and β through
    /// `1 + softplus` (Beta), or the mean and the log-std as they are (Gaussians).
    pub fn from_output(output: &Tensor, spec: &ActionSpec, kind: ParamDist) -> Self {
        let k = spec.n_choices.unwrap_or(0) as i64;
        let p = spec.n_params as i64;
        let logits = (k > 0).then(|| output.narrow(1, 0, k));
        let (first, second) = match kind {
            ParamDist::Beta => (
                output.narrow(1, k, p).softplus() + 1.0,
                output.narrow(1, k + p, p).softplus() + 1.0,
            ),
            ParamDist::ClippedGaussian | ParamDist::TanhGaussian => (
                output.narrow(1, k, p),
                output
                    .narrow(1, k + p, p)
                    .clamp(LOG_STD_RANGE.0, LOG_STD_RANGE.1),
            ),
        };
        Self {
            kind,
            logits,
            first,
            second,
        }
    }

    /// These distributions with the indices not `available` (`[B, n_choices]`, bool) given
    /// probability zero (their logits set to −10⁹).
    pub fn masked(mut self, available: &Tensor) -> Self {
        if let Some(logits) = &self.logits {
            self.logits = Some(logits.masked_fill(&available.logical_not(), -1e9));
        }
        self
    }

    /// Log-density of the actions: `index` `[B]` (int64; ignored without a discrete part) and
    /// raw `params` `[B, n_params]`. The parts are independent, so the log-densities add.
    #[cfg(test)]
    pub fn log_prob(&self, index: &Tensor, params: &Tensor) -> Tensor {
        let mut lp = self.params_log_prob(params);
        if let Some(index_lp) = self.index_log_prob(index) {
            lp += index_lp;
        }
        lp
    }

    /// Log-density of the reference index alone, when the action has a discrete part.
    pub fn index_log_prob(&self, index: &Tensor) -> Option<Tensor> {
        self.logits.as_ref().map(|logits| {
            let log_p = logits.log_softmax(1, Kind::Float);
            log_p.gather(1, &index.unsqueeze(1), false).squeeze_dim(1)
        })
    }

    /// Log-density of the raw continuous parameters alone (summed over the parameters).
    pub fn params_log_prob(&self, params: &Tensor) -> Tensor {
        let per_param = match self.kind {
            ParamDist::Beta => {
                let x = params.clamp(PARAM_EPS, 1.0 - PARAM_EPS);
                let (alpha, beta) = (&self.first, &self.second);
                let log_beta_fn = alpha.lgamma() + beta.lgamma() - (alpha + beta).lgamma();
                (alpha - 1.0) * x.log() + (beta - 1.0) * (-&x + 1.0).log() - log_beta_fn
            }
            ParamDist::ClippedGaussian | ParamDist::TanhGaussian => {
                let (mean, log_std) = (&self.first, &self.second);
                let z = (params - mean) * (-log_std).exp();
                &z * &z * -0.5 - log_std - HALF_LN_TAU
            }
        };
        per_param.sum_dim_intlist(1, false, Kind::Float)
    }

    /// Entropy of each row's distribution (the sum of the parts' entropies).
    #[cfg(test)]
    pub fn entropy(&self) -> Tensor {
        self.entropy_and_index_entropy().0
    }

    /// Each row's entropy (the sum of the parts') and [`Self::index_entropy`], the index's
    /// computed once.
    pub fn entropy_and_index_entropy(&self) -> (Tensor, Option<Tensor>) {
        let params = self.params_entropy();
        match self.index_entropy() {
            Some(index) => (params + &index, Some(index)),
            None => (params, None),
        }
    }

    /// Entropy of each row's continuous parameters alone: the sum of the Betas' entropies
    /// (each ≤ 0 on `[0, 1]`: 0 is uniform), or of the raw Gaussians'.
    pub fn params_entropy(&self) -> Tensor {
        let h = match self.kind {
            ParamDist::Beta => {
                let (a, b) = (&self.first, &self.second);
                let ab = a + b;
                let log_beta_fn = a.lgamma() + b.lgamma() - ab.lgamma();
                log_beta_fn - (a - 1.0) * a.digamma() - (b - 1.0) * b.digamma()
                    + (&ab - 2.0) * ab.digamma()
            }
            ParamDist::ClippedGaussian | ParamDist::TanhGaussian => {
                &self.second + 0.5 + HALF_LN_TAU
            }
        };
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

    /// `KL(self ‖ other)` of each row's reference index, when the action has a discrete part.
    pub fn index_kl(&self, other: &ActionDist) -> Option<Tensor> {
        match (&self.logits, &other.logits) {
            (Some(p), Some(q)) => {
                let (log_p, log_q) = (p.log_softmax(1, Kind::Float), q.log_softmax(1, Kind::Float));
                Some((log_p.exp() * (&log_p - log_q)).sum_dim_intlist(1, false, Kind::Float))
            }
            _ => None,
        }
    }

    /// `KL(self ‖ other)` of each row's continuous parameters (closed form, summed over the
    /// parameters; both of the same family).
    pub fn params_kl(&self, other: &ActionDist) -> Tensor {
        let kl = match self.kind {
            ParamDist::Beta => {
                let (a1, b1, a2, b2) = (&self.first, &self.second, &other.first, &other.second);
                let ln_b = |a: &Tensor, b: &Tensor| a.lgamma() + b.lgamma() - (a + b).lgamma();
                let ab1 = a1 + b1;
                ln_b(a2, b2) - ln_b(a1, b1)
                    + (a1 - a2) * a1.digamma()
                    + (b1 - b2) * b1.digamma()
                    + (a2 - a1 + b2 - b1) * ab1.digamma()
            }
            ParamDist::ClippedGaussian | ParamDist::TanhGaussian => {
                let (m1, s1, m2, s2) = (&self.first, &self.second, &other.first, &other.second);
                let var_ratio = ((s1 - s2) * 2.0).exp();
                let diff = (m1 - m2) * (-s2).exp();
                (s2 - s1) + (var_ratio + &diff * &diff) * 0.5 - 0.5
            }
        };
        kl.sum_dim_intlist(1, false, Kind::Float)
    }

    /// `KL(self ‖ other)` of each row's whole action (the sum of the parts').
    pub fn kl(&self, other: &ActionDist) -> Tensor {
        let params = self.params_kl(other);
        match self.index_kl(other) {
            Some(index) => params + index,
            None => params,
        }
    }
}

/// The distribution parameters of one row, copied to the CPU, to sample from in Rust.
#[derive(Debug, Clone, Copy)]
pub struct RowParams<'a> {
    /// The continuous part's family.
    pub kind: ParamDist,
    /// Logits (empty without a discrete part).
    pub logits: &'a [f32],
    /// Beta α, or the Gaussian's mean, per parameter.
    pub first: &'a [f32],
    /// Beta β, or the Gaussian's log-std, per parameter.
    pub second: &'a [f32],
}

impl RowParams<'_> {
    /// A sampled action, or with `deterministic` the most likely one (the arg-max index and
    /// each Beta's mode or Gaussian's mean), written into `action` as the environment
    /// receives it (each parameter in `[0, 1]`).
    pub fn choose(&self, deterministic: bool, rng: &mut dyn RngCore, action: &mut HybridAction) {
        self.choose_raw(deterministic, rng, action, |_, _| {});
    }

    /// [`Self::choose`], handing each parameter's raw sample (what the log-density is
    /// evaluated on) to `raw(param_idx, value)` as well.
    pub fn choose_raw(
        &self,
        deterministic: bool,
        rng: &mut dyn RngCore,
        action: &mut HybridAction,
        raw: impl FnMut(usize, f64),
    ) {
        self.choose_raw_with(deterministic, None, rng, action, raw);
    }

    /// [`Self::choose_raw`], the index sampled from the given uniform draw `index_draw` in
    /// `[0, 1)` by the inverse distribution function when there is one (so that a draw held
    /// over several steps keeps choosing the same index while the logits stay alike), from
    /// `rng` otherwise.
    pub fn choose_raw_with(
        &self,
        deterministic: bool,
        index_draw: Option<f64>,
        rng: &mut dyn RngCore,
        action: &mut HybridAction,
        mut raw: impl FnMut(usize, f64),
    ) {
        action.index = if self.logits.is_empty() {
            0
        } else if deterministic {
            argmax(self.logits)
        } else {
            match index_draw {
                Some(u) => categorical_from_uniform(self.logits, u),
                None => sample_categorical(self.logits, rng),
            }
        };
        action.params.clear();
        for (p, (&a, &b)) in self.first.iter().zip(self.second).enumerate() {
            let (a, b) = (f64::from(a), f64::from(b));
            let x = match self.kind {
                ParamDist::Beta if deterministic => beta_mode(a, b),
                ParamDist::Beta => match rand_distr::Beta::new(a, b) {
                    Ok(dist) => dist.sample(rng),
                    // Only for parameters that are not finite numbers > 0, which 1 + softplus
                    // rules out unless the network diverged: fall back to the middle.
                    Err(_) => 0.5,
                },
                ParamDist::ClippedGaussian | ParamDist::TanhGaussian => {
                    let mean = if a.is_finite() { a } else { 0.0 };
                    if deterministic {
                        mean
                    } else {
                        let log_std = b.clamp(LOG_STD_RANGE.0, LOG_STD_RANGE.1);
                        let noise: f64 = StandardNormal.sample(rng);
                        mean + log_std.exp() * noise
                    }
                }
            };
            let x = match self.kind {
                ParamDist::Beta => x.clamp(PARAM_EPS, 1.0 - PARAM_EPS),
                _ => x,
            };
            raw(p, x);
            action.params.push(self.kind.to_unit(x));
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
    categorical_index(logits, || rng.random::<f64>())
}

/// The index whose cumulative probability first exceeds `u` ∈ `[0, 1)`.
fn categorical_from_uniform(logits: &[f32], u: f64) -> usize {
    categorical_index(logits, || u)
}

/// Inverse-CDF sampling; `draw` is called once, after the weights (the order the generator
/// was always drawn in).
fn categorical_index(logits: &[f32], draw: impl FnOnce() -> f64) -> usize {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let weights: Vec<f64> = logits.iter().map(|l| f64::from(l - max).exp()).collect();
    let total: f64 = weights.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return 0;
    }
    let mut u = draw() * total;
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
        let dist = ActionDist::from_output(&output, &spec(), ParamDist::Beta);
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
        let dist = ActionDist::from_output(&output, &spec(), ParamDist::Beta);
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
        let no_index =
            ActionDist::from_output(&output.narrow(1, 3, 4), &continuous, ParamDist::Beta);
        assert!(no_index.index_entropy().is_none());
    }

    #[test]
    fn sampling_is_seeded_and_follows_the_distribution() {
        let logits = [0.0_f32, 1.0, -1.0];
        let (alpha, beta) = ([3.0_f32, 1.5], [2.0_f32, 4.0]);
        let row = RowParams {
            kind: ParamDist::Beta,
            logits: &logits,
            first: &alpha,
            second: &beta,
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

    #[test]
    fn clipped_gaussian_log_prob_is_the_raw_samples_density() {
        // One row: logits, then the means and the log-stds.
        let raw = [0.3_f32, -1.0, 2.0, -1.4, 0.2, -0.5, 0.3];
        let output = Tensor::from_slice(&raw).view([1, 7]);
        let dist = ActionDist::from_output(&output, &spec(), ParamDist::ClippedGaussian);
        // The first sample lies below −1, so the environment sees 0; its density is still the
        // raw value's, not the clipped one's.
        let z = [-1.9_f64, 0.4];
        let index = Tensor::from_slice(&[1_i64]);
        let params = Tensor::from_slice(&[z[0] as f32, z[1] as f32]).view([1, 2]);
        let lp = dist.log_prob(&index, &params).double_value(&[0]);
        let normal_ln_pdf = |x: f64, mean: f64, log_std: f64| {
            let s = log_std.exp();
            -0.5 * ((x - mean) / s).powi(2) - log_std - 0.5 * (2.0 * std::f64::consts::PI).ln()
        };
        let logits: Vec<f64> = raw[..3].iter().map(|v| f64::from(*v)).collect();
        let log_z = logits.iter().map(|l| l.exp()).sum::<f64>().ln();
        let expected = (logits[1] - log_z)
            + normal_ln_pdf(z[0], f64::from(raw[3]), f64::from(raw[5]))
            + normal_ln_pdf(z[1], f64::from(raw[4]), f64::from(raw[6]));
        assert!((lp - expected).abs() < 1e-4, "{lp} vs {expected}");
        assert_eq!(ParamDist::ClippedGaussian.to_unit(z[0]), 0.0);
        assert!((ParamDist::ClippedGaussian.to_unit(z[1]) - 0.7).abs() < 1e-12);
        assert_eq!(ParamDist::ClippedGaussian.to_unit(3.0), 1.0);
        assert!((ParamDist::TanhGaussian.to_unit(0.0) - 0.5).abs() < 1e-12);
        // Entropy: ln σ + ½ ln 2πe per parameter, plus the index's.
        let h_params = dist.params_entropy().double_value(&[0]);
        let expected_h = f64::from(raw[5] + raw[6]) + (2.0 * std::f64::consts::PI).ln() + 1.0;
        assert!(
            (h_params - expected_h).abs() < 1e-5,
            "{h_params} vs {expected_h}"
        );
    }

    #[test]
    fn clipped_gaussian_sampling_reaches_the_bounds_and_keeps_the_raw_value() {
        let logits = [0.0_f32, 0.0];
        // Mean −0.5 and σ = 1 in the normalised space: P(z < −1) = Φ(−0.5) ≈ 0.3085.
        let (mean, log_std) = ([-0.5_f32], [0.0_f32]);
        let row = RowParams {
            kind: ParamDist::ClippedGaussian,
            logits: &logits,
            first: &mean,
            second: &log_std,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut action = HybridAction::default();
        let n = 40_000;
        let (mut at_zero, mut raw_mean) = (0usize, 0.0);
        for _ in 0..n {
            let mut raw = f64::NAN;
            row.choose_raw(false, &mut rng, &mut action, |_, z| raw = z);
            assert_eq!(action.params[0], ParamDist::ClippedGaussian.to_unit(raw));
            at_zero += usize::from(action.params[0] == 0.0);
            raw_mean += raw / n as f64;
        }
        let p0 = at_zero as f64 / n as f64;
        assert!((p0 - 0.3085).abs() < 0.01, "{p0}");
        assert!((raw_mean + 0.5).abs() < 0.02, "{raw_mean}");
        // Deterministic: the mean, mapped.
        row.choose(true, &mut rng, &mut action);
        assert!((action.params[0] - 0.25).abs() < 1e-7);
    }

    #[test]
    fn kl_matches_a_monte_carlo_estimate_for_every_family() {
        let p_raw = [0.3_f32, -1.0, 2.0, 0.5, -0.2, 1.5, 0.1];
        let q_raw = [0.1_f32, 0.4, 1.2, 0.9, -0.6, 1.0, 0.4];
        for kind in [ParamDist::Beta, ParamDist::ClippedGaussian] {
            let p =
                ActionDist::from_output(&Tensor::from_slice(&p_raw).view([1, 7]), &spec(), kind);
            let q =
                ActionDist::from_output(&Tensor::from_slice(&q_raw).view([1, 7]), &spec(), kind);
            let kl = p.kl(&q).double_value(&[0]);
            // E_p[ln p − ln q] over samples of p.
            let (logits, first, second) = (
                Vec::<f32>::try_from(p.logits.as_ref().unwrap().flatten(0, -1)).unwrap(),
                Vec::<f32>::try_from(p.first.flatten(0, -1)).unwrap(),
                Vec::<f32>::try_from(p.second.flatten(0, -1)).unwrap(),
            );
            let row = RowParams {
                kind,
                logits: &logits,
                first: &first,
                second: &second,
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            let n = 40_000;
            let (mut index, mut params) = (Vec::with_capacity(n), Vec::with_capacity(2 * n));
            let mut action = HybridAction::default();
            for _ in 0..n {
                row.choose_raw(false, &mut rng, &mut action, |_, z| params.push(z as f32));
                index.push(action.index as i64);
            }
            let index = Tensor::from_slice(&index);
            let params = Tensor::from_slice(&params).view([n as i64, 2]);
            let rep = |d: &[f32]| Tensor::from_slice(d).view([1, 7]).repeat([n as i64, 1]);
            let (pn, qn) = (
                ActionDist::from_output(&rep(&p_raw), &spec(), kind),
                ActionDist::from_output(&rep(&q_raw), &spec(), kind),
            );
            let estimate = (pn.log_prob(&index, &params) - qn.log_prob(&index, &params))
                .mean(Kind::Double)
                .double_value(&[]);
            assert!(kl > 0.0, "{kind:?}: {kl}");
            assert!(
                (kl - estimate).abs() < 0.03 * kl.max(0.3),
                "{kind:?}: {kl} vs {estimate}"
            );
            // Zero against itself.
            assert!(p.kl(&p).double_value(&[0]).abs() < 1e-6);
        }
    }

    #[test]
    fn a_held_uniform_draw_picks_by_the_inverse_distribution_function() {
        let logits = [0.0_f32, 1.0, -1.0];
        let z: f64 = logits.iter().map(|l| f64::from(*l).exp()).sum();
        let p: Vec<f64> = logits.iter().map(|l| f64::from(*l).exp() / z).collect();
        let (first, second) = ([2.0_f32], [2.0_f32]);
        let row = RowParams {
            kind: ParamDist::Beta,
            logits: &logits,
            first: &first,
            second: &second,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut action = HybridAction::default();
        for (u, expected) in [
            (0.0, 0),
            (p[0] - 1e-9, 0),
            (p[0] + 1e-9, 1),
            (p[0] + p[1] + 1e-9, 2),
            (0.999_999, 2),
        ] {
            row.choose_raw_with(false, Some(u), &mut rng, &mut action, |_, _| {});
            assert_eq!(action.index, expected, "u = {u}");
        }
        // The same draw gives what the generator's own draw gives.
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let u = a.random::<f64>();
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut c = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut x = HybridAction::default();
        row.choose(false, &mut b, &mut x);
        row.choose_raw_with(false, Some(u), &mut c, &mut action, |_, _| {});
        assert_eq!(x.index, action.index);
    }
}
