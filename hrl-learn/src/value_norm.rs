//! Running normalisation of value targets, as the official MAPPO's `ValueNorm`: debiased
//! exponential moving averages of the mean and the mean square.

use serde::{Deserialize, Serialize};

/// Running mean and variance of the value targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValueNorm {
    beta: f64,
    running_mean: f64,
    running_mean_sq: f64,
    debiasing_term: f64,
}

const MIN_VARIANCE: f64 = 1e-2;
const DEBIAS_EPS: f64 = 1e-5;

impl ValueNorm {
    /// A normaliser with EMA factor `beta` (0.99999 in the official MAPPO).
    pub fn new(beta: f64) -> Self {
        Self {
            beta,
            running_mean: 0.0,
            running_mean_sq: 0.0,
            debiasing_term: 0.0,
        }
    }

    /// Folds a batch of targets into the statistics (one EMA step with the batch's moments).
    pub fn update(&mut self, targets: &[f32]) {
        self.update_with_sums(Self::sums(targets));
    }

    /// The sums a batch of targets adds to the statistics: of the targets, of their squares,
    /// and their count (summed over the parts of a batch split across ranks, they are the
    /// whole batch's).
    pub fn sums(targets: &[f32]) -> [f64; 3] {
        [
            targets.iter().map(|t| f64::from(*t)).sum::<f64>(),
            targets.iter().map(|t| f64::from(*t).powi(2)).sum::<f64>(),
            targets.len() as f64,
        ]
    }

    /// [`update`](Self::update) with a batch's [`sums`](Self::sums) (nothing for an empty
    /// batch).
    pub fn update_with_sums(&mut self, [sum, sum_sq, n]: [f64; 3]) {
        if n <= 0.0 {
            return;
        }
        let mean = sum / n;
        let mean_sq = sum_sq / n;
        let w = self.beta;
        self.running_mean = w * self.running_mean + (1.0 - w) * mean;
        self.running_mean_sq = w * self.running_mean_sq + (1.0 - w) * mean_sq;
        self.debiasing_term = w * self.debiasing_term + (1.0 - w);
    }

    /// The debiased mean and variance (variance at least 1e-2).
    pub fn mean_var(&self) -> (f64, f64) {
        let d = self.debiasing_term.max(DEBIAS_EPS);
        let mean = self.running_mean / d;
        let mean_sq = self.running_mean_sq / d;
        (mean, (mean_sq - mean * mean).max(MIN_VARIANCE))
    }

    /// `(x − mean) / std`.
    pub fn normalize(&self, x: f32) -> f32 {
        let (mean, var) = self.mean_var();
        ((f64::from(x) - mean) / var.sqrt()) as f32
    }

    /// `x · std + mean`.
    pub fn denormalize(&self, x: f32) -> f32 {
        let (mean, var) = self.mean_var();
        (f64::from(x) * var.sqrt() + mean) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_are_debiased_moving_averages() {
        let mut norm = ValueNorm::new(0.9);
        norm.update(&[1.0, 3.0]);
        // One step: debiasing makes the estimate the batch's own moments.
        let (mean, var) = norm.mean_var();
        assert!((mean - 2.0).abs() < 1e-12 && (var - 1.0).abs() < 1e-12);
        norm.update(&[10.0, 10.0]);
        // EMA: m = (0.9·0.1·2 + 0.1·10) / (1 − 0.81), mean_sq likewise.
        let d = 1.0 - 0.81;
        let m = (0.9 * 0.1 * 2.0 + 0.1 * 10.0) / d;
        let sq = (0.9 * 0.1 * 5.0 + 0.1 * 100.0) / d;
        let (mean, var) = norm.mean_var();
        assert!((mean - m).abs() < 1e-9, "{mean} vs {m}");
        assert!((var - (sq - m * m)).abs() < 1e-9);
        let x = 7.5_f32;
        assert!((norm.denormalize(norm.normalize(x)) - x).abs() < 1e-5);
        assert!((f64::from(norm.normalize(m as f32))).abs() < 1e-5);
    }

    #[test]
    fn a_constant_target_keeps_a_variance_floor() {
        let mut norm = ValueNorm::new(0.99);
        for _ in 0..10 {
            norm.update(&[4.0; 8]);
        }
        let (mean, var) = norm.mean_var();
        assert!((mean - 4.0).abs() < 1e-9);
        assert_eq!(var, MIN_VARIANCE);
        assert!(norm.normalize(4.0).abs() < 1e-5);
    }
}
