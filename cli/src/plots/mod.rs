//! Figures drawn with plotters, each written as SVG and PNG.
//!
//! [`Figure`] holds one or more [`Panel`]s (e.g. one per optimizer) side by side
//! with one legend for the whole figure, so a method keeps its colour in every
//! panel; a [`Series`] is a named line or set of markers, optionally with a
//! band (±std over seeds: [`Series::mean_std`]). [`HeatMap`] draws a matrix.
//!
//! PNG text is rasterised from DejaVu Sans embedded in the binary
//! (`cli/assets/fonts/`, Bitstream Vera licence), registered with plotters'
//! `ab_glyph` font table, so no figure depends on the fonts of the machine it is
//! drawn on. The SVG file keeps its text as `<text>` elements that the viewer
//! lays out.
//!
//! Non-finite values are never drawn: a point whose x or y is NaN or infinite
//! is left out and breaks its line (so a gap shows where it was), likewise a
//! band point with a non-finite bound and a heat-map cell (drawn grey); the
//! panel's caption says how many were left out.

mod chart;
mod heat_map;
mod seeds;

pub use chart::{Figure, Panel, Series};
pub use heat_map::HeatMap;

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// The family name every text style uses; the embedded font is registered under it.
const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Line colours in order of first appearance (the matplotlib "tab10" hues).
const PALETTE: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0xe3, 0x77, 0xc2),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Something drawable at a fixed size in pixels (the SVG's user units).
trait Draw {
    /// Width and height in pixels.
    fn size(&self) -> anyhow::Result<(u32, u32)>;
    /// Draw onto `root`, a white area of [`Draw::size`].
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Registers the embedded font with plotters once per process; text layout
/// (also of SVG files, whose label areas are measured) fails without it.
fn ensure_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    anyhow::ensure!(ok, "the embedded font DejaVuSans.ttf cannot be read");
    Ok(())
}

/// The SVG text of `fig`.
fn render_svg(fig: &impl Draw) -> anyhow::Result<String> {
    ensure_font()?;
    let size = fig.size()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        fig.draw(&root).map_err(|e| anyhow!("{e}"))?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    Ok(svg)
}

/// The PNG file of `fig` (8-bit RGB).
fn render_png(fig: &impl Draw) -> anyhow::Result<Vec<u8>> {
    ensure_font()?;
    let (w, h) = fig.size()?;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        fig.draw(&root).map_err(|e| anyhow!("{e}"))?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&rgb)?;
    writer.finish()?;
    Ok(out)
}

/// Writes `stem.svg` and `stem.png` (each atomically, like every run-folder file).
fn save(fig: &impl Draw, stem: &Path, what: &str) -> anyhow::Result<()> {
    let svg_path = stem.with_extension("svg");
    let png_path = stem.with_extension("png");
    let svg = render_svg(fig).with_context(|| format!("cannot draw {what}"))?;
    let png = render_png(fig).with_context(|| format!("cannot draw {what}"))?;
    for (path, bytes) in [(&svg_path, svg.as_bytes()), (&png_path, &png[..])] {
        maple_core::artifact::write_atomic(path, bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// A tick label on an axis spanning `span`: large or tiny magnitudes in
/// exponent form, others with up to four decimals, trailing zeros dropped.
/// Either form carries the digits a tenth of the span needs (plotters puts
/// at most about ten labels on an axis), so neighbouring labels never read
/// the same (3.2e5 and 3.25e5, not 3.2e5 twice).
fn fmt_tick(v: f64, span: f64) -> String {
    // Ticks computed as k·step can land on -0.0; print it as 0.
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let step = span.abs() / 10.0;
    let step_exp = if step.is_finite() && step > 0.0 {
        step.log10().floor() as i32
    } else {
        0
    };
    let trim = |s: &str| s.trim_end_matches('0').trim_end_matches('.').to_string();
    if v.abs() >= 1e5 || (v != 0.0 && v.abs() < 1e-3) {
        let exp = v.abs().log10().floor() as i32;
        let digits = (exp - step_exp).clamp(1, 6) as usize;
        let s = format!("{v:.digits$e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        format!("{}e{exponent}", trim(mantissa))
    } else {
        let decimals = (-step_exp).clamp(4, 8) as usize;
        trim(&format!("{v:.decimals$}"))
    }
}

/// The caption of a panel: its title and, if any, how many values were left out.
fn caption(title: &str, left_out: usize, noun: &str) -> String {
    let note = match left_out {
        0 => String::new(),
        1 => format!("1 non-finite {noun} not drawn"),
        n => format!("{n} non-finite {noun}s not drawn"),
    };
    match (title.is_empty(), note.is_empty()) {
        (_, true) => title.to_string(),
        (true, false) => note,
        (false, false) => format!("{title} ({note})"),
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod tick_tests {
    #[test]
    fn ticks_read_as_numbers() {
        let t: Vec<String> = [0.0, -0.0, 1.0, 2.5, -0.25, 1e-13, 0.1 + 0.2, 2e6, 2e-4]
            .into_iter()
            .map(|v| super::fmt_tick(v, 10.0))
            .collect();
        assert_eq!(
            t,
            ["0", "0", "1", "2.5", "-0.25", "0", "0.3", "2e6", "2e-4"]
        );
    }

    #[test]
    fn neighbouring_ticks_never_read_the_same() {
        for (lo, step) in [
            (3.2e5, 5e3),
            (1.0e6, 2.5e4),
            (0.0, 1e-5),
            (1.5e-4, 1e-6),
            (-2e5, 1e3),
        ] {
            let span = 10.0 * step;
            let labels: Vec<String> = (0..=10)
                .map(|k| super::fmt_tick(lo + k as f64 * step, span))
                .collect();
            for w in labels.windows(2) {
                assert_ne!(w[0], w[1], "{labels:?}");
            }
        }
        assert_eq!(super::fmt_tick(3.25e5, 5e4), "3.25e5");
        assert_eq!(super::fmt_tick(3.2e5, 5e4), "3.2e5");
    }
}
