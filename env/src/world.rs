//! Worlds as data: the serde schema of a world file, its validation, and the
//! built-in thesis worlds.
//!
//! A world file is TOML (or JSON, chosen by the `.json` extension):
//!
//! ```toml
//! name = "squares"
//! class_index = 0            # optional: the context class of this world
//! class_name = "squares"     # optional, defaults to `name`
//! ground_rgb = [243, 243, 243]
//! background_rgb = [178, 178, 178]
//! start_yaw = 1.5707963      # radians; the heading of every reset
//! reset_heading = "fixed"    # optional: "fixed" (start_yaw) or "uniform" on [-pi, pi)
//!
//! [area]                     # where the robot origin may be
//! x = [-8.0, 8.0]
//! y = [-8.0, 8.0]
//!
//! [robot]                    # optional, TurtleBot3 Waffle Pi by default
//! size = [0.281, 0.306, 0.141]
//!
//! [camera]                   # optional, the thesis camera by default
//! offset = [0.076, 0.0, 0.102]   # (forward, left, up) from the robot origin
//! pitch = 0.0
//! sensor_px = [640, 480]
//! hfov = 1.085595
//! crop_rows = 256
//! output_px = [80, 80]
//!
//! [[objects]]
//! name = "red bar"
//! shape = "box"              # or "cylinder" with `radius` and `length`
//! center = [-4.3, 17.8, 2.3]
//! rpy = [0.0, -1.57, 0.0]    # applied as Rz(yaw) * Ry(pitch) * Rx(roll)
//! size = [1.0, 1.0, 4.7]     # full extents along the local axes
//! rgb = [255, 0, 0]
//! ```
//!
//! Axes: x right, y forward (towards the thesis wall), z up; metres and
//! radians. A cylinder's axis is its local z. Unknown keys are errors.
//!
//! Limits (each a [`WorldError`], never a panic or an allocation failure):
//! at most [`MAX_WORLD_BYTES`] of UTF-8 text, at least one and at most
//! [`MAX_OBJECTS`] objects (a world without objects is refused: every
//! camera frame would be the same, so nothing could be localized),
//! coordinates finite within [`MAX_COORD`], sizes `> 0`, `class_index` at
//! most [`MAX_CLASS_INDEX`].

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::path::Path;

use crate::error::WorldError;
use crate::pose::Area;

mod repeat;
mod validate;

pub use repeat::RepeatSpec;
use validate::validate;

/// Most objects a world may hold (a guard against absurd files).
pub const MAX_OBJECTS: usize = 4096;
/// Largest coordinate magnitude accepted, in metres.
pub const MAX_COORD: f64 = 1.0e5;
/// Largest output image side, in pixels.
pub const MAX_OUTPUT_PX: u32 = 1024;
/// Largest world description accepted, in bytes (4 MiB: about 20 times
/// the text of [`MAX_OBJECTS`] objects). Checked before parsing, so an
/// absurd file (or an endless one such as `/dev/zero`) fails at once
/// instead of exhausting memory.
pub const MAX_WORLD_BYTES: usize = 4 << 20;
/// Largest context class index a world may declare (a class indexes the
/// decoder bank, which holds one slot per class up to the largest).
pub const MAX_CLASS_INDEX: usize = 1023;

/// An RGB colour, 0-255 per channel.
pub type Rgb = [u8; 3];

/// The robot body: a box footprint centred on the robot origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Full extents `(length along heading, width, height)` in metres.
    pub size: [f64; 3],
}

impl Default for RobotSpec {
    /// TurtleBot3 Waffle Pi: 281 x 306 x 141 mm.
    fn default() -> Self {
        Self {
            size: [0.281, 0.306, 0.141],
        }
    }
}

/// A pinhole camera mounted on the robot, followed by the thesis' crop and
/// resize to the observation size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// `(forward, left, up)` offset of the optical centre from the robot origin, metres.
    pub offset: [f64; 3],
    /// Pitch in radians (positive looks up).
    pub pitch: f64,
    /// Sensor size `(width, height)` in pixels.
    pub sensor_px: [u32; 2],
    /// Horizontal field of view in radians.
    pub hfov: f64,
    /// Number of sensor rows kept, from the top.
    pub crop_rows: u32,
    /// Observation size `(width, height)` the crop is resized to.
    pub output_px: [u32; 2],
}

