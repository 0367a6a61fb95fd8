//! Evaluation over many episodes, in parallel and deterministic per seed: the paper's metrics.

use hrl_core::{EpisodeRecord, EvalSettings, HybridAction, Policy, policy_rng};
use serde::{Deserialize, Serialize};

use super::schemes::SchemeEnv;
use crate::EnvError;

/// What one episode ended like.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Steps taken.
    pub steps: usize,
    /// Whether every prey was caught.
    pub full_capture: bool,
    /// Predator–predator and predator–obstacle collision events.
    pub collisions: usize,
    /// Of those, predator–predator events (one per colliding pair and step).
    #[serde(default)]
    pub agent_collisions: usize,
    /// Of those, predator–obstacle events (one per predator, obstacle and step).
    #[serde(default)]
    pub obstacle_collisions: usize,
    /// The episode's return (per predator; the reward is shared).
    pub reward: f64,
    /// `1 + reward / (|step reward| · T)`.
    pub normalized_reward: f64,
    /// Controller fallbacks during the episode.
    pub controller_fallbacks: u64,
}

/// The paper's metrics over many episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalMetrics {
    /// Number of episodes.
    pub episodes: usize,
    /// Fraction of episodes in which every prey was caught.
    pub full_capture_rate: f64,
    /// Mean episode length over the fully captured episodes (`null` when there are none).
    pub avg_capture_time: Option<f64>,
    /// Episodes with at least one collision, per 1,000 episodes.
    pub collision_episodes_per_1000: f64,
    /// Collision events per 1,000 episodes.
    pub collision_events_per_1000: f64,
    /// Of those, predator–predator events per 1,000 episodes.
    #[serde(default)]
    pub agent_collision_events_per_1000: f64,
    /// Of those, predator–obstacle events per 1,000 episodes.
    #[serde(default)]
    pub obstacle_collision_events_per_1000: f64,
    /// Mean episode return.
    pub mean_reward: f64,
    /// Mean normalised episode return.
    pub mean_normalized_reward: f64,
}

impl EvalMetrics {
    /// Aggregates episode summaries.
    pub fn from_episodes(episodes: &[EpisodeSummary]) -> Self {
        let n = episodes.len().max(1) as f64;
        let captured: Vec<&EpisodeSummary> = episodes.iter().filter(|e| e.full_capture).collect();
        Self {
            episodes: episodes.len(),
            full_capture_rate: captured.len() as f64 / n,
            avg_capture_time: (!captured.is_empty()).then(|| {
                captured.iter().map(|e| e.steps as f64).sum::<f64>() / captured.len() as f64
            }),
            collision_episodes_per_1000: 1000.0
                * episodes.iter().filter(|e| e.collisions > 0).count() as f64
                / n,
            collision_events_per_1000: 1000.0
                * episodes.iter().map(|e| e.collisions).sum::<usize>() as f64
                / n,
            agent_collision_events_per_1000: 1000.0
                * episodes.iter().map(|e| e.agent_collisions).sum::<usize>() as f64
                / n,
            obstacle_collision_events_per_1000: 1000.0
                * episodes
                    .iter()
                    .map(|e| e.obstacle_collisions)
                    .sum::<usize>() as f64
                / n,
            mean_reward: episodes.iter().map(|e| e.reward).sum::<f64>() / n,
            mean_normalized_reward: episodes.iter().map(|e| e.normalized_reward).sum::<f64>() / n,
        }
    }

    /// The metrics as a Markdown table.
    pub fn to_markdown(&self) -> String {
        let capture_time = self
            .avg_capture_time
            .map_or_else(|| "–".to_string(), |t| format!("{t:.2}"));
        format!(
            "| metric | value |\n| --- | --- |\n| episodes | {} |\n| full capture rate [%] | {:.2} |\n| avg. capture time [steps] | {} |\n| episodes with a collision per 1,000 | {:.1} |\n| collision events per 1,000 episodes | {:.1} |\n| of which predator–predator / predator–obstacle | {:.1} / {:.1} |\n| mean reward | {:.3} |\n| mean normalised reward | {:.3} |\n",
            self.episodes,
            100.0 * self.full_capture_rate,
            capture_time,
            self.collision_episodes_per_1000,
            self.collision_events_per_1000,
            self.agent_collision_events_per_1000,
            self.obstacle_collision_events_per_1000,
            self.mean_reward,
            self.mean_normalized_reward
        )
    }
}

impl EpisodeSummary {
    /// The predator–prey summary of the episode `record` of `env` (in its final state).
    pub fn from_record(env: &SchemeEnv, record: &EpisodeRecord) -> Self {
        let config = env.env().config();
        // The shared reward, as predator 0 received it.
        let reward = record.returns.first().copied().unwrap_or(0.0);
        let scale = config.step_reward.abs() * config.max_steps as f64;
        Self {
            // Environment steps (more than the policy's decisions under an action repeat).
            steps: env.env().steps(),
            full_capture: env.env().caught().iter().all(|c| *c),
            collisions: record.agent_collisions + record.obstacle_collisions,
            agent_collisions: record.agent_collisions,
            obstacle_collisions: record.obstacle_collisions,
            reward,
            normalized_reward: if scale > 0.0 {
                1.0 + reward / scale
            } else {
                1.0
            },
            controller_fallbacks: record.controller_fallbacks as u64,
        }
    }
}

/// Runs one episode of `env` with `policy` from `seed` (hrl-core's episode loop: the policy's
/// random numbers from [`policy_rng`] of the seed), calling `on_step` after every step with
/// the actions taken.
///
/// # Errors
/// An action the environment rejects.
pub fn run_episode<P: Policy>(
    env: &mut SchemeEnv,
    policy: &mut P,
    seed: u64,
    mut on_step: impl FnMut(&SchemeEnv, &[HybridAction]),
) -> Result<EpisodeSummary, EnvError> {
    let record = hrl_core::run_episode(env, policy, seed, &mut policy_rng(seed), |env, a, _| {
        on_step(env, a);
    })?;
    Ok(EpisodeSummary::from_record(env, &record))
}

/// Evaluates `episodes` episodes in parallel (all cores; [`hrl_core::evaluate`]), episode `e`
/// from seed `seed + e`; `make_env` and `make_policy` build one environment and policy per
/// worker. The result does not depend on the number of threads.
///
/// # Errors
/// The first episode that failed (an action the environment rejects).
pub fn evaluate<P: Policy>(
    make_env: impl Fn() -> Result<SchemeEnv, EnvError> + Sync,
    make_policy: impl Fn() -> P + Sync,
    episodes: usize,
    seed: u64,
) -> Result<(EvalMetrics, Vec<EpisodeSummary>), EnvError> {
    let summaries = hrl_core::evaluate(
        make_env,
        make_policy,
        &EvalSettings::new(episodes, seed),
        |env, record| EpisodeSummary::from_record(env, &record),
    )?;
    Ok((EvalMetrics::from_episodes(&summaries), summaries))
}
