//! Line and step charts as SVG (plotters, SVG backend only: no font or image stack
//! to build; the viewer renders the text).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// One named line of (x, y) points, drawn in order.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed lines tell a second family apart (e.g. the paper's numbers).
    pub dashed: bool,
}

const SIZE: (u32, u32) = (760, 460);

/// How a chart is drawn: line charts mark their points, step charts (histogram
/// outlines) start their y axis at zero.
struct Look {
    markers: bool,
    y_from_zero: bool,
    legend: SeriesLabelPosition,
}

/// Writes an SVG line chart with markers and a legend to `path`.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), String> {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    let look = Look {
        markers: true,
        y_from_zero: false,
        legend: SeriesLabelPosition::LowerRight,
    };
    draw(root, path, title, x_label, y_label, series, &look)
}

/// An SVG step chart as text: each series a line without markers (give it the
/// corners of a staircase to draw a histogram's outline), the y axis from zero, the
/// legend upper right. `name` is the file it is for, for error messages. The same
/// series give the same bytes.
pub fn step_chart_svg(
    name: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<String, String> {
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
    let look = Look {
        markers: false,
        y_from_zero: true,
        legend: SeriesLabelPosition::UpperRight,
    };
    draw(root, name, title, x_label, y_label, series, &look)?;
    Ok(svg)
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The chart area of every plot here: margins, label areas and a mesh without minor
/// lines, titled `caption` when given.
fn axes<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    caption: Option<&str>,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
    (x_label, y_label): (&str, &str),
) -> Result<Chart<'a, 'b>, DrawingAreaErrorKind<std::io::Error>> {
    let mut builder = ChartBuilder::on(area);
    if let Some(caption) = caption {
        builder.caption(caption, ("sans-serif", 20));
    }
    let mut chart = builder
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    Ok(chart)
}

fn draw(
    root: DrawingArea<SVGBackend, Shift>,
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    look: &Look,
) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: plotting failed: {e}", path.display());
    let finite = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in finite {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |lo: f64, hi: f64| {
        let span = (hi - lo).abs().max(1e-6);
        (lo - 0.05 * span, hi + 0.05 * span)
    };
    let ((x0, x1), (y0, y1)) = if look.y_from_zero {
        let y1 = y1.max(0.0);
        (pad(x0, x1), (0.0, y1 + 0.05 * y1.max(1e-6)))
    } else {
        (pad(x0, x1), pad(y0, y1))
    };
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart =
        axes(&root, Some(title), (x0..x1, y0..y1), (x_label, y_label)).map_err(|e| err(&e))?;
    for (i, s) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let points: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let style = color.stroke_width(2);
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(points.clone(), 6, 4, style))
                .map_err(|e| err(&e))?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        } else {
            chart
                .draw_series(LineSeries::new(points.clone(), style))
                .map_err(|e| err(&e))?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        if look.markers {
            chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(|e| err(&e))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(look.legend.clone())
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// One line of a [`band_chart_svg`]: a colour from a fixed palette, so that lines of
/// one family (ours and the paper's of one data mix) share it.
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub colour: usize,
    pub dashed: bool,
    pub markers: bool,
    /// (x, lo, hi), drawn as a translucent band in order; a non-finite lo or hi (a
    /// point without an interval) breaks the band there. Empty: no band.
    pub band: Vec<(f64, f64, f64)>,
}

/// Colour-blind-safe (Okabe–Ito) and readable on white, unlike Palette99's yellow.
const LINE_COLOURS: [RGBColor; 6] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(230, 159, 0),
];

/// Width of the legend panel right of the plotting area: a legend drawn inside the
/// axes hides points (the 1.0 column sat under it).
pub const LEGEND_WIDTH: u32 = 230;
const BAND_SIZE: (u32, u32) = (760 + LEGEND_WIDTH, 460);
const BAND_OPACITY: f64 = 0.18;

