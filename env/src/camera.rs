//! The robot camera: where it stands and how it projects.
//!
//! [`Camera`] is the thesis camera model: a pinhole at `offset` (forward,
//! left, up) from the robot origin, looking along the heading with the
//! spec's pitch; sensor `sensor_px` with horizontal FOV `hfov`, square
//! sensor pixels and the principal point at the sensor centre; the top
//! `crop_rows` rows are kept and squashed to `output_px`. Everything is
//! expressed directly in *output-pixel* coordinates: the projection is
//! linear-homogeneous, so a straight 3-D edge stays straight under the
//! anisotropic squash. Output coordinates are continuous: pixel `(c, r)`
//! covers `[c, c+1] x [r, r+1]`, its centre is `(c + 0.5, r + 0.5)` (the
//! centre-aligned convention of bilinear resizing).
//!
//! The renderer draws through it; the camera knows nothing of drawing.

use crate::pose::Pose;
use crate::world::CameraSpec;

/// A camera placed at a robot pose: world-to-camera transform and the
/// intrinsics in output-pixel units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    eye: [f64; 3],
    right: [f64; 3],
    down: [f64; 3],
    forward: [f64; 3],
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    horizon: f64,
    size: [usize; 2],
}

impl Camera {
    /// The sensor's focal length in sensor pixels: `(w/2) / tan(hfov/2)`.
    pub fn sensor_focal_px(spec: &CameraSpec) -> f64 {
        spec.sensor_px[0] as f64 / 2.0 / (spec.hfov / 2.0).tan()
    }

    /// The camera of a robot standing at `pose` (yaw 0 faces +x, pi/2 +y;
    /// the robot origin is on the ground).
    pub fn new(spec: &CameraSpec, pose: &Pose) -> Camera {
        let (sy, cy) = pose.yaw.sin_cos();
        let heading = [cy, sy, 0.0];
        // Image right: the heading turned clockwise seen from above
        // (facing +y, right is +x).
        let right = [sy, -cy, 0.0];
        let (sp, cp) = spec.pitch.sin_cos();
        let forward = [cp * heading[0], cp * heading[1], sp];
        let up = [-sp * heading[0], -sp * heading[1], cp];
        let down = [-up[0], -up[1], -up[2]];
        let [fwd, left, upo] = spec.offset;
        let eye = [
            pose.x + fwd * heading[0] - left * right[0],
            pose.y + fwd * heading[1] - left * right[1],
            upo,
        ];
        let f = Self::sensor_focal_px(spec);
        let sx = spec.output_px[0] as f64 / spec.sensor_px[0] as f64;
        let syc = spec.output_px[1] as f64 / spec.crop_rows as f64;
        let cyc = spec.sensor_px[1] as f64 / 2.0;
        Camera {
            eye,
            right,
            down,
            forward,
            fx: f * sx,
            fy: f * syc,
            cx: spec.sensor_px[0] as f64 / 2.0 * sx,
            cy: cyc * syc,
            // Rays below the horizon have y/z > tan(pitch) (y pointing down).
            horizon: (cyc + f * spec.pitch.tan()) * syc,
            size: [spec.output_px[0] as usize, spec.output_px[1] as usize],
        }
    }

    /// Optical centre in world coordinates.
    pub fn eye(&self) -> [f64; 3] {
        self.eye
    }

    /// Unit vectors of the camera axes in world coordinates: image right,
    /// image down, viewing direction.
    pub fn axes(&self) -> [[f64; 3]; 3] {
        [self.right, self.down, self.forward]
    }

    /// `(fx, fy, cx, cy)` in output pixels.
    pub fn intrinsics(&self) -> [f64; 4] {
        [self.fx, self.fy, self.cx, self.cy]
    }

    /// Output `(width, height)`.
    pub fn size(&self) -> [usize; 2] {
        self.size
    }

    /// Output row coordinate of the horizon (75 for the thesis camera).
    pub fn horizon_row(&self) -> f64 {
        self.horizon
    }

    /// A world point in camera coordinates `(right, down, depth)`.
    pub fn to_camera(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [p[0] - self.eye[0], p[1] - self.eye[1], p[2] - self.eye[2]];
        let dot = |a: [f64; 3]| a[0] * d[0] + a[1] * d[1] + a[2] * d[2];
        [dot(self.right), dot(self.down), dot(self.forward)]
    }

    /// Continuous output-pixel coordinates `(x, y)` of a world point, or
    /// `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let c = self.to_camera(p);
        (c[2] > 0.0).then(|| {
            [
                self.fx * c[0] / c[2] + self.cx,
                self.fy * c[1] / c[2] + self.cy,
            ]
        })
    }

    /// World direction (not normalised; unit depth) of the ray through the
    /// continuous output-pixel position `(x, y)`.
    pub fn ray(&self, x: f64, y: f64) -> [f64; 3] {
        let xn = (x - self.cx) / self.fx;
        let yn = (y - self.cy) / self.fy;
        std::array::from_fn(|i| xn * self.right[i] + yn * self.down[i] + self.forward[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_intrinsics_and_axes() {
        let spec = CameraSpec::default();
        let f = Camera::sensor_focal_px(&spec);
        assert!((f - 320.0 / (1.085595f64 / 2.0).tan()).abs() < 1e-9);
        let cam = Camera::new(&spec, &Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
        let [fx, fy, cx, cy] = cam.intrinsics();
        assert!((fx - f / 8.0).abs() < 1e-9 && (fy - f / 3.2).abs() < 1e-9);
        assert_eq!((cx, cy), (40.0, 75.0));
        assert!((cam.horizon_row() - 75.0).abs() < 1e-12);
        let e = cam.eye();
        assert!((e[0] - 1.0).abs() < 1e-12 && (e[1] - 2.076).abs() < 1e-12 && e[2] == 0.102);
        // Facing +y, world +x is image right; up is image up.
        let p = cam.project([2.0, 12.076, 0.102]).unwrap();
        assert!((p[0] - (40.0 + fx * 0.1)).abs() < 1e-9 && (p[1] - 75.0).abs() < 1e-9);
        let p = cam.project([1.0, 12.076, 1.102]).unwrap();
        assert!((p[0] - 40.0).abs() < 1e-9 && (p[1] - (75.0 - fy * 0.1)).abs() < 1e-9);
        assert!(cam.project([1.0, 0.0, 0.1]).is_none());
        // The ray through a projected point goes back through the point.
        let q = [3.0, 15.0, 2.5];
        let p = cam.project(q).unwrap();
        let d = cam.ray(p[0], p[1]);
        let t = (q[1] - e[1]) / d[1];
        for i in 0..3 {
            assert!((e[i] + t * d[i] - q[i]).abs() < 1e-9);
        }
        // Yaw 0 faces +x: image right is -y.
        let cam = Camera::new(&spec, &Pose::new(0.0, 0.0, 0.0));
        let p = cam.project([10.0, -1.0, 0.102]).unwrap();
        assert!(p[0] > 40.0);
    }
}
