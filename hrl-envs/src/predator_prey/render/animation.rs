//! The animation and its stills: every agent moving frame by frame (SMIL `<animate>`), or the
//! static attributes of one frame.

use std::fmt::Write as _;

use super::super::record::EpisodeRecord;
use super::RenderOptions;
use super::pieces::Icon;
use super::style::{
    CAUGHT_GREY, COLLISION_COLOUR, PREDATOR_STROKE, PREY_STROKE, TEXT_COLOUR, predator_colour,
    prey_colour,
};
use super::svg::{
    digit_at, digits, num_attr, push_flag, push_num, push_points, push_rounded, str_attr, visible,
};
use super::tracks::{PixelEpisode, PredatorTrack, PreyTrack, filled};

/// The legend of the animation and its stills.
const ANIMATION_LEGEND: [(Icon, &str); 7] = [
    (Icon::Predator, "predator"),
    (Icon::Prey, "prey"),
    (Icon::Caught, "caught"),
    (Icon::Obstacle, "obstacle"),
    (Icon::Roi, "ROI"),
    (Icon::Target, "target"),
    (Icon::Collision, "collision"),
];

impl PixelEpisode {
    /// The animation, or a still of one frame ([`Mode`]).
    pub(super) fn animation(
        &self,
        record: &EpisodeRecord,
        options: &RenderOptions,
        mode: Mode,
    ) -> String {
        self.picture(record, 64, &ANIMATION_LEGEND, |out| {
            let base = mode.base();
            self.paths(out);
            if options.trail_steps > 0 {
                self.trail_windows(out, options.trail_steps, mode);
            }
            self.rois(out, mode);
            for (j, prey) in self.prey.iter().enumerate() {
                self.animated_prey(out, j, prey, mode);
            }
            for (i, predator) in self.predators.iter().enumerate() {
                self.animated_predator(out, i, predator, mode);
            }
            self.targets(out, mode);
            self.step_counter(out, mode, base);
        })
    }

    /// The faint full path of every agent.
    fn paths(&self, out: &mut String) {
        out.push_str("<g fill=\"none\" stroke-width=\"1\" stroke-opacity=\"0.25\" stroke-linejoin=\"round\">");
        for (colour, points) in self.agent_paths() {
            out.push_str("<polyline class=\"path\"");
            str_attr(out, "stroke", colour);
            out.push_str(" points=\"");
            push_points(out, points);
            out.push_str("\"/>");
        }
        out.push_str("</g>\n");
    }

    /// The trail of the last `steps` steps of every agent: the full path, dashed so that only the
    /// stretch between frame `f − steps` and frame `f` shows (an animated `stroke-dasharray`).
    fn trail_windows(&self, out: &mut String, steps: usize, mode: Mode) {
        let n = self.frames();
        let dashes = |out: &mut String, arc: &[f64], f: usize| {
            let start = arc[f.saturating_sub(steps)];
            let end = arc[f];
            let total = arc[n - 1];
            out.push_str("0,");
            push_num(out, start);
            out.push(',');
            push_num(out, end - start);
            out.push(',');
            push_num(out, total + 1.0);
        };
        out.push_str(
            "<g fill=\"none\" stroke-width=\"2\" stroke-opacity=\"0.7\" stroke-linejoin=\"round\">",
        );
        let tracks = self
            .predators
            .iter()
            .enumerate()
            .map(|(i, p)| (predator_colour(i), &p.position, &p.arc))
            .chain(
                self.prey
                    .iter()
                    .enumerate()
                    .map(|(j, q)| (prey_colour(j), &q.position, &q.arc)),
            );
        for (colour, points, arc) in tracks {
            out.push_str("<polyline class=\"trail\"");
            str_attr(out, "stroke", colour);
            out.push_str(" stroke-dasharray=\"");
            dashes(out, arc, mode.base());
            out.push_str("\" points=\"");
            push_points(out, points);
            out.push('"');
            mode.close(out, "polyline", "", |out| {
                self.animate(out, "stroke-dasharray", |out, f| dashes(out, arc, f));
            });
        }
        out.push_str("</g>\n");
    }

