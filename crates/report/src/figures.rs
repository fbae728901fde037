//! The figures, drawn with plotters into a PNG and an SVG of the same size.
//!
//! Text uses DejaVu Sans compiled into the binary (`assets/`, Bitstream Vera licence), so
//! nothing depends on the fonts installed. Colours are the Okabe–Ito palette
//! (colour-blind safe). Axes state their units and the coordinate convention (Fick angles,
//! abduction / elevation / extorsion positive, right eye).

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Result, anyhow};
use image::ImageEncoder as _;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::contour;
use crate::data::Frame;

/// Okabe–Ito colours.
pub const BLUE: RGBColor = RGBColor(0, 114, 178);
/// Vermillion.
pub const VERMILLION: RGBColor = RGBColor(213, 94, 0);
/// Bluish green.
pub const GREEN: RGBColor = RGBColor(0, 158, 115);
/// Orange.
pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
/// Sky blue.
pub const SKY: RGBColor = RGBColor(86, 180, 233);
/// Reddish purple.
pub const PURPLE: RGBColor = RGBColor(204, 121, 167);
/// Near-black.
pub const INK: RGBColor = RGBColor(30, 30, 30);

const FONT: &str = "sans-serif";
static FONT_ONCE: Once = Once::new();

fn register_font() {
    FONT_ONCE.call_once(|| {
        // the bytes are a valid TrueType font compiled in; a failure would leave text blank,
        // which the report tests (PNG not blank, browser screenshot) would see
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// A figure's file could not be written (a full disk): unlike a figure that cannot be
/// drawn from its data, this fails the whole report. Neither file of the figure is then
/// left, nor a temporary file.
#[derive(Debug)]
pub struct WriteError {
    /// The file that could not be written.
    pub path: PathBuf,
    /// Why.
    pub error: std::io::Error,
}

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write {}: {}", self.path.display(), self.error)
    }
}

impl std::error::Error for WriteError {}

/// A written figure: file stem, size in pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name without extension (`<stem>.png`, `<stem>.svg`).
    pub stem: String,
    /// Width and height \[px\].
    pub size: (u32, u32),
    /// Caption for the page.
    pub caption: String,
}

/// Height of one line of the strip under a figure that carries its inputs' statuses
/// \[px\]; the strip is [`STAMP_PAD_PX`] taller than its lines.
const STAMP_LINE_PX: u32 = 16;
/// The strip's margin: above its first line, and left and right of its text \[px\].
const STAMP_PAD_PX: u32 = 6;
/// Size of the strip's text \[px\].
const STAMP_FONT_PX: u32 = 12;

/// `stamp` broken at spaces into lines that each fit `max_width` pixels in `style`, as
/// measured on `area` (greedily: each line takes as many words as fit; a word wider than
/// the whole line stands alone on its line).
fn stamp_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    stamp: &str,
    style: &TextStyle<'_>,
    max_width: u32,
) -> Result<Vec<String>> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in stamp.split_whitespace() {
        if line.is_empty() {
            line.push_str(word);
            continue;
        }
        let longer = format!("{line} {word}");
        if area.estimate_text_size(&longer, style).map_err(err)?.0 > max_width {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        } else {
            line = longer;
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    Ok(lines)
}

/// `draw` on `area`, with `stamp` (the inputs' statuses, e.g. MODELLED) written in a strip
/// along the bottom when there is one, so that the image says it wherever it is shown.
/// The stamp is wrapped to the figure's width, and the strip is as tall as its lines.
fn stamped<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    stamp: &str,
    draw: impl Fn(&DrawingArea<DB, Shift>) -> Result<()>,
) -> Result<()> {
    if stamp.trim().is_empty() {
        return draw(area);
    }
    let (width, height) = area.dim_in_pixel();
    let style = (FONT, STAMP_FONT_PX).into_font().color(&INK);
    let lines = stamp_lines(
        area,
        stamp,
        &style,
        width.saturating_sub(2 * STAMP_PAD_PX + 2),
    )?;
    let strip_px = STAMP_PAD_PX + STAMP_LINE_PX * lines.len() as u32;
    let (body, strip) = area.split_vertically(height.saturating_sub(strip_px));
    for (k, line) in lines.iter().enumerate() {
        let y = (STAMP_PAD_PX - 2 + STAMP_LINE_PX * k as u32) as i32;
        strip
            .draw_text(line, &style, (STAMP_PAD_PX as i32 + 2, y))
            .map_err(err)?;
    }
    draw(&body)
}

/// Draws `draw` into `<dir>/<stem>.png` and `<dir>/<stem>.svg`, with `stamp` (the
/// statuses of the data and curves behind it, or empty) under the plot and at the end
/// of the caption.
fn both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    caption: String,
    stamp: &str,
    draw_png: impl Fn(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
    draw_svg: impl Fn(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
) -> Result<Figure> {
    register_font();
    let caption = if stamp.is_empty() {
        caption
    } else {
        format!("{caption} {stamp}.")
    };
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    // drawn in memory and then written together, each to a temporary file renamed into
    // place (sim::table::write_all_atomic): a failed write (a full disk) leaves neither
    // file nor a temporary one, and says so plainly (the file backends' buffered writers
    // dropped some write errors, and plotters' errors print as a Debug dump)
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let area = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        area.fill(&WHITE).map_err(err)?;
        stamped(&area, stamp, &draw_png)?;
        area.present().map_err(err)?;
    }
    let mut png_bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png_bytes)
        .write_image(&rgb, size.0, size.1, image::ColorType::Rgb8)
        .map_err(|e| anyhow!("cannot encode {} as PNG: {e}", png.display()))?;
    let mut svg_text = String::new();
    {
        let area = SVGBackend::with_string(&mut svg_text, size).into_drawing_area();
        area.fill(&WHITE).map_err(err)?;
        stamped(&area, stamp, &draw_svg)?;
        area.present().map_err(err)?;
    }
    sim::table::write_all_atomic(&[(&png, &png_bytes), (&svg, svg_text.as_bytes())]).map_err(
        |e| match e {
            sim::error::SimError::Io { path, error } => {
                anyhow::Error::new(WriteError { path, error })
            }
            other => anyhow::Error::new(WriteError {
                path: png.clone(),
                error: std::io::Error::other(other.to_string()),
            }),
        },
    )?;
    Ok(Figure {
        stem: stem.to_string(),
        size,
        caption,
    })
}

/// Calls `both` with one generic drawing function.
macro_rules! figure {
    ($dir:expr, $stem:expr, $size:expr, $caption:expr, $stamp:expr, $f:expr) => {
        both($dir, $stem, $size, $caption, $stamp, |a| $f(a), |a| $f(a))
    };
}

/// The distinct values of `v`, ascending.
fn distinct_sorted(v: &[f64]) -> Vec<f64> {
    let mut out = v.to_vec();
    out.sort_by(f64::total_cmp);
    out.dedup();
    out
}

/// The range of the finite `vals`, widened by `pad` of its span on each side (0..1 when
/// there are none). A span below a thousandth of the values' magnitude (a parameter a fit
/// left where it was, a flat line) is widened about its middle to that thousandth; the
/// absolute floor 1e-9 serves values at zero ([`finite_range_at_least`] takes a floor of
/// the caller's, e.g. from a parameter's bounds).
fn finite_range(vals: impl IntoIterator<Item = f64>, pad: f64) -> (f64, f64) {
    finite_range_at_least(vals, pad, 0.0)
}

/// [`finite_range`] with a span of at least `min_span` before the padding (a negative or
/// non-finite `min_span` asks for nothing more).
fn finite_range_at_least(
    vals: impl IntoIterator<Item = f64>,
    pad: f64,
    min_span: f64,
) -> (f64, f64) {
    let (lo, hi) = vals
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let min_span = if min_span.is_finite() { min_span } else { 0.0 };
    let floor = (1e-3 * lo.abs().max(hi.abs())).max(1e-9).max(min_span);
    let (lo, hi) = if hi - lo < floor {
        // (lo + half the span, not half the sum, which overflows near f64::MAX)
        let mid = lo + 0.5 * (hi - lo);
        (mid - 0.5 * floor, mid + 0.5 * floor)
    } else {
        (lo, hi)
    };
    let span = hi - lo;
    let (a, b) = (lo - pad * span, hi + pad * span);
    if a.is_finite() && b.is_finite() {
        (a, b)
    } else {
        (lo, hi)
    }
}

/// Labelled ticks plotters puts on a linear axis unless told otherwise (0.3.7's
/// `MeshStyle` defaults `n_x_labels` and `n_y_labels`).
const AXIS_LABELS: usize = 11;

/// The label of a tick on a linear axis over `lo..hi`, as [`tick_label`] writes it, with
/// the decimals of the step between the ticks plotters draws there (its key points for
/// [`AXIS_LABELS`]: 1, 2 or 5 × 10^k), so that the labels of one axis share their
/// decimals and no two print alike.
///
/// (The step was guessed as the smallest at least a tenth of the span, span/11. But
/// plotters takes the smallest whose ticks *aligned inside* the range number at most 11,
/// which can be finer: over −2.75…2.79 it took 0.5 where the guess gave 1, and the fit's
/// residual axis read 2, 2, 2, 1, 0, 0, −0, −1, −2, −2, −2.)
fn axis_label(v: f64, (lo, hi): (f64, f64)) -> String {
    let span = hi - lo;
    if span.is_infinite() {
        // (a span beyond f64, e.g. −1.7e308…1.7e308: Rust's shortest form, in exponent
        // form, not all 309 digits)
        return format!("{v:e}");
    }
    if span.is_nan() || span <= 0.0 {
        return format!("{v}");
    }
    let ticks = RangedCoordf64::from(lo..hi).key_points(AXIS_LABELS);
    let step = match ticks.as_slice() {
        [a, b, ..] if b > a => b - a,
        _ => span,
    };
    // (just below the step, so that rounding in the ticks cannot take it to the next)
    tick_label(v, nice_step(step * (1.0 - 1e-9)).1)
}