impl Default for CameraSpec {
    /// The thesis camera: 0.076 m ahead, 0.102 m up, 640x480, hfov 1.085595,
    /// top 256 rows resized to 80x80.
    fn default() -> Self {
        Self {
            offset: [0.076, 0.0, 0.102],
            pitch: 0.0,
            sensor_px: [640, 480],
            hfov: 1.085595,
            crop_rows: 256,
            output_px: [80, 80],
        }
    }
}

/// The geometric shape of an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with full extents `size` along its local x, y, z axes.
    Box {
        /// Full extents in metres.
        size: [f64; 3],
    },
    /// A cylinder whose axis is its local z.
    Cylinder {
        /// Radius in metres.
        radius: f64,
        /// Length along the axis in metres.
        length: f64,
    },
}

/// A static, flat-coloured object of the scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawObject", into = "RawObject")]
pub struct ObjectSpec {
    /// Human-readable name (used in error messages).
    pub name: String,
    /// Shape and size.
    pub shape: Shape,
    /// Centre in world coordinates, metres.
    pub center: [f64; 3],
    /// Roll, pitch, yaw in radians, applied as `Rz(yaw) * Ry(pitch) * Rx(roll)`.
    pub rpy: [f64; 3],
    /// Surface colour (lighting is flat: every surface shows this colour).
    pub rgb: Rgb,
}

/// Shape names of the file format.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ShapeKind {
    Box,
    Cylinder,
}

/// The object table as written in a file (flat, so unknown keys are caught).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObject {
    #[serde(default)]
    name: String,
    shape: ShapeKind,
    center: [f64; 3],
    #[serde(default)]
    rpy: [f64; 3],
    rgb: Rgb,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    size: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    length: Option<f64>,
}

impl TryFrom<RawObject> for ObjectSpec {
    type Error = String;
    fn try_from(r: RawObject) -> Result<Self, String> {
        let shape = match (r.shape, r.size, r.radius, r.length) {
            (ShapeKind::Box, Some(size), None, None) => Shape::Box { size },
            (ShapeKind::Box, ..) => {
                return Err("a box takes `size` (and no `radius`/`length`)".into());
            }
            (ShapeKind::Cylinder, None, Some(radius), Some(length)) => {
                Shape::Cylinder { radius, length }
            }
            (ShapeKind::Cylinder, ..) => {
                return Err("a cylinder takes `radius` and `length` (and no `size`)".into());
            }
        };
        Ok(ObjectSpec {
            name: r.name,
            shape,
            center: r.center,
            rpy: r.rpy,
            rgb: r.rgb,
        })
    }
}

impl From<ObjectSpec> for RawObject {
    fn from(o: ObjectSpec) -> Self {
        let (shape, size, radius, length) = match o.shape {
            Shape::Box { size } => (ShapeKind::Box, Some(size), None, None),
            Shape::Cylinder { radius, length } => {
                (ShapeKind::Cylinder, None, Some(radius), Some(length))
            }
        };
        RawObject {
            name: o.name,
            shape,
            center: o.center,
            rpy: o.rpy,
            rgb: o.rgb,
            size,
            radius,
            length,
        }
    }
}

/// A world file: everything the env needs to build a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// World name.
    pub name: String,
    /// Context class of the world, if it has a single one.
    #[serde(default)]
    pub class_index: Option<usize>,
    /// Name of the class (defaults to `name`).
    #[serde(default)]
    pub class_name: Option<String>,
    /// Colour of the (infinite) ground plane.
    pub ground_rgb: Rgb,
    /// Colour seen where no object and no ground is hit.
    pub background_rgb: Rgb,
    /// Heading of the robot at every reset, radians (with
    /// [`HeadingSampling::Uniform`], the heading of the world's start pose
    /// only, e.g. for `aifnav render` without a pose).
    pub start_yaw: f64,
    /// How reset chooses the heading; omitted in a file, fixed.
    #[serde(default, skip_serializing_if = "HeadingSampling::is_fixed")]
    pub reset_heading: HeadingSampling,
    /// The robot's allowed area.
    pub area: Area,
    /// The robot body.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The camera.
    #[serde(default)]
    pub camera: CameraSpec,
    /// The objects of the scene.
    pub objects: Vec<ObjectSpec>,
    /// Groups of objects repeated along a step (a patterned wall); omitted
    /// in a file, none. Their copies join `objects` in [`World::objects`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub repeats: Vec<RepeatSpec>,
}

