//! Geometry: where world metres go in the image, in pixels.

use super::super::record::EpisodeRecord;
use super::RenderOptions;
use super::style::MARGIN;

/// Where things go in the image.
pub(super) struct Canvas {
    pub(super) width: f64,
    pub(super) height: f64,
    /// y of the top edge of the square the world is drawn in.
    pub(super) top: f64,
    /// Side of that square.
    pub(super) side: f64,
    /// Base font size.
    pub(super) font: f64,
    /// Pixels per metre.
    pub(super) scale: f64,
    /// The world origin in pixels.
    pub(super) origin: [f64; 2],
    /// Coordinates are clamped to ±`limit` metres.
    pub(super) limit: f64,
    /// The world radius used (the record's, or a fallback if it is not a positive number).
    pub(super) radius: f64,
}

impl Canvas {
    pub(super) fn new(record: &EpisodeRecord, options: &RenderOptions) -> Self {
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
    pub(super) fn point(&self, p: [f64; 2]) -> [f64; 2] {
        [
            round2(self.origin[0] + self.coordinate(p[0]) * self.scale),
            round2(self.origin[1] - self.coordinate(p[1]) * self.scale),
        ]
    }

    /// A world length (radius) in pixels: NaN and negatives give 0.
    pub(super) fn length(&self, r: f64) -> f64 {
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

pub(super) fn round2(v: f64) -> f64 {
    if v.is_finite() {
        (v * 100.0).round() / 100.0
    } else {
        0.0
    }
}
