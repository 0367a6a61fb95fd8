//! Regions of interest: how a policy's hybrid action becomes a target point.

use std::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::positive;
use crate::{CoreError, HybridAction, Scene, Vec2};

/// Maps a hybrid action (reference index + parameters in `[0, 1]`) to a target point.
///
/// Implementations are plain data and serialisable: tag an impl with `#[typetag::serde]` to
/// let experiment files name it (`{"type": "disk", "radius": 10.0}`). A minimal impl is
/// [`n_params`](Self::n_params) and [`target`](Self::target); implementations must be `Clone`
/// (through [`DynClone`](dyn_clone::DynClone), so that `Box<dyn RoiSpace>` is `Clone` too).
/// [`roi_designs`](crate::roi_designs) holds more designs, and `docs/tutorials/custom_roi.md`
/// walks through writing one.
#[typetag::serde(tag = "type")]
pub trait RoiSpace: std::fmt::Debug + Send + Sync + dyn_clone::DynClone {
    /// Number of continuous parameters the policy outputs.
    fn n_params(&self) -> usize;

    /// The target point for `action`, given the reference points and the agent's scene.
    /// `action` has already been checked against the action spec: its index is a valid
    /// reference and its parameters lie in `[0, 1]`.
    fn target(&self, action: &HybridAction, references: &[Vec2], scene: &Scene) -> Vec2;

    /// Called once per episode, with a seed, before the first action (e.g. to draw a
    /// randomised radius). The default does nothing.
    fn reset(&mut self, _seed: u64) {}

    /// The radius of a disk around the chosen reference that holds every target this ROI can
    /// produce, when there is one (renderers draw that disk). The default is `None`.
    fn bounding_radius(&self) -> Option<f64> {
        None
    }
}

dyn_clone::clone_trait_object!(RoiSpace);

/// The paper's ROI: a disk of radius `radius` around the chosen reference,
/// `τ = p_c + r′·radius·[cos 2πθ′, sin 2πθ′]` for parameters `(r′, θ′)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DiskRoiFields", deny_unknown_fields)]
pub struct DiskRoi {
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DiskRoiFields {
    radius: f64,
}

impl TryFrom<DiskRoiFields> for DiskRoi {
    type Error = CoreError;
    fn try_from(fields: DiskRoiFields) -> Result<Self, CoreError> {
        DiskRoi::new(fields.radius)
    }
}

impl DiskRoi {
    /// A disk ROI of `radius` metres (the paper uses 10 m).
    ///
    /// # Errors
    /// `radius` not finite or not positive.
    pub fn new(radius: f64) -> Result<Self, CoreError> {
        Ok(Self {
            radius: positive("ROI radius", radius)?,
        })
    }

    /// The disk's radius \[m\].
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The target for reference point `center` and parameters `r′, θ′ ∈ [0, 1]`.
    pub fn map(&self, center: Vec2, r_unit: f64, theta_unit: f64) -> Vec2 {
        disk_point(center, self.radius, r_unit, theta_unit)
    }
}

/// The paper's ROI mapping: `center + r′·radius·[cos 2πθ′, sin 2πθ′]`, for ROI designs that
/// choose their radius themselves (e.g. per episode).
pub fn disk_point(center: Vec2, radius: f64, r_unit: f64, theta_unit: f64) -> Vec2 {
    let theta = TAU * theta_unit;
    center + r_unit * radius * Vec2::new(theta.cos(), theta.sin())
}

#[typetag::serde(name = "disk")]
impl RoiSpace for DiskRoi {
    fn n_params(&self) -> usize {
        2
    }

    fn target(&self, action: &HybridAction, references: &[Vec2], _scene: &Scene) -> Vec2 {
        self.map(references[action.index], action.params[0], action.params[1])
    }

    fn bounding_radius(&self) -> Option<f64> {
        Some(self.radius)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn scene() -> Scene {
        crate::testing::unit_scene()
    }

    #[test]
    fn disk_roi_matches_the_paper_formula() {
        let roi = DiskRoi::new(10.0).unwrap();
        let refs = [Vec2::new(1.0, 1.0), Vec2::new(-3.0, 2.0)];
        // r' = 0.5, θ' = 0.25 → 5 m straight "up" from the second reference.
        let t = roi.target(&HybridAction::new(1, [0.5, 0.25]), &refs, &scene());
        assert!((t - Vec2::new(-3.0, 7.0)).norm() < 1e-12, "{t}");
        // r' = 0 → the reference itself, whatever θ'.
        let t = roi.target(&HybridAction::new(0, [0.0, 0.7]), &refs, &scene());
        assert_eq!(t, refs[0]);
        // θ' = 0 and θ' = 1 are the same direction.
        let a = roi.map(Vec2::zeros(), 1.0, 0.0);
        let b = roi.map(Vec2::zeros(), 1.0, 1.0);
        assert!((a - b).norm() < 1e-12 && (a - Vec2::new(10.0, 0.0)).norm() < 1e-12);
    }

    proptest! {
        #[test]
        fn disk_roi_targets_lie_in_the_disk(r in 0.0..=1.0f64, th in 0.0..=1.0f64,
                                             cx in -20.0..20.0f64, cy in -20.0..20.0f64,
                                             radius in 0.1..30.0f64) {
            let roi = DiskRoi::new(radius).unwrap();
            let c = Vec2::new(cx, cy);
            let t = roi.map(c, r, th);
            prop_assert!(((t - c).norm() - r * radius).abs() < 1e-9);
        }
    }

    #[test]
    fn disk_roi_rejects_bad_radius_and_names_it() {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = DiskRoi::new(bad).unwrap_err();
            assert!(err.to_string().contains("ROI radius"), "{err}");
        }
        let err = serde_json::from_str::<Box<dyn RoiSpace>>(r#"{"type":"disk","radius":-2}"#)
            .unwrap_err();
        assert!(err.to_string().contains("ROI radius"), "{err}");
    }

    #[test]
    fn roi_plugins_round_trip_and_unknown_names_are_clear() {
        let roi: Box<dyn RoiSpace> = Box::new(DiskRoi::new(7.5).unwrap());
        let json = serde_json::to_string(&roi).unwrap();
        assert_eq!(json, r#"{"type":"disk","radius":7.5}"#);
        let back: Box<dyn RoiSpace> = serde_json::from_str(&json).unwrap();
        assert_eq!(back.n_params(), 2);
        let err = serde_json::from_str::<Box<dyn RoiSpace>>(r#"{"type":"blob","radius":1}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("blob") && err.contains("disk"), "{err}");
        let err = serde_json::from_str::<Box<dyn RoiSpace>>(r#"{"type":"disk","radius":1,"x":2}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains('x'), "{err}");
    }
}
