//! The paper's three action schemes as compositions of the same environment.

use hrl_core::{
    AccelerationBox, ActionSpec, CoreError, Episodic, Hierarchical, HybridAction, MultiAgentEnv,
    PassThrough, RoiSpace, RoiTargets, Scene, StepOutcome, Vec2,
};
use hrl_mpc::{DoubleIntegratorParams, MpcController, MpcControllerConfig, MpcKind};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::num::NonZeroUsize;

use super::config::PredatorPreyConfig;
use super::env::PredatorPrey;
use super::record::Frame;
use crate::EnvError;

/// Which action scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Prey index + (r′, θ′) in a disk ROI around it, tracked by a per-predator MPC.
    Roi,
    /// Accelerations in `[−u_max, u_max]²` straight from the policy.
    EndToEnd,
    /// The policy's accelerations filtered by a per-predator shielding MPC.
    Shielding,
}

impl Scheme {
    /// A short name (`roi`, `e2e`, `shield`).
    pub fn short_name(self) -> &'static str {
        match self {
            Scheme::Roi => "roi",
            Scheme::EndToEnd => "e2e",
            Scheme::Shielding => "shield",
        }
    }
}

/// The paper's disk ROI, with an optionally randomised radius: each episode draws its radius
/// uniformly from `[min_radius, max_radius]` (from the episode's seed); equal bounds give the
/// fixed radius of training (10 m), `[5, 15]` the paper's generalisation test.
///
/// In files: `{"type": "random_radius_disk", "min_radius": 5, "max_radius": 15}`; the bounds are
/// checked on deserialisation as by [`new`](Self::new).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RandomRadiusDiskFields", deny_unknown_fields)]
pub struct RandomRadiusDisk {
    /// Smallest radius \[m\].
    pub min_radius: f64,
    /// Largest radius \[m\].
    pub max_radius: f64,
    /// The radius of the current episode \[m\].
    #[serde(skip)]
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomRadiusDiskFields {
    min_radius: f64,
    max_radius: f64,
}

impl TryFrom<RandomRadiusDiskFields> for RandomRadiusDisk {
    type Error = EnvError;
    fn try_from(f: RandomRadiusDiskFields) -> Result<Self, EnvError> {
        RandomRadiusDisk::new(f.min_radius, f.max_radius)
    }
}

impl RandomRadiusDisk {
    /// A disk ROI whose radius is drawn from `[min_radius, max_radius]` each episode.
    ///
    /// # Errors
    /// Bounds that are not finite, positive and ordered.
    pub fn new(min_radius: f64, max_radius: f64) -> Result<Self, EnvError> {
        if !(min_radius.is_finite()
            && max_radius.is_finite()
            && min_radius > 0.0
            && min_radius <= max_radius)
        {
            return Err(EnvError::InvalidConfig(format!(
                "ROI radius range [{min_radius}, {max_radius}], expected 0 < min ≤ max, finite"
            )));
        }
        Ok(Self {
            min_radius,
            max_radius,
            radius: 0.5 * (min_radius + max_radius),
        })
    }

    /// The paper's training ROI: a fixed 10 m disk.
    pub fn paper() -> Self {
        Self {
            min_radius: 10.0,
            max_radius: 10.0,
            radius: 10.0,
        }
    }

    /// The radius in use this episode \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }
}

#[typetag::serde(name = "random_radius_disk")]
impl RoiSpace for RandomRadiusDisk {
    fn n_params(&self) -> usize {
        2
    }

    fn target(&self, action: &HybridAction, references: &[Vec2], _scene: &Scene) -> Vec2 {
        hrl_core::disk_point(
            references[action.index],
            self.radius,
            action.params[0],
            action.params[1],
        )
    }

    fn reset(&mut self, seed: u64) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0f_4015);
        self.radius = if self.max_radius > self.min_radius {
            rng.random_range(self.min_radius..=self.max_radius)
        } else {
            self.min_radius
        };
    }

    fn bounding_radius(&self) -> Option<f64> {
        Some(self.radius)
    }
}

