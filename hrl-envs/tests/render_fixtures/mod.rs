//! Records and checks shared by the rendering tests: the integration test `tests/render.rs`
//! declares this file as a module, and the unit tests of `src/predator_prey/render/` include it
//! with `#[path]`. Both crates have a `predator_prey` at their root (the library its module, the
//! test crate an import), so the paths below name the same items in both.
#![allow(
    dead_code,
    reason = "each of the two test crates uses a part of the fixtures"
)]

use std::collections::BTreeSet;

use crate::predator_prey::record::{
    EpisodeRecord, Frame, ObstacleRecord, PredatorFrame, PreyFrame,
};
use crate::predator_prey::render::RenderOptions;

/// 2 predators, 3 prey, 2 obstacles, 5 frames; prey 1 caught at frame 3; predator 0 has
/// targets and ROIs on frames 1–3, predator 1 a target (no ROI) on frame 2 and a collision on
/// frame 4.
pub(crate) fn small_record() -> EpisodeRecord {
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

/// A synthetic chase: 2 predators circling in, 3 prey fleeing, 3 obstacles; prey are caught
/// along the way, predator 1 collides once; ROIs around the prey the predators chase.
pub(crate) fn example_record(n: usize) -> EpisodeRecord {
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
                        target: roi
                            .map(|(c, r)| [c[0] + 0.6 * r * ang.cos(), c[1] + 0.6 * r * ang.sin()]),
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

/// The number of `<animate` elements `animated_svg` should write for `record`, from the rules
/// documented in the renderer.
pub(crate) fn expected_animations(record: &EpisodeRecord, options: &RenderOptions) -> usize {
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
pub(crate) fn assert_well_formed(svg: &str) {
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
pub(crate) fn attribute_values<'a>(svg: &'a str, name: &str) -> Vec<&'a str> {
    let key = format!(" {name}=\"");
    svg.match_indices(&key)
        .map(|(k, _)| {
            let from = &svg[k + key.len()..];
            &from[..from.find('"').unwrap_or(from.len())]
        })
        .collect()
}

/// The `<animate …/>` elements of `svg`.
pub(crate) fn animate_elements(svg: &str) -> Vec<&str> {
    svg.match_indices("<animate ")
        .map(|(k, _)| {
            let from = &svg[k..];
            &from[..from.find("/>").map_or(from.len(), |e| e + 2)]
        })
        .collect()
}

pub(crate) fn assert_no_non_finite(svg: &str) {
    assert!(!svg.contains("NaN"), "NaN in the SVG");
    assert!(!svg.contains("inf"), "inf in the SVG");
}