/// The smallest step of 1, 2 or 5 × 10^k that is at least `least` (> 0, finite), with
/// the k of its decimals (5 × 10^k has k, 10^(k+1) has k + 1).
fn nice_step(least: f64) -> (f64, i32) {
    let k = least.log10().floor() as i32;
    [(1.0, k), (2.0, k), (5.0, k), (1.0, k + 1)]
        .into_iter()
        .map(|(m, k)| (tick_value(m, k), k))
        .find(|&(step, _)| step >= least)
        .unwrap_or((tick_value(1.0, k + 1), k + 1))
}

/// A text's box in pixels, with a margin of [`LABEL_GAP_PX`] on each side.
#[derive(Clone, Copy, Debug, PartialEq)]
struct PixelBox {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

/// Space kept clear around a contour label \[px\].
const LABEL_GAP_PX: i32 = 3;

impl PixelBox {
    /// The box of a `w` × `h` text whose top left corner is at (`x`, `y`).
    fn at(x: i32, y: i32, w: u32, h: u32) -> PixelBox {
        let (w, h) = (
            i32::try_from(w).unwrap_or(i32::MAX / 4),
            i32::try_from(h).unwrap_or(i32::MAX / 4),
        );
        PixelBox {
            x0: x - LABEL_GAP_PX,
            y0: y - LABEL_GAP_PX,
            x1: x + w + LABEL_GAP_PX,
            y1: y + h + LABEL_GAP_PX,
        }
    }

    /// Whether the two boxes share any pixel (touching edges do not).
    fn overlaps(&self, other: &PixelBox) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }
}

/// Most labelled ticks on an axis of whole numbers (iterations, residual indices).
const MAX_WHOLE_TICKS: usize = 10;

/// How many labelled ticks an axis of whole numbers over `lo..hi` asks plotters for: the
/// whole numbers in the range, at most [`MAX_WHOLE_TICKS`], so that its steps (1, 2 or
/// 5 × 10^k, the smallest giving no more ticks than asked) are never below 1.
fn whole_tick_count(lo: f64, hi: f64) -> usize {
    let count = (hi.floor() - lo.ceil() + 1.0).max(1.0);
    (count as usize).min(MAX_WHOLE_TICKS)
}

/// The label of a tick on an axis of whole numbers: the number, or nothing between them.
fn whole_label(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        // (+ 0.0: −0 prints as 0)
        format!("{:.0}", v.round() + 0.0)
    } else {
        String::new()
    }
}

/// Most 1, 2, 5 × 10^k ticks on a logarithmic axis before it keeps the decades only.
const MAX_LOG_TICKS: usize = 10;

/// Ticks of a logarithmic axis over `lo..hi` (0 < lo < hi): 1, 2 and 5 × 10^k when at
/// least three of them fall in the range, the decades alone when those are more than
/// [`MAX_LOG_TICKS`] (every n-th decade when those are too); otherwise (a range within
/// about one decade, where plotters' own log ticks, the powers of ten, may be none at
/// all) evenly spaced ticks of a 1, 2 or 5 × 10^k step, at most seven. Each tick comes with its label; there are none unless
/// 0 < lo < hi < ∞.
fn log_ticks(lo: f64, hi: f64) -> Vec<(f64, String)> {
    if !(lo > 0.0 && lo < hi && hi.is_finite()) {
        return Vec::new();
    }
    let k0 = lo.log10().floor() as i32;
    let k1 = hi.log10().ceil() as i32;
    let mut ticks = Vec::new();
    for k in k0..=k1 {
        for m in [1.0, 2.0, 5.0] {
            let v = tick_value(m, k);
            if (lo..=hi).contains(&v) {
                ticks.push((v, tick_label(v, k)));
            }
        }
    }
    if ticks.len() > MAX_LOG_TICKS {
        ticks.retain(|(v, _)| (v.log10() - v.log10().round()).abs() < 1e-9);
        // (and every second, third, … decade when even those are too many)
        let stride = ticks.len().div_ceil(MAX_LOG_TICKS);
        ticks = ticks.into_iter().step_by(stride).collect();
    }
    if ticks.len() >= 3 {
        return ticks;
    }
    // the smallest step that gives at most seven ticks
    let (step, k) = nice_step((hi - lo) / 6.0);
    let (first, last) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (first..=last)
        .map(|i| {
            let v = i as f64 * step;
            (v, tick_label(v, k))
        })
        .collect()
}

/// m × 10^k, rounded to the nearest double of its decimal spelling.
fn tick_value(m: f64, k: i32) -> f64 {
    format!("{m}e{k}").parse().unwrap_or(m * 10f64.powi(k))
}

/// A tick's label, with the decimals that a step of 10^k needs (none for k ≥ 0; zero is
/// `0` when that is more than three), and in scientific notation below 1e-3 and from
/// 1e6, with the mantissa decimals the step needs at the tick's own exponent (at least
/// one), so that ticks 1.25e6 and 1.3e6 do not both read 1.3e6.
fn tick_label(v: f64, k: i32) -> String {
    let a = v.abs();
    if a == 0.0 && k < -3 {
        // (beside scientific labels)
        "0".to_string()
    } else if a != 0.0 && !(1e-3..1e6).contains(&a) {
        let e = a.log10().floor() as i32;
        let decimals = e.saturating_sub(k).clamp(1, 15) as usize;
        format!("{v:.decimals$e}")
    } else {
        let decimals = k.saturating_neg().clamp(0, 17) as usize;
        let text = format!("{v:.decimals$}");
        // (a tick that rounds to zero is 0, not −0)
        if text
            .trim_start_matches('-')
            .chars()
            .all(|c| c == '0' || c == '.')
        {
            format!("{:.decimals$}", 0.0)
        } else {
            text
        }
    }
}

/// Whether a panel's x axis counts (iterations, residual indices: ticks on whole numbers,
/// labelled without decimals) or measures.
#[derive(Clone, Copy, PartialEq, Eq)]
enum XAxis {
    Whole,
    Real,
}

/// A chart with linear f64 axes, its caption, and a mesh with both axis descriptions,
/// in the report's font and sizes: `sizes` = (caption font, margin, y label area) \[px\],
/// `desc` = (x description, y description).
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: impl AsRef<str>,
    sizes: (u32, u32, u32),
    range: (std::ops::Range<f64>, std::ops::Range<f64>),
    x_axis: XAxis,
    desc: (&str, &str),
) -> Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>> {
    let (caption_px, margin, y_label_px) = sizes;
    let (x0, x1) = (range.0.start, range.0.end);
    let y_range = (range.1.start, range.1.end);
    let mut chart = ChartBuilder::on(area)
        .caption(caption.as_ref(), (FONT, caption_px))
        .margin(margin)
        .x_label_area_size(36)
        .y_label_area_size(y_label_px)
        .build_cartesian_2d(range.0, range.1)
        .map_err(err)?;
    let y_label = |v: &f64| axis_label(*v, y_range);
    let x_label = |v: &f64| axis_label(*v, (x0, x1));
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(desc.0)
        .y_desc(desc.1)
        .y_label_formatter(&y_label)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 13));
    if x_axis == XAxis::Whole {
        mesh.x_labels(whole_tick_count(x0, x1))
            .x_label_formatter(&whole_label);
    } else {
        mesh.x_label_formatter(&x_label);
    }
    mesh.draw().map_err(err)?;
    Ok(chart)
}

