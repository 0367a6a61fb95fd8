//! Episodes and evaluations of any [`MultiAgentEnv`] under any [`Policy`]: the loop every
//! domain needs (observe, choose with the available indices, step, count), and the counts
//! every domain reports (returns, success, collisions by kind, controller fallbacks, captures),
//! taken from the step outcomes' [`Event`]s.
//!
//! A domain adds what only it knows from the environment's final state (predator–prey: which
//! prey were caught; coverage: the waypoints visited) in the callback of [`evaluate`]:
//!
//! ```
//! use hrl_core::testing::Waypoints;
//! use hrl_core::{AccelerationBox, EvalSettings, Hierarchical, PassThrough, RandomPolicy, evaluate};
//!
//! let make_env = || {
//!     Ok(Hierarchical::new(Waypoints::new(2), AccelerationBox, |_| {
//!         PassThrough::default()
//!     }))
//! };
//! let settings = EvalSettings::new(8, 1_000);
//! let records = evaluate(make_env, || RandomPolicy, &settings, |_env, record| record)?;
//! assert_eq!(records.len(), 8);
//! let summary = hrl_core::EvalSummary::of(&records);
//! assert!(summary.mean_return.is_finite() && summary.episodes == 8);
//! # Ok::<(), hrl_core::CoreError>(())
//! ```

use std::collections::BTreeMap;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::{CollisionWith, CoreError, Event, HybridAction, MultiAgentEnv, Policy, StepOutcome};

/// What one episode measured, counted from its step outcomes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// The episode's seed (passed to [`Episodic::reset`](crate::Episodic::reset)).
    pub seed: u64,
    /// Steps of the [`MultiAgentEnv`] (the policy's decisions).
    pub decisions: usize,
    /// Each agent's return.
    pub returns: Vec<f64>,
    /// The agents' mean return normalised by [`Episodic::return_bounds`](crate::Episodic::return_bounds),
    /// `(mean − worst) / (best − worst)`, when the environment has such bounds.
    pub normalized_return: Option<f64>,
    /// [`Episodic::task_completed`](crate::Episodic::task_completed) at the end of the episode.
    pub task_completed: Option<bool>,
    /// Collision events with another agent (each agent of a colliding pair reports one).
    pub agent_collisions: usize,
    /// Collision events with an obstacle.
    pub obstacle_collisions: usize,
    /// Collision events with the world's boundary.
    pub boundary_collisions: usize,
    /// Low-level controllers that fell back to their safe input ([`Event::ControllerFallback`]).
    pub controller_fallbacks: usize,
    /// [`Event::Capture`] events.
    pub captures: usize,
    /// [`Event::Domain`] events, counted per code.
    #[serde(default)]
    pub domain_events: BTreeMap<u32, usize>,
}

impl EpisodeRecord {
    /// The agents' mean return (0 without agents).
    pub fn mean_return(&self) -> f64 {
        self.returns.iter().sum::<f64>() / self.returns.len().max(1) as f64
    }

    /// Adds one step's rewards and events.
    fn count(&mut self, outcome: &StepOutcome) {
        self.decisions += 1;
        for (total, r) in self.returns.iter_mut().zip(&outcome.rewards) {
            *total += r;
        }
        for event in &outcome.events {
            match event {
                Event::Collision { with, .. } => match with {
                    CollisionWith::Agent(_) => self.agent_collisions += 1,
                    CollisionWith::Obstacle(_) => self.obstacle_collisions += 1,
                    CollisionWith::Boundary => self.boundary_collisions += 1,
                },
                Event::ControllerFallback { .. } => self.controller_fallbacks += 1,
                Event::Capture { .. } => self.captures += 1,
                Event::Domain { code, .. } => *self.domain_events.entry(*code).or_default() += 1,
            }
        }
    }
}

/// How many episodes [`evaluate`] runs and from which seeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EvalSettings {
    /// Number of episodes.
    pub episodes: usize,
    /// Episode `e` runs from seed `first_seed + e`.
    pub first_seed: u64,
}

impl EvalSettings {
    /// `episodes` episodes from seeds `first_seed, first_seed + 1, …`.
    pub fn new(episodes: usize, first_seed: u64) -> Self {
        Self {
            episodes,
            first_seed,
        }
    }
}

