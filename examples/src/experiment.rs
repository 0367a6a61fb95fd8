//! The predator–prey experiment behind the `predator_prey` CLI: what to train (scheme,
//! layout, environment, low-level settings, learner settings), read from flags or a TOML
//! experiment file, and the train / evaluate / render jobs on it.
//!
//! A TOML experiment file (examples in `examples/configs/`) has these keys, all optional:
//!
//! ```toml
//! scheme = "roi"        # roi | e2e | shield
//! layout = 2            # 1 | 2 | 3
//! preset = "fast"       # fast | paper | marllib | hrl: the defaults the tables below override
//!                       # (hrl: also each ROI-guided decision held HRL_DECISION_HOLD steps
//!                       # and each ROI HRL_REFERENCE_LEAD seconds ahead of its prey)
//! [env]                 # PredatorPreyConfig fields overriding the layout's values
//! [scheme_settings]     # SchemeSettings: roi (a typetag ROI design), mpc, backend, starts,
//!                       # share_plans, action_repeat, roi_index, own_reference,
//!                       # reference_lead, reference_goal, reference_group
//! [mappo]               # MappoConfig fields overriding the preset
//! ```
//!
//! An unknown or ill-typed field is an error naming it (`mappo.gama: unknown field ...`).

use std::path::{Path, PathBuf};

use hrl_core::{Episodic, MultiAgentEnv, Policy, RandomPolicy};
use hrl_envs::predator_prey::render::{RenderOptions, animated_svg, summary_svg};
use hrl_envs::predator_prey::{
    EpisodeSummary, EvalMetrics, Layout, PredatorPreyConfig, RandomRadiusDisk, Scheme, SchemeEnv,
    SchemeSettings, ScriptedPincer, evaluate, run_episode,
};
use hrl_learn::{MappoConfig, PolicySnapshot, Preset, TrainedPolicy};
use serde::{Deserialize, Serialize};

/// A scheme by its command-line name: `roi`, `e2e` or `shield`.
///
/// # Errors
/// Any other name.
pub fn parse_scheme(name: &str) -> Result<Scheme, String> {
    match name {
        "roi" => Ok(Scheme::Roi),
        "e2e" | "end_to_end" => Ok(Scheme::EndToEnd),
        "shield" | "shielding" => Ok(Scheme::Shielding),
        other => Err(format!(
            "unknown scheme `{other}`, expected roi, e2e or shield"
        )),
    }
}

/// A layout by number.
///
/// # Errors
/// Anything but 1, 2 or 3.
pub fn parse_layout(number: u8) -> Result<Layout, String> {
    Layout::try_from(number).map_err(|e| format!("layout {number}: {e}"))
}

/// Everything a training run is made of.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// The action scheme.
    pub scheme: Scheme,
    /// The layout.
    pub layout: Layout,
    /// The environment (the layout's values unless overridden).
    pub env: PredatorPreyConfig,
    /// The low-level layer (ROI design, MPC, backend).
    pub scheme_settings: SchemeSettings,
    /// The learner.
    pub mappo: MappoConfig,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentFile {
    scheme: Option<String>,
    layout: Option<u8>,
    preset: Option<String>,
    env: Option<toml::Table>,
    scheme_settings: Option<toml::Table>,
    mappo: Option<toml::Table>,
}

/// Environment steps each ROI-guided decision is held for under the `hrl` preset
/// ([`SchemeSettings::action_repeat`]): the best of issue 20's ablations, with caught prey
/// masked out of the index (docs/results.md, "Action heads").
pub const HRL_DECISION_HOLD: usize = 4;

/// Seconds ahead that each ROI looks under the `hrl` preset
/// ([`SchemeSettings::reference_lead`]): each ROI is centred where its prey will be this long
/// from now at its current velocity (lead pursuit of a prey faster than the predators), one
/// held decision ahead; issue 20's ablation over three seeds on every layout (docs/results.md,
/// "Layouts 1 and 2: what the acceleration schemes learn, and lead pursuit").
pub const HRL_REFERENCE_LEAD: f64 = 4.0;

