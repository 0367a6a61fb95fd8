//! Rendering of a recorded predator–prey episode ([`EpisodeRecord`]) as SVG text.
//!
//! * [`animated_svg`]: the whole episode as one self-contained SVG animated with SMIL
//!   (`<animate calcMode="discrete">`, one element per animated attribute and agent, looping
//!   forever), in the spirit of the paper's Fig. 4: world boundary, obstacles, predators with their
//!   capture rings, prey (hollow, grey and crossed out once caught), each predator's current
//!   target and ROI disk, a moving trail of the last [`RenderOptions::trail_steps`] steps over the
//!   faint full path of every agent, a yellow flash of a colliding predator and a step counter.
//! * [`summary_svg`]: a static picture of the whole episode: trails fading from light to dark along
//!   time, start and final positions, captures and collisions.
//! * [`frame_svg`]: a static picture of one frame, as the animation shows it at that step (useful
//!   for stills, GIF frames, and for viewers without SMIL support).
//!
//! The world is centred at the origin with y pointing up; the pictures flip y. Coordinates are
//! written in pixels, rounded to two decimals. Non-finite numbers never reach the SVG text: NaN
//! coordinates are drawn at the origin and every coordinate is clamped to the drawn square around
//! the world disk. Only `std` is used: the SVG is written by hand.

mod animation;
mod canvas;
mod pieces;
mod style;
mod summary;
mod svg;
mod tracks;

use super::record::EpisodeRecord;
use animation::Mode;
use tracks::PixelEpisode;

/// Options shared by the renderers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Side of the square in which the world is drawn, in pixels: the width of the image. A title
    /// line above and a legend line below add to the height (default 640; clamped to 64–8192).
    pub pixels: u32,
    /// Seconds of animation per recorded step (default 0.1; clamped to 0.001–3600, and a
    /// non-finite value falls back to the default).
    pub seconds_per_step: f64,
    /// Length of the moving trail behind each agent in the animation, in steps; 0 draws none
    /// (default 20). The static pictures always draw the full trails.
    pub trail_steps: usize,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            pixels: 640,
            seconds_per_step: 0.1,
            trail_steps: 20,
        }
    }
}

/// The whole episode as a self-contained SVG animated with SMIL.
///
/// Each frame lasts `options.seconds_per_step`; the animation (`dur` = frames × seconds per step)
/// loops forever. A viewer without SMIL shows the first frame. A record without frames gives the
/// world, the obstacles and a "no frames" note.
#[must_use]
pub fn animated_svg(record: &EpisodeRecord, options: &RenderOptions) -> String {
    let episode = PixelEpisode::new(record, options);
    episode.animation(record, options, Mode::Animated)
}

/// One frame of the episode as a static SVG: what [`animated_svg`] shows at that frame, with the
/// trail of the last `options.trail_steps` steps.
///
/// `frame` is an index into `record.frames` (not a step number); past the end, the last frame is
/// drawn. A record without frames gives the world, the obstacles and a "no frames" note.
#[must_use]
pub fn frame_svg(record: &EpisodeRecord, options: &RenderOptions, frame: usize) -> String {
    let episode = PixelEpisode::new(record, options);
    let frame = frame.min(episode.frames().saturating_sub(1));
    episode.animation(record, options, Mode::Still(frame))
}

/// A static SVG of the whole episode.
///
/// It shows the world and the obstacles, the full trail of every agent (one polyline per agent,
/// overdrawn in pieces that darken along time), start markers (triangles), final positions,
/// caught prey crossed out at the capture position with the capture step, collision markers, a
/// one-line statistics note, the title and a one-line legend.
#[must_use]
pub fn summary_svg(record: &EpisodeRecord, options: &RenderOptions) -> String {
    let episode = PixelEpisode::new(record, options);
    episode.summary(record)
}

#[cfg(test)]
mod tests {
    use super::super::record::{EpisodeRecord, Frame, ObstacleRecord, PredatorFrame, PreyFrame};
    use super::canvas::{Canvas, round2};
    use super::style::{COLLISION_COLOUR, MARGIN, PREDATOR_STROKE, prey_colour};
    use super::svg::{digit_at, push_num};
    use super::*;
    use std::collections::BTreeSet;

