//! Error types of the env crate: every bad input is a value, never a panic.

use crate::pose::Pose;

/// A world file (or built-in world) that cannot be read, parsed or validated.
///
/// `origin` names the file (or `builtin:<name>`); `field` is the path of the
/// offending field, e.g. `objects[3].radius`.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The file could not be read.
    #[error("{origin}: cannot read world file: {source}")]
    Io {
        /// File that failed.
        origin: String,
        /// Underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid UTF-8 text.
    #[error("{origin}: world file is not valid UTF-8 (byte {valid_up_to})")]
    NotUtf8 {
        /// File that failed.
        origin: String,
        /// Length of the valid prefix.
        valid_up_to: usize,
    },
    /// The file is not valid TOML/JSON, or does not match the schema
    /// (unknown key, missing field, wrong type).
    #[error("{origin}: field `{field}`: {message}")]
    Parse {
        /// File that failed.
        origin: String,
        /// Path of the field where parsing failed (`.` for the document).
        field: String,
        /// The parser's message.
        message: String,
    },
    /// A value parsed but is out of range or inconsistent.
    #[error("{origin}: field `{field}`: {message}")]
    Invalid {
        /// File that failed.
        origin: String,
        /// Path of the offending field.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// No built-in world of this name.
    #[error("unknown built-in world `{0}` (built-in worlds: squares, circles, two_walls)")]
    UnknownBuiltin(String),
}

/// Why a robot pose was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// A coordinate is NaN or infinite.
    #[error("pose {0:?} has a non-finite coordinate")]
    NonFinite(Pose),
    /// The heading is outside `[-pi, pi]` (headings are given wrapped, so a
    /// value beyond is a unit or sign mistake, not a pose).
    #[error("pose heading {yaw} is outside [-pi, pi] (radians)", yaw = .0.yaw)]
    HeadingOutOfRange(Pose),
    /// The robot origin would leave the allowed area.
    #[error("pose ({x:.3}, {y:.3}) is outside the robot area x in [{x0}, {x1}], y in [{y0}, {y1}]", x = .pose.x, y = .pose.y, x0 = .area[0], x1 = .area[1], y0 = .area[2], y1 = .area[3])]
    OutsideArea {
        /// The refused pose.
        pose: Pose,
        /// The area as `[x_min, x_max, y_min, y_max]`.
        area: [f64; 4],
    },
    /// The robot footprint would overlap an object.
    #[error("pose ({x:.3}, {y:.3}, yaw {yaw:.3}) overlaps object `{object}`", x = .pose.x, y = .pose.y, yaw = .pose.yaw)]
    Collision {
        /// The refused pose.
        pose: Pose,
        /// Name of the object hit.
        object: String,
    },
}

/// Errors of the environment API (`reset`, `step`, construction).
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// A world could not be loaded.
    #[error(transparent)]
    World(#[from] WorldError),
    /// A pose was refused.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// An action was malformed (non-finite, wrong length, wrong mode).
    #[error("invalid action: {0}")]
    Action(String),
    /// A configuration value is out of range.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// `step` was called before `reset`, or after the episode ended.
    #[error("{0}")]
    State(String),
    /// No free pose could be sampled (the area is filled by objects).
    #[error("could not sample a free pose in {tries} tries: is the area filled by objects?")]
    NoFreePose {
        /// How many samples were rejected.
        tries: usize,
    },
}