/// What the command line says over an experiment file: the file's tables then override the
/// defaults of this scheme, layout and preset in place of the file's own.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FileOverrides {
    /// The scheme in place of the file's `scheme`.
    pub scheme: Option<Scheme>,
    /// The layout in place of the file's `layout`.
    pub layout: Option<Layout>,
    /// The preset in place of the file's `preset`.
    pub preset: Option<Preset>,
}

/// `base` with the fields of `overrides` replaced, deserialised back with the offending
/// field's path in any error.
fn overlay<T: Serialize + serde::de::DeserializeOwned>(
    base: &T,
    overrides: Option<toml::Table>,
    section: &str,
) -> Result<T, String> {
    let Some(overrides) = overrides else {
        let value = toml::Value::try_from(base).map_err(|e| format!("[{section}]: {e}"))?;
        return value.try_into().map_err(|e| format!("[{section}]: {e}"));
    };
    let mut value = toml::Value::try_from(base).map_err(|e| format!("[{section}]: {e}"))?;
    if let toml::Value::Table(table) = &mut value {
        for (key, v) in overrides {
            table.insert(key, v);
        }
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let field = e.path().to_string();
        format!("{section}.{field}: {}", e.into_inner().message())
    })
}

impl Experiment {
    /// The defaults for `scheme` on `layout` with the learner `preset`. Under
    /// [`Preset::Hrl`], ROI-guided also holds each decision for [`HRL_DECISION_HOLD`]
    /// environment steps and centres each ROI [`HRL_REFERENCE_LEAD`] seconds ahead of its
    /// prey, its learner counting decisions
    /// ([`MappoConfig::with_held_decisions`]: the same discount, batch and budget in
    /// environment steps).
    pub fn new(scheme: Scheme, layout: Layout, preset: Preset) -> Self {
        let mut scheme_settings = SchemeSettings::default();
        let mut mappo = MappoConfig::preset(preset);
        if preset == Preset::Hrl && scheme == Scheme::Roi {
            scheme_settings.action_repeat =
                std::num::NonZeroUsize::new(HRL_DECISION_HOLD).expect("a nonzero constant");
            scheme_settings.reference_lead = HRL_REFERENCE_LEAD;
            mappo = mappo.with_held_decisions(HRL_DECISION_HOLD);
        }
        Self {
            scheme,
            layout,
            env: PredatorPreyConfig::layout(layout),
            scheme_settings,
            mappo,
        }
    }

    /// Reads a TOML experiment file.
    ///
    /// # Errors
    /// A file that cannot be read, is not TOML, or has an unknown or ill-typed field (named).
    pub fn from_file(path: &Path) -> Result<Self, String> {
        Self::from_file_with(path, FileOverrides::default())
    }