    /// The ROI disk of every predator that has one in some frame, hidden where it has none.
    fn rois(&self, out: &mut String, mode: Mode) {
        let base = mode.base();
        for (i, predator) in self.predators.iter().enumerate() {
            let Some(roi) = filled(&predator.roi) else {
                continue;
            };
            let colour = predator_colour(i);
            out.push_str("<circle class=\"roi\"");
            num_attr(out, "cx", roi[base].0[0]);
            num_attr(out, "cy", roi[base].0[1]);
            num_attr(out, "r", roi[base].1);
            str_attr(out, "fill", colour);
            str_attr(out, "stroke", colour);
            out.push_str(
                " fill-opacity=\"0.12\" stroke-opacity=\"0.7\" stroke-width=\"1.2\" stroke-dasharray=\"6,4\"",
            );
            num_attr(out, "opacity", visible(predator.roi[base].is_some()));
            mode.close(out, "circle", "\n", |out| {
                self.animate(out, "cx", |out, f| push_num(out, roi[f].0[0]));
                self.animate(out, "cy", |out, f| push_num(out, roi[f].0[1]));
                self.animate(out, "r", |out, f| push_num(out, roi[f].1));
                self.animate(out, "opacity", |out, f| {
                    push_flag(out, predator.roi[f].is_some());
                });
            });
        }
    }

    /// One prey: a disk, hollow and grey once caught, and a cross at the capture position.
    fn animated_prey(&self, out: &mut String, j: usize, prey: &PreyTrack, mode: Mode) {
        let base = mode.base();
        let colour = prey_colour(j);
        let fill = |caught: bool| if caught { "none" } else { colour };
        let stroke = |caught: bool| if caught { CAUGHT_GREY } else { PREY_STROKE };
        out.push_str("<circle class=\"prey\"");
        num_attr(out, "cx", prey.position[base][0]);
        num_attr(out, "cy", prey.position[base][1]);
        num_attr(out, "r", self.body);
        str_attr(out, "fill", fill(prey.caught[base]));
        str_attr(out, "stroke", stroke(prey.caught[base]));
        out.push_str(" stroke-width=\"1.5\"");
        mode.close(out, "circle", "\n", |out| {
            self.animate(out, "cx", |out, f| push_num(out, prey.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, prey.position[f][1]));
            if prey.capture().is_some() {
                self.animate(out, "fill", |out, f| out.push_str(fill(prey.caught[f])));
                self.animate(out, "stroke", |out, f| out.push_str(stroke(prey.caught[f])));
            }
        });
        if let Some(c) = prey.capture() {
            self.cross(out, prey.position[c], self.cross_half(), prey.caught[base]);
            mode.close(out, "path", "\n", |out| {
                self.animate(out, "opacity", |out, f| push_flag(out, prey.caught[f]));
            });
        }
    }

    /// One predator: its capture ring and its body, which flashes yellow on collisions.
    fn animated_predator(&self, out: &mut String, i: usize, predator: &PredatorTrack, mode: Mode) {
        let base = mode.base();
        let colour = predator_colour(i);
        let fill = |collided: bool| if collided { COLLISION_COLOUR } else { colour };
        out.push_str("<circle class=\"capture\"");
        num_attr(out, "cx", predator.position[base][0]);
        num_attr(out, "cy", predator.position[base][1]);
        num_attr(out, "r", self.capture);
        str_attr(out, "stroke", colour);
        out.push_str(
            " fill=\"none\" stroke-width=\"1\" stroke-opacity=\"0.8\" stroke-dasharray=\"3,2\"",
        );
        mode.close(out, "circle", "\n", |out| {
            self.animate(out, "cx", |out, f| push_num(out, predator.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, predator.position[f][1]));
        });
        out.push_str("<circle class=\"predator\"");
        num_attr(out, "cx", predator.position[base][0]);
        num_attr(out, "cy", predator.position[base][1]);
        num_attr(out, "r", self.body);
        str_attr(out, "fill", fill(predator.collided[base]));
        str_attr(out, "stroke", PREDATOR_STROKE);
        out.push_str(" stroke-width=\"2\"");
        mode.close(out, "circle", "\n", |out| {
            self.animate(out, "cx", |out, f| push_num(out, predator.position[f][0]));
            self.animate(out, "cy", |out, f| push_num(out, predator.position[f][1]));
            if predator.collided.iter().any(|&c| c) {
                self.animate(out, "fill", |out, f| {
                    out.push_str(fill(predator.collided[f]));
                });
            }
        });
    }

    /// The current target of every predator that has one in some frame: a small square.
    fn targets(&self, out: &mut String, mode: Mode) {
        let base = mode.base();
        let half = self.target_half();
        for (i, predator) in self.predators.iter().enumerate() {
            let Some(target) = filled(&predator.target) else {
                continue;
            };
            let colour = predator_colour(i);
            out.push_str("<rect class=\"target\"");
            num_attr(out, "x", target[base][0] - half);
            num_attr(out, "y", target[base][1] - half);
            num_attr(out, "width", 2.0 * half);
            num_attr(out, "height", 2.0 * half);
            str_attr(out, "fill", colour);
            str_attr(out, "stroke", PREDATOR_STROKE);
            out.push_str(" fill-opacity=\"0.6\" stroke-width=\"1.5\"");
            num_attr(out, "opacity", visible(predator.target[base].is_some()));
            mode.close(out, "rect", "\n", |out| {
                self.animate(out, "x", |out, f| push_num(out, target[f][0] - half));
                self.animate(out, "y", |out, f| push_num(out, target[f][1] - half));
                self.animate(out, "opacity", |out, f| {
                    push_flag(out, predator.target[f].is_some());
                });
            });
        }
    }