/// Pursuit strain (paper Fig. 7): LR and MR × anterior/middle/posterior, simulated
/// stretch vs time over the data's mean ± SD band.
pub fn pursuit(dir: &Path, stem: &str, stamp: &str, table: &Frame, status: &str) -> Result<Figure> {
    let muscle = table.strs("muscle")?;
    let segment = table.strs("segment")?;
    let t = table.f64s("t_s")?;
    let sim = table.f64s("simulated")?;
    let mean = table.f64s("data_mean")?;
    let sd = table.f64s("data_sd")?;
    let muscles = ["LR", "MR"];
    let segments = ["anterior", "middle", "posterior"];
    let band_label = format!("data mean ± SD ({status})");
    figure!(
        dir,
        stem,
        (1200, 720),
        format!(
            "Pursuit strain (cf. Wei 2010 Fig. 7): simulated stretch ratio relative to frame 1 over the data band; data status {status}."
        ),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let panels = root.split_evenly((2, 3));
            for (k, area) in panels.iter().enumerate() {
                let (m, s) = (muscles[k / 3], segments[k % 3]);
                let rows: Vec<usize> = (0..t.len())
                    .filter(|&i| muscle[i] == m && segment[i] == s)
                    .collect();
                let (y0, y1) = finite_range(
                    rows.iter()
                        .flat_map(|&i| [sim[i], mean[i] - sd[i], mean[i] + sd[i]]),
                    0.05,
                );
                let (x0, x1) = finite_range(rows.iter().map(|&i| t[i]), 0.0);
                let mut chart = panel(
                    area,
                    format!("{m} {s}"),
                    (18, 8, 52),
                    (x0..x1, y0..y1),
                    XAxis::Real,
                    ("time from movement start [s]", "stretch ratio [1]"),
                )?;
                let band: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|&&i| mean[i].is_finite())
                    .map(|&i| (t[i], mean[i] + sd[i]))
                    .chain(
                        rows.iter()
                            .rev()
                            .filter(|&&i| mean[i].is_finite())
                            .map(|&i| (t[i], mean[i] - sd[i])),
                    )
                    .collect();
                if !band.is_empty() {
                    chart
                        .draw_series(std::iter::once(Polygon::new(band, SKY.mix(0.35).filled())))
                        .map_err(err)?
                        .label(band_label.clone())
                        .legend(|(x, y)| {
                            Rectangle::new([(x, y - 5), (x + 16, y + 5)], SKY.filled())
                        });
                    chart
                        .draw_series(LineSeries::new(
                            rows.iter()
                                .filter(|&&i| mean[i].is_finite())
                                .map(|&i| (t[i], mean[i])),
                            SKY.stroke_width(1),
                        ))
                        .map_err(err)?;
                }
                chart
                    .draw_series(LineSeries::new(
                        rows.iter().map(|&i| (t[i], sim[i])),
                        BLUE.stroke_width(3),
                    ))
                    .map_err(err)?
                    .label("simulated")
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], BLUE.stroke_width(3))
                    });
                if k == 0 {
                    // (the legend where it hides least of the simulated line and the band)
                    let series = |y: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
                        densified(&rows.iter().map(|&i| (t[i], y(i))).collect::<Vec<_>>())
                    };
                    let points = [
                        series(&|i| sim[i]),
                        series(&|i| mean[i]),
                        series(&|i| mean[i] + sd[i]),
                        series(&|i| mean[i] - sd[i]),
                    ];
                    let corner = legend_corner(
                        &chart,
                        &[band_label.as_str(), "simulated"],
                        points.iter().flatten().copied(),
                    )?;
                    chart
                        .configure_series_labels()
                        .background_style(WHITE.mix(0.85))
                        .border_style(INK)
                        .label_font((FONT, LEGEND_FONT_PX))
                        .position(corner)
                        .draw()
                        .map_err(err)?;
                }
            }
            Ok(())
        }
    )
}

/// One line of a panel: label, values, colour, stroke width.
type Line<'a> = (&'a str, &'a Vec<f64>, RGBColor, u32);

/// Saccade (paper Figs. 8–10): position and velocity, desired vs simulated; the
/// activations of the `prescribed` muscle (run 2, which is the scaled firing rate, and
/// run 1's, computed by the QP) and of the horizontal recti it is not; torsion.
///
/// The scaled firing rate is not drawn as a line of its own: run 2 prescribes it, so its
/// line would lie exactly under the prescribed muscle's (the legend says so).
pub fn saccade(
    dir: &Path,
    stem: &str,
    stamp: &str,
    table: &Frame,
    title: &str,
    status: &str,
    prescribed: &str,
) -> Result<Figure> {
    let t: Vec<f64> = table.f64s("t_s")?.iter().map(|t| t * 1e3).collect();
    let series = |c: &str| table.f64s(c);
    let (h_des, h_sim) = (series("h_desired_deg")?, series("h_sim_deg")?);
    let (v_des, v_sim) = (series("h_vel_desired_deg_s")?, series("h_vel_sim_deg_s")?);
    let driven = series(prescribed)?;
    let qp = series("qp_activation_prescribed")?;
    let others: Vec<(String, Vec<f64>)> = ["LR", "MR"]
        .into_iter()
        .filter(|m| *m != prescribed)
        .map(|m| Ok((format!("{m}, run 2"), series(m)?)))
        .collect::<Result<_>>()?;
    let driven_label = format!("{prescribed}, run 2 (= scaled FR)");
    let qp_label = format!("{prescribed} computed by the QP (run 1)");
    let mut innervation: Vec<Line<'_>> = vec![
        (driven_label.as_str(), &driven, VERMILLION, 3),
        (qp_label.as_str(), &qp, ORANGE, 1),
    ];
    for ((label, ys), colour) in others.iter().zip([GREEN, PURPLE]) {
        innervation.push((label.as_str(), ys, colour, 3));
    }
    let (t_des, t_sim) = (series("torsion_desired_deg")?, series("torsion_sim_deg")?);
    // (every panel's desired curve with its status: the velocity and torsion panels said
    // only "desired")
    let desired_label = format!("desired ({status})");
    let panels: Vec<(&str, &str, Vec<Line<'_>>)> = vec![
        (
            "horizontal position",
            "abduction + [deg]",
            vec![
                (desired_label.as_str(), &h_des, INK, 1),
                ("simulated (run 2)", &h_sim, BLUE, 3),
            ],
        ),
        (
            "horizontal velocity",
            "[deg/s]",
            vec![
                (desired_label.as_str(), &v_des, INK, 1),
                ("simulated (run 2)", &v_sim, BLUE, 3),
            ],
        ),
        ("innervation", "activation [1]", innervation),
        (
            "torsion (Listing)",
            "extorsion + [deg]",
            vec![
                (desired_label.as_str(), &t_des, INK, 1),
                ("simulated (run 2)", &t_sim, BLUE, 3),
            ],
        ),
    ];
    figure!(
        dir,
        stem,
        (1200, 820),
        format!(
            "{title} (cf. Wei 2010 Figs. 8-10): desired trace status {status}; run 2 drives {prescribed} with the scaled firing rate."
        ),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let areas = root.split_evenly((2, 2));
            for (area, (name, unit, lines)) in areas.iter().zip(&panels) {
                let (y0, y1) = finite_range(lines.iter().flat_map(|l| l.1.iter().copied()), 0.05);
                let (x0, x1) = finite_range(t.iter().copied(), 0.0);
                let mut chart = panel(
                    area,
                    format!("{title}: {name}"),
                    (17, 8, 56),
                    (x0..x1, y0..y1),
                    XAxis::Real,
                    ("time from onset [ms]", *unit),
                )?;
                for (label, ys, colour, w) in lines {
                    let c = *colour;
                    let w = *w;
                    chart
                        .draw_series(LineSeries::new(
                            t.iter()
                                .zip(ys.iter())
                                .map(|(a, b)| (*a, *b))
                                .filter(|p| p.1.is_finite()),
                            c.stroke_width(w),
                        ))
                        .map_err(err)?
                        .label(*label)
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(w))
                        });
                }
                let labels: Vec<&str> = lines.iter().map(|l| l.0).collect();
                let points = lines
                    .iter()
                    .flat_map(|l| t.iter().copied().zip(l.1.iter().copied()));
                let corner = legend_corner(&chart, &labels, points)?;
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(INK)
                    .label_font((FONT, LEGEND_FONT_PX))
                    .position(corner)
                    .draw()
                    .map_err(err)?;
            }
            Ok(())
        }
    )
}

/// The points of the polyline through `points` with each segment cut in eight, for
/// [`legend_corner`] to see a line between samples that lie far apart (a pursuit's 15
/// frames, a fit's iterations).
fn densified(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(8 * points.len());
    for w in points.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        out.extend((0..8).map(|i| {
            let f = f64::from(i) / 8.0;
            (x0 + f * (x1 - x0), y0 + f * (y1 - y0))
        }));
    }
    out.extend(points.last().copied());
    out
}

/// Font size of the legends \[px\].
const LEGEND_FONT_PX: u32 = 12;

/// The corner of `chart`'s plotting area where a legend of `labels` covers the fewest
/// of `points` (data coordinates; non-finite ones are skipped), so that it hides as
/// little of the data as it can; lower right, then upper right, upper left and lower
/// left on a tie.
///
/// The legend's box is computed as plotters lays it out (`SeriesLabelStyle::draw`, 0.3:
/// the labels' text, a 30 px swatch column and a 10 px margin all round, 5 px from the
/// plotting area's edges), in [`LEGEND_FONT_PX`] of [`FONT`].
fn legend_corner<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &ChartContext<'_, DB, CT>,
    labels: &[&str],
    points: impl Iterator<Item = (f64, f64)>,
) -> Result<SeriesLabelPosition> {
    let style: TextStyle = (FONT, LEGEND_FONT_PX).into_font().into();
    let mut text = MultiLineText::<_, &str>::new((0, 0), &style);
    for label in labels {
        text.push_line(*label);
    }
    let (tw, th) = text
        .estimate_dimension()
        .map_err(|e| anyhow!("cannot lay out the legend: {e:?}"))?;
    let (w, h) = (tw + 30 + 20, th + 20);
    let (xs, ys) = chart.plotting_area().get_pixel_range();
    let (left, right) = (xs.start + 5, xs.end - w - 5);
    let (top, bottom) = (ys.start + 5, ys.end - h - 5);
    let corners = [
        (SeriesLabelPosition::LowerRight, right, bottom),
        (SeriesLabelPosition::UpperRight, right, top),
        (SeriesLabelPosition::UpperLeft, left, top),
        (SeriesLabelPosition::LowerLeft, left, bottom),
    ];
    let mut covered = [0usize; 4];
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        let (px, py) = chart.plotting_area().map_coordinate(&(x, y));
        for (n, (_, x0, y0)) in covered.iter_mut().zip(&corners) {
            if (*x0..=x0 + w).contains(&px) && (*y0..=y0 + h).contains(&py) {
                *n += 1;
            }
        }
    }
    // (the first of the least covered: min_by_key keeps the first minimum)
    Ok(corners
        .into_iter()
        .zip(covered)
        .min_by_key(|(_, n)| *n)
        .map_or(SeriesLabelPosition::LowerRight, |(c, _)| c.0))
}

