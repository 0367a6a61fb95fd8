//! ROI designs beyond the paper's disk ([`DiskRoi`](crate::DiskRoi)).
//!
//! - [`AnnulusSector`] (`"annulus_sector"`): a ring sector around the chosen reference, opened
//!   away from the agent, towards it, or along a fixed heading — targets *behind* a prey, say,
//!   or never closer to the reference than a stand-off distance.
//! - [`VoronoiDisk`] (`"voronoi_disk"`): the paper's disk, with targets kept inside the agent's
//!   own Voronoi cell with respect to its neighbours (the region no other agent is closer to),
//!   so that agents spread out instead of converging on the same spot.
//!
//! Both take two parameters in `[0, 1]`, are validated on construction and on deserialisation,
//! and are registered with `typetag`, so an experiment file can name them:
//!
//! ```
//! use hrl_core::RoiSpace;
//!
//! let roi: Box<dyn RoiSpace> = serde_json::from_str(
//!     r#"{"type": "annulus_sector", "inner_radius": 2.0, "outer_radius": 8.0,
//!         "angular_width": 3.14159, "heading": "away_from_agent"}"#,
//! )?;
//! assert_eq!(roi.n_params(), 2);
//! let bad = serde_json::from_str::<Box<dyn RoiSpace>>(
//!     r#"{"type": "voronoi_disk", "radius": -1.0, "margin": 0.0}"#,
//! );
//! assert!(bad.unwrap_err().to_string().contains("voronoi_disk radius"));
//! # Ok::<(), serde_json::Error>(())
//! ```

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::positive;
use crate::{CoreError, HybridAction, RoiSpace, Scene, Vec2, disk_point};

/// Below this distance \[m\] two points count as the same for directions (a heading from the
/// agent to a reference it stands on, a neighbour on top of the agent).
const SAME_POINT: f64 = 1e-9;

fn non_negative(name: &'static str, value: f64) -> Result<f64, CoreError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(CoreError::InvalidParameter {
            name,
            value,
            expected: "a finite number ≥ 0",
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Annulus sector
// ---------------------------------------------------------------------------------------------

/// Which way an [`AnnulusSector`] opens: the direction of the sector's bisector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SectorHeading {
    /// Along the direction from the agent to the reference: the far side of the reference as
    /// seen from the agent (to get behind a target and cut off its escape). When the agent
    /// stands on the reference (closer than 1 nm) the heading is `+x`.
    AwayFromAgent,
    /// Along the direction from the reference to the agent: the near side of the reference.
    /// When the agent stands on the reference the heading is `−x`.
    TowardAgent,
    /// A fixed world-frame heading \[rad\] (0 is `+x`, counter-clockwise positive); in files
    /// `{ fixed = 1.57 }` (TOML) or `{"fixed": 1.57}` (JSON).
    Fixed(f64),
    /// Along the direction from the centroid of all references to the chosen one: the outside
    /// of the group as seen from its middle (to come at a target from beyond it and drive the
    /// group together). When the reference stands on the centroid (a single reference, or one
    /// in the middle of the others, closer than 1 nm) the heading is `+x`.
    AwayFromGroup,
}

/// A ring sector around the chosen reference: for parameters `(ρ′, φ′) ∈ [0, 1]²`,
///
/// `τ = c + r·[cos α, sin α]`, `r = r_in + ρ′·(r_out − r_in)`, `α = h + (φ′ − ½)·w`,
///
/// where `c` is the reference, `r_in`/`r_out` the inner and outer radii, `w` the angular width
/// and `h` the heading ([`SectorHeading`]). `ρ′` moves the target outwards linearly (as the
/// paper's `r′` does), `φ′` sweeps the sector from one edge to the other, `φ′ = ½` being its
/// bisector. A full ring (`w = 2π`) maps `φ′ = 0` and `φ′ = 1` to the same point. With
/// `r_in = 0` and `w = 2π` it is the paper's disk turned by `h + π`.
///
/// In files: `{"type": "annulus_sector", "inner_radius": 2, "outer_radius": 8,
/// "angular_width": 3.14, "heading": "away_from_agent"}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "AnnulusSectorFields", deny_unknown_fields)]
pub struct AnnulusSector {
    inner_radius: f64,
    outer_radius: f64,
    angular_width: f64,
    heading: SectorHeading,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnnulusSectorFields {
    inner_radius: f64,
    outer_radius: f64,
    angular_width: f64,
    heading: SectorHeading,
}

impl TryFrom<AnnulusSectorFields> for AnnulusSector {
    type Error = CoreError;
    fn try_from(f: AnnulusSectorFields) -> Result<Self, CoreError> {
        AnnulusSector::new(f.inner_radius, f.outer_radius, f.angular_width, f.heading)
    }
}

impl AnnulusSector {
    /// A sector between `inner_radius` and `outer_radius` \[m\] around the reference,
    /// `angular_width` \[rad\] wide, centred on `heading`.
    ///
    /// # Errors
    /// `inner_radius` not finite or negative; `outer_radius` not finite, not positive or below
    /// `inner_radius`; `angular_width` not finite or outside `(0, 2π]`; a fixed heading that is
    /// not finite.
    pub fn new(
        inner_radius: f64,
        outer_radius: f64,
        angular_width: f64,
        heading: SectorHeading,
    ) -> Result<Self, CoreError> {
        let inner_radius = non_negative("annulus_sector inner_radius", inner_radius)?;
        let outer_radius = positive("annulus_sector outer_radius", outer_radius)?;
        if outer_radius < inner_radius {
            return Err(CoreError::InvalidParameter {
                name: "annulus_sector outer_radius",
                value: outer_radius,
                expected: "a number ≥ inner_radius",
            });
        }
        if !(angular_width.is_finite() && angular_width > 0.0 && angular_width <= TAU) {
            return Err(CoreError::InvalidParameter {
                name: "annulus_sector angular_width",
                value: angular_width,
                expected: "a finite angle in (0, 2π] rad",
            });
        }
        if let SectorHeading::Fixed(angle) = heading {
            if !angle.is_finite() {
                return Err(CoreError::InvalidParameter {
                    name: "annulus_sector heading",
                    value: angle,
                    expected: "a finite angle [rad]",
                });
            }
        }
        Ok(Self {
            inner_radius,
            outer_radius,
            angular_width,
            heading,
        })
    }

