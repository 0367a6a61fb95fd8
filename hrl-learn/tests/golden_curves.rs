//! The speed-ups of the rollout and the update must not move a single bit of a run (issue 21):
//! two updates of the predator–prey ROI scheme under three learners (the fast preset; MARLlib's
//! switches, which exercise the Gaussian heads, the KL penalty and the teammates' actions in the
//! critic; held decisions with masked indices, as the `hrl` preset) must give exactly the curve
//! rows committed in `tests/golden/`, every field but the wall-clock ones, compared as the JSON
//! text (serde_json writes the shortest string that reads back as the same `f64`).
//!
//! libtorch picks its CPU kernels by the instruction set (ATen's `AVX2` / `AVX512` dispatch,
//! MKL's code paths), and the two round differently in the last bits, so there is one set of
//! files per class: `tests/golden/` for x86-64 with AVX2 and without AVX-512 (written on the
//! project's AMD EPYC VMs by the code before the speed-ups, 2026-12-21, b2a7a56), and
//! `tests/golden/avx512/` for CPUs with AVX-512 (written on an Intel Xeon VM, 2026-12-22, by
//! 49e500d, whose curves on the AVX2 machines are b2a7a56's to the bit), and
//! `tests/golden/avx512-amd/` for AMD CPUs with AVX-512, whose MKL code paths round differently
//! again (written on an AMD EPYC Zen 5 VM, 2026-12-25, by 16b30b2). On any other CPU the
//! curves may differ in the last bits without anything being wrong, and the failure message
//! says so.
//! A change that is *meant* to move results rewrites them with
//! `HRL_BLESS_GOLDEN=1 cargo test -p hrl-learn --test golden_curves`, and its commit says which
//! committed results it moves.

mod common;

use std::path::PathBuf;

use common::comparable;
use hrl_envs::predator_prey::{Layout, PredatorPreyConfig, Scheme, SchemeEnv, SchemeSettings};
use hrl_learn::{DeviceChoice, LearnError, Mappo, MappoConfig, ParamDist, Preset};

fn make_env(settings: SchemeSettings) -> impl Fn(usize) -> Result<SchemeEnv, LearnError> {
    move |_| {
        SchemeEnv::new(
            Scheme::Roi,
            PredatorPreyConfig::layout(Layout::Two),
            settings.clone(),
        )
        .map_err(|e| LearnError::InvalidConfig(e.to_string()))
    }
}

/// Small enough for the debug test run: 8 copies, 400 decisions per update, 32-unit nets;
/// one libtorch thread in the rollout and in the update (libtorch's default depends on the
/// process: its thread settings are per thread and global at once, so tests running side by
/// side in one process would move each other's updates in the last bits).
fn small(config: MappoConfig) -> MappoConfig {
    MappoConfig {
        rollout_torch_threads: 1,
        learn_torch_threads: 1,
        n_envs: 8,
        steps_per_update: 400,
        total_steps: 800,
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        seed: 11,
        device: DeviceChoice::Cpu,
        ..config
    }
}

/// The golden files of this CPU's class (see the module docs).
fn golden_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f") {
        return dir.join(if amd() { "avx512-amd" } else { "avx512" });
    }
    dir
}

/// Whether the CPU is AMD's (`/proc/cpuinfo`'s vendor; elsewhere taken as not).
#[cfg(target_arch = "x86_64")]
fn amd() -> bool {
    std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|info| {
        info.lines()
            .find(|l| l.starts_with("vendor_id"))
            .is_some_and(|l| l.contains("AuthenticAMD"))
    })
}

fn check(name: &str, config: MappoConfig, settings: SchemeSettings) {
    let mut learner = Mappo::new(config, make_env(settings), serde_json::Value::Null)
        .expect("the learner builds");
    let rows = [
        learner.update().expect("update 1"),
        learner.update().expect("update 2"),
    ];
    let got = serde_json::to_string_pretty(&comparable(&rows)).expect("rows serialise") + "\n";
    let path = golden_dir().join(format!("{name}.json"));
    if std::env::var_os("HRL_BLESS_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().expect("a parent")).expect("golden folder");
        std::fs::write(&path, &got).expect("golden written");
        return;
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (write it with HRL_BLESS_GOLDEN=1)", path.display()));
    if got != want {
        let line = got
            .lines()
            .zip(want.lines())
            .position(|(g, w)| g != w)
            .unwrap_or(0);
        panic!(
            "{name}: the curve moved from {} (first difference at line {}: got `{}`, committed \
             `{}`). These files are for x86-64 {}; on another CPU class libtorch's \
             kernels may round differently; otherwise a change altered the run.",
            path.display(),
            line + 1,
            got.lines().nth(line).unwrap_or("").trim(),
            want.lines().nth(line).unwrap_or("").trim(),
            if path.ends_with(format!("avx512/{name}.json")) {
                "with AVX-512"
            } else {
                "with AVX2 and without AVX-512"
            },
        );
    }
}

#[test]
fn the_fast_preset_gives_the_committed_curve() {
    check(
        "fast_roi_layout2",
        small(MappoConfig::preset(Preset::Fast)),
        SchemeSettings::default(),
    );
}

#[test]
fn marllib_switches_give_the_committed_curve() {
    let config = small(MappoConfig {
        minibatches: 1,
        ..MappoConfig::preset(Preset::Marllib)
    });
    assert_eq!(config.param_dist, ParamDist::ClippedGaussian);
    assert!(config.kl_coef > 0.0 && config.critic_teammate_actions);
    check("marllib_roi_layout2", config, SchemeSettings::default());
}

#[test]
fn held_decisions_with_masked_indices_give_the_committed_curve() {
    let settings = SchemeSettings {
        action_repeat: std::num::NonZeroUsize::new(4).expect("4 > 0"),
        reference_lead: 4.0,
        ..SchemeSettings::default()
    };
    let config = small(MappoConfig {
        mask_indices: true,
        index_draw_hold: 2,
        ..MappoConfig::preset(Preset::Hrl)
    });
    check("hrl_roi_layout2", config, settings);
}
