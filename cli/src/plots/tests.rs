//! What a reader of the figures relies on: valid files, one legend entry per
//! name with one colour across panels, bands drawn, non-finite values left out
//! by the stated rule. Elements are counted in the SVG; PNG pixels are not compared.

use super::chart::{Figure, PALETTE, Panel, Series};
use super::heat_map::HeatMap;
use super::heat_map::colour;
use super::render::Draw;
use super::seeds::mean_std;
use plotters::prelude::*;

fn parse(svg: &str) -> roxmltree::Document<'_> {
    let doc = roxmltree::Document::parse(svg).expect("the SVG file is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc
}

fn texts(doc: &roxmltree::Document) -> Vec<String> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| n.text().unwrap_or("").trim().to_string())
        .collect()
}

/// Elements named `tag` whose attribute `attr` is `value`.
fn count(doc: &roxmltree::Document, tag: &str, attr: &str, value: &str) -> usize {
    doc.descendants()
        .filter(|n| n.has_tag_name(tag) && n.attribute(attr) == Some(value))
        .count()
}

fn hex(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

fn rising(offset: f64) -> Vec<(f64, f64)> {
    (1..=5).map(|t| (t as f64, offset + t as f64)).collect()
}

#[test]
fn a_figure_is_an_svg_and_a_png_with_one_legend_entry_per_name() {
    let dir = tempfile::tempdir().unwrap();
    let fig = Figure::new("Q1 on PointGoal-v0")
        .with_panel(
            Panel::new("trpo", "iteration", "mean return")
                .with_series(Series::line("MAPLE-P", rising(0.0)))
                .with_series(Series::line("Single", rising(1.0))),
        )
        .with_panel(
            Panel::new("cmaes", "iteration", "mean return")
                .with_series(Series::line("MAPLE-P", rising(2.0)))
                .with_series(Series::line("LSTM", rising(3.0))),
        );
    fig.save(&dir.path().join("q1")).unwrap();
    let svg = std::fs::read_to_string(dir.path().join("q1.svg")).unwrap();
    let doc = parse(&svg);
    let texts = texts(&doc);
    for name in ["MAPLE-P", "Single", "LSTM"] {
        let n = texts.iter().filter(|t| *t == name).count();
        assert_eq!(n, 1, "`{name}` should have one legend entry, has {n}");
    }
    for label in ["Q1 on PointGoal-v0", "trpo", "cmaes"] {
        assert!(texts.iter().any(|t| t == label), "no text `{label}`");
    }
    assert_eq!(texts.iter().filter(|t| *t == "iteration").count(), 2);
    assert_eq!(texts.iter().filter(|t| *t == "mean return").count(), 2);
    // MAPLE-P keeps its colour in both panels: two lines and its legend sample.
    let first = hex(PALETTE[0]);
    assert_eq!(count(&doc, "polyline", "stroke", &first), 3);
    for c in &PALETTE[1..3] {
        assert_eq!(count(&doc, "polyline", "stroke", &hex(*c)), 2);
    }
    assert_eq!(
        count(&doc, "polygon", "opacity", "0.2"),
        0,
        "no band asked for"
    );

    let (w, h) = Draw::size(&fig).unwrap();
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(dir.path().join("q1.png")).unwrap(),
    ));
    let mut reader = decoder.read_info().expect("the PNG file decodes");
    let mut rgb = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut rgb).unwrap();
    assert_eq!((frame.width, frame.height), (w, h));
    assert_eq!(frame.color_type, png::ColorType::Rgb);
    // The title strip holds nothing but the title: dark pixels there mean the
    // embedded font drew its text.
    let strip = &rgb[..frame.line_size * 40];
    assert!(
        strip.chunks(3).any(|p| p.iter().all(|&c| c < 100)),
        "no text in the PNG's title strip"
    );
}