/// A level label of the innervation maps: its text, its centre (data coordinates) and
/// its size \[px\].
type LevelLabel = (String, (f64, f64), (u32, u32));

/// Iso-innervation contours of LR and MR over the gaze grid (paper Fig. 5).
pub fn maps(dir: &Path, stem: &str, stamp: &str, table: &Frame) -> Result<Figure> {
    let h = table.f64s("h_deg")?;
    let v = table.f64s("v_deg")?;
    let xs = distinct_sorted(&h);
    let ys = distinct_sorted(&v);
    let grid_of = |col: &[f64]| -> Vec<Vec<f64>> {
        ys.iter()
            .map(|&y| {
                xs.iter()
                    .map(|&x| {
                        (0..h.len())
                            .find(|&i| h[i] == x && v[i] == y)
                            .map_or(f64::NAN, |i| col[i])
                    })
                    .collect()
            })
            .collect()
    };
    // a gaze that failed or was not reached (status other than `ok`, e.g. `off gaze`)
    // is left out of the iso-lines and circled; a table without the column has only
    // its failed points' NaNs
    let status = if table.has("status") {
        table.strs("status")?
    } else {
        vec!["ok".to_string(); h.len()]
    };
    let held = |col: Vec<f64>| -> Vec<f64> {
        col.into_iter()
            .zip(&status)
            .map(|(a, st)| if st == "ok" { a } else { f64::NAN })
            .collect()
    };
    let lr = grid_of(&held(table.f64s("LR")?));
    let mr = grid_of(&held(table.f64s("MR")?));
    figure!(
        dir,
        stem,
        (1200, 560),
        "Innervation maps (cf. Wei 2010 Fig. 5): iso-activation lines of LR and MR over the gaze grid (Listing's law); large red circles are gazes the plant could not fixate, or ended more than 0.2 deg from (status in maps.csv), left out of the iso-lines.".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let areas = root.split_evenly((1, 2));
            for (area, (name, z, colour)) in areas.iter().zip([("LR", &lr, VERMILLION), ("MR", &mr, BLUE)])
            {
                let (x0, x1) = finite_range(xs.iter().copied(), 0.02);
                let (y0, y1) = finite_range(ys.iter().copied(), 0.02);
                let mut chart = panel(area, format!("{name} static activation"), (18, 10, 46), (x0..x1, y0..y1), XAxis::Real, ("horizontal gaze, abduction + [deg Fick]", "vertical gaze, elevation + [deg]"))?;
                let label_style = (FONT, 12)
                    .into_font()
                    .color(&INK)
                    .pos(Pos::new(HPos::Center, VPos::Center));
                // the grid points, as the labels must leave them clear; failed ones circled
                let dot_radius = |ok: bool| if ok { 2 } else { 5 };
                let dots: Vec<PixelBox> = ys
                    .iter()
                    .enumerate()
                    .flat_map(|(j, &y)| xs.iter().enumerate().map(move |(i, &x)| (x, y, z[j][i].is_finite())))
                    .map(|(x, y, ok)| {
                        let (px, py) = chart.backend_coord(&(x, y));
                        let r = dot_radius(ok);
                        PixelBox::at(px - r, py - r, 2 * r.unsigned_abs(), 2 * r.unsigned_abs())
                    })
                    .collect();
                let half = |d: u32| i32::try_from(d / 2).unwrap_or(0);
                // pixel boxes of the labels placed so far in this panel, and the labels
                let mut placed: Vec<PixelBox> = Vec::new();
                let mut labels: Vec<LevelLabel> = Vec::new();
                for level in contour::levels(z, 8) {
                    let segs = contour::contour(&xs, &ys, z, level);
                    chart
                        .draw_series(
                            segs.iter()
                                .map(|s| PathElement::new(vec![s[0], s[1]], colour.stroke_width(2))),
                        )
                        .map_err(err)?;
                    // label each level once, centred on its line: at the segment middle
                    // nearest the middle of the vertical range whose label overlaps no
                    // label placed before (close levels, e.g. where a muscle's activation
                    // climbs steeply, would otherwise print over each other) and no grid
                    // point (labels on the dots were hard to read); a level with no free
                    // place goes unlabelled
                    let text = format!("{level:.2}");
                    let (tw, th) = area.estimate_text_size(&text, &label_style).map_err(err)?;
                    let mid = 0.5 * (y0 + y1);
                    let mut middles: Vec<(f64, f64)> = segs
                        .iter()
                        .map(|s| (0.5 * (s[0].0 + s[1].0), 0.5 * (s[0].1 + s[1].1)))
                        .collect();
                    middles.sort_by(|a, b| (a.1 - mid).abs().total_cmp(&(b.1 - mid).abs()));
                    let free = middles.into_iter().find_map(|p| {
                        let (px, py) = chart.backend_coord(&p);
                        let b = PixelBox::at(px - half(tw), py - half(th), tw, th);
                        placed.iter().chain(&dots).all(|q| !q.overlaps(&b)).then_some((p, b))
                    });
                    if let Some((p, b)) = free {
                        placed.push(b);
                        labels.push((text, p, (tw, th)));
                    }
                }
                chart
                    .draw_series(ys.iter().enumerate().flat_map(|(j, &y)| {
                        xs.iter().enumerate().map(move |(i, &x)| {
                            let ok = z[j][i].is_finite();
                            EmptyElement::at((x, y))
                                + Circle::new((0, 0), dot_radius(ok), if ok { INK.filled() } else { VERMILLION.stroke_width(2) })
                        })
                    }))
                    .map_err(err)?;
                // the labels last, each on a white patch that breaks the lines under it
                for (text, p, (tw, th)) in labels {
                    let (hw, hh) = (half(tw) + 2, half(th) + 1);
                    chart
                        .draw_series(std::iter::once(
                            EmptyElement::at(p)
                                + Rectangle::new([(-hw, -hh), (hw, hh)], WHITE.filled())
                                + Text::new(text, (0, 0), label_style.clone()),
                        ))
                        .map_err(err)?;
                }
            }
            Ok(())
        }
    )
}

/// The two arms of a cross at `centre`, `arm` long each way, turned by the torsion
/// `torsion_deg` (extorsion +) of a right eye on axes with abduction to the right:
/// extorsion turns the vertical meridian's top temporally, towards +x, so clockwise.
/// The horizontal arm first, then the vertical one from its bottom to its top.
fn torsion_cross(centre: (f64, f64), arm: f64, torsion_deg: f64) -> [[(f64, f64); 2]; 2] {
    let (cx, cy) = centre;
    let a = -torsion_deg.to_radians();
    let (c, s) = (a.cos(), a.sin());
    [
        [(cx - arm * c, cy - arm * s), (cx + arm * c, cy + arm * s)],
        [(cx + arm * s, cy - arm * c), (cx - arm * s, cy + arm * c)],
    ]
}

/// SOP deviations (paper Fig. 11): at each grid gaze a cross displaced by the deviation
/// (to scale) and tilted by the torsional deviation.
pub fn sop(dir: &Path, stem: &str, stamp: &str, table: &Frame) -> Result<Figure> {
    let h = table.f64s("h_deg")?;
    let v = table.f64s("v_deg")?;
    let dh = table.f64s("dev_h_deg")?;
    let dv = table.f64s("dev_v_deg")?;
    let dt = table.f64s("dev_t_deg")?;
    let status = table.strs("status")?;
    figure!(
        dir,
        stem,
        (900, 820),
        "SOP (cf. Wei 2010 Fig. 11): dots are the fixated gazes, crosses the eye after the SO is set to zero (deviation to scale, 1:1); a cross's tilt is the torsional deviation (clockwise = extorsion: the top of the eye turns temporally, to the right on these axes). A red cross is a gaze left out of the metrics, marked with its status: \"not at rest\" where the eye had not come to rest by the run's max_settle_s, \"off gaze\" where the fixation before the palsy did not reach the gaze (its deviation is from where the eye was, not from the dot).".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let (x0, x1) = finite_range(h.iter().copied().chain(h.iter().zip(&dh).map(|(a, b)| a + b)), 0.12);
            let (y0, y1) = finite_range(v.iter().copied().chain(v.iter().zip(&dv).map(|(a, b)| a + b)), 0.12);
            let mut chart = panel(root, "Superior oblique palsy: deviation at each gaze", (18, 12, 48), (x0..x1, y0..y1), XAxis::Real, ("horizontal, abduction + [deg Fick]", "vertical, elevation + [deg]"))?;
            let arm = 1.5;
            for i in 0..h.len() {
                if !(dh[i].is_finite() && dv[i].is_finite() && dt[i].is_finite()) {
                    chart
                        .draw_series(std::iter::once(Text::new("failed", (h[i], v[i]), (FONT, 12).into_font().color(&VERMILLION))))
                        .map_err(err)?;
                    continue;
                }
                let (cx, cy) = (h[i] + dh[i], v[i] + dv[i]);
                let arms = torsion_cross((cx, cy), arm, dt[i]).map(Vec::from);
                chart
                    .draw_series(std::iter::once(PathElement::new(vec![(h[i], v[i]), (cx, cy)], SKY.stroke_width(1))))
                    .map_err(err)?;
                let at_rest = status[i] == "ok";
                let colour = if at_rest { BLUE } else { VERMILLION };
                chart
                    .draw_series(arms.into_iter().map(|p| PathElement::new(p, colour.stroke_width(3))))
                    .map_err(err)?;
                if !at_rest {
                    // the status's kind, before its numbers (`not at rest: ...`, `off gaze:
                    // ... before the palsy`): every status but `ok` was drawn "not at rest"
                    let kind = status[i].split(':').next().unwrap_or_default().trim();
                    chart
                        .draw_series(std::iter::once(Text::new(kind.to_string(), (cx + arm, cy + arm), (FONT, 12).into_font().color(&VERMILLION))))
                        .map_err(err)?;
                }
                chart
                    .draw_series(std::iter::once(Circle::new((h[i], v[i]), 2, INK.filled())))
                    .map_err(err)?;
            }
            Ok(())
        }
    )
}

