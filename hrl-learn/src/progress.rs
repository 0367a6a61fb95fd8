//! A live progress bar for training: steps, steps/s, rewards, success rate, ETA.

use indicatif::{ProgressBar, ProgressStyle};

use crate::curve::CurveRow;
use crate::{MappoConfig, TrainObserver};

/// Shows training progress on the terminal (hidden when stderr is not a terminal, where it
/// prints one line every `log_every` updates instead).
#[derive(Debug)]
pub struct ProgressObserver {
    bar: ProgressBar,
    log_every: u64,
    decision_hold: u64,
}

impl ProgressObserver {
    /// A bar over `total_steps` environment steps, starting at `done_steps` (resumed runs).
    pub fn new(total_steps: u64, done_steps: u64, log_every: u64) -> Self {
        let bar = ProgressBar::new(total_steps);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {human_pos}/{human_len} steps  {per_sec}  ETA {eta}  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar.set_position(done_steps);
        bar.reset_eta();
        Self {
            bar,
            log_every: log_every.max(1),
            decision_hold: 1,
        }
    }

    /// Counts in environment steps where the learner's steps are decisions each held `hold`
    /// environment steps (the curve's `env_steps` then counts decisions): the bar, its
    /// total and the logged steps and steps/s are multiplied by `hold` (at least 1).
    #[must_use]
    pub fn with_decision_hold(mut self, hold: u64) -> Self {
        let hold = hold.max(1);
        let (pos, len) = (self.bar.position(), self.bar.length().unwrap_or(0));
        self.bar.set_length(len * hold);
        self.bar.set_position(pos * hold);
        self.bar.reset_eta();
        self.decision_hold = hold;
        self
    }

    /// Environment steps per learner step ([`with_decision_hold`](Self::with_decision_hold)).
    pub fn decision_hold(&self) -> u64 {
        self.decision_hold
    }

    /// The line logged for `row` when the bar is hidden (every `log_every` updates).
    pub fn log_line(&self, row: &CurveRow) -> String {
        format!(
            "update {} · {} env steps · {:.0} env steps/s · {}",
            row.update,
            row.env_steps * self.decision_hold,
            row.steps_per_s * self.decision_hold as f64,
            status(row)
        )
    }
}

/// Reward, success and entropy of one update, as the bar and the log show them.
fn status(row: &CurveRow) -> String {
    let index = row
        .index_entropy
        .map_or_else(String::new, |h| format!(" (index {h:.2})"));
    format!(
        "reward {} (norm. {})  success {}  entropy {:.2}{index}",
        fmt(row.mean_reward, 2),
        fmt(row.mean_normalized_reward, 3),
        fmt(row.success_rate.map(|s| 100.0 * s), 1) + "%",
        row.entropy
    )
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

impl TrainObserver for ProgressObserver {
    fn on_update(&mut self, row: &CurveRow, _config: &MappoConfig) {
        self.bar.set_position(row.env_steps * self.decision_hold);
        if self.bar.is_hidden() {
            if row.update % self.log_every == 0 {
                eprintln!("{}", self.log_line(row));
            }
        } else {
            self.bar.set_message(status(row));
        }
    }

    fn on_finish(&mut self) {
        self.bar.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A held-decision run's log counts environment steps: the curve's 2,000 decisions held
    /// 4 steps are 8,000 environment steps, its 500 decisions/s 2,000 steps/s.
    #[test]
    fn held_decisions_are_logged_in_environment_steps() {
        let mut row = crate::curve::tests::row(2, 0.5);
        row.env_steps = 2_000;
        row.steps_per_s = 500.0;
        let plain = ProgressObserver::new(10_000, 0, 1);
        assert!(
            plain
                .log_line(&row)
                .starts_with("update 2 · 2000 env steps · 500 env steps/s")
        );
        let held = ProgressObserver::new(10_000, 1_000, 1).with_decision_hold(4);
        assert_eq!(held.decision_hold(), 4);
        assert_eq!(held.bar.length(), Some(40_000));
        assert_eq!(held.bar.position(), 4_000);
        let line = held.log_line(&row);
        assert!(
            line.starts_with("update 2 · 8000 env steps · 2000 env steps/s · reward 0.50"),
            "{line}"
        );
    }
}