    /// The inner radius \[m\].
    pub fn inner_radius(&self) -> f64 {
        self.inner_radius
    }

    /// The outer radius \[m\].
    pub fn outer_radius(&self) -> f64 {
        self.outer_radius
    }

    /// The angular width \[rad\].
    pub fn angular_width(&self) -> f64 {
        self.angular_width
    }

    /// Which way the sector opens.
    pub fn heading(&self) -> SectorHeading {
        self.heading
    }

    /// The heading angle \[rad\] of the sector's bisector for the reference
    /// `references[index]` and an agent at `agent` (all references matter only to
    /// [`SectorHeading::AwayFromGroup`]).
    ///
    /// # Panics
    /// If `index` is out of range of `references`.
    pub fn heading_angle(&self, references: &[Vec2], index: usize, agent: Vec2) -> f64 {
        let center = references[index];
        let away = center - agent;
        match self.heading {
            SectorHeading::Fixed(angle) => angle,
            SectorHeading::AwayFromAgent if away.norm() > SAME_POINT => away.y.atan2(away.x),
            SectorHeading::AwayFromAgent => 0.0,
            SectorHeading::TowardAgent if away.norm() > SAME_POINT => (-away.y).atan2(-away.x),
            SectorHeading::TowardAgent => std::f64::consts::PI,
            SectorHeading::AwayFromGroup => {
                let sum = references.iter().fold(Vec2::zeros(), |acc, r| acc + r);
                let outward = center - sum / references.len() as f64;
                if outward.norm() > SAME_POINT {
                    outward.y.atan2(outward.x)
                } else {
                    0.0
                }
            }
        }
    }

    /// The target for the reference `references[index]`, an agent at `agent` and parameters
    /// `ρ′, φ′ ∈ [0, 1]`.
    ///
    /// # Panics
    /// If `index` is out of range of `references`.
    pub fn map(
        &self,
        references: &[Vec2],
        index: usize,
        agent: Vec2,
        rho_unit: f64,
        phi_unit: f64,
    ) -> Vec2 {
        let r = self.inner_radius + rho_unit * (self.outer_radius - self.inner_radius);
        let alpha =
            self.heading_angle(references, index, agent) + (phi_unit - 0.5) * self.angular_width;
        references[index] + r * Vec2::new(alpha.cos(), alpha.sin())
    }
}

#[typetag::serde(name = "annulus_sector")]
impl RoiSpace for AnnulusSector {
    fn n_params(&self) -> usize {
        2
    }

