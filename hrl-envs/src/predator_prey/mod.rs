//! The paper's predator–prey benchmark (see the crate docs and `docs/predator_prey.md`).

mod config;
mod env;
mod eval;
mod observation;
mod prey;
pub mod record;
pub mod render;
mod schemes;
mod scripted;

pub use config::{Layout, PredatorPreyConfig, PreyGridCenter};
pub use env::PredatorPrey;
pub use eval::{EpisodeSummary, EvalMetrics, evaluate, run_episode};
pub use observation::ObservationLayout;
pub use prey::{PreyDecision, PreyGrid, path_is_safe, prey_action};
pub use schemes::{
    EndToEndEnv, RandomRadiusDisk, RoiEnv, RoiIndex, Scheme, SchemeEnv, SchemeSettings,
    ShieldingEnv,
};
pub use scripted::ScriptedPincer;
