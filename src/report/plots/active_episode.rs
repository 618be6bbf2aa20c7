//! The figure of one expected-free-energy run (`reproduce --only active`):
//! per step the frame, the hypotheses' weights on the map and every
//! candidate's G.

use super::*;

/// One step of [`active_episode`].
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStep {
    /// The frame seen: width, height, HWC RGB bytes.
    pub frame: (usize, usize, Vec<u8>),
    /// The true position, metres.
    pub truth: [f64; 2],
    /// Every hypothesis: its position, metres, and its weight.
    pub hypotheses: Vec<([f64; 2], f64)>,
    /// Every candidate move's `G`, nats, in the policy's order.
    pub g: Vec<f64>,
    /// The chosen candidate, when the policy decided.
    pub chosen: Option<usize>,
    /// The weight of the truth's mode.
    pub truth_weight: f64,
}

/// The expected-free-energy policy's run, one column per step: the frame
/// seen (captioned with the truth's mode's weight), the hypotheses on the
/// map of `area` (`[x_min, x_max], [y_min, y_max]`; disc area proportional
/// to weight, the truth a black cross) and every candidate's `G` as bars,
/// the chosen one red.
pub fn active_episode(
    path: &Path,
    title: &str,
    area: ([f64; 2], [f64; 2]),
    steps: &[EpisodeStep],
) -> Result<()> {
    register_font();
    let first = steps
        .first()
        .context("the figure needs at least one step")?;
    let (fw, fh) = (first.frame.0.max(1) as u32, first.frame.1.max(1) as u32);
    let n = steps.len() as u32;
    let col = 220;
    let frame_w = col - 10;
    let frame_h = frame_w * fh / fw;
    let (title_h, caption_h, map_h, g_h) = (34, 22, 240, 190);
    let frames_h = caption_h + frame_h + 6;
    let size = (n * col, title_h + frames_h + map_h + g_h);
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (head, rest) = root.split_vertically(title_h);
        head.draw_text(title, &(FONT, 20).into_text_style(&head), (8, 6))
            .map_err(plot_err)?;
        let (captions, rest) = rest.split_vertically(frames_h);
        let (maps, bars) = rest.split_vertically(map_h);
        let maps = maps.split_evenly((1, n as usize));
        let bars = bars.split_evenly((1, n as usize));
        let (ax, ay) = area;
        for (i, s) in steps.iter().enumerate() {
            captions
                .draw_text(
                    &format!("step {}: truth's mode {:.2}", i + 1, s.truth_weight),
                    &(FONT, 14).into_text_style(&captions),
                    (i as i32 * col as i32 + 6, 3),
                )
                .map_err(plot_err)?;
            let mut map = ChartBuilder::on(&maps[i])
                .margin(6)
                .x_label_area_size(22)
                .y_label_area_size(30)
                .build_cartesian_2d(ax[0]..ax[1], ay[0]..ay[1])
                .map_err(plot_err)?;
            map.configure_mesh()
                .label_style((FONT, 10))
                .x_labels(3)
                .y_labels(5)
                .draw()
                .map_err(plot_err)?;
            map.draw_series(s.hypotheses.iter().map(|&(p, w)| {
                let r = 1.0 + 16.0 * w.clamp(0.0, 1.0).sqrt();
                Circle::new((p[0], p[1]), r as i32, BLUE.mix(0.45).filled())
            }))
            .map_err(plot_err)?;
            map.draw_series(std::iter::once(Cross::new(
                (s.truth[0], s.truth[1]),
                6,
                BLACK.stroke_width(2),
            )))
            .map_err(plot_err)?;
            let finite: Vec<f64> = s.g.iter().copied().filter(|g| g.is_finite()).collect();
            let lo = finite.iter().copied().fold(0.0, f64::min);
            let hi = finite.iter().copied().fold(0.0, f64::max);
            let pad = ((hi - lo) * 0.1).max(1e-3);
            let k = s.g.len().max(1) as f64;
            let mut g = ChartBuilder::on(&bars[i])
                .caption("G per candidate, nats", (FONT, 12))
                .margin(6)
                .x_label_area_size(18)
                .y_label_area_size(38)
                .build_cartesian_2d(-0.5..k - 0.5, lo - pad..hi + pad)
                .map_err(plot_err)?;
            g.configure_mesh()
                .label_style((FONT, 10))
                .x_labels(4)
                .y_labels(4)
                .disable_x_mesh()
                .draw()
                .map_err(plot_err)?;
            g.draw_series(
                s.g.iter()
                    .enumerate()
                    .filter(|(_, v)| v.is_finite())
                    .map(|(j, &v)| {
                        let colour = if s.chosen == Some(j) {
                            RED
                        } else {
                            RGBColor(150, 150, 150)
                        };
                        let x = j as f64;
                        Rectangle::new([(x - 0.4, 0.0), (x + 0.4, v)], colour.filled())
                    }),
            )
            .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    let mut sheet = image::RgbImage::from_raw(size.0, size.1, buf)
        .context("the figure's buffer does not match its size")?;
    for (i, s) in steps.iter().enumerate() {
        let (w, h, data) = &s.frame;
        let img = image::RgbImage::from_raw(*w as u32, *h as u32, data.clone())
            .context("frame bytes do not match its size")?;
        let big =
            image::imageops::resize(&img, frame_w, frame_h, image::imageops::FilterType::Nearest);
        image::imageops::replace(
            &mut sheet,
            &big,
            (i as u32 * col + 5) as i64,
            (title_h + caption_h) as i64,
        );
    }
    sheet.save(path).with_context(|| path.display().to_string())
}
