//! Line and marker charts: a [`Figure`] of [`Panel`]s of [`Series`].

use super::labels::{caption, fmt_tick};
use super::render::{Draw, DrawResult, FONT};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;
use std::path::Path;

/// Line colours in order of first appearance (the matplotlib "tab10" hues).
pub(super) const PALETTE: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Height of a figure's title strip, in pixels.
const TITLE_H: u32 = 40;
/// Vertical position of the first legend entry and the spacing of the others.
const LEGEND_TOP: i32 = 40;
const LEGEND_ROW: i32 = 24;
/// Width of a legend entry's sample (line, band or marker).
const SAMPLE_W: i32 = 28;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) enum Style {
    /// Points joined in the order given.
    #[default]
    Line,
    /// One dot per point (a scatter).
    Markers,
}

/// One named curve of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Its legend entry; series of the same name share a colour across panels.
    pub name: String,
    /// (x, y) in the order they are joined.
    pub points: Vec<(f64, f64)>,
    /// Optional shaded band (x, lower, upper), drawn under every line of its panel.
    pub band: Option<Vec<(f64, f64, f64)>>,
    pub(super) style: Style,
}

impl Series {
    /// A line through `points`.
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            band: None,
            style: Style::Line,
        }
    }

    /// A dot at each of `points`.
    pub fn markers(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            style: Style::Markers,
            ..Self::line(name, points)
        }
    }

    /// The same series with a band of (x, lower, upper) points.
    pub fn with_band(mut self, band: Vec<(f64, f64, f64)>) -> Self {
        self.band = Some(band);
        self
    }

    /// Points and band points that are not drawn because a coordinate is not finite.
    fn left_out(&self) -> usize {
        let pts = self.points.iter().filter(|p| !finite_point(p)).count();
        let band = self.band.iter().flatten().filter(|b| !finite_band(b));
        pts + band.count()
    }
}

/// One chart: axes, their labels and the series drawn on them.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Shown above the chart (may be empty).
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

