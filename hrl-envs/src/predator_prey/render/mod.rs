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

mod animation;
mod canvas;
mod pieces;
mod style;
mod summary;
mod svg;
mod tracks;

#[cfg(test)]
#[path = "../../../tests/render_fixtures/mod.rs"]
mod fixtures;

use super::record::EpisodeRecord;
use animation::Mode;
use tracks::PixelEpisode;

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
    let episode = PixelEpisode::new(record, options);
    episode.animation(record, options, Mode::Animated)
}

/// One frame of the episode as a static SVG: what [`animated_svg`] shows at that frame, with the
/// trail of the last `options.trail_steps` steps.
///
/// `frame` is an index into `record.frames` (not a step number); past the end, the last frame is
/// drawn. A record without frames gives the world, the obstacles and a "no frames" note.
#[must_use]
pub fn frame_svg(record: &EpisodeRecord, options: &RenderOptions, frame: usize) -> String {
    let episode = PixelEpisode::new(record, options);
    let frame = frame.min(episode.frames().saturating_sub(1));
    episode.animation(record, options, Mode::Still(frame))
}

/// A static SVG of the whole episode.
///
/// It shows the world and the obstacles, the full trail of every agent (one polyline per agent,
/// overdrawn in pieces that darken along time), start markers (triangles), final positions,
/// caught prey crossed out at the capture position with the capture step, collision markers, a
/// one-line statistics note, the title and a one-line legend.
#[must_use]
pub fn summary_svg(record: &EpisodeRecord, options: &RenderOptions) -> String {
    let episode = PixelEpisode::new(record, options);
    episode.summary(record)
}
