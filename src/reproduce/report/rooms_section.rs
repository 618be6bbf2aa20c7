//! The rooms' report (`templates/rooms_report.md`): the 3-DoF targets table
//! of every room.

use anyhow::Result;
use serde::Serialize;

use super::formatting::pct;
use super::{ModelRow, TimingRow, model_rows, template, timing_rows};
use crate::reproduce::rooms::RoomsReport;
use crate::reproduce::stats::median;

/// One room's column of the targets table.
#[derive(Serialize)]
struct RoomColumn {
    world: String,
    runs: usize,
    within_tight: String,
    median_position: String,
    median_heading: String,
    median_steps: String,
    coverage: String,
    coverage_frames: usize,
    inflation: String,
    navigation_runs: usize,
    navigation_success: String,
    navigation_steps_median: String,
    cost: String,
}

#[derive(Serialize)]
struct RoomsContext {
    profile: String,
    seed: u64,
    models_dir: String,
    hypotheses: usize,
    localization_steps: usize,
    navigation_steps: usize,
    models: Vec<ModelRow>,
    rooms: Vec<RoomColumn>,
    timings: Vec<TimingRow>,
}

/// The markdown of the rooms' `report.md` (an error only when the template
/// does not fit its context: a bug).
pub fn render_rooms(r: &RoomsReport) -> Result<String> {
    let rooms = r
        .rooms
        .iter()
        .map(|room| {
            let s = room.summary();
            let nav_steps: Vec<f64> = room.navigation.iter().map(|n| n.steps as f64).collect();
            RoomColumn {
                world: room.world.clone(),
                runs: s.runs,
                within_tight: pct(s.within_tight),
                median_position: format!("{:.3}", s.median_position_m),
                median_heading: format!("{:.2}", s.median_heading_deg),
                median_steps: s.median_steps.map_or("-".into(), |m| format!("{m:.0}")),
                coverage: pct(s.coverage_95),
                coverage_frames: r.spec.coverage_frames,
                inflation: format!("{:.2}", room.inflation),
                navigation_runs: s.navigation_runs,
                navigation_success: pct(s.navigation_success),
                navigation_steps_median: if nav_steps.is_empty() {
                    "-".into()
                } else {
                    format!("{:.0}", median(&nav_steps))
                },
                cost: room.one_core.as_ref().map_or("-".into(), |c| {
                    format!("{:.2} ms (K = {})", c.ms_per_hypothesis_step, c.hypotheses)
                }),
            }
        })
        .collect();
    template::render(
        "rooms_report.md",
        &RoomsContext {
            profile: r.profile.to_string(),
            seed: r.seed,
            models_dir: r.models_dir.clone(),
            hypotheses: r.spec.hypotheses,
            localization_steps: r.spec.localization_steps,
            navigation_steps: r.spec.navigation_steps,
            models: model_rows(&r.trained),
            rooms,
            timings: timing_rows(&r.timings),
        },
    )
}
