//! Figures of the paper, drawn with plotters as SVG and PNG: PSM bars (Fig. 4), event
//! sequences (Fig. 5), search hypotheses (Fig. 6), trajectories with extracted vs true
//! segments (Fig. 8) and heatmaps with a colour bar (Figs. 18-20).
//!
//! Text needs a font only for the PNG: a 24 KB ASCII subset of DejaVu Sans is compiled in
//! (`assets/`, licence beside it), so no system fonts are needed. SVG text is left to the
//! viewer's sans-serif font.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontTransform;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans-ascii.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is compiled in and known to parse (tested); a failure only loses PNG text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One horizontal segment of a labelled action, in the row's x units.
#[derive(Clone, Debug)]
pub struct Segment {
    /// Where the segment starts, in the row's x units.
    pub from: f64,
    /// Where it ends (`>= from`), in the row's x units.
    pub to: f64,
    /// Index into the figure's legend.
    pub kind: usize,
}

/// A figure's content.
#[derive(Clone, Debug)]
pub enum Plot {
    /// Fig. 4: one panel of P(event) per bin for each action.
    PsmBars {
        /// Figure title.
        title: String,
        /// Per action: its name and its P(event) per bin.
        panels: Vec<(String, Vec<f64>)>,
    },
    /// Fig. 5: rows of event times with labelled segments behind them.
    Events {
        /// Figure title.
        title: String,
        /// Label of the x axis (the unit of the event times and segments).
        x_label: String,
        /// Action names; a segment's `kind` indexes this, and picks its colour.
        legend: Vec<String>,
        /// Per row: its name, its event times and its labelled segments.
        rows: Vec<(String, Vec<f64>, Vec<Segment>)>,
    },
    /// Fig. 6: the top-K PSM windows as lines (rank 1 at the bottom) over the event sequence.
    Hypotheses {
        /// Figure title.
        title: String,
        /// Samples of the observation: the x axis.
        len: usize,
        /// Samples with a semantic event.
        events: Vec<usize>,
        /// The windows (first, last sample), best first.
        windows: Vec<(usize, usize)>,
        /// The true occurrence (first, last sample), drawn behind the windows when known.
        truth: Option<(usize, usize)>,
    },
    /// Fig. 8: x, y, z over time, true segments and extracted segments beneath.
    Trajectory {
        /// Figure title.
        title: String,
        /// Time of each sample (seconds): the x axis.
        t: Vec<f64>,
        /// Position of each sample, one line per axis.
        xyz: Vec<[f64; 3]>,
        /// Action names; a segment's `kind` indexes this, and picks its colour.
        legend: Vec<String>,
        /// True occurrences, in seconds.
        truth: Vec<Segment>,
        /// Extracted occurrences, in seconds, drawn beneath the truth to compare.
        extracted: Vec<Segment>,
    },
    /// Figs. 18-20: a matrix with row groups, column labels and a colour bar.
    Heatmap {
        /// Figure title.
        title: String,
        /// (label, first row, last row) of each row group.
        row_groups: Vec<(String, usize, usize)>,
        /// Column labels, one per column of `values`.
        columns: Vec<String>,
        /// `values[row][column]`, coloured on `range`.
        values: Vec<Vec<f64>>,
        /// Colour range; values outside are clipped.
        range: (f64, f64),
        /// Low values warm (distances) instead of high values warm (likelihoods).
        low_is_warm: bool,
        /// Label of the colour bar (what a value is).
        value_label: String,
    },
}

/// A rendered figure.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem: the report writes `figures/<name>.svg` and `figures/<name>.png`.
    pub name: String,
    /// The plot's title: the figure's caption on the report page.
    pub title: String,
    /// The figure as an SVG document (text in the viewer's sans-serif font).
    pub svg: String,
    /// The same figure as PNG bytes (text in the compiled-in font).
    pub png: Vec<u8>,
}

/// Viridis, 11 stops (dark blue -> yellow).
const VIRIDIS: [(f64, f64, f64); 11] = [
    (0.267, 0.005, 0.329),
    (0.283, 0.141, 0.458),
    (0.254, 0.265, 0.530),
    (0.207, 0.372, 0.553),
    (0.164, 0.471, 0.558),
    (0.128, 0.567, 0.551),
    (0.135, 0.659, 0.518),
    (0.267, 0.749, 0.441),
    (0.478, 0.821, 0.319),
    (0.741, 0.873, 0.150),
    (0.993, 0.906, 0.144),
];

