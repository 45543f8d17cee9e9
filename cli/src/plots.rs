//! SVG plots written by hand: learning curves and heat maps.
//!
//! plotters needs a font file at run time to lay out text (its SVG backend
//! measures every label), which a fresh machine does not have; an SVG's text
//! is laid out by the viewer, so writing the few elements we need ourselves
//! keeps plots dependency-free and always available.

use std::fmt::Write as _;

const W: f64 = 720.0;
const H: f64 = 440.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 170.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 60.0;
const COLORS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// One named line of (x, y) points.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// "Nice" tick values covering [lo, hi].
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * span {
        out.push(t);
        t += step;
    }
    out
}

fn fmt_tick(v: f64) -> String {
    // Ticks computed as k·step can land on -0.0; print it as 0.
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    if v.abs() >= 1e5 || (v != 0.0 && v.abs() < 1e-3) {
        format!("{v:.1e}")
    } else if v.fract().abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

/// A line chart of `series` with axis labels and a legend.
pub fn line_chart(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    let pts = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    if y1 - y0 < 1e-12 {
        y0 -= 1.0;
        y1 += 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let pw = W - LEFT - RIGHT;
    let ph = H - TOP - BOTTOM;
    let sx = |x: f64| LEFT + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| TOP + ph - (y - y0) / (y1 - y0) * ph;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
        LEFT + pw / 2.0,
        esc(title)
    );
    for t in ticks(x0, x1) {
        let x = sx(t);
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{TOP}" x2="{x:.1}" y2="{:.1}" stroke="#eee"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
            TOP + ph,
            TOP + ph + 18.0,
            fmt_tick(t)
        );
    }
    for t in ticks(y0, y1) {
        let y = sy(t);
        let _ = writeln!(
            s,
            r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
            LEFT + pw,
            LEFT - 6.0,
            y + 4.0,
            fmt_tick(t)
        );
    }
    let _ = writeln!(
        s,
        r#"<rect x="{LEFT}" y="{TOP}" width="{pw}" height="{ph}" fill="none" stroke="black"/>"#
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        LEFT + pw / 2.0,
        H - 15.0,
        esc(x_label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(18,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
        TOP + ph / 2.0,
        esc(y_label)
    );
    for (i, ser) in series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        let path: Vec<String> = ser
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| format!("{:.1},{:.1}", sx(x), sy(y)))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline fill="none" stroke="{c}" stroke-width="2" points="{}"/>"#,
            path.join(" ")
        );
        let ly = TOP + 14.0 + 18.0 * i as f64;
        let lx = LEFT + pw + 12.0;
        let _ = writeln!(
            s,
            r#"<line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{c}" stroke-width="3"/><text x="{}" y="{}">{}</text>"#,
            lx + 20.0,
            lx + 26.0,
            ly + 4.0,
            esc(&ser.name)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A heat map of `values[row][col]` (rows top to bottom), blue (low) to red (high).
pub fn heat_map(title: &str, row_label: &str, col_label: &str, values: &[Vec<f64>]) -> String {
    let rows = values.len().max(1);
    let cols = values.first().map_or(1, |r| r.len().max(1));
    let flat = values.iter().flatten().filter(|v| v.is_finite());
    let (lo, hi) = flat.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = if lo > hi { (0.0, 1.0) } else { (lo, hi) };
    let size = 480.0;
    let (cw, ch) = (size / cols as f64, size / rows as f64);
    let (left, top) = (70.0, 40.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" font-family="sans-serif" font-size="12">"#,
        left + size + 120.0,
        top + size + 50.0
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
        left + size / 2.0,
        esc(title)
    );
    let color = |v: f64| {
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        let r = (255.0 * t) as u8;
        let b = (255.0 * (1.0 - t)) as u8;
        format!(
            "rgb({r},{},{b})",
            (80.0 + 100.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8
        )
    };
    for (i, row) in values.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let _ = writeln!(
                s,
                r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="{}"><title>{i},{j}: {v:.4}</title></rect>"#,
                left + j as f64 * cw,
                top + i as f64 * ch,
                cw + 0.3,
                ch + 0.3,
                color(*v)
            );
        }
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        left + size / 2.0,
        top + size + 30.0,
        esc(col_label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(25,{}) rotate(-90)" text-anchor="middle">{}</text>"#,
        top + size / 2.0,
        esc(row_label)
    );
    for (k, t) in [(0.0, lo), (0.5, (lo + hi) / 2.0), (1.0, hi)] {
        let y = top + size - k * size;
        let _ = writeln!(
            s,
            r#"<rect x="{}" y="{:.1}" width="16" height="16" fill="{}"/><text x="{}" y="{:.1}">{}</text>"#,
            left + size + 15.0,
            y - 8.0,
            color(t),
            left + size + 36.0,
            y + 4.0,
            fmt_tick(t)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// A scatter of points coloured by group (first two coordinates).
pub fn scatter(title: &str, x_label: &str, y_label: &str, points: &[(f64, f64, usize)]) -> String {
    let k = points.iter().map(|p| p.2).max().map_or(0, |g| g + 1);
    let series: Vec<Series> = (0..k)
        .map(|g| Series {
            name: format!("group {g}"),
            points: points
                .iter()
                .filter(|p| p.2 == g)
                .map(|p| (p.0, p.1))
                .collect(),
        })
        .collect();
    // Reuse the line chart's axes, then draw markers instead of lines.
    let svg = line_chart(title, x_label, y_label, &series);
    let mut out = String::new();
    for line in svg.lines() {
        if let Some(rest) = line.strip_prefix(r#"<polyline fill="none" stroke=""#) {
            let color = &rest[..7];
            let pts = rest
                .split("points=\"")
                .nth(1)
                .and_then(|p| p.strip_suffix("\"/>"))
                .unwrap_or("");
            for p in pts.split_whitespace() {
                if let Some((x, y)) = p.split_once(',') {
                    let _ = writeln!(out, r#"<circle cx="{x}" cy="{y}" r="5" fill="{color}"/>"#);
                }
            }
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charts_are_well_formed_svg_with_every_series() {
        let s = line_chart(
            "t",
            "x",
            "y",
            &[
                Series {
                    name: "a<b".into(),
                    points: vec![(0.0, 1.0), (1.0, 2.0)],
                },
                Series {
                    name: "c".into(),
                    points: vec![(0.0, f64::NAN), (1.0, 3.0)],
                },
            ],
        );
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert_eq!(s.matches("<polyline").count(), 2);
        assert!(s.contains("a&lt;b"));
        let h = heat_map("h", "r", "c", &[vec![0.0, 1.0], vec![2.0, 3.0]]);
        assert_eq!(h.matches("<title>").count(), 4);
        let sc = scatter("s", "x", "y", &[(0.0, 0.0, 0), (1.0, 1.0, 1)]);
        assert_eq!(sc.matches("<circle").count(), 2);
    }

    #[test]
    fn ticks_cover_the_range() {
        let t = ticks(0.0, 97.0);
        assert!(t.first().unwrap() >= &0.0 && t.last().unwrap() <= &97.0);
        assert!(t.len() >= 3);
    }
}
