//! Repeated features of a world file: a group of objects copied `count`
//! times at a fixed step, the way a patterned wall is built. A repeating
//! pattern is what makes a world *aliased* (one view fits several poses), so
//! the copies must be exact translates of one another, and they must not
//! overlap: overlapping copies would draw as one merged shape whose
//! repetition is no longer the pattern written in the file.
//!
//! ```toml
//! [[repeats]]
//! name = "tile"
//! count = 7
//! step = [4.0, 0.0, 0.0]     # metres from one copy to the next
//! [[repeats.objects]]        # copy 0, where it is written
//! shape = "box"
//! center = [-12.0, 18.46, 5.0]
//! size = [1.2, 0.03, 10.0]
//! rgb = [230, 159, 0]
//! ```

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::{ObjectSpec, Shape};

/// A group of objects repeated along a step (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepeatSpec {
    /// Human-readable name (copies are named `<object> #<copy>`).
    #[serde(default)]
    pub name: String,
    /// Number of copies, copy 0 included (>= 2).
    pub count: usize,
    /// Offset from one copy to the next, metres.
    pub step: [f64; 3],
    /// The group as copy 0 places it.
    pub objects: Vec<ObjectSpec>,
}

/// An axis-aligned bounding box, `[min, max]` per axis.
type Bounds = [[f64; 2]; 3];

/// The axis-aligned bounding box of `o`: the box (or the cylinder's
/// bounding box) rotated by its `rpy`, `|R| h` around the centre.
fn bounds(o: &ObjectSpec) -> Bounds {
    let half = match o.shape {
        Shape::Box { size } => Vector3::new(size[0], size[1], size[2]) / 2.0,
        Shape::Cylinder { radius, length } => Vector3::new(radius, radius, length / 2.0),
    };
    let r = Rotation3::from_euler_angles(o.rpy[0], o.rpy[1], o.rpy[2]);
    let extent = r.matrix().abs() * half;
    std::array::from_fn(|i| [o.center[i] - extent[i], o.center[i] + extent[i]])
}

impl RepeatSpec {
    /// The bounding box of the whole group (copy 0).
    fn group_bounds(&self) -> Option<Bounds> {
        self.objects
            .iter()
            .map(bounds)
            .reduce(|a, b| std::array::from_fn(|i| [a[i][0].min(b[i][0]), a[i][1].max(b[i][1])]))
    }

    /// `None` when consecutive copies' bounding boxes are disjoint (they may
    /// touch); else the group's extent and the step along each axis, for the
    /// error. Translates of one box that are disjoint for one step stay
    /// disjoint for every multiple of it, so copies 0 and 1 decide.
    pub(super) fn overlap(&self) -> Option<([f64; 3], [f64; 3])> {
        let b = self.group_bounds()?;
        let extent: [f64; 3] = std::array::from_fn(|i| b[i][1] - b[i][0]);
        let separated = (0..3).any(|i| self.step[i].abs() >= extent[i]);
        (!separated).then_some((extent, self.step))
    }

    /// Every copy's objects, copy by copy.
    pub(super) fn expand(&self) -> impl Iterator<Item = ObjectSpec> + '_ {
        (0..self.count).flat_map(move |k| {
            self.objects.iter().map(move |o| {
                let mut c = o.clone();
                for (v, s) in c.center.iter_mut().zip(self.step) {
                    *v += k as f64 * s;
                }
                c.name = format!("{} #{k}", o.name);
                c
            })
        })
    }
}