/// Colour of t in [0, 1] (clamped; NaN is grey).
pub fn colour(t: f64) -> RGBColor {
    if t.is_nan() {
        return RGBColor(160, 160, 160);
    }
    let t = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (t.floor() as usize).min(VIRIDIS.len() - 2);
    let f = t - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |x: f64, y: f64| ((x + (y - x) * f) * 255.0).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Distinct colours for action kinds.
const KINDS: [RGBColor; 6] = [
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 140),
    RGBColor(23, 190, 207),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

fn kind_colour(k: usize) -> RGBColor {
    KINDS[k % KINDS.len()]
}

type R = std::result::Result<(), String>;

fn e<E: std::fmt::Display>(x: E) -> String {
    x.to_string()
}

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from(("sans-serif", size).into_font()).color(&BLACK)
}

fn text<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    s: &str,
    at: (i32, i32),
    style: &TextStyle,
) -> R {
    root.draw(&Text::new(s.to_string(), at, style.clone()))
        .map_err(e)
}

fn legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    names: &[String],
    at: (i32, i32),
) -> R {
    let mut x = at.0;
    for (k, n) in names.iter().enumerate() {
        root.draw(&Rectangle::new(
            [(x, at.1 - 6), (x + 14, at.1 + 6)],
            kind_colour(k).filled(),
        ))
        .map_err(e)?;
        text(
            root,
            n,
            (x + 18, at.1),
            &font(13).pos(Pos::new(HPos::Left, VPos::Center)),
        )?;
        x += 30 + 8 * n.len() as i32;
    }
    Ok(())
}

fn draw<DB: DrawingBackend>(plot: &Plot, root: &DrawingArea<DB, Shift>) -> R {
    root.fill(&WHITE).map_err(e)?;
    match plot {
        Plot::PsmBars { title, panels } => psm_bars(root, title, panels)?,
        Plot::Events {
            title,
            x_label,
            legend: names,
            rows,
        } => events(root, title, x_label, names, rows)?,
        Plot::Hypotheses {
            title,
            len,
            events,
            windows,
            truth,
        } => hypotheses(root, title, len, events, windows, truth)?,
        Plot::Trajectory {
            title,
            t,
            xyz,
            legend: names,
            truth,
            extracted,
        } => trajectory(root, title, t, xyz, names, truth, extracted)?,
        Plot::Heatmap {
            title,
            row_groups,
            columns,
            values,
            range,
            low_is_warm,
            value_label,
        } => heatmap(
            root,
            title,
            row_groups,
            columns,
            values,
            range,
            low_is_warm,
            value_label,
        )?,
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Fig. 4: one panel of P(event) per bin for each action.
fn psm_bars<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[(String, Vec<f64>)],
) -> R {
    let (top, rest) = root.split_vertically(36);
    text(
        &top,
        title,
        (10, 18),
        &font(18).pos(Pos::new(HPos::Left, VPos::Center)),
    )?;
    let areas = rest.split_evenly((1, panels.len().max(1)));
    for (area, (name, p)) in areas.iter().zip(panels) {
        let ns = p.len().max(1);
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..ns as f64, 0f64..1f64)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("phase bin")
            .y_desc("P(event)")
            .x_labels(ns.min(10))
            .x_label_formatter(&|v| {
                let i = *v as usize;
                if i < ns {
                    format!("{}", i + 1)
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(e)?;
        chart
            .draw_series(p.iter().enumerate().map(|(i, &v)| {
                Rectangle::new(
                    [(i as f64 + 0.1, 0.0), (i as f64 + 0.9, v)],
                    RGBColor(31, 119, 180).filled(),
                )
            }))
            .map_err(e)?;
    }
    Ok(())
}

/// Fig. 5: rows of event times with labelled segments behind them.
fn events<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    x_label: &str,
    names: &[String],
    rows: &[(String, Vec<f64>, Vec<Segment>)],
) -> R {
    let xmax = rows
        .iter()
        .flat_map(|r| r.1.iter().copied().chain(r.2.iter().map(|s| s.to)))
        .fold(1e-9, f64::max);
    let n = rows.len().max(1) as f64;
    let (top, rest) = root.split_vertically(56);
    text(
        &top,
        title,
        (10, 16),
        &font(18).pos(Pos::new(HPos::Left, VPos::Center)),
    )?;
    legend(&top, names, (14, 42))?;
    let mut chart = ChartBuilder::on(&rest)
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(90)
        .build_cartesian_2d(0f64..xmax * 1.01, 0f64..n)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .x_desc(x_label)
        .draw()
        .map_err(e)?;
    for (i, (name, evs, segs)) in rows.iter().enumerate() {
        let y = i as f64;
        chart
            .draw_series(segs.iter().map(|s| {
                Rectangle::new(
                    [(s.from, y + 0.3), (s.to, y + 0.7)],
                    kind_colour(s.kind).mix(0.6).filled(),
                )
            }))
            .map_err(e)?;
        chart
            .draw_series(
                evs.iter()
                    .map(|&t| Cross::new((t, y + 0.5), 4, BLACK.stroke_width(1))),
            )
            .map_err(e)?;
        let p = chart.backend_coord(&(0.0, y + 0.5));
        text(
            root,
            name,
            (p.0 - 6, p.1),
            &font(12).pos(Pos::new(HPos::Right, VPos::Center)),
        )?;
    }
    Ok(())
}

/// Fig. 6: the top-K PSM windows as lines (rank 1 at the bottom) over the event sequence.
fn hypotheses<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    len: &usize,
    events: &[usize],
    windows: &[(usize, usize)],
    truth: &Option<(usize, usize)>,
) -> R {
    let k = windows.len() as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..*len as f64, -2f64..k + 1.0)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("sample")
        .y_desc("rank of PSM window")
        .draw()
        .map_err(e)?;
    if let Some((a, b)) = truth {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(*a as f64, -2.0), (*b as f64, k + 1.0)],
                kind_colour(0).mix(0.18).filled(),
            )))
            .map_err(e)?;
    }
    chart
        .draw_series(
            events
                .iter()
                .map(|&t| Cross::new((t as f64, -1.0), 4, BLACK.stroke_width(1))),
        )
        .map_err(e)?;
    chart
        .draw_series(windows.iter().enumerate().map(|(r, &(a, b))| {
            PathElement::new(
                vec![(a as f64, r as f64 + 1.0), (b as f64, r as f64 + 1.0)],
                RGBColor(31, 119, 180).stroke_width(2),
            )
        }))
        .map_err(e)?;
    Ok(())
}