    /// 2 predators, 3 prey, 2 obstacles, 5 frames; prey 1 caught at frame 3; predator 0 has
    /// targets and ROIs on frames 1–3, predator 1 a target (no ROI) on frame 2 and a collision on
    /// frame 4.
    fn small_record() -> EpisodeRecord {
        let frames = (0..5)
            .map(|f| {
                let t = f as f64;
                let predators = vec![
                    PredatorFrame {
                        position: [-10.0 + 2.0 * t, 0.5 * t],
                        target: (1..=3).contains(&f).then_some([3.0, 2.0 + t]),
                        roi: (1..=3).contains(&f).then_some(([4.0, 1.0], 10.0 - t)),
                        collided: false,
                    },
                    PredatorFrame {
                        position: [8.0 - t, -6.0 + t],
                        target: (f == 2).then_some([0.0, 0.0]),
                        roi: None,
                        collided: f == 4,
                    },
                ];
                let prey = vec![
                    PreyFrame {
                        position: [5.0 + 0.3 * t, 5.0],
                        caught: false,
                    },
                    PreyFrame {
                        position: if f >= 3 {
                            [-4.0, 1.5]
                        } else {
                            [-2.0 - t * 2.0 / 3.0, 1.5]
                        },
                        caught: f >= 3,
                    },
                    PreyFrame {
                        position: [0.0, -15.0 + t],
                        caught: false,
                    },
                ];
                Frame {
                    step: f,
                    predators,
                    prey,
                }
            })
            .collect();
        EpisodeRecord {
            world_radius: 20.0,
            body_radius: 0.5,
            capture_radius: 2.0,
            obstacles: vec![
                ObstacleRecord {
                    center: [6.0, -8.0],
                    radius: 2.0,
                },
                ObstacleRecord {
                    center: [-7.0, 9.0],
                    radius: 1.5,
                },
            ],
            frames,
            title: "ROI <guided> & co".to_string(),
        }
    }

    /// The number of `<animate` elements `animated_svg` should write for `record`, from the rules
    /// documented in the renderer.
    fn expected_animations(record: &EpisodeRecord, options: &RenderOptions) -> usize {
        let n_predators = record
            .frames
            .iter()
            .map(|f| f.predators.len())
            .max()
            .unwrap_or(0);
        let n_prey = record
            .frames
            .iter()
            .map(|f| f.prey.len())
            .max()
            .unwrap_or(0);
        if record.frames.is_empty() {
            return 0;
        }
        let mut count = 0;
        let trail = usize::from(options.trail_steps > 0);
        for i in 0..n_predators {
            let any = |pred: &dyn Fn(&PredatorFrame) -> bool| {
                record
                    .frames
                    .iter()
                    .any(|f| f.predators.get(i).is_some_and(pred))
            };
            count += trail;
            count += 2 + 2; // capture ring cx, cy; body cx, cy
            count += usize::from(any(&|p| p.collided)); // body fill (collision flash)
            if any(&|p| p.target.is_some()) {
                count += 3; // x, y, opacity
            }
            if any(&|p| p.roi.is_some()) {
                count += 4; // cx, cy, r, opacity
            }
        }
        for j in 0..n_prey {
            count += trail;
            count += 2; // cx, cy
            if record
                .frames
                .iter()
                .any(|f| f.prey.get(j).is_some_and(|q| q.caught))
            {
                count += 2 + 1; // fill, stroke; cross opacity
            }
        }
        // Step counter: one glyph per (place, digit) shown in some frame.
        let glyphs: BTreeSet<(usize, u8)> = record
            .frames
            .iter()
            .flat_map(|f| {
                let s = f.step.to_string();
                s.bytes()
                    .rev()
                    .enumerate()
                    .map(|(p, b)| (p, b - b'0'))
                    .collect::<Vec<_>>()
            })
            .collect();
        count + glyphs.len()
    }