/// The generator of the policy's random numbers in the episode of `seed` (a stream of its
/// own, not the environment's): what [`evaluate`] and [`run_episode`]'s callers use, so that
/// an episode is the same whoever runs it.
pub fn policy_rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// Runs one episode of `env` with `policy` from `seed`, the policy drawing from `rng`: every
/// step observes each agent, asks the policy for all actions at once with the indices
/// available to each ([`Policy::act_batch_masked`]), steps, and calls
/// `on_step(env, actions, outcome)`, until the episode is over.
///
/// # Errors
/// An action the environment rejects.
pub fn run_episode<E, P>(
    env: &mut E,
    policy: &mut P,
    seed: u64,
    rng: &mut dyn RngCore,
    mut on_step: impl FnMut(&E, &[HybridAction], &StepOutcome),
) -> Result<EpisodeRecord, CoreError>
where
    E: MultiAgentEnv + ?Sized,
    P: Policy + ?Sized,
{
    env.reset(seed);
    let spec = env.action_spec();
    let (n, len) = (env.n_agents(), env.observation_len());
    let choices = spec.n_choices.unwrap_or(0);
    let mut obs = vec![0.0_f32; n * len];
    let mut available = vec![true; n * choices];
    let mut actions = vec![HybridAction::default(); n];
    let mut record = EpisodeRecord {
        seed,
        returns: vec![0.0; n],
        ..EpisodeRecord::default()
    };
    loop {
        for (i, chunk) in obs.chunks_exact_mut(len.max(1)).enumerate().take(n) {
            env.observe(i, chunk);
        }
        if choices > 0 {
            for (i, flags) in available.chunks_exact_mut(choices).enumerate() {
                env.available_indices(i, flags);
            }
        }
        policy.act_batch_masked(&obs, &available, &spec, rng, &mut actions);
        let outcome = env.step(&actions)?;
        record.count(&outcome);
        on_step(env, &actions, &outcome);
        if outcome.done() {
            break;
        }
    }
    record.task_completed = env.task_completed();
    record.normalized_return = env
        .return_bounds()
        .filter(|(worst, best)| best > worst)
        .map(|(worst, best)| (record.mean_return() - worst) / (best - worst));
    Ok(record)
}

/// Evaluates `settings.episodes` episodes in parallel (rayon, all cores), episode `e` from
/// seed `settings.first_seed + e` with the policy drawing from [`policy_rng`] of that seed;
/// `make_env` and `make_policy` build one environment and one policy per worker, and
/// `summarise(env, record)` turns each finished episode (the environment still in its final
/// state) into what the caller keeps. The results are in episode order and do not depend on
/// the number of threads.
///
/// `make_env`'s error type is the caller's (a domain's own error, into which a [`CoreError`]
/// of a failed step converts).
///
/// # Errors
/// The first environment that could not be built, or the first episode that failed.
pub fn evaluate<E, P, S, Error>(
    make_env: impl Fn() -> Result<E, Error> + Sync,
    make_policy: impl Fn() -> P + Sync,
    settings: &EvalSettings,
    summarise: impl Fn(&E, EpisodeRecord) -> S + Sync,
) -> Result<Vec<S>, Error>
where
    E: MultiAgentEnv,
    P: Policy,
    S: Send,
    Error: From<CoreError> + Clone + Send,
{
    (0..settings.episodes)
        .into_par_iter()
        .map_init(
            || (make_env(), make_policy()),
            |(env, policy), e| {
                let env = env.as_mut().map_err(|err| err.clone())?;
                let seed = settings.first_seed.wrapping_add(e as u64);
                let record = run_episode(env, policy, seed, &mut policy_rng(seed), |_, _, _| {})?;
                Ok(summarise(env, record))
            },
        )
        .collect()
}

/// Means and rates over episodes, for any domain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Number of episodes.
    pub episodes: usize,
    /// Fraction of the episodes whose task was completed (`None` when the environment has no
    /// notion of success).
    pub success_rate: Option<f64>,
    /// Mean decisions per episode.
    pub mean_decisions: f64,
    /// Mean decisions of the completed episodes (`None` when none was).
    pub mean_decisions_to_success: Option<f64>,
    /// Mean of the agents' mean return.
    pub mean_return: f64,
    /// Mean normalised return (`None` without return bounds).
    pub mean_normalized_return: Option<f64>,
    /// Episodes with at least one agent or obstacle collision, per 1,000 episodes.
    pub collision_episodes_per_1000: f64,
    /// Agent–agent collision events per episode.
    pub agent_collisions_per_episode: f64,
    /// Agent–obstacle collision events per episode.
    pub obstacle_collisions_per_episode: f64,
    /// Boundary collision events per episode.
    pub boundary_collisions_per_episode: f64,
    /// Controller fallbacks, in all.
    pub controller_fallbacks: usize,
}