/// Fig. 8: x, y, z over time, true segments and extracted segments beneath.
fn trajectory<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    t: &[f64],
    xyz: &[[f64; 3]],
    names: &[String],
    truth: &[Segment],
    extracted: &[Segment],
) -> R {
    let (top, rest) = root.split_vertically(56);
    text(
        &top,
        title,
        (10, 16),
        &font(18).pos(Pos::new(HPos::Left, VPos::Center)),
    )?;
    legend(&top, names, (14, 42))?;
    let (lo, hi) = xyz
        .iter()
        .flat_map(|p| p.iter().copied())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let span = hi - lo;
    let y0 = lo - 0.45 * span;
    let tmax = t.last().copied().unwrap_or(1.0).max(1e-9);
    let mut chart = ChartBuilder::on(&rest)
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..tmax, y0..hi + 0.05 * span)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("position (m)")
        .draw()
        .map_err(e)?;
    let axis_colour = [
        RGBColor(200, 30, 30),
        RGBColor(30, 140, 30),
        RGBColor(30, 30, 200),
    ];
    for d in 0..3 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                t.iter()
                    .zip(xyz)
                    .map(|(&x, p)| (x, p[d]))
                    .collect::<Vec<_>>(),
                axis_colour[d].stroke_width(1),
            )))
            .map_err(e)?;
    }
    let band = |row: f64| {
        (
            lo - (0.12 + 0.15 * row) * span,
            lo - (0.02 + 0.15 * row) * span,
        )
    };
    for (row, segs) in [(0.0, truth), (1.0, extracted)] {
        let (ya, yb) = band(row);
        chart
            .draw_series(
                segs.iter().map(|s| {
                    Rectangle::new([(s.from, ya), (s.to, yb)], kind_colour(s.kind).filled())
                }),
            )
            .map_err(e)?;
        let p = chart.backend_coord(&(0.0, (ya + yb) / 2.0));
        text(
            root,
            if row == 0.0 { "true" } else { "extracted" },
            (p.0 + 4, p.1),
            &font(11).pos(Pos::new(HPos::Left, VPos::Center)),
        )?;
    }
    let p = chart.backend_coord(&(tmax, hi));
    text(
        root,
        "x red, y green, z blue",
        (p.0 - 4, p.1 + 10),
        &font(12).pos(Pos::new(HPos::Right, VPos::Center)),
    )?;
    Ok(())
}

