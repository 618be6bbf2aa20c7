//! The check of a world's sampled views before its decoder trains: a world
//! whose frames mostly show nothing of it (floor and sky only) is refused,
//! one with a few such frames trains with a warning. `aifnav train` and the
//! Python `train_decoder` (one Ray task per world) both run it, so neither
//! writes a silently bad bank.

use crate::dataset::{Dataset, EnvSource, FrameSource};
use crate::error::{AgentError, Result};

/// Frames of a dataset checked for views that show nothing of the world.
pub const VIEWS_CHECKED: usize = 400;

/// Above this share of empty views a world is refused: most of its poses
/// look alike, so its decoder could not localize there.
pub const MAX_EMPTY_VIEW_SHARE: f64 = 0.5;

/// Above this share of empty views training goes on with a warning.
pub const WARN_EMPTY_VIEW_SHARE: f64 = 0.1;

/// Refuses `src`'s world when more than [`MAX_EMPTY_VIEW_SHARE`] of `ds`'s
/// frames (sampled from `src`) are empty views, naming the cause; returns
/// the warning to show above [`WARN_EMPTY_VIEW_SHARE`], else `None`.
pub fn check_views(src: &EnvSource, ds: &Dataset) -> Result<Option<String>> {
    let views = src.empty_view_share(ds, VIEWS_CHECKED)?;
    let what = format!(
        "world `{}`: {} of {} sampled views ({:.0}%) show nothing of the world (floor and sky only)",
        src.name(),
        views.empty,
        views.checked,
        100.0 * views.share()
    );
    if views.share() > MAX_EMPTY_VIEW_SHARE {
        return Err(AgentError::Invalid(format!(
            "{what}: a decoder cannot tell those poses apart; put objects in view of the area \
             (the camera faces the world's start_yaw) or shrink the area"
        )));
    }
    Ok((views.share() > WARN_EMPTY_VIEW_SHARE)
        .then(|| format!("{what}; the bank will be uncertain at those poses")))
}
