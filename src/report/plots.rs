//! The figures of the thesis' Results section (figs. 5-14) and of the
//! experiments beyond it, drawn with plotters into PNG files.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

mod active_episode;

pub use active_episode::{EpisodeStep, active_episode};

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (800, 560);

/// plotters' pure-Rust text backend needs a font: ship DejaVu Sans.
fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped in the repository.
        let _ = plotters::style::register_font(
            FONT,
            FontStyle::Normal,
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("plotting failed: {e:?}")
}

/// The legend box of every figure with labelled series, at `position`
/// (plotters' default is `MiddleRight`).
fn draw_legend<'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(plot_err)
}

/// Writes a figure's file, naming it in the error.
fn present(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    path: &Path,
) -> Result<()> {
    root.present()
        .map_err(plot_err)
        .with_context(|| path.display().to_string())
}

/// Mean and (population) standard deviation of each column of `runs`
/// (runs x steps; all runs the same length).
pub fn mean_sd_per_step(runs: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let steps = runs.first().map_or(0, Vec::len);
    (0..steps)
        .map(|t| {
            let n = runs.len() as f64;
            let mean = runs.iter().map(|r| r[t]).sum::<f64>() / n;
            let var = runs.iter().map(|r| (r[t] - mean).powi(2)).sum::<f64>() / n;
            (mean, var.sqrt())
        })
        .collect()
}

/// Least-squares line `y = a + b x`.
pub fn trend_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    (my - b * mx, b)
}

/// One band of [`error_per_step`]: `(label, runs, first_step)`.
pub type StepSeries<'a> = (&'a str, &'a [Vec<f64>], usize);

/// Label, per-step mean and SD, first step.
type SeriesStats<'a> = (&'a str, Vec<(f64, f64)>, usize);