/// Settings of the schemes' low-level layer.
///
/// The ROI is any [`RoiSpace`], named by its `type` in a settings file (TOML shown; JSON alike):
///
/// ```
/// # use hrl_envs::predator_prey::SchemeSettings;
/// let settings: SchemeSettings = toml::from_str(r#"
///     [roi]
///     type = "annulus_sector"
///     inner_radius = 2.0
///     outer_radius = 8.0
///     angular_width = 3.14
///     heading = "away_from_agent"
/// "#)?;
/// assert_eq!(settings.roi.bounding_radius(), Some(8.0));
/// // Left out, the paper's fixed 10 m disk.
/// let default: SchemeSettings = toml::from_str("")?;
/// assert_eq!(default.roi.bounding_radius(), Some(10.0));
/// # Ok::<(), toml::de::Error>(())
/// ```
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SchemeSettings {
    /// The ROI of the ROI-guided scheme (default: [`RandomRadiusDisk::paper`]).
    pub roi: Box<dyn RoiSpace>,
    /// MPC parameters (paper defaults; the dynamics, limits and world radius come from the
    /// environment's configuration).
    pub mpc: DoubleIntegratorParams,
    /// Which MPC backend.
    pub backend: hrl_mpc::Backend,
    /// The fast path's starts per MPC solve: `"one"` (the default; every committed run used it)
    /// or `"sidesteps"` (up to two more starts, by the keep-outs the first plan presses: the
    /// best known plan more often at 1.5–1.8 times the solve time; [`hrl_mpc::Starts`]).
    pub starts: hrl_mpc::Starts,
    /// Whether each predator's MPC sees the other predators' plans from the previous step
    /// (shifted; [`Hierarchical::with_shared_plans`]) instead of their current positions held
    /// still over the horizon. Off by default (the committed paper-preset runs were trained
    /// without it).
    pub share_plans: bool,
    /// Environment steps per policy decision: the policy's actions are held for this many steps
    /// ([`Hierarchical::with_action_repeat`]; an ROI target follows its moving prey), with the
    /// rewards summed. MAPPO's step counts (budget, curves) then count decisions, each this many
    /// environment steps; evaluation's capture times stay in environment steps. 1 (the paper)
    /// by default; 0 is rejected when read.
    pub action_repeat: NonZeroUsize,
    /// Who picks the ROI-guided scheme's reference prey (ignored by the other schemes).
    pub roi_index: RoiIndex,
    /// Whether an ROI-guided predator may also aim into an ROI around itself: its own position
    /// becomes a fourth reference, after the prey ([`Hierarchical::with_own_reference`]), so it
    /// can wait or reposition away from every prey, as the acceleration schemes can. Never
    /// masked, and kept by [`RoiIndex::PolicyUncaught`]. Off by default (the paper: the
    /// prey only).
    pub own_reference: bool,
    /// How far ahead \[s\] an ROI-guided predator's ROIs are centred: each prey's position
    /// extrapolated this long at its current velocity
    /// ([`PredatorPrey::with_reference_lead`]; at most
    /// [`PredatorPrey::MAX_REFERENCE_LEAD`]). 0 (the default, the paper): where the prey is.
    pub reference_lead: f64,
    /// Whether an ROI-guided predator's ROIs are centred on the candidate each prey is heading
    /// for ([`PredatorPrey::with_reference_goal`]; a prey without one keeps the
    /// `reference_lead` centre). Off by default (the paper: where the prey is).
    pub reference_goal: bool,
    /// Whether an ROI-guided predator may also aim into an ROI around the centroid of the prey
    /// not yet caught: one more reference after the prey (before the predator's own, when
    /// `own_reference` adds it; [`PredatorPrey::with_reference_group`]), never masked, so that
    /// it can stand off from the group or go for its middle. Off by default (the paper: the
    /// prey only).
    pub reference_group: bool,
}

/// Who picks the prey whose ROI an ROI-guided predator aims into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoiIndex {
    /// The policy's discrete action (the paper).
    #[default]
    Policy,
    /// The prey nearest to the predator among those not yet caught, whatever the policy chose
    /// (an ablation: the policy then learns only the point in the ROI). Chosen once per
    /// decision, so under an action repeat it is the nearest at the decision.
    NearestUncaught,
    /// The policy's discrete action, except that a prey already caught is replaced by the
    /// nearest one not yet caught (the environment's counterpart of masking caught prey out
    /// of the index: a choice of a caught prey is never wasted).
    PolicyUncaught,
    /// Always the predator's own position (the reference after the prey, which
    /// `own_reference = true` adds; refused without it), whatever the policy chose: the
    /// policy then only places a point in an ROI around itself, an end-to-end scheme through
    /// the tracking MPC (an ablation of issue 20).
    Own,
    /// Always the centroid of the prey not yet caught (the reference after the prey, which
    /// `reference_group = true` adds; refused without it), whatever the policy chose: the
    /// policy then only places a point in an ROI around the group (an ablation of issue 20).
    Group,
}

impl RoiIndex {
    /// The reference prey of predator `agent_idx` when the policy chose `chosen` (`chosen`
    /// itself when every prey is caught, or for an agent or a choice out of range).
    pub fn reference(self, env: &PredatorPrey, agent_idx: usize, chosen: usize) -> usize {
        match self {
            RoiIndex::Policy => chosen,
            RoiIndex::Own => env.prey().len() + usize::from(env.reference_group()),
            RoiIndex::Group => env.prey().len(),
            RoiIndex::PolicyUncaught => match env.caught().get(chosen) {
                Some(true) => RoiIndex::NearestUncaught.reference(env, agent_idx, chosen),
                _ => chosen,
            },
            RoiIndex::NearestUncaught => {
                let Some(me) = env.predators().get(agent_idx) else {
                    return chosen;
                };
                env.prey()
                    .iter()
                    .zip(env.caught())
                    .enumerate()
                    .filter(|(_, (_, caught))| !**caught)
                    .map(|(k, (p, _))| (k, (p.position - me.position).norm_squared()))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map_or(chosen, |(k, _)| k)
            }
        }
    }
}