/// Fit convergence: cost vs iteration (log scale), one line per start.
pub fn fit_cost(dir: &Path, stem: &str, stamp: &str, trace: &Frame) -> Result<Figure> {
    let start = trace.f64s("start")?;
    let it = trace.f64s("iteration")?;
    let cost = trace.f64s("cost")?;
    let accepted = trace.strs("accepted")?;
    let starts = distinct_sorted(&start);
    let palette = [BLUE, VERMILLION, GREEN, ORANGE, PURPLE, SKY, INK];
    figure!(
        dir,
        stem,
        (900, 560),
        "Cost after each iteration (filled = step accepted, open = rejected).".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let (c0, c1) = finite_range(cost.iter().copied().filter(|c| *c > 0.0), 0.0);
            let (c0, c1) = (c0.max(1e-12) * 0.8, (c1 * 1.25).min(f64::MAX));
            let (x0, x1) = finite_range(it.iter().copied(), 0.02);
            // (the cost's own ticks: plotters labels the powers of ten only, and a fit's
            // cost often stays within one decade)
            let ticks = log_ticks(c0, c1);
            let y_label = |v: &f64| {
                ticks
                    .iter()
                    .find(|(t, _)| t == v)
                    .map_or_else(String::new, |(_, label)| label.clone())
            };
            let mut chart = ChartBuilder::on(root)
                .caption("Fit convergence", (FONT, 18))
                .margin(12)
                .x_label_area_size(38)
                .y_label_area_size(70)
                .build_cartesian_2d(
                    x0..x1,
                    (c0..c1)
                        .log_scale()
                        .with_key_points(ticks.iter().map(|(t, _)| *t).collect()),
                )
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("iteration")
                .y_desc("cost ½‖r‖² [1] (log)")
                .x_labels(whole_tick_count(x0, x1))
                .x_label_formatter(&whole_label)
                .y_label_formatter(&y_label)
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 13))
                .draw()
                .map_err(err)?;
            let mut labels: Vec<String> = Vec::new();
            let mut points: Vec<(f64, f64)> = Vec::new();
            for (k, s) in starts.iter().enumerate() {
                let colour = palette[k % palette.len()];
                // (an empty cost, no finite best yet, is not drawn)
                let rows: Vec<usize> = (0..it.len())
                    .filter(|&i| start[i] == *s && cost[i].is_finite() && cost[i] > 0.0)
                    .collect();
                labels.push(format!("start {s}"));
                points.extend(densified(
                    &rows.iter().map(|&i| (it[i], cost[i])).collect::<Vec<_>>(),
                ));
                chart
                    .draw_series(LineSeries::new(
                        rows.iter().map(|&i| (it[i], cost[i])),
                        colour.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(format!("start {s}"))
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                    });
                chart
                    .draw_series(rows.iter().map(|&i| {
                        let ok = accepted[i] == "true";
                        Circle::new(
                            (it[i], cost[i]),
                            4,
                            if ok {
                                colour.filled()
                            } else {
                                colour.stroke_width(1)
                            },
                        )
                    }))
                    .map_err(err)?;
            }
            let labels: Vec<&str> = labels.iter().map(String::as_str).collect();
            let corner = legend_corner(&chart, &labels, points.into_iter())?;
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(INK)
                .label_font((FONT, LEGEND_FONT_PX))
                .position(corner)
                .draw()
                .map_err(err)?;
            Ok(())
        }
    )
}

/// What a fit's `result.json` says of one parameter, for its trajectory panel.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    /// Catalogue name, e.g. `pulley_ap_offset.LR` (the trace's column is `theta.<name>`).
    pub name: String,
    /// Unit, e.g. `mm` (`1` for a dimensionless factor).
    pub unit: String,
    /// Lower bound of the fit.
    pub lower: f64,
    /// Upper bound of the fit.
    pub upper: f64,
}

/// Parameter trajectories: each `theta.<name>` column of a fit trace against the
/// iteration, one panel per parameter, one line per start. A parameter that `params`
/// describes gets its unit on the axis and its bounds, where they fall in the panel, as
/// dashed lines labelled "lower bound" / "upper bound" (a parameter that ends on one is
/// seen to).
pub fn fit_params(
    dir: &Path,
    stem: &str,
    stamp: &str,
    trace: &Frame,
    params: &[ParamInfo],
) -> Result<Figure> {
    let names: Vec<String> = trace
        .columns()
        .into_iter()
        .filter(|c| c.starts_with("theta."))
        .collect();
    if names.is_empty() {
        return Err(anyhow!("the fit trace has no theta.<name> columns"));
    }
    let start = trace.f64s("start")?;
    let it = trace.f64s("iteration")?;
    let values = names
        .iter()
        .map(|n| trace.f64s(n))
        .collect::<Result<Vec<_>>>()?;
    let starts = distinct_sorted(&start);
    let cols = names.len().min(3);
    let rows = names.len().div_ceil(cols);
    let palette = [BLUE, VERMILLION, GREEN, ORANGE, PURPLE, SKY, INK];
    let grey = RGBColor(120, 120, 120);
    figure!(
        dir,
        stem,
        (1200, 300 * rows as u32),
        "Parameter values after each iteration (one line per start); dashed: the fit's bounds, where they fall in a panel.".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let areas = root.split_evenly((rows, cols));
            for (k, (name, ys)) in names.iter().zip(&values).enumerate() {
                let name = name.trim_start_matches("theta.");
                let info = params.iter().find(|p| p.name == name);
                let y_desc = match info {
                    Some(p) if !p.unit.is_empty() => format!("value [{}]", p.unit),
                    _ => "value".to_string(),
                };
                let (x0, x1) = finite_range(it.iter().copied(), 0.02);
                // (a parameter that stays put, at 0 say, spans a thousandth of its bounds)
                let min_span = info.map_or(0.0, |p| 1e-3 * (p.upper - p.lower));
                let (y0, y1) = finite_range_at_least(ys.iter().copied(), 0.08, min_span);
                let mut chart = panel(
                    &areas[k],
                    name,
                    (15, 8, 70),
                    (x0..x1, y0..y1),
                    XAxis::Whole,
                    ("iteration", &y_desc),
                )?;
                let bounds = info.map_or_else(Vec::new, |p| vec![(p.lower, "lower bound"), (p.upper, "upper bound")]);
                for (b, label) in bounds {
                    if !(b.is_finite() && (y0..=y1).contains(&b)) {
                        continue;
                    }
                    chart
                        .draw_series(DashedLineSeries::new([(x0, b), (x1, b)], 6, 4, grey.stroke_width(1)))
                        .map_err(err)?;
                    // (the label above the line at the panel's right end, right-aligned)
                    let style = (FONT, 12).into_font().color(&grey).pos(Pos::new(HPos::Right, VPos::Bottom));
                    chart
                        .draw_series(std::iter::once(Text::new(label, (x1, b), style)))
                        .map_err(err)?;
                }
                for (j, s) in starts.iter().enumerate() {
                    let c = palette[j % palette.len()];
                    chart
                        .draw_series(LineSeries::new(
                            (0..it.len())
                                .filter(|&i| start[i] == *s)
                                .map(|i| (it[i], ys[i])),
                            c.stroke_width(2),
                        ))
                        .map_err(err)?;
                }
            }
            Ok(())
        }
    )
}

/// Residuals at the optimum against their index, coloured by part, with the ±1 and ±2
/// bands of SD-normalised residuals.
pub fn fit_residuals(dir: &Path, stem: &str, stamp: &str, table: &Frame) -> Result<Figure> {
    let idx = table.f64s("index")?;
    let r = table.f64s("residual")?;
    let part = table.strs("part")?;
    let mut parts = part.clone();
    parts.dedup();
    let palette = [BLUE, VERMILLION, GREEN, ORANGE, PURPLE, SKY, INK];
    figure!(
        dir,
        stem,
        (1200, 460),
        "Normalised residuals at the optimum (simulated − data, over the data SD or the stated scale), by part; grey lines at ±1 and ±2.".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let (x0, x1) = finite_range(idx.iter().copied(), 0.02);
            let (y0, y1) = finite_range(r.iter().copied().chain([-2.5, 2.5]), 0.05);
            let mut chart = panel(
                root,
                "Residuals at the optimum",
                (18, 12, 50),
                (x0..x1, y0..y1),
                XAxis::Whole,
                ("residual index", "normalised residual [1]"),
            )?;
            for level in [-2.0, -1.0, 1.0, 2.0] {
                chart
                    .draw_series(LineSeries::new(
                        [(x0, level), (x1, level)],
                        RGBColor(170, 170, 170).stroke_width(1),
                    ))
                    .map_err(err)?;
            }
            for (k, p) in parts.iter().enumerate() {
                let c = palette[k % palette.len()];
                chart
                    .draw_series(
                        (0..idx.len())
                            .filter(|&i| part[i] == *p)
                            .map(|i| Circle::new((idx[i], r[i]), 3, c.filled())),
                    )
                    .map_err(err)?
                    .label(p.clone())
                    .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
            }
            let labels: Vec<&str> = parts.iter().map(String::as_str).collect();
            let points = idx.iter().copied().zip(r.iter().copied());
            let corner = legend_corner(&chart, &labels, points)?;
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(INK)
                .label_font((FONT, LEGEND_FONT_PX))
                .position(corner)
                .draw()
                .map_err(err)?;
            Ok(())
        }
    )
}