#[test]
fn a_band_is_drawn_under_its_line_in_its_colour() {
    let runs = vec![rising(0.0), rising(2.0)];
    let s = Series::mean_std("MAPLE-R", &runs);
    assert_eq!(s.points, rising(1.0));
    let band = s.band.clone().unwrap();
    assert_eq!(band[0], (1.0, 1.0, 3.0));
    let fig = Figure::new("").with_panel(
        Panel::new("", "x", "y")
            .with_series(s)
            .with_series(Series::line("plain", rising(5.0))),
    );
    let svg = fig.to_svg().unwrap();
    let doc = parse(&svg);
    let colour = hex(PALETTE[0]);
    let bands: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("polygon"))
        .collect();
    assert_eq!(bands.len(), 1, "one band for the one series that has one");
    assert_eq!(bands[0].attribute("fill"), Some(colour.as_str()));
    assert_eq!(bands[0].attribute("opacity"), Some("0.2"));
    // Drawn before (under) every line.
    let first_line = doc
        .descendants()
        .position(|n| n.has_tag_name("polyline") && n.attribute("stroke") == Some(&hex(PALETTE[1])))
        .unwrap();
    let band_at = doc
        .descendants()
        .position(|n| n.has_tag_name("polygon"))
        .unwrap();
    assert!(band_at < first_line);
    // The legend shows the band behind MAPLE-R's sample only.
    assert_eq!(count(&doc, "rect", "fill", &colour), 1);
    assert_eq!(count(&doc, "rect", "fill", &hex(PALETTE[1])), 0);
}

#[test]
fn non_finite_points_are_left_out_break_the_line_and_are_counted() {
    let s = Series::line(
        "a",
        vec![
            (1.0, 1.0),
            (2.0, f64::NAN),
            (3.0, 3.0),
            (4.0, 4.0),
            (f64::INFINITY, 5.0),
        ],
    )
    .with_band(vec![
        (1.0, 0.0, 2.0),
        (2.0, 1.0, 3.0),
        (3.0, f64::NEG_INFINITY, 4.0),
        (4.0, 3.0, 5.0),
        (5.0, 4.0, 6.0),
    ]);
    let fig = Figure::new("").with_panel(Panel::new("curve", "x", "y").with_series(s));
    let svg = fig.to_svg().unwrap();
    let doc = parse(&svg);
    let colour = hex(PALETTE[0]);
    // (1, 1) alone is a dot; (3, 3)-(4, 4) a line; plus the legend sample.
    assert_eq!(count(&doc, "polyline", "stroke", &colour), 2);
    assert_eq!(count(&doc, "circle", "fill", &colour), 1);
    // The band breaks at x = 3 into two pieces.
    assert_eq!(count(&doc, "polygon", "fill", &colour), 2);
    assert!(
        texts(&doc)
            .iter()
            .any(|t| t == "curve (3 non-finite points not drawn)"),
        "the caption names what was left out: {:?}",
        texts(&doc)
    );
    // A panel of nothing finite still draws, on unit axes.
    let empty = Figure::new("empty").with_panel(
        Panel::new("", "x", "y").with_series(Series::line("nan", vec![(f64::NAN, 1.0)])),
    );
    let doc_svg = empty.to_svg().unwrap();
    assert!(
        texts(&parse(&doc_svg))
            .iter()
            .any(|t| t == "1 non-finite point not drawn")
    );
}

#[test]
fn a_name_in_the_colour_order_has_its_colour_whatever_else_the_figure_shows() {
    let order = ["maple-p", "maple-r", "lstm", "neighbor"];
    // Q2-like: maple-r first; Q4-like: a name outside the order first.
    let q2 = Figure::new("a").with_colour_order(&order).with_panel(
        Panel::new("racos", "iteration", "return")
            .with_series(Series::line("maple-r", rising(0.0)))
            .with_series(Series::line("neighbor", rising(1.0))),
    );
    let q4 = Figure::new("b").with_colour_order(&order).with_panel(
        Panel::new("racos", "iteration", "return")
            .with_series(Series::line("none", rising(0.0)))
            .with_series(Series::line("neighbor", rising(1.0)))
            .with_series(Series::line("other", rising(2.0))),
    );
    // A name's line and its legend sample: two polylines of its colour each.
    let strokes = |fig: &Figure| {
        let svg = fig.to_svg().unwrap();
        let doc = parse(&svg);
        PALETTE
            .iter()
            .map(|c| count(&doc, "polyline", "stroke", &hex(*c)))
            .collect::<Vec<usize>>()
    };
    assert_eq!(strokes(&q2), [0, 2, 0, 2, 0, 0, 0, 0]);
    // Names outside the order take the colours after it, in order of appearance.
    assert_eq!(strokes(&q4), [0, 0, 0, 2, 2, 2, 0, 0]);
    // Without an order, colours follow first appearance as before.
    let plain = Figure::new("c").with_panel(
        Panel::new("racos", "iteration", "return")
            .with_series(Series::line("neighbor", rising(0.0))),
    );
    assert_eq!(strokes(&plain), [2, 0, 0, 0, 0, 0, 0, 0]);
}