impl Panel {
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
        }
    }

    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// The axis ranges covering every finite point and band bound.
    fn ranges(&self) -> (Range<f64>, Range<f64>) {
        let (mut xs, mut ys) = (Bounds::default(), Bounds::default());
        for s in &self.series {
            for &(x, y) in s.points.iter().filter(|p| finite_point(p)) {
                xs.add(x);
                ys.add(y);
            }
            for &(x, lo, hi) in s.band.iter().flatten().filter(|b| finite_band(b)) {
                xs.add(x);
                ys.add(lo);
                ys.add(hi);
            }
        }
        let (mut x0, mut x1) = xs.get();
        let (mut y0, mut y1) = ys.get();
        if x1 - x0 < 1e-12 * x0.abs().max(1.0) {
            (x0, x1) = (x0 - 0.5, x1 + 0.5);
        }
        if y1 - y0 < 1e-12 * y0.abs().max(1.0) {
            (y0, y1) = (y0 - 1.0, y1 + 1.0);
        }
        // Room above and below the extremes; markers also need it left and right.
        let pad_y = 0.05 * (y1 - y0);
        let pad_x = if self.series.iter().any(|s| s.style == Style::Markers) {
            0.03 * (x1 - x0)
        } else {
            0.0
        };
        (x0 - pad_x..x1 + pad_x, y0 - pad_y..y1 + pad_y)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        colour_of: &dyn Fn(&str) -> RGBColor,
    ) -> DrawResult<DB> {
        let (x_range, y_range) = self.ranges();
        let left_out = self.series.iter().map(Series::left_out).sum();
        let caption = caption(&self.title, left_out, "point");
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(10)
            .margin_right(24)
            .x_label_area_size(50)
            .y_label_area_size(76);
        if !caption.is_empty() {
            builder.caption(caption, (FONT, 18));
        }
        // Integer x (iterations): one label per integer, none between them.
        let integer_x = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().filter(|p| finite_point(p)).map(|p| p.0))
            .all(|x| x.fract() == 0.0);
        let x_labels = if integer_x {
            ((x_range.end - x_range.start).floor() as usize + 1).clamp(2, 10)
        } else {
            10
        };
        let (x_span, y_span) = (x_range.end - x_range.start, y_range.end - y_range.start);
        let x_tick = |v: &f64| {
            if integer_x && v.fract() != 0.0 {
                String::new()
            } else {
                fmt_tick(*v, x_span)
            }
        };
        let mut chart = builder.build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .x_labels(x_labels)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&x_tick)
            .y_label_formatter(&|v| fmt_tick(*v, y_span))
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .bold_line_style(RGBColor(225, 225, 225).stroke_width(1))
            .light_line_style(TRANSPARENT.stroke_width(0))
            .draw()?;
        // Bands first, so that no band covers another series' line.
        for s in &self.series {
            let colour = colour_of(&s.name);
            for seg in segments(s.band.as_deref().unwrap_or(&[]), finite_band) {
                let outline: Vec<(f64, f64)> = seg
                    .iter()
                    .map(|b| (b.0, b.2))
                    .chain(seg.iter().rev().map(|b| (b.0, b.1)))
                    .collect();
                if seg.len() == 1 {
                    chart.draw_series(std::iter::once(PathElement::new(
                        outline,
                        colour.mix(0.35).stroke_width(3),
                    )))?;
                } else {
                    chart.draw_series(std::iter::once(Polygon::new(
                        outline,
                        colour.mix(0.2).filled(),
                    )))?;
                }
            }
        }
        for s in &self.series {
            let colour = colour_of(&s.name);
            for seg in segments(&s.points, finite_point) {
                match (s.style, seg.len()) {
                    // A lone point of a line would draw nothing: show it as a dot.
                    (Style::Markers, _) | (Style::Line, 1) => {
                        let r = if s.style == Style::Markers { 4 } else { 3 };
                        chart
                            .draw_series(seg.iter().map(|&p| Circle::new(p, r, colour.filled())))?;
                    }
                    (Style::Line, _) => {
                        chart.draw_series(LineSeries::new(seg, colour.stroke_width(2)))?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// Panels side by side (left to right, then the next row) with one legend on
/// the right listing every series name once.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Shown above the panels (may be empty).
    pub title: String,
    pub panels: Vec<Panel>,
    /// Panels per row; 0 (the default) puts up to three in a row.
    pub columns: usize,
    /// Width and height of each panel in pixels (default 640 × 400).
    pub panel_size: (u32, u32),
    /// Series names whose colour is fixed: the i-th takes the palette's i-th
    /// colour in every figure that lists it, so a method is drawn alike in
    /// figures that show different methods; other names take the colours
    /// after these, in order of first appearance.
    pub colour_order: Vec<String>,
}

impl Figure {
    pub fn new(title: impl Into<String>) -> Self {
        Self {
            title: title.into(),
            panels: Vec::new(),
            columns: 0,
            panel_size: (640, 400),
            colour_order: Vec::new(),
        }
    }

    /// The same figure with [`Figure::colour_order`] set to `names`.
    pub fn with_colour_order(mut self, names: &[&str]) -> Self {
        self.colour_order = names.iter().map(|n| n.to_string()).collect();
        self
    }

    pub fn with_panel(mut self, panel: Panel) -> Self {
        self.panels.push(panel);
        self
    }

    /// Writes `stem.svg` and `stem.png` (any extension of `stem` is replaced). Fails on a figure without panels.
    pub fn save(&self, stem: &Path) -> anyhow::Result<()> {
        super::render::save(self, stem, &format!("figure `{}`", self.title))
    }

    #[cfg(test)]
    pub fn to_svg(&self) -> anyhow::Result<String> {
        super::render::render_svg(self)
    }

    /// Distinct series names in order of first appearance, each with its colour,
    /// its style and whether any series of that name has a band.
    fn legend(&self) -> Vec<(String, RGBColor, Style, bool)> {
        let mut entries: Vec<(String, RGBColor, Style, bool)> = Vec::new();
        let mut unlisted = 0;
        for s in self.panels.iter().flat_map(|p| &p.series) {
            match entries.iter_mut().find(|e| e.0 == s.name) {
                Some(e) => e.3 |= s.band.is_some(),
                None => {
                    let slot = match self.colour_order.iter().position(|n| *n == s.name) {
                        Some(i) => i,
                        None => {
                            unlisted += 1;
                            self.colour_order.len() + unlisted - 1
                        }
                    };
                    entries.push((
                        s.name.clone(),
                        PALETTE[slot % PALETTE.len()],
                        s.style,
                        s.band.is_some(),
                    ))
                }
            }
        }
        entries
    }

    /// Rows and columns of the panel grid.
    fn grid(&self) -> (usize, usize) {
        let n = self.panels.len().max(1);
        let cols = if self.columns == 0 { 3 } else { self.columns }.min(n);
        (n.div_ceil(cols), cols)
    }

    fn legend_width(&self) -> anyhow::Result<u32> {
        let font = (FONT, 15).into_font();
        let mut widest = 0;
        for (name, ..) in self.legend() {
            let (w, _) = font
                .box_size(&name)
                .map_err(|e| anyhow::anyhow!("cannot measure `{name}`: {e}"))?;
            widest = widest.max(w);
        }
        Ok(widest + SAMPLE_W as u32 + 40)
    }
}

impl Draw for Figure {
    fn size(&self) -> anyhow::Result<(u32, u32)> {
        anyhow::ensure!(
            !self.panels.is_empty(),
            "figure `{}` has no panel to draw",
            self.title
        );
        let (rows, cols) = self.grid();
        let (pw, ph) = self.panel_size;
        let title_h = if self.title.is_empty() { 0 } else { TITLE_H };
        let legend_h = (LEGEND_TOP + LEGEND_ROW * self.legend().len() as i32) as u32;
        // Wide enough for the title too: a one-panel figure's title is often
        // wider than its panel and legend.
        let title_w = if self.title.is_empty() {
            0
        } else {
            let font = (FONT, 22).into_font();
            let (w, _) = font
                .box_size(&self.title)
                .map_err(|e| anyhow::anyhow!("cannot measure `{}`: {e}", self.title))?;
            w + 40
        };
        Ok((
            (cols as u32 * pw + self.legend_width()?).max(title_w),
            title_h + (rows as u32 * ph).max(legend_h),
        ))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let body = if self.title.is_empty() {
            root.clone()
        } else {
            let (strip, body) = root.split_vertically(TITLE_H);
            let (w, h) = strip.dim_in_pixel();
            let style =
                TextStyle::from((FONT, 22).into_font()).pos(Pos::new(HPos::Center, VPos::Center));
            strip.draw(&Text::new(
                self.title.clone(),
                (w as i32 / 2, h as i32 / 2),
                style,
            ))?;
            body
        };
        let (rows, cols) = self.grid();
        let (pw, ph) = self.panel_size;
        let (grid, legend) = body.split_horizontally(cols as u32 * pw);
        let grid = grid.shrink((0, 0), (cols as u32 * pw, rows as u32 * ph));
        let entries = self.legend();
        let colour_of = |name: &str| entries.iter().find(|e| e.0 == name).map_or(BLACK, |e| e.1);
        for (panel, cell) in self.panels.iter().zip(grid.split_evenly((rows, cols))) {
            panel.draw(&cell, &colour_of)?;
        }
        let text = TextStyle::from((FONT, 15).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        for (i, (name, colour, style, band)) in entries.iter().enumerate() {
            let (x, y) = (8, LEGEND_TOP + LEGEND_ROW * i as i32);
            if *band {
                legend.draw(&Rectangle::new(
                    [(x, y - 8), (x + SAMPLE_W, y + 8)],
                    colour.mix(0.2).filled(),
                ))?;
            }
            match style {
                Style::Line => legend.draw(&PathElement::new(
                    vec![(x, y), (x + SAMPLE_W, y)],
                    colour.stroke_width(2),
                ))?,
                Style::Markers => {
                    legend.draw(&Circle::new((x + SAMPLE_W / 2, y), 4, colour.filled()))?
                }
            }
            legend.draw(&Text::new(
                name.clone(),
                (x + SAMPLE_W + 8, y),
                text.clone(),
            ))?;
        }
        Ok(())
    }
}

fn finite_point(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

fn finite_band(b: &(f64, f64, f64)) -> bool {
    b.0.is_finite() && b.1.is_finite() && b.2.is_finite()
}

/// The maximal runs of consecutive items that pass `keep`: a left-out item
/// breaks the line (or band) instead of being bridged.
fn segments<T: Copy>(items: &[T], keep: fn(&T) -> bool) -> Vec<Vec<T>> {
    items
        .split(|p| !keep(p))
        .filter(|s| !s.is_empty())
        .map(<[T]>::to_vec)
        .collect()
}

/// The smallest and largest value seen, (0, 1) if none.
#[derive(Default)]
struct Bounds(Option<(f64, f64)>);

impl Bounds {
    fn add(&mut self, v: f64) {
        self.0 = Some(self.0.map_or((v, v), |(lo, hi)| (lo.min(v), hi.max(v))));
    }

    fn get(&self) -> (f64, f64) {
        self.0.unwrap_or((0.0, 1.0))
    }
}
