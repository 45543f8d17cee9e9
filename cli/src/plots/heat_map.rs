//! A matrix drawn as coloured cells with a colour bar.

use super::labels::{caption, fmt_tick};
use super::render::{Draw, DrawResult, FONT};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Side of the cell grid and width of the colour-bar strip, in pixels.
const GRID: u32 = 520;
const BAR_STRIP: u32 = 130;
/// Steps of the colour bar.
const BAR_STEPS: usize = 64;
/// Colour of a non-finite cell.
const MISSING: RGBColor = RGBColor(200, 200, 200);

/// `values[row][col]` with row 0 at the top, blue (low) to red (high).
#[derive(Debug, Clone)]
pub struct HeatMap {
    pub title: String,
    pub row_label: String,
    pub col_label: String,
    pub values: Vec<Vec<f64>>,
}

impl HeatMap {
    /// Writes `stem.svg` and `stem.png` (any extension of `stem` is replaced). Fails on an empty or ragged matrix.
    pub fn save(&self, stem: &Path) -> anyhow::Result<()> {
        super::render::save(self, stem, &format!("heat map `{}`", self.title))
    }

    /// Lowest and highest finite value ((0, 1) if none).
    fn range(&self) -> (f64, f64) {
        let finite = self.values.iter().flatten().filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
        if lo > hi { (0.0, 1.0) } else { (lo, hi) }
    }
}

/// The colour of `t` in [0, 1]: blue through green-grey to red.
pub(super) fn colour(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let g = 80.0 + 100.0 * (1.0 - (2.0 * t - 1.0).abs());
    RGBColor((255.0 * t) as u8, g as u8, (255.0 * (1.0 - t)) as u8)
}

impl Draw for HeatMap {
    fn size(&self) -> anyhow::Result<(u32, u32)> {
        let cols = self.values.first().map_or(0, Vec::len);
        anyhow::ensure!(cols > 0, "heat map `{}` has no cells to draw", self.title);
        if let Some((i, r)) = self
            .values
            .iter()
            .enumerate()
            .find(|(_, r)| r.len() != cols)
        {
            anyhow::bail!(
                "heat map `{}`: row {i} has {} values where row 0 has {cols}",
                self.title,
                r.len()
            );
        }
        Ok((GRID + 110 + BAR_STRIP, GRID + 130))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let rows = self.values.len();
        let cols = self.values[0].len();
        let (lo, hi) = self.range();
        let t = |v: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        let left_out = self
            .values
            .iter()
            .flatten()
            .filter(|v| !v.is_finite())
            .count();
        let (cells, bar) = root.split_horizontally(GRID + 110);

        let mut chart = ChartBuilder::on(&cells)
            .caption(caption(&self.title, left_out, "cell"), (FONT, 18))
            .margin(10)
            .x_label_area_size(50)
            .y_label_area_size(60)
            // Cell (i, j) is centred on (j, i), so integer ticks name cells;
            // rows grow downwards: row 0 at the top, as the matrix is written.
            .build_cartesian_2d(-0.5..cols as f64 - 0.5, rows as f64 - 0.5..-0.5)?;
        let index = |v: &f64| {
            if v.fract() == 0.0 && *v >= 0.0 {
                format!("{}", *v as usize)
            } else {
                String::new()
            }
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.col_label.as_str())
            .y_desc(self.row_label.as_str())
            .x_label_formatter(&index)
            .y_label_formatter(&index)
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        chart.draw_series(self.values.iter().enumerate().flat_map(|(i, row)| {
            row.iter().enumerate().map(move |(j, &v)| {
                let fill = if v.is_finite() { colour(t(v)) } else { MISSING };
                let (x, y) = (j as f64, i as f64);
                Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], fill.filled())
            })
        }))?;

        // Colour bar: steps at the centre of each slice, labelled low, middle, high.
        let (bx, top, bh) = (16, 60, GRID as i32 - 20);
        let step_h = bh as f64 / BAR_STEPS as f64;
        for k in 0..BAR_STEPS {
            let y0 = top + bh - ((k + 1) as f64 * step_h).round() as i32;
            let y1 = top + bh - (k as f64 * step_h).round() as i32;
            let c = colour((k as f64 + 0.5) / BAR_STEPS as f64);
            bar.draw(&Rectangle::new([(bx, y0), (bx + 18, y1)], c.filled()))?;
        }
        let text = TextStyle::from((FONT, 14).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        for (k, v) in [(0.0, lo), (0.5, (lo + hi) / 2.0), (1.0, hi)] {
            let y = top + bh - (k * bh as f64).round() as i32;
            bar.draw(&Text::new(fmt_tick(v, hi - lo), (bx + 26, y), text.clone()))?;
        }
        Ok(())
    }
}
