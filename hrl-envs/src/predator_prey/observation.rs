//! Where each part of a predator's observation lies: the one place the layout is written
//! (`docs/predator_prey.md`, "Observation of predator i"). The environment writes by it and the
//! scripted pincer reads by it.

use std::ops::Range;

use super::config::PredatorPreyConfig;

/// Width of a polar triple `(distance / scale, cos θ, sin θ)`.
const TRIPLE: usize = 3;
/// Width of one other predator's block: its last command, relative position and velocity.
const TEAMMATE: usize = 3 * TRIPLE;
/// Width of one prey's block: alive flag, relative position, normalised speed.
const PREY: usize = 1 + TRIPLE + 1;

/// The layout of one predator's observation for a given number of predators, prey and
/// obstacles: own position, velocity and last command; per other predator its block; per prey
/// its block; per obstacle its relative position; with `prey_velocity`, per prey its relative
/// velocity last (so the paper's part keeps its place).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObservationLayout {
    /// Predators, this one included.
    pub n_predators: usize,
    /// Prey.
    pub n_prey: usize,
    /// Obstacles placed.
    pub n_obstacles: usize,
    /// Whether each prey's relative velocity is appended.
    pub prey_velocity: bool,
}

impl ObservationLayout {
    /// Own position from the world's centre (scale: the world radius).
    pub const OWN_POSITION: Range<usize> = 0..TRIPLE;
    /// Own velocity (scale: the predator's top speed).
    pub const OWN_VELOCITY: Range<usize> = TRIPLE..2 * TRIPLE;
    /// Own last command, relative to the own position.
    pub const OWN_COMMAND: Range<usize> = 2 * TRIPLE..3 * TRIPLE;

    /// The layout of `config`'s environment (its placed obstacles counted).
    pub fn of(config: &PredatorPreyConfig) -> Self {
        Self {
            n_predators: config.n_predators,
            n_prey: config.n_prey,
            n_obstacles: config.obstacle_count(),
            prey_velocity: config.observe_prey_velocity,
        }
    }

    fn teammates_start() -> usize {
        Self::OWN_COMMAND.end
    }

    /// The `k`-th other predator's block (`k < n_predators − 1`, in agent order without
    /// this one): last command `[0..3]`, relative position `[3..6]`, relative velocity `[6..9]`.
    pub fn teammate(&self, k: usize) -> Range<usize> {
        let start = Self::teammates_start() + TEAMMATE * k;
        start..start + TEAMMATE
    }

    fn prey_start(&self) -> usize {
        Self::teammates_start() + TEAMMATE * self.n_predators.saturating_sub(1)
    }

    /// Prey `k`'s block: alive flag `[0]`, relative position `[1..4]`, normalised speed `[4]`.
    pub fn prey(&self, k: usize) -> Range<usize> {
        let start = self.prey_start() + PREY * k;
        start..start + PREY
    }

    fn obstacles_start(&self) -> usize {
        self.prey_start() + PREY * self.n_prey
    }

    /// Obstacle `j`'s relative position.
    pub fn obstacle(&self, j: usize) -> Range<usize> {
        let start = self.obstacles_start() + TRIPLE * j;
        start..start + TRIPLE
    }

    fn prey_velocities_start(&self) -> usize {
        self.obstacles_start() + TRIPLE * self.n_obstacles
    }

    /// Prey `k`'s velocity relative to the predator, when the layout has them.
    pub fn prey_velocity(&self, k: usize) -> Option<Range<usize>> {
        self.prey_velocity.then(|| {
            let start = self.prey_velocities_start() + TRIPLE * k;
            start..start + TRIPLE
        })
    }

    /// The observation's length.
    pub fn len(&self) -> usize {
        self.prey_velocities_start()
            + if self.prey_velocity {
                TRIPLE * self.n_prey
            } else {
                0
            }
    }

    /// Whether the observation is empty (never: the own part is always there).
    pub fn is_empty(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::predator_prey::Layout;

    /// The layout's lengths are the documented ones (docs/predator_prey.md: 33 in layout 1, 42 in
    /// layouts 2 and 3), its parts tile the observation without a gap or an overlap, and the
    /// prey velocities come last.
    #[test]
    fn parts_tile_the_observation_in_the_documented_order() {
        for (layout, len) in [(Layout::One, 33), (Layout::Two, 42), (Layout::Three, 42)] {
            for prey_velocity in [false, true] {
                let mut config = PredatorPreyConfig::layout(layout);
                config.observe_prey_velocity = prey_velocity;
                let l = ObservationLayout::of(&config);
                let mut parts = vec![
                    ObservationLayout::OWN_POSITION,
                    ObservationLayout::OWN_VELOCITY,
                    ObservationLayout::OWN_COMMAND,
                ];
                parts.extend((0..l.n_predators - 1).map(|k| l.teammate(k)));
                parts.extend((0..l.n_prey).map(|k| l.prey(k)));
                parts.extend((0..l.n_obstacles).map(|j| l.obstacle(j)));
                parts.extend((0..l.n_prey).filter_map(|k| l.prey_velocity(k)));
                let mut at = 0;
                for part in &parts {
                    assert_eq!(part.start, at, "{layout:?}: {parts:?}");
                    at = part.end;
                }
                let extra = if prey_velocity { 3 * l.n_prey } else { 0 };
                assert_eq!((at, l.len()), (len + extra, len + extra), "{layout:?}");
            }
        }
    }
}