#[test]
fn a_figure_without_panels_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let err = Figure::new("nothing")
        .save(&dir.path().join("f"))
        .unwrap_err();
    assert!(format!("{err:#}").contains("has no panel"), "{err:#}");
    assert!(!dir.path().join("f.svg").exists());
}

#[test]
fn mean_std_averages_seeds_at_equal_x() {
    // Equal x: exact mean and population deviation.
    let m = mean_std(&[vec![(0.0, 1.0), (1.0, 3.0)], vec![(0.0, 3.0), (1.0, 7.0)]]);
    assert_eq!(m, [(0.0, 2.0, 1.0), (1.0, 5.0, 2.0)]);
    // Different x (env steps): interpolated on the common range [10, 30].
    let m = mean_std(&[
        vec![(0.0, 0.0), (20.0, 2.0), (40.0, 4.0)],
        vec![(10.0, 1.0), (30.0, 3.0)],
    ]);
    let xs: Vec<f64> = m.iter().map(|p| p.0).collect();
    assert_eq!(xs, [10.0, 20.0, 30.0]);
    for (x, mean, sd) in m {
        assert!((mean - x / 10.0).abs() < 1e-12 && sd.abs() < 1e-12);
    }
    // Unsorted input is sorted; a non-finite x is dropped; a NaN y is a gap.
    let m = mean_std(&[
        vec![(2.0, 2.0), (f64::NAN, 9.0), (1.0, 1.0)],
        vec![(1.0, f64::NAN), (2.0, 2.0)],
    ]);
    assert!(m[0].1.is_nan());
    assert_eq!(m[1], (2.0, 2.0, 0.0));
    // Nothing in common, nothing at all.
    assert!(mean_std(&[vec![(0.0, 1.0)], vec![(1.0, 1.0)]]).is_empty());
    assert!(mean_std(&[]).is_empty());
    assert!(mean_std(&[vec![(0.0, 1.0)], vec![]]).is_empty());
}

#[test]
fn a_heat_map_colours_every_cell_and_greys_non_finite_ones() {
    let dir = tempfile::tempdir().unwrap();
    let map = HeatMap {
        title: "reward vectors".into(),
        row_label: "task i".into(),
        col_label: "prototype j".into(),
        values: vec![vec![0.0, 1.0, 0.5], vec![2.0, f64::NAN, 1.0]],
    };
    map.save(&dir.path().join("rm")).unwrap();
    assert!(dir.path().join("rm.png").is_file());
    let svg = std::fs::read_to_string(dir.path().join("rm.svg")).unwrap();
    let doc = parse(&svg);
    // The colour bar samples slice centres, so the ends belong to cells alone.
    assert_eq!(
        count(&doc, "rect", "fill", &hex(colour(0.0))),
        1,
        "lowest cell"
    );
    assert_eq!(
        count(&doc, "rect", "fill", &hex(colour(1.0))),
        1,
        "highest cell"
    );
    assert_eq!(
        count(&doc, "rect", "fill", &hex(colour(0.5))),
        2,
        "the two 1.0 cells"
    );
    assert_eq!(count(&doc, "rect", "fill", "#C8C8C8"), 1, "the NaN cell");
    let texts = texts(&doc);
    assert!(
        texts
            .iter()
            .any(|t| t == "reward vectors (1 non-finite cell not drawn)")
    );
    assert!(texts.iter().any(|t| t == "task i") && texts.iter().any(|t| t == "prototype j"));

    let ragged = HeatMap {
        values: vec![vec![0.0, 1.0], vec![2.0]],
        ..map.clone()
    };
    let err = ragged.save(&dir.path().join("bad")).unwrap_err();
    assert!(
        format!("{err:#}").contains("row 1 has 1 values where row 0 has 2"),
        "{err:#}"
    );
    let empty = HeatMap {
        values: vec![],
        ..map
    };
    assert!(empty.save(&dir.path().join("bad")).is_err());
}
