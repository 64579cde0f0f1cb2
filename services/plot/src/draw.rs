//! One figure drawn on a plotters backend, at a scale `s` (2 for the PNG that is averaged
//! down, 1 for the SVG): the mesh, the thresholds, each series as a line with its markers,
//! the marked points, the notes and the legend, in that order (later items are drawn over
//! earlier ones).

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::{Dash, Figure, Marker, Series, Style};

/// Markers per series (spread so that identical series put theirs in different places).
const MARKERS: usize = 14;

type DrawResult = Result<(), Box<dyn std::error::Error>>;
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Pixels at the drawing's scale.
#[derive(Clone, Copy)]
struct Scale(u32);

impl Scale {
    fn px(self, v: u32) -> i32 {
        (v * self.0) as i32
    }
}

pub(crate) fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure<'_>,
    s: u32,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let sc = Scale(s);
    root.fill(&WHITE)?;
    let mut chart = mesh(root, fig, sc)?;
    thresholds(&mut chart, fig, sc)?;
    let mut k = 0;
    for (series, style) in fig.series.iter().zip(fig.styles()) {
        match style {
            None => reference_line(&mut chart, series, sc)?,
            Some(style) => {
                line_with_markers(&mut chart, series, style, k, sc)?;
                k += 1;
            }
        }
    }
    marks_and_notes(&mut chart, fig, sc)?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", sc.px(14)))
        .legend_area_size(sc.px(22))
        .margin(sc.px(6))
        .position(fig.legend_corner())
        .draw()?;
    Ok(())
}

/// The chart's frame: caption, axes over the data's box, grid.
fn mesh<'a, DB: DrawingBackend + 'a>(
    root: &'a DrawingArea<DB, Shift>,
    fig: &Figure<'_>,
    sc: Scale,
) -> Result<Chart<'a, DB>, Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (x0, x1, y0, y1) = fig.bounds();
    let title_size = if fig.title.chars().count() > 80 {
        16
    } else {
        20
    };
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, ("sans-serif", sc.px(title_size)))
        .margin(sc.px(12))
        .x_label_area_size(sc.px(44))
        .y_label_area_size(sc.px(70))
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .label_style(("sans-serif", sc.px(15)))
        .axis_desc_style(("sans-serif", sc.px(16)))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    Ok(chart)
}

/// Each threshold as a grey dashed horizontal line across the chart, labelled in the legend.
fn thresholds<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    fig: &Figure<'_>,
    sc: Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (x0, x1, _, _) = fig.bounds();
    let px = move |v| sc.px(v);
    for (y, label) in &fig.thresholds {
        let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(sc.0);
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
    Ok(())
}

/// A series' finite points.
fn finite<'s>(series: &'s Series<'_>) -> impl Iterator<Item = (f64, f64)> + Clone + 's {
    series
        .points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// A reference series: thin, dark grey and dashed, without markers.
fn reference_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    series: &Series<'_>,
    sc: Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let px = move |v| sc.px(v);
    let style = ShapeStyle::from(&BLACK.mix(0.7)).stroke_width(sc.0);
    let anno = chart.draw_series(DashedLineSeries::new(finite(series), px(8), px(5), style))?;
    if !series.label.is_empty() {
        anno.label(series.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + px(14), y)], style));
    }
    Ok(())
}

/// The figure's `k`-th data series: its line in its style's colour and dash, then its
/// markers, which carry the legend entry (line and marker).
fn line_with_markers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    series: &Series<'_>,
    look: Style,
    k: usize,
    sc: Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let px = move |v| sc.px(v);
    let [r, g, b] = look.colour;
    let colour = RGBColor(r, g, b);
    let style = ShapeStyle::from(&colour).stroke_width(2 * sc.0);
    let points: Vec<(f64, f64)> = finite(series).collect();
    let pts = points.iter().copied();
    match look.dash {
        Dash::Solid => chart.draw_series(LineSeries::new(pts, style))?,
        Dash::Dashed => chart.draw_series(DashedLineSeries::new(pts, px(10), px(5), style))?,
        Dash::Dotted => chart.draw_series(DashedLineSeries::new(pts, px(2), px(4), style))?,
        Dash::LongDashed => chart.draw_series(DashedLineSeries::new(pts, px(18), px(6), style))?,
    };
    // markers every len/MARKERS points, offset by the series' place in the figure so that
    // identical series of one figure put theirs in different places
    let step = (points.len() / MARKERS).max(1);
    let offset = (k * step / 3) % step;
    let marks = points.iter().skip(offset).step_by(step).copied();
    let (w, r) = (px(14), px(4));
    let line =
        move |(x, y)| EmptyElement::at((x, y)) + PathElement::new(vec![(0, 0), (w, 0)], style);
    let m = ShapeStyle::from(&colour).stroke_width(sc.0);
    let label = series.label;
    match look.marker {
        Marker::Circle => chart
            .draw_series(marks.map(|p| Circle::new(p, r, m)))?
            .label(label)
            .legend(move |c| line(c) + Circle::new((w / 2, 0), r, m)),
        Marker::Triangle => chart
            .draw_series(marks.map(|p| TriangleMarker::new(p, r + 1, m)))?
            .label(label)
            .legend(move |c| line(c) + TriangleMarker::new((w / 2, 0), r + 1, m)),
        Marker::Cross => chart
            .draw_series(marks.map(|p| Cross::new(p, r, m)))?
            .label(label)
            .legend(move |c| line(c) + Cross::new((w / 2, 0), r, m)),
        Marker::Disc => chart
            .draw_series(marks.map(|p| Circle::new(p, r, m.filled())))?
            .label(label)
            .legend(move |c| line(c) + Circle::new((w / 2, 0), r, m.filled())),
    };
    Ok(())
}

/// Marked points as orange triangles (one legend entry each set), then the text notes.
fn marks_and_notes<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    fig: &Figure<'_>,
    sc: Scale,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let px = move |v| sc.px(v);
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
    Ok(())
}
