//! Pieces both pictures draw: the opening (background, title, world disk), the obstacles, the
//! "no frames" note, the legend and its icons, crosses, and the sizes of markers.

use super::super::record::EpisodeRecord;
use super::canvas::round2;
use super::style::{
    CAUGHT_GREY, COLLISION_COLOUR, CROSS_COLOUR, OBSTACLE_FILL, OBSTACLE_STROKE, PREDATOR_STROKE,
    PREY_STROKE, TEXT_COLOUR, WORLD_FILL, WORLD_STROKE, predator_colour, prey_colour,
};
use super::svg::{disk, escape, num_attr, push_cross, push_num, str_attr, triangle, visible};
use super::tracks::PixelEpisode;

impl PixelEpisode {
    /// A whole picture: the opening, the obstacles, what `draw` writes (or, for a record without
    /// frames, a "no frames" note), the legend of `legend` and the closing tag. The text is
    /// allocated for about `bytes_per_agent_frame` bytes per agent and frame.
    pub(super) fn picture(
        &self,
        record: &EpisodeRecord,
        bytes_per_agent_frame: usize,
        legend: &[(Icon, &str)],
        draw: impl FnOnce(&mut String),
    ) -> String {
        let n = self.frames();
        let agents = self.predators.len() + self.prey.len();
        let mut out = String::with_capacity(4096 + n * agents * bytes_per_agent_frame);
        self.open(&mut out, &record.title);
        self.obstacles(&mut out, record);
        if n == 0 {
            self.no_frames(&mut out);
        } else {
            draw(&mut out);
        }
        self.legend(&mut out, legend);
        out.push_str("</svg>\n");
        out
    }

    /// The opening tag, the background, the title and the world disk.
    fn open(&self, out: &mut String, title: &str) {
        let l = &self.canvas;
        out.push_str("<svg xmlns=\"http://www.w3.org/2000/svg\"");
        num_attr(out, "width", l.width);
        num_attr(out, "height", l.height);
        out.push_str(" viewBox=\"0 0 ");
        push_num(out, l.width);
        out.push(' ');
        push_num(out, l.height);
        out.push_str("\" font-family=\"sans-serif\">\n");
        out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n");

        // Shrink the title until it (roughly) fits on its line.
        let room = l.width - 1.2 * l.font;
        let chars = title.chars().count().max(1) as f64;
        let size = l.font.min(room / (0.56 * chars)).max(4.0);
        out.push_str("<text class=\"title\"");
        num_attr(out, "x", 0.6 * l.font);
        num_attr(out, "y", l.top * 0.68);
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push_str(" font-weight=\"bold\">");
        escape(out, title);
        out.push_str("</text>\n");

        out.push_str("<circle class=\"world\"");
        num_attr(out, "cx", l.origin[0]);
        num_attr(out, "cy", l.origin[1]);
        num_attr(out, "r", l.length(l.radius));
        str_attr(out, "fill", WORLD_FILL);
        str_attr(out, "stroke", WORLD_STROKE);
        out.push_str(" stroke-width=\"2\"/>\n");
    }

    fn obstacles(&self, out: &mut String, record: &EpisodeRecord) {
        if record.obstacles.is_empty() {
            return;
        }
        out.push_str("<g class=\"obstacles\"");
        str_attr(out, "fill", OBSTACLE_FILL);
        str_attr(out, "stroke", OBSTACLE_STROKE);
        out.push_str(" stroke-width=\"1.5\">");
        for o in &record.obstacles {
            let c = self.canvas.point(o.center);
            out.push_str("<circle");
            num_attr(out, "cx", c[0]);
            num_attr(out, "cy", c[1]);
            num_attr(out, "r", self.canvas.length(o.radius));
            out.push_str("/>");
        }
        out.push_str("</g>\n");
    }

    fn no_frames(&self, out: &mut String) {
        let l = &self.canvas;
        out.push_str("<text class=\"note\" text-anchor=\"middle\"");
        num_attr(out, "x", l.origin[0]);
        num_attr(out, "y", l.origin[1]);
        num_attr(out, "font-size", l.font * 1.5);
        out.push_str(" fill=\"#666666\">no frames</text>\n");
    }

