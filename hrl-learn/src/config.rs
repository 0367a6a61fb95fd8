//! MAPPO settings: every hyper-parameter is a field with a documented default, two presets
//! (`paper`, `fast`, `marllib`), and validation before anything runs.

use serde::{Deserialize, Serialize};

use crate::LearnError;

/// The most environment copies a config may step ([`MappoConfig::n_envs`]): each holds an
/// environment and its controllers, so a number read from a file is bounded before they are
/// built.
pub const MAX_N_ENVS: usize = 4_096;
/// The largest batch ([`MappoConfig::steps_per_update`]): the rollout buffer holds every step's
/// observations, state, actions and returns (the paper: 80,000).
pub const MAX_STEPS_PER_UPDATE: usize = 4_000_000;
/// The most passes over one batch ([`MappoConfig::epochs`]).
pub const MAX_EPOCHS: usize = 1_000;

/// Where tensors live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceChoice {
    /// CUDA when libtorch sees a GPU, the CPU otherwise.
    #[default]
    Auto,
    /// The CPU (always works).
    Cpu,
    /// The first CUDA device (an error when there is none).
    Cuda,
}

impl DeviceChoice {
    /// The libtorch device.
    ///
    /// # Errors
    /// [`DeviceChoice::Cuda`] on a machine where libtorch sees no GPU.
    pub fn device(self) -> Result<tch::Device, LearnError> {
        match self {
            DeviceChoice::Cpu => Ok(tch::Device::Cpu),
            DeviceChoice::Auto => Ok(tch::Device::cuda_if_available()),
            DeviceChoice::Cuda if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
            DeviceChoice::Cuda => Err(LearnError::InvalidConfig(
                "device = cuda, but libtorch sees no CUDA device (is the CUDA build of libtorch \
                 installed, and was the binary linked with HRL_TORCH_CUDA=1?); use cpu or auto"
                    .into(),
            )),
        }
    }
}

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `max(0, x)` (the official MAPPO's default).
    #[default]
    Relu,
    /// `tanh(x)`.
    Tanh,
}

/// The distribution of the continuous action parameters (the ROI point, or the accelerations
/// of the end-to-end and shielding schemes), each in `[0, 1]` when it reaches the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamDist {
    /// Beta(1 + softplus, 1 + softplus) on `[0, 1]`: unimodal, never exactly at a bound.
    #[default]
    Beta,
    /// RLlib's `DiagGaussian` with `normalize_actions`: an unbounded Gaussian `z` (mean and
    /// log-std both network outputs) in a normalised space, sent to the environment as
    /// `clamp((z + 1) / 2, 0, 1)`; the log-density is the raw sample's. A bound is reached with
    /// a clear probability (and made certain by moving the mean past it).
    ClippedGaussian,
    /// The same Gaussian squashed by `(tanh z + 1) / 2`; the ratio uses the raw sample's
    /// density (the squash's Jacobian cancels in it), the entropy bonus the raw Gaussian's.
    TanhGaussian,
}

/// Initialisation of the networks' weights (biases are zero).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WeightInit {
    /// Orthogonal, gain √2 (ReLU) or 5/3 (tanh) on hidden layers (the official MAPPO's).
    #[default]
    Orthogonal,
    /// RLlib's `normc_initializer`: Gaussian rows scaled to norm 1 on hidden layers and 0.01 on
    /// the output layers (MARLlib's encoders and heads).
    Normc,
}

