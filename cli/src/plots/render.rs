//! Drawing a figure to its files: the [`Draw`] trait every figure implements,
//! the embedded font (registered once per process), SVG and PNG rendering,
//! and [`save`], which writes both atomically.

use anyhow::{Context, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

/// The family name every text style uses; the embedded font is registered under it.
pub(super) const FONT: &str = "sans-serif";
static DEJAVU_SANS: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Something drawable at a fixed size in pixels (the SVG's user units).
pub(super) trait Draw {
    /// Width and height in pixels.
    fn size(&self) -> anyhow::Result<(u32, u32)>;
    /// Draw onto `root`, a white area of [`Draw::size`].
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

pub(super) type DrawResult<DB> =
    Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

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
pub(super) fn render_svg(fig: &impl Draw) -> anyhow::Result<String> {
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
pub(super) fn save(fig: &impl Draw, stem: &Path, what: &str) -> anyhow::Result<()> {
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