    /// "step k / last" in the top-left corner. Animated, each digit place is a set of digit glyphs
    /// of which the one showing the current digit is visible (opacity with `keyTimes` at changes).
    fn step_counter(&self, out: &mut String, mode: Mode, base: usize) {
        let n = self.frames();
        let size = self.canvas.font * 0.9;
        let x0 = self.canvas.font * 0.6;
        let y = self.canvas.top + size * 1.4;
        let cell = size * 0.62;
        let last = self.steps.last().copied().unwrap_or(0);
        let places = self.steps.iter().map(|&s| digits(s)).max().unwrap_or(1);
        out.push_str("<g class=\"counter\" font-family=\"monospace\"");
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push('>');
        out.push_str("<text");
        num_attr(out, "x", x0);
        num_attr(out, "y", y);
        out.push_str(">step</text>");
        let digits_left = x0 + 5.0 * cell;
        if mode.animated() {
            for place in 0..places {
                let x = digits_left + (places - 1 - place) as f64 * cell + cell / 2.0;
                for d in 0..10u8 {
                    let shown: Vec<bool> = self
                        .steps
                        .iter()
                        .map(|&s| digit_at(s, place) == Some(d))
                        .collect();
                    if !shown.iter().any(|&s| s) {
                        continue;
                    }
                    out.push_str("<text text-anchor=\"middle\"");
                    num_attr(out, "x", x);
                    num_attr(out, "y", y);
                    num_attr(out, "opacity", visible(shown[base]));
                    out.push('>');
                    out.push(char::from(b'0' + d));
                    let changes: Vec<usize> = (0..n)
                        .filter(|&f| f == 0 || shown[f] != shown[f - 1])
                        .collect();
                    out.push_str("<animate attributeName=\"opacity\"");
                    out.push_str(&self.timing);
                    out.push_str(" values=\"");
                    for (k, &f) in changes.iter().enumerate() {
                        if k > 0 {
                            out.push(';');
                        }
                        push_flag(out, shown[f]);
                    }
                    out.push_str("\" keyTimes=\"");
                    for (k, &f) in changes.iter().enumerate() {
                        if k > 0 {
                            out.push(';');
                        }
                        push_rounded(out, f as f64 / n as f64, 6);
                    }
                    out.push_str("\"/></text>");
                }
            }
        } else {
            out.push_str("<text text-anchor=\"end\"");
            num_attr(out, "x", digits_left + places as f64 * cell);
            num_attr(out, "y", y);
            let _ = write!(out, ">{}</text>", self.steps[base]);
        }
        out.push_str("<text");
        num_attr(out, "x", digits_left + (places as f64 + 0.6) * cell);
        num_attr(out, "y", y);
        let _ = write!(out, ">/ {last}</text>");
        out.push_str("</g>\n");
    }

    /// One `<animate>` of `attribute` with one value per frame.
    fn animate(
        &self,
        out: &mut String,
        attribute: &str,
        mut value: impl FnMut(&mut String, usize),
    ) {
        out.push_str("<animate attributeName=\"");
        out.push_str(attribute);
        out.push('"');
        out.push_str(&self.timing);
        out.push_str(" values=\"");
        for f in 0..self.frames() {
            if f > 0 {
                out.push(';');
            }
            value(out, f);
        }
        out.push_str("\"/>");
    }
}

/// Animated, or a still of one frame.
#[derive(Debug, Clone, Copy)]
pub(super) enum Mode {
    Animated,
    Still(usize),
}

impl Mode {
    /// The frame the static attribute values show.
    fn base(self) -> usize {
        match self {
            Mode::Animated => 0,
            Mode::Still(f) => f,
        }
    }

    fn animated(self) -> bool {
        matches!(self, Mode::Animated)
    }

    /// Ends an element whose attributes are written: animated, `animations` go inside it and
    /// `</tag>` closes it; still, it closes itself. `after` follows either way.
    fn close(self, out: &mut String, tag: &str, after: &str, animations: impl FnOnce(&mut String)) {
        if self.animated() {
            out.push('>');
            animations(out);
            out.push_str("</");
            out.push_str(tag);
            out.push('>');
        } else {
            out.push_str("/>");
        }
        out.push_str(after);
    }
}