/// `Option<f64>` fields written as a number or the word `"none"`, so that `None` survives TOML
/// (which has no null) and an experiment file can turn a preset's value off; JSON's `null`
/// (checkpoints written before) reads as `None` too.
mod number_or_none {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(value: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match value {
            Some(v) => s.serialize_f64(*v),
            None => s.serialize_str("none"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Value {
            Number(f64),
            Word(String),
        }
        match Option::<Value>::deserialize(d)? {
            None => Ok(None),
            Some(Value::Number(v)) => Ok(Some(v)),
            Some(Value::Word(w)) if w == "none" => Ok(None),
            Some(Value::Word(w)) => Err(D::Error::custom(format!(
                "`{w}`, expected a number or \"none\""
            ))),
        }
    }
}

/// A named set of defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// The paper's settings: lr 5e-4, γ 0.99, 80,000 env steps per update, MLPs
    /// 512-512-256-256, 20 M env steps.
    Paper,
    /// Small nets and batches that learn visibly in minutes on two cores.
    Fast,
    /// The paper's settings with MARLlib's MAPPO defaults (the learner the paper ran):
    /// clipped Gaussian parameters, the teammates' actions in the critic's input, an adaptive
    /// KL penalty (0.2 toward 0.01), clip 0.3,
    /// λ = 1, one full-batch step per epoch, plain returns with the value clipped at 10, no
    /// gradient clipping, tanh and normc initialisation (docs/learning.md).
    Marllib,
    /// hrl's own default, from issue 20's ablations (docs/results.md, "Action heads"): the
    /// fast preset's learner (small nets and batches, which learn more per environment step
    /// than the paper's sizes) with unavailable reference indices masked out
    /// ([`MappoConfig::mask_indices`]) and the paper's budget of 20 M steps. The
    /// predator–prey experiment also holds each ROI-guided decision for 4 environment steps
    /// with this preset, counting the learner's steps in decisions
    /// ([`MappoConfig::with_held_decisions`]).
    Hrl,
}

impl std::str::FromStr for Preset {
    type Err = LearnError;
    fn from_str(s: &str) -> Result<Self, LearnError> {
        match s {
            "paper" => Ok(Preset::Paper),
            "fast" => Ok(Preset::Fast),
            "marllib" => Ok(Preset::Marllib),
            "hrl" => Ok(Preset::Hrl),
            other => Err(LearnError::InvalidConfig(format!(
                "unknown preset `{other}`, expected `hrl`, `paper`, `fast` or `marllib`"
            ))),
        }
    }
}

/// Every MAPPO hyper-parameter. [`Default`] is the [`Preset::Fast`] preset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappoConfig {
    /// Seed of everything: network initialisation, episodes, action sampling, minibatches.
    pub seed: u64,
    /// Environment copies stepped in parallel (rayon, all cores). The result depends on this
    /// number, not on the number of threads.
    pub n_envs: usize,
    /// Environment steps per update, over all copies (each copy runs
    /// `steps_per_update / n_envs` steps; must divide evenly). Paper: 80,000.
    pub steps_per_update: usize,
    /// Environment steps to train for. Paper: 20,000,000.
    pub total_steps: u64,
    /// Actor learning rate (Adam). Paper: 5e-4.
    pub actor_lr: f64,
    /// Critic learning rate (Adam). Paper: 5e-4.
    pub critic_lr: f64,
    /// Adam's ε (official MAPPO: 1e-5).
    pub adam_eps: f64,
    /// Discount γ. Paper: 0.99.
    pub gamma: f64,
    /// GAE λ (official MAPPO: 0.95).
    pub gae_lambda: f64,
    /// PPO clip range ε of the surrogate ratio (official MAPPO: 0.2).
    pub clip_range: f64,
    /// Clip range of the value update (on normalised values), `None` for no value clipping
    /// (written `"none"` in TOML and JSON).
    #[serde(with = "number_or_none")]
    pub value_clip_range: Option<f64>,
    /// Huber loss δ for the value loss (official MAPPO: 10), `None` for the squared error
    /// (written `"none"` in TOML and JSON).
    #[serde(with = "number_or_none")]
    pub huber_delta: Option<f64>,
    /// Weight of the value loss.
    pub value_loss_coef: f64,
    /// Weight of the entropy bonus (official MAPPO: 0.01).
    pub entropy_coef: f64,
    /// Global gradient-norm clip for each network (official MAPPO: 10); 0 for no clipping
    /// (RLlib's default).
    pub max_grad_norm: f64,
    /// Initial weight of the KL penalty `β · KL(rollout policy ‖ policy)` in the actor's loss,
    /// adapted once per update toward [`kl_target`](Self::kl_target) (RLlib: ×1.5 when the
    /// update's KL exceeds twice the target, ×0.5 below half of it); 0 for no penalty.
    pub kl_coef: f64,
    /// The KL the penalty's weight is adapted toward (RLlib: 0.01).
    pub kl_target: f64,
    /// The clipped surrogate taken per head (index and parameters, each with its own ratio,
    /// summed) instead of on the joint ratio.
    pub per_head_clip: bool,
    /// Distribution of the continuous action parameters.
    pub param_dist: ParamDist,
    /// Steps for which a rollout holds the uniform draw that samples each agent's reference
    /// index (inverse distribution function; drawn anew at each episode start and every this
    /// many steps): while the logits stay alike, the sampled index then stays too, so
    /// exploration commits to a reference for a while instead of switching every step. The
    /// marginal of every step is still the policy's, and the ratio uses it. 1 (the default):
    /// an independent draw each step.
    pub index_draw_hold: usize,
    /// Mask the reference indices the environment reports unavailable
    /// ([`MultiAgentEnv::available_indices`](hrl_core::MultiAgentEnv::available_indices);
    /// predator–prey: caught prey) out of the index distribution: in rollouts, in the update
    /// and in the trained policy (as the official MAPPO's `available_actions`).
    pub mask_indices: bool,
    /// The centralised critic also sees the teammates' actions of the step (each one's index
    /// one-hot and parameters; MARLlib's `opp_action_in_cc`); a time-limit bootstrap uses
    /// their most likely actions in the final state.
    pub critic_teammate_actions: bool,
    /// Weight initialisation of both networks.
    pub weight_init: WeightInit,
    /// Passes over each batch.
    pub epochs: usize,
    /// Minibatches per pass.
    pub minibatches: usize,
    /// Normalise value targets with running statistics (as the official MAPPO's ValueNorm).
    pub value_norm: bool,
    /// β of the value normaliser's exponential moving averages (official MAPPO: 0.99999).
    pub value_norm_beta: f64,
    /// Normalise advantages per batch.
    pub normalize_advantages: bool,
    /// Actor hidden layers. Paper: 512-512-256-256.
    pub actor_hidden: Vec<usize>,
    /// Critic hidden layers. Paper: 512-512-256-256.
    pub critic_hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Write a checkpoint every this many updates (and always at the end); 0 for only at the end.
    pub checkpoint_every: u64,
    /// Where tensors live.
    pub device: DeviceChoice,
    /// libtorch intra-op threads while collecting rollouts; 0 keeps libtorch's default (one
    /// per core). The environment copies are stepped by rayon on every core, and libtorch's
    /// OpenMP workers spin-wait after each forward pass, so with more than one thread here
    /// the two fight over the cores (measured on 2 cores: several times slower).
    pub rollout_torch_threads: usize,
    /// libtorch intra-op threads during the PPO update; 0 keeps libtorch's default.
    pub learn_torch_threads: usize,
}

