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
//!
//! Files: `chart.rs` (figures of panels of series, and their palette),
//! `heat_map.rs`, `seeds.rs` (a series' mean and band over seeds),
//! `render.rs` (the `Draw` trait, the embedded font, SVG and PNG
//! files), `labels.rs` (tick labels and captions); this file only declares
//! them and re-exports what the commands use.

mod chart;
mod heat_map;
mod labels;
mod render;
mod seeds;

pub use chart::{Figure, Panel, Series};
pub use heat_map::HeatMap;

#[cfg(test)]
mod tests;
