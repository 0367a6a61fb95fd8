//! Policies: which action an agent takes from its observation.

use rand::{Rng, RngCore};

use crate::{ActionSpec, HybridAction};

/// Chooses an action from an observation. A minimal impl is [`act`](Self::act); learners
/// override [`act_batch`](Self::act_batch) to run one batched forward pass.
pub trait Policy {
    /// Agent `agent_idx`'s action for `observation`, fitting `spec`. The index says which agent
    /// of the environment acts, so that a policy with roles (a scripted leader and follower,
    /// per-agent parameters) need not decode it from the observation; a shared policy ignores
    /// it.
    fn act(
        &mut self,
        agent_idx: usize,
        observation: &[f32],
        spec: &ActionSpec,
        rng: &mut dyn RngCore,
    ) -> HybridAction;

    /// Actions for a batch: `observations` holds `out.len()` observations of equal length, back
    /// to back, the `i`-th of agent `i` (one environment's agents in order). The default calls
    /// [`act`](Self::act) for each.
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
        for (agent_idx, (obs, action)) in observations
            .chunks_exact(len.max(1))
            .zip(out.iter_mut())
            .enumerate()
        {
            *action = self.act(agent_idx, obs, spec, rng);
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
        _agent_idx: usize,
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

    /// Issue 24: a policy learns which agent it acts for, also through the batched call.
    #[test]
    fn the_default_batch_names_each_agent() {
        struct Roles;
        impl Policy for Roles {
            fn act(
                &mut self,
                agent_idx: usize,
                observation: &[f32],
                _spec: &ActionSpec,
                _rng: &mut dyn RngCore,
            ) -> HybridAction {
                HybridAction {
                    index: agent_idx,
                    params: vec![f64::from(observation[0])],
                }
            }
        }
        let spec = ActionSpec {
            n_choices: Some(3),
            n_params: 1,
        };
        let mut out = vec![HybridAction::default(); 3];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        Roles.act_batch(&[0.5, 0.0, 0.25, 0.0, 1.0, 0.0], &spec, &mut rng, &mut out);
        let got: Vec<(usize, f64)> = out.iter().map(|a| (a.index, a.params[0])).collect();
        assert_eq!(got, [(0, 0.5), (1, 0.25), (2, 1.0)]);
    }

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
            let x = RandomPolicy.act(0, &[], &spec, &mut a);
            assert_eq!(x, RandomPolicy.act(0, &[], &spec, &mut b));
            spec.check(0, &x).unwrap();
            seen[x.index] = true;
        }
        assert!(seen.iter().all(|s| *s));
    }
}