/// The parameter correlation matrix as a heat map (blue −1 … white 0 … vermillion +1);
/// rows carry the names, columns their numbers.
pub fn correlation(
    dir: &Path,
    stem: &str,
    stamp: &str,
    names: &[String],
    corr: &[Vec<f64>],
) -> Result<Figure> {
    let n = names.len();
    let colour = |c: f64| -> RGBColor {
        if !c.is_finite() {
            return RGBColor(200, 200, 200);
        }
        let (base, t) = if c >= 0.0 {
            (VERMILLION, c.min(1.0))
        } else {
            (BLUE, (-c).min(1.0))
        };
        let mix = |a: u8| (255.0 + (f64::from(a) - 255.0) * t).round() as u8;
        RGBColor(mix(base.0), mix(base.1), mix(base.2))
    };
    figure!(
        dir,
        stem,
        (900, 820),
        "Correlation of the fitted parameters from (JᵀJ)⁻¹ at the optimum; grey = not identifiable (zero standard error). Column k is the parameter of row k.".to_string(),
        stamp,
        |root: &DrawingArea<_, Shift>| -> Result<()> {
            let nf = n.max(1) as f64;
            let mut chart = ChartBuilder::on(root)
                .caption("Parameter correlations at the optimum", (FONT, 18))
                .margin(12)
                .margin_left(240)
                .margin_bottom(40)
                .build_cartesian_2d(0.0..nf, 0.0..nf)
                .map_err(err)?;
            for i in 0..n {
                for j in 0..n {
                    let c = corr.get(i).and_then(|r| r.get(j)).copied().unwrap_or(f64::NAN);
                    // row 0 at the top
                    let (x, y) = (j as f64, (n - 1 - i) as f64);
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(x, y), (x + 1.0, y + 1.0)],
                            colour(c).filled(),
                        )))
                        .map_err(err)?;
                    let text = if c.is_finite() { format!("{c:.2}") } else { "n/a".into() };
                    let style = TextStyle::from((FONT, 14).into_font())
                        .color(&INK)
                        .pos(Pos::new(HPos::Center, VPos::Center));
                    chart
                        .draw_series(std::iter::once(Text::new(text, (x + 0.5, y + 0.5), style)))
                        .map_err(err)?;
                }
            }
            // names left of the rows and numbers under the columns, on the root area
            // (outside the plot, where the chart would clip them)
            for (i, name) in names.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(0.0, (n - 1 - i) as f64 + 0.5));
                let left = TextStyle::from((FONT, 13).into_font())
                    .color(&INK)
                    .pos(Pos::new(HPos::Right, VPos::Center));
                root.draw(&Text::new(format!("{} {name}", i + 1), (px - 8, py), left))
                    .map_err(err)?;
                let (qx, qy) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
                let below = TextStyle::from((FONT, 13).into_font())
                    .color(&INK)
                    .pos(Pos::new(HPos::Center, VPos::Top));
                root.draw(&Text::new(format!("{}", i + 1), (qx, qy + 8), below))
                    .map_err(err)?;
            }
            Ok(())
        }
    )
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;

    /// A stamp longer than the figure is wide wraps at spaces: every line fits, no word
    /// is lost or split, the plot gives up one line's height per line, and each line is
    /// its own text in the SVG.
    #[test]
    fn a_long_stamp_wraps_to_the_figure_width() {
        register_font();
        let stamp = "Inputs: data MODELLED/DIGITISED/QUOTED; force–length curves \
                     MODELLED/DIGITISED (MODELLED: from stated formulas or a published \
                     model, not measurements)";
        let (width, height) = (320, 240);
        let mut svg = String::new();
        let body_height = Cell::new(0);
        let lines = {
            let area = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
            let style = (FONT, STAMP_FONT_PX).into_font().color(&INK);
            let max_width = width - 2 * STAMP_PAD_PX - 2;
            let whole = area.estimate_text_size(stamp, &style).unwrap().0;
            assert!(
                whole > 2 * max_width,
                "the test stamp needs three lines: {whole} px"
            );
            let lines = stamp_lines(&area, stamp, &style, max_width).unwrap();
            assert!(lines.len() >= 3, "{lines:?}");
            for line in &lines {
                let w = area.estimate_text_size(line, &style).unwrap().0;
                assert!(w <= max_width, "{line:?} is {w} px, more than {max_width}");
            }
            let words: Vec<&str> = stamp.split_whitespace().collect();
            assert_eq!(lines.join(" "), words.join(" "));
            stamped(&area, stamp, |body| {
                body_height.set(body.dim_in_pixel().1);
                Ok(())
            })
            .unwrap();
            area.present().unwrap();
            let strip = STAMP_PAD_PX + STAMP_LINE_PX * lines.len() as u32;
            assert_eq!(body_height.get(), height - strip);
            lines
        };
        for line in &lines {
            // (the SVG backend writes each text's content on a line of its own)
            assert!(
                svg.lines().any(|l| l.trim() == line),
                "{line:?} is not one text: {svg}"
            );
        }
    }

    /// The saccade figure's innervation panel follows the run's prescribed muscle (its
    /// legend said "LR" whatever was prescribed) and draws the scaled firing rate only
    /// as that muscle's run-2 line, which it is (its own line lay exactly under it).
    #[test]
    fn the_saccade_figure_names_the_prescribed_muscle() {
        register_font();
        let dir = std::env::temp_dir().join(format!("report-saccade-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let header = "t_s,h_desired_deg,h_sim_deg,h_vel_desired_deg_s,h_vel_sim_deg_s,\
                      torsion_desired_deg,torsion_sim_deg,LR,MR,qp_activation_prescribed,fr_scaled";
        let mut csv = format!("{header}\n");
        for k in 0..20 {
            let t = f64::from(k) * 1e-3;
            let a = 0.05 + 0.02 * f64::from(k);
            csv += &format!("{t},{k},{k},0,0,0,0,0.1,{a},{a},{a}\n");
        }
        let path = dir.join("trace.csv");
        std::fs::write(&path, csv).unwrap();
        let table = Frame::read(&path).unwrap();
        for (prescribed, other) in [("MR", "LR"), ("LR", "MR")] {
            let stem = format!("trace_{prescribed}");
            let fig = saccade(&dir, &stem, "", &table, "t", "MODELLED", prescribed).unwrap();
            let svg = std::fs::read_to_string(dir.join(format!("{stem}.svg"))).unwrap();
            let texts: Vec<&str> = svg.lines().map(str::trim).collect();
            for label in [
                format!("{prescribed}, run 2 (= scaled FR)"),
                format!("{prescribed} computed by the QP (run 1)"),
                format!("{other}, run 2"),
            ] {
                assert!(
                    texts.contains(&label.as_str()),
                    "{label:?} not in the legend"
                );
            }
            assert!(!texts.contains(&"scaled firing rate"));
            assert!(!texts.contains(&format!("{other}, run 2 (= scaled FR)").as_str()));
            assert!(
                fig.caption
                    .contains(&format!("run 2 drives {prescribed} with"))
            );
        }
        // a muscle the table has no column for is named, not drawn as another
        let e = saccade(&dir, "bad", "", &table, "t", "MODELLED", "SR").unwrap_err();
        assert!(e.to_string().contains("SR"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The legend goes to the corner whose box covers the fewest data points: lower
    /// right when it is free (and on a tie), otherwise the emptiest corner (in the lower
    /// right panel of a 2 × 2 figure, so that box and points are both in the figure's
    /// pixels).
    #[test]
    fn the_legend_takes_the_emptiest_corner() {
        register_font();
        let mut svg = String::new();
        let root = SVGBackend::with_string(&mut svg, (1200, 800)).into_drawing_area();
        // (a panel away from the figure's origin, with margins and label areas, as the
        // saccade figure's are: the plotting area starts far from pixel (0, 0))
        let area = root.split_evenly((2, 2)).swap_remove(3);
        let chart = ChartBuilder::on(&area)
            .margin(17)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..1.0, 0.0..1.0)
            .unwrap();
        let labels = ["desired", "simulated (run 2)"];
        let grid = |keep: &dyn Fn(f64, f64) -> bool| -> Vec<(f64, f64)> {
            (0..=50)
                .flat_map(|i| (0..=50).map(move |j| (f64::from(i) / 50.0, f64::from(j) / 50.0)))
                .filter(|&(x, y)| keep(x, y))
                .collect()
        };
        let corner =
            |pts: Vec<(f64, f64)>| legend_corner(&chart, &labels, pts.into_iter()).unwrap();
        assert!(matches!(
            corner(Vec::new()),
            SeriesLabelPosition::LowerRight
        ));
        // (a NaN point is skipped, not counted anywhere)
        assert!(matches!(
            corner(vec![(f64::NAN, 0.0)]),
            SeriesLabelPosition::LowerRight
        ));
        // data everywhere but near the upper-left corner
        let pts = grid(&|x, y| !(x < 0.5 && y > 0.7));
        assert!(matches!(corner(pts), SeriesLabelPosition::UpperLeft));
        // data along the bottom only: an upper corner, the right one first
        let pts = grid(&|_, y| y < 0.3);
        assert!(matches!(corner(pts), SeriesLabelPosition::UpperRight));
        // everywhere but the lower left
        let pts = grid(&|x, y| !(x < 0.5 && y < 0.3));
        assert!(matches!(corner(pts), SeriesLabelPosition::LowerLeft));
        // a line across the lower right whose two samples lie outside the box: seen
        // once it is densified
        let line = [(0.5, 0.05), (1.0, 0.05)];
        assert!(matches!(
            corner(line.to_vec()),
            SeriesLabelPosition::LowerRight
        ));
        assert!(matches!(
            corner(densified(&line)),
            SeriesLabelPosition::UpperRight
        ));
    }

    /// A stamp that fits stays one line in a strip of the one-line height, and no
    /// stamp leaves the whole figure to the plot.
    #[test]
    fn a_short_stamp_is_one_line_and_none_takes_no_strip() {
        register_font();
        let mut svg = String::new();
        let area = SVGBackend::with_string(&mut svg, (900, 300)).into_drawing_area();
        let style = (FONT, STAMP_FONT_PX).into_font().color(&INK);
        let lines = stamp_lines(&area, "Inputs: data MODELLED", &style, 880).unwrap();
        assert_eq!(lines, vec!["Inputs: data MODELLED".to_string()]);
        let body_height = Cell::new(0);
        let record = |body: &DrawingArea<SVGBackend<'_>, Shift>| {
            body_height.set(body.dim_in_pixel().1);
            Ok(())
        };
        stamped(&area, "Inputs: data MODELLED", record).unwrap();
        assert_eq!(body_height.get(), 300 - STAMP_PAD_PX - STAMP_LINE_PX);
        stamped(&area, "", record).unwrap();
        assert_eq!(body_height.get(), 300);
    }

    /// A log axis within one decade gets evenly spaced labelled ticks (plotters' own
    /// would be the powers of ten, here none); across decades it gets 1, 2, 5 × 10^k,
    /// and across many decades the decades alone. Labels carry the step's decimals.
    #[test]
    fn log_ticks_label_every_range() {
        let within = log_ticks(33.6, 59.6);
        let labels: Vec<&str> = within.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(labels, ["35", "40", "45", "50", "55"]);
        let narrow = log_ticks(0.4201, 0.4209);
        assert!(narrow.len() >= 3, "{narrow:?}");
        assert!(narrow.iter().all(|(v, _)| (0.4201..=0.4209).contains(v)));
        let labels: Vec<&String> = narrow.iter().map(|(_, l)| l).collect();
        let mut distinct = labels.clone();
        distinct.dedup();
        assert_eq!(distinct, labels, "labels differ");
        let across = log_ticks(0.03, 20.0);
        let labels: Vec<&str> = across.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(
            labels,
            ["0.05", "0.1", "0.2", "0.5", "1", "2", "5", "10", "20"]
        );
        let many = log_ticks(1e-9, 1e3);
        let labels: Vec<&str> = many.iter().map(|(_, l)| l.as_str()).collect();
        assert_eq!(
            labels,
            ["1.0e-9", "1.0e-7", "1.0e-5", "0.001", "0.1", "10", "1000"]
        );
        let decades = log_ticks(0.5e-3, 2e5);
        assert_eq!(decades.len(), 9, "{decades:?}");
    }

    /// A flat series gets a range a thousandth of its value wide, centred on it (not
    /// 1e-9, where every tick printed the same digits); a varying one keeps its own.
    #[test]
    fn flat_series_get_a_readable_range() {
        let (lo, hi) = finite_range([4.0, 4.0], 0.0);
        assert!(
            (lo - 3.998).abs() < 1e-12 && (hi - 4.002).abs() < 1e-12,
            "{lo} {hi}"
        );
        let (lo, hi) = finite_range([1499.99998, 1500.0], 0.0);
        assert!((hi - lo - 1.5).abs() < 1e-9 && ((lo + hi) / 2.0 - 1499.99999).abs() < 1e-9);
        let (lo, hi) = finite_range([0.0, 0.0], 0.0);
        assert!(hi - lo >= 1e-9 && lo < 0.0 && hi > 0.0);
        assert_eq!(finite_range([1.0, 3.0], 0.5), (0.0, 4.0));
        assert_eq!(finite_range([f64::NAN], 0.1), (0.0, 1.0));
    }

    /// An axis of whole numbers asks for no more ticks than it has whole numbers, so
    /// that plotters' steps stay at 1 or more, and labels only whole numbers.
    #[test]
    fn whole_number_axes_tick_on_whole_numbers() {
        assert_eq!(whole_tick_count(0.9, 6.1), 6);
        assert_eq!(whole_tick_count(0.0, 500.0), MAX_WHOLE_TICKS);
        assert_eq!(whole_tick_count(0.99, 1.01), 1);
        assert_eq!(whole_label(&3.0), "3");
        assert_eq!(whole_label(&2.5), "");
        assert_eq!(whole_label(&-0.0), "0");
        assert_eq!(whole_label(&-2.0), "-2");
    }

    /// Boxes overlap when they share pixels, not when they only touch.
    #[test]
    fn pixel_boxes_overlap_only_when_they_share_pixels() {
        let a = PixelBox::at(0, 0, 20, 10);
        assert!(a.overlaps(&PixelBox::at(10, 5, 20, 10)));
        assert!(a.overlaps(&a));
        // 20 px + the gaps on both sides
        let touching = 20 + 2 * LABEL_GAP_PX;
        assert!(!a.overlaps(&PixelBox::at(touching, 0, 20, 10)));
        assert!(a.overlaps(&PixelBox::at(touching - 1, 0, 20, 10)));
        assert!(!a.overlaps(&PixelBox::at(0, 10 + 2 * LABEL_GAP_PX, 20, 10)));
    }

    /// Where the iso-lines crowd (an activation that climbs steeply towards one side),
    /// the level labels of the innervation maps still do not print over each other, nor
    /// over a grid point (they were placed with a corner on the line, often on a dot).
    #[test]
    fn crowded_contour_labels_do_not_overlap() {
        let dir = std::env::temp_dir().join(format!("report-maps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut csv = String::from("h_deg,v_deg,LR,MR,status\n");
        for v in (-20..=20).step_by(5) {
            for h in (-30..=30).step_by(5) {
                let lr = ((f64::from(h) + 30.0) / 60.0).powi(6);
                csv.push_str(&format!("{h},{v},{lr},{},ok\n", 1.0 - lr));
            }
        }
        let table = dir.join("maps.csv");
        std::fs::write(&table, csv).unwrap();
        let frame = Frame::read(&table).unwrap();
        maps(&dir, "crowded", "", &frame).unwrap();
        let svg = std::fs::read_to_string(dir.join("crowded.svg")).unwrap();
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let labels: Vec<(f64, f64, String)> = doc
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| {
                let t = n.text()?.trim().to_string();
                // level labels have two decimals, the axis ticks one
                let is_level = t.len() == 4
                    && t.starts_with("0.")
                    && t[2..].chars().all(|c| c.is_ascii_digit());
                let x: f64 = n.attribute("x")?.parse().ok()?;
                let y: f64 = n.attribute("y")?.parse().ok()?;
                is_level.then_some((x, y, t))
            })
            .collect();
        let dots: Vec<(f64, f64, f64)> = doc
            .descendants()
            .filter(|n| n.has_tag_name("circle"))
            .filter_map(|n| {
                let at = |a: &str| n.attribute(a)?.parse::<f64>().ok();
                Some((at("cx")?, at("cy")?, at("r")?))
            })
            .collect();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(dots.len(), 2 * 13 * 9, "every grid point is drawn");
        assert!(labels.len() >= 8, "both panels label levels: {labels:?}");
        // (a label's x, y is its centre: about 13 px either side, 6 px above and below)
        for a in &labels {
            for d in &dots {
                let clear = (a.0 - d.0).abs() >= 13.0 + d.2 || (a.1 - d.1).abs() >= 6.0 + d.2;
                assert!(clear, "label {a:?} covers the grid point {d:?}");
            }
        }
        // (12 px DejaVu digits are about 7 px wide: a 4-character label about 26 px)
        for (i, a) in labels.iter().enumerate() {
            for b in &labels[i + 1..] {
                let apart = (a.0 - b.0).abs() >= 26.0 || (a.1 - b.1).abs() >= 12.0;
                assert!(apart, "labels {a:?} and {b:?} overlap");
            }
        }
    }

    /// The texts of the parameter-trajectory figure drawn from the fit trace `csv` with
    /// `params`, in a scratch folder named by `tag` (removed after).
    fn param_figure_texts(tag: &str, csv: &str, params: &[ParamInfo]) -> Vec<String> {
        let dir = std::env::temp_dir().join(format!("report-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("trace.csv"), csv).unwrap();
        let trace = Frame::read(&dir.join("trace.csv")).unwrap();
        fit_params(&dir, tag, "", &trace, params).unwrap();
        let svg = std::fs::read_to_string(dir.join(format!("{tag}.svg"))).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        roxmltree::Document::parse(&svg)
            .unwrap()
            .descendants()
            .filter(|n| n.has_tag_name("text"))
            .filter_map(|n| n.text().map(|t| t.trim().to_string()))
            .collect()
    }

    /// A parameter's panel names its unit and draws its bounds where they fall in the
    /// panel: one that ends on its upper bound shows the upper bound, one far from both
    /// shows neither, and one the result does not describe is plain "value".
    #[test]
    fn parameter_panels_show_units_and_the_bounds_in_view() {
        let mut csv = String::from("start,iteration,theta.pinned,theta.free,theta.other\n");
        for (i, (a, b)) in [(1.2, 0.5), (1.4, 0.45), (1.5, 0.42), (1.5, 0.41)]
            .iter()
            .enumerate()
        {
            csv.push_str(&format!("0,{},{a},{b},{}\n", i + 1, i as f64));
        }
        let info = |name: &str, unit: &str, lower: f64, upper: f64| ParamInfo {
            name: name.into(),
            unit: unit.into(),
            lower,
            upper,
        };
        let params = [
            info("pinned", "mm", -2.7, 1.5),
            info("free", "1", 0.0, 10.0),
        ];
        let texts = param_figure_texts("params", &csv, &params);
        let count = |t: &str| texts.iter().filter(|x| x.as_str() == t).count();
        assert_eq!(count("upper bound"), 1, "{texts:?}");
        assert_eq!(count("lower bound"), 0, "{texts:?}");
        assert_eq!(count("value [mm]"), 1);
        assert_eq!(count("value [1]"), 1);
        assert_eq!(count("value"), 1, "the undescribed parameter");
    }

    /// The edges the review found: a log axis without a finite positive range has no
    /// ticks (an infinite end had looped over 2^31 decades), values near f64::MAX keep
    /// a finite range, and scientific labels keep the digits their step needs.
    #[test]
    fn axes_survive_extreme_ranges() {
        assert!(log_ticks(1.2e308, f64::INFINITY).is_empty());
        assert!(log_ticks(0.0, 1.0).is_empty());
        assert!(log_ticks(-1.0, 1.0).is_empty());
        assert!(log_ticks(2.0, 1.0).is_empty());
        let (lo, hi) = finite_range([1.7e308, 1.7e308], 0.08);
        assert!(lo.is_finite() && hi.is_finite() && lo < hi, "{lo} {hi}");
        let (lo, hi) = finite_range([-1.7e308, 1.7e308], 0.08);
        assert!(lo.is_finite() && hi.is_finite() && lo < hi, "{lo} {hi}");
        let labels: Vec<String> = [1.2e6, 1.25e6, 1.3e6]
            .iter()
            .map(|&v| tick_label(v, 4))
            .collect();
        assert_eq!(labels, ["1.20e6", "1.25e6", "1.30e6"]);
        assert_eq!(tick_label(0.0, -12), "0");
        assert_eq!(tick_label(0.0, -2), "0.00");
        assert_eq!(tick_label(-0.00025, -5), "-2.5e-4");
        assert_eq!(tick_label(-0.0025, -4), "-0.0025");
        assert_eq!(axis_label(0.2, (0.0, 1.0)), "0.2");
        assert_eq!(axis_label(0.2, (0.0, 0.98)), "0.2");
        assert_eq!(axis_label(0.15, (0.0, 0.3)), "0.15");
        assert_eq!(axis_label(1.05, (0.97, 1.36)), "1.05");
        assert_eq!(axis_label(20.0, (-25.0, 25.0)), "20");
        // the fit's residual axis: plotters ticks it every 0.5 (it read 2, 2, 2, 1, 0, …)
        assert_eq!(axis_label(2.5, (-2.752, 2.794)), "2.5");
        assert_eq!(axis_label(-0.5, (-2.752, 2.794)), "-0.5");
        assert_eq!(tick_label(-0.04, 0), "0");
        assert_eq!(axis_label(-1.7e308, (-1.7e308, 1.7e308)), "-1.7e308");
    }

    /// On any linear axis, the labels of the ticks plotters draws are all different and
    /// none is a negative zero, whatever the range's span and offset.
    #[test]
    fn linear_axis_labels_are_distinct() {
        let mut checked = 0;
        for e in -4..=6 {
            for m in [1.0, 1.3, 1.9, 2.2, 2.9, 3.7, 4.4, 5.1, 5.6, 6.3, 7.9, 9.4] {
                let span = m * 10f64.powi(e);
                for f in [-0.77, -0.5, -0.31, 0.0, 0.13, 0.5, 0.91, 3.3] {
                    let lo = f * span;
                    let hi = lo + span;
                    let ticks = RangedCoordf64::from(lo..hi).key_points(AXIS_LABELS);
                    let labels: Vec<String> =
                        ticks.iter().map(|&t| axis_label(t, (lo, hi))).collect();
                    let mut distinct = labels.clone();
                    distinct.sort();
                    distinct.dedup();
                    assert_eq!(distinct.len(), labels.len(), "{lo}..{hi}: {labels:?}");
                    for l in &labels {
                        let zero = l
                            .trim_start_matches('-')
                            .chars()
                            .all(|c| c == '0' || c == '.');
                        assert!(!(zero && l.starts_with('-')), "{lo}..{hi}: {labels:?}");
                    }
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 11 * 12 * 8);
    }

    /// The SOP cross turns clockwise for extorsion: the top of its vertical arm moves
    /// towards abduction (+x), as the top of a right eye does (it was drawn the other way
    /// while the caption said counter-clockwise = extorsion).
    #[test]
    fn extorsion_turns_the_sop_cross_clockwise() {
        let [horizontal, vertical] = torsion_cross((2.0, 3.0), 1.0, 10.0);
        let top = vertical[1];
        assert!(top.0 > 2.0 && top.1 > 3.0, "{top:?}");
        assert!((top.0 - 2.0 - 10f64.to_radians().sin()).abs() < 1e-12);
        // the horizontal arm's temporal (+x) end goes down, and intorsion mirrors it all
        assert!(
            horizontal[1].0 > 2.0 && horizontal[1].1 < 3.0,
            "{horizontal:?}"
        );
        let [_, mirrored] = torsion_cross((2.0, 3.0), 1.0, -10.0);
        assert!(
            (mirrored[1].0 - (4.0 - top.0)).abs() < 1e-12 && (mirrored[1].1 - top.1).abs() < 1e-12
        );
        assert_eq!(
            torsion_cross((0.0, 0.0), 1.0, 0.0),
            [[(-1.0, 0.0), (1.0, 0.0)], [(0.0, -1.0), (0.0, 1.0)]]
        );
    }

    /// A parameter the fit leaves at zero gets a range a thousandth of its bounds wide
    /// and tick labels that differ (they had read 0.0 and -0.0 over and over); a
    /// parameter with an empty unit is plain "value".
    #[test]
    fn a_parameter_at_zero_gets_distinct_ticks() {
        let csv = "start,iteration,theta.offset\n0,1,0\n0,2,0\n0,3,0\n";
        let params = [ParamInfo {
            name: "offset".into(),
            unit: String::new(),
            lower: -2.7,
            upper: 4.5,
        }];
        let texts = param_figure_texts("zero", csv, &params);
        assert!(texts.iter().any(|t| t == "value"), "{texts:?}");
        // the y ticks: the numbers with a decimal point (the x ticks are whole)
        let ys: Vec<&String> = texts
            .iter()
            .filter(|t| t.contains('.') && t.parse::<f64>().is_ok())
            .collect();
        assert!(ys.len() >= 3, "{texts:?}");
        let mut distinct = ys.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), ys.len(), "repeated y labels: {ys:?}");
        // and they span about a thousandth of the bounds (7.2e-3), not the 1e-9 floor
        // of a value at zero nor the bounds themselves
        let span = 1e-3 * (4.5 - -2.7);
        let vals: Vec<f64> = ys.iter().map(|t| t.parse().unwrap()).collect();
        let (lo, hi) = vals
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        assert!(
            hi - lo >= 0.5 * span && lo >= -span && hi <= span,
            "y ticks {vals:?} for a span of {span}"
        );
    }

    /// A figure whose file cannot be written is a [`WriteError`] naming the file and the
    /// I/O error in plain words (it was a Debug dump of plotters' error), and leaves no
    /// temporary file and neither of its two files.
    #[test]
    fn a_figure_that_cannot_be_written_names_its_file_and_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("report-fig-write-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // a folder, not empty, where the PNG is to go: the rename into place fails
        std::fs::create_dir_all(dir.join("c.png/in-the-way")).unwrap();
        let names = vec!["a".to_string(), "b".to_string()];
        let corr = vec![vec![1.0, 0.5], vec![0.5, 1.0]];
        let e = correlation(&dir, "c", "", &names, &corr).unwrap_err();
        let w = e.downcast_ref::<WriteError>().expect("a WriteError");
        assert_eq!(w.path, dir.join("c.png"));
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("cannot write {}: ", dir.join("c.png").display()))
                && !msg.contains("Custom {")
                && !msg.contains("BackendError"),
            "{msg}"
        );
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["c.png"], "temporary or half-written files left");
        // drawn where it can be written, both files are there
        let ok = dir.join("ok");
        std::fs::create_dir_all(&ok).unwrap();
        correlation(&ok, "c", "", &names, &corr).unwrap();
        assert!(ok.join("c.png").is_file() && ok.join("c.svg").is_file());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
