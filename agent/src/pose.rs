//! The pose the inference estimates, with its dimension `D` in the type:
//! `D = 2` is the thesis' position `(x, y)`, `D = 3` adds the heading `h`.
//!
//! A pose is a `[f64; D]`: position first, then (for `D = 3`) the heading.
//! [`PoseSpace`] defines, once, everything that depends on what the
//! coordinates are:
//!
//! - the *normalised* space the inference works in: `x, y` as
//!   `(p - min) / (max - min)` over the env's [`Area`] (the thesis'
//!   `(p + 8) / 16`, [`Area::normalize`]), the heading in radians wrapped
//!   into `[-pi, pi)` ([`wrap_angle`]);
//! - the wrapped difference of two poses ([`PoseSpace::difference`]): a
//!   heading difference is the shorter way round;
//! - the decoder's input `u = encode(mu)`: `(x, y)` as it is for `D = 2`,
//!   `(x, y, cos h, sin h)` for `D = 3` (continuous across `+-pi`), and its
//!   Jacobian `E = du / dmu` ([`EncodingJacobian`]): the chain rule
//!   `dg/dmu = dg/du E` that a model applies to give the pose Jacobian of
//!   the free-energy gradient (thesis eq. 3) and of the Gauss-Newton
//!   curvature (the decoder pushes the columns of `E` through itself,
//!   `aifnav_nn::pose_input`).
//!
//! [`linalg`] holds the small fixed-size linear algebra on poses,
//! [`serde_arrays`] the JSON form of `[f64; D]` and `D x D` values.

use std::f64::consts::{PI, TAU};

use aifnav_env::{Area, Pose};

pub mod linalg;
pub mod serde_arrays;
#[cfg(test)]
pub(crate) mod test_model;

/// The number of position coordinates `(x, y)`, first in every pose.
pub const POSITION: usize = 2;

/// The index of the heading coordinate of a 3-DoF pose.
pub const HEADING: usize = 2;

/// The widest decoder input of a supported pose (`D = 3`: `x, y, cos h, sin h`).
pub const MAX_INPUT_WIDTH: usize = 4;

/// An angle in radians wrapped into `[-pi, pi)`; angles already in it are
/// returned unchanged (bit for bit), non-finite ones become NaN.
pub fn wrap_angle(a: f64) -> f64 {
    if (-PI..PI).contains(&a) {
        return a;
    }
    let r = (a + PI).rem_euclid(TAU) - PI;
    // rem_euclid may round up to TAU itself.
    if r >= PI { r - TAU } else { r }
}

/// The space of `D`-coordinate poses over one area: normalisation, wrapping,
/// differences and the decoder input encoding (see the module docs).
/// `D` is 2 (position) or 3 (position + heading); other values fail to
/// compile where they are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSpace<const D: usize = 2> {
    area: Area,
}

impl<const D: usize> PoseSpace<D> {
    /// Rejects unsupported dimensions at compile time.
    pub(crate) const SUPPORTED: () = assert!(
        D == 2 || D == 3,
        "a pose has 2 (x, y) or 3 (x, y, heading) coordinates"
    );

    /// The pose space over `area` (metres).
    pub fn new(area: Area) -> Self {
        let () = Self::SUPPORTED;
        Self { area }
    }

    /// The area the position is normalised over.
    pub fn area(&self) -> &Area {
        &self.area
    }

    /// `true` when coordinate `i` is the heading (only for `D = 3`).
    pub const fn is_heading(i: usize) -> bool {
        let () = Self::SUPPORTED;
        D == 3 && i == HEADING
    }

    /// The width of the decoder input of one pose: 2 for `D = 2`, 4 for `D = 3`.
    pub const fn input_width() -> usize {
        let () = Self::SUPPORTED;
        if D == 2 { 2 } else { MAX_INPUT_WIDTH }
    }

    /// The coordinates of an env pose: `[x, y]` metres, `[x, y, yaw]` with
    /// the yaw in radians as it is (see [`Self::normalize`] for wrapping).
    pub fn coordinates(pose: &Pose) -> [f64; D] {
        let () = Self::SUPPORTED;
        std::array::from_fn(|i| [pose.x, pose.y, pose.yaw][i])
    }