/// How [`crate::Env::reset`] and the training sampler choose the robot's
/// heading in a world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSampling {
    /// Always the world's `start_yaw` (the thesis worlds: the camera faces
    /// the one painted wall, and a pose is `(x, y)`).
    #[default]
    Fixed,
    /// Uniform on `[-pi, pi)` (worlds walled on every side, where every view
    /// is informative and a pose is `(x, y, heading)`).
    Uniform,
}

impl HeadingSampling {
    /// `true` for [`HeadingSampling::Fixed`].
    pub fn is_fixed(&self) -> bool {
        *self == HeadingSampling::Fixed
    }
}

/// A validated world. Construct it with [`World::builtin`], [`World::from_file`]
/// or [`World::from_str`]; every constructor validates.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    spec: WorldSpec,
    origin: String,
    /// `spec.objects`, then every repeat's copies.
    objects: Vec<ObjectSpec>,
}

/// File format of a world description.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldFormat {
    /// TOML (the default, and the format of the built-in worlds).
    Toml,
    /// JSON.
    Json,
}

/// Names of the built-in worlds: the thesis' three (fixed heading), the
/// rooms walled on every side (heading sampled), and `stripes`, a third wall
/// world of the thesis' kind (class 2) for banks of three contexts, and
/// `aliased_wall`, a wall of one repeated tile where one view fits several
/// poses, and `marked_wall`, a repeated tile with a mark of its own above
/// each copy that only the back of the area sees (each class 0 of a bank of
/// its own).
pub const BUILTIN_WORLDS: [&str; 8] = [
    "squares",
    "circles",
    "two_walls",
    "busy_room",
    "sparse_room",
    "stripes",
    "aliased_wall",
    "marked_wall",
];

const SQUARES: &str = include_str!("../worlds/squares.toml");
const CIRCLES: &str = include_str!("../worlds/circles.toml");
const TWO_WALLS: &str = include_str!("../worlds/two_walls.toml");
const BUSY_ROOM: &str = include_str!("../worlds/busy_room.toml");
const SPARSE_ROOM: &str = include_str!("../worlds/sparse_room.toml");
const STRIPES: &str = include_str!("../worlds/stripes.toml");
const ALIASED_WALL: &str = include_str!("../worlds/aliased_wall.toml");
const MARKED_WALL: &str = include_str!("../worlds/marked_wall.toml");

impl World {
    /// A built-in world: `squares` (class 0), `circles` (class 1),
    /// `two_walls` (the context-switch world of thesis fig. 14), or the
    /// rooms `busy_room` and `sparse_room`, walled on every side, where a
    /// pose is `(x, y, heading)`: classes 0 and 1 of a bank of their own
    /// (a bank's decoders share one pose dimension), or `stripes` (class 2,
    /// a wall of vertical bars: the third context of a thesis-world bank),
    /// or `aliased_wall` (a wall of one tile repeated every 4 m: near it a
    /// view fits several poses; class 0 of a bank of its own), or
    /// `marked_wall` (a tile repeated every 4 m with a mark of its own above
    /// each copy, in view only from the back of the area: elsewhere a view
    /// fits two poses 4 m apart; class 0 of a bank of its own).
    pub fn builtin(name: &str) -> Result<World, WorldError> {
        let text = match name {
            "squares" => SQUARES,
            "circles" => CIRCLES,
            "two_walls" => TWO_WALLS,
            "busy_room" => BUSY_ROOM,
            "sparse_room" => SPARSE_ROOM,
            "stripes" => STRIPES,
            "aliased_wall" => ALIASED_WALL,
            "marked_wall" => MARKED_WALL,
            other => return Err(WorldError::UnknownBuiltin(other.to_string())),
        };
        World::from_str(text, WorldFormat::Toml, &format!("builtin:{name}"))
    }

    /// A built-in world by name, or else a world file at that path.
    pub fn builtin_or_file(name_or_path: &str) -> Result<World, WorldError> {
        if BUILTIN_WORLDS.contains(&name_or_path) {
            World::builtin(name_or_path)
        } else {
            World::from_file(name_or_path)
        }
    }

