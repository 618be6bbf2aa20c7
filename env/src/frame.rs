//! Camera frames: 8-bit RGB images in HWC order, and the float CHW view the
//! agent's networks take.

/// An RGB image, row-major, channels interleaved (HWC), 0-255.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl Frame {
    /// A black frame of the given size.
    pub fn new(width: usize, height: usize) -> Frame {
        Frame {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }

    /// Wraps HWC bytes; `None` when the length is not `width * height * 3`.
    pub fn from_vec(width: usize, height: usize, data: Vec<u8>) -> Option<Frame> {
        (data.len() == width * height * 3).then_some(Frame {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// `(height, width, 3)`, the observation shape.
    pub fn shape(&self) -> [usize; 3] {
        [self.height, self.width, 3]
    }

    /// HWC bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data
    }

    /// Mutable HWC bytes (renderers write here).
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// Consumes the frame into its HWC bytes.
    pub fn into_vec(self) -> Vec<u8> {
        self.data
    }

    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Writes the frame as float CHW in `[0, 1]` (the thesis' normalisation)
    /// into `out`, which must hold `3 * height * width` values.
    pub fn write_chw_f32(&self, out: &mut [f32]) {
        let plane = self.width * self.height;
        assert_eq!(out.len(), 3 * plane, "CHW buffer has the wrong length");
        let (r, rest) = out.split_at_mut(plane);
        let (g, b) = rest.split_at_mut(plane);
        for (i, px) in self.data.chunks_exact(3).enumerate() {
            r[i] = px[0] as f32 / 255.0;
            g[i] = px[1] as f32 / 255.0;
            b[i] = px[2] as f32 / 255.0;
        }
    }

    /// The frame as float CHW in `[0, 1]`.
    pub fn to_chw_f32(&self) -> Vec<f32> {
        let mut out = vec![0.0; 3 * self.width * self.height];
        self.write_chw_f32(&mut out);
        out
    }

    /// The inverse of [`Frame::to_chw_f32`]: float CHW (clamped to `[0, 1]`,
    /// rounded) back to bytes. `None` on a length mismatch.
    pub fn from_chw_f32(width: usize, height: usize, chw: &[f32]) -> Option<Frame> {
        let plane = width * height;
        if chw.len() != 3 * plane {
            return None;
        }
        let mut data = vec![0u8; 3 * plane];
        for i in 0..plane {
            for c in 0..3 {
                let v = chw[c * plane + i];
                let v = if v.is_finite() {
                    v.clamp(0.0, 1.0)
                } else {
                    0.0
                };
                data[i * 3 + c] = (v * 255.0).round() as u8;
            }
        }
        Some(Frame {
            width,
            height,
            data,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chw_round_trip() {
        let data: Vec<u8> = (0..4 * 3 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let f = Frame::from_vec(4, 3, data).unwrap();
        let chw = f.to_chw_f32();
        assert_eq!(chw[0], f.pixel(0, 0)[0] as f32 / 255.0);
        assert_eq!(chw[12], f.pixel(0, 0)[1] as f32 / 255.0);
        assert_eq!(Frame::from_chw_f32(4, 3, &chw).unwrap(), f);
        assert!(Frame::from_vec(4, 3, vec![0; 5]).is_none());
    }
}