impl Default for MappoConfig {
    fn default() -> Self {
        Self::preset(Preset::Fast)
    }
}

impl MappoConfig {
    /// The settings of `preset`.
    pub fn preset(preset: Preset) -> Self {
        let fast = Self {
            seed: 0,
            n_envs: 8,
            steps_per_update: 4_000,
            total_steps: 300_000,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            value_clip_range: Some(0.2),
            huber_delta: Some(10.0),
            value_loss_coef: 1.0,
            entropy_coef: 0.01,
            max_grad_norm: 10.0,
            kl_coef: 0.0,
            kl_target: 0.01,
            per_head_clip: false,
            param_dist: ParamDist::Beta,
            index_draw_hold: 1,
            mask_indices: false,
            critic_teammate_actions: false,
            weight_init: WeightInit::Orthogonal,
            epochs: 5,
            minibatches: 4,
            value_norm: true,
            value_norm_beta: 0.99999,
            normalize_advantages: true,
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            activation: Activation::Relu,
            checkpoint_every: 10,
            device: DeviceChoice::Auto,
            rollout_torch_threads: 1,
            learn_torch_threads: 0,
        };
        let paper = Self {
            n_envs: 16,
            steps_per_update: 80_000,
            total_steps: 20_000_000,
            actor_lr: 5e-4,
            critic_lr: 5e-4,
            actor_hidden: vec![512, 512, 256, 256],
            critic_hidden: vec![512, 512, 256, 256],
            checkpoint_every: 5,
            ..fast
        };
        match preset {
            Preset::Fast => fast,
            Preset::Marllib => paper.with_marllib_algorithm(),
            Preset::Paper => paper,
            Preset::Hrl => Self {
                mask_indices: true,
                total_steps: 20_000_000,
                ..fast
            },
        }
    }

