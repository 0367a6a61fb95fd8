//! A scripted ROI policy, so the benchmark can be run and sanity-checked without learning.

use hrl_core::{ActionSpec, HybridAction, Policy, Vec2};
use rand::RngCore;

use super::config::PredatorPreyConfig;
use super::observation::ObservationLayout;

/// The pincer: both predators pick the alive prey nearest to their midpoint and close in on it
/// from its inside (between it and the world's centre), each on its own flank — a point
/// `strike_distance` from the prey, `flank_angle` to its side of the line prey → centre — and go
/// straight for the prey once within `strike_distance`. Sides are assigned consistently from both
/// predators' positions (the one farther out on a side keeps it). Targets are ROI actions
/// (`r′`, `θ′`) around the chosen prey for an ROI of `roi_radius`, and everything is read from
/// the observation, as a learned policy would.
#[derive(Debug, Clone)]
pub struct ScriptedPincer {
    layout: ObservationLayout,
    world_radius: f64,
    /// The ROI radius the actions are scaled for \[m\].
    pub roi_radius: f64,
    /// Angular offset of the flank points from the prey, seen from the world centre \[rad\].
    pub flank_angle: f64,
    /// Below this distance to its prey a predator heads straight for it \[m\].
    pub strike_distance: f64,
    /// When striking, a predator aims this far short of the prey, on its own side \[m\].
    pub strike_offset: f64,
}

impl ScriptedPincer {
    /// The pincer for environments with `config`'s numbers of agents and the paper's 10 m ROI.
    pub fn new(config: &PredatorPreyConfig) -> Self {
        Self {
            layout: ObservationLayout::of(config),
            world_radius: config.world_radius,
            roi_radius: 10.0,
            flank_angle: 0.4,
            strike_distance: 10.0,
            strike_offset: 1.2,
        }
    }
}

/// A vector from its `(d/scale, cos, sin)` encoding, times `scale`.
fn decode(v: &[f32], scale: f64) -> Vec2 {
    scale * f64::from(v[0]) * Vec2::new(f64::from(v[1]), f64::from(v[2]))
}

fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

impl Policy for ScriptedPincer {
    fn act(
        &mut self,
        _agent_idx: usize,
        observation: &[f32],
        spec: &ActionSpec,
        _rng: &mut dyn RngCore,
    ) -> HybridAction {
        let (r, two_r) = (self.world_radius, 2.0 * self.world_radius);
        let layout = &self.layout;
        let me = decode(&observation[ObservationLayout::OWN_POSITION], r);
        // The partner's relative position, in its block after its command.
        let partner = (layout.n_predators > 1)
            .then(|| me + decode(&observation[layout.teammate(0)][3..6], two_r));
        let midpoint = partner.map_or(me, |p| 0.5 * (me + p));
        let mut best: Option<(usize, f64, Vec2)> = None;
        for k in 0..layout.n_prey {
            let o = &observation[layout.prey(k)];
            if o[0] < 0.5 {
                continue;
            }
            let p = me + decode(&o[1..4], two_r);
            let d = (p - midpoint).norm();
            if best.is_none_or(|(_, bd, _)| d < bd) {
                best = Some((k, d, p));
            }
        }
        let params = spec.n_params;
        let Some((index, _, prey)) = best else {
            return HybridAction::new(0, vec![0.0; params]);
        };
        // Which flank: the side of the line centre → prey I am on; if both predators are on
        // the same side, the one farther out on it keeps it.
        let c_me = cross(prey, me);
        let side = match partner.map(|p| cross(prey, p)) {
            Some(c_other) if c_other.signum() == c_me.signum() && c_other.abs() > c_me.abs() => {
                -c_me.signum()
            }
            _ => c_me.signum(),
        };
        let side = if side == 0.0 { 1.0 } else { side };
        let target = if (prey - me).norm() < self.strike_distance {
            // Just short of the prey on my side (inside the capture radius): two predators
            // striking from two sides do not run into each other.
            let back = me - prey;
            let d = back.norm();
            if d > 1e-9 {
                prey + back * (self.strike_offset.min(d) / d)
            } else {
                prey
            }
        } else {
            // From the inside of the prey (between it and the centre), on my flank.
            let radial = if prey.norm() > 1e-9 {
                prey / prey.norm()
            } else {
                Vec2::new(1.0, 0.0)
            };
            let tangent = Vec2::new(-radial.y, radial.x);
            let (c, s) = (self.flank_angle.cos(), self.flank_angle.sin());
            prey + self.strike_distance * (-c * radial + side * s * tangent)
        };
        let offset = target - prey;
        let r_unit = (offset.norm() / self.roi_radius).clamp(0.0, 1.0);
        let theta =
            offset.y.atan2(offset.x).rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU;
        let mut values = vec![r_unit, theta.clamp(0.0, 1.0)];
        values.resize(params, 0.5);
        HybridAction::new(
            index.min(spec.n_choices.unwrap_or(1).saturating_sub(1)),
            values,
        )
    }
}
