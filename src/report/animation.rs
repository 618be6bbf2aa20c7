//! Animated GIFs of a run: camera frame | prediction | error image per step.

use std::path::Path;

use aifnav_env::Frame;
use anyhow::{Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Rgba, RgbaImage, imageops};

/// Collects the panels of each step and writes them as one GIF.
#[derive(Debug)]
pub struct RunAnimation {
    scale: u32,
    frames: Vec<RgbaImage>,
}

impl RunAnimation {
    /// An empty animation whose panels are scaled up by `scale`.
    pub fn new(scale: u32) -> Self {
        Self {
            scale: scale.max(1),
            frames: Vec::new(),
        }
    }

    /// Adds one step: the observed frame, the decoder's prediction and
    /// their absolute difference (brightened x2), side by side.
    pub fn push(&mut self, observed: &Frame, predicted: &Frame) {
        let (w, h) = (observed.width() as u32, observed.height() as u32);
        let s = self.scale;
        let gutter = 2;
        let mut canvas =
            RgbaImage::from_pixel(3 * w * s + 2 * gutter, h * s, Rgba([255, 255, 255, 255]));
        let diff: Vec<u8> = observed
            .as_bytes()
            .iter()
            .zip(predicted.as_bytes())
            .map(|(a, b)| (a.abs_diff(*b) as u16 * 2).min(255) as u8)
            .collect();
        for (i, bytes) in [observed.as_bytes(), predicted.as_bytes(), &diff]
            .into_iter()
            .enumerate()
        {
            let rgba: Vec<u8> = bytes
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1], p[2], 255])
                .collect();
            let img = RgbaImage::from_raw(w, h, rgba).expect("panel size matches its frame");
            let big = imageops::resize(&img, w * s, h * s, imageops::FilterType::Nearest);
            imageops::replace(&mut canvas, &big, (i as u32 * (w * s + gutter)) as i64, 0);
        }
        self.frames.push(canvas);
    }

    /// Number of steps collected.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// `true` before the first step.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Writes the GIF (10 frames per second, looping).
    pub fn save(self, path: &Path) -> Result<()> {
        let file =
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
        enc.set_repeat(Repeat::Infinite)?;
        for f in self.frames {
            enc.encode_frame(image::Frame::from_parts(
                f,
                0,
                0,
                Delay::from_numer_denom_ms(100, 1),
            ))
            .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_readable_gif() {
        let a = Frame::from_vec(4, 3, vec![200; 36]).unwrap();
        let b = Frame::from_vec(4, 3, vec![100; 36]).unwrap();
        let mut anim = RunAnimation::new(2);
        anim.push(&a, &b);
        anim.push(&b, &b);
        assert_eq!(anim.len(), 2);
        let path = std::env::temp_dir().join(format!("aifnav-anim-{}.gif", std::process::id()));
        anim.save(&path).unwrap();
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), (3 * 8 + 4, 6));
        std::fs::remove_file(&path).unwrap();
    }
}
