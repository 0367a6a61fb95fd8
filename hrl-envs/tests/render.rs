//! The public rendering API (`predator_prey::render`): well-formed SVG, the animations it holds,
//! escaping, non-finite input, empty records and file size. Tests that need the renderer's private
//! items are unit tests next to them.

use hrl_envs::predator_prey;
use hrl_envs::predator_prey::render::{RenderOptions, animated_svg, frame_svg, summary_svg};

mod render_fixtures;

use render_fixtures::{
    animate_elements, assert_no_non_finite, assert_well_formed, example_record,
    expected_animations, small_record,
};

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
