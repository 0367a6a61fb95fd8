//! What the integration tests share: the small environment they train on, temporary folders,
//! curves without their wall-clock fields.

// Each test binary uses its own subset.
#![allow(dead_code)]

use std::path::PathBuf;

use hrl_core::testing::Waypoints;
use hrl_core::{AccelerationBox, Hierarchical, PassThrough};
use hrl_learn::{CurveRow, LearnError};

/// Two waypoint-seeking agents, accelerations applied as they are.
pub type Env = Hierarchical<Waypoints, AccelerationBox, PassThrough>;

/// The environment of copy `_`, as `Mappo::new` asks for one.
pub fn make_env(_: usize) -> Result<Env, LearnError> {
    Ok(Hierarchical::new(
        Waypoints::new(2),
        AccelerationBox,
        |_| PassThrough::default(),
    ))
}

/// An empty folder under the system's temporary folder, unique to this process.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("hrl-learn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The rows without the wall-clock fields.
pub fn comparable(rows: &[CurveRow]) -> Vec<CurveRow> {
    rows.iter()
        .map(|r| CurveRow {
            wall_time_s: 0.0,
            steps_per_s: 0.0,
            ..r.clone()
        })
        .collect()
}
