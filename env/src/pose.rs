//! Robot poses and the allowed area.

use serde::{Deserialize, Serialize};

/// A planar robot pose: position in metres, heading (yaw) in radians.
///
/// Yaw 0 faces world +x, `pi/2` faces +y (the thesis' fixed heading).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose {
    /// x in metres (image right when facing +y).
    pub x: f64,
    /// y in metres (forward when facing +y).
    pub y: f64,
    /// Heading in radians.
    pub yaw: f64,
}

impl Pose {
    /// A pose from its three components.
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// `true` when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// Euclidean distance between the positions (yaw ignored).
    pub fn distance(&self, other: &Pose) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Yaw wrapped to `(-pi, pi]`.
    pub fn wrapped(mut self) -> Self {
        use std::f64::consts::{PI, TAU};
        self.yaw = self.yaw.rem_euclid(TAU);
        if self.yaw > PI {
            self.yaw -= TAU;
        }
        self
    }
}

/// The rectangle the robot origin may occupy, in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    /// `[x_min, x_max]`.
    pub x: [f64; 2],
    /// `[y_min, y_max]`.
    pub y: [f64; 2],
}

impl Area {
    /// `true` when `(x, y)` lies in the closed rectangle.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x[0] && x <= self.x[1] && y >= self.y[0] && y <= self.y[1]
    }

    /// Clamps a position into the rectangle.
    pub fn clamp(&self, x: f64, y: f64) -> (f64, f64) {
        (x.clamp(self.x[0], self.x[1]), y.clamp(self.y[0], self.y[1]))
    }

    /// Metric position -> normalised `[0, 1]^2` (the thesis' `(p + 8) / 16`).
    pub fn normalize(&self, x: f64, y: f64) -> [f64; 2] {
        [
            (x - self.x[0]) / (self.x[1] - self.x[0]),
            (y - self.y[0]) / (self.y[1] - self.y[0]),
        ]
    }

    /// Normalised `[0, 1]^2` -> metric position (inverse of [`Area::normalize`]).
    pub fn denormalize(&self, u: f64, v: f64) -> (f64, f64) {
        (
            self.x[0] + u * (self.x[1] - self.x[0]),
            self.y[0] + v * (self.y[1] - self.y[0]),
        )
    }

    /// Size `(width, height)` in metres.
    pub fn extent(&self) -> (f64, f64) {
        (self.x[1] - self.x[0], self.y[1] - self.y[0])
    }

    /// As `[x_min, x_max, y_min, y_max]`.
    pub fn as_array(&self) -> [f64; 4] {
        [self.x[0], self.x[1], self.y[0], self.y[1]]
    }
}
