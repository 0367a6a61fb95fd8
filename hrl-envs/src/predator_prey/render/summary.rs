//! The summary: a static picture of the whole episode.

use std::fmt::Write as _;

use super::super::record::EpisodeRecord;
use super::pieces::Icon;
use super::style::{
    CAUGHT_GREY, COLLISION_COLOUR, FADE_PIECES, PREDATOR_STROKE, PREY_STROKE, TEXT_COLOUR,
    predator_colour, prey_colour,
};
use super::svg::{disk, escape, num_attr, push_points, str_attr, triangle};
use super::tracks::PixelEpisode;

/// The legend of the summary.
const SUMMARY_LEGEND: [(Icon, &str); 7] = [
    (Icon::Predator, "predator"),
    (Icon::Prey, "prey"),
    (Icon::Start, "start"),
    (Icon::Caught, "caught (step)"),
    (Icon::Collision, "collision"),
    (Icon::Obstacle, "obstacle"),
    (Icon::Fade, "trail, old → new"),
];

impl PixelEpisode {
    /// The summary picture of the whole episode.
    pub(super) fn summary(&self, record: &EpisodeRecord) -> String {
        self.picture(record, 40, &SUMMARY_LEGEND, |out| {
            self.summary_trails(out);
            self.collisions(out);
            self.starts(out);
            self.finals(out);
            self.statistics(out);
        })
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
                    num_attr(out, "font-size", self.canvas.font * 0.7);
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
        let size = self.canvas.font * 0.75;
        let lines = [
            format!("{} frames, steps {first}–{last}", self.frames()),
            format!(
                "caught {caught}/{}, collisions {collisions}",
                self.prey.len()
            ),
        ];
        for (k, line) in lines.iter().enumerate() {
            out.push_str("<text class=\"stats\"");
            num_attr(out, "x", self.canvas.font * 0.6);
            num_attr(out, "y", self.canvas.top + size * (1.4 + 1.3 * k as f64));
            num_attr(out, "font-size", size);
            str_attr(out, "fill", TEXT_COLOUR);
            out.push('>');
            escape(out, line);
            out.push_str("</text>\n");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::canvas::Canvas;
    use super::super::fixtures::{
        assert_no_non_finite, assert_well_formed, attribute_values, small_record,
    };
    use super::super::svg::push_num;
    use super::super::{RenderOptions, summary_svg};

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
        let canvas = Canvas::new(&record, &RenderOptions::default());
        let p = canvas.point([-4.0, 1.5]);
        let half = (canvas.length(0.5) * 1.1).max(3.0);
        let mut d = String::from("M");
        push_num(&mut d, p[0] - half);
        d.push(',');
        push_num(&mut d, p[1] - half);
        assert!(
            svg.contains(&format!("d=\"{d} ")),
            "cross not at the capture position"
        );
    }
}
