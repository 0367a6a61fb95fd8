//! Training curves: one row per update, written as JSON lines, read back, summarised
//! (steps to 80 % of the final reward) and plotted (SVG).

use std::io::Write;
use std::path::Path;

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::LearnError;

/// One update of a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveRow {
    /// Updates done, this one included.
    pub update: u64,
    /// Environment steps done (over all copies).
    pub env_steps: u64,
    /// Seconds of training so far (wall clock; the only field that differs between runs).
    pub wall_time_s: f64,
    /// Episodes that ended during this update's rollout.
    pub episodes: u64,
    /// Mean return per agent of those episodes (`None` when none ended).
    pub mean_reward: Option<f64>,
    /// Mean normalised return, `(R − worst) / (best − worst)`, when the environment has bounds.
    pub mean_normalized_reward: Option<f64>,
    /// Fraction of those episodes that completed the task (predator–prey: every prey caught).
    pub success_rate: Option<f64>,
    /// Agent–agent and agent–obstacle collision events per ended episode.
    pub collisions_per_episode: Option<f64>,
    /// Mean length of those episodes.
    pub mean_episode_len: Option<f64>,
    /// Clipped-surrogate loss (mean over minibatches).
    pub policy_loss: f64,
    /// Value loss (mean over minibatches).
    pub value_loss: f64,
    /// Policy entropy (mean over minibatches).
    pub entropy: f64,
    /// The reference index's part of `entropy` (mean over minibatches; `entropy` minus this is
    /// the continuous parameters'), for actions with a discrete part. Absent in curves written
    /// before it was logged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index_entropy: Option<f64>,
    /// Approximate KL divergence from the rollout policy, `E[(r − 1) − ln r]`.
    pub approx_kl: f64,
    /// Fraction of samples whose ratio left `[1 − ε, 1 + ε]`.
    pub clip_fraction: f64,
    /// Largest `|r − 1|` on the first minibatch of the first epoch (0 up to rounding: the
    /// policy has not moved yet).
    pub first_minibatch_ratio_dev: f64,
    /// Actor gradient norm before clipping (mean over minibatches).
    pub actor_grad_norm: f64,
    /// Critic gradient norm before clipping (mean over minibatches).
    pub critic_grad_norm: f64,
    /// Environment steps per second during this update (rollout and learning).
    pub steps_per_s: f64,
    /// The continuous parameters' part of `entropy` (mean over minibatches). The per-head
    /// fields below are absent in curves written before they were logged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params_entropy: Option<f64>,
    /// `approx_kl` of the continuous parameters' own ratio.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params_approx_kl: Option<f64>,
    /// `clip_fraction` of the continuous parameters' own ratio.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params_clip_fraction: Option<f64>,
    /// `approx_kl` of the index's own ratio (actions with a discrete part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index_approx_kl: Option<f64>,
    /// `clip_fraction` of the index's own ratio (actions with a discrete part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index_clip_fraction: Option<f64>,
    /// The exact `KL(rollout policy ‖ policy)` (mean over minibatches), with a KL penalty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kl: Option<f64>,
    /// The KL penalty's weight during this update, with a KL penalty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kl_coef: Option<f64>,
    /// Fraction of the rollout's active decisions whose sampled index is the environment's
    /// [`index_hint`](hrl_core::MultiAgentEnv::index_hint) (predator–prey: the nearest prey
    /// not yet caught), for environments that give one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index_agreement: Option<f64>,
}

/// Appends `row` to the JSON-lines file at `path` and flushes it.
///
/// # Errors
/// The file cannot be written.
pub fn append_row(path: &Path, row: &CurveRow) -> Result<(), LearnError> {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| LearnError::io(path, e))?;
    let mut line = serde_json::to_string(row).map_err(|e| LearnError::io(path, e.into()))?;
    line.push('\n');
    // One write of the whole line: a crash or a full disk cuts at most this row's tail, which
    // `truncate_curve` (on resume) drops.
    file.write_all(line.as_bytes())
        .map_err(|e| LearnError::io(path, e))?;
    file.flush().map_err(|e| LearnError::io(path, e))
}

