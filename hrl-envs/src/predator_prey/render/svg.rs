//! Writing SVG text by hand: elements, attributes, numbers and escaping.

pub(super) fn disk(out: &mut String, c: [f64; 2], r: f64, fill: &str, stroke: &str) {
    out.push_str("<circle");
    num_attr(out, "cx", c[0]);
    num_attr(out, "cy", c[1]);
    num_attr(out, "r", r);
    str_attr(out, "fill", fill);
    str_attr(out, "stroke", stroke);
    out.push_str(" stroke-width=\"1.5\"/>");
}

/// An upward triangle of circumradius `size` centred at `c`.
pub(super) fn triangle(out: &mut String, c: [f64; 2], size: f64, colour: &str, class: &str) {
    let h = size * 0.866;
    out.push_str("<polygon");
    str_attr(out, "class", class);
    str_attr(out, "fill", colour);
    out.push_str(" fill-opacity=\"0.8\" stroke=\"#000000\" stroke-width=\"1\" points=\"");
    push_points(
        out,
        &[
            [c[0], c[1] - size],
            [c[0] - h, c[1] + size / 2.0],
            [c[0] + h, c[1] + size / 2.0],
        ],
    );
    out.push_str("\"/>");
}

pub(super) fn push_cross(out: &mut String, p: [f64; 2], half: f64) {
    out.push('M');
    push_points(
        out,
        &[[p[0] - half, p[1] - half], [p[0] + half, p[1] + half]],
    );
    out.push('M');
    push_points(
        out,
        &[[p[0] - half, p[1] + half], [p[0] + half, p[1] - half]],
    );
}

/// `x,y x,y …`.
pub(super) fn push_points(out: &mut String, points: &[[f64; 2]]) {
    for (k, p) in points.iter().enumerate() {
        if k > 0 {
            out.push(' ');
        }
        push_num(out, p[0]);
        out.push(',');
        push_num(out, p[1]);
    }
}

pub(super) fn num_attr(out: &mut String, name: &str, v: f64) {
    out.push(' ');
    out.push_str(name);
    out.push_str("=\"");
    push_num(out, v);
    out.push('"');
}

pub(super) fn str_attr(out: &mut String, name: &str, v: &str) {
    out.push(' ');
    out.push_str(name);
    out.push_str("=\"");
    escape(out, v);
    out.push('"');
}

pub(super) fn visible(shown: bool) -> f64 {
    if shown { 1.0 } else { 0.0 }
}

pub(super) fn push_flag(out: &mut String, shown: bool) {
    out.push(if shown { '1' } else { '0' });
}

/// A number with two decimals at most.
pub(super) fn push_num(out: &mut String, v: f64) {
    push_rounded(out, v, 2);
}

/// A number with `decimals` decimals at most, trailing zeros dropped; non-finite numbers are
/// written as 0 and huge ones clamped, so the text is always a plain decimal.
pub(super) fn push_rounded(out: &mut String, v: f64, decimals: usize) {
    let v = if v.is_finite() {
        v.clamp(-1e12, 1e12)
    } else {
        0.0
    };
    let text = format!("{v:.decimals$}");
    let trimmed = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text.as_str()
    };
    if trimmed == "-0" || trimmed.is_empty() {
        out.push('0');
    } else {
        out.push_str(trimmed);
    }
}

/// Text content or attribute value with `&`, `<`, `>`, `"` and `'` escaped; control characters
/// (not allowed in XML 1.0) become spaces.
pub(super) fn escape(out: &mut String, text: &str) {
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
}

pub(super) fn digits(n: usize) -> usize {
    n.to_string().len()
}

/// The decimal digit of `n` at `place` (0 = ones), `None` for a leading zero.
pub(super) fn digit_at(n: usize, place: usize) -> Option<u8> {
    let text = n.to_string();
    let bytes = text.as_bytes();
    (place < bytes.len()).then(|| bytes[bytes.len() - 1 - place] - b'0')
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
