//! The colours of the pictures and the constants of their geometry.

const PREDATOR_COLOURS: [&str; 5] = ["#d62728", "#ff7f0e", "#8c564b", "#e377c2", "#9467bd"];
const PREY_COLOURS: [&str; 4] = ["#2ca02c", "#1b7837", "#66a61e", "#00796b"];
pub(super) const PREDATOR_STROKE: &str = "#3a0d0d";
pub(super) const PREY_STROKE: &str = "#0f3d0f";
pub(super) const CAUGHT_GREY: &str = "#8a8a8a";
pub(super) const CROSS_COLOUR: &str = "#333333";
pub(super) const COLLISION_COLOUR: &str = "#ffd400";
pub(super) const OBSTACLE_FILL: &str = "#a0a0a0";
pub(super) const OBSTACLE_STROKE: &str = "#6a6a6a";
pub(super) const WORLD_FILL: &str = "#f7f7f2";
pub(super) const WORLD_STROKE: &str = "#333333";
pub(super) const TEXT_COLOUR: &str = "#222222";

/// Room around the world disk, as a fraction of its radius.
pub(super) const MARGIN: f64 = 0.06;
/// Pieces a summary trail is overdrawn in, darkening along time.
pub(super) const FADE_PIECES: usize = 12;

pub(super) fn predator_colour(i: usize) -> &'static str {
    PREDATOR_COLOURS[i % PREDATOR_COLOURS.len()]
}

pub(super) fn prey_colour(j: usize) -> &'static str {
    PREY_COLOURS[j % PREY_COLOURS.len()]
}