    /// These settings for an environment whose every step is a decision held for `k`
    /// underlying steps (an action repeat, as `hrl_core::Hierarchical::with_action_repeat`):
    /// the same discount and GAE weighting per underlying step (γ and λ to the `k`-th power)
    /// and the same underlying steps per update and in all (`steps_per_update` and
    /// `total_steps` divided by `k`, rounded up). `k` of 0 or 1 changes nothing.
    #[must_use]
    pub fn with_held_decisions(self, k: usize) -> Self {
        if k <= 1 {
            return self;
        }
        let power = i32::try_from(k).unwrap_or(i32::MAX);
        Self {
            gamma: self.gamma.powi(power),
            gae_lambda: self.gae_lambda.powi(power),
            steps_per_update: self.steps_per_update.div_ceil(k),
            total_steps: self.total_steps.div_ceil(k as u64),
            ..self
        }
    }

    /// These settings with MARLlib's MAPPO algorithm in place of ours (network sizes, batch,
    /// learning rates and budget kept): clipped Gaussian parameters, the teammates' actions in
    /// the critic's input, KL penalty 0.2 toward 0.01, clip 0.3, λ = 1, one full-batch Adam step per epoch (5 epochs), returns without
    /// normalisation with the value clipped at 10 and a squared error, no gradient clipping,
    /// tanh activations, normc initialisation.
    pub fn with_marllib_algorithm(self) -> Self {
        Self {
            param_dist: ParamDist::ClippedGaussian,
            critic_teammate_actions: true,
            kl_coef: 0.2,
            kl_target: 0.01,
            clip_range: 0.3,
            gae_lambda: 1.0,
            epochs: 5,
            minibatches: 1,
            value_norm: false,
            value_clip_range: Some(10.0),
            huber_delta: None,
            value_loss_coef: 1.0,
            max_grad_norm: 0.0,
            activation: Activation::Tanh,
            weight_init: WeightInit::Normc,
            ..self
        }
    }

    /// Environment steps each copy runs per update.
    pub fn rollout_len(&self) -> usize {
        self.steps_per_update / self.n_envs.max(1)
    }