impl Default for SchemeSettings {
    fn default() -> Self {
        Self {
            roi: Box::new(RandomRadiusDisk::paper()),
            mpc: DoubleIntegratorParams::predator(),
            backend: hrl_mpc::Backend::Auto,
            starts: hrl_mpc::Starts::One,
            share_plans: false,
            action_repeat: NonZeroUsize::MIN,
            roi_index: RoiIndex::Policy,
            own_reference: false,
            reference_lead: 0.0,
            reference_goal: false,
            reference_group: false,
        }
    }
}

/// The ROI-guided scheme's environment type (the ROI design is chosen at run time).
pub type RoiEnv = Hierarchical<PredatorPrey, RoiTargets<Box<dyn RoiSpace>>, MpcController>;
/// The end-to-end scheme's environment type.
pub type EndToEndEnv = Hierarchical<PredatorPrey, AccelerationBox, PassThrough>;
/// The shielding scheme's environment type.
pub type ShieldingEnv = Hierarchical<PredatorPrey, AccelerationBox, MpcController>;

/// The predator–prey benchmark under one of the three schemes (a closed set: an enum).
#[derive(Debug)]
pub enum SchemeEnv {
    /// ROI-guided, and who picks the reference prey (applied by the composition's index rule;
    /// kept here for [`frame`](SchemeEnv::frame), which draws the ROI of the prey it picks).
    Roi(RoiEnv, RoiIndex),
    /// End-to-end.
    EndToEnd(EndToEndEnv),
    /// Shielding MPC.
    Shielding(ShieldingEnv),
}

macro_rules! dispatch {
    ($self:expr, $env:ident => $body:expr) => {
        match $self {
            SchemeEnv::Roi($env, _) => $body,
            SchemeEnv::EndToEnd($env) => $body,
            SchemeEnv::Shielding($env) => $body,
        }
    };
}

impl SchemeEnv {
    /// The environment under `scheme`.
    ///
    /// # Errors
    /// An invalid configuration or MPC parameters.
    pub fn new(
        scheme: Scheme,
        config: PredatorPreyConfig,
        settings: SchemeSettings,
    ) -> Result<Self, EnvError> {
        let env = PredatorPrey::new(config)?;
        // Only the ROI-guided scheme has references; checked for every scheme all the same.
        let env = env
            .with_reference_lead(settings.reference_lead)?
            .with_reference_goal(settings.reference_goal)
            .with_reference_group(settings.reference_group);
        let c = env.config().clone();
        let params = DoubleIntegratorParams {
            dt: c.dt,
            u_max: c.predator_max_acceleration,
            v_max: c.predator_max_speed,
            r_world: c.world_radius,
            ..settings.mpc
        };
        let (share_plans, repeat) = (settings.share_plans, settings.action_repeat);
        let roi_index = settings.roi_index;
        if roi_index == RoiIndex::Own && !settings.own_reference {
            return Err(EnvError::InvalidConfig(
                "roi_index = \"own\" needs own_reference = true (the predator's own position \
                 is the reference it picks)"
                    .into(),
            ));
        }
        if roi_index == RoiIndex::Group && !settings.reference_group {
            return Err(EnvError::InvalidConfig(
                "roi_index = \"group\" needs reference_group = true (the prey's centroid is \
                 the reference it picks)"
                    .into(),
            ));
        }
        let (n_nb, n_obs) = (c.n_predators - 1, c.obstacle_count());
        let make_mpc = |kind| {
            MpcController::new(
                MpcControllerConfig::new(kind, params)
                    .with_capacity(n_nb, n_obs)
                    .with_backend(settings.backend)
                    .with_starts(settings.starts),
            )
        };
        // The controllers are built (and so validated) as the schemes are composed.
        Ok(match scheme {
            Scheme::Roi => {
                let composed = Hierarchical::try_new(env, RoiTargets(settings.roi), |_| {
                    make_mpc(MpcKind::Tracking)
                })?
                .with_shared_plans(share_plans)
                .with_action_repeat(repeat)
                .with_own_reference(settings.own_reference);
                let composed = match roi_index {
                    RoiIndex::Policy => composed,
                    rule => composed.with_index_rule(move |env, agent_idx, chosen| {
                        rule.reference(env, agent_idx, chosen)
                    }),
                };
                SchemeEnv::Roi(composed, roi_index)
            }
            Scheme::EndToEnd => SchemeEnv::EndToEnd(
                Hierarchical::new(env, AccelerationBox, |_| PassThrough::default())
                    .with_action_repeat(repeat),
            ),
            Scheme::Shielding => SchemeEnv::Shielding(
                Hierarchical::try_new(env, AccelerationBox, |_| make_mpc(MpcKind::Shielding))?
                    .with_shared_plans(share_plans)
                    .with_action_repeat(repeat),
            ),
        })
    }

    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        match self {
            SchemeEnv::Roi(..) => Scheme::Roi,
            SchemeEnv::EndToEnd(_) => Scheme::EndToEnd,
            SchemeEnv::Shielding(_) => Scheme::Shielding,
        }
    }

    /// The underlying environment.
    pub fn env(&self) -> &PredatorPrey {
        dispatch!(self, e => e.env())
    }

    /// The current frame for a renderer (with the ROI disks of the ROI-guided scheme, given the
    /// last actions: each ROI's [bounding disk](RoiSpace::bounding_radius), none for a design
    /// without one).
    pub fn frame(&self, actions: &[HybridAction]) -> Frame {
        match self {
            SchemeEnv::Roi(e, rule) => {
                let radius = e.command_map().0.bounding_radius();
                let env = e.env();
                let rois: Vec<Option<([f64; 2], f64)>> = actions
                    .iter()
                    .enumerate()
                    .map(|(agent_idx, a)| {
                        let index = rule.reference(env, agent_idx, a.index);
                        // Past the prey: the group's and the predator's own reference.
                        let centre = match env.prey().get(index) {
                            Some(p) => p.position,
                            None => {
                                let mut refs = Vec::new();
                                hrl_core::Environment::references(env, agent_idx, &mut refs);
                                if e.has_own_reference() {
                                    refs.push(env.predators().get(agent_idx)?.position);
                                }
                                *refs.get(index)?
                            }
                        };
                        Some(([centre.x, centre.y], radius?))
                    })
                    .collect();
                env.frame(&rois)
            }
            other => other.env().frame(&[]),
        }
    }

    /// Controller fallbacks so far (all predators).
    pub fn controller_fallbacks(&self) -> u64 {
        use hrl_core::LowLevelController;
        dispatch!(self, e => e.controllers().iter().map(|c| c.stats().fallbacks).sum())
    }
}