/// Reads a curve file.
///
/// # Errors
/// The file cannot be read, or a line is not a curve row (its line number is given).
pub fn read_curve(path: &Path) -> Result<Vec<CurveRow>, LearnError> {
    let text = std::fs::read_to_string(path).map_err(|e| LearnError::io(path, e))?;
    parse_rows(&text, path)
}

/// The rows of a curve file's text (`path` names it in errors).
fn parse_rows(text: &str, path: &Path) -> Result<Vec<CurveRow>, LearnError> {
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row = serde_json::from_str(line).map_err(|e| {
            LearnError::io(
                path,
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("line {}: {e}", i + 1),
                ),
            )
        })?;
        rows.push(row);
    }
    Ok(rows)
}

/// Keeps the rows of `path` up to update `last_update` (for a resumed run, which rewrites the
/// updates after its checkpoint). A missing file is left missing; a last line without its
/// newline (a row cut by a crash or a full disk while it was appended) is dropped.
///
/// # Errors
/// The file cannot be read or rewritten, or a complete line is not a curve row.
pub fn truncate_curve(path: &Path, last_update: u64) -> Result<(), LearnError> {
    if !path.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(path).map_err(|e| LearnError::io(path, e))?;
    let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
    let rows: Vec<CurveRow> = parse_rows(complete, path)?
        .into_iter()
        .filter(|r| r.update <= last_update)
        .collect();
    let mut text = String::new();
    for row in &rows {
        text.push_str(&serde_json::to_string(row).map_err(|e| LearnError::io(path, e.into()))?);
        text.push('\n');
    }
    crate::checkpoint::write_atomically(path, text.as_bytes())
}

/// A curve's y-value: the mean normalised reward, or the mean reward for environments
/// without return bounds.
pub fn reward_of(row: &CurveRow) -> Option<f64> {
    row.mean_normalized_reward.or(row.mean_reward)
}

/// The environment steps at which the reward (smoothed over a window of `window` updates)
/// first reaches `fraction` of the final reward (the mean over the last `window` updates),
/// as the paper's Table 1 reports with `fraction = 0.8`. `None` for an empty curve.
pub fn steps_to_fraction_of_final(rows: &[CurveRow], fraction: f64, window: usize) -> Option<u64> {
    let points: Vec<(u64, f64)> = rows
        .iter()
        .filter_map(|r| reward_of(r).map(|y| (r.env_steps, y)))
        .collect();
    if points.is_empty() {
        return None;
    }
    let w = window.max(1).min(points.len());
    let smoothed: Vec<(u64, f64)> = (0..points.len())
        .map(|i| {
            let lo = (i + 1).saturating_sub(w);
            let slice = &points[lo..=i];
            (
                points[i].0,
                slice.iter().map(|p| p.1).sum::<f64>() / slice.len() as f64,
            )
        })
        .collect();
    let final_value = smoothed.last().map(|p| p.1)?;
    let threshold = fraction * final_value;
    smoothed
        .iter()
        .find(|(_, y)| {
            if final_value >= 0.0 {
                *y >= threshold
            } else {
                *y <= threshold
            }
        })
        .map(|p| p.0)
}