    fn target(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Vec2 {
        self.map(
            references,
            action.index,
            scene.agent.position,
            action.params[0],
            action.params[1],
        )
    }

    fn bounding_radius(&self) -> Option<f64> {
        Some(self.outer_radius)
    }
}

// ---------------------------------------------------------------------------------------------
// Voronoi-restricted disk
// ---------------------------------------------------------------------------------------------

/// The paper's disk ROI, restricted to the agent's Voronoi cell.
///
/// The disk target `d = c + r′·radius·[cos 2πθ′, sin 2πθ′]` is computed as in
/// [`DiskRoi`](crate::DiskRoi); the target is then the point of `disk ∩ cell` nearest to `d`
/// (so `d` itself whenever `d` is in the cell). The cell is the agent's Voronoi cell with
/// respect to the neighbours of its [`Scene`], each bisector moved `margin` towards the agent:
/// `{x : (x − m_j)·n_j ≤ −min(margin, ½‖q_j − p‖)}` for every neighbour at `q_j`, with `p` the
/// agent's position, `m_j = (p + q_j)/2` and `n_j = (q_j − p)/‖q_j − p‖`. The cap on the
/// margin keeps the agent's own position in its cell, so the cell is never empty; a neighbour
/// on top of the agent (closer than 1 nm) is ignored.
///
/// When the disk does not reach the cell at all (the reference is deep in another agent's
/// cell), the target is the point of the cell nearest to `d`: the agent goes as far towards
/// the ROI as its cell lets it. With no neighbours this is exactly [`DiskRoi`](crate::DiskRoi).
///
/// For a fixed scene the target is a projection onto a fixed convex set, hence a continuous
/// (1-Lipschitz) function of the disk target.
///
/// In files: `{"type": "voronoi_disk", "radius": 10, "margin": 1}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "VoronoiDiskFields", deny_unknown_fields)]
pub struct VoronoiDisk {
    radius: f64,
    margin: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VoronoiDiskFields {
    radius: f64,
    margin: f64,
}

impl TryFrom<VoronoiDiskFields> for VoronoiDisk {
    type Error = CoreError;
    fn try_from(f: VoronoiDiskFields) -> Result<Self, CoreError> {
        VoronoiDisk::new(f.radius, f.margin)
    }
}

/// A closed half-plane `n·x ≤ b` with `‖n‖ = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    /// Outward unit normal.
    pub normal: Vec2,
    /// Offset: the boundary is `normal·x = offset`.
    pub offset: f64,
}

impl HalfPlane {
    /// How far `x` lies outside the half-plane (negative inside).
    pub fn violation(&self, x: Vec2) -> f64 {
        self.normal.dot(&x) - self.offset
    }

    /// The point of the boundary line nearest to `x`.
    fn project(&self, x: Vec2) -> Vec2 {
        x - self.violation(x) * self.normal
    }
}

impl VoronoiDisk {
    /// A disk of `radius` \[m\] around the reference, clipped to the agent's Voronoi cell with
    /// its bisectors moved `margin` \[m\] towards the agent.
    ///
    /// # Errors
    /// `radius` not finite or not positive; `margin` not finite or negative.
    pub fn new(radius: f64, margin: f64) -> Result<Self, CoreError> {
        Ok(Self {
            radius: positive("voronoi_disk radius", radius)?,
            margin: non_negative("voronoi_disk margin", margin)?,
        })
    }

    /// The disk's radius \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// How far each bisector is moved towards the agent \[m\].
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The half-planes whose intersection is the agent's (shrunk) Voronoi cell in `scene`.
    pub fn cell<'a>(&self, scene: &'a Scene) -> impl Iterator<Item = HalfPlane> + Clone + 'a {
        let p = scene.agent.position;
        let margin = self.margin;
        scene.neighbours.iter().filter_map(move |nb| {
            let d = nb.state.position - p;
            let dist = d.norm();
            // Also skips non-finite neighbour positions: they bound nothing.
            if !(dist.is_finite() && dist > SAME_POINT) {
                return None;
            }
            let normal = d / dist;
            Some(HalfPlane {
                normal,
                offset: normal.dot(&p) + 0.5 * dist - margin.min(0.5 * dist),
            })
        })
    }

    /// The target for reference `center`, parameters `r′, θ′ ∈ [0, 1]` and the agent's scene.
    pub fn map(&self, center: Vec2, r_unit: f64, theta_unit: f64, scene: &Scene) -> Vec2 {
        let desired = disk_point(center, self.radius, r_unit, theta_unit);
        let cell = self.cell(scene);
        let tol = feasibility_tolerance(desired);
        if cell.clone().all(|h| h.violation(desired) <= tol) {
            return desired;
        }
        // Does the disk reach the cell? Then the nearest point of their intersection.
        let reaches = project_convex(center, cell.clone(), None)
            .is_some_and(|nearest| (nearest - center).norm() <= self.radius + tol);
        if reaches {
            if let Some(t) = project_convex(desired, cell.clone(), Some((center, self.radius))) {
                return t;
            }
        }
        // Otherwise as close to the ROI as the cell allows (the cell holds the agent).
        project_convex(desired, cell, None).unwrap_or(scene.agent.position)
    }
}

#[typetag::serde(name = "voronoi_disk")]
impl RoiSpace for VoronoiDisk {
    fn n_params(&self) -> usize {
        2
    }

