//! Rendering of a recorded predator–prey episode ([`EpisodeRecord`]) as SVG text.
//!
//! * [`animated_svg`]: the whole episode as one self-contained SVG animated with SMIL
//!   (`<animate calcMode="discrete">`, one element per animated attribute and agent, looping
//!   forever), in the spirit of the paper's Fig. 4: world boundary, obstacles, predators with their
//!   capture rings, prey (hollow, grey and crossed out once caught), each predator's current
//!   target and ROI disk, a moving trail of the last [`RenderOptions::trail_steps`] steps over the
//!   faint full path of every agent, a yellow flash of a colliding predator and a step counter.
//! * [`summary_svg`]: a static picture of the whole episode: trails fading from light to dark along
//!   time, start and final positions, captures and collisions.
//! * [`frame_svg`]: a static picture of one frame, as the animation shows it at that step (useful
//!   for stills, GIF frames, and for viewers without SMIL support).
//!
//! The world is centred at the origin with y pointing up; the pictures flip y. Coordinates are
//! written in pixels, rounded to two decimals. Non-finite numbers never reach the SVG text: NaN
//! coordinates are drawn at the origin and every coordinate is clamped to the drawn square around
//! the world disk. Only `std` is used: the SVG is written by hand.

use std::fmt::Write as _;

use super::record::{EpisodeRecord, Frame};

/// Options shared by the renderers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Side of the square in which the world is drawn, in pixels: the width of the image. A title
    /// line above and a legend line below add to the height (default 640; clamped to 64–8192).
    pub pixels: u32,
    /// Seconds of animation per recorded step (default 0.1; clamped to 0.001–3600, and a
    /// non-finite value falls back to the default).
    pub seconds_per_step: f64,
    /// Length of the moving trail behind each agent in the animation, in steps; 0 draws none
    /// (default 20). The static pictures always draw the full trails.
    pub trail_steps: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            pixels: 640,
            seconds_per_step: 0.1,
            trail_steps: 20,
        }
    }
}

/// The whole episode as a self-contained SVG animated with SMIL.
///
/// Each frame lasts `options.seconds_per_step`; the animation (`dur` = frames × seconds per step)
/// loops forever. A viewer without SMIL shows the first frame. A record without frames gives the
/// world, the obstacles and a "no frames" note.
#[must_use]
pub fn animated_svg(record: &EpisodeRecord, options: &RenderOptions) -> String {
    let scene = Scene::new(record, options);
    scene.episode(record, options, Mode::Animated)
}

/// One frame of the episode as a static SVG: what [`animated_svg`] shows at that frame, with the
/// trail of the last `options.trail_steps` steps.
///
/// `frame` is an index into `record.frames` (not a step number); past the end, the last frame is
/// drawn. A record without frames gives the world, the obstacles and a "no frames" note.
#[must_use]
pub fn frame_svg(record: &EpisodeRecord, options: &RenderOptions, frame: usize) -> String {
    let scene = Scene::new(record, options);
    let frame = frame.min(scene.frames().saturating_sub(1));
    scene.episode(record, options, Mode::Still(frame))
}

/// A static SVG of the whole episode.
///
/// It shows the world and the obstacles, the full trail of every agent (one polyline per agent,
/// overdrawn in pieces that darken along time), start markers (triangles), final positions,
/// caught prey crossed out at the capture position with the capture step, collision markers, a
/// one-line statistics note, the title and a one-line legend.
#[must_use]
pub fn summary_svg(record: &EpisodeRecord, options: &RenderOptions) -> String {
    let scene = Scene::new(record, options);
    scene.summary(record)
}

// ---------------------------------------------------------------------------------------------
// Style.

const PREDATOR_COLOURS: [&str; 5] = ["#d62728", "#ff7f0e", "#8c564b", "#e377c2", "#9467bd"];
const PREY_COLOURS: [&str; 4] = ["#2ca02c", "#1b7837", "#66a61e", "#00796b"];
const PREDATOR_STROKE: &str = "#3a0d0d";
const PREY_STROKE: &str = "#0f3d0f";
const CAUGHT_GREY: &str = "#8a8a8a";
const CROSS_COLOUR: &str = "#333333";
const COLLISION_COLOUR: &str = "#ffd400";
const OBSTACLE_FILL: &str = "#a0a0a0";
const OBSTACLE_STROKE: &str = "#6a6a6a";
const WORLD_FILL: &str = "#f7f7f2";
const WORLD_STROKE: &str = "#333333";
const TEXT_COLOUR: &str = "#222222";

/// Room around the world disk, as a fraction of its radius.
const MARGIN: f64 = 0.06;
/// Pieces a summary trail is overdrawn in, darkening along time.
const FADE_PIECES: usize = 12;

fn predator_colour(i: usize) -> &'static str {
    PREDATOR_COLOURS[i % PREDATOR_COLOURS.len()]
}

fn prey_colour(j: usize) -> &'static str {
    PREY_COLOURS[j % PREY_COLOURS.len()]
}

// ---------------------------------------------------------------------------------------------
// Geometry: world metres to image pixels.

/// Where things go in the image.
struct Layout {
    width: f64,
    height: f64,
    /// y of the top edge of the square the world is drawn in.
    top: f64,
    /// Side of that square.
    side: f64,
    /// Base font size.
    font: f64,
    /// Pixels per metre.
    scale: f64,
    /// The world origin in pixels.
    origin: [f64; 2],
    /// Coordinates are clamped to ±`limit` metres.
    limit: f64,
    /// The world radius used (the record's, or a fallback if it is not a positive number).
    radius: f64,
}

impl Layout {
    fn new(record: &EpisodeRecord, options: &RenderOptions) -> Self {
        let side = f64::from(options.pixels.clamp(64, 8192));
        let radius = world_radius(record);
        let limit = radius * (1.0 + MARGIN);
        let font = side / 40.0;
        let top = 2.0 * font;
        let bottom = 2.0 * font;
        Self {
            width: side,
            height: top + side + bottom,
            top,
            side,
            font,
            scale: side / (2.0 * limit),
            origin: [side / 2.0, top + side / 2.0],
            limit,
            radius,
        }
    }

    /// A world coordinate, made finite and clamped to the drawn square.
    fn coordinate(&self, v: f64) -> f64 {
        if v.is_nan() {
            0.0
        } else {
            v.clamp(-self.limit, self.limit)
        }
    }

    /// A world point in pixels, rounded to the 0.01 px written out.
    fn point(&self, p: [f64; 2]) -> [f64; 2] {
        [
            round2(self.origin[0] + self.coordinate(p[0]) * self.scale),
            round2(self.origin[1] - self.coordinate(p[1]) * self.scale),
        ]
    }

    /// A world length (radius) in pixels: NaN and negatives give 0.
    fn length(&self, r: f64) -> f64 {
        if r.is_nan() {
            0.0
        } else {
            round2(r.clamp(0.0, 2.0 * self.limit) * self.scale)
        }
    }
}

/// The record's world radius if it is a positive finite number, otherwise the extent of the finite
/// data (or 1 m if there is none).
fn world_radius(record: &EpisodeRecord) -> f64 {
    let r = record.world_radius;
    if r.is_finite() && r > 0.0 {
        return r.min(1e12);
    }
    let mut extent = 0.0_f64;
    let mut see = |p: [f64; 2], pad: f64| {
        for v in p {
            let e = v.abs() + if pad.is_finite() { pad.abs() } else { 0.0 };
            if e.is_finite() {
                extent = extent.max(e);
            }
        }
    };
    for o in &record.obstacles {
        see(o.center, o.radius);
    }
    for frame in &record.frames {
        for p in &frame.predators {
            see(p.position, 0.0);
        }
        for q in &frame.prey {
            see(q.position, 0.0);
        }
    }
    if extent > 0.0 {
        (extent * 1.05).min(1e12)
    } else {
        1.0
    }
}