    /// Metres (and radians) -> normalised: [`Area::normalize`] for the
    /// position (the same float operations), the heading wrapped.
    pub fn normalize(&self, pose_m: [f64; D]) -> [f64; D] {
        let [u, v] = self.area.normalize(pose_m[0], pose_m[1]);
        self.with_position(pose_m, u, v)
    }

    /// Normalised -> metres (and radians): [`Area::denormalize`] for the
    /// position, the heading wrapped.
    pub fn denormalize(&self, mu: [f64; D]) -> [f64; D] {
        let (x, y) = self.area.denormalize(mu[0], mu[1]);
        self.with_position(mu, x, y)
    }

    /// `pose` with the position `(x, y)` and its heading wrapped.
    fn with_position(&self, pose: [f64; D], x: f64, y: f64) -> [f64; D] {
        let mut out = Self::wrap(pose);
        out[0] = x;
        out[1] = y;
        out
    }

    /// The pose with its heading wrapped into `[-pi, pi)`; the position is
    /// unchanged (a 2-D pose is returned as it is).
    pub fn wrap(mut mu: [f64; D]) -> [f64; D] {
        let () = Self::SUPPORTED;
        if D == 3 {
            mu[HEADING] = wrap_angle(mu[HEADING]);
        }
        mu
    }

    /// The normalised centre of the area, heading 0: where beliefs and the
    /// action sit before a run starts.
    pub fn centre() -> [f64; D] {
        let () = Self::SUPPORTED;
        std::array::from_fn(|i| if Self::is_heading(i) { 0.0 } else { 0.5 })
    }

    /// `mu` moved by `delta` (a commanded move, normalised), the heading
    /// wrapped: the motion prediction of a belief.
    pub fn translate(mu: [f64; D], delta: [f64; D]) -> [f64; D] {
        Self::wrap(std::array::from_fn(|i| mu[i] + delta[i]))
    }

    /// `mu` with each position coordinate clamped into `[lo, hi]` (`[0, 1]`
    /// = the area: where the env stops the robot), the heading as it is.
    pub fn clamp_position(mut mu: [f64; D], [lo, hi]: [f64; 2]) -> [f64; D] {
        let () = Self::SUPPORTED;
        for v in &mut mu[..POSITION] {
            *v = v.clamp(lo, hi);
        }
        mu
    }

    /// The distance in metres between the positions of two metric poses
    /// (the heading is not part of it).
    pub fn position_distance(a: &[f64; D], b: &[f64; D]) -> f64 {
        let () = Self::SUPPORTED;
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    /// `a - b` per coordinate, the heading difference wrapped into
    /// `[-pi, pi)` (the shorter way round).
    pub fn difference(a: [f64; D], b: [f64; D]) -> [f64; D] {
        let () = Self::SUPPORTED;
        let mut d: [f64; D] = std::array::from_fn(|i| a[i] - b[i]);
        if D == 3 {
            d[HEADING] = wrap_angle(d[HEADING]);
        }
        d
    }

    /// The decoder input of the (normalised) pose `mu`, [`Self::input_width`]
    /// values: `(x, y)` as it is for `D = 2`, `(x, y, cos h, sin h)` for
    /// `D = 3`.
    pub fn encode(mu: &[f64; D]) -> Vec<f64> {
        let () = Self::SUPPORTED;
        if D == 2 {
            mu.to_vec()
        } else {
            let h = mu[HEADING];
            vec![mu[0], mu[1], h.cos(), h.sin()]
        }
    }

    /// The Jacobian `du / dmu` of [`Self::encode`] at `mu`.
    pub fn encode_jacobian(mu: &[f64; D]) -> EncodingJacobian<D> {
        let () = Self::SUPPORTED;
        let mut rows = vec![[0.0; D]; Self::input_width()];
        rows[0][0] = 1.0;
        rows[1][1] = 1.0;
        if D == 3 {
            let h = mu[HEADING];
            rows[2][HEADING] = -h.sin();
            rows[3][HEADING] = h.cos();
        }
        EncodingJacobian { rows }
    }
}

/// The Jacobian `E = du / dmu` of the decoder input encoding at one pose:
/// [`PoseSpace::input_width`] rows of `D` (row `i` = `d u_i / d mu`).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodingJacobian<const D: usize> {
    rows: Vec<[f64; D]>,
}