    /// Reads a world file; `.json` files are JSON, anything else TOML.
    pub fn from_file(path: impl AsRef<Path>) -> Result<World, WorldError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let io = |source| WorldError::Io {
            origin: origin.clone(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // The stated size first (a huge file fails without being read).
        check_size(
            usize::try_from(file.metadata().map_err(io)?.len()).unwrap_or(usize::MAX),
            &origin,
        )?;
        // Read at most one byte past the limit: endless files end here too.
        let mut bytes = Vec::new();
        file.take(MAX_WORLD_BYTES as u64 + 1)
            .read_to_end(&mut bytes)
            .map_err(io)?;
        check_size(bytes.len(), &origin)?;
        let text = String::from_utf8(bytes).map_err(|e| WorldError::NotUtf8 {
            origin: origin.clone(),
            valid_up_to: e.utf8_error().valid_up_to(),
        })?;
        let format = match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => WorldFormat::Json,
            _ => WorldFormat::Toml,
        };
        World::from_str(&text, format, &origin)
    }

    /// Parses and validates a world description; `origin` names it in errors.
    pub fn from_str(text: &str, format: WorldFormat, origin: &str) -> Result<World, WorldError> {
        check_size(text.len(), origin)?;
        let spec: WorldSpec = match format {
            WorldFormat::Toml => parse_toml(text, origin)?,
            WorldFormat::Json => parse_json(text, origin)?,
        };
        World::from_spec(spec, origin)
    }

    /// Validates a spec built in code.
    pub fn from_spec(spec: WorldSpec, origin: &str) -> Result<World, WorldError> {
        validate(&spec, origin)?;
        let objects = spec
            .objects
            .iter()
            .cloned()
            .chain(spec.repeats.iter().flat_map(RepeatSpec::expand))
            .collect();
        Ok(World {
            spec,
            origin: origin.to_string(),
            objects,
        })
    }

    /// The validated spec.
    pub fn spec(&self) -> &WorldSpec {
        &self.spec
    }

    /// Where the world came from (file path or `builtin:<name>`).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Every object of the scene: the spec's objects, then each repeat's
    /// copies in order.
    pub fn objects(&self) -> &[ObjectSpec] {
        &self.objects
    }

    /// World name.
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// Context class index, if the world has one.
    pub fn class_index(&self) -> Option<usize> {
        self.spec.class_index
    }

    /// Class name (defaults to the world name).
    pub fn class_name(&self) -> &str {
        self.spec.class_name.as_deref().unwrap_or(&self.spec.name)
    }

    /// The robot's allowed area.
    pub fn area(&self) -> &Area {
        &self.spec.area
    }

    /// The camera.
    pub fn camera(&self) -> &CameraSpec {
        &self.spec.camera
    }

    /// How reset chooses the heading.
    pub fn reset_heading(&self) -> HeadingSampling {
        self.spec.reset_heading
    }

    /// Number of pose coordinates an observer infers in this world: 2
    /// `(x, y)` when the heading is fixed, 3 `(x, y, heading)` when reset
    /// samples it.
    pub fn pose_dim(&self) -> usize {
        match self.spec.reset_heading {
            HeadingSampling::Fixed => 2,
            HeadingSampling::Uniform => 3,
        }
    }

    /// Serialises the spec as TOML (round-trips through [`World::from_str`]).
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.spec).expect("a validated WorldSpec always serialises")
    }
}

/// Refuses descriptions over [`MAX_WORLD_BYTES`].
fn check_size(len: usize, origin: &str) -> Result<(), WorldError> {
    if len > MAX_WORLD_BYTES {
        return Err(WorldError::Invalid {
            origin: origin.to_string(),
            field: ".".to_string(),
            message: format!("the description exceeds the limit of {MAX_WORLD_BYTES} bytes"),
        });
    }
    Ok(())
}

fn parse_toml<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, WorldError> {
    let de = toml::Deserializer::parse(text).map_err(|e| WorldError::Parse {
        origin: origin.to_string(),
        field: ".".to_string(),
        message: e.to_string().trim().to_string(),
    })?;
    serde_path_to_error::deserialize(de).map_err(|e| WorldError::Parse {
        origin: origin.to_string(),
        field: e.path().to_string(),
        message: e.inner().to_string().trim().to_string(),
    })
}

