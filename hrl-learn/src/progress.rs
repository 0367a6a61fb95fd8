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
        }
    }
}

fn fmt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

impl TrainObserver for ProgressObserver {
    fn on_update(&mut self, row: &CurveRow, _config: &MappoConfig) {
        let index = row
            .index_entropy
            .map_or_else(String::new, |h| format!(" (index {h:.2})"));
        let msg = format!(
            "reward {} (norm. {})  success {}  entropy {:.2}{index}",
            fmt(row.mean_reward, 2),
            fmt(row.mean_normalized_reward, 3),
            fmt(row.success_rate.map(|s| 100.0 * s), 1) + "%",
            row.entropy
        );
        self.bar.set_position(row.env_steps);
        if self.bar.is_hidden() {
            if row.update % self.log_every == 0 {
                eprintln!(
                    "update {} · {} steps · {:.0} steps/s · {msg}",
                    row.update, row.env_steps, row.steps_per_s
                );
            }
        } else {
            self.bar.set_message(msg);
        }
    }

    fn on_finish(&mut self) {
        self.bar.finish();
    }
}