/// Draws reward-vs-steps curves (one line per labelled series) into an SVG file.
///
/// # Errors
/// The file cannot be written.
pub fn plot_curves(
    path: &Path,
    title: &str,
    series: &[(String, Vec<CurveRow>)],
) -> Result<(), LearnError> {
    let err = |e: String| LearnError::Plot {
        path: path.to_path_buf(),
        reason: e,
    };
    let points: Vec<(String, Vec<(f64, f64)>)> = series
        .iter()
        .map(|(label, rows)| {
            (
                label.clone(),
                rows.iter()
                    .filter_map(|r| reward_of(r).map(|y| (r.env_steps as f64, y)))
                    .collect(),
            )
        })
        .collect();
    let x_max = points
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.0))
        .fold(1.0_f64, f64::max);
    let (y_min, y_max) = points
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold((0.0_f64, 1.0_f64), |(lo, hi), y| (lo.min(y), hi.max(y)));
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..x_max, y_min..y_max)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc("environment steps")
        .y_desc("normalised reward")
        .draw()
        .map_err(|e| err(e.to_string()))?;
    let palette = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (i, (label, pts)) in points.into_iter().enumerate() {
        let color = palette[i % palette.len()];
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(|e| err(e.to_string()))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    root.present().map_err(|e| err(e.to_string()))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn row(update: u64, reward: f64) -> CurveRow {
        CurveRow {
            update,
            env_steps: update * 100,
            wall_time_s: 0.0,
            episodes: 1,
            mean_reward: Some(reward),
            mean_normalized_reward: Some(reward),
            success_rate: None,
            collisions_per_episode: None,
            mean_episode_len: None,
            policy_loss: 0.0,
            value_loss: 0.0,
            entropy: 0.0,
            index_entropy: None,
            approx_kl: 0.0,
            clip_fraction: 0.0,
            first_minibatch_ratio_dev: 0.0,
            actor_grad_norm: 0.0,
            critic_grad_norm: 0.0,
            steps_per_s: 0.0,
            params_entropy: None,
            params_approx_kl: None,
            params_clip_fraction: None,
            index_approx_kl: None,
            index_clip_fraction: None,
            kl: None,
            kl_coef: None,
            index_agreement: None,
        }
    }

    #[test]
    fn steps_to_80_percent() {
        let rows: Vec<CurveRow> = (1..=10).map(|u| row(u, u as f64 / 10.0)).collect();
        // Unsmoothed: final 1.0, first ≥ 0.8 at update 8.
        assert_eq!(steps_to_fraction_of_final(&rows, 0.8, 1), Some(800));
        // Window 2: final (0.9 + 1.0) / 2 = 0.95, threshold 0.76, first at update 9 (0.75 at 8).
        assert_eq!(steps_to_fraction_of_final(&rows, 0.8, 2), Some(900));
        assert_eq!(steps_to_fraction_of_final(&[], 0.8, 2), None);
    }

    #[test]
    fn rows_round_trip_and_truncate() {
        let dir = std::env::temp_dir().join(format!("hrl-curve-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("curve.jsonl");
        let _ = std::fs::remove_file(&path);
        for u in 1..=5 {
            append_row(&path, &row(u, 0.1 * u as f64)).unwrap();
        }
        assert_eq!(read_curve(&path).unwrap().len(), 5);
        truncate_curve(&path, 3).unwrap();
        let rows = read_curve(&path).unwrap();
        assert_eq!(
            rows,
            (1..=3).map(|u| row(u, 0.1 * u as f64)).collect::<Vec<_>>()
        );
        // A row cut while it was appended (no newline yet) is dropped on truncation, as a
        // resumed run does after a crash; a complete line that is not a row is an error.
        let mut torn = std::fs::read_to_string(&path).unwrap();
        torn.push_str(&serde_json::to_string(&row(4, 0.4)).unwrap()[..20]);
        std::fs::write(&path, &torn).unwrap();
        assert!(read_curve(&path).is_err(), "the torn tail is not a row");
        truncate_curve(&path, 10).unwrap();
        assert_eq!(read_curve(&path).unwrap(), rows);
        std::fs::write(&path, "{\"update\": 1}\n").unwrap();
        let err = read_curve(&path).unwrap_err().to_string();
        assert!(err.contains("line 1"), "{err}");
        assert!(truncate_curve(&path, 10).is_err());
        plot_curves(&dir.join("c.svg"), "test", &[("a".into(), rows)]).unwrap();
        assert!(
            std::fs::read_to_string(dir.join("c.svg"))
                .unwrap()
                .contains("<svg")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