impl EvalSummary {
    /// Aggregates `records`.
    pub fn of(records: &[EpisodeRecord]) -> Self {
        let n = records.len().max(1) as f64;
        let per_episode = |count: fn(&EpisodeRecord) -> usize| {
            records.iter().map(|r| count(r) as f64).sum::<f64>() / n
        };
        let completed: Vec<&EpisodeRecord> = records
            .iter()
            .filter(|r| r.task_completed == Some(true))
            .collect();
        let has_success = records.iter().any(|r| r.task_completed.is_some());
        let normalized: Vec<f64> = records.iter().filter_map(|r| r.normalized_return).collect();
        Self {
            episodes: records.len(),
            success_rate: has_success.then(|| completed.len() as f64 / n),
            mean_decisions: per_episode(|r| r.decisions),
            mean_decisions_to_success: (!completed.is_empty()).then(|| {
                completed.iter().map(|r| r.decisions as f64).sum::<f64>() / completed.len() as f64
            }),
            mean_return: records.iter().map(EpisodeRecord::mean_return).sum::<f64>() / n,
            mean_normalized_return: (!normalized.is_empty())
                .then(|| normalized.iter().sum::<f64>() / normalized.len() as f64),
            collision_episodes_per_1000: 1000.0
                * records
                    .iter()
                    .filter(|r| r.agent_collisions + r.obstacle_collisions > 0)
                    .count() as f64
                / n,
            agent_collisions_per_episode: per_episode(|r| r.agent_collisions),
            obstacle_collisions_per_episode: per_episode(|r| r.obstacle_collisions),
            boundary_collisions_per_episode: per_episode(|r| r.boundary_collisions),
            controller_fallbacks: records.iter().map(|r| r.controller_fallbacks).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Waypoints;
    use crate::{AccelerationBox, Hierarchical, PassThrough, RandomPolicy};

    type Env = Hierarchical<Waypoints, AccelerationBox, PassThrough>;

    fn make_env() -> Result<Env, CoreError> {
        Ok(Hierarchical::new(
            Waypoints::new(2),
            AccelerationBox,
            |_| PassThrough::default(),
        ))
    }

    #[test]
    fn an_episode_counts_its_steps_returns_and_events() {
        let mut env = make_env().unwrap();
        let (mut steps, mut rewards, mut events) = (0, [0.0; 2], Vec::new());
        let record = run_episode(
            &mut env,
            &mut RandomPolicy,
            5,
            &mut policy_rng(5),
            |_, actions, outcome| {
                assert_eq!(actions.len(), 2);
                steps += 1;
                rewards[0] += outcome.rewards[0];
                rewards[1] += outcome.rewards[1];
                events.extend(outcome.events.iter().cloned());
            },
        )
        .unwrap();
        assert_eq!(record.decisions, steps);
        assert_eq!(record.returns, rewards.to_vec());
        assert_eq!(record.seed, 5);
        let boundary = events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    Event::Collision {
                        with: CollisionWith::Boundary,
                        ..
                    }
                )
            })
            .count();
        assert_eq!(record.boundary_collisions, boundary);
        // The same seed, the same episode.
        let again = run_episode(
            &mut env,
            &mut RandomPolicy,
            5,
            &mut policy_rng(5),
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(again, record);
    }

    #[test]
    fn events_are_counted_by_kind() {
        let mut record = EpisodeRecord {
            returns: vec![0.0, 0.0],
            ..EpisodeRecord::default()
        };
        let collision = |with| Event::Collision { agent_idx: 0, with };
        record.count(&StepOutcome {
            rewards: vec![1.0, -2.0],
            events: vec![
                collision(CollisionWith::Agent(1)),
                collision(CollisionWith::Obstacle(3)),
                collision(CollisionWith::Obstacle(0)),
                collision(CollisionWith::Boundary),
                Event::ControllerFallback { agent_idx: 1 },
                Event::Capture {
                    agent_idx: 0,
                    target_idx: 2,
                },
                Event::Domain {
                    agent_idx: None,
                    code: 7,
                },
                Event::Domain {
                    agent_idx: Some(1),
                    code: 7,
                },
                Event::Domain {
                    agent_idx: Some(0),
                    code: 2,
                },
            ],
            ..StepOutcome::default()
        });
        assert_eq!(
            (
                record.agent_collisions,
                record.obstacle_collisions,
                record.boundary_collisions,
                record.controller_fallbacks,
                record.captures,
                record.decisions
            ),
            (1, 2, 1, 1, 1, 1)
        );
        assert_eq!(record.returns, vec![1.0, -2.0]);
        assert_eq!(record.mean_return(), -0.5);
        assert_eq!(
            record.domain_events,
            BTreeMap::from([(2, 1), (7, 2)]),
            "domain events counted per code"
        );
        let summary = EvalSummary::of(&[record.clone(), EpisodeRecord::default()]);
        assert_eq!(summary.collision_episodes_per_1000, 500.0);
        assert_eq!(summary.obstacle_collisions_per_episode, 1.0);
        assert_eq!(summary.success_rate, None);
    }

    #[test]
    fn evaluation_is_in_episode_order_and_independent_of_threads() {
        let settings = EvalSettings::new(12, 40);
        let run = || evaluate(make_env, || RandomPolicy, &settings, |_, r| r).unwrap();
        let all = run();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(run);
        assert_eq!(all, one);
        let seeds: Vec<u64> = all.iter().map(|r| r.seed).collect();
        assert_eq!(seeds, (40..52).collect::<Vec<_>>());
        // Each record is the episode run alone from its seed.
        let mut env = make_env().unwrap();
        let alone = run_episode(
            &mut env,
            &mut RandomPolicy,
            47,
            &mut policy_rng(47),
            |_, _, _| {},
        )
        .unwrap();
        assert_eq!(all[7], alone);
    }

    #[test]
    fn an_environment_that_cannot_be_built_is_the_error() {
        let settings = EvalSettings::new(3, 0);
        let err = evaluate(
            || -> Result<Env, CoreError> {
                Err(CoreError::InvalidParameter {
                    name: "test",
                    value: -1.0,
                    expected: "a number ≥ 0",
                })
            },
            || RandomPolicy,
            &settings,
            |_, r| r,
        )
        .unwrap_err();
        assert!(err.to_string().contains("test"), "{err}");
    }
}