/// Figs. 18-20: a matrix with row groups, column labels and a colour bar.
#[allow(clippy::too_many_arguments)]
fn heatmap<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    row_groups: &[(String, usize, usize)],
    columns: &[String],
    values: &[Vec<f64>],
    range: &(f64, f64),
    low_is_warm: &bool,
    value_label: &str,
) -> R {
    let (w, h) = root.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let (left, top, right, bottom) = (230, 44, 120, 200);
    let nr = values.len().max(1) as i32;
    let nc = columns.len().max(1) as i32;
    let cw = ((w - left - right) / nc).max(1);
    let rh = ((h - top - bottom) as f64 / nr as f64).max(0.5);
    text(
        root,
        title,
        (10, 20),
        &font(18).pos(Pos::new(HPos::Left, VPos::Center)),
    )?;
    let (lo, hi) = *range;
    let scale = |v: f64| {
        let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
        if *low_is_warm {
            1.0 - t
        } else {
            t
        }
    };
    let ry = |r: f64| top + (r * rh).round() as i32;
    for (r, row) in values.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            let x0 = left + c as i32 * cw;
            root.draw(&Rectangle::new(
                [
                    (x0, ry(r as f64)),
                    (x0 + cw, ry(r as f64 + 1.0).max(ry(r as f64) + 1)),
                ],
                colour(scale(v)).filled(),
            ))
            .map_err(e)?;
        }
    }
    let bottom_y = ry(nr as f64);
    for (name, a, b) in row_groups {
        let (ya, yb) = (ry(*a as f64), ry(*b as f64 + 1.0));
        root.draw(&PathElement::new(
            vec![(left - 6, ya), (left + nc * cw, ya)],
            WHITE.stroke_width(1),
        ))
        .map_err(e)?;
        text(
            root,
            name,
            (left - 8, (ya + yb) / 2),
            &font(12).pos(Pos::new(HPos::Right, VPos::Center)),
        )?;
    }
    let rot = TextStyle::from(
        ("sans-serif", 12)
            .into_font()
            .transform(FontTransform::Rotate270),
    )
    .color(&BLACK)
    .pos(Pos::new(HPos::Right, VPos::Center));
    for (c, name) in columns.iter().enumerate() {
        let x = left + c as i32 * cw + cw / 2;
        text(root, name, (x, bottom_y + 8), &rot)?;
    }
    // Colour bar.
    let (bx, by0, by1) = (w - right + 20, top, bottom_y.max(top + 40));
    let steps = 100;
    for s in 0..steps {
        let t = s as f64 / steps as f64;
        let ya = by1 - ((by1 - by0) as f64 * (t + 1.0 / steps as f64)).round() as i32;
        let yb = by1 - ((by1 - by0) as f64 * t).round() as i32;
        root.draw(&Rectangle::new(
            [(bx, ya), (bx + 18, yb)],
            colour(t).filled(),
        ))
        .map_err(e)?;
    }
    let (warm, cold) = if *low_is_warm { (lo, hi) } else { (hi, lo) };
    let lab = font(11).pos(Pos::new(HPos::Left, VPos::Center));
    text(root, &format!("{warm:.3}"), (bx + 22, by0), &lab)?;
    text(root, &format!("{cold:.3}"), (bx + 22, by1), &lab)?;
    text(
        root,
        &format!("{:.3}", (lo + hi) / 2.0),
        (bx + 22, (by0 + by1) / 2),
        &lab,
    )?;
    text(
        root,
        value_label,
        (bx - 4, by1 + 16),
        &font(11).pos(Pos::new(HPos::Left, VPos::Center)),
    )?;
    Ok(())
}

