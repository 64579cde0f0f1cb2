//! Line charts as PNG and SVG with an embedded font (no system font or fontconfig needed).
//! The PNG is drawn at twice its size and averaged down (the bitmap backend does not
//! anti-alias); every series has its own colour, dash pattern and marker, so that identical
//! series stay visible; the legend goes to the corner with the least data; thresholds are
//! drawn as labelled horizontal lines and marked points (cones) as their own legend entry.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

const FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
];
const SIZE: (u32, u32) = (900, 520);
/// Markers per series (spread so that identical series put theirs in different places).
const MARKERS: usize = 14;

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
        }
    }

    /// The data's box (x0, x1, y0, y1), padded in y.
    fn bounds(&self) -> (f64, f64, f64, f64) {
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
    fn legend_corner(&self) -> SeriesLabelPosition {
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

/// The line, dash and marker of the `i`-th series (colour, pattern and shape all cycle).
#[derive(Clone, Copy)]
struct Look {
    colour: RGBColor,
    /// 0 solid, 1 dashed, 2 dotted, 3 long dashes.
    dash: usize,
    /// 0 circle, 1 triangle, 2 square, 3 cross.
    marker: usize,
}

impl Look {
    fn of(i: usize) -> Self {
        Self {
            colour: COLORS[i % COLORS.len()],
            dash: i % 4,
            marker: (i / 2 + i) % 4,
        }
    }
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure<'_>,
    s: u32,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let px = |v: u32| (v * s) as i32;
    root.fill(&WHITE)?;
    let (x0, x1, y0, y1) = fig.bounds();
    let title_size = if fig.title.chars().count() > 80 {
        16
    } else {
        20
    };
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, ("sans-serif", px(title_size)))
        .margin(px(12))
        .x_label_area_size(px(44))
        .y_label_area_size(px(70))
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style(("sans-serif", px(15)))
        .axis_desc_style(("sans-serif", px(16)))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    for (y, label) in &fig.thresholds {
        let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(s);
        let anno = chart.draw_series(DashedLineSeries::new(
            [(x0, *y), (x1, *y)],
            px(6),
            px(4),
            style,
        ))?;
        if !label.is_empty() {
            anno.label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + px(14), y)], style));
        }
    }
    let mut k = 0;
    for series in &fig.series {
        let pts = series
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite());
        if series.reference {
            let style = ShapeStyle::from(&BLACK.mix(0.7)).stroke_width(s);
            let anno = chart.draw_series(DashedLineSeries::new(pts, px(8), px(5), style))?;
            if !series.label.is_empty() {
                anno.label(series.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + px(14), y)], style));
            }
            continue;
        }
        let look = Look::of(k);
        let style = ShapeStyle::from(&look.colour).stroke_width(2 * s);
        let points: Vec<(f64, f64)> = pts.collect();
        match look.dash {
            0 => chart.draw_series(LineSeries::new(points.iter().copied(), style))?,
            1 => chart.draw_series(DashedLineSeries::new(
                points.iter().copied(),
                px(10),
                px(5),
                style,
            ))?,
            2 => chart.draw_series(DashedLineSeries::new(
                points.iter().copied(),
                px(2),
                px(4),
                style,
            ))?,
            _ => chart.draw_series(DashedLineSeries::new(
                points.iter().copied(),
                px(18),
                px(6),
                style,
            ))?,
        };
        // markers every len/MARKERS points, offset per series
        let step = (points.len() / MARKERS).max(1);
        let offset = (k * step / 3) % step;
        let marks = points.iter().skip(offset).step_by(step).copied();
        let (w, r) = (px(14), px(4));
        let line =
            move |(x, y)| EmptyElement::at((x, y)) + PathElement::new(vec![(0, 0), (w, 0)], style);
        let m = ShapeStyle::from(&look.colour).stroke_width(s);
        let label = series.label;
        match look.marker {
            0 => chart
                .draw_series(marks.map(|p| Circle::new(p, r, m)))?
                .label(label)
                .legend(move |c| line(c) + Circle::new((w / 2, 0), r, m)),
            1 => chart
                .draw_series(marks.map(|p| TriangleMarker::new(p, r + 1, m)))?
                .label(label)
                .legend(move |c| line(c) + TriangleMarker::new((w / 2, 0), r + 1, m)),
            2 => chart
                .draw_series(marks.map(|p| Cross::new(p, r, m)))?
                .label(label)
                .legend(move |c| line(c) + Cross::new((w / 2, 0), r, m)),
            _ => chart
                .draw_series(marks.map(|p| Circle::new(p, r, m.filled())))?
                .label(label)
                .legend(move |c| line(c) + Circle::new((w / 2, 0), r, m.filled())),
        };
        k += 1;
    }
    for m in &fig.marks {
        let style = ShapeStyle::from(&RGBColor(230, 120, 0)).filled();
        chart
            .draw_series(
                m.points
                    .iter()
                    .map(|p| TriangleMarker::new(*p, px(5), style)),
            )?
            .label(m.label.as_str())
            .legend(move |(x, y)| TriangleMarker::new((x + px(10), y), px(5), style));
    }
    for (x, y, text) in &fig.notes {
        chart.draw_series(std::iter::once(Text::new(
            text.clone(),
            (*x, *y),
            ("sans-serif", px(14)).into_font(),
        )))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", px(14)))
        .legend_area_size(px(22))
        .margin(px(6))
        .position(fig.legend_corner())
        .draw()?;
    Ok(())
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
