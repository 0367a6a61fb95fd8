//! The prey's evasion heuristic, as the paper describes it: evaluate a polar grid of candidate
//! points, head for the one that maximises the minimal distance to all predators; if the path
//! there is unsafe (an obstacle, the wall, a predator), flee from the nearest predator at full
//! acceleration.

use hrl_core::{AgentState, Vec2, clamp_norm, to_parry};
use parry2d_f64::math::Pose;
use parry2d_f64::query::PointQuery;
use parry2d_f64::shape::Segment;

use super::config::{PredatorPreyConfig, PreyGridCenter};

/// What a prey decided this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreyDecision {
    /// Head for this candidate point.
    Candidate(Vec2),
    /// Flee from the nearest predator (no safe candidate).
    Flee,
}

/// The prey's candidate grid of a configuration, computed once: the offsets
/// `r · (cos θ_j, sin θ_j)` of every grid radius `r` and direction `θ_j = 2πj / n`, in the order
/// [`prey_action`] scans them (radius by radius). An environment keeps one, so that a step
/// evaluates no trigonometric function; the candidates, and so every decision, are the same
/// to the bit as without it.
#[derive(Debug, Clone, PartialEq)]
pub struct PreyGrid {
    center: PreyGridCenter,
    offsets: Vec<Vec2>,
}

impl PreyGrid {
    /// The grid of `config`'s `prey_grid_radii`, `prey_grid_directions` and
    /// `prey_grid_center`.
    pub fn new(config: &PredatorPreyConfig) -> Self {
        let n_dir = config.prey_grid_directions;
        let offsets = config
            .prey_grid_radii
            .iter()
            .flat_map(|&r| {
                (0..n_dir).map(move |j| {
                    let angle = std::f64::consts::TAU * j as f64 / n_dir as f64;
                    r * Vec2::new(angle.cos(), angle.sin())
                })
            })
            .collect();
        Self {
            center: config.prey_grid_center,
            offsets,
        }
    }

    /// The candidate points around a prey at `position`.
    fn candidates(&self, position: Vec2) -> impl Iterator<Item = Vec2> + '_ {
        let centre = match self.center {
            PreyGridCenter::Prey => position,
            PreyGridCenter::World => Vec2::zeros(),
        };
        self.offsets.iter().map(move |offset| centre + offset)
    }

    /// [`prey_action`] with this grid, which must be `config`'s ([`PreyGrid::new`]).
    pub fn action(
        &self,
        config: &PredatorPreyConfig,
        prey: &AgentState,
        predators: &[AgentState],
        obstacles: &[Vec2],
    ) -> (Vec2, PreyDecision) {
        let p = prey.position;
        let wall = config.world_radius - config.body_radius - config.prey_clearance;
        let obstacle_keep = config.obstacle_radius + config.body_radius + config.prey_clearance;
        let min_distance_to_predators = |c: Vec2| {
            predators
                .iter()
                .map(|q| (q.position - c).norm())
                .fold(f64::INFINITY, f64::min)
        };
        let mut best: Option<(f64, Vec2)> = None;
        for c in self.candidates(p) {
            if c.norm() > wall || obstacles.iter().any(|o| (c - o).norm() < obstacle_keep) {
                continue;
            }
            let score = min_distance_to_predators(c);
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, c));
            }
        }
        decide(config, prey, best.map(|(_, c)| c), predators, obstacles)
    }
}

/// The prey's acceleration and what it decided, given the predators and obstacle centres
/// (the grid computed anew: an environment keeps a [`PreyGrid`] instead).
pub fn prey_action(
    config: &PredatorPreyConfig,
    prey: &AgentState,
    predators: &[AgentState],
    obstacles: &[Vec2],
) -> (Vec2, PreyDecision) {
    PreyGrid::new(config).action(config, prey, predators, obstacles)
}

/// Head for the best candidate `best` when the path there is safe; otherwise flee from the
/// nearest predator.
fn decide(
    config: &PredatorPreyConfig,
    prey: &AgentState,
    best: Option<Vec2>,
    predators: &[AgentState],
    obstacles: &[Vec2],
) -> (Vec2, PreyDecision) {
    let p = prey.position;
    let u_max = config.prey_max_acceleration;
    let flee = || {
        let nearest = predators
            .iter()
            .min_by(|a, b| (a.position - p).norm().total_cmp(&(b.position - p).norm()));
        let away = nearest.map_or(Vec2::zeros(), |q| p - q.position);
        let norm = away.norm();
        let u = if norm > 1e-9 {
            away * (u_max / norm)
        } else {
            Vec2::new(u_max, 0.0)
        };
        (u, PreyDecision::Flee)
    };
    let Some(target) = best else {
        return flee();
    };
    if !path_is_safe(config, p, target, predators, obstacles) {
        return flee();
    }
    let [kp, kd] = config.prey_gains;
    let u = clamp_norm(kp * (target - p) - kd * prey.velocity, u_max);
    (u, PreyDecision::Candidate(target))
}