    fn target(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Vec2 {
        self.map(
            references[action.index],
            action.params[0],
            action.params[1],
            scene,
        )
    }

    fn bounding_radius(&self) -> Option<f64> {
        Some(self.radius)
    }
}

fn feasibility_tolerance(x: Vec2) -> f64 {
    1e-9 * x.norm().max(1.0)
}

/// The Euclidean projection of `x` onto the intersection of `planes` and, if given, the disk
/// `(center, radius)`; `None` if no candidate is feasible (an empty set).
///
/// In the plane the projection lies on a face of the set: the interior (`x` itself), an edge
/// (the projection onto one line or onto the circle) or a vertex (two lines, or a line and the
/// circle). Every candidate of each kind is computed, and the nearest feasible one is the
/// projection. `O(m³)` for `m` half-planes — meant for a handful of neighbours.
fn project_convex(
    x: Vec2,
    planes: impl Iterator<Item = HalfPlane> + Clone,
    disk: Option<(Vec2, f64)>,
) -> Option<Vec2> {
    let feasible = |y: Vec2| {
        let tol = feasibility_tolerance(y);
        planes.clone().all(|h| h.violation(y) <= tol)
            && disk.is_none_or(|(c, r)| (y - c).norm() <= r + tol)
    };
    let mut best: Option<(f64, Vec2)> = None;
    let mut consider = |y: Vec2| {
        if y.x.is_finite() && y.y.is_finite() && feasible(y) {
            let d = (y - x).norm_squared();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, y));
            }
        }
    };
    consider(x);
    if let Some((c, r)) = disk {
        let v = x - c;
        if v.norm() > SAME_POINT {
            consider(c + r * v / v.norm());
        }
    }
    for (i, a) in planes.clone().enumerate() {
        consider(a.project(x));
        if let Some((c, r)) = disk {
            // The line `a` meets the circle at `foot ± h·tangent`.
            let s = a.violation(c);
            let h2 = r * r - s * s;
            if h2 >= 0.0 {
                let foot = c - s * a.normal;
                let tangent = Vec2::new(-a.normal.y, a.normal.x);
                consider(foot + h2.sqrt() * tangent);
                consider(foot - h2.sqrt() * tangent);
            }
        }
        for b in planes.clone().skip(i + 1) {
            let det = a.normal.x * b.normal.y - a.normal.y * b.normal.x;
            if det.abs() > 1e-12 {
                consider(Vec2::new(
                    (a.offset * b.normal.y - b.offset * a.normal.y) / det,
                    (a.normal.x * b.offset - b.normal.x * a.offset) / det,
                ));
            }
        }
    }
    best.map(|(_, y)| y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{AgentState, ControlLimits, DiskRoi, Neighbour};
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn scene_at(agent: Vec2, neighbours: &[Vec2]) -> Scene {
        let mut scene = Scene::new(
            0,
            AgentState::new(agent, Vec2::zeros()),
            ControlLimits {
                max_acceleration: 1.0,
                max_speed: 1.0,
            },
            1.0,
        );
        scene.neighbours = neighbours
            .iter()
            .map(|q| Neighbour {
                state: AgentState::new(*q, Vec2::zeros()),
                planned_positions: Vec::new(),
                agent_idx: None,
            })
            .collect();
        scene
    }

    /// Signed angle from `a` to `b` in `(−π, π]`.
    fn angle_between(a: Vec2, b: Vec2) -> f64 {
        (a.x * b.y - a.y * b.x).atan2(a.dot(&b))
    }

    // --- annulus sector --------------------------------------------------------------------

    #[test]
    fn annulus_sector_maps_edges_and_bisector() {
        let roi = AnnulusSector::new(2.0, 6.0, PI, SectorHeading::AwayFromAgent).unwrap();
        let c = Vec2::new(5.0, 0.0);
        let agent = Vec2::zeros();
        // Bisector, inner edge: 2 m beyond the reference, away from the agent.
        assert!((roi.map(&[c], 0, agent, 0.0, 0.5) - Vec2::new(7.0, 0.0)).norm() < 1e-12);
        // Bisector, outer edge.
        assert!((roi.map(&[c], 0, agent, 1.0, 0.5) - Vec2::new(11.0, 0.0)).norm() < 1e-12);
        // φ′ = 0 and 1: the sector's edges, ±90° from the bisector.
        assert!((roi.map(&[c], 0, agent, 1.0, 0.0) - Vec2::new(5.0, -6.0)).norm() < 1e-12);
        assert!((roi.map(&[c], 0, agent, 1.0, 1.0) - Vec2::new(5.0, 6.0)).norm() < 1e-12);
        // Towards the agent: the near side.
        let near = AnnulusSector::new(2.0, 6.0, PI, SectorHeading::TowardAgent).unwrap();
        assert!((near.map(&[c], 0, agent, 0.0, 0.5) - Vec2::new(3.0, 0.0)).norm() < 1e-12);
        // A fixed heading ignores the agent.
        let north = AnnulusSector::new(1.0, 3.0, 1.0, SectorHeading::Fixed(PI / 2.0)).unwrap();
        for agent in [Vec2::zeros(), Vec2::new(-9.0, 4.0)] {
            assert!((north.map(&[c], 0, agent, 1.0, 0.5) - Vec2::new(5.0, 3.0)).norm() < 1e-12);
        }
        // An agent on the reference: a defined, finite heading.
        let t = roi.map(&[c], 0, c, 0.0, 0.5);
        assert!((t - Vec2::new(7.0, 0.0)).norm() < 1e-12, "{t}");
        assert_eq!(roi.bounding_radius(), Some(6.0));
    }

    #[test]
    fn away_from_group_opens_outwards_from_the_centroid() {
        let roi = AnnulusSector::new(1.0, 3.0, PI, SectorHeading::AwayFromGroup).unwrap();
        // Centroid (2, 0): the first reference's outside is −x, the second's +y, whatever the
        // agent's position.
        let refs = [
            Vec2::new(0.0, 0.0),
            Vec2::new(2.0, 3.0),
            Vec2::new(4.0, -3.0),
        ];
        for agent in [Vec2::zeros(), Vec2::new(10.0, -7.0)] {
            let t = roi.map(&refs, 0, agent, 1.0, 0.5);
            assert!((t - Vec2::new(-3.0, 0.0)).norm() < 1e-12, "{t}");
            let t = roi.map(&refs, 1, agent, 0.0, 0.5);
            assert!((t - Vec2::new(2.0, 4.0)).norm() < 1e-12, "{t}");
        }
        // A reference on the centroid (or alone): a defined heading, +x.
        let t = roi.map(&[Vec2::new(1.0, 1.0)], 0, Vec2::zeros(), 0.0, 0.5);
        assert!((t - Vec2::new(2.0, 1.0)).norm() < 1e-12, "{t}");
        let action = HybridAction {
            index: 2,
            params: vec![1.0, 0.5],
        };
        let t = roi.target(&action, &refs, &scene_at(Vec2::new(-5.0, 5.0), &[]));
        // (4, −3) − (2, 0) = (2, −3): 3 m further along it.
        let expected = Vec2::new(4.0, -3.0) + 3.0 * Vec2::new(2.0, -3.0).normalize();
        assert!((t - expected).norm() < 1e-12, "{t}");
        let back: SectorHeading = serde_json::from_str(r#""away_from_group""#).unwrap();
        assert_eq!(back, SectorHeading::AwayFromGroup);
    }

    #[test]
    fn full_ring_without_hole_is_a_turned_disk() {
        let ring = AnnulusSector::new(0.0, 4.0, TAU, SectorHeading::Fixed(0.3)).unwrap();
        let disk = DiskRoi::new(4.0).unwrap();
        let c = Vec2::new(-1.0, 2.0);
        for (r, th) in [(0.0, 0.1), (0.5, 0.25), (1.0, 0.9), (0.3, 0.0)] {
            // α = 0.3 + (φ′ − ½)·2π = 2π·φ′ + (0.3 − π).
            let shift = (0.3 - PI) / TAU;
            let a = ring.map(&[c], 0, Vec2::zeros(), r, th);
            let b = disk.map(c, r, th + shift);
            assert!((a - b).norm() < 1e-9, "{a} vs {b}");
        }
    }

    proptest! {
        #[test]
        fn annulus_targets_lie_in_the_sector(
            inner in 0.0..5.0f64, extra in 0.0..10.0f64, width in 0.01..=TAU,
            rho in 0.0..=1.0f64, phi in 0.0..=1.0f64,
            cx in -20.0..20.0f64, cy in -20.0..20.0f64, ax in -20.0..20.0f64, ay in -20.0..20.0f64,
        ) {
            let outer = (inner + extra).max(0.01);
            let roi = AnnulusSector::new(inner, outer, width, SectorHeading::AwayFromAgent).unwrap();
            let (c, agent) = (Vec2::new(cx, cy), Vec2::new(ax, ay));
            let t = roi.map(&[c], 0, agent, rho, phi);
            let d = (t - c).norm();
            prop_assert!(d >= inner - 1e-9 && d <= outer + 1e-9, "{d} not in [{inner}, {outer}]");
            if d > 1e-6 && (c - agent).norm() > 1e-6 {
                let off = angle_between(c - agent, t - c).abs();
                prop_assert!(off <= 0.5 * width + 1e-9, "{off} off the bisector, width {width}");
                // A sector at most a half-plane wide lies beyond the reference: never closer
                // to the agent than the reference.
                if width <= PI {
                    prop_assert!((t - agent).norm() >= (c - agent).norm() - 1e-9);
                }
            }
        }

        #[test]
        fn annulus_targets_move_continuously_with_the_parameters(
            inner in 0.0..5.0f64, extra in 0.01..10.0f64, width in 0.01..=TAU,
            rho in 0.0..=1.0f64, phi in 0.0..=1.0f64, drho in -0.05..0.05f64, dphi in -0.05..0.05f64,
        ) {
            let outer = inner + extra;
            let roi = AnnulusSector::new(inner, outer, width, SectorHeading::TowardAgent).unwrap();
            let (c, agent) = (Vec2::new(1.0, -2.0), Vec2::new(-3.0, 4.0));
            let (rho2, phi2) = ((rho + drho).clamp(0.0, 1.0), (phi + dphi).clamp(0.0, 1.0));
            let a = roi.map(&[c], 0, agent, rho, phi);
            let b = roi.map(&[c], 0, agent, rho2, phi2);
            // Lipschitz bound: radial step plus arc length at the outer radius.
            let bound = (outer - inner) * (rho - rho2).abs() + outer * width * (phi - phi2).abs();
            prop_assert!((a - b).norm() <= bound + 1e-9, "{} > {bound}", (a - b).norm());
        }
    }

    #[test]
    fn full_ring_closes_up() {
        let roi = AnnulusSector::new(1.0, 3.0, TAU, SectorHeading::AwayFromAgent).unwrap();
        let (c, agent) = (Vec2::new(2.0, 2.0), Vec2::new(0.0, 1.0));
        for rho in [0.0, 0.4, 1.0] {
            let a = roi.map(&[c], 0, agent, rho, 0.0);
            let b = roi.map(&[c], 0, agent, rho, 1.0);
            assert!((a - b).norm() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn annulus_sector_rejects_bad_input_and_names_the_field() {
        let h = SectorHeading::AwayFromAgent;
        let cases = [
            (AnnulusSector::new(-1.0, 2.0, 1.0, h), "inner_radius"),
            (AnnulusSector::new(f64::NAN, 2.0, 1.0, h), "inner_radius"),
            (AnnulusSector::new(1.0, 0.0, 1.0, h), "outer_radius"),
            (AnnulusSector::new(3.0, 2.0, 1.0, h), "outer_radius"),
            (
                AnnulusSector::new(1.0, f64::INFINITY, 1.0, h),
                "outer_radius",
            ),
            (AnnulusSector::new(1.0, 2.0, 0.0, h), "angular_width"),
            (AnnulusSector::new(1.0, 2.0, 7.0, h), "angular_width"),
            (AnnulusSector::new(1.0, 2.0, f64::NAN, h), "angular_width"),
            (
                AnnulusSector::new(1.0, 2.0, 1.0, SectorHeading::Fixed(f64::NAN)),
                "heading",
            ),
        ];
        for (result, field) in cases {
            let err = result.unwrap_err().to_string();
            assert!(
                err.contains("annulus_sector") && err.contains(field),
                "{err}"
            );
        }
        // Equal radii (a ring of one radius) and a full ring are fine.
        AnnulusSector::new(2.0, 2.0, TAU, h).unwrap();
    }

    #[test]
    fn annulus_sector_serde_round_trips_and_validates() {
        let roi: Box<dyn RoiSpace> =
            Box::new(AnnulusSector::new(1.5, 4.0, 2.0, SectorHeading::Fixed(0.5)).unwrap());
        let json = serde_json::to_string(&roi).unwrap();
        assert_eq!(
            json,
            r#"{"type":"annulus_sector","inner_radius":1.5,"outer_radius":4.0,"angular_width":2.0,"heading":{"fixed":0.5}}"#
        );
        let back: Box<dyn RoiSpace> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        let toml_text = r#"
            type = "annulus_sector"
            inner_radius = 2.0
            outer_radius = 8.0
            angular_width = 3.0
            heading = "away_from_agent"
        "#;
        let from_toml: Box<dyn RoiSpace> = toml::from_str(toml_text).unwrap();
        assert_eq!(from_toml.bounding_radius(), Some(8.0));
        let fixed: AnnulusSector = toml::from_str(
            "inner_radius = 0\nouter_radius = 1\nangular_width = 1\nheading = { fixed = 2.0 }",
        )
        .unwrap();
        assert_eq!(fixed.heading(), SectorHeading::Fixed(2.0));
        for (bad, needle) in [
            (
                r#"{"type":"annulus_sector","inner_radius":5,"outer_radius":4,"angular_width":1,"heading":"toward_agent"}"#,
                "outer_radius",
            ),
            (
                r#"{"type":"annulus_sector","inner_radius":1,"outer_radius":4,"angular_width":1,"heading":"sideways"}"#,
                "sideways",
            ),
            (
                r#"{"type":"annulus_sector","inner_radius":1,"outer_radius":4,"angular_width":1,"heading":"toward_agent","extra":1}"#,
                "extra",
            ),
            (
                r#"{"type":"annulus_sector","inner_radius":1,"outer_radius":4,"heading":"toward_agent"}"#,
                "angular_width",
            ),
        ] {
            let err = serde_json::from_str::<Box<dyn RoiSpace>>(bad)
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{needle}: {err}");
        }
    }

    // --- Voronoi disk ----------------------------------------------------------------------

    #[test]
    fn voronoi_disk_clips_to_the_agents_half_plane() {
        // Agent at the origin, one neighbour at (4, 0): the cell is x ≤ 2 (x ≤ 1 with a 1 m
        // margin).
        let scene = scene_at(Vec2::zeros(), &[Vec2::new(4.0, 0.0)]);
        let roi = VoronoiDisk::new(3.0, 1.0).unwrap();
        let c = Vec2::new(1.0, 1.0);
        // Straight up from the reference: inside the cell, unchanged.
        assert!((roi.map(c, 1.0, 0.25, &scene) - Vec2::new(1.0, 4.0)).norm() < 1e-12);
        // 3 m towards the neighbour, (4, 1): clipped onto the boundary line x = 1.
        let t = roi.map(c, 1.0, 0.0, &scene);
        assert!((t - Vec2::new(1.0, 1.0)).norm() < 1e-9, "{t}");
        // Without neighbours it is the paper's disk.
        let alone = scene_at(Vec2::zeros(), &[]);
        let disk = DiskRoi::new(3.0).unwrap();
        assert_eq!(roi.map(c, 0.7, 0.1, &alone), disk.map(c, 0.7, 0.1));
        assert_eq!(roi.bounding_radius(), Some(3.0));
    }

    #[test]
    fn voronoi_disk_projects_onto_edges_and_vertices() {
        // Cell x ≤ 2; reference (2, 0) on the boundary, radius 2; the disk target at 60°,
        // (3, √3), is outside the cell and projects onto the line at (2, √3), in the disk.
        let scene = scene_at(Vec2::zeros(), &[Vec2::new(4.0, 0.0)]);
        let roi = VoronoiDisk::new(2.0, 0.0).unwrap();
        let c = Vec2::new(2.0, 0.0);
        let t = roi.map(c, 1.0, 1.0 / 6.0, &scene);
        assert!((t - Vec2::new(2.0, 3f64.sqrt())).norm() < 1e-9, "{t}");
        // Reference (3, 0) outside the cell: the disk target at ±80° projects onto the line
        // outside the disk, so the nearest point of disk ∩ cell is where the line meets the
        // circle, (2, ±√3).
        for (theta, sign) in [(80.0 / 360.0, 1.0), (280.0 / 360.0, -1.0)] {
            let t = roi.map(Vec2::new(3.0, 0.0), 1.0, theta, &scene);
            assert!(
                (t - Vec2::new(2.0, sign * 3f64.sqrt())).norm() < 1e-9,
                "{t}"
            );
        }
        // Two neighbours make a wedge: the projection lands on its vertex.
        let scene = scene_at(Vec2::zeros(), &[Vec2::new(4.0, 0.0), Vec2::new(0.0, 4.0)]);
        let roi = VoronoiDisk::new(10.0, 0.0).unwrap();
        let t = roi.map(Vec2::new(5.0, 5.0), 0.0, 0.0, &scene);
        assert!((t - Vec2::new(2.0, 2.0)).norm() < 1e-9, "{t}");
    }

    #[test]
    fn voronoi_disk_out_of_reach_goes_as_far_as_the_cell_allows() {
        // The reference is deep in the neighbour's cell: the disk (radius 1 around (8, 0))
        // does not reach x ≤ 2; the target is the point of the cell nearest the disk target.
        let scene = scene_at(Vec2::zeros(), &[Vec2::new(4.0, 0.0)]);
        let roi = VoronoiDisk::new(1.0, 0.0).unwrap();
        let t = roi.map(Vec2::new(8.0, 0.0), 1.0, 0.25, &scene);
        assert!((t - Vec2::new(2.0, 1.0)).norm() < 1e-9, "{t}");
        // A neighbour on top of the agent, and non-finite neighbours, bound nothing.
        let scene = scene_at(Vec2::zeros(), &[Vec2::zeros(), Vec2::new(f64::NAN, 1.0)]);
        let t = roi.map(Vec2::new(8.0, 0.0), 1.0, 0.25, &scene);
        assert!((t - Vec2::new(8.0, 1.0)).norm() < 1e-9, "{t}");
        // A neighbour closer than twice the margin: the agent's own position stays in its cell.
        let scene = scene_at(Vec2::zeros(), &[Vec2::new(0.5, 0.0)]);
        let roi = VoronoiDisk::new(1.0, 3.0).unwrap();
        let t = roi.map(Vec2::new(8.0, 0.0), 0.0, 0.0, &scene);
        assert!(t.x <= 1e-9 && t.x.is_finite() && t.y.is_finite(), "{t}");
    }

    #[test]
    fn projection_handles_points_outside_the_disk_and_empty_sets() {
        let none = std::iter::empty::<HalfPlane>();
        let disk = Some((Vec2::zeros(), 2.0));
        assert_eq!(
            project_convex(Vec2::new(5.0, 0.0), none.clone(), disk),
            Some(Vec2::new(2.0, 0.0))
        );
        // Disk ∩ {y ≤ −1}: from (0, 5) the nearest point is the chord's midpoint (0, −1).
        let below = [HalfPlane {
            normal: Vec2::new(0.0, 1.0),
            offset: -1.0,
        }];
        let t = project_convex(Vec2::new(0.0, 5.0), below.iter().copied(), disk).unwrap();
        assert!((t - Vec2::new(0.0, -1.0)).norm() < 1e-12, "{t}");
        // Disk ∩ {y ≤ −3} is empty.
        let far = [HalfPlane {
            normal: Vec2::new(0.0, 1.0),
            offset: -3.0,
        }];
        assert_eq!(
            project_convex(Vec2::zeros(), far.iter().copied(), disk),
            None
        );
    }

    fn neighbours_strategy() -> impl Strategy<Value = Vec<(f64, f64)>> {
        prop::collection::vec((-15.0..15.0f64, -15.0..15.0f64), 0..4)
    }

    proptest! {
        #[test]
        fn voronoi_targets_lie_in_the_cell_and_are_nearest(
            nbs in neighbours_strategy(),
            ax in -10.0..10.0f64, ay in -10.0..10.0f64, cx in -15.0..15.0f64, cy in -15.0..15.0f64,
            radius in 0.5..12.0f64, margin in 0.0..2.0f64,
            r in 0.0..=1.0f64, th in 0.0..=1.0f64,
            probes in prop::collection::vec((0.0..=1.0f64, 0.0..=1.0f64), 16),
        ) {
            let nbs: Vec<Vec2> = nbs.into_iter().map(|(x, y)| Vec2::new(x, y)).collect();
            let scene = scene_at(Vec2::new(ax, ay), &nbs);
            let roi = VoronoiDisk::new(radius, margin).unwrap();
            let c = Vec2::new(cx, cy);
            let t = roi.map(c, r, th, &scene);
            let d = disk_point(c, radius, r, th);
            prop_assert!(t.x.is_finite() && t.y.is_finite());
            for h in roi.cell(&scene) {
                prop_assert!(h.violation(t) <= 1e-7, "target {t} outside the cell by {}", h.violation(t));
            }
            let in_cell = |y: Vec2| roi.cell(&scene).all(|h| h.violation(y) <= 0.0);
            if in_cell(d) {
                prop_assert!((t - d).norm() < 1e-12);
            }
            // Whenever some point of the disk lies in the cell, the target is in the disk and
            // no point of disk ∩ cell is nearer to the disk target.
            let disk_points: Vec<Vec2> = probes
                .iter()
                .map(|(pr, pt)| disk_point(c, radius, *pr, *pt))
                .filter(|y| in_cell(*y))
                .collect();
            if !disk_points.is_empty() {
                prop_assert!((t - c).norm() <= radius + 1e-7, "{t} outside the disk");
                for y in disk_points {
                    prop_assert!((t - d).norm() <= (y - d).norm() + 1e-7,
                        "{y} is nearer to {d} than the target {t}");
                }
            }
        }

        #[test]
        fn voronoi_targets_move_continuously_with_the_parameters(
            nbs in neighbours_strategy(),
            radius in 0.5..12.0f64, margin in 0.0..2.0f64,
            r in 0.0..=1.0f64, th in 0.0..=1.0f64, dr in -0.05..0.05f64, dth in -0.05..0.05f64,
        ) {
            let nbs: Vec<Vec2> = nbs.into_iter().map(|(x, y)| Vec2::new(x, y)).collect();
            let scene = scene_at(Vec2::new(0.5, -0.5), &nbs);
            let roi = VoronoiDisk::new(radius, margin).unwrap();
            let c = Vec2::new(3.0, 2.0);
            let (r2, th2) = ((r + dr).clamp(0.0, 1.0), (th + dth).clamp(0.0, 1.0));
            let a = roi.map(c, r, th, &scene);
            let b = roi.map(c, r2, th2, &scene);
            // A projection onto a fixed convex set does not stretch distances.
            let da = disk_point(c, radius, r, th);
            let db = disk_point(c, radius, r2, th2);
            prop_assert!((a - b).norm() <= (da - db).norm() + 1e-7,
                "{} > {}", (a - b).norm(), (da - db).norm());
        }
    }

    #[test]
    fn voronoi_disk_rejects_bad_input_and_round_trips() {
        for (result, field) in [
            (VoronoiDisk::new(0.0, 1.0), "radius"),
            (VoronoiDisk::new(f64::NAN, 1.0), "radius"),
            (VoronoiDisk::new(1.0, -0.1), "margin"),
            (VoronoiDisk::new(1.0, f64::INFINITY), "margin"),
        ] {
            let err = result.unwrap_err().to_string();
            assert!(err.contains("voronoi_disk") && err.contains(field), "{err}");
        }
        let roi: Box<dyn RoiSpace> = Box::new(VoronoiDisk::new(10.0, 1.5).unwrap());
        let json = serde_json::to_string(&roi).unwrap();
        assert_eq!(
            json,
            r#"{"type":"voronoi_disk","radius":10.0,"margin":1.5}"#
        );
        let back: Box<dyn RoiSpace> = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
        // Cloning a boxed design keeps it.
        let copy = back.clone();
        assert_eq!(serde_json::to_string(&copy).unwrap(), json);
        for (bad, needle) in [
            (
                r#"{"type":"voronoi_disk","radius":10,"margin":-1}"#,
                "margin",
            ),
            (r#"{"type":"voronoi_disk","radius":10}"#, "margin"),
            (
                r#"{"type":"voronoi_disk","radius":10,"margin":1,"radious":2}"#,
                "radious",
            ),
        ] {
            let err = serde_json::from_str::<Box<dyn RoiSpace>>(bad)
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{needle}: {err}");
        }
    }
}