    /// The legend line under the world.
    fn legend(&self, out: &mut String, items: &[(Icon, &str)]) {
        let l = &self.canvas;
        // Estimated widths (icon, gap, label, gap), in units of the font size; shrink to fit.
        let advance = |label: &str| 1.0 + 0.35 + 0.6 * label.chars().count() as f64 + 1.1;
        let total: f64 = items.iter().map(|(_, label)| advance(label)).sum();
        let room = l.width - 1.2 * l.font;
        let size = (l.font * 0.75).min(room / total.max(1.0));
        let icon = size * 0.5;
        let y = l.top + l.side + l.font * 1.1;
        let mut x = 0.6 * l.font;
        out.push_str("<g class=\"legend\"");
        num_attr(out, "font-size", size);
        str_attr(out, "fill", TEXT_COLOUR);
        out.push('>');
        for (kind, label) in items {
            let c = [round2(x + icon), round2(y - size * 0.35)];
            kind.draw(out, c, icon);
            out.push_str("<text");
            num_attr(out, "x", x + 2.0 * icon + size * 0.35);
            num_attr(out, "y", y);
            out.push('>');
            escape(out, label);
            out.push_str("</text>");
            x += size * advance(label);
        }
        out.push_str("</g>\n");
    }

    /// Opens (without closing) a cross path centred at `p`.
    pub(super) fn cross(&self, out: &mut String, p: [f64; 2], half: f64, shown: bool) {
        out.push_str("<path class=\"cross\"");
        str_attr(out, "stroke", CROSS_COLOUR);
        out.push_str(" stroke-width=\"2\" stroke-linecap=\"round\"");
        num_attr(out, "opacity", visible(shown));
        out.push_str(" d=\"");
        push_cross(out, p, half);
        out.push('"');
    }

    pub(super) fn cross_half(&self) -> f64 {
        (self.body * 1.1).max(3.0)
    }

    pub(super) fn target_half(&self) -> f64 {
        (self.body * 0.45).max(2.5)
    }

    /// Size of start and collision markers.
    pub(super) fn marker(&self) -> f64 {
        (self.body * 0.9).max(3.0)
    }
}

/// Legend icons.
#[derive(Debug, Clone, Copy)]
pub(super) enum Icon {
    Predator,
    Prey,
    Caught,
    Obstacle,
    Roi,
    Target,
    Collision,
    Start,
    Fade,
}

impl Icon {
    fn draw(self, out: &mut String, c: [f64; 2], r: f64) {
        match self {
            Icon::Predator => disk(out, c, r, predator_colour(0), PREDATOR_STROKE),
            Icon::Prey => disk(out, c, r, prey_colour(0), PREY_STROKE),
            Icon::Caught => {
                out.push_str("<circle fill=\"none\" stroke-width=\"1.2\"");
                str_attr(out, "stroke", CAUGHT_GREY);
                num_attr(out, "cx", c[0]);
                num_attr(out, "cy", c[1]);
                num_attr(out, "r", r);
                out.push_str("/><path stroke-width=\"1.5\"");
                str_attr(out, "stroke", CROSS_COLOUR);
                out.push_str(" d=\"");
                push_cross(out, c, r);
                out.push_str("\"/>");
            }
            Icon::Obstacle => disk(out, c, r, OBSTACLE_FILL, OBSTACLE_STROKE),
            Icon::Roi => {
                out.push_str("<circle fill-opacity=\"0.12\" stroke-dasharray=\"3,2\"");
                str_attr(out, "fill", predator_colour(0));
                str_attr(out, "stroke", predator_colour(0));
                num_attr(out, "cx", c[0]);
                num_attr(out, "cy", c[1]);
                num_attr(out, "r", r);
                out.push_str("/>");
            }
            Icon::Target => {
                let h = r * 0.6;
                out.push_str("<rect fill-opacity=\"0.6\" stroke-width=\"1\"");
                str_attr(out, "fill", predator_colour(0));
                str_attr(out, "stroke", PREDATOR_STROKE);
                num_attr(out, "x", c[0] - h);
                num_attr(out, "y", c[1] - h);
                num_attr(out, "width", 2.0 * h);
                num_attr(out, "height", 2.0 * h);
                out.push_str("/>");
            }
            Icon::Collision => disk(out, c, r, COLLISION_COLOUR, PREDATOR_STROKE),
            Icon::Start => triangle(out, c, r, predator_colour(0), "legend-start"),
            Icon::Fade => {
                for k in 0..4 {
                    let x0 = c[0] - r + k as f64 * r * 0.5;
                    out.push_str("<line stroke-width=\"2\"");
                    str_attr(out, "stroke", predator_colour(0));
                    num_attr(out, "stroke-opacity", 0.2 + 0.25 * k as f64);
                    num_attr(out, "x1", x0);
                    num_attr(out, "y1", c[1]);
                    num_attr(out, "x2", x0 + r * 0.5);
                    num_attr(out, "y2", c[1]);
                    out.push_str("/>");
                }
            }
        }
    }
}
