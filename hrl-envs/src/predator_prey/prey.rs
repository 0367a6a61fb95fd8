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

/// The prey's acceleration and what it decided, given the predators and obstacle centres.
pub fn prey_action(
    config: &PredatorPreyConfig,
    prey: &AgentState,
    predators: &[AgentState],
    obstacles: &[Vec2],
) -> (Vec2, PreyDecision) {
    let p = prey.position;
    let u_max = config.prey_max_acceleration;
    let wall = config.world_radius - config.body_radius - config.prey_clearance;
    let obstacle_keep = config.obstacle_radius + config.body_radius + config.prey_clearance;
    let min_distance_to_predators = |c: Vec2| {
        predators
            .iter()
            .map(|q| (q.position - c).norm())
            .fold(f64::INFINITY, f64::min)
    };
    let mut best: Option<(f64, Vec2)> = None;
    let n_dir = config.prey_grid_directions;
    for &r in &config.prey_grid_radii {
        for j in 0..n_dir {
            let angle = std::f64::consts::TAU * j as f64 / n_dir as f64;
            let centre = match config.prey_grid_center {
                PreyGridCenter::Prey => p,
                PreyGridCenter::World => Vec2::zeros(),
            };
            let c = centre + r * Vec2::new(angle.cos(), angle.sin());
            if c.norm() > wall || obstacles.iter().any(|o| (c - o).norm() < obstacle_keep) {
                continue;
            }
            let score = min_distance_to_predators(c);
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, c));
            }
        }
    }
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
    let Some((_, target)) = best else {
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
