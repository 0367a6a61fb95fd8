//! Policies: which action an agent takes from its observation.

use rand::{Rng, RngCore};

use crate::{ActionSpec, HybridAction};

/// Chooses an action from an observation. A minimal impl is [`act`](Self::act); learners
/// override [`act_batch`](Self::act_batch) to run one batched forward pass.
pub trait Policy {
    /// One agent's action for `observation`, fitting `spec`.
    fn act(
        &mut self,
        observation: &[f32],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
    ) -> HybridAction;

    /// Actions for a batch: `observations` holds `out.len()` observations of equal length, back
    /// to back. The default calls [`act`](Self::act) for each.
    fn act_batch(
        &mut self,
        observations: &[f32],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
        out: &mut [HybridAction],
    ) {
        if out.is_empty() {
            return;
        }
        let len = observations.len() / out.len();
        for (obs, action) in observations.chunks_exact(len.max(1)).zip(out.iter_mut()) {
            *action = self.act(obs, spec, rng);
        }
    }

    /// [`act_batch`](Self::act_batch) where only some reference indices are available:
    /// `available` holds `spec.n_choices` flags per action, back to back
    /// ([`MultiAgentEnv::available_indices`](crate::MultiAgentEnv::available_indices)). Policies
    /// that learned with such masks override it; the default ignores them.
    fn act_batch_masked(
        &mut self,
        observations: &[f32],
        _available: &[bool],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
        out: &mut [HybridAction],
    ) {
        self.act_batch(observations, spec, rng, out);
    }
}

/// Uniformly random actions: a uniform discrete index and uniform parameters in `[0, 1]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomPolicy;

impl Policy for RandomPolicy {
    fn act(
        &mut self,
        _observation: &[f32],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
    ) -> HybridAction {
        let index = spec.n_choices.map_or(0, |n| rng.random_range(0..n.max(1)));
        let params = (0..spec.n_params).map(|_| rng.random::<f64>()).collect();
        HybridAction { index, params }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn random_policy_fits_the_spec_and_is_seeded() {
        let spec = ActionSpec {
            n_choices: Some(3),
            n_params: 2,
        };
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut seen = [false; 3];
        for _ in 0..200 {
            let x = RandomPolicy.act(&[], &spec, &mut a);
            assert_eq!(x, RandomPolicy.act(&[], &spec, &mut b));
            spec.check(0, &x).unwrap();
            seen[x.index] = true;
        }
        assert!(seen.iter().all(|s| *s));
    }
}