impl<const D: usize> EncodingJacobian<D> {
    /// The rows `d u_i / d mu`.
    pub fn rows(&self) -> &[[f64; D]] {
        &self.rows
    }

    /// `true` when the encoding is the identity (`D = 2`: the decoder takes
    /// the pose as it is).
    pub fn is_identity(&self) -> bool {
        D == 2
    }

    /// The chain rule for one input-space row `r` (a row `dg_n / du` of the
    /// decoder's input Jacobian, or a product `(dg/du)^T e`): `r E`, the same
    /// quantity with respect to the pose. The identity encoding returns
    /// `r` untouched (no multiply).
    ///
    /// # Panics
    /// When `r` is not [`PoseSpace::input_width`] long.
    pub fn pull_back(&self, r: &[f64]) -> [f64; D] {
        assert_eq!(r.len(), self.rows.len(), "input row width");
        if self.is_identity() {
            return std::array::from_fn(|d| r[d]);
        }
        std::array::from_fn(|d| {
            (1..r.len()).fold(r[0] * self.rows[0][d], |s, i| s + r[i] * self.rows[i][d])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AREA: Area = Area {
        x: [-8.0, 8.0],
        y: [-3.0, 5.0],
    };

    #[test]
    fn angles_wrap_into_minus_pi_to_pi() {
        for (a, want) in [
            (0.0, 0.0),
            (PI, -PI),
            (-PI, -PI),
            (3.0 * PI + 0.5, -PI + 0.5),
            (TAU, 0.0),
            (-TAU - 0.5, -0.5),
            (PI + 0.25, -PI + 0.25),
            (-PI - 0.25, PI - 0.25),
            (1e3, 1e3 - 159.0 * TAU),
        ] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!((w - want).abs() < 1e-12, "{a} -> {w}, want {want}");
        }
        // In range: untouched, bit for bit.
        for a in [-PI, -1.0, 0.1, PI - 1e-15, 3.0] {
            assert_eq!(wrap_angle(a).to_bits(), a.to_bits());
        }
        assert!(wrap_angle(f64::NAN).is_nan() && wrap_angle(f64::INFINITY).is_nan());
        // Just below -pi / just above pi land at the other end.
        let below = wrap_angle(-PI - 1e-12);
        assert!(below < PI && below > PI - 1e-11);
    }

    #[test]
    fn a_three_dof_pose_wraps_its_heading_and_differs_the_short_way() {
        type S3 = PoseSpace<3>;
        assert_eq!(S3::input_width(), 4);
        assert_eq!(PoseSpace::<2>::input_width(), 2);
        assert!(S3::is_heading(2) && !S3::is_heading(1) && !PoseSpace::<2>::is_heading(2));
        assert_eq!(S3::wrap([0.2, 0.3, 1.5 * PI]), [0.2, 0.3, -0.5 * PI]);
        // 179 degrees minus -179 degrees is -2 degrees, not 358.
        let deg = PI / 180.0;
        let d = S3::difference([0.5, 0.25, 179.0 * deg], [0.25, 0.5, -179.0 * deg]);
        assert_eq!([d[0], d[1]], [0.25, -0.25]);
        assert!((d[2] + 2.0 * deg).abs() < 1e-12, "{d:?}");
        // Normalisation: the position as Area::normalize, the heading wrapped.
        let s = S3::new(AREA);
        let mu = s.normalize([4.0, 1.0, 2.0 * PI + 0.5]);
        assert_eq!([mu[0], mu[1]], AREA.normalize(4.0, 1.0));
        assert!((mu[2] - 0.5).abs() < 1e-12);
        let back = s.denormalize(mu);
        assert!((back[0] - 4.0).abs() < 1e-12 && (back[1] - 1.0).abs() < 1e-12);
        assert_eq!(back[2], mu[2]);
        assert_eq!(s.area(), &AREA);
        let p = Pose::new(1.0, 2.0, 3.0);
        assert_eq!(S3::coordinates(&p), [1.0, 2.0, 3.0]);
        assert_eq!(PoseSpace::<2>::coordinates(&p), [1.0, 2.0]);
    }

    #[test]
    fn two_dof_operations_are_the_area_normalisation_bit_for_bit() {
        let s = PoseSpace::<2>::new(AREA);
        for (x, y) in [(0.3, -2.9), (7.99, 4.5), (-8.0, 5.0), (1e-9, 0.1)] {
            assert_eq!(s.normalize([x, y]), AREA.normalize(x, y));
            let [u, v] = s.normalize([x, y]);
            let (dx, dy) = AREA.denormalize(u, v);
            assert_eq!(s.denormalize([u, v]), [dx, dy]);
        }
        assert_eq!(PoseSpace::<2>::wrap([9.0, -7.0]), [9.0, -7.0]);
        assert_eq!(
            PoseSpace::<2>::difference([0.7, 0.1], [0.2, 0.4]),
            [0.7 - 0.2, 0.1 - 0.4]
        );
        assert_eq!(PoseSpace::<2>::encode(&[0.3, 0.6]), vec![0.3, 0.6]);
        let e = PoseSpace::<2>::encode_jacobian(&[0.3, 0.6]);
        assert!(e.is_identity());
        assert_eq!(e.rows(), &[[1.0, 0.0], [0.0, 1.0]]);
        let r = [0.1 + 0.2, -3.7e-9];
        assert_eq!(e.pull_back(&r), r);
    }

    #[test]
    fn the_encoding_is_the_decoders_own_in_f32() {
        // The agent encodes in f64 and casts; the decoder side
        // (`aifnav_nn::pose_input`, used by the datasets) gives the same f32
        // inputs, bit for bit, and the same widths.
        for mu in [
            [0.3, 0.7, 0.0],
            [0.1, 0.9, 1.2],
            [0.5, 0.5, -PI],
            [0.2, 0.4, 3.0],
        ] {
            let ours: Vec<f32> = PoseSpace::<3>::encode(&mu)
                .iter()
                .map(|&v| v as f32)
                .collect();
            assert_eq!(ours, aifnav_nn::pose_input::encode(&mu));
            let pos = [mu[0], mu[1]];
            let ours: Vec<f32> = PoseSpace::<2>::encode(&pos)
                .iter()
                .map(|&v| v as f32)
                .collect();
            assert_eq!(ours, aifnav_nn::pose_input::encode(&pos));
        }
        for d in [2, 3] {
            let w = aifnav_nn::pose_input::input_width(d);
            assert_eq!(
                w,
                if d == 2 {
                    PoseSpace::<2>::input_width()
                } else {
                    PoseSpace::<3>::input_width()
                }
            );
        }
    }

    #[test]
    fn encode_jacobian_matches_finite_differences() {
        type S3 = PoseSpace<3>;
        let h = 1e-6;
        for mu in [
            [0.3, 0.7, 0.0],
            [0.1, 0.9, 1.2],
            [0.5, 0.5, -PI],
            [0.2, 0.4, 3.0],
        ] {
            let u = S3::encode(&mu);
            assert_eq!(u.len(), S3::input_width());
            assert_eq!(&u[..2], &mu[..2]);
            assert!((u[2] * u[2] + u[3] * u[3] - 1.0).abs() < 1e-15);
            let e = S3::encode_jacobian(&mu);
            assert!(!e.is_identity());
            for d in 0..3 {
                let (mut p, mut m) = (mu, mu);
                p[d] += h;
                m[d] -= h;
                let (up, um) = (S3::encode(&p), S3::encode(&m));
                for i in 0..4 {
                    let fd = (up[i] - um[i]) / (2.0 * h);
                    assert!(
                        (fd - e.rows()[i][d]).abs() < 1e-9,
                        "d u{i} / d mu{d} at {mu:?}: {fd} vs {}",
                        e.rows()[i][d]
                    );
                }
            }
            // The chain rule: f(u) = w . u has d f / d mu = pull_back(w).
            let w = [0.3, -1.1, 0.7, 2.0];
            let f = |m: [f64; 3]| {
                S3::encode(&m)
                    .iter()
                    .zip(&w)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            };
            let g = e.pull_back(&w);
            for d in 0..3 {
                let (mut p, mut m) = (mu, mu);
                p[d] += h;
                m[d] -= h;
                let fd = (f(p) - f(m)) / (2.0 * h);
                assert!((fd - g[d]).abs() < 1e-9, "{fd} vs {}", g[d]);
            }
        }
    }
}