fn parse_json<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, WorldError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| WorldError::Parse {
        origin: origin.to_string(),
        field: e.path().to_string(),
        message: e.inner().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_worlds_load_and_match_the_thesis() {
        let sq = World::builtin("squares").unwrap();
        assert_eq!(sq.class_index(), Some(0));
        assert_eq!(sq.spec().objects.len(), 8);
        assert_eq!(sq.spec().ground_rgb, [243, 243, 243]);
        let ci = World::builtin("circles").unwrap();
        assert_eq!(ci.class_index(), Some(1));
        assert_eq!(ci.spec().objects.len(), 8);
        let tw = World::builtin("two_walls").unwrap();
        assert_eq!(tw.class_index(), None);
        assert_eq!(tw.spec().objects.len(), 16);
        assert_eq!(*sq.camera(), CameraSpec::default());
        assert_eq!(sq.area().x, [-8.0, 8.0]);
    }

    #[test]
    fn rooms_sample_the_heading_and_the_thesis_worlds_do_not() {
        for name in BUILTIN_WORLDS {
            let w = World::builtin(name).unwrap();
            let room = name.ends_with("_room");
            assert_eq!(
                w.reset_heading() == HeadingSampling::Uniform,
                room,
                "{name}"
            );
            assert_eq!(w.pose_dim(), if room { 3 } else { 2 }, "{name}");
        }
        // The rooms form their own bank (their decoders take a heading).
        assert_eq!(World::builtin("busy_room").unwrap().class_index(), Some(0));
        assert_eq!(
            World::builtin("sparse_room").unwrap().class_index(),
            Some(1)
        );
        // The thesis worlds' TOML has no `reset_heading` line (their dataset
        // cache keys hash it).
        assert!(
            !World::builtin("squares")
                .unwrap()
                .to_toml()
                .contains("reset_heading")
        );
        let busy = World::builtin("busy_room").unwrap();
        let again = World::from_str(&busy.to_toml(), WorldFormat::Toml, "rt").unwrap();
        assert_eq!(busy.spec(), again.spec());
    }

    #[test]
    fn two_walls_is_circles_rotated_by_pi() {
        let ci = World::builtin("circles").unwrap();
        let tw = World::builtin("two_walls").unwrap();
        for (a, b) in ci.spec().objects.iter().zip(&tw.spec().objects[8..]) {
            assert!((a.center[0] + b.center[0]).abs() < 1e-5);
            assert!((a.center[1] + b.center[1]).abs() < 1e-5);
            assert!((b.rpy[2] - a.rpy[2] - std::f64::consts::PI).abs() < 1e-5);
            assert_eq!(a.rgb, b.rgb);
        }
    }

    #[test]
    fn toml_round_trip() {
        let sq = World::builtin("squares").unwrap();
        let again = World::from_str(&sq.to_toml(), WorldFormat::Toml, "rt").unwrap();
        assert_eq!(sq.spec(), again.spec());
    }

    fn err(text: &str) -> String {
        World::from_str(text, WorldFormat::Toml, "t.toml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_field() {
        let base = World::builtin("squares").unwrap().to_toml();
        let e = err(&format!("colour = 3\n{base}"));
        assert!(e.contains("t.toml") && e.contains("colour"), "{e}");
        let e = err(&base.replacen(
            "size = [1.0, 1.0, 21.4855]",
            "size = [1.0, -1.0, 21.4855]",
            1,
        ));
        assert!(e.contains("objects[0].size") && e.contains("> 0"), "{e}");
        let e = err(&base.replacen("x = [-8.0, 8.0]", "x = [8.0, -8.0]", 1));
        assert!(e.contains("area.x"), "{e}");
        let e = err(&base.replacen("hfov = 1.085595", "hfov = nan", 1));
        assert!(e.contains("camera.hfov"), "{e}");
        let e = err("");
        assert!(e.contains("t.toml") && e.contains("missing field"), "{e}");
    }

    #[test]
    fn unknown_object_key_is_an_error() {
        let base = World::builtin("circles").unwrap().to_toml();
        let e = err(&base.replacen("radius = 2.71021", "radius = 2.71021\nwobble = 1", 1));
        assert!(e.contains("wobble"), "{e}");
    }

    #[test]
    fn repeats_expand_into_translated_copies() {
        let w = World::builtin("aliased_wall").unwrap();
        let rep = &w.spec().repeats[0];
        assert_eq!(rep.count, 7);
        let n = w.spec().objects.len();
        assert_eq!(w.objects().len(), n + 7 * rep.objects.len());
        for (k, copy) in w.objects()[n..].chunks(rep.objects.len()).enumerate() {
            for (c, o) in copy.iter().zip(&rep.objects) {
                assert_eq!(c.center[0], o.center[0] + 4.0 * k as f64);
                assert_eq!(c.center[1..], o.center[1..]);
                assert_eq!((c.shape, c.rgb, c.rpy), (o.shape, o.rgb, o.rpy));
            }
        }
        // The spec round-trips with its repeats (not their copies).
        let again = World::from_str(&w.to_toml(), WorldFormat::Toml, "rt").unwrap();
        assert_eq!(again.spec(), w.spec());
        assert_eq!(again.objects(), w.objects());
    }

    /// The aliasing the world is for: near the wall, poses 4 m apart see
    /// the same frame; far from it, the pattern's end tells them apart.
    #[test]
    fn the_aliased_wall_aliases_near_the_wall_only() {
        let mut share = copy_difference("aliased_wall");
        for (x, y) in [(-2.0, 7.0), (-6.0, 7.5), (-3.0, 0.5)] {
            // The same frame, up to the coverage rounding of a translated edge.
            assert!(share(x, y) < 1.0 / 200.0, "({x}, {y})");
        }
        assert!(share(-2.0, -7.5) > 1.0 / 20.0);
    }

    /// The share of the bytes of `world`'s frame at `(x, y)` (the start
    /// heading) that differ at `(x + 4, y)`, a copy of the 4 m repeat.
    fn copy_difference(world: &str) -> impl FnMut(f64, f64) -> f64 {
        let world = World::builtin(world).unwrap();
        let yaw = world.spec().start_yaw;
        let mut env = crate::EnvBuilder::new(world).build().unwrap();
        move |x, y| {
            let mut view = |x: f64| {
                let mut f = crate::Frame::new(80, 80);
                env.render_at(&crate::Pose::new(x, y, yaw), &mut f);
                f.as_bytes().to_vec()
            };
            let (a, b) = (view(x), view(x + 4.0));
            a.iter().zip(&b).filter(|(p, q)| p != q).count() as f64 / a.len() as f64
        }
    }

    /// The aliasing of the marked wall: poses 4 m apart see the same frame
    /// in front of `y = -0.9`; behind `y = -1.1` the marks above the tiles
    /// tell them apart, and moving back is what reveals them.
    #[test]
    fn the_marked_wall_aliases_but_at_the_back_of_the_area() {
        let mut share = copy_difference("marked_wall");
        for (x, y) in [(-3.0, 1.7), (-2.2, 0.0), (-0.5, -0.8)] {
            assert!(share(x, y) < 1.0 / 200.0, "({x}, {y})");
        }
        for (x, y) in [(-3.0, -1.1), (-2.2, -1.7)] {
            assert!(share(x, y) > 1.0 / 100.0, "({x}, {y})");
        }
    }

    #[test]
    fn overlapping_repeated_features_are_an_error() {
        let base = World::builtin("aliased_wall").unwrap().to_toml();
        // The tile is 3.1 m wide: a 3 m step overlaps the copies.
        let e = err(&base.replacen("step = [4.0, 0.0, 0.0]", "step = [3.0, 0.0, 0.0]", 1));
        assert!(
            e.contains("repeats[0].step") && e.contains("overlap"),
            "{e}"
        );
        // A zero step stacks every copy on the first.
        let e = err(&base.replacen("step = [4.0, 0.0, 0.0]", "step = [0.0, 0.0, 0.0]", 1));
        assert!(e.contains("overlap"), "{e}");
        // Touching is not overlapping: a step of exactly the extent is fine,
        // and so is a step along another axis.
        assert!(
            World::from_str(
                &base.replacen("step = [4.0, 0.0, 0.0]", "step = [0.0, 0.0, 21.0]", 1),
                WorldFormat::Toml,
                "t"
            )
            .is_ok()
        );
        let e = err(&base.replacen("count = 7", "count = 1", 1));
        assert!(e.contains("repeats[0].count"), "{e}");
        let e = err(&base.replacen("step = [4.0, 0.0, 0.0]", "step = [nan, 0.0, 0.0]", 1));
        assert!(e.contains("repeats[0].step"), "{e}");
        let e = err(&base.replacen("step = [4.0, 0.0, 0.0]", "step = [40000.0, 0.0, 0.0]", 1));
        assert!(e.contains("last copy"), "{e}");
    }

    #[test]
    fn json_worlds_parse() {
        let sq = World::builtin("squares").unwrap();
        let json = serde_json::to_string(sq.spec()).unwrap();
        let w = World::from_str(&json, WorldFormat::Json, "w.json").unwrap();
        assert_eq!(w.spec(), sq.spec());
        let e = World::from_str("{\"name\": 3}", WorldFormat::Json, "w.json").unwrap_err();
        assert!(e.to_string().contains("w.json"), "{e}");
    }
}