impl Episodic for SchemeEnv {
    fn n_agents(&self) -> usize {
        dispatch!(self, e => e.n_agents())
    }

    fn observation_len(&self) -> usize {
        dispatch!(self, e => e.observation_len())
    }

    fn global_state_len(&self) -> usize {
        dispatch!(self, e => e.global_state_len())
    }

    fn reset(&mut self, seed: u64) {
        dispatch!(self, e => e.reset(seed))
    }

    fn observe(&self, agent_idx: usize, out: &mut [f32]) {
        dispatch!(self, e => e.observe(agent_idx, out))
    }

    fn global_state(&self, out: &mut [f32]) {
        dispatch!(self, e => e.global_state(out))
    }

    fn return_bounds(&self) -> Option<(f64, f64)> {
        dispatch!(self, e => e.return_bounds())
    }

    fn task_completed(&self) -> Option<bool> {
        dispatch!(self, e => e.task_completed())
    }

    fn agent_done(&self, agent_idx: usize) -> bool {
        dispatch!(self, e => e.agent_done(agent_idx))
    }
}

impl MultiAgentEnv for SchemeEnv {
    fn action_spec(&self) -> ActionSpec {
        dispatch!(self, e => e.action_spec())
    }

    /// ROI-guided: the nearest prey not yet caught (`None` once every prey is caught); the
    /// acceleration schemes have no index.
    fn index_hint(&self, agent_idx: usize) -> Option<usize> {
        match self {
            SchemeEnv::Roi(e, _) => {
                let hint = RoiIndex::NearestUncaught.reference(e.env(), agent_idx, usize::MAX);
                (hint != usize::MAX).then_some(hint)
            }
            _ => None,
        }
    }

    /// ROI-guided: the prey not yet caught (every prey once all are caught).
    fn available_indices(&self, _agent_idx: usize, out: &mut [bool]) {
        match self {
            SchemeEnv::Roi(e, _) => {
                let caught = e.env().caught();
                let all = caught.iter().all(|c| *c);
                // The group's and the own reference, after the prey, are always available.
                out.fill(true);
                for (flag, c) in out.iter_mut().zip(caught) {
                    *flag = all || !*c;
                }
            }
            _ => out.fill(true),
        }
    }