fn round2(v: f64) -> f64 {
    if v.is_finite() {
        (v * 100.0).round() / 100.0
    } else {
        0.0
    }
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

// ---------------------------------------------------------------------------------------------
// The episode, per agent, in pixels.

struct PredatorTrack {
    position: Vec<[f64; 2]>,
    /// Cumulative path length along `position` \[px\].
    arc: Vec<f64>,
    target: Vec<Option<[f64; 2]>>,
    /// ROI centre and radius \[px\].
    roi: Vec<Option<([f64; 2], f64)>>,
    collided: Vec<bool>,
}

struct PreyTrack {
    position: Vec<[f64; 2]>,
    arc: Vec<f64>,
    caught: Vec<bool>,
}

impl PreyTrack {
    /// The first frame at which the prey is caught.
    fn capture(&self) -> Option<usize> {
        self.caught.iter().position(|&c| c)
    }
}

struct Scene {
    layout: Layout,
    steps: Vec<usize>,
    predators: Vec<PredatorTrack>,
    prey: Vec<PreyTrack>,
    /// Agent body radius \[px\].
    body: f64,
    /// Capture radius \[px\].
    capture: f64,
    /// `dur`, `calcMode` and `repeatCount` of every `<animate>`.
    timing: String,
}

/// Per frame, `get(frame)`, with gaps (an agent missing from a frame) filled by the previous value
/// (or the first one, before it appears).
fn column<T: Copy>(frames: &[Frame], get: impl Fn(&Frame) -> Option<T>) -> Option<Vec<T>> {
    let raw: Vec<Option<T>> = frames.iter().map(get).collect();
    filled(&raw)
}

/// `raw` with every `None` replaced by the previous `Some` (or the first one); `None` if all are.
fn filled<T: Copy>(raw: &[Option<T>]) -> Option<Vec<T>> {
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

impl Scene {
    fn new(record: &EpisodeRecord, options: &RenderOptions) -> Self {
        let layout = Layout::new(record, options);
        let frames = &record.frames;
        let steps = frames.iter().map(|f| f.step).collect();
        let n_predators = frames.iter().map(|f| f.predators.len()).max().unwrap_or(0);
        let n_prey = frames.iter().map(|f| f.prey.len()).max().unwrap_or(0);

        let predators = (0..n_predators)
            .map(|i| {
                let position: Vec<[f64; 2]> = column(frames, |f| {
                    f.predators.get(i).map(|p| layout.point(p.position))
                })
                .unwrap_or_default();
                PredatorTrack {
                    arc: arc_lengths(&position),
                    position,
                    target: frames
                        .iter()
                        .map(|f| {
                            let p = f.predators.get(i)?;
                            p.target.map(|t| layout.point(t))
                        })
                        .collect(),
                    roi: frames
                        .iter()
                        .map(|f| {
                            let p = f.predators.get(i)?;
                            p.roi.map(|(c, r)| (layout.point(c), layout.length(r)))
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
                    column(frames, |f| f.prey.get(j).map(|q| layout.point(q.position)))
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
            body: layout.length(record.body_radius),
            capture: layout.length(record.capture_radius),
            layout,
            steps,
            predators,
            prey,
            timing,
        }
    }

    fn frames(&self) -> usize {
        self.steps.len()
    }

    // -----------------------------------------------------------------------------------------
    // The animation (and its stills).

    fn episode(&self, record: &EpisodeRecord, options: &RenderOptions, mode: Mode) -> String {
        let n = self.frames();
        let mut out =
            String::with_capacity(4096 + n * (self.predators.len() + self.prey.len()) * 64);
        self.open(&mut out, &record.title);
        self.obstacles(&mut out, record);
        if n == 0 {
            self.no_frames(&mut out);
        } else {
            let base = mode.base();
            self.paths(&mut out);
            if options.trail_steps > 0 {
                self.trail_windows(&mut out, options.trail_steps, mode);
            }
            self.rois(&mut out, mode);
            for (j, prey) in self.prey.iter().enumerate() {
                self.animated_prey(&mut out, j, prey, mode);
            }
            for (i, predator) in self.predators.iter().enumerate() {
                self.animated_predator(&mut out, i, predator, mode);
            }
            self.targets(&mut out, mode);
            self.step_counter(&mut out, mode, base);
        }
        self.legend(
            &mut out,
            &[
                (Icon::Predator, "predator"),
                (Icon::Prey, "prey"),
                (Icon::Caught, "caught"),
                (Icon::Obstacle, "obstacle"),
                (Icon::Roi, "ROI"),
                (Icon::Target, "target"),
                (Icon::Collision, "collision"),
            ],
        );
        out.push_str("</svg>\n");
        out
    }

    /// The faint full path of every agent.
    fn paths(&self, out: &mut String) {
        out.push_str("<g fill=\"none\" stroke-width=\"1\" stroke-opacity=\"0.25\" stroke-linejoin=\"round\">");
        for (colour, points) in self.agent_paths() {
            out.push_str("<polyline class=\"path\"");
            str_attr(out, "stroke", colour);
            out.push_str(" points=\"");
            push_points(out, points);
            out.push_str("\"/>");
        }
        out.push_str("</g>\n");
    }

    /// Every agent's colour and full path: predators first, then prey.
    fn agent_paths(&self) -> impl Iterator<Item = (&'static str, &[[f64; 2]])> + '_ {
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

    /// The trail of the last `steps` steps of every agent: the full path, dashed so that only the
    /// stretch between frame `f − steps` and frame `f` shows (an animated `stroke-dasharray`).
    fn trail_windows(&self, out: &mut String, steps: usize, mode: Mode) {
        let n = self.frames();
        let dashes = |out: &mut String, arc: &[f64], f: usize| {
            let start = arc[f.saturating_sub(steps)];
            let end = arc[f];
            let total = arc[n - 1];
            out.push_str("0,");
            push_num(out, start);
            out.push(',');
            push_num(out, end - start);
            out.push(',');
            push_num(out, total + 1.0);
        };
        out.push_str(
            "<g fill=\"none\" stroke-width=\"2\" stroke-opacity=\"0.7\" stroke-linejoin=\"round\">",
        );
        let tracks = self
            .predators
            .iter()
            .enumerate()
            .map(|(i, p)| (predator_colour(i), &p.position, &p.arc))
            .chain(
                self.prey
                    .iter()
                    .enumerate()
                    .map(|(j, q)| (prey_colour(j), &q.position, &q.arc)),
            );
        for (colour, points, arc) in tracks {
            out.push_str("<polyline class=\"trail\"");
            str_attr(out, "stroke", colour);
            out.push_str(" stroke-dasharray=\"");
            dashes(out, arc, mode.base());
            out.push_str("\" points=\"");
            push_points(out, points);
            out.push('"');
            if mode.animated() {
                out.push('>');
                self.animate(out, "stroke-dasharray", |out, f| dashes(out, arc, f));
                out.push_str("</polyline>");
            } else {
                out.push_str("/>");
            }
        }
        out.push_str("</g>\n");
    }

    /// The ROI disk of every predator that has one in some frame, hidden where it has none.
    fn rois(&self, out: &mut String, mode: Mode) {
        let base = mode.base();
        for (i, predator) in self.predators.iter().enumerate() {
            let Some(roi) = filled(&predator.roi) else {
                continue;
            };
            let colour = predator_colour(i);
            out.push_str("<circle class=\"roi\"");
            num_attr(out, "cx", roi[base].0[0]);
            num_attr(out, "cy", roi[base].0[1]);
            num_attr(out, "r", roi[base].1);
            str_attr(out, "fill", colour);
            str_attr(out, "stroke", colour);
            out.push_str(
                " fill-opacity=\"0.12\" stroke-opacity=\"0.7\" stroke-width=\"1.2\" stroke-dasharray=\"6,4\"",
            );
            num_attr(out, "opacity", visible(predator.roi[base].is_some()));
            if mode.animated() {
                out.push('>');
                self.animate(out, "cx", |out, f| push_num(out, roi[f].0[0]));
                self.animate(out, "cy", |out, f| push_num(out, roi[f].0[1]));
                self.animate(out, "r", |out, f| push_num(out, roi[f].1));
                self.animate(out, "opacity", |out, f| {
                    push_flag(out, predator.roi[f].is_some());
                });
                out.push_str("</circle>\n");
            } else {
                out.push_str("/>\n");
            }
        }
    }

    /// One prey: a disk, hollow and grey once caught, and a cross at the capture position.
    fn animated_prey(&self, out: &mut String, j: usize, prey: &PreyTrack, mode: Mode) {
        let base = mode.base();
        let colour = prey_colour(j);
        let fill = |caught: bool| if caught { "none" } else { colour };
        let stroke = |caught: bool| if caught { CAUGHT_GREY } else { PREY_STROKE };
        out.push_str("<circle class=\"prey\"");
        num_attr(out, "cx", prey.position[base][0]);
        num_attr(out, "cy", prey.position[base][1]);
        num_attr(out, "r", self.body);
        str_attr(out, "fill", fill(prey.caught[base]));
        str_attr(out, "stroke", stroke(prey.caught[base]));
        out.push_str(" stroke-width=\"1.5\"");
        if mode.animated() {
            out.push('>');
            self.animate(out, "cx", |out, f| push_num(out, prey.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, prey.position[f][1]));
            if prey.capture().is_some() {
                self.animate(out, "fill", |out, f| out.push_str(fill(prey.caught[f])));
                self.animate(out, "stroke", |out, f| out.push_str(stroke(prey.caught[f])));
            }
            out.push_str("</circle>\n");
        } else {
            out.push_str("/>\n");
        }
        if let Some(c) = prey.capture() {
            self.cross(out, prey.position[c], self.cross_half(), prey.caught[base]);
            if mode.animated() {
                out.push('>');
                self.animate(out, "opacity", |out, f| push_flag(out, prey.caught[f]));
                out.push_str("</path>\n");
            } else {
                out.push_str("/>\n");
            }
        }
    }

    /// One predator: its capture ring and its body, which flashes yellow on collisions.
    fn animated_predator(&self, out: &mut String, i: usize, predator: &PredatorTrack, mode: Mode) {
        let base = mode.base();
        let colour = predator_colour(i);
        let fill = |collided: bool| if collided { COLLISION_COLOUR } else { colour };
        out.push_str("<circle class=\"capture\"");
        num_attr(out, "cx", predator.position[base][0]);
        num_attr(out, "cy", predator.position[base][1]);
        num_attr(out, "r", self.capture);
        str_attr(out, "stroke", colour);
        out.push_str(
            " fill=\"none\" stroke-width=\"1\" stroke-opacity=\"0.8\" stroke-dasharray=\"3,2\"",
        );
        if mode.animated() {
            out.push('>');
            self.animate(out, "cx", |out, f| push_num(out, predator.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, predator.position[f][1]));
            out.push_str("</circle>\n");
        } else {
            out.push_str("/>\n");
        }
        out.push_str("<circle class=\"predator\"");
        num_attr(out, "cx", predator.position[base][0]);
        num_attr(out, "cy", predator.position[base][1]);
        num_attr(out, "r", self.body);
        str_attr(out, "fill", fill(predator.collided[base]));
        str_attr(out, "stroke", PREDATOR_STROKE);
        out.push_str(" stroke-width=\"2\"");
        if mode.animated() {
            out.push('>');
            self.animate(out, "cx", |out, f| push_num(out, predator.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, predator.position[f][1]));
            if predator.collided.iter().any(|&c| c) {
                self.animate(out, "fill", |out, f| {
                    out.push_str(fill(predator.collided[f]));
                });
            }
            out.push_str("</circle>\n");
        } else {
            out.push_str("/>\n");
        }
    }

    /// The current target of every predator that has one in some frame: a small square.
    fn targets(&self, out: &mut String, mode: Mode) {
        let base = mode.base();
        let half = self.target_half();
        for (i, predator) in self.predators.iter().enumerate() {
            let Some(target) = filled(&predator.target) else {
                continue;
            };
            let colour = predator_colour(i);
            out.push_str("<rect class=\"target\"");
            num_attr(out, "x", target[base][0] - half);
            num_attr(out, "y", target[base][1] - half);
            num_attr(out, "width", 2.0 * half);
            num_attr(out, "height", 2.0 * half);
            str_attr(out, "fill", colour);
            str_attr(out, "stroke", PREDATOR_STROKE);
            out.push_str(" fill-opacity=\"0.6\" stroke-width=\"1.5\"");
            num_attr(out, "opacity", visible(predator.target[base].is_some()));
            if mode.animated() {
                out.push('>');
                self.animate(out, "x", |out, f| push_num(out, target[f][0] - half));
                self.animate(out, "y", |out, f| push_num(out, target[f][1] - half));
                self.animate(out, "opacity", |out, f| {
                    push_flag(out, predator.target[f].is_some());
                });
                out.push_str("</rect>\n");
            } else {
                out.push_str("/>\n");
            }
        }
    }

    /// "step k / last" in the top-left corner. Animated, each digit place is a set of digit glyphs
    /// of which the one showing the current digit is visible (opacity with `keyTimes` at changes).
    fn step_counter(&self, out: &mut String, mode: Mode, base: usize) {
        let n = self.frames();
        let size = self.layout.font * 0.9;
        let x0 = self.layout.font * 0.6;
        let y = self.layout.top + size * 1.4;
        let cell = size * 0.62;
        let last = self.steps.last().copied().unwrap_or(0);
        let places = self.steps.iter().map(|&s| digits(s)).max().unwrap_or(1);
        out.push_str("<g class=\"counter\" font-family=\"monospace\"");
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push('>');
        out.push_str("<text");
        num_attr(out, "x", x0);
        num_attr(out, "y", y);
        out.push_str(">step</text>");
        let digits_left = x0 + 5.0 * cell;
        if mode.animated() {
            for place in 0..places {
                let x = digits_left + (places - 1 - place) as f64 * cell + cell / 2.0;
                for d in 0..10u8 {
                    let shown: Vec<bool> = self
                        .steps
                        .iter()
                        .map(|&s| digit_at(s, place) == Some(d))
                        .collect();
                    if !shown.iter().any(|&s| s) {
                        continue;
                    }
                    out.push_str("<text text-anchor=\"middle\"");
                    num_attr(out, "x", x);
                    num_attr(out, "y", y);
                    num_attr(out, "opacity", visible(shown[base]));
                    out.push('>');
                    out.push(char::from(b'0' + d));
                    let changes: Vec<usize> = (0..n)
                        .filter(|&f| f == 0 || shown[f] != shown[f - 1])
                        .collect();
                    out.push_str("<animate attributeName=\"opacity\"");
                    out.push_str(&self.timing);
                    out.push_str(" values=\"");
                    for (k, &f) in changes.iter().enumerate() {
                        if k > 0 {
                            out.push(';');
                        }
                        push_flag(out, shown[f]);
                    }
                    out.push_str("\" keyTimes=\"");
                    for (k, &f) in changes.iter().enumerate() {
                        if k > 0 {
                            out.push(';');
                        }
                        push_rounded(out, f as f64 / n as f64, 6);
                    }
                    out.push_str("\"/></text>");
                }
            }
        } else {
            out.push_str("<text text-anchor=\"end\"");
            num_attr(out, "x", digits_left + places as f64 * cell);
            num_attr(out, "y", y);
            let _ = write!(out, ">{}</text>", self.steps[base]);
        }
        out.push_str("<text");
        num_attr(out, "x", digits_left + (places as f64 + 0.6) * cell);
        num_attr(out, "y", y);
        let _ = write!(out, ">/ {last}</text>");
        out.push_str("</g>\n");
    }

    /// One `<animate>` of `attribute` with one value per frame.
    fn animate(
        &self,
        out: &mut String,
        attribute: &str,
        mut value: impl FnMut(&mut String, usize),
    ) {
        out.push_str("<animate attributeName=\"");
        out.push_str(attribute);
        out.push('"');
        out.push_str(&self.timing);
        out.push_str(" values=\"");
        for f in 0..self.frames() {
            if f > 0 {
                out.push(';');
            }
            value(out, f);
        }
        out.push_str("\"/>");
    }

    // -----------------------------------------------------------------------------------------
    // The summary.

    fn summary(&self, record: &EpisodeRecord) -> String {
        let n = self.frames();
        let mut out =
            String::with_capacity(4096 + n * (self.predators.len() + self.prey.len()) * 40);
        self.open(&mut out, &record.title);
        self.obstacles(&mut out, record);
        if n == 0 {
            self.no_frames(&mut out);
        } else {
            self.summary_trails(&mut out);
            self.collisions(&mut out);
            self.starts(&mut out);
            self.finals(&mut out);
            self.statistics(&mut out);
        }
        self.legend(
            &mut out,
            &[
                (Icon::Predator, "predator"),
                (Icon::Prey, "prey"),
                (Icon::Start, "start"),
                (Icon::Caught, "caught (step)"),
                (Icon::Collision, "collision"),
                (Icon::Obstacle, "obstacle"),
                (Icon::Fade, "trail, old → new"),
            ],
        );
        out.push_str("</svg>\n");
        out
    }

    /// One polyline per agent (a caught prey's ends at its capture), overdrawn in pieces whose
    /// opacity grows along time.
    fn summary_trails(&self, out: &mut String) {
        let predators = self
            .predators
            .iter()
            .enumerate()
            .map(|(i, p)| (predator_colour(i), p.position.as_slice()));
        let prey = self.prey.iter().enumerate().map(|(j, q)| {
            let end = q.capture().map_or(q.position.len(), |c| c + 1);
            (prey_colour(j), &q.position[..end])
        });
        out.push_str("<g fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\">\n");
        for (colour, points) in predators.chain(prey) {
            out.push_str("<polyline class=\"trail\"");
            str_attr(out, "stroke", colour);
            out.push_str(" stroke-width=\"1\" stroke-opacity=\"0.3\" points=\"");
            push_points(out, points);
            out.push_str("\"/>");
            let segments = points.len().saturating_sub(1);
            let pieces = segments.min(FADE_PIECES);
            for k in 0..pieces {
                let (a, b) = (k * segments / pieces, (k + 1) * segments / pieces);
                out.push_str("<path");
                str_attr(out, "stroke", colour);
                out.push_str(" stroke-width=\"2\"");
                num_attr(
                    out,
                    "stroke-opacity",
                    0.12 + 0.83 * (k + 1) as f64 / pieces as f64,
                );
                out.push_str(" d=\"M");
                push_points(out, &points[a..=b]);
                out.push_str("\"/>");
            }
            out.push('\n');
        }
        out.push_str("</g>\n");
    }

    /// A yellow disk where a predator's collision begins.
    fn collisions(&self, out: &mut String) {
        for predator in &self.predators {
            for (f, &c) in predator.collided.iter().enumerate() {
                if c && (f == 0 || !predator.collided[f - 1]) {
                    out.push_str("<circle class=\"collision\"");
                    num_attr(out, "cx", predator.position[f][0]);
                    num_attr(out, "cy", predator.position[f][1]);
                    num_attr(out, "r", self.marker());
                    str_attr(out, "fill", COLLISION_COLOUR);
                    str_attr(out, "stroke", PREDATOR_STROKE);
                    out.push_str(" stroke-width=\"1.5\"/>\n");
                }
            }
        }
    }

    /// A triangle at every agent's first position.
    fn starts(&self, out: &mut String) {
        let size = self.marker();
        for (colour, points) in self.agent_paths() {
            if let Some(&p) = points.first() {
                triangle(out, p, size, colour, "start");
            }
        }
    }

    /// Final positions: predators with their capture rings, prey free or crossed out at capture.
    fn finals(&self, out: &mut String) {
        for (j, prey) in self.prey.iter().enumerate() {
            match prey.capture() {
                None => {
                    let Some(&p) = prey.position.last() else {
                        continue;
                    };
                    disk(out, p, self.body, prey_colour(j), PREY_STROKE);
                }
                Some(c) => {
                    let p = prey.position[c];
                    out.push_str("<circle class=\"caught\"");
                    num_attr(out, "cx", p[0]);
                    num_attr(out, "cy", p[1]);
                    num_attr(out, "r", self.body);
                    str_attr(out, "stroke", CAUGHT_GREY);
                    out.push_str(" fill=\"none\" stroke-width=\"1.5\"/>");
                    let half = self.cross_half();
                    self.cross(out, p, half, true);
                    out.push_str("/>");
                    out.push_str("<text");
                    num_attr(out, "x", p[0] + half + 2.0);
                    num_attr(out, "y", p[1] - half - 2.0);
                    num_attr(out, "font-size", self.layout.font * 0.7);
                    str_attr(out, "fill", TEXT_COLOUR);
                    let _ = writeln!(out, ">{}</text>", self.steps[c]);
                }
            }
        }
        for (i, predator) in self.predators.iter().enumerate() {
            let Some(&p) = predator.position.last() else {
                continue;
            };
            out.push_str("<circle class=\"capture\"");
            num_attr(out, "cx", p[0]);
            num_attr(out, "cy", p[1]);
            num_attr(out, "r", self.capture);
            str_attr(out, "stroke", predator_colour(i));
            out.push_str(" fill=\"none\" stroke-width=\"1\" stroke-dasharray=\"3,2\"/>");
            disk(out, p, self.body, predator_colour(i), PREDATOR_STROKE);
        }
    }

    /// "frames, steps, caught, collisions" in the top-left corner.
    fn statistics(&self, out: &mut String) {
        let caught = self.prey.iter().filter(|q| q.capture().is_some()).count();
        let collisions: usize = self
            .predators
            .iter()
            .map(|p| {
                (0..p.collided.len())
                    .filter(|&f| p.collided[f] && (f == 0 || !p.collided[f - 1]))
                    .count()
            })
            .sum();
        let first = self.steps.first().copied().unwrap_or(0);
        let last = self.steps.last().copied().unwrap_or(0);
        // Two short lines, so that they stay in the corner outside the world disk.
        let size = self.layout.font * 0.75;
        let lines = [
            format!("{} frames, steps {first}–{last}", self.frames()),
            format!(
                "caught {caught}/{}, collisions {collisions}",
                self.prey.len()
            ),
        ];
        for (k, line) in lines.iter().enumerate() {
            out.push_str("<text class=\"stats\"");
            num_attr(out, "x", self.layout.font * 0.6);
            num_attr(out, "y", self.layout.top + size * (1.4 + 1.3 * k as f64));
            num_attr(out, "font-size", size);
            str_attr(out, "fill", TEXT_COLOUR);
            out.push('>');
            escape(out, line);
            out.push_str("</text>\n");
        }
    }

    // -----------------------------------------------------------------------------------------
    // Shared pieces.

    /// The opening tag, the background, the title and the world disk.
    fn open(&self, out: &mut String, title: &str) {
        let l = &self.layout;
        out.push_str("<svg xmlns=\"http://www.w3.org/2000/svg\"");
        num_attr(out, "width", l.width);
        num_attr(out, "height", l.height);
        out.push_str(" viewBox=\"0 0 ");
        push_num(out, l.width);
        out.push(' ');
        push_num(out, l.height);
        out.push_str("\" font-family=\"sans-serif\">\n");
        out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n");

        // Shrink the title until it (roughly) fits on its line.
        let room = l.width - 1.2 * l.font;
        let chars = title.chars().count().max(1) as f64;
        let size = l.font.min(room / (0.56 * chars)).max(4.0);
        out.push_str("<text class=\"title\"");
        num_attr(out, "x", 0.6 * l.font);
        num_attr(out, "y", l.top * 0.68);
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push_str(" font-weight=\"bold\">");
        escape(out, title);
        out.push_str("</text>\n");

        out.push_str("<circle class=\"world\"");
        num_attr(out, "cx", l.origin[0]);
        num_attr(out, "cy", l.origin[1]);
        num_attr(out, "r", l.length(l.radius));
        str_attr(out, "fill", WORLD_FILL);
        str_attr(out, "stroke", WORLD_STROKE);
        out.push_str(" stroke-width=\"2\"/>\n");
    }

    fn obstacles(&self, out: &mut String, record: &EpisodeRecord) {
        if record.obstacles.is_empty() {
            return;
        }
        out.push_str("<g class=\"obstacles\"");
        str_attr(out, "fill", OBSTACLE_FILL);
        str_attr(out, "stroke", OBSTACLE_STROKE);
        out.push_str(" stroke-width=\"1.5\">");
        for o in &record.obstacles {
            let c = self.layout.point(o.center);
            out.push_str("<circle");
            num_attr(out, "cx", c[0]);
            num_attr(out, "cy", c[1]);
            num_attr(out, "r", self.layout.length(o.radius));
            out.push_str("/>");
        }
        out.push_str("</g>\n");
    }

    fn no_frames(&self, out: &mut String) {
        let l = &self.layout;
        out.push_str("<text class=\"note\" text-anchor=\"middle\"");
        num_attr(out, "x", l.origin[0]);
        num_attr(out, "y", l.origin[1]);
        num_attr(out, "font-size", l.font * 1.5);
        out.push_str(" fill=\"#666666\">no frames</text>\n");
    }

    /// The legend line under the world.
    fn legend(&self, out: &mut String, items: &[(Icon, &str)]) {
        let l = &self.layout;
        // Estimated widths (icon, gap, label, gap), in units of the font size; shrink to fit.
        let advance = |label: &str| 1.0 + 0.35 + 0.6 * label.chars().count() as f64 + 1.1;
        let total: f64 = items.iter().map(|(_, label)| advance(label)).sum();
        let room = l.width - 1.2 * l.font;
        let size = (l.font * 0.75).min(room / total.max(1.0));
        let icon = size * 0.5;
        let y = l.top + l.side + l.font * 1.1;
        let mut x = 0.6 * l.font;
        out.push_str("<g class=\"legend\"");
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push('>');
        for (kind, label) in items {
            let c = [round2(x + icon), round2(y - size * 0.35)];
            kind.draw(out, c, icon);
            out.push_str("<text");
            num_attr(out, "x", x + 2.0 * icon + size * 0.35);
            num_attr(out, "y", y);
            out.push('>');
            escape(out, label);
            out.push_str("</text>");
            x += size * advance(label);
        }
        out.push_str("</g>\n");
    }

    /// Opens (without closing) a cross path centred at `p`.
    fn cross(&self, out: &mut String, p: [f64; 2], half: f64, shown: bool) {
        out.push_str("<path class=\"cross\"");
        str_attr(out, "stroke", CROSS_COLOUR);
        out.push_str(" stroke-width=\"2\" stroke-linecap=\"round\"");
        num_attr(out, "opacity", visible(shown));
        out.push_str(" d=\"");
        push_cross(out, p, half);
        out.push('"');
    }

    fn cross_half(&self) -> f64 {
        (self.body * 1.1).max(3.0)
    }

    fn target_half(&self) -> f64 {
        (self.body * 0.45).max(2.5)
    }

    /// Size of start and collision markers.
    fn marker(&self) -> f64 {
        (self.body * 0.9).max(3.0)
    }
}

/// Animated, or a still of one frame.
#[derive(Debug, Clone, Copy)]
enum Mode {
    Animated,
    Still(usize),
}

impl Mode {
    /// The frame the static attribute values show.
    fn base(self) -> usize {
        match self {
            Mode::Animated => 0,
            Mode::Still(f) => f,
        }
    }

    fn animated(self) -> bool {
        matches!(self, Mode::Animated)
    }
}

/// Legend icons.
#[derive(Debug, Clone, Copy)]
enum Icon {
    Predator,
    Prey,
    Caught,
    Obstacle,
    Roi,
    Target,
    Collision,
    Start,
    Fade,
}

impl Icon {
    fn draw(self, out: &mut String, c: [f64; 2], r: f64) {
        match self {
            Icon::Predator => disk(out, c, r, predator_colour(0), PREDATOR_STROKE),
            Icon::Prey => disk(out, c, r, prey_colour(0), PREY_STROKE),
            Icon::Caught => {
                out.push_str("<circle fill=\"none\" stroke-width=\"1.2\"");
                str_attr(out, "stroke", CAUGHT_GREY);
                num_attr(out, "cx", c[0]);
                num_attr(out, "cy", c[1]);
                num_attr(out, "r", r);
                out.push_str("/><path stroke-width=\"1.5\"");
                str_attr(out, "stroke", CROSS_COLOUR);
                out.push_str(" d=\"");
                push_cross(out, c, r);
                out.push_str("\"/>");
            }
            Icon::Obstacle => disk(out, c, r, OBSTACLE_FILL, OBSTACLE_STROKE),
            Icon::Roi => {
                out.push_str("<circle fill-opacity=\"0.12\" stroke-dasharray=\"3,2\"");
                str_attr(out, "fill", predator_colour(0));
                str_attr(out, "stroke", predator_colour(0));
                num_attr(out, "cx", c[0]);
                num_attr(out, "cy", c[1]);
                num_attr(out, "r", r);
                out.push_str("/>");
            }
            Icon::Target => {
                let h = r * 0.6;
                out.push_str("<rect fill-opacity=\"0.6\" stroke-width=\"1\"");
                str_attr(out, "fill", predator_colour(0));
                str_attr(out, "stroke", PREDATOR_STROKE);
                num_attr(out, "x", c[0] - h);
                num_attr(out, "y", c[1] - h);
                num_attr(out, "width", 2.0 * h);
                num_attr(out, "height", 2.0 * h);
                out.push_str("/>");
            }
            Icon::Collision => disk(out, c, r, COLLISION_COLOUR, PREDATOR_STROKE),
            Icon::Start => triangle(out, c, r, predator_colour(0), "legend-start"),
            Icon::Fade => {
                for k in 0..4 {
                    let x0 = c[0] - r + k as f64 * r * 0.5;
                    out.push_str("<line stroke-width=\"2\"");
                    str_attr(out, "stroke", predator_colour(0));
                    num_attr(out, "stroke-opacity", 0.2 + 0.25 * k as f64);
                    num_attr(out, "x1", x0);
                    num_attr(out, "y1", c[1]);
                    num_attr(out, "x2", x0 + r * 0.5);
                    num_attr(out, "y2", c[1]);
                    out.push_str("/>");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Text helpers.

fn disk(out: &mut String, c: [f64; 2], r: f64, fill: &str, stroke: &str) {
    out.push_str("<circle");
    num_attr(out, "cx", c[0]);
    num_attr(out, "cy", c[1]);
    num_attr(out, "r", r);
    str_attr(out, "fill", fill);
    str_attr(out, "stroke", stroke);
    out.push_str(" stroke-width=\"1.5\"/>");
}

/// An upward triangle of circumradius `size` centred at `c`.
fn triangle(out: &mut String, c: [f64; 2], size: f64, colour: &str, class: &str) {
    let h = size * 0.866;
    out.push_str("<polygon");
    str_attr(out, "class", class);
    str_attr(out, "fill", colour);
    out.push_str(" fill-opacity=\"0.8\" stroke=\"#000000\" stroke-width=\"1\" points=\"");
    push_points(
        out,
        &[
            [c[0], c[1] - size],
            [c[0] - h, c[1] + size / 2.0],
            [c[0] + h, c[1] + size / 2.0],
        ],
    );
    out.push_str("\"/>");
}

fn push_cross(out: &mut String, p: [f64; 2], half: f64) {
    out.push('M');
    push_points(
        out,
        &[[p[0] - half, p[1] - half], [p[0] + half, p[1] + half]],
    );
    out.push('M');
    push_points(
        out,
        &[[p[0] - half, p[1] + half], [p[0] + half, p[1] - half]],
    );
}

/// `x,y x,y …`.
fn push_points(out: &mut String, points: &[[f64; 2]]) {
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            out.push(' ');
        }
        push_num(out, p[0]);
        out.push(',');
        push_num(out, p[1]);
    }
}

fn num_attr(out: &mut String, name: &str, v: f64) {
    out.push(' ');
    out.push_str(name);
    out.push_str("=\"");
    push_num(out, v);
    out.push('"');
}

fn str_attr(out: &mut String, name: &str, v: &str) {
    out.push(' ');
    out.push_str(name);
    out.push_str("=\"");
    escape(out, v);
    out.push('"');
}

fn visible(shown: bool) -> f64 {
    if shown { 1.0 } else { 0.0 }
}

fn push_flag(out: &mut String, shown: bool) {
    out.push(if shown { '1' } else { '0' });
}

/// A number with two decimals at most.
fn push_num(out: &mut String, v: f64) {
    push_rounded(out, v, 2);
}

/// A number with `decimals` decimals at most, trailing zeros dropped; non-finite numbers are
/// written as 0 and huge ones clamped, so the text is always a plain decimal.
fn push_rounded(out: &mut String, v: f64, decimals: usize) {
    let v = if v.is_finite() {
        v.clamp(-1e12, 1e12)
    } else {
        0.0
    };
    let text = format!("{v:.decimals$}");
    let trimmed = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text.as_str()
    };
    if trimmed == "-0" || trimmed.is_empty() {
        out.push('0');
    } else {
        out.push_str(trimmed);
    }
}

/// Text content or attribute value with `&`, `<`, `>`, `"` and `'` escaped; control characters
/// (not allowed in XML 1.0) become spaces.
fn escape(out: &mut String, text: &str) {
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
}

fn digits(n: usize) -> usize {
    n.to_string().len()
}

/// The decimal digit of `n` at `place` (0 = ones), `None` for a leading zero.
fn digit_at(n: usize, place: usize) -> Option<u8> {
    let text = n.to_string();
    let bytes = text.as_bytes();
    (place < bytes.len()).then(|| bytes[bytes.len() - 1 - place] - b'0')
}

#[cfg(test)]
mod tests {
    use super::super::record::{EpisodeRecord, Frame, ObstacleRecord, PredatorFrame, PreyFrame};
    use super::*;
    use std::collections::BTreeSet;

    /// 2 predators, 3 prey, 2 obstacles, 5 frames; prey 1 caught at frame 3; predator 0 has
    /// targets and ROIs on frames 1–3, predator 1 a target (no ROI) on frame 2 and a collision on
    /// frame 4.
    fn small_record() -> EpisodeRecord {
        let frames = (0..5)
            .map(|f| {
                let t = f as f64;
                let predators = vec![
                    PredatorFrame {
                        position: [-10.0 + 2.0 * t, 0.5 * t],
                        target: (1..=3).contains(&f).then_some([3.0, 2.0 + t]),
                        roi: (1..=3).contains(&f).then_some(([4.0, 1.0], 10.0 - t)),
                        collided: false,
                    },
                    PredatorFrame {
                        position: [8.0 - t, -6.0 + t],
                        target: (f == 2).then_some([0.0, 0.0]),
                        roi: None,
                        collided: f == 4,
                    },
                ];
                let prey = vec![
                    PreyFrame {
                        position: [5.0 + 0.3 * t, 5.0],
                        caught: false,
                    },
                    PreyFrame {
                        position: if f >= 3 {
                            [-4.0, 1.5]
                        } else {
                            [-2.0 - t * 2.0 / 3.0, 1.5]
                        },
                        caught: f >= 3,
                    },
                    PreyFrame {
                        position: [0.0, -15.0 + t],
                        caught: false,
                    },
                ];
                Frame {
                    step: f,
                    predators,
                    prey,
                }
            })
            .collect();
        EpisodeRecord {
            world_radius: 20.0,
            body_radius: 0.5,
            capture_radius: 2.0,
            obstacles: vec![
                ObstacleRecord {
                    center: [6.0, -8.0],
                    radius: 2.0,
                },
                ObstacleRecord {
                    center: [-7.0, 9.0],
                    radius: 1.5,
                },
            ],
            frames,
            title: "ROI <guided> & co".to_string(),
        }
    }

    /// The number of `<animate` elements `animated_svg` should write for `record`, from the rules
    /// documented in the renderer.
    fn expected_animations(record: &EpisodeRecord, options: &RenderOptions) -> usize {
        let n_predators = record
            .frames
            .iter()
            .map(|f| f.predators.len())
            .max()
            .unwrap_or(0);
        let n_prey = record
            .frames
            .iter()
            .map(|f| f.prey.len())
            .max()
            .unwrap_or(0);
        if record.frames.is_empty() {
            return 0;
        }
        let mut count = 0;
        let trail = usize::from(options.trail_steps > 0);
        for i in 0..n_predators {
            let any = |pred: &dyn Fn(&PredatorFrame) -> bool| {
                record
                    .frames
                    .iter()
                    .any(|f| f.predators.get(i).is_some_and(pred))
            };
            count += trail;
            count += 2 + 2; // capture ring cx, cy; body cx, cy
            count += usize::from(any(&|p| p.collided)); // body fill (collision flash)
            if any(&|p| p.target.is_some()) {
                count += 3; // x, y, opacity
            }
            if any(&|p| p.roi.is_some()) {
                count += 4; // cx, cy, r, opacity
            }
        }
        for j in 0..n_prey {
            count += trail;
            count += 2; // cx, cy
            if record
                .frames
                .iter()
                .any(|f| f.prey.get(j).is_some_and(|q| q.caught))
            {
                count += 2 + 1; // fill, stroke; cross opacity
            }
        }
        // Step counter: one glyph per (place, digit) shown in some frame.
        let glyphs: BTreeSet<(usize, u8)> = record
            .frames
            .iter()
            .flat_map(|f| {
                let s = f.step.to_string();
                s.bytes()
                    .rev()
                    .enumerate()
                    .map(|(p, b)| (p, b - b'0'))
                    .collect::<Vec<_>>()
            })
            .collect();
        count + glyphs.len()
    }

    /// Checks that tags nest properly: every `<tag …>` is closed by a matching `</tag>`, or is
    /// self-closing `<tag …/>`.
    fn assert_well_formed(svg: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = svg;
        let mut elements = 0;
        while let Some(start) = rest.find('<') {
            let after = &rest[start + 1..];
            let end = after
                .find('>')
                .unwrap_or_else(|| panic!("unterminated tag at {start}"));
            let tag = &after[..end];
            assert!(!tag.contains('<'), "'<' inside a tag: {tag}");
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack
                    .pop()
                    .unwrap_or_else(|| panic!("</{name}> closes nothing"));
                assert_eq!(open, name.trim(), "</{name}> closes <{open}>");
            } else if !tag.starts_with('?') && !tag.starts_with('!') {
                let name = tag.split([' ', '/', '\n']).next().unwrap_or_default();
                assert!(!name.is_empty(), "empty tag name in <{tag}>");
                elements += 1;
                if !tag.ends_with('/') {
                    stack.push(name);
                }
            }
            rest = &after[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed tags: {stack:?}");
        assert!(elements > 0);
        // Text outside tags must not hold a bare '>' or an unescaped '&'.
        for piece in svg.split('<').skip(1) {
            let text = piece.split_once('>').map_or("", |(_, t)| t);
            assert!(!text.contains('>'), "bare '>' in text: {text}");
            for (k, _) in text.match_indices('&') {
                let entity = &text[k..];
                assert!(
                    ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                        .iter()
                        .any(|e| entity.starts_with(e)),
                    "unescaped '&' in text: {text}"
                );
            }
        }
    }

    /// Every `name="…"` value in `svg`.
    fn attribute_values<'a>(svg: &'a str, name: &str) -> Vec<&'a str> {
        let key = format!(" {name}=\"");
        svg.match_indices(&key)
            .map(|(k, _)| {
                let from = &svg[k + key.len()..];
                &from[..from.find('"').unwrap_or(from.len())]
            })
            .collect()
    }

    /// The `<animate …/>` elements of `svg`.
    fn animate_elements(svg: &str) -> Vec<&str> {
        svg.match_indices("<animate ")
            .map(|(k, _)| {
                let from = &svg[k..];
                &from[..from.find("/>").map_or(from.len(), |e| e + 2)]
            })
            .collect()
    }

    fn assert_no_non_finite(svg: &str) {
        assert!(!svg.contains("NaN"), "NaN in the SVG");
        assert!(!svg.contains("inf"), "inf in the SVG");
    }

    #[test]
    fn animated_svg_is_well_formed_and_counts_animations() {
        let record = small_record();
        let options = RenderOptions::default();
        let svg = animated_svg(&record, &options);
        assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
        assert!(svg.ends_with("</svg>\n"));
        assert_well_formed(&svg);
        assert_no_non_finite(&svg);
        let expected = expected_animations(&record, &options);
        assert_eq!(svg.matches("<animate").count(), expected);
        // Hand count for this record, so that the rules above are themselves pinned:
        // predators 5+4+3 and 5+1+3, prey 3, 6, 3, digits 0–4.
        assert_eq!(expected, 12 + 9 + 3 + 6 + 3 + 5);
        // One ROI disk (predator 0 only), two targets, one cross.
        assert_eq!(svg.matches("class=\"roi\"").count(), 1);
        assert_eq!(svg.matches("class=\"target\"").count(), 2);
        assert_eq!(svg.matches("class=\"cross\"").count(), 1);
        assert_eq!(svg.matches("class=\"predator\"").count(), 2);
        assert_eq!(svg.matches("class=\"prey\"").count(), 3);
        assert_eq!(svg.matches("<polyline class=\"trail\"").count(), 5);
        assert_eq!(svg.matches("<polyline class=\"path\"").count(), 5);
        // Obstacles and world.
        assert_eq!(svg.matches("class=\"world\"").count(), 1);
        let obstacles = svg.split("class=\"obstacles\"").nth(1).unwrap_or_default();
        let obstacles = obstacles.split("</g>").next().unwrap_or_default();
        assert_eq!(obstacles.matches("<circle").count(), 2);
        // All animations share the timing: 5 frames × 0.1 s.
        for a in animate_elements(&svg) {
            assert!(a.contains(" dur=\"0.5s\""), "{a}");
            assert!(a.contains("calcMode=\"discrete\""), "{a}");
            assert!(a.contains("repeatCount=\"indefinite\""), "{a}");
        }
        // Removing the capture removes its fill, stroke and cross animations.
        let mut uncaught = record.clone();
        for f in &mut uncaught.frames {
            f.prey[1].caught = false;
        }
        let svg2 = animated_svg(&uncaught, &options);
        assert_eq!(svg2.matches("<animate").count(), expected - 3);
        assert_eq!(expected_animations(&uncaught, &options), expected - 3);
        // No trails: one animation less per agent.
        let no_trail = RenderOptions {
            trail_steps: 0,
            ..options
        };
        assert_eq!(
            animated_svg(&record, &no_trail).matches("<animate").count(),
            expected - 5
        );
    }

    #[test]
    fn animated_values_have_one_entry_per_frame() {
        let record = small_record();
        let svg = animated_svg(&record, &RenderOptions::default());
        let animations = animate_elements(&svg);
        assert!(!animations.is_empty());
        let mut per_frame = 0;
        for a in animations {
            let values = attribute_values(a, "values");
            assert_eq!(values.len(), 1, "{a}");
            let n_values = values[0].split(';').count();
            let key_times = attribute_values(a, "keyTimes");
            if let Some(times) = key_times.first() {
                // Step-counter glyphs: values at changes only, keyed by time.
                let times: Vec<f64> = times
                    .split(';')
                    .map(|t| t.parse().unwrap_or(f64::NAN))
                    .collect();
                assert_eq!(times.len(), n_values, "{a}");
                assert_eq!(times[0], 0.0, "{a}");
                assert!(
                    times.windows(2).all(|w| w[0] < w[1]) && times.iter().all(|&t| t < 1.0),
                    "{a}"
                );
            } else {
                assert_eq!(n_values, record.frames.len(), "{a}");
                assert!(values[0].split(';').all(|v| !v.is_empty()), "{a}");
                per_frame += 1;
            }
        }
        assert!(per_frame >= 30);
        // Spot checks: predator 0's x in pixels (640 px for 2 × 21.2 m), prey 1 caught from frame 3.
        let scale = 640.0 / (2.0 * 20.0 * (1.0 + MARGIN));
        let x0: Vec<f64> = (0..5)
            .map(|f| round2(320.0 + (-10.0 + 2.0 * f as f64) * scale))
            .collect();
        let expected: Vec<String> = x0
            .iter()
            .map(|&x| {
                let mut s = String::new();
                push_num(&mut s, x);
                s
            })
            .collect();
        let cx = format!(
            "attributeName=\"cx\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"{}\"",
            expected.join(";")
        );
        assert!(svg.contains(&cx), "missing {cx}");
        let prey_fill = format!(
            "attributeName=\"fill\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"{c};{c};{c};none;none\"",
            c = prey_colour(1)
        );
        assert!(svg.contains(&prey_fill), "missing {prey_fill}");
        // ROI of predator 0 hidden on frames 0 and 4.
        assert!(svg.contains("attributeName=\"opacity\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"0;1;1;1;0\""));
    }

    #[test]
    fn title_is_escaped() {
        let record = small_record();
        for svg in [
            animated_svg(&record, &RenderOptions::default()),
            summary_svg(&record, &RenderOptions::default()),
            frame_svg(&record, &RenderOptions::default(), 2),
        ] {
            assert!(svg.contains(">ROI &lt;guided&gt; &amp; co</text>"));
            assert!(!svg.contains("<guided>"));
            assert_well_formed(&svg);
        }
        let mut odd = record;
        odd.title = "a\"b'c\u{0}d".to_string();
        let svg = animated_svg(&odd, &RenderOptions::default());
        assert!(svg.contains(">a&quot;b&apos;c d</text>"));
    }

    #[test]
    fn non_finite_numbers_never_reach_the_svg() {
        let mut record = small_record();
        record.frames[2].predators[0].position = [f64::NAN, 3.0];
        record.frames[3].predators[1].position = [f64::INFINITY, f64::NEG_INFINITY];
        record.frames[1].prey[0].position = [f64::NAN, f64::NAN];
        record.frames[2].predators[0].target = Some([f64::NAN, f64::INFINITY]);
        record.frames[2].predators[0].roi = Some(([f64::NAN, 1.0], f64::NAN));
        record.frames[3].predators[0].roi = Some(([1.0, 1.0], f64::INFINITY));
        record.obstacles[0].radius = f64::NAN;
        record.obstacles[1].center = [f64::NEG_INFINITY, 0.0];
        let options = RenderOptions::default();
        for svg in [
            animated_svg(&record, &options),
            summary_svg(&record, &options),
            frame_svg(&record, &options, 2),
            frame_svg(&record, &options, 3),
        ] {
            assert_no_non_finite(&svg);
            assert_well_formed(&svg);
        }
        // Clamped into the drawn square: infinity goes to its edge.
        let svg = animated_svg(&record, &options);
        assert!(svg.contains(";640;"), "+inf x not drawn at the right edge");
        // Also with a broken world, body and options.
        record.world_radius = f64::NAN;
        record.body_radius = f64::INFINITY;
        record.capture_radius = -1.0;
        let odd = RenderOptions {
            pixels: 0,
            seconds_per_step: f64::NAN,
            trail_steps: 1000,
        };
        for svg in [animated_svg(&record, &odd), summary_svg(&record, &odd)] {
            assert_no_non_finite(&svg);
            assert_well_formed(&svg);
        }
        assert!(animated_svg(&record, &odd).contains(" dur=\"0.5s\""));
    }

    #[test]
    fn summary_has_one_trail_per_agent_and_marks_captures() {
        let record = small_record();
        let svg = summary_svg(&record, &RenderOptions::default());
        assert!(svg.starts_with("<svg"));
        assert!(svg.ends_with("</svg>\n"));
        assert_well_formed(&svg);
        assert_no_non_finite(&svg);
        assert!(!svg.contains("<animate"));
        assert_eq!(svg.matches("<polyline").count(), 5);
        assert_eq!(svg.matches("<polyline class=\"trail\"").count(), 5);
        // Each trail polyline has one point per frame, except the caught prey's (up to capture).
        let points = attribute_values(&svg, "points");
        let trail_points: Vec<usize> = svg
            .match_indices("<polyline class=\"trail\"")
            .map(|(k, _)| attribute_values(&svg[k..], "points")[0].split(' ').count())
            .collect();
        assert_eq!(trail_points, vec![5, 5, 5, 4, 5]);
        assert!(points.len() >= 5);
        // Start markers for all five agents, one cross, one collision, final bodies.
        assert_eq!(svg.matches("<polygon class=\"start\"").count(), 5);
        assert_eq!(svg.matches("class=\"cross\"").count(), 1);
        assert_eq!(svg.matches("class=\"caught\"").count(), 1);
        assert_eq!(svg.matches("class=\"collision\"").count(), 1);
        assert_eq!(svg.matches("class=\"capture\"").count(), 2);
        assert!(svg.contains("caught 1/3, collisions 1"));
        assert!(svg.contains("class=\"legend\""));
        // The cross is centred at the capture position (frame 3 of prey 1).
        let layout = Layout::new(&record, &RenderOptions::default());
        let p = layout.point([-4.0, 1.5]);
        let half = (layout.length(0.5) * 1.1).max(3.0);
        let mut d = String::from("M");
        push_num(&mut d, p[0] - half);
        d.push(',');
        push_num(&mut d, p[1] - half);
        assert!(
            svg.contains(&format!("d=\"{d} ")),
            "cross not at the capture position"
        );
    }

    #[test]
    fn empty_record_renders() {
        let mut record = small_record();
        record.frames.clear();
        let options = RenderOptions::default();
        for svg in [
            animated_svg(&record, &options),
            summary_svg(&record, &options),
            frame_svg(&record, &options, 7),
        ] {
            assert!(svg.starts_with("<svg"));
            assert!(svg.ends_with("</svg>\n"));
            assert_well_formed(&svg);
            assert_no_non_finite(&svg);
            assert!(svg.contains(">no frames</text>"));
            assert!(svg.contains("class=\"world\""));
            assert!(!svg.contains("<animate"));
            assert!(!svg.contains("<polyline"));
        }
        assert_eq!(expected_animations(&record, &options), 0);
    }

    /// Whether a predator body is drawn in the collision colour.
    fn has_flash(svg: &str) -> bool {
        svg.contains(&format!(
            "fill=\"{COLLISION_COLOUR}\" stroke=\"{PREDATOR_STROKE}\" stroke-width=\"2\""
        ))
    }

    #[test]
    fn frame_svg_is_a_still_of_that_frame() {
        let record = small_record();
        let options = RenderOptions::default();
        let svg = frame_svg(&record, &options, 3);
        assert_well_formed(&svg);
        assert!(!svg.contains("<animate"));
        assert!(svg.contains(">3</text>"), "step counter");
        // Prey 1 is caught at frame 3: hollow, and its cross shows.
        assert!(svg.contains(" fill=\"none\" stroke=\"#8a8a8a\""));
        assert!(svg.contains("class=\"cross\" stroke=\"#333333\" stroke-width=\"2\" stroke-linecap=\"round\" opacity=\"1\""));
        // Past the end: the last frame, with the collision flash.
        let last = frame_svg(&record, &options, 99);
        assert!(last.contains(">4</text>"));
        assert!(has_flash(&last));
        assert!(!has_flash(&frame_svg(&record, &options, 0)));
        // Frame 0 of the animation shows the same static attributes as the still of frame 0.
        let first = frame_svg(&record, &options, 0);
        let strip = |s: &str| {
            s.split("<g class=\"counter\"")
                .next()
                .unwrap_or_default()
                .to_string()
        };
        let animated = animated_svg(&record, &options);
        let mut without = String::new();
        let mut rest = animated.as_str();
        while let Some(k) = rest.find("<animate ") {
            without.push_str(&rest[..k]);
            let tail = &rest[k..];
            rest = &tail[tail.find("/>").map_or(tail.len(), |e| e + 2)..];
        }
        without.push_str(rest);
        let without = without
            .replace("></circle>", "/>")
            .replace("></rect>", "/>")
            .replace("></path>", "/>")
            .replace("></polyline>", "/>");
        assert_eq!(strip(&without), strip(&first));
    }

    #[test]
    fn numbers_are_plain_decimals() {
        let cases = [
            (0.0, "0"),
            (-0.0, "0"),
            (-0.001, "0"),
            (1.5, "1.5"),
            (2.0, "2"),
            (1.23456, "1.23"),
            (-12.345, "-12.35"),
            (f64::NAN, "0"),
            (f64::INFINITY, "0"),
            (1e300, "1000000000000"),
        ];
        for (v, text) in cases {
            let mut s = String::new();
            push_num(&mut s, v);
            assert_eq!(s, text, "{v}");
        }
        assert_eq!(digit_at(407, 0), Some(7));
        assert_eq!(digit_at(407, 1), Some(0));
        assert_eq!(digit_at(407, 2), Some(4));
        assert_eq!(digit_at(407, 3), None);
        assert_eq!(digit_at(0, 0), Some(0));
    }

    #[test]
    fn file_size_stays_reasonable() {
        let record = example_record(400);
        let svg = animated_svg(&record, &RenderOptions::default());
        assert_well_formed(&svg);
        assert_no_non_finite(&svg);
        assert!(svg.len() < 400_000, "{} bytes", svg.len());
        assert_eq!(
            svg.matches("<animate").count(),
            expected_animations(&record, &RenderOptions::default())
        );
    }

    /// A synthetic chase: 2 predators circling in, 3 prey fleeing, 3 obstacles; prey are caught
    /// along the way, predator 1 collides once; ROIs around the prey the predators chase.
    fn example_record(n: usize) -> EpisodeRecord {
        let obstacles = vec![
            ObstacleRecord {
                center: [7.0, 6.0],
                radius: 2.0,
            },
            ObstacleRecord {
                center: [-8.0, -5.0],
                radius: 2.0,
            },
            ObstacleRecord {
                center: [2.0, -11.0],
                radius: 2.0,
            },
        ];
        let catch_at = [n * 2 / 5, n * 3 / 4, usize::MAX];
        let prey_at = |j: usize, f: usize| -> [f64; 2] {
            let f = f.min(catch_at[j]) as f64 / n as f64;
            let a = 2.1 * j as f64 + 4.0 * f;
            let r = 14.0 - 6.0 * f + j as f64;
            [r * a.cos(), r * a.sin()]
        };
        let frames = (0..n)
            .map(|f| {
                let s = f as f64 / n as f64;
                let chased = |i: usize| {
                    let j = (0..3).find(|&j| f < catch_at[j]).unwrap_or(2);
                    if i == 0 { j } else { (j + 1).min(2) }
                };
                let predators = (0..2)
                    .map(|i| {
                        let j = chased(i);
                        let prey = prey_at(j, f);
                        let start = if i == 0 { [-16.0, 2.0] } else { [15.0, -6.0] };
                        let w = (2.0 * s).min(1.0) * 0.85 + 0.1 * (s * 9.0 + i as f64).sin().abs();
                        let position = [
                            start[0] + (prey[0] - start[0]) * w,
                            start[1] + (prey[1] - start[1]) * w,
                        ];
                        let ang = 0.7 + f as f64 * 0.37 + i as f64;
                        let roi = (f % 40 < 36).then_some((prey, 6.0));
                        PredatorFrame {
                            position,
                            target: roi.map(|(c, r)| {
                                [c[0] + 0.6 * r * ang.cos(), c[1] + 0.6 * r * ang.sin()]
                            }),
                            roi,
                            collided: i == 1 && (n / 5..n / 5 + 3).contains(&f),
                        }
                    })
                    .collect();
                let prey = (0..3)
                    .map(|j| PreyFrame {
                        position: prey_at(j, f),
                        caught: f >= catch_at[j],
                    })
                    .collect();
                Frame {
                    step: f,
                    predators,
                    prey,
                }
            })
            .collect();
        EpisodeRecord {
            world_radius: 20.0,
            body_radius: 0.5,
            capture_radius: 2.0,
            obstacles,
            frames,
            title: format!("ROI-guided, layout 2, seed 7: caught 2/3 in {n} steps (synthetic)"),
        }
    }

    /// Writes example pictures of a synthetic 60-frame episode to `$RENDER_EXAMPLE_DIR` (default
    /// the system temporary directory): `example.svg`, `summary.svg`, `frame13.svg` (a collision) and `frame30.svg`.
    #[test]
    #[ignore = "writes example files; run with --ignored to look at them"]
    fn render_example() {
        let dir = std::env::var_os("RENDER_EXAMPLE_DIR")
            .map_or_else(std::env::temp_dir, std::path::PathBuf::from);
        let record = example_record(60);
        let options = RenderOptions::default();
        let files = [
            ("example.svg", animated_svg(&record, &options)),
            ("summary.svg", summary_svg(&record, &options)),
            ("frame13.svg", frame_svg(&record, &options, 13)),
            ("frame30.svg", frame_svg(&record, &options, 30)),
        ];
        for (name, svg) in files {
            assert_well_formed(&svg);
            let path = dir.join(name);
            if let Err(e) = std::fs::write(&path, svg) {
                panic!("writing {}: {e}", path.display());
            }
        }
    }
}