#[cfg(test)]
mod tests {
    use super::super::canvas::round2;
    use super::super::fixtures::{
        animate_elements, assert_well_formed, attribute_values, small_record,
    };
    use super::super::style::{COLLISION_COLOUR, MARGIN, PREDATOR_STROKE, prey_colour};
    use super::super::svg::push_num;
    use super::super::{RenderOptions, animated_svg, frame_svg};

    #[test]
    fn animated_values_have_one_entry_per_frame() {
        let record = small_record();
        let svg = animated_svg(&record, &RenderOptions::default());
        let animations = animate_elements(&svg);
        assert!(!animations.is_empty());
        let mut per_frame = 0;
        for a in animations {
            let values = attribute_values(a, "values");
            assert_eq!(values.len(), 1, "{a}");
            let n_values = values[0].split(';').count();
            let key_times = attribute_values(a, "keyTimes");
            if let Some(times) = key_times.first() {
                // Step-counter glyphs: values at changes only, keyed by time.
                let times: Vec<f64> = times
                    .split(';')
                    .map(|t| t.parse().unwrap_or(f64::NAN))
                    .collect();
                assert_eq!(times.len(), n_values, "{a}");
                assert_eq!(times[0], 0.0, "{a}");
                assert!(
                    times.windows(2).all(|w| w[0] < w[1]) && times.iter().all(|&t| t < 1.0),
                    "{a}"
                );
            } else {
                assert_eq!(n_values, record.frames.len(), "{a}");
                assert!(values[0].split(';').all(|v| !v.is_empty()), "{a}");
                per_frame += 1;
            }
        }
        assert!(per_frame >= 30);
        // Spot checks: predator 0's x in pixels (640 px for 2 × 21.2 m), prey 1 caught from frame 3.
        let scale = 640.0 / (2.0 * 20.0 * (1.0 + MARGIN));
        let x0: Vec<f64> = (0..5)
            .map(|f| round2(320.0 + (-10.0 + 2.0 * f as f64) * scale))
            .collect();
        let expected: Vec<String> = x0
            .iter()
            .map(|&x| {
                let mut s = String::new();
                push_num(&mut s, x);
                s
            })
            .collect();
        let cx = format!(
            "attributeName=\"cx\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"{}\"",
            expected.join(";")
        );
        assert!(svg.contains(&cx), "missing {cx}");
        let prey_fill = format!(
            "attributeName=\"fill\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"{c};{c};{c};none;none\"",
            c = prey_colour(1)
        );
        assert!(svg.contains(&prey_fill), "missing {prey_fill}");
        // ROI of predator 0 hidden on frames 0 and 4.
        assert!(svg.contains("attributeName=\"opacity\" dur=\"0.5s\" calcMode=\"discrete\" repeatCount=\"indefinite\" values=\"0;1;1;1;0\""));
    }

    /// Whether a predator body is drawn in the collision colour.
    fn has_flash(svg: &str) -> bool {
        svg.contains(&format!(
            "fill=\"{COLLISION_COLOUR}\" stroke=\"{PREDATOR_STROKE}\" stroke-width=\"2\""
        ))
    }

    #[test]
    fn frame_svg_is_a_still_of_that_frame() {
        let record = small_record();
        let options = RenderOptions::default();
        let svg = frame_svg(&record, &options, 3);
        assert_well_formed(&svg);
        assert!(!svg.contains("<animate"));
        assert!(svg.contains(">3</text>"), "step counter");
        // Prey 1 is caught at frame 3: hollow, and its cross shows.
        assert!(svg.contains(" fill=\"none\" stroke=\"#8a8a8a\""));
        assert!(svg.contains("class=\"cross\" stroke=\"#333333\" stroke-width=\"2\" stroke-linecap=\"round\" opacity=\"1\""));
        // Past the end: the last frame, with the collision flash.
        let last = frame_svg(&record, &options, 99);
        assert!(last.contains(">4</text>"));
        assert!(has_flash(&last));
        assert!(!has_flash(&frame_svg(&record, &options, 0)));
        // Frame 0 of the animation shows the same static attributes as the still of frame 0.
        let first = frame_svg(&record, &options, 0);
        let strip = |s: &str| {
            s.split("<g class=\"counter\"")
                .next()
                .unwrap_or_default()
                .to_string()
        };
        let animated = animated_svg(&record, &options);
        let mut without = String::new();
        let mut rest = animated.as_str();
        while let Some(k) = rest.find("<animate ") {
            without.push_str(&rest[..k]);
            let tail = &rest[k..];
            rest = &tail[tail.find("/>").map_or(tail.len(), |e| e + 2)..];
        }
        without.push_str(rest);
        let without = without
            .replace("></circle>", "/>")
            .replace("></rect>", "/>")
            .replace("></path>", "/>")
            .replace("></polyline>", "/>");
        assert_eq!(strip(&without), strip(&first));
    }
}