/// Render a plot as SVG and PNG of `size` pixels.
pub fn render(name: &str, plot: &Plot, size: (u32, u32)) -> crate::Result<Figure> {
    register_font();
    let fail = |m: String| crate::Error::usage(format!("figure {name}: {m}"));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(plot, &root).map_err(fail)?;
    }
    let mut buf = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        draw(plot, &root).map_err(fail)?;
    }
    let png = encode_png(&buf, size).map_err(fail)?;
    let title = match plot {
        Plot::PsmBars { title, .. }
        | Plot::Events { title, .. }
        | Plot::Hypotheses { title, .. }
        | Plot::Trajectory { title, .. }
        | Plot::Heatmap { title, .. } => title.clone(),
    };
    Ok(Figure {
        name: name.to_string(),
        title,
        svg,
        png,
    })
}

/// RGB8 buffer -> PNG bytes.
pub fn encode_png(rgb: &[u8], size: (u32, u32)) -> std::result::Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(e)?;
        w.write_image_data(rgb).map_err(e)?;
    }
    Ok(out)
}

/// Colour range of a matrix: [lower quantile, max] of the finite values, so a few very low
/// likelihoods do not wash the rest out.
pub fn robust_range(values: &[Vec<f64>], lower_quantile: f64) -> (f64, f64) {
    let mut v: Vec<f64> = values
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if v.is_empty() {
        return (0.0, 1.0);
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let lo = v[((v.len() - 1) as f64 * lower_quantile).round() as usize];
    let hi = v[v.len() - 1];
    if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_map_ends_and_clamps() {
        assert_eq!(colour(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour(1.0), colour(2.0));
        assert_eq!(colour(-1.0), colour(0.0));
        assert_eq!(colour(f64::NAN), RGBColor(160, 160, 160));
    }

    #[test]
    fn every_plot_renders_to_svg_and_png_with_text() {
        let heat = Plot::Heatmap {
            title: "Recognition".into(),
            row_groups: vec![("t/a".into(), 0, 1), ("t/b".into(), 2, 2)],
            columns: vec!["t/a".into(), "t/b".into()],
            values: vec![vec![-1.0, -3.0], vec![-2.0, -4.0], vec![-5.0, -1.5]],
            range: (-5.0, -1.0),
            low_is_warm: false,
            value_label: "log-likelihood".into(),
        };
        let f = render("heat", &heat, (500, 420)).unwrap();
        assert!(f.svg.starts_with("<svg") && f.svg.contains("Recognition"));
        assert!(f.svg.contains("log-likelihood"));
        let dec = png::Decoder::new(std::io::Cursor::new(&f.png));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (500, 420));
        // Text was rasterised: some dark grey-ish pixels that are not part of the colour map.
        let dark = buf[..info.buffer_size()]
            .chunks(3)
            .filter(|p| p[0] < 60 && p[1] < 60 && p[2] < 60)
            .count();
        assert!(dark > 50, "no text pixels in the PNG ({dark})");
        let others = [
            Plot::PsmBars {
                title: "PSM".into(),
                panels: vec![("grasp".into(), vec![0.1, 0.9, 0.5])],
            },
            Plot::Events {
                title: "events".into(),
                x_label: "time (s)".into(),
                legend: vec!["grasp".into()],
                rows: vec![(
                    "rec_0".into(),
                    vec![0.5, 1.0],
                    vec![Segment {
                        from: 0.2,
                        to: 1.2,
                        kind: 0,
                    }],
                )],
            },
            Plot::Hypotheses {
                title: "hyp".into(),
                len: 100,
                events: vec![3, 50],
                windows: vec![(10, 40), (12, 42)],
                truth: Some((11, 41)),
            },
            Plot::Trajectory {
                title: "traj".into(),
                t: vec![0.0, 1.0, 2.0],
                xyz: vec![[0.0, 0.1, 0.2], [0.1, 0.2, 0.3], [0.2, 0.1, 0.0]],
                legend: vec!["grasp".into()],
                truth: vec![Segment {
                    from: 0.0,
                    to: 1.0,
                    kind: 0,
                }],
                extracted: vec![],
            },
        ];
        for p in &others {
            let f = render("x", p, (400, 300)).unwrap();
            assert!(f.svg.contains("</svg>") && f.png.starts_with(&[0x89, b'P', b'N', b'G']));
        }
    }

    #[test]
    fn robust_range_ignores_the_lowest_tail() {
        let v = vec![
            vec![-1000.0, -1.0, -2.0, -3.0],
            vec![-4.0, f64::NEG_INFINITY, -5.0, -6.0],
        ];
        let (lo, hi) = robust_range(&v, 0.2);
        assert_eq!(hi, -1.0);
        assert!(lo > -1000.0);
    }
}