    /// Checks that tags nest properly: every `<tag …>` is closed by a matching `</tag>`, or is
    /// self-closing `<tag …/>`.
    fn assert_well_formed(svg: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = svg;
        let mut elements = 0;
        while let Some(start) = rest.find('<') {
            let after = &rest[start + 1..];
            let end = after
                .find('>')
                .unwrap_or_else(|| panic!("unterminated tag at {start}"));
            let tag = &after[..end];
            assert!(!tag.contains('<'), "'<' inside a tag: {tag}");
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack
                    .pop()
                    .unwrap_or_else(|| panic!("</{name}> closes nothing"));
                assert_eq!(open, name.trim(), "</{name}> closes <{open}>");
            } else if !tag.starts_with('?') && !tag.starts_with('!') {
                let name = tag.split([' ', '/', '\n']).next().unwrap_or_default();
                assert!(!name.is_empty(), "empty tag name in <{tag}>");
                elements += 1;
                if !tag.ends_with('/') {
                    stack.push(name);
                }
            }
            rest = &after[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed tags: {stack:?}");
        assert!(elements > 0);
        // Text outside tags must not hold a bare '>' or an unescaped '&'.
        for piece in svg.split('<').skip(1) {
            let text = piece.split_once('>').map_or("", |(_, t)| t);
            assert!(!text.contains('>'), "bare '>' in text: {text}");
            for (k, _) in text.match_indices('&') {
                let entity = &text[k..];
                assert!(
                    ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
                        .iter()
                        .any(|e| entity.starts_with(e)),
                    "unescaped '&' in text: {text}"
                );
            }
        }
    }

    /// Every `name="…"` value in `svg`.
    fn attribute_values<'a>(svg: &'a str, name: &str) -> Vec<&'a str> {
        let key = format!(" {name}=\"");
        svg.match_indices(&key)
            .map(|(k, _)| {
                let from = &svg[k + key.len()..];
                &from[..from.find('"').unwrap_or(from.len())]
            })
            .collect()
    }

    /// The `<animate …/>` elements of `svg`.
    fn animate_elements(svg: &str) -> Vec<&str> {
        svg.match_indices("<animate ")
            .map(|(k, _)| {
                let from = &svg[k..];
                &from[..from.find("/>").map_or(from.len(), |e| e + 2)]
            })
            .collect()
    }

    fn assert_no_non_finite(svg: &str) {
        assert!(!svg.contains("NaN"), "NaN in the SVG");
        assert!(!svg.contains("inf"), "inf in the SVG");
    }

    #[test]
    fn animated_svg_is_well_formed_and_counts_animations() {
        let record = small_record();
        let options = RenderOptions::default();
        let svg = animated_svg(&record, &options);
        assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
        assert!(svg.ends_with("</svg>\n"));
        assert_well_formed(&svg);
        assert_no_non_finite(&svg);
        let expected = expected_animations(&record, &options);
        assert_eq!(svg.matches("<animate").count(), expected);
        // Hand count for this record, so that the rules above are themselves pinned:
        // predators 5+4+3 and 5+1+3, prey 3, 6, 3, digits 0–4.
        assert_eq!(expected, 12 + 9 + 3 + 6 + 3 + 5);
        // One ROI disk (predator 0 only), two targets, one cross.
        assert_eq!(svg.matches("class=\"roi\"").count(), 1);
        assert_eq!(svg.matches("class=\"target\"").count(), 2);
        assert_eq!(svg.matches("class=\"cross\"").count(), 1);
        assert_eq!(svg.matches("class=\"predator\"").count(), 2);
        assert_eq!(svg.matches("class=\"prey\"").count(), 3);
        assert_eq!(svg.matches("<polyline class=\"trail\"").count(), 5);
        assert_eq!(svg.matches("<polyline class=\"path\"").count(), 5);
        // Obstacles and world.
        assert_eq!(svg.matches("class=\"world\"").count(), 1);
        let obstacles = svg.split("class=\"obstacles\"").nth(1).unwrap_or_default();
        let obstacles = obstacles.split("</g>").next().unwrap_or_default();
        assert_eq!(obstacles.matches("<circle").count(), 2);
        // All animations share the timing: 5 frames × 0.1 s.
        for a in animate_elements(&svg) {
            assert!(a.contains(" dur=\"0.5s\""), "{a}");
            assert!(a.contains("calcMode=\"discrete\""), "{a}");
            assert!(a.contains("repeatCount=\"indefinite\""), "{a}");
        }
        // Removing the capture removes its fill, stroke and cross animations.
        let mut uncaught = record.clone();
        for f in &mut uncaught.frames {
            f.prey[1].caught = false;
        }
        let svg2 = animated_svg(&uncaught, &options);
        assert_eq!(svg2.matches("<animate").count(), expected - 3);
        assert_eq!(expected_animations(&uncaught, &options), expected - 3);
        // No trails: one animation less per agent.
        let no_trail = RenderOptions {
            trail_steps: 0,
            ..options
        };
        assert_eq!(
            animated_svg(&record, &no_trail).matches("<animate").count(),
            expected - 5
        );
    }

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

    #[test]
    fn title_is_escaped() {
        let record = small_record();
        for svg in [
            animated_svg(&record, &RenderOptions::default()),
            summary_svg(&record, &RenderOptions::default()),
            frame_svg(&record, &RenderOptions::default(), 2),
        ] {
            assert!(svg.contains(">ROI &lt;guided&gt; &amp; co</text>"));
            assert!(!svg.contains("<guided>"));
            assert_well_formed(&svg);
        }
        let mut odd = record;
        odd.title = "a\"b'c\u{0}d".to_string();
        let svg = animated_svg(&odd, &RenderOptions::default());
        assert!(svg.contains(">a&quot;b&apos;c d</text>"));
    }

    #[test]
    fn non_finite_numbers_never_reach_the_svg() {
        let mut record = small_record();
        record.frames[2].predators[0].position = [f64::NAN, 3.0];
        record.frames[3].predators[1].position = [f64::INFINITY, f64::NEG_INFINITY];
        record.frames[1].prey[0].position = [f64::NAN, f64::NAN];
        record.frames[2].predators[0].target = Some([f64::NAN, f64::INFINITY]);
        record.frames[2].predators[0].roi = Some(([f64::NAN, 1.0], f64::NAN));
        record.frames[3].predators[0].roi = Some(([1.0, 1.0], f64::INFINITY));
        record.obstacles[0].radius = f64::NAN;
        record.obstacles[1].center = [f64::NEG_INFINITY, 0.0];
        let options = RenderOptions::default();
        for svg in [
            animated_svg(&record, &options),
            summary_svg(&record, &options),
            frame_svg(&record, &options, 2),
            frame_svg(&record, &options, 3),
        ] {
            assert_no_non_finite(&svg);
            assert_well_formed(&svg);
        }
        // Clamped into the drawn square: infinity goes to its edge.
        let svg = animated_svg(&record, &options);
        assert!(svg.contains(";640;"), "+inf x not drawn at the right edge");
        // Also with a broken world, body and options.
        record.world_radius = f64::NAN;
        record.body_radius = f64::INFINITY;
        record.capture_radius = -1.0;
        let odd = RenderOptions {
            pixels: 0,
            seconds_per_step: f64::NAN,
            trail_steps: 1000,
        };
        for svg in [animated_svg(&record, &odd), summary_svg(&record, &odd)] {
            assert_no_non_finite(&svg);
            assert_well_formed(&svg);
        }
        assert!(animated_svg(&record, &odd).contains(" dur=\"0.5s\""));
    }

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

    #[test]
    fn empty_record_renders() {
        let mut record = small_record();
        record.frames.clear();
        let options = RenderOptions::default();
        for svg in [
            animated_svg(&record, &options),
            summary_svg(&record, &options),
            frame_svg(&record, &options, 7),
        ] {
            assert!(svg.starts_with("<svg"));
            assert!(svg.ends_with("</svg>\n"));
            assert_well_formed(&svg);
            assert_no_non_finite(&svg);
            assert!(svg.contains(">no frames</text>"));
            assert!(svg.contains("class=\"world\""));
            assert!(!svg.contains("<animate"));
            assert!(!svg.contains("<polyline"));
        }
        assert_eq!(expected_animations(&record, &options), 0);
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

    #[test]
    fn numbers_are_plain_decimals() {
        let cases = [
            (0.0, "0"),
            (-0.0, "0"),
            (-0.001, "0"),
            (1.5, "1.5"),
            (2.0, "2"),
            (1.23456, "1.23"),
            (-12.345, "-12.35"),
            (f64::NAN, "0"),
            (f64::INFINITY, "0"),
            (1e300, "1000000000000"),
        ];
        for (v, text) in cases {
            let mut s = String::new();
            push_num(&mut s, v);
            assert_eq!(s, text, "{v}");
        }
        assert_eq!(digit_at(407, 0), Some(7));
        assert_eq!(digit_at(407, 1), Some(0));
        assert_eq!(digit_at(407, 2), Some(4));
        assert_eq!(digit_at(407, 3), None);
        assert_eq!(digit_at(0, 0), Some(0));
    }

    #[test]
    fn file_size_stays_reasonable() {
        let record = example_record(400);
        let svg = animated_svg(&record, &RenderOptions::default());
        assert_well_formed(&svg);
        assert_no_non_finite(&svg);
        assert!(svg.len() < 400_000, "{} bytes", svg.len());
        assert_eq!(
            svg.matches("<animate").count(),
            expected_animations(&record, &RenderOptions::default())
        );
    }

    /// A synthetic chase: 2 predators circling in, 3 prey fleeing, 3 obstacles; prey are caught
    /// along the way, predator 1 collides once; ROIs around the prey the predators chase.
    fn example_record(n: usize) -> EpisodeRecord {
        let obstacles = vec![
            ObstacleRecord {
                center: [7.0, 6.0],
                radius: 2.0,
            },
            ObstacleRecord {
                center: [-8.0, -5.0],
                radius: 2.0,
            },
            ObstacleRecord {
                center: [2.0, -11.0],
                radius: 2.0,
            },
        ];
        let catch_at = [n * 2 / 5, n * 3 / 4, usize::MAX];
        let prey_at = |j: usize, f: usize| -> [f64; 2] {
            let f = f.min(catch_at[j]) as f64 / n as f64;
            let a = 2.1 * j as f64 + 4.0 * f;
            let r = 14.0 - 6.0 * f + j as f64;
            [r * a.cos(), r * a.sin()]
        };
        let frames = (0..n)
            .map(|f| {
                let s = f as f64 / n as f64;
                let chased = |i: usize| {
                    let j = (0..3).find(|&j| f < catch_at[j]).unwrap_or(2);
                    if i == 0 { j } else { (j + 1).min(2) }
                };
                let predators = (0..2)
                    .map(|i| {
                        let j = chased(i);
                        let prey = prey_at(j, f);
                        let start = if i == 0 { [-16.0, 2.0] } else { [15.0, -6.0] };
                        let w = (2.0 * s).min(1.0) * 0.85 + 0.1 * (s * 9.0 + i as f64).sin().abs();
                        let position = [
                            start[0] + (prey[0] - start[0]) * w,
                            start[1] + (prey[1] - start[1]) * w,
                        ];
                        let ang = 0.7 + f as f64 * 0.37 + i as f64;
                        let roi = (f % 40 < 36).then_some((prey, 6.0));
                        PredatorFrame {
                            position,
                            target: roi.map(|(c, r)| {
                                [c[0] + 0.6 * r * ang.cos(), c[1] + 0.6 * r * ang.sin()]
                            }),
                            roi,
                            collided: i == 1 && (n / 5..n / 5 + 3).contains(&f),
                        }
                    })
                    .collect();
                let prey = (0..3)
                    .map(|j| PreyFrame {
                        position: prey_at(j, f),
                        caught: f >= catch_at[j],
                    })
                    .collect();
                Frame {
                    step: f,
                    predators,
                    prey,
                }
            })
            .collect();
        EpisodeRecord {
            world_radius: 20.0,
            body_radius: 0.5,
            capture_radius: 2.0,
            obstacles,
            frames,
            title: format!("ROI-guided, layout 2, seed 7: caught 2/3 in {n} steps (synthetic)"),
        }
    }

    /// Writes example pictures of a synthetic 60-frame episode to `$RENDER_EXAMPLE_DIR` (default
    /// the system temporary directory): `example.svg`, `summary.svg`, `frame13.svg` (a collision) and `frame30.svg`.
    #[test]
    #[ignore = "writes example files; run with --ignored to look at them"]
    fn render_example() {
        let dir = std::env::var_os("RENDER_EXAMPLE_DIR")
            .map_or_else(std::env::temp_dir, std::path::PathBuf::from);
        let record = example_record(60);
        let options = RenderOptions::default();
        let files = [
            ("example.svg", animated_svg(&record, &options)),
            ("summary.svg", summary_svg(&record, &options)),
            ("frame13.svg", frame_svg(&record, &options, 13)),
            ("frame30.svg", frame_svg(&record, &options, 30)),
        ];
        for (name, svg) in files {
            assert_well_formed(&svg);
            let path = dir.join(name);
            if let Err(e) = std::fs::write(&path, svg) {
                panic!("writing {}: {e}", path.display());
            }
        }
    }
}