/// An SVG line chart with interval bands and the legend in a panel right of the axes
/// (starting at x = width − [`LEGEND_WIDTH`], so no data can lie under it). With any
/// band drawn, the legend's last row names the bands `band_label`. `name` is the file
/// it is for, for error messages; the same lines give the same bytes.
pub fn band_chart_svg(
    name: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    lines: &[Line],
    band_label: &str,
) -> Result<String, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: plotting failed: {e}", name.display());
    let finite = |v: &f64| v.is_finite();
    let xs = lines.iter().flat_map(|l| {
        l.points
            .iter()
            .map(|p| p.0)
            .chain(l.band.iter().map(|b| b.0))
    });
    let ys = lines.iter().flat_map(|l| {
        let band = l.band.iter().flat_map(|b| [b.1, b.2]);
        l.points.iter().map(|p| p.1).chain(band)
    });
    let range = |it: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = it
            .filter(finite)
            .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo > hi { (0.0, 1.0) } else { (lo, hi) };
        let span = (hi - lo).abs().max(1e-6);
        (lo - 0.05 * span, hi + 0.05 * span)
    };
    let (x0, x1) = range(&mut { xs });
    let (y0, y1) = range(&mut { ys });
    let any_band = lines
        .iter()
        .any(|l| l.band.iter().any(|b| b.1.is_finite() && b.2.is_finite()));

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, BAND_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let body = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| err(&e))?;
        let (plot_area, legend_area) = body.split_horizontally(BAND_SIZE.0 - LEGEND_WIDTH);
        let mut chart =
            axes(&plot_area, None, (x0..x1, y0..y1), (x_label, y_label)).map_err(|e| err(&e))?;
        // Bands first, so that every line and marker stays on top of them.
        for l in lines {
            let colour = LINE_COLOURS[l.colour % LINE_COLOURS.len()];
            let pieces = l
                .band
                .split(|b| !(b.0.is_finite() && b.1.is_finite() && b.2.is_finite()));
            for piece in pieces.filter(|p| !p.is_empty()) {
                if let [(x, lo, hi)] = piece {
                    // One interval alone has no width to fill: an error bar.
                    let bar = PathElement::new(
                        vec![(*x, *lo), (*x, *hi)],
                        colour.mix(BAND_OPACITY * 2.0).stroke_width(8),
                    );
                    chart
                        .draw_series(std::iter::once(bar))
                        .map_err(|e| err(&e))?;
                    continue;
                }
                let outline: Vec<(f64, f64)> = piece
                    .iter()
                    .map(|b| (b.0, b.2))
                    .chain(piece.iter().rev().map(|b| (b.0, b.1)))
                    .collect();
                let band = Polygon::new(outline, colour.mix(BAND_OPACITY).filled());
                chart
                    .draw_series(std::iter::once(band))
                    .map_err(|e| err(&e))?;
            }
        }
        for l in lines {
            let colour = LINE_COLOURS[l.colour % LINE_COLOURS.len()];
            let points: Vec<(f64, f64)> = l
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            let style = colour.stroke_width(2);
            if l.dashed {
                chart
                    .draw_series(DashedLineSeries::new(points.clone(), 6, 4, style))
                    .map_err(|e| err(&e))?;
            } else {
                chart
                    .draw_series(LineSeries::new(points.clone(), style))
                    .map_err(|e| err(&e))?;
            }
            if l.markers {
                chart
                    .draw_series(points.iter().map(|&p| Circle::new(p, 3, colour.filled())))
                    .map_err(|e| err(&e))?;
            }
        }
        draw_legend(&legend_area, lines, any_band.then_some(band_label)).map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}

/// The legend panel: a sample of each line (its band's colour behind it) and its name,
/// in a box. Samples are lines and rectangles only, never circles or polygons: those
/// are the data's.
fn draw_legend(
    area: &DrawingArea<SVGBackend, Shift>,
    lines: &[Line],
    band_label: Option<&str>,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    const ROW: i32 = 22;
    const TOP: i32 = 14;
    let (left, right) = (10, LEGEND_WIDTH as i32 - 10);
    let rows = lines.len() as i32 + i32::from(band_label.is_some());
    if rows == 0 {
        return Ok(());
    }
    let text = ("sans-serif", 13)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Rectangle::new(
        [(left, TOP), (right, TOP + 8 + rows * ROW)],
        WHITE.filled(),
    ))?;
    area.draw(&Rectangle::new(
        [(left, TOP), (right, TOP + 8 + rows * ROW)],
        BLACK.stroke_width(1),
    ))?;
    let (s0, s1, label_x) = (left + 10, left + 40, left + 48);
    for (i, l) in lines.iter().enumerate() {
        let y = TOP + 4 + ROW / 2 + i as i32 * ROW;
        let colour = LINE_COLOURS[l.colour % LINE_COLOURS.len()];
        if l.band.iter().any(|b| b.1.is_finite() && b.2.is_finite()) {
            area.draw(&Rectangle::new(
                [(s0, y - 6), (s1, y + 6)],
                colour.mix(BAND_OPACITY).filled(),
            ))?;
        }
        let style = colour.stroke_width(2);
        if l.dashed {
            for x in (s0..s1).step_by(10) {
                area.draw(&PathElement::new(vec![(x, y), ((x + 6).min(s1), y)], style))?;
            }
        } else {
            area.draw(&PathElement::new(vec![(s0, y), (s1, y)], style))?;
        }
        area.draw(&Text::new(l.name.clone(), (label_x, y), text.clone()))?;
    }
    if let Some(label) = band_label {
        let y = TOP + 4 + ROW / 2 + lines.len() as i32 * ROW;
        area.draw(&Rectangle::new(
            [(s0, y - 6), (s1, y + 6)],
            BLACK.mix(BAND_OPACITY).filled(),
        ))?;
        area.draw(&Text::new(label.to_string(), (label_x, y), text))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(band: Vec<(f64, f64, f64)>) -> Line {
        Line {
            name: "ours".into(),
            points: band.iter().map(|b| (b.0, 0.5 * (b.1 + b.2))).collect(),
            colour: 0,
            dashed: false,
            markers: true,
            band,
        }
    }

    #[test]
    fn bands_break_where_a_point_has_no_interval() {
        let nan = f64::NAN;
        let band = vec![
            (0.0, 1.0, 2.0),
            (1.0, 1.0, 3.0),
            (2.0, nan, nan),
            (3.0, 0.0, 2.0),
            (4.0, 1.0, 2.0),
            (5.0, nan, nan),
            (6.0, 1.0, 1.5),
        ];
        let svg = band_chart_svg(Path::new("t.svg"), "t", "x", "y", &[line(band)], "CI").unwrap();
        assert_eq!(svg.matches("<polygon").count(), 2, "{svg}");
        assert!(
            svg.contains("\nCI\n</text>"),
            "the bands are named in the legend"
        );
        let again =
            band_chart_svg(Path::new("t.svg"), "t", "x", "y", &[line(Vec::new())], "CI").unwrap();
        assert!(!again.contains("<polygon") && !again.contains("\nCI\n</text>"));
        // the legend box starts right of the plotting area
        let legend = format!(r#"<rect x="{}""#, BAND_SIZE.0 - LEGEND_WIDTH + 10);
        assert!(svg.contains(&legend), "{svg}");
    }
}
