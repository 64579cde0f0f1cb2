//! Line charts as PNG and SVG with an embedded font (no system font or fontconfig needed).
//! The PNG is drawn at twice its size and averaged down (the bitmap backend does not
//! anti-alias); every series has its own colour, dash pattern and marker, so that identical
//! series stay visible, and a study gives each of its variants one of these styles for all
//! of its figures ([`Palette`], [`Figure::push_styled`]); the legend goes to the corner with
//! the least data; thresholds are drawn as labelled horizontal lines and marked points
//! (cones) as their own legend entry.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

mod draw;
mod style;

use draw::draw_on;
pub use style::{Dash, Marker, Palette, Style};

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const SIZE: (u32, u32) = (900, 520);

fn ensure_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // registering an embedded TTF only fails on a malformed font, which a test catches
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a chart.
pub struct Series<'a> {
    pub label: &'a str,
    pub points: Vec<(f64, f64)>,
    /// Reference lines are drawn thin, grey and dashed.
    pub reference: bool,
}

/// Points drawn as markers only (e.g. the cones of a course), one legend entry.
pub struct Marks {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// A whole chart.
pub struct Figure<'a> {
    pub title: String,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub series: Vec<Series<'a>>,
    /// Horizontal lines at a value with their label (thresholds).
    pub thresholds: Vec<(f64, String)>,
    pub marks: Vec<Marks>,
    /// Text at a data point (e.g. a lane's name).
    pub notes: Vec<(f64, f64, String)>,
    /// The style given to a series, by its index in `series` (see [`Figure::push_styled`]).
    styles: Vec<Option<Style>>,
}

impl<'a> Figure<'a> {
    pub fn new(title: String, x_label: &'a str, y_label: &'a str, series: Vec<Series<'a>>) -> Self {
        Self {
            title,
            x_label,
            y_label,
            series,
            thresholds: Vec::new(),
            marks: Vec::new(),
            notes: Vec::new(),
            styles: Vec::new(),
        }
    }

    /// Adds a data series drawn in `style`: a study's variant in the style its palette gives
    /// it, so that the variant looks the same in every figure of the study.
    pub fn push_styled(&mut self, series: Series<'a>, style: Option<Style>) {
        self.styles.resize(self.series.len(), None);
        self.styles.push(style);
        self.series.push(series);
    }

    /// The style each series is drawn in, none for a reference line: the one it was given,
    /// or else the `k`-th for the figure's `k`-th data series (lines that are not variants of
    /// a study, such as the four wheels of one, only need to differ within the figure).
    pub fn styles(&self) -> Vec<Option<Style>> {
        let mut k = 0;
        let mut out = Vec::with_capacity(self.series.len());
        for (i, s) in self.series.iter().enumerate() {
            if s.reference {
                out.push(None);
                continue;
            }
            let own = self.styles.get(i).copied().flatten();
            out.push(Some(own.unwrap_or_else(|| Style::nth(k))));
            k += 1;
        }
        out
    }

    /// The data's box (x0, x1, y0, y1), padded in y.
    pub(crate) fn bounds(&self) -> (f64, f64, f64, f64) {
        let (mut x0, mut x1, mut y0, mut y1) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let lines = self.series.iter().flat_map(|s| &s.points);
        for (x, y) in lines.chain(self.marks.iter().flat_map(|m| &m.points)) {
            if x.is_finite() && y.is_finite() {
                (x0, x1) = (x0.min(*x), x1.max(*x));
                (y0, y1) = (y0.min(*y), y1.max(*y));
            }
        }
        for (y, _) in &self.thresholds {
            (y0, y1) = (y0.min(*y), y1.max(*y));
        }
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = ((y1 - y0) * 0.08).max(1e-9);
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        (x0, x1, y0 - pad, y1 + pad)
    }

    /// The corner whose quarter of the plot holds the fewest points.
    pub(crate) fn legend_corner(&self) -> SeriesLabelPosition {
        let (x0, x1, y0, y1) = self.bounds();
        let mut count = [0usize; 4]; // UL, UR, LL, LR
        for (x, y) in self.series.iter().flat_map(|s| &s.points) {
            let (fx, fy) = ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
            let right = fx > 0.6;
            let (left, upper, lower) = (fx < 0.4, fy > 0.6, fy < 0.4);
            for (i, hit) in [left && upper, right && upper, left && lower, right && lower]
                .into_iter()
                .enumerate()
            {
                count[i] += usize::from(hit);
            }
        }
        match (0..4).min_by_key(|&i| (count[i], [1, 0, 3, 2][i])) {
            Some(0) => SeriesLabelPosition::UpperLeft,
            Some(2) => SeriesLabelPosition::LowerLeft,
            Some(3) => SeriesLabelPosition::LowerRight,
            _ => SeriesLabelPosition::UpperRight,
        }
    }
}

/// Draw `series` into `path` (PNG) and beside it as SVG.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
) -> anyhow::Result<()> {
    let series = series
        .iter()
        .map(|s| Series {
            label: s.label,
            points: s.points.clone(),
            reference: s.reference,
        })
        .collect();
    draw(
        path,
        &Figure::new(title.to_string(), x_label, y_label, series),
    )
}