    /// Reads a TOML experiment file with the scheme, layout or preset replaced (the command
    /// line's `--scheme`, `--layout`, `--preset`): the file's `[env]`, `[scheme_settings]` and
    /// `[mappo]` tables override the defaults of those.
    ///
    /// # Errors
    /// As [`from_file`](Self::from_file).
    pub fn from_file_with(path: &Path, overrides: FileOverrides) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read experiment file {}: {e}", path.display()))?;
        Self::from_toml_with(&text, overrides).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses a TOML experiment.
    ///
    /// # Errors
    /// Not TOML, or an unknown or ill-typed field (named), or settings that do not validate.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        Self::from_toml_with(text, FileOverrides::default())
    }

    /// Parses a TOML experiment with the scheme, layout or preset replaced
    /// ([`from_file_with`](Self::from_file_with)).
    ///
    /// # Errors
    /// As [`from_toml`](Self::from_toml).
    pub fn from_toml_with(text: &str, overrides: FileOverrides) -> Result<Self, String> {
        let file: ExperimentFile = toml::from_str(text).map_err(|e| e.message().to_string())?;
        let scheme = match overrides.scheme {
            Some(scheme) => scheme,
            None => parse_scheme(file.scheme.as_deref().unwrap_or("roi"))?,
        };
        let layout = match overrides.layout {
            Some(layout) => layout,
            None => parse_layout(file.layout.unwrap_or(1))?,
        };
        let preset: Preset = match overrides.preset {
            Some(preset) => preset,
            None => file
                .preset
                .as_deref()
                .unwrap_or("fast")
                .parse()
                .map_err(|e: hrl_learn::LearnError| e.to_string())?,
        };
        let base = Self::new(scheme, layout, preset);
        let env = overlay(&base.env, file.env, "env")?;
        env.validate().map_err(|e| format!("[env]: {e}"))?;
        let scheme_settings = overlay(
            &base.scheme_settings,
            file.scheme_settings,
            "scheme_settings",
        )?;
        let mappo = overlay(&base.mappo, file.mappo, "mappo")?;
        mappo.validate().map_err(|e| format!("[mappo]: {e}"))?;
        Ok(Self {
            scheme,
            layout,
            env,
            scheme_settings,
            mappo,
        })
    }

    /// This experiment's low-level settings overridden by a settings file (TOML: `backend`,
    /// `[roi]`, `[mpc]`, as the `[scheme_settings]` section of an experiment file): `[mpc]`
    /// fields replace single MPC parameters, a `[roi]` table replaces the whole ROI design,
    /// and what the file leaves out stays as it is.
    ///
    /// # Errors
    /// A file that cannot be read, is not TOML, or has an unknown or ill-typed field (named).
    pub fn scheme_settings_overridden_by(&self, path: &Path) -> Result<SchemeSettings, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read settings file {}: {e}", path.display()))?;
        let file: toml::Table =
            toml::from_str(&text).map_err(|e| format!("{}: {}", path.display(), e.message()))?;
        let mut value = toml::Value::try_from(&self.scheme_settings)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if let toml::Value::Table(table) = &mut value {
            for (key, v) in file {
                match (table.get_mut(&key), v) {
                    (Some(toml::Value::Table(mpc)), toml::Value::Table(fields)) if key == "mpc" => {
                        mpc.extend(fields);
                    }
                    (_, v) => {
                        table.insert(key, v);
                    }
                }
            }
        }
        serde_path_to_error::deserialize(value).map_err(|e| {
            let field = e.path().to_string();
            format!("{}: {field}: {}", path.display(), e.into_inner().message())
        })
    }

    /// One environment of the experiment.
    ///
    /// # Errors
    /// Settings the environment rejects.
    pub fn make_env(&self) -> Result<SchemeEnv, String> {
        SchemeEnv::new(self.scheme, self.env.clone(), self.scheme_settings.clone())
            .map_err(|e| e.to_string())
    }

    /// The experiment as checkpoint metadata (so that `eval --policy PATH` knows what it is).
    pub fn to_meta(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or(serde_json::Value::Null)
    }

    /// The experiment a checkpoint was trained on.
    ///
    /// # Errors
    /// Metadata that is not an experiment (e.g. a checkpoint of another program).
    pub fn from_meta(meta: &serde_json::Value) -> Result<Self, String> {
        serde_json::from_value(meta.clone()).map_err(|e| {
            format!(
                "the checkpoint does not say which predator–prey experiment it was trained on ({e})"
            )
        })
    }

    /// A short label, e.g. `roi-layout2`.
    pub fn label(&self) -> String {
        format!(
            "{}-layout{}",
            self.scheme.short_name(),
            u8::from(self.layout)
        )
    }
}

/// Which policy to run.
#[derive(Debug, Clone)]
pub enum PolicyChoice {
    /// The scripted pincer (ROI scheme only).
    Scripted,
    /// Uniformly random actions.
    Random,
    /// A trained policy from a checkpoint, run deterministically.
    Trained(Box<PolicySnapshot>),
}

impl PolicyChoice {
    /// `scripted`, `random`, or the path of a checkpoint directory.
    ///
    /// # Errors
    /// A path that is not a readable checkpoint.
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "scripted" => Ok(Self::Scripted),
            "random" => Ok(Self::Random),
            path => PolicySnapshot::load(Path::new(path))
                .map(|s| Self::Trained(Box::new(s)))
                .map_err(|e| {
                    format!(
                        "--policy {path}: {e} (expected scripted, random or a checkpoint directory)"
                    )
                }),
        }
    }

    /// A label for tables.
    pub fn label(&self) -> &'static str {
        match self {
            Self::Scripted => "scripted",
            Self::Random => "random",
            Self::Trained(_) => "trained",
        }
    }
}