    /// Checks every field.
    ///
    /// # Errors
    /// The first field that cannot run, with what was expected.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |msg: String| Err(LearnError::InvalidConfig(msg));
        let positive = [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("adam_eps", self.adam_eps),
            ("clip_range", self.clip_range),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} = {v}, expected a finite number > 0"));
            }
        }
        for (name, v) in [
            ("value_clip_range", self.value_clip_range),
            ("huber_delta", self.huber_delta),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return bad(format!(
                    "{name} = {v}, expected a finite number > 0 (or none)"
                ));
            }
        }
        for (name, v) in [
            ("value_loss_coef", self.value_loss_coef),
            ("entropy_coef", self.entropy_coef),
            ("max_grad_norm", self.max_grad_norm),
            ("kl_coef", self.kl_coef),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} = {v}, expected a finite number ≥ 0"));
            }
        }
        for (name, v) in [
            ("gamma", self.gamma),
            ("gae_lambda", self.gae_lambda),
            ("value_norm_beta", self.value_norm_beta),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return bad(format!("{name} = {v}, expected a number in [0, 1]"));
            }
        }
        if self.kl_coef > 0.0 && !(self.kl_target.is_finite() && self.kl_target > 0.0) {
            return bad(format!(
                "kl_target = {}, expected a finite number > 0 with kl_coef > 0",
                self.kl_target
            ));
        }
        if self.value_norm_beta >= 1.0 {
            return bad(format!(
                "value_norm_beta = {}, expected a number in [0, 1)",
                self.value_norm_beta
            ));
        }
        for (name, v) in [
            ("n_envs", self.n_envs),
            ("steps_per_update", self.steps_per_update),
            ("epochs", self.epochs),
            ("minibatches", self.minibatches),
            ("index_draw_hold", self.index_draw_hold),
        ] {
            if v == 0 {
                return bad(format!("{name} = 0, expected at least 1"));
            }
        }
        for (name, v, max) in [
            ("n_envs", self.n_envs, MAX_N_ENVS),
            (
                "steps_per_update",
                self.steps_per_update,
                MAX_STEPS_PER_UPDATE,
            ),
            ("epochs", self.epochs, MAX_EPOCHS),
        ] {
            if v > max {
                return bad(format!(
                    "{name} = {v}, expected at most {max} (a bound on the memory and time one update takes)"
                ));
            }
        }
        if self.steps_per_update % self.n_envs != 0 {
            return bad(format!(
                "steps_per_update = {} is not a multiple of n_envs = {}, expected it to divide evenly",
                self.steps_per_update, self.n_envs
            ));
        }
        if self.minibatches > self.steps_per_update {
            return bad(format!(
                "minibatches = {} exceeds steps_per_update = {}",
                self.minibatches, self.steps_per_update
            ));
        }
        for (name, layers) in [
            ("actor_hidden", &self.actor_hidden),
            ("critic_hidden", &self.critic_hidden),
        ] {
            if layers.is_empty() || layers.iter().any(|w| *w == 0 || *w > 1 << 16) {
                return bad(format!(
                    "{name} = {layers:?}, expected at least one layer, each 1..=65536 wide"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_the_paper_preset_has_the_papers_values() {
        MappoConfig::preset(Preset::Fast).validate().unwrap();
        let paper = MappoConfig::preset(Preset::Paper);
        paper.validate().unwrap();
        assert_eq!(paper.actor_lr, 5e-4);
        assert_eq!(paper.gamma, 0.99);
        assert_eq!(paper.steps_per_update, 80_000);
        assert_eq!(paper.total_steps, 20_000_000);
        assert_eq!(paper.actor_hidden, vec![512, 512, 256, 256]);
        assert_eq!(paper.critic_hidden, vec![512, 512, 256, 256]);
    }

    #[test]
    fn the_hrl_preset_masks_indices_and_held_decisions_keep_the_discount_per_step() {
        let hrl = MappoConfig::preset(Preset::Hrl);
        hrl.validate().unwrap();
        assert!(hrl.mask_indices);
        assert_eq!(hrl.total_steps, 20_000_000);
        let fast = MappoConfig::preset(Preset::Fast);
        assert!(!fast.mask_indices);
        assert_eq!(
            MappoConfig {
                mask_indices: false,
                total_steps: fast.total_steps,
                ..hrl.clone()
            },
            fast
        );
        assert_eq!("hrl".parse::<Preset>().unwrap(), Preset::Hrl);
        // Held 4 steps: the values of examples/configs/hrl_candidate.toml (and of the action
        // repeat ablations), to the bit.
        let held = hrl.clone().with_held_decisions(4);
        held.validate().unwrap();
        assert_eq!(held.gamma, 0.96059601);
        assert_eq!(held.gae_lambda, 0.81450625);
        assert_eq!(held.steps_per_update, 1_000);
        assert_eq!(held.total_steps, 5_000_000);
        assert_eq!(held.rollout_len(), 125);
        // Per underlying step the discount is the same.
        assert!((held.gamma.powf(0.25) - hrl.gamma).abs() < 1e-12);
        // Budgets round up, so a run never trains fewer underlying steps than asked.
        let odd = MappoConfig {
            total_steps: 10,
            ..hrl.clone()
        }
        .with_held_decisions(3);
        assert_eq!(odd.total_steps, 4);
        assert_eq!(hrl.clone().with_held_decisions(1), hrl);
        assert_eq!(hrl.clone().with_held_decisions(0), hrl);
    }

    #[test]
    fn the_marllib_preset_is_the_paper_preset_with_marllibs_algorithm() {
        let marllib = MappoConfig::preset(Preset::Marllib);
        marllib.validate().unwrap();
        let paper = MappoConfig::preset(Preset::Paper);
        // The paper's sizes, batch, learning rates and budget.
        assert_eq!(marllib.actor_hidden, paper.actor_hidden);
        assert_eq!(marllib.steps_per_update, 80_000);
        assert_eq!(marllib.actor_lr, 5e-4);
        assert_eq!(marllib.total_steps, paper.total_steps);
        // MARLlib's (RLlib 1.8's) algorithm.
        assert_eq!(marllib.param_dist, ParamDist::ClippedGaussian);
        assert_eq!((marllib.kl_coef, marllib.kl_target), (0.2, 0.01));
        assert_eq!(marllib.clip_range, 0.3);
        assert_eq!(marllib.gae_lambda, 1.0);
        assert_eq!((marllib.epochs, marllib.minibatches), (5, 1));
        assert!(!marllib.value_norm);
        assert_eq!(marllib.value_clip_range, Some(10.0));
        assert_eq!(marllib.huber_delta, None);
        assert_eq!(marllib.max_grad_norm, 0.0);
        assert_eq!(marllib.activation, Activation::Tanh);
        assert_eq!(marllib.weight_init, WeightInit::Normc);
        assert!(marllib.critic_teammate_actions);
        assert_eq!("marllib".parse::<Preset>().unwrap(), Preset::Marllib);
        // The other presets keep the behaviour of checkpoints written before these settings.
        for preset in [Preset::Fast, Preset::Paper] {
            let c = MappoConfig::preset(preset);
            assert_eq!(c.param_dist, ParamDist::Beta);
            assert_eq!(c.kl_coef, 0.0);
            assert!(!c.per_head_clip);
            assert_eq!(c.weight_init, WeightInit::Orthogonal);
        }
        // A configuration written before the fields existed reads with the old behaviour.
        let old: MappoConfig = serde_json::from_str(r#"{"seed": 3}"#).unwrap();
        assert_eq!((old.param_dist, old.kl_coef), (ParamDist::Beta, 0.0));
        // `None` survives TOML and JSON (as "none"; JSON's null reads too), so a file can turn
        // a preset's value off and the marllib preset round-trips.
        let toml_text = toml::to_string(&marllib).unwrap();
        assert!(toml_text.contains("huber_delta = \"none\""), "{toml_text}");
        assert_eq!(toml::from_str::<MappoConfig>(&toml_text).unwrap(), marllib);
        let json = serde_json::to_string(&marllib).unwrap();
        assert_eq!(serde_json::from_str::<MappoConfig>(&json).unwrap(), marllib);
        let null: MappoConfig = serde_json::from_str(r#"{"huber_delta": null}"#).unwrap();
        assert_eq!(null.huber_delta, None);
        let off: MappoConfig =
            toml::from_str("value_clip_range = \"none\"\nhuber_delta = 5").unwrap();
        assert_eq!((off.value_clip_range, off.huber_delta), (None, Some(5.0)));
        let err = toml::from_str::<MappoConfig>("huber_delta = \"off\"")
            .unwrap_err()
            .to_string();
        assert!(err.contains("none"), "{err}");
    }

    #[test]
    fn bad_settings_name_the_field() {
        let cases: Vec<(MappoConfig, &str)> = vec![
            (
                MappoConfig {
                    gamma: 1.5,
                    ..Default::default()
                },
                "gamma",
            ),
            (
                MappoConfig {
                    actor_lr: f64::NAN,
                    ..Default::default()
                },
                "actor_lr",
            ),
            (
                MappoConfig {
                    n_envs: 0,
                    ..Default::default()
                },
                "n_envs",
            ),
            (
                MappoConfig {
                    steps_per_update: 4001,
                    ..Default::default()
                },
                "steps_per_update",
            ),
            // Issue 23: n_envs = 100,000 aborted on allocation instead of being refused.
            (
                MappoConfig {
                    n_envs: 100_000,
                    steps_per_update: 100_000,
                    ..Default::default()
                },
                "n_envs = 100000, expected at most 4096",
            ),
            (
                MappoConfig {
                    steps_per_update: 8_000_000,
                    ..Default::default()
                },
                "steps_per_update = 8000000, expected at most",
            ),
            (
                MappoConfig {
                    epochs: 1_000_000,
                    ..Default::default()
                },
                "epochs = 1000000",
            ),
            (
                MappoConfig {
                    actor_hidden: vec![],
                    ..Default::default()
                },
                "actor_hidden",
            ),
            (
                MappoConfig {
                    huber_delta: Some(-1.0),
                    ..Default::default()
                },
                "huber_delta",
            ),
            (
                MappoConfig {
                    max_grad_norm: -1.0,
                    ..Default::default()
                },
                "max_grad_norm",
            ),
            (
                MappoConfig {
                    kl_coef: 0.2,
                    kl_target: 0.0,
                    ..Default::default()
                },
                "kl_target",
            ),
        ];
        for (config, field) in cases {
            let err = config.validate().unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
        let err = toml::from_str::<MappoConfig>("gama = 0.9")
            .unwrap_err()
            .to_string();
        assert!(err.contains("gama"), "{err}");
        assert!("medium".parse::<Preset>().is_err());
    }
}