    /// The composition's step; an ROI-guided `roi_index` other than the policy's runs inside
    /// it, as the composition's [`IndexRule`](hrl_core::IndexRule), once per decision.
    fn step(&mut self, actions: &[HybridAction]) -> Result<StepOutcome, CoreError> {
        dispatch!(self, e => e.step(actions))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Scene {
        hrl_core::testing::unit_scene()
    }

    #[test]
    fn random_radius_disk_maps_like_the_paper_and_draws_per_episode() {
        let refs = [Vec2::new(1.0, 2.0), Vec2::new(-4.0, 0.0)];
        let fixed = RandomRadiusDisk::paper();
        let t = fixed.target(&HybridAction::new(1, [0.5, 0.5]), &refs, &scene());
        assert!((t - Vec2::new(-9.0, 0.0)).norm() < 1e-12, "{t}");
        let mut random = RandomRadiusDisk::new(5.0, 15.0).unwrap();
        let mut radii = Vec::new();
        for seed in 0..50 {
            random.reset(seed);
            let r = random.radius();
            assert!((5.0..=15.0).contains(&r));
            let t = random.target(&HybridAction::new(0, [1.0, 0.0]), &refs, &scene());
            assert!(((t - refs[0]).norm() - r).abs() < 1e-12);
            radii.push(r);
        }
        let mut again = RandomRadiusDisk::new(5.0, 15.0).unwrap();
        again.reset(7);
        assert_eq!(again.radius(), radii[7], "same seed, same radius");
        assert!(radii.iter().any(|r| *r < 8.0) && radii.iter().any(|r| *r > 12.0));
        assert!(RandomRadiusDisk::new(0.0, 1.0).is_err());
        assert!(RandomRadiusDisk::new(3.0, 2.0).is_err());
    }

    #[test]
    fn random_radius_disk_is_validated_on_deserialisation() {
        let roi: Box<dyn RoiSpace> =
            serde_json::from_str(r#"{"type":"random_radius_disk","min_radius":4,"max_radius":6}"#)
                .unwrap();
        // Usable before the first reset: the middle of the range.
        assert_eq!(roi.bounding_radius(), Some(5.0));
        for bad in [
            r#"{"type":"random_radius_disk","min_radius":-1,"max_radius":6}"#,
            r#"{"type":"random_radius_disk","min_radius":7,"max_radius":6}"#,
        ] {
            let err = serde_json::from_str::<Box<dyn RoiSpace>>(bad)
                .unwrap_err()
                .to_string();
            assert!(err.contains("ROI radius range"), "{err}");
        }
        let json =
            serde_json::to_string(&(Box::new(RandomRadiusDisk::paper()) as Box<dyn RoiSpace>))
                .unwrap();
        assert_eq!(
            json,
            r#"{"type":"random_radius_disk","min_radius":10.0,"max_radius":10.0}"#
        );
    }

    #[test]
    fn scheme_settings_name_any_roi_design() {
        let settings: SchemeSettings = toml::from_str(
            r#"
            backend = "auto"
            [roi]
            type = "voronoi_disk"
            radius = 7.0
            margin = 1.0
            "#,
        )
        .unwrap();
        assert_eq!(settings.roi.bounding_radius(), Some(7.0));
        // Round trip through JSON keeps the design.
        let json = serde_json::to_string(&settings).unwrap();
        assert!(json.contains(r#""type":"voronoi_disk""#), "{json}");
        let back: SchemeSettings = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        // The default is the paper's disk.
        let default: SchemeSettings = toml::from_str("").unwrap();
        assert_eq!(
            serde_json::to_value(&default.roi).unwrap(),
            serde_json::json!({"type": "random_radius_disk", "min_radius": 10.0, "max_radius": 10.0})
        );
        // An unknown design lists the known ones; a bad value names its field.
        let err = toml::from_str::<SchemeSettings>("[roi]\ntype = \"hexagon\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("hexagon") && err.contains("annulus_sector") && err.contains("disk"),
            "{err}"
        );
        let err = toml::from_str::<SchemeSettings>(
            "[roi]\ntype = \"annulus_sector\"\ninner_radius = 1\nouter_radius = 2\nangular_width = 9\nheading = \"toward_agent\"\n",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("angular_width"), "{err}");
        let err = toml::from_str::<SchemeSettings>("rois = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("rois"), "{err}");
    }

    #[test]
    fn scheme_settings_choose_the_mpc_starts() {
        let starts_of = |env: &SchemeEnv| match env {
            SchemeEnv::Roi(e, _) => e.controllers()[0].config().starts,
            SchemeEnv::Shielding(e) => e.controllers()[0].config().starts,
            SchemeEnv::EndToEnd(_) => unreachable!("end-to-end has no MPC"),
        };
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        for scheme in [Scheme::Roi, Scheme::Shielding] {
            let default =
                SchemeEnv::new(scheme, config.clone(), SchemeSettings::default()).unwrap();
            assert_eq!(starts_of(&default), hrl_mpc::Starts::One);
            let settings: SchemeSettings = toml::from_str("starts = \"sidesteps\"\n").unwrap();
            let env = SchemeEnv::new(scheme, config.clone(), settings).unwrap();
            assert_eq!(starts_of(&env), hrl_mpc::Starts::Sidesteps, "{scheme:?}");
        }
        let err = toml::from_str::<SchemeSettings>("starts = \"three\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("sidesteps"), "{err}");
    }

    #[test]
    fn roi_scheme_maps_actions_through_the_configured_design() {
        use hrl_core::{AnnulusSector, Environment, SectorHeading};
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let roi = AnnulusSector::new(3.0, 6.0, 1.0, SectorHeading::AwayFromAgent).unwrap();
        let settings = SchemeSettings {
            roi: Box::new(roi),
            ..SchemeSettings::default()
        };
        let mut env = SchemeEnv::new(Scheme::Roi, config, settings).unwrap();
        env.reset(5);
        assert_eq!(env.action_spec().n_params, 2);
        let mut refs = Vec::new();
        for step in 0..5 {
            let actions: Vec<HybridAction> = (0..env.n_agents())
                .map(|i| HybridAction::new(i % 3, [0.2 * step as f64, 0.9]))
                .collect();
            env.env().references(0, &mut refs);
            let predators: Vec<Vec2> = (0..env.n_agents())
                .map(|i| env.env().predators()[i].position)
                .collect();
            env.step(&actions).unwrap();
            let SchemeEnv::Roi(e, _) = &env else {
                panic!("built as the ROI scheme");
            };
            for (i, (command, action)) in e.last_commands().iter().zip(&actions).enumerate() {
                let hrl_core::Command::Target(t) = command else {
                    panic!("ROI scheme gave {command:?}");
                };
                let expected = roi.map(
                    &refs,
                    action.index,
                    predators[i],
                    action.params[0],
                    action.params[1],
                );
                assert!((t - expected).norm() < 1e-12, "{t} vs {expected}");
            }
            // The renderer draws the design's bounding disk.
            let frame = env.frame(&actions);
            assert!(
                frame
                    .predators
                    .iter()
                    .all(|p| p.roi.is_some_and(|(_, r)| r == 6.0))
            );
        }
    }

    /// Issue 20: `reference_lead` centres the ROIs on each prey's position extrapolated at
    /// its velocity, inside the world; a bad lead is refused by name.
    #[test]
    fn reference_lead_extrapolates_the_prey() {
        use hrl_core::Environment;
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings = toml::from_str("reference_lead = 4.0").unwrap();
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        assert_eq!(env.env().reference_lead(), 4.0);
        env.reset(2);
        let actions = [
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(1, [0.0, 0.0]),
        ];
        let (mut moving, mut refs) = (0, Vec::new());
        for _ in 0..30 {
            let before = env.env().clone();
            before.references(0, &mut refs);
            for (r, p) in refs.iter().zip(before.prey()) {
                let ahead = p.position + 4.0 * p.velocity;
                assert!(r.norm() <= config.world_radius + 1e-12);
                if ahead.norm() <= config.world_radius {
                    assert!((r - ahead).norm() < 1e-12, "{r} vs {ahead}");
                }
                moving += usize::from(p.velocity.norm() > 0.1);
            }
            let out = env.step(&actions).unwrap();
            let SchemeEnv::Roi(e, _) = &env else {
                panic!("built as the ROI scheme");
            };
            assert_eq!(e.last_commands()[0], hrl_core::Command::Target(refs[0]));
            if out.done() {
                break;
            }
        }
        assert!(moving > 10, "the prey hardly moved: {moving}");
        for bad in [
            "reference_lead = -1.0",
            "reference_lead = 61.0",
            "reference_lead = nan",
        ] {
            let settings: SchemeSettings = toml::from_str(bad).unwrap();
            let err = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap_err();
            assert!(err.to_string().contains("reference_lead"), "{bad}: {err}");
        }
    }

    /// Issue 20: `reference_goal` centres each ROI on the candidate its prey is heading for,
    /// and on the lead point while the prey has none (before its first decision, fleeing).
    #[test]
    fn reference_goal_centres_the_rois_on_where_the_prey_go() {
        use super::super::prey::PreyDecision;
        use hrl_core::Environment;
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings =
            toml::from_str("reference_goal = true\nreference_lead = 2.0").unwrap();
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        assert!(env.env().reference_goal());
        env.reset(4);
        let actions = [
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(1, [0.0, 0.0]),
        ];
        let (mut goals, mut refs) = (0, Vec::new());
        for _ in 0..30 {
            let before = env.env().clone();
            before.references(1, &mut refs);
            for ((r, p), d) in refs.iter().zip(before.prey()).zip(before.prey_decisions()) {
                match d {
                    Some(PreyDecision::Candidate(goal)) => {
                        assert_eq!(r, goal);
                        goals += 1;
                    }
                    _ => {
                        let ahead = hrl_core::clamp_norm(
                            p.position + 2.0 * p.velocity,
                            config.world_radius,
                        );
                        assert!((r - ahead).norm() < 1e-12, "{r} vs {ahead}");
                    }
                }
            }
            if env.step(&actions).unwrap().done() {
                break;
            }
        }
        assert!(goals > 20, "the prey hardly headed anywhere: {goals}");
    }

    /// Issue 20: `roi_index = "own"` always aims into the ROI around the predator itself, and
    /// is refused without the own reference.
    #[test]
    fn the_own_index_rule_always_picks_the_predator_itself() {
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings =
            toml::from_str("own_reference = true\nroi_index = \"own\"").unwrap();
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        env.reset(1);
        // The policy picks prey 0 and 2; the rule replaces both by the predator itself.
        let actions = [
            HybridAction::new(0, [1.0, 0.0]),
            HybridAction::new(2, [1.0, 0.25]),
        ];
        for _ in 0..5 {
            let before = env.env().predators().to_vec();
            env.step(&actions).unwrap();
            let SchemeEnv::Roi(e, _) = &env else {
                panic!("built as the ROI scheme");
            };
            // A 10 m disk around the predator, at r' = 1 and θ' = 0 and 1/4.
            let targets = [Vec2::new(10.0, 0.0), Vec2::new(0.0, 10.0)];
            for ((cmd, p), offset) in e.last_commands().iter().zip(&before).zip(targets) {
                let hrl_core::Command::Target(t) = cmd else {
                    panic!("ROI-guided commands are targets: {cmd:?}");
                };
                assert!((t - (p.position + offset)).norm() < 1e-9, "{t} vs {p:?}");
            }
        }
        let settings: SchemeSettings = toml::from_str("roi_index = \"own\"").unwrap();
        let err = SchemeEnv::new(Scheme::Roi, config, settings).unwrap_err();
        assert!(err.to_string().contains("own_reference"), "{err}");
    }

    /// Issue 20: `own_reference` gives the ROI-guided predators a fourth choice, never masked
    /// and kept by the `policy_uncaught` rule, whose ROI is centred on the predator itself.
    #[test]
    fn own_reference_is_a_fourth_choice_around_the_predator() {
        let config = PredatorPreyConfig::layout(super::super::Layout::Two);
        let settings: SchemeSettings =
            toml::from_str("own_reference = true\nroi_index = \"policy_uncaught\"").unwrap();
        assert!(settings.own_reference);
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        let plain = SchemeEnv::new(Scheme::Roi, config, SchemeSettings::default()).unwrap();
        assert_eq!(plain.action_spec().n_choices, Some(3));
        assert_eq!(env.action_spec().n_choices, Some(4));
        env.reset(11);
        let mut available = [false; 4];
        env.available_indices(0, &mut available);
        assert_eq!(available, [true; 4]);
        // Predator 0 aims at its own position (r' = 0), predator 1 at prey 0's.
        let actions = [
            HybridAction::new(3, [0.0, 0.0]),
            HybridAction::new(0, [0.0, 0.0]),
        ];
        for _ in 0..20 {
            let before = env.env().clone();
            let out = env.step(&actions).unwrap();
            let SchemeEnv::Roi(e, _) = &env else {
                panic!("built as the ROI scheme");
            };
            let own = before.predators()[0].position;
            assert_eq!(e.last_commands()[0], hrl_core::Command::Target(own));
            if !before.caught()[0] {
                let prey = before.prey()[0].position;
                assert_eq!(e.last_commands()[1], hrl_core::Command::Target(prey));
            }
            // The renderer centres predator 0's ROI on itself.
            let frame = env.frame(&actions);
            let (centre, _) = frame.predators[0].roi.expect("a disk ROI");
            let now = env.env().predators()[0].position;
            assert_eq!(centre, [now.x, now.y]);
            if out.done() {
                break;
            }
        }
    }

    /// The centroid of the uncaught prey's positions in `env`.
    fn uncaught_centroid(env: &PredatorPrey) -> Vec2 {
        let uncaught: Vec<Vec2> = env
            .prey()
            .iter()
            .zip(env.caught())
            .filter(|(_, c)| !**c)
            .map(|(p, _)| p.position)
            .collect();
        uncaught.iter().sum::<Vec2>() / uncaught.len() as f64
    }

    /// Issue 20: `reference_group` adds the uncaught prey's centroid as a reference after the
    /// prey and before the predator's own; `roi_index = "group"` always picks it.
    #[test]
    fn reference_group_is_the_uncaught_prey_centroid() {
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings =
            toml::from_str("reference_group = true\nown_reference = true").unwrap();
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        assert_eq!(env.action_spec().n_choices, Some(5));
        env.reset(3);
        // Predator 0 aims at the group's centroid, predator 1 at its own position (r' = 0).
        let actions = [
            HybridAction::new(3, [0.0, 0.0]),
            HybridAction::new(4, [0.0, 0.0]),
        ];
        let mut saw_a_capture = false;
        for _ in 0..400 {
            let before = env.env().clone();
            saw_a_capture |= before.caught().iter().any(|c| *c);
            if before.caught().iter().all(|c| *c) {
                break;
            }
            let out = env.step(&actions).unwrap();
            let SchemeEnv::Roi(e, _) = &env else {
                panic!("built as the ROI scheme");
            };
            let centroid = uncaught_centroid(&before);
            let hrl_core::Command::Target(target) = e.last_commands()[0] else {
                panic!("a target command");
            };
            assert!((target - centroid).norm() < 1e-12, "{target} vs {centroid}");
            let own = before.predators()[1].position;
            assert_eq!(e.last_commands()[1], hrl_core::Command::Target(own));
            let mut available = [false; 5];
            env.available_indices(0, &mut available);
            assert!(available[3] && available[4]);
            if out.done() {
                break;
            }
        }
        assert!(
            saw_a_capture,
            "the test should cover a caught prey leaving the centroid"
        );

        // `roi_index = "group"`: every predator aims at the centroid, whatever it chose.
        let settings: SchemeSettings =
            toml::from_str("reference_group = true\nroi_index = \"group\"").unwrap();
        let mut env = SchemeEnv::new(Scheme::Roi, config.clone(), settings).unwrap();
        env.reset(5);
        let before = env.env().clone();
        let actions = [
            HybridAction::new(0, [0.0, 0.0]),
            HybridAction::new(1, [0.0, 0.0]),
        ];
        env.step(&actions).unwrap();
        let SchemeEnv::Roi(e, _) = &env else {
            panic!("built as the ROI scheme");
        };
        let centroid = uncaught_centroid(&before);
        for command in e.last_commands() {
            let hrl_core::Command::Target(target) = command else {
                panic!("a target command");
            };
            assert!((*target - centroid).norm() < 1e-12);
        }
        let err = SchemeEnv::new(
            Scheme::Roi,
            config,
            toml::from_str("roi_index = \"group\"").unwrap(),
        )
        .unwrap_err();
        assert!(err.to_string().contains("reference_group"), "{err}");
    }

    #[test]
    fn policy_uncaught_index_keeps_the_policys_prey_until_it_is_caught() {
        use hrl_core::Environment;
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings = toml::from_str("roi_index = \"policy_uncaught\"").unwrap();
        assert_eq!(settings.roi_index, RoiIndex::PolicyUncaught);
        let mut env = SchemeEnv::new(Scheme::Roi, config, settings).unwrap();
        let mut refs = Vec::new();
        let (mut kept, mut redirected) = (0, 0);
        for seed in 0..10 {
            env.reset(seed);
            for _ in 0..400 {
                let before = env.env().clone();
                // Always ask for prey 2 at the ROI's centre.
                let actions = vec![HybridAction::new(2, [0.0, 0.0]); env.n_agents()];
                before.references(0, &mut refs);
                let hints: Vec<Option<usize>> =
                    (0..env.n_agents()).map(|i| env.index_hint(i)).collect();
                let out = env.step(&actions).unwrap();
                let SchemeEnv::Roi(e, _) = &env else {
                    panic!("built as the ROI scheme");
                };
                for (i, command) in e.last_commands().iter().enumerate() {
                    let k = if before.caught()[2] {
                        redirected += 1;
                        let k = RoiIndex::NearestUncaught.reference(&before, i, usize::MAX);
                        assert!(!before.caught()[k], "aimed at caught prey {k}");
                        k
                    } else {
                        kept += 1;
                        2
                    };
                    assert_eq!(*command, hrl_core::Command::Target(refs[k]));
                    // Caught prey are unavailable to the index.
                    let mut available = [true; 3];
                    SchemeEnv::available_indices(&env, i, &mut available);
                    let caught_now = env.env().caught();
                    if !caught_now.iter().all(|c| *c) {
                        for (flag, c) in available.iter().zip(caught_now) {
                            assert_eq!(*flag, !*c);
                        }
                    }
                    // The hint is the nearest uncaught prey, and there is one while running.
                    let nearest = RoiIndex::NearestUncaught.reference(&before, i, usize::MAX);
                    assert_eq!(hints[i], Some(nearest));
                }
                if out.done() {
                    break;
                }
            }
        }
        assert!(
            kept > 0 && redirected > 0,
            "{kept} kept, {redirected} redirected"
        );
    }

    #[test]
    fn nearest_uncaught_index_overrides_the_policy_and_skips_caught_prey() {
        use hrl_core::Environment;
        let config = PredatorPreyConfig::layout(super::super::Layout::One);
        let settings: SchemeSettings = toml::from_str("roi_index = \"nearest_uncaught\"").unwrap();
        assert_eq!(settings.roi_index, RoiIndex::NearestUncaught);
        let mut env = SchemeEnv::new(Scheme::Roi, config, settings).unwrap();
        let mut refs = Vec::new();
        let mut saw_a_catch = false;
        for seed in 0..20 {
            env.reset(seed);
            for _ in 0..400 {
                let before = env.env().clone();
                let nearest: Vec<usize> = (0..env.n_agents())
                    .map(|i| RoiIndex::NearestUncaught.reference(&before, i, usize::MAX))
                    .collect();
                // Always ask for prey 0 at the ROI's centre: the rule decides instead.
                let actions = vec![HybridAction::new(0, [0.0, 0.0]); env.n_agents()];
                before.references(0, &mut refs);
                let out = env.step(&actions).unwrap();
                let SchemeEnv::Roi(e, _) = &env else {
                    panic!("built as the ROI scheme");
                };
                for (i, command) in e.last_commands().iter().enumerate() {
                    let k = nearest[i];
                    assert!(k < refs.len(), "an uncaught prey exists while running");
                    assert!(!before.caught()[k], "aimed at caught prey {k}");
                    let d = |j: usize| {
                        (before.prey()[j].position - before.predators()[i].position).norm()
                    };
                    assert!(
                        (0..refs.len())
                            .filter(|&j| !before.caught()[j])
                            .all(|j| d(k) <= d(j))
                    );
                    assert_eq!(*command, hrl_core::Command::Target(refs[k]));
                }
                saw_a_catch |=
                    before.caught().iter().any(|c| *c) && !before.caught().iter().all(|c| *c);
                if out.done() {
                    break;
                }
            }
        }
        assert!(
            saw_a_catch,
            "no episode had caught and uncaught prey at once"
        );
    }
}