/// A policy of any [`PolicyChoice`], as one type.
#[derive(Debug)]
pub enum AnyPolicy {
    /// Scripted.
    Scripted(ScriptedPincer),
    /// Random.
    Random(RandomPolicy),
    /// Trained.
    Trained(Box<TrainedPolicy>),
}

impl Policy for AnyPolicy {
    fn act(
        &mut self,
        agent_idx: usize,
        observation: &[f32],
        spec: &hrl_core::ActionSpec,
        rng: &mut dyn rand::RngCore,
    ) -> hrl_core::HybridAction {
        match self {
            Self::Scripted(p) => p.act(agent_idx, observation, spec, rng),
            Self::Random(p) => p.act(agent_idx, observation, spec, rng),
            Self::Trained(p) => p.act(agent_idx, observation, spec, rng),
        }
    }

    fn act_batch(
        &mut self,
        observations: &[f32],
        spec: &hrl_core::ActionSpec,
        rng: &mut dyn rand::RngCore,
        out: &mut [hrl_core::HybridAction],
    ) {
        match self {
            Self::Scripted(p) => p.act_batch(observations, spec, rng, out),
            Self::Random(p) => p.act_batch(observations, spec, rng, out),
            Self::Trained(p) => p.act_batch(observations, spec, rng, out),
        }
    }

    fn act_batch_masked(
        &mut self,
        observations: &[f32],
        available: &[bool],
        spec: &hrl_core::ActionSpec,
        rng: &mut dyn rand::RngCore,
        out: &mut [hrl_core::HybridAction],
    ) {
        match self {
            Self::Scripted(p) => p.act_batch_masked(observations, available, spec, rng, out),
            Self::Random(p) => p.act_batch_masked(observations, available, spec, rng, out),
            Self::Trained(p) => p.act_batch_masked(observations, available, spec, rng, out),
        }
    }
}

impl Experiment {
    /// Checks that `policy` can run on this experiment, and returns a maker of it.
    ///
    /// # Errors
    /// The scripted policy on another scheme than ROI, or a trained policy made for other
    /// observation or action sizes.
    pub fn policy_maker(
        &self,
        policy: &PolicyChoice,
    ) -> Result<impl Fn() -> AnyPolicy + Sync + use<>, String> {
        if matches!(policy, PolicyChoice::Scripted) && self.scheme != Scheme::Roi {
            return Err("the scripted policy picks ROI targets: use --scheme roi".into());
        }
        if let PolicyChoice::Trained(snapshot) = policy {
            let env = self.make_env()?;
            snapshot
                .check_compatible(env.observation_len(), &env.action_spec())
                .map_err(|e| e.to_string())?;
            TrainedPolicy::new(snapshot, true).map_err(|e| e.to_string())?;
        }
        let config = self.env.clone();
        let policy = policy.clone();
        Ok(move || match &policy {
            PolicyChoice::Scripted => AnyPolicy::Scripted(ScriptedPincer::new(&config)),
            PolicyChoice::Random => AnyPolicy::Random(RandomPolicy),
            PolicyChoice::Trained(snapshot) => AnyPolicy::Trained(Box::new(
                TrainedPolicy::new(snapshot, true).expect("checked above: the snapshot builds"),
            )),
        })
    }

    /// Evaluates `policy` over `episodes` episodes from `seed` (all cores); with `random_roi`
    /// the ROI radius is drawn from [5, 15] m per episode.
    ///
    /// # Errors
    /// A policy that does not fit, or an environment error.
    pub fn evaluate(
        &self,
        policy: &PolicyChoice,
        episodes: usize,
        seed: u64,
        random_roi: bool,
    ) -> Result<(EvalMetrics, Vec<EpisodeSummary>), String> {
        if episodes == 0 {
            return Err("0 evaluation episodes: expected at least 1 (nothing to measure)".into());
        }
        let mut exp = self.clone();
        if random_roi {
            exp.scheme_settings.roi =
                Box::new(RandomRadiusDisk::new(5.0, 15.0).map_err(|e| e.to_string())?);
        }
        let make_policy = exp.policy_maker(policy)?;
        evaluate(
            || SchemeEnv::new(exp.scheme, exp.env.clone(), exp.scheme_settings.clone()),
            make_policy,
            episodes,
            seed,
        )
        .map_err(|e| e.to_string())
    }