/// Draw `fig` into `path` (PNG, anti-aliased) and `path` with `.svg`.
pub fn draw(path: &Path, fig: &Figure<'_>) -> anyhow::Result<()> {
    ensure_font();
    let fail = |e: Box<dyn std::error::Error>| anyhow::anyhow!("{e}");
    let (w, h) = SIZE;
    let mut big = vec![0u8; (w * h * 12) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut big, (2 * w, 2 * h)).into_drawing_area();
        draw_on(&root, fig, 2).map_err(fail)?;
        root.present()
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("{}: cannot draw", path.display()))?;
    }
    let small = downsample(&big, w, h);
    image::save_buffer(path, &small, w, h, image::ColorType::Rgb8)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    let svg = path.with_extension("svg");
    let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
    draw_on(&root, fig, 1)
        .map_err(fail)
        .with_context(|| format!("{}: cannot draw", svg.display()))?;
    root.present()
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("{}: cannot write", svg.display()))
}

/// Every 2×2 block of an RGB image of twice the size, averaged.
fn downsample(big: &[u8], w: u32, h: u32) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut out = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let at = |dx: usize, dy: usize| {
                    u32::from(big[((2 * y + dy) * 2 * w + 2 * x + dx) * 3 + c])
                };
                let sum = at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1);
                out[(y * w + x) * 3 + c] = ((sum + 2) / 4) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn downsampling_averages_each_two_by_two_block() {
        // a 2×1 image of two pixels from a 4×2 one: black/white stripes average to grey
        let mut big = vec![0u8; 4 * 2 * 3];
        for y in 0..2 {
            for x in [1usize, 3] {
                big[(y * 4 + x) * 3..(y * 4 + x) * 3 + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        big[0] = 100; // one channel of the first block: (100 + 0 + 255 + 255 + 2) / 4
        let small = downsample(&big, 2, 1);
        assert_eq!(small, vec![153, 128, 128, 128, 128, 128]);
    }

    #[test]
    fn the_legend_goes_to_the_emptiest_corner() {
        let rising = Series {
            label: "a",
            points: (0..=100).map(|i| (f64::from(i), f64::from(i))).collect(),
            reference: false,
        };
        // a line from lower left to upper right leaves the other two corners free: the
        // upper left is taken before the lower right
        let fig = Figure::new("t".into(), "x", "y", vec![rising]);
        assert!(matches!(
            fig.legend_corner(),
            SeriesLabelPosition::UpperLeft
        ));
        let falling = Series {
            label: "b",
            points: (0..=100)
                .map(|i| (f64::from(i), f64::from(100 - i)))
                .collect(),
            reference: false,
        };
        let fig = Figure::new("t".into(), "x", "y", vec![falling]);
        assert!(matches!(
            fig.legend_corner(),
            SeriesLabelPosition::UpperRight
        ));
    }

    /// The colours a figure's SVG strokes its lines and markers with.
    fn strokes(svg: &str) -> std::collections::HashSet<String> {
        svg.split("stroke=\"#")
            .skip(1)
            .filter_map(|s| s.get(..6).map(str::to_string))
            .map(|c| format!("#{c}"))
            .collect()
    }

    #[test]
    fn a_variant_keeps_its_style_in_every_figure_of_a_study() {
        let dir = std::env::temp_dir().join(format!("ddev_plot_styles_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let palette = Palette::new(["a", "b", "c"]);
        let line = |label, k: f64| Series {
            label,
            points: (0..50).map(|i| (f64::from(i), k * f64::from(i))).collect(),
            reference: false,
        };
        // the study's three variants, then a figure of only the third and the first, after a
        // reference line: by their place in the figure they would take the first two styles
        let mut all = Figure::new("all".into(), "x", "y", Vec::new());
        let mut some = Figure::new("some".into(), "x", "y", Vec::new());
        for (i, name) in ["a", "b", "c"].into_iter().enumerate() {
            all.push_styled(line(name, i as f64), palette.style(name));
        }
        some.series.push(Series {
            reference: true,
            ..line("reference", 0.5)
        });
        for name in ["c", "a"] {
            some.push_styled(line(name, 1.0), palette.style(name));
        }
        let (a, b, c) = (Style::nth(0), Style::nth(1), Style::nth(2));
        assert_eq!(all.styles(), vec![Some(a), Some(b), Some(c)]);
        assert_eq!(some.styles(), vec![None, Some(c), Some(a)]);
        // and the SVG draws them so: the third's colour, not the second's
        draw(&dir.join("some.png"), &some).unwrap();
        let drawn = strokes(&std::fs::read_to_string(dir.join("some.svg")).unwrap());
        assert!(drawn.contains(&c.svg_colour()) && drawn.contains(&a.svg_colour()));
        assert!(!drawn.contains(&b.svg_colour()), "{drawn:?}");
        // a series pushed without a style still takes the style of its place in the figure
        let plain = Figure::new(
            "plain".into(),
            "x",
            "y",
            vec![line("p", 1.0), line("q", 2.0)],
        );
        assert_eq!(plain.styles(), vec![Some(a), Some(b)]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_figure_is_an_anti_aliased_png_and_an_svg() {
        let dir = std::env::temp_dir().join(format!("ddev_plot_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.png");
        let sine = |k: f64| Series {
            label: "s",
            points: (0..200)
                .map(|i| (f64::from(i), (f64::from(i) / 20.0 + k).sin()))
                .collect(),
            reference: false,
        };
        let mut fig = Figure::new("a sine".into(), "x", "y", vec![sine(0.0), sine(1.0)]);
        fig.thresholds.push((0.5, "half".into()));
        draw(&path, &fig).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), SIZE);
        // a line's edge is blended with the white around it: many more shades than the
        // handful of colours drawn
        let shades: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        assert!(shades.len() > 200, "{} shades", shades.len());
        let svg = std::fs::read_to_string(path.with_extension("svg")).unwrap();
        assert!(svg.contains("a sine") && svg.contains("half"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