/// Whether the straight path from `from` to `to` keeps clear of obstacles, the wall and the
/// predators (distances through parry's segment queries).
pub fn path_is_safe(
    config: &PredatorPreyConfig,
    from: Vec2,
    to: Vec2,
    predators: &[AgentState],
    obstacles: &[Vec2],
) -> bool {
    let segment = Segment::new(to_parry(from), to_parry(to));
    let identity = Pose::IDENTITY;
    let distance = |q: Vec2| segment.distance_to_point(&identity, to_parry(q), true);
    let wall = config.world_radius - config.body_radius - config.prey_clearance;
    // The world is a disk (convex): the segment stays inside when its end does (the prey
    // itself is inside).
    if to.norm() > wall {
        return false;
    }
    let obstacle_keep = config.obstacle_radius + config.body_radius + config.prey_clearance;
    if obstacles.iter().any(|o| distance(*o) < obstacle_keep) {
        return false;
    }
    !predators
        .iter()
        .any(|q| distance(q.position) < config.prey_predator_margin)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> PredatorPreyConfig {
        PredatorPreyConfig::default()
    }

    /// The grid's candidates, in the grid's order, computed per call as before the grid was
    /// kept: `centre + r · (cos θ, sin θ)`, radius by radius.
    fn candidates_per_call(config: &PredatorPreyConfig, p: Vec2) -> Vec<Vec2> {
        let n_dir = config.prey_grid_directions;
        let mut out = Vec::new();
        for &r in &config.prey_grid_radii {
            for j in 0..n_dir {
                let angle = std::f64::consts::TAU * j as f64 / n_dir as f64;
                let centre = match config.prey_grid_center {
                    PreyGridCenter::Prey => p,
                    PreyGridCenter::World => Vec2::zeros(),
                };
                out.push(centre + r * Vec2::new(angle.cos(), angle.sin()));
            }
        }
        out
    }

    #[test]
    fn a_kept_grid_gives_the_candidates_computed_per_call_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let local = PredatorPreyConfig {
            prey_grid_center: PreyGridCenter::Prey,
            prey_grid_radii: vec![2.5, 5.0, 7.5],
            prey_grid_directions: 11,
            ..config()
        };
        for config in [config(), local] {
            let grid = PreyGrid::new(&config);
            for _ in 0..200 {
                let p = Vec2::new(rng.random_range(-15.0..15.0), rng.random_range(-15.0..15.0));
                let kept: Vec<Vec2> = grid.candidates(p).collect();
                let per_call = candidates_per_call(&config, p);
                assert_eq!(kept.len(), per_call.len());
                for (a, b) in kept.iter().zip(&per_call) {
                    assert_eq!(a.x.to_bits(), b.x.to_bits());
                    assert_eq!(a.y.to_bits(), b.y.to_bits());
                }
            }
        }
    }

    #[test]
    fn prey_heads_away_from_a_lone_predator() {
        let prey = AgentState::new(Vec2::new(0.0, 0.0), Vec2::zeros());
        let predator = AgentState::new(Vec2::new(-8.0, 0.0), Vec2::zeros());
        let (u, decision) = prey_action(&config(), &prey, &[predator], &[]);
        let PreyDecision::Candidate(target) = decision else {
            panic!("expected a candidate, got {decision:?}");
        };
        // The best candidate is the world's grid point farthest from the predator: 16 m along +x.
        assert!((target - Vec2::new(16.0, 0.0)).norm() < 1e-9, "{target}");
        assert!(u.x > 0.0 && u.norm() <= 1.0 + 1e-12);
        // Around the prey instead: 9 m along +x from a prey-centred grid of 3, 6, 9 m.
        let local = PredatorPreyConfig {
            prey_grid_center: PreyGridCenter::Prey,
            prey_grid_radii: vec![3.0, 6.0, 9.0],
            ..config()
        };
        let prey = AgentState::new(Vec2::new(2.0, 1.0), Vec2::zeros());
        let predator = AgentState::new(Vec2::new(-6.0, 1.0), Vec2::zeros());
        let (_, decision) = prey_action(&local, &prey, &[predator], &[]);
        assert_eq!(decision, PreyDecision::Candidate(Vec2::new(11.0, 1.0)));
    }

    #[test]
    fn prey_flees_when_every_path_passes_a_predator() {
        // Predators all around at 2.5 m: every path passes within the 3 m margin.
        let prey = AgentState::new(Vec2::zeros(), Vec2::zeros());
        let predators: Vec<AgentState> = (0..8)
            .map(|i| {
                let a = std::f64::consts::TAU * f64::from(i) / 8.0 + 0.1;
                AgentState::new(2.5 * Vec2::new(a.cos(), a.sin()), Vec2::zeros())
            })
            .collect();
        let (u, decision) = prey_action(&config(), &prey, &predators, &[]);
        assert_eq!(decision, PreyDecision::Flee);
        assert!((u.norm() - 1.0).abs() < 1e-12, "flees at full acceleration");
    }

    #[test]
    fn candidates_respect_the_wall_and_obstacles() {
        let c = config();
        // A prey at the wall with the predator inside: the best point would be outside.
        let prey = AgentState::new(Vec2::new(18.5, 0.0), Vec2::zeros());
        let predator = AgentState::new(Vec2::new(10.0, 0.0), Vec2::zeros());
        let obstacle = Vec2::new(18.0, 6.0);
        let (_, decision) = prey_action(&c, &prey, &[predator], &[obstacle]);
        if let PreyDecision::Candidate(t) = decision {
            assert!(t.norm() <= c.world_radius - c.body_radius - c.prey_clearance + 1e-9);
            assert!((t - obstacle).norm() >= c.obstacle_radius + c.body_radius + c.prey_clearance);
        }
        assert!(!path_is_safe(
            &c,
            Vec2::new(10.0, 0.0),
            Vec2::new(30.0, 0.0),
            &[],
            &[]
        ));
        assert!(!path_is_safe(
            &c,
            Vec2::new(0.0, 0.0),
            Vec2::new(8.0, 0.0),
            &[],
            &[Vec2::new(4.0, 0.5)]
        ));
        assert!(path_is_safe(
            &c,
            Vec2::new(0.0, 0.0),
            Vec2::new(8.0, 0.0),
            &[],
            &[Vec2::new(4.0, 5.0)]
        ));
    }
}