    /// Renders the episode of `seed` under `policy` into `out_dir`: an animated SVG, and a
    /// still summary as SVG and PNG; returns the paths of the animation and of the PNG.
    ///
    /// # Errors
    /// A policy that does not fit, an environment error, or files that cannot be written.
    pub fn render(
        &self,
        policy: &PolicyChoice,
        seed: u64,
        out_dir: &Path,
    ) -> Result<(PathBuf, PathBuf), String> {
        let make_policy = self.policy_maker(policy)?;
        let mut policy_impl = make_policy();
        let mut env = self.make_env()?;
        env.reset(seed);
        let mut frames = vec![env.frame(&[])];
        let summary = run_episode(&mut env, &mut policy_impl, seed, |env, actions| {
            frames.push(env.frame(actions));
        })
        .map_err(|e| e.to_string())?;
        let caught = env.env().caught().iter().filter(|c| **c).count();
        let mut record = env.env().record(format!(
            "layout {} · {} · {} policy · seed {seed} · {} steps, {caught}/{} caught",
            u8::from(self.layout),
            self.scheme.short_name(),
            policy.label(),
            summary.steps,
            self.env.n_prey
        ));
        record.frames = frames;
        std::fs::create_dir_all(out_dir)
            .map_err(|e| format!("cannot create {}: {e}", out_dir.display()))?;
        let stem = format!("{}_{}_seed{seed}", self.label(), policy.label());
        let animated = out_dir.join(format!("{stem}_episode.svg"));
        let still = out_dir.join(format!("{stem}_summary.svg"));
        let options = RenderOptions::default();
        std::fs::write(&animated, animated_svg(&record, &options))
            .map_err(|e| format!("cannot write {}: {e}", animated.display()))?;
        let summary = summary_svg(&record, &options);
        std::fs::write(&still, &summary)
            .map_err(|e| format!("cannot write {}: {e}", still.display()))?;
        let png = still.with_extension("png");
        std::fs::write(&png, svg_to_png(&summary)?)
            .map_err(|e| format!("cannot write {}: {e}", png.display()))?;
        Ok((animated, png))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiment_files_overlay_the_preset_and_name_bad_fields() {
        let exp = Experiment::from_toml(
            "scheme = \"shield\"\nlayout = 3\npreset = \"paper\"\n[mappo]\nseed = 4\ntotal_steps = 1000\n[env]\nmax_steps = 100\n",
        )
        .unwrap();
        assert_eq!(exp.scheme, Scheme::Shielding);
        assert_eq!(exp.layout, Layout::Three);
        assert_eq!(exp.mappo.seed, 4);
        assert_eq!(
            exp.mappo.actor_hidden,
            vec![512, 512, 256, 256],
            "from the paper preset"
        );
        assert_eq!(exp.env.max_steps, 100);
        assert_eq!(
            exp.env.obstacle_count(),
            PredatorPreyConfig::layout(Layout::Three).obstacle_count()
        );
        for (text, needle) in [
            ("[mappo]\ngama = 0.9\n", "mappo.gama"),
            ("[mappo]\ngamma = \"high\"\n", "mappo.gamma"),
            ("[mappo]\ngamma = 2.0\n", "gamma"),
            ("[env]\nmax_steps = -3\n", "env.max_steps"),
            ("scheme = \"greedy\"\n", "unknown scheme"),
            ("layout = 4\n", "layout 4"),
            ("colour = 1\n", "colour"),
            ("[scheme_settings.roi]\ntype = \"hexagon\"\n", "hexagon"),
            ("[scheme_settings]\naction_repeat = 0\n", "nonzero"),
            (
                "[scheme_settings]\nroi_index = \"farthest\"\n",
                "nearest_uncaught",
            ),
            ("scheme = [\n", ""),
        ] {
            let err = Experiment::from_toml(text).unwrap_err();
            assert!(err.contains(needle), "{text:?}: {err}");
        }
    }

    #[test]
    fn every_committed_config_reads_as_an_experiment_or_as_settings() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let text = std::fs::read_to_string(&path).unwrap();
                if let Err(e) = Experiment::from_toml(&text) {
                    // `eval --settings` files are a [scheme_settings] table on their own.
                    toml::from_str::<SchemeSettings>(&text).unwrap_or_else(|e2| {
                        panic!(
                            "{}: as an experiment: {e}; as settings: {e2}",
                            path.display()
                        )
                    });
                }
                n += 1;
            }
        }
        assert!(n >= 4, "found {n} configs in {}", dir.display());
        // The marllib preset's TOML form is the preset, and a file on the preset keeps its
        // `none` values (the squared value error) instead of the fast preset's defaults.
        let written = Experiment::from_file(&dir.join("marllib.toml")).unwrap();
        assert_eq!(written.mappo, MappoConfig::preset(Preset::Marllib));
        let on_preset = Experiment::from_toml("preset = \"marllib\"\n[mappo]\nseed = 2\n").unwrap();
        assert_eq!(on_preset.mappo.huber_delta, None);
        assert_eq!(
            on_preset.mappo,
            MappoConfig {
                seed: 2,
                ..MappoConfig::preset(Preset::Marllib)
            }
        );
        let held = Experiment::from_file(&dir.join("ablation_roi_repeat4.toml")).unwrap();
        assert_eq!(held.scheme_settings.action_repeat.get(), 4);
    }

    #[test]
    fn the_hrl_preset_holds_roi_decisions_and_is_its_toml_form() {
        let as_toml = |exp: &Experiment| toml::to_string(exp).unwrap();
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let preset = Experiment::new(Scheme::Roi, Layout::Three, Preset::Hrl);
        assert_eq!(preset.decision_hold(), HRL_DECISION_HOLD as u64);
        assert_eq!(preset.scheme_settings.reference_lead, HRL_REFERENCE_LEAD);
        assert!(preset.mappo.mask_indices);
        assert_eq!(
            preset.mappo,
            MappoConfig::preset(Preset::Hrl).with_held_decisions(HRL_DECISION_HOLD)
        );
        // 20 M environment steps are 5 M decisions; a `--steps` in environment steps converts.
        assert_eq!(
            preset.mappo.total_steps * preset.decision_hold(),
            20_000_000
        );
        assert_eq!(preset.decisions_for(1_000_001), 250_001);
        // Its TOML form (the file the committed runs were started from) is the preset.
        let written = Experiment::from_file_with(
            &dir.join("hrl.toml"),
            FileOverrides {
                layout: Some(Layout::Three),
                ..FileOverrides::default()
            },
        )
        .unwrap();
        assert_eq!(as_toml(&written), as_toml(&preset));
        // A file on the preset overrides single fields and keeps the held decisions.
        let on_preset =
            Experiment::from_toml("preset = \"hrl\"\nlayout = 3\n[mappo]\nseed = 5\n").unwrap();
        assert_eq!(on_preset.decision_hold(), 4);
        assert_eq!(on_preset.scheme_settings.reference_lead, HRL_REFERENCE_LEAD);
        assert_eq!(on_preset.mappo.seed, 5);
        // The baselines take the learner, not the repeat.
        let shield = Experiment::new(Scheme::Shielding, Layout::Three, Preset::Hrl);
        assert_eq!(shield.decision_hold(), 1);
        assert_eq!(shield.scheme_settings.reference_lead, 0.0);
        assert_eq!(shield.mappo, MappoConfig::preset(Preset::Hrl));
        // The command line's scheme, layout and preset replace the file's, and the file's
        // tables then apply on top of them.
        let text = "scheme = \"roi\"\nlayout = 1\npreset = \"fast\"\n[mappo]\nseed = 9\n[env]\nmax_steps = 50\n";
        let overridden = Experiment::from_toml_with(
            text,
            FileOverrides {
                scheme: Some(Scheme::Shielding),
                layout: Some(Layout::Two),
                preset: Some(Preset::Paper),
            },
        )
        .unwrap();
        assert_eq!(overridden.scheme, Scheme::Shielding);
        assert_eq!(overridden.layout, Layout::Two);
        assert_eq!(overridden.env.max_steps, 50);
        assert_eq!(
            overridden.env.n_obstacles,
            PredatorPreyConfig::layout(Layout::Two).n_obstacles
        );
        assert_eq!(
            overridden.mappo,
            MappoConfig {
                seed: 9,
                ..MappoConfig::preset(Preset::Paper)
            }
        );
    }

    #[test]
    fn settings_files_override_single_fields_and_name_bad_ones() {
        let mut exp = Experiment::from_toml(
            "[scheme_settings.roi]\ntype = \"random_radius_disk\"\nmin_radius = 6.0\nmax_radius = 6.0\n[scheme_settings.mpc]\nw_sep = 7.0\n",
        )
        .unwrap();
        let dir = std::env::temp_dir().join(format!("hrl-settings-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("mpc.toml");
        std::fs::write(&file, "[mpc]\nw_obs = 123.0\n").unwrap();
        exp.scheme_settings = exp.scheme_settings_overridden_by(&file).unwrap();
        assert_eq!(exp.scheme_settings.mpc.w_obs, 123.0);
        assert_eq!(exp.scheme_settings.mpc.w_sep, 7.0, "kept: not in the file");
        assert_eq!(
            exp.scheme_settings.roi.bounding_radius(),
            Some(6.0),
            "kept: not in the file"
        );
        for (text, needle) in [
            ("[mpc]\nw_ob = 1.0\n", "mpc.w_ob"),
            ("[mpc]\nw_obs = \"big\"\n", "mpc.w_obs"),
            ("[roi]\ntype = \"hexagon\"\n", "hexagon"),
            ("[mpc\n", "mpc.toml"),
        ] {
            std::fs::write(&file, text).unwrap();
            let err = exp.scheme_settings_overridden_by(&file).unwrap_err();
            assert!(err.contains(needle), "{text:?}: {err}");
        }
        let err = exp
            .scheme_settings_overridden_by(&dir.join("missing.toml"))
            .unwrap_err();
        assert!(err.contains("cannot read settings file"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn experiment_toml_records_the_budget_that_was_trained() {
        let out = std::env::temp_dir().join(format!("hrl-exp-budget-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let mut exp = Experiment::new(Scheme::Shielding, Layout::One, Preset::Fast);
        exp.mappo.n_envs = 2;
        exp.mappo.steps_per_update = 64;
        exp.mappo.minibatches = 2;
        exp.mappo.actor_hidden = vec![8];
        exp.mappo.critic_hidden = vec![8];
        // `--steps 0` is refused before anything is written (it used to leave a checkpoint
        // behind and fail on the missing curve).
        let err = exp.train(&out, false, Some(0)).unwrap_err();
        assert!(err.contains("0 training steps"), "{err}");
        assert!(!out.exists(), "nothing written for a refused budget");
        // The experiment says 1,000,000; this invocation trains 128 (a `--steps 128`).
        exp.mappo.total_steps = 1_000_000;
        let outcome = exp.train(&out, false, Some(128)).unwrap();
        assert_eq!(outcome.curve.last().map(|r| r.env_steps), Some(128));
        let text = std::fs::read_to_string(out.join("experiment.toml")).unwrap();
        let written = Experiment::from_toml(&text).unwrap();
        assert_eq!(written.mappo.total_steps, 128);
        assert_eq!(written.mappo.seed, exp.mappo.seed);
        // Zero evaluation episodes would report 0 % capture as if measured.
        let policy = PolicyChoice::parse(&out.join("checkpoint").to_string_lossy()).unwrap();
        let err = exp.evaluate(&policy, 0, 0, false).unwrap_err();
        assert!(err.contains("0 evaluation episodes"), "{err}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn metadata_round_trips() {
        let exp = Experiment::new(Scheme::Roi, Layout::Two, Preset::Fast);
        let back = Experiment::from_meta(&exp.to_meta()).unwrap();
        assert_eq!(back.label(), "roi-layout2");
        assert_eq!(back.env, exp.env);
        assert!(Experiment::from_meta(&serde_json::json!({"x": 1})).is_err());
    }
}

impl Experiment {
    /// Environment steps per learner step: each decision is held this long
    /// ([`SchemeSettings::action_repeat`]; 1 unless set), so the learner's counts, its curve's
    /// `env_steps` and [`MappoConfig::total_steps`] count decisions.
    pub fn decision_hold(&self) -> u64 {
        self.scheme_settings.action_repeat.get() as u64
    }

    /// The learner steps (decisions) that make `env_steps` environment steps, rounded up.
    pub fn decisions_for(&self, env_steps: u64) -> u64 {
        env_steps.div_ceil(self.decision_hold())
    }
}

/// The fonts every rasterised picture uses (`examples/assets/fonts`, DejaVu, its licence beside
/// them): bundled, so that a PNG has the same text on every machine, with fonts installed or
/// without.
const FONTS: [&[u8]; 2] = [
    include_bytes!("../assets/fonts/DejaVuSans.ttf"),
    include_bytes!("../assets/fonts/DejaVuSansMono.ttf"),
];

/// Rasterises an SVG document onto a white pixmap, its text in the bundled fonts (every
/// generic family, `sans-serif`, `serif`, `monospace`, maps to DejaVu; system fonts are not
/// consulted, so the picture does not depend on the machine).
///
/// # Errors
/// A document resvg cannot parse, or an empty image.
pub fn svg_to_pixmap(svg: &str) -> Result<resvg::tiny_skia::Pixmap, String> {
    let mut options = resvg::usvg::Options::default();
    let fonts = options.fontdb_mut();
    for font in FONTS {
        fonts.load_font_data(font.to_vec());
    }
    fonts.set_sans_serif_family("DejaVu Sans");
    fonts.set_serif_family("DejaVu Sans");
    fonts.set_cursive_family("DejaVu Sans");
    fonts.set_fantasy_family("DejaVu Sans");
    fonts.set_monospace_family("DejaVu Sans Mono");
    let tree =
        resvg::usvg::Tree::from_str(svg, &options).map_err(|e| format!("SVG to PNG: {e}"))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| "SVG to PNG: the image is empty".to_string())?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    Ok(pixmap)
}

/// Rasterises an SVG document to PNG bytes ([`svg_to_pixmap`]).
///
/// # Errors
/// A document resvg cannot parse, or an empty image.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, String> {
    svg_to_pixmap(svg)?
        .encode_png()
        .map_err(|e| format!("SVG to PNG: {e}"))
}

#[cfg(test)]
mod png_tests {
    #[test]
    fn svg_rasterises_to_a_png_of_its_size() {
        let png = super::svg_to_png(
            "<svg xmlns='http://www.w3.org/2000/svg' width='40' height='30'><circle cx='20' cy='15' r='10' fill='red'/></svg>",
        )
        .unwrap();
        assert_eq!(&png[1..4], b"PNG");
        // IHDR: width and height, big-endian, at bytes 16..24.
        assert_eq!(u32::from_be_bytes([png[16], png[17], png[18], png[19]]), 40);
        assert_eq!(u32::from_be_bytes([png[20], png[21], png[22], png[23]]), 30);
        assert!(super::svg_to_png("<svg").is_err());
    }

    /// Issue 24: text is drawn with the bundled font whatever the machine has (the generic
    /// families used to map to Arial, absent here, and the PNGs had no text at all).
    #[test]
    fn text_in_every_generic_family_is_drawn() {
        let dark = |family: &str, text: &str| {
            let svg = format!(
                "<svg xmlns='http://www.w3.org/2000/svg' width='200' height='40'>\
                 <text x='10' y='28' font-family='{family}' font-size='20'>{text}</text></svg>"
            );
            let pixmap = super::svg_to_pixmap(&svg).unwrap();
            pixmap.pixels().iter().filter(|p| p.red() < 128).count()
        };
        for family in ["sans-serif", "monospace", "serif", "Arial"] {
            let ink = dark(family, "Layout 3");
            assert!(ink > 50, "{family}: {ink} dark pixels, expected drawn text");
        }
        assert_eq!(dark("sans-serif", ""), 0);
    }
}