/// Figs. 6 and 10: error per step, mean +- 1 SD over runs, one band per
/// series (e.g. `lim = 4` and `lim = 8`). A series is `(label, runs,
/// first_step)`: entry `i` of a run is the error after `first_step + i`
/// steps (`first_step = 0` when entry 0 is the start).
pub fn error_per_step(
    path: &Path,
    title: &str,
    y_label: &str,
    series: &[StepSeries],
) -> Result<()> {
    register_font();
    let stats: Vec<SeriesStats> = series
        .iter()
        .map(|(name, runs, first)| (*name, mean_sd_per_step(runs), *first))
        .collect();
    let steps = stats
        .iter()
        .map(|(_, s, first)| s.len() + first)
        .max()
        .unwrap_or(1)
        .max(2);
    let y_max = stats
        .iter()
        .flat_map(|(_, s, _)| s.iter().map(|(m, sd)| m + sd))
        .fold(0.0f64, f64::max)
        .max(1e-3)
        * 1.05;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..(steps - 1) as f64, 0f64..y_max)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(y_label)
        .label_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;
    for (i, (name, s, first)) in stats.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let x = |t: usize| (t + first) as f64;
        let upper: Vec<(f64, f64)> = s
            .iter()
            .enumerate()
            .map(|(t, (m, sd))| (x(t), m + sd))
            .collect();
        let lower: Vec<(f64, f64)> = s
            .iter()
            .enumerate()
            .rev()
            .map(|(t, (m, sd))| (x(t), (m - sd).max(0.0)))
            .collect();
        let band: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))
            .map_err(plot_err)?;
        chart
            .draw_series(LineSeries::new(
                s.iter().enumerate().map(|(t, (m, _))| (x(t), *m)),
                color.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(format!("{name} (mean +- 1 SD)"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    draw_legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
    present(&root, path)
}

/// Figs. 7 and 11: error at the start against error at the end of each
/// run, with a least-squares trend line.
pub fn start_vs_end(path: &Path, title: &str, start: &[f64], end: &[f64]) -> Result<()> {
    register_font();
    let max = start
        .iter()
        .chain(end)
        .fold(0.0f64, |a, &b| a.max(b))
        .max(1e-3)
        * 1.05;
    let (a, b) = trend_line(start, end);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..max, 0f64..max)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("error at start (m)")
        .y_desc("error at end (m)")
        .label_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(
            start
                .iter()
                .zip(end)
                .map(|(&x, &y)| Circle::new((x, y), 4, BLUE.mix(0.7).filled())),
        )
        .map_err(plot_err)?
        .label("run")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, BLUE.filled()));
    chart
        .draw_series(LineSeries::new(
            [(0.0, a), (max, a + b * max)],
            RED.stroke_width(2),
        ))
        .map_err(plot_err)?
        .label(format!("trend: end = {a:.2} + {b:.2} start"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    present(&root, path)
}

/// Figs. 8-9 and 12-13: one coordinate at the start against the same
/// coordinate at the end of each run, coloured by the final error.
pub fn coordinate_start_end(
    path: &Path,
    title: &str,
    axis: &str,
    range: (f64, f64),
    start: &[f64],
    end: &[f64],
    error: &[f64],
) -> Result<()> {
    register_font();
    let lo = start.iter().chain(end).fold(range.0, |a, &b| a.min(b));
    let hi = start.iter().chain(end).fold(range.1, |a, &b| a.max(b));
    let e_max = error.iter().fold(1e-9f64, |a, &b| a.max(b));
    let root = BitMapBackend::new(path, (SIZE.0 + 130, SIZE.1)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let (main, bar) = root.split_horizontally(SIZE.0);
    let mut chart = ChartBuilder::on(&main)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(lo..hi, lo..hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(format!("{axis} at end (m)"))
        .y_desc(format!("{axis} at start (m)"))
        .label_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;
    let cmap = |e: f64| ViridisRGB::get_color_normalized(e, 0.0, e_max);
    chart
        .draw_series(
            end.iter()
                .zip(start)
                .zip(error)
                .map(|((&x, &y), &e)| Circle::new((x, y), 5, cmap(e).filled())),
        )
        .map_err(plot_err)?;
    // Colour bar of the final error.
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(50)
        .margin_bottom(52)
        .margin_right(20)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..1f64, 0f64..e_max)
        .map_err(plot_err)?;
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc("error (m)")
        .label_style((FONT, 12))
        .draw()
        .map_err(plot_err)?;
    let n = 64;
    cb.draw_series((0..n).map(|i| {
        let e0 = e_max * i as f64 / n as f64;
        let e1 = e_max * (i + 1) as f64 / n as f64;
        Rectangle::new([(0.0, e0), (1.0, e1)], cmap(e0).filled())
    }))
    .map_err(plot_err)?;
    present(&root, path)
}

/// Fig. 14: the share of each class in the context memory per step, with
/// the step where the active decoder switched ([`class_shares`] with the
/// memory's axis label).
pub fn memory_ratio(
    path: &Path,
    title: &str,
    class_names: &[&str],
    ratios: &[Vec<f64>],
    switch_step: Option<usize>,
) -> Result<()> {
    class_shares(
        path,
        title,
        "share of the memory",
        class_names,
        ratios,
        switch_step,
    )
}

/// A share per class and step (the memory's, or a posterior's), with the
/// step where the active decoder switched.
pub fn class_shares(
    path: &Path,
    title: &str,
    y_desc: &str,
    class_names: &[&str],
    ratios: &[Vec<f64>],
    switch_step: Option<usize>,
) -> Result<()> {
    register_font();
    let steps = ratios.len().max(2);
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(1f64..steps as f64, 0f64..1.05f64)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;
    for (c, name) in class_names.iter().enumerate() {
        let color = Palette99::pick(c).to_rgba();
        chart
            .draw_series(LineSeries::new(
                ratios
                    .iter()
                    .enumerate()
                    .map(|(t, r)| ((t + 1) as f64, r.get(c).copied().unwrap_or(0.0))),
                color.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(name.to_string())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    if let Some(s) = switch_step {
        chart
            .draw_series(LineSeries::new(
                [(s as f64, 0.0), (s as f64, 1.05)],
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(plot_err)?
            .label(format!("decoder switched at step {s}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(1)));
    }
    draw_legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
    present(&root, path)
}

/// A reliability diagram: per curve, each non-empty confidence bin's mean
/// confidence against its accuracy (`(confidence, accuracy)` points), with
/// the diagonal of perfect calibration.
pub fn reliability_diagram(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<(f64, f64)>)],
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..1.0f64, 0f64..1.02f64)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("confidence (mean top probability in the bin)")
        .y_desc("accuracy in the bin")
        .label_style((FONT, 14))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, 0.0), (1.0, 1.0)],
            BLACK.mix(0.4).stroke_width(1),
        ))
        .map_err(plot_err)?
        .label("perfect calibration")
        .legend(|(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.4).stroke_width(1))
        });
    for (c, (name, points)) in curves.iter().enumerate() {
        let color = Palette99::pick(c).to_rgba();
        chart
            .draw_series(LineSeries::new(
                points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 4, color.filled())))
            .map_err(plot_err)?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    present(&root, path)
}

/// Fig. 5: a grid of equally sized RGB images (HWC bytes), scaled up by
/// `scale` with nearest-neighbour sampling, with a 4-pixel white gutter.
pub fn image_grid(path: &Path, rows: &[Vec<(usize, usize, Vec<u8>)>], scale: u32) -> Result<()> {
    let (w, h) = rows
        .first()
        .and_then(|r| r.first())
        .map(|(w, h, _)| (*w as u32, *h as u32))
        .context("image grid needs at least one image")?;
    let cols = rows.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let gutter = 4;
    let (cw, ch) = (w * scale + gutter, h * scale + gutter);
    let mut sheet = image::RgbImage::from_pixel(
        cols * cw + gutter,
        rows.len() as u32 * ch + gutter,
        image::Rgb([255, 255, 255]),
    );
    for (r, row) in rows.iter().enumerate() {
        for (c, (iw, ih, data)) in row.iter().enumerate() {
            let img = image::RgbImage::from_raw(*iw as u32, *ih as u32, data.clone())
                .context("image bytes do not match its size")?;
            let big = image::imageops::resize(
                &img,
                w * scale,
                h * scale,
                image::imageops::FilterType::Nearest,
            );
            image::imageops::replace(
                &mut sheet,
                &big,
                (gutter + c as u32 * cw) as i64,
                (gutter + r as u32 * ch) as i64,
            );
        }
    }
    sheet.save(path).with_context(|| path.display().to_string())
}

/// One run of [`belief_ellipses`]: the true position, the final belief and
/// its 95% ellipse `(centre, semi-major, semi-minor, angle of the major axis
/// from +x in radians)`, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeliefEllipse {
    /// True position.
    pub truth: [f64; 2],
    /// Final belief.
    pub belief: [f64; 2],
    /// The 95% ellipse, when the covariance was positive definite.
    pub ellipse: Option<([f64; 2], f64, f64, f64)>,
}

