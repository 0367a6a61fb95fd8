//! The episode, per agent, in pixels: what both pictures are drawn from.

use super::super::record::{EpisodeRecord, Frame};
use super::RenderOptions;
use super::canvas::Canvas;
use super::style::{predator_colour, prey_colour};
use super::svg::push_rounded;

/// One predator, per frame, in pixels.
pub(super) struct PredatorTrack {
    pub(super) position: Vec<[f64; 2]>,
    /// Cumulative path length along `position` \[px\].
    pub(super) arc: Vec<f64>,
    pub(super) target: Vec<Option<[f64; 2]>>,
    /// ROI centre and radius \[px\].
    pub(super) roi: Vec<Option<([f64; 2], f64)>>,
    pub(super) collided: Vec<bool>,
}

/// One prey, per frame, in pixels.
pub(super) struct PreyTrack {
    pub(super) position: Vec<[f64; 2]>,
    pub(super) arc: Vec<f64>,
    pub(super) caught: Vec<bool>,
}

impl PreyTrack {
    /// The first frame at which the prey is caught.
    pub(super) fn capture(&self) -> Option<usize> {
        self.caught.iter().position(|&c| c)
    }
}

/// The episode as both pictures draw it: the canvas, the step of every frame, every agent's
/// track in pixels, and the sizes and timing shared by the elements.
pub(super) struct PixelEpisode {
    pub(super) canvas: Canvas,
    pub(super) steps: Vec<usize>,
    pub(super) predators: Vec<PredatorTrack>,
    pub(super) prey: Vec<PreyTrack>,
    /// Agent body radius \[px\].
    pub(super) body: f64,
    /// Capture radius \[px\].
    pub(super) capture: f64,
    /// `dur`, `calcMode` and `repeatCount` of every `<animate>`.
    pub(super) timing: String,
}

/// Per frame, `get(frame)`, with gaps (an agent missing from a frame) filled by the previous value
/// (or the first one, before it appears).
fn column<T: Copy>(frames: &[Frame], get: impl Fn(&Frame) -> Option<T>) -> Option<Vec<T>> {
    let raw: Vec<Option<T>> = frames.iter().map(get).collect();
    filled(&raw)
}

/// `raw` with every `None` replaced by the previous `Some` (or the first one); `None` if all are.
pub(super) fn filled<T: Copy>(raw: &[Option<T>]) -> Option<Vec<T>> {
    let mut last = raw.iter().flatten().next().copied()?;
    Some(
        raw.iter()
            .map(|v| {
                if let Some(v) = v {
                    last = *v;
                }
                last
            })
            .collect(),
    )
}

fn arc_lengths(points: &[[f64; 2]]) -> Vec<f64> {
    let mut total = 0.0;
    let mut arc = Vec::with_capacity(points.len());
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            total += distance(points[k - 1], *p);
        }
        arc.push(total);
    }
    arc
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl PixelEpisode {
    pub(super) fn new(record: &EpisodeRecord, options: &RenderOptions) -> Self {
        let canvas = Canvas::new(record, options);
        let frames = &record.frames;
        let steps = frames.iter().map(|f| f.step).collect();
        let n_predators = frames.iter().map(|f| f.predators.len()).max().unwrap_or(0);
        let n_prey = frames.iter().map(|f| f.prey.len()).max().unwrap_or(0);

        let predators = (0..n_predators)
            .map(|i| {
                let position: Vec<[f64; 2]> = column(frames, |f| {
                    f.predators.get(i).map(|p| canvas.point(p.position))
                })
                .unwrap_or_default();
                PredatorTrack {
                    arc: arc_lengths(&position),
                    position,
                    target: frames
                        .iter()
                        .map(|f| {
                            let p = f.predators.get(i)?;
                            p.target.map(|t| canvas.point(t))
                        })
                        .collect(),
                    roi: frames
                        .iter()
                        .map(|f| {
                            let p = f.predators.get(i)?;
                            p.roi.map(|(c, r)| (canvas.point(c), canvas.length(r)))
                        })
                        .collect(),
                    collided: frames
                        .iter()
                        .map(|f| f.predators.get(i).is_some_and(|p| p.collided))
                        .collect(),
                }
            })
            .collect();

        let prey = (0..n_prey)
            .map(|j| {
                let position: Vec<[f64; 2]> =
                    column(frames, |f| f.prey.get(j).map(|q| canvas.point(q.position)))
                        .unwrap_or_default();
                PreyTrack {
                    arc: arc_lengths(&position),
                    position,
                    caught: frames
                        .iter()
                        .map(|f| f.prey.get(j).is_some_and(|q| q.caught))
                        .collect(),
                }
            })
            .collect();

        let seconds = if options.seconds_per_step.is_finite() {
            options.seconds_per_step.clamp(0.001, 3600.0)
        } else {
            RenderOptions::default().seconds_per_step
        };
        let duration = (seconds * frames.len() as f64).max(0.001);
        let mut timing = String::from(" dur=\"");
        push_rounded(&mut timing, duration, 3);
        timing.push_str("s\" calcMode=\"discrete\" repeatCount=\"indefinite\"");

        Self {
            body: canvas.length(record.body_radius),
            capture: canvas.length(record.capture_radius),
            canvas,
            steps,
            predators,
            prey,
            timing,
        }
    }

    pub(super) fn frames(&self) -> usize {
        self.steps.len()
    }

    /// Every agent's colour and full path: predators first, then prey.
    pub(super) fn agent_paths(&self) -> impl Iterator<Item = (&'static str, &[[f64; 2]])> + '_ {
        let predators = self
            .predators
            .iter()
            .enumerate()
            .map(|(i, p)| (predator_colour(i), p.position.as_slice()));
        let prey = self
            .prey
            .iter()
            .enumerate()
            .map(|(j, q)| (prey_colour(j), q.position.as_slice()));
        predators.chain(prey)
    }
}