/// Points on the boundary of an ellipse `(centre, a, b, angle)`.
pub fn ellipse_points(e: ([f64; 2], f64, f64, f64), n: usize) -> Vec<(f64, f64)> {
    let (c, a, b, t) = e;
    (0..=n)
        .map(|i| {
            let s = std::f64::consts::TAU * i as f64 / n as f64;
            let (x, y) = (a * s.cos(), b * s.sin());
            (
                c[0] + x * t.cos() - y * t.sin(),
                c[1] + x * t.sin() + y * t.cos(),
            )
        })
        .collect()
}

/// Global mode: one panel per run (up to 6, in a 2 x 3 grid), zoomed on the
/// true position (black cross), with the final belief (blue dot) and its
/// 95% ellipse (red); the panel's half-width is shown in its caption.
pub fn belief_ellipses(path: &Path, title: &str, runs: &[BeliefEllipse]) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (960, 680)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let root = root.titled(title, (FONT, 22)).map_err(plot_err)?;
    let panels = root.split_evenly((2, 3));
    for (panel, r) in panels.iter().zip(runs) {
        let e = r.ellipse;
        let dx = (r.belief[0] - r.truth[0])
            .abs()
            .max((r.belief[1] - r.truth[1]).abs());
        let half = e
            .map_or(0.0, |(c, a, _, _)| {
                a + (c[0] - r.truth[0]).abs().max((c[1] - r.truth[1]).abs())
            })
            .max(dx)
            .clamp(0.01, 20.0)
            * 1.3;
        let (cx, cy) = (r.truth[0], r.truth[1]);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!("truth ({cx:.2}, {cy:.2}), +-{half:.3} m"),
                (FONT, 14),
            )
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(48)
            .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .label_style((FONT, 11))
            .x_labels(4)
            .y_labels(4)
            .draw()
            .map_err(plot_err)?;
        if let Some(e) = e {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    ellipse_points(e, 96),
                    RED.stroke_width(2),
                )))
                .map_err(plot_err)?;
        }
        chart
            .draw_series(std::iter::once(Cross::new(
                (cx, cy),
                7,
                BLACK.stroke_width(2),
            )))
            .map_err(plot_err)?;
        if r.belief.iter().all(|v| v.is_finite()) {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (r.belief[0], r.belief[1]),
                    4,
                    BLUE.filled(),
                )))
                .map_err(plot_err)?;
        }
    }
    present(&root, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics() {
        let runs = vec![vec![1.0, 2.0], vec![3.0, 2.0]];
        assert_eq!(mean_sd_per_step(&runs), vec![(2.0, 1.0), (2.0, 0.0)]);
        let (a, b) = trend_line(&[0.0, 1.0, 2.0], &[1.0, 3.0, 5.0]);
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12);
    }

    #[test]
    fn every_figure_renders_to_png() {
        let dir = std::env::temp_dir().join(format!("aifnav-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let runs: Vec<Vec<f64>> = (0..5)
            .map(|r| {
                (0..20)
                    .map(|t| (5.0 - t as f64 * 0.2 + r as f64 * 0.1).max(0.0))
                    .collect()
            })
            .collect();
        let start: Vec<f64> = runs.iter().map(|r| r[0]).collect();
        let end: Vec<f64> = runs.iter().map(|r| r[19]).collect();
        error_per_step(
            &dir.join("a.png"),
            "error",
            "m",
            &[("lim 4", &runs, 0), ("lim 8", &runs, 1)],
        )
        .unwrap();
        start_vs_end(&dir.join("b.png"), "scatter", &start, &end).unwrap();
        coordinate_start_end(
            &dir.join("c.png"),
            "x",
            "x",
            (-8.0, 8.0),
            &start,
            &end,
            &end,
        )
        .unwrap();
        let ratios: Vec<Vec<f64>> = (0..30)
            .map(|t| {
                if t < 18 {
                    vec![1.0, 0.0]
                } else {
                    vec![0.4, 0.6]
                }
            })
            .collect();
        memory_ratio(
            &dir.join("d.png"),
            "memory",
            &["env 0", "env 1"],
            &ratios,
            Some(18),
        )
        .unwrap();
        image_grid(
            &dir.join("e.png"),
            &[vec![(2, 2, vec![255; 12]), (2, 2, vec![0; 12])]],
            4,
        )
        .unwrap();
        belief_ellipses(
            &dir.join("f.png"),
            "ellipses",
            &[
                BeliefEllipse {
                    truth: [1.0, 2.0],
                    belief: [1.01, 2.0],
                    ellipse: Some(([1.01, 2.0], 0.03, 0.01, 0.5)),
                },
                BeliefEllipse {
                    truth: [-3.0, 0.0],
                    belief: [4.0, 1.0],
                    ellipse: None,
                },
            ],
        )
        .unwrap();
        let step = |w: f64, chosen: Option<usize>| EpisodeStep {
            frame: (4, 3, (0..36).map(|v| (v * 7) as u8).collect()),
            truth: [0.5, 3.0],
            hypotheses: vec![([0.5, 3.0], w), ([4.5, 3.0], 1.0 - w)],
            g: vec![0.0, -0.4, -0.1, f64::NAN],
            chosen,
            truth_weight: w,
        };
        active_episode(
            &dir.join("g.png"),
            "one run",
            ([-5.0, 5.0], [-10.0, 5.0]),
            &[step(0.5, Some(1)), step(0.99, None)],
        )
        .unwrap();
        // Two columns of 220 pixels; the frame pasted at its place.
        let g = image::open(dir.join("g.png")).unwrap().to_rgb8();
        assert_eq!(g.width(), 440);
        assert_ne!(
            g.get_pixel(5 + 100, 34 + 22 + 2),
            &image::Rgb([255, 255, 255])
        );
        assert!(active_episode(&dir.join("h.png"), "none", ([0.0, 1.0], [0.0, 1.0]), &[]).is_err());
        reliability_diagram(
            &dir.join("i.png"),
            "reliability",
            &[
                ("T = 1".into(), vec![(0.55, 0.5), (0.95, 0.9)]),
                ("fitted T".into(), vec![]),
            ],
        )
        .unwrap();
        let pts = ellipse_points(([1.0, 0.0], 2.0, 1.0, std::f64::consts::FRAC_PI_2), 4);
        assert!((pts[0].0 - 1.0).abs() < 1e-12 && (pts[0].1 - 2.0).abs() < 1e-12);
        for f in ["a", "b", "c", "d", "e", "f", "g", "i"] {
            let img = image::open(dir.join(format!("{f}.png"))).unwrap();
            assert!(img.width() > 10 && img.height() > 10);
        }
        if std::env::var_os("AIFNAV_KEEP_PLOTS").is_none() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
