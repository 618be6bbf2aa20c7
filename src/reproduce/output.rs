//! CSV files of every run and step, and the figures of each experiment.

use std::path::Path;

use aifnav_env::Area;
use anyhow::{Context, Result};
use serde::Serialize;

use super::context_switch::ContextSwitchResult;
use super::localization::LocalizationResult;
use super::navigation::NavigationResult;
use crate::report::plots;

fn write_rows<T: Serialize>(path: &Path, rows: impl IntoIterator<Item = T>) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| path.display().to_string())?;
    for r in rows {
        w.serialize(r)?;
    }
    w.flush().with_context(|| path.display().to_string())?;
    Ok(())
}

#[derive(Serialize)]
struct LocalizationRow {
    run: usize,
    step: usize,
    truth_x: f64,
    truth_y: f64,
    belief_x: f64,
    belief_y: f64,
    error_m: f64,
}

/// `<stem>.csv` with one row per run and step, and figs. 6-9 as
/// `<stem>_{error,scatter,x,y}.png`.
pub fn localization(
    dir: &Path,
    stem: &str,
    title: &str,
    area: &Area,
    r: &LocalizationResult,
) -> Result<()> {
    write_rows(
        &dir.join(format!("{stem}.csv")),
        r.beliefs.iter().enumerate().flat_map(|(run, b)| {
            b.iter().enumerate().map(move |(step, p)| LocalizationRow {
                run,
                step,
                truth_x: r.truth[run][0],
                truth_y: r.truth[run][1],
                belief_x: p[0],
                belief_y: p[1],
                error_m: r.errors[run][step],
            })
        }),
    )?;
    start_end_figures(dir, stem, title, area, &r.errors, &r.beliefs, "belief")
}

#[derive(Serialize)]
struct NavigationRow {
    run: usize,
    step: usize,
    goal_x: f64,
    goal_y: f64,
    x: f64,
    y: f64,
    belief_x: f64,
    belief_y: f64,
    error_m: f64,
}

/// `<stem>.csv` and figs. 10-13 for a navigation experiment.
pub fn navigation(
    dir: &Path,
    stem: &str,
    title: &str,
    area: &Area,
    r: &NavigationResult,
) -> Result<()> {
    write_rows(
        &dir.join(format!("{stem}.csv")),
        r.positions.iter().enumerate().flat_map(|(run, ps)| {
            ps.iter().enumerate().map(move |(step, p)| NavigationRow {
                run,
                step,
                goal_x: r.goal[run][0],
                goal_y: r.goal[run][1],
                x: p[0],
                y: p[1],
                belief_x: r.beliefs[run][step][0],
                belief_y: r.beliefs[run][step][1],
                error_m: r.errors[run][step],
            })
        }),
    )?;
    start_end_figures(dir, stem, title, area, &r.errors, &r.positions, "position")
}

/// Start-vs-end error (figs. 7/11) and the x and y start-vs-end coordinate
/// plots coloured by final error (8-9/12-13). The error per step (figs.
/// 6/10) combines both lims: [`error_per_step`].
fn start_end_figures(
    dir: &Path,
    stem: &str,
    title: &str,
    area: &Area,
    errors: &[Vec<f64>],
    track: &[Vec<[f64; 2]>],
    what: &str,
) -> Result<()> {
    let first: Vec<f64> = errors.iter().map(|e| e[0]).collect();
    let last: Vec<f64> = errors
        .iter()
        .map(|e| *e.last().unwrap_or(&f64::NAN))
        .collect();
    plots::start_vs_end(
        &dir.join(format!("{stem}_scatter.png")),
        &format!("{title}: error at start vs end"),
        &first,
        &last,
    )?;
    for (axis, i, range) in [("x", 0, area.x), ("y", 1, area.y)] {
        let s: Vec<f64> = track.iter().map(|t| t[0][i]).collect();
        let e: Vec<f64> = track.iter().map(|t| t[t.len() - 1][i]).collect();
        plots::coordinate_start_end(
            &dir.join(format!("{stem}_{axis}.png")),
            &format!("{title}: {what} {axis}, start vs end"),
            axis,
            (range[0], range[1]),
            &s,
            &e,
            &last,
        )?;
    }
    Ok(())
}

/// Figs. 6/10: error per step, mean +- 1 SD, one band per labelled series
/// of runs whose entry 0 is the start.
pub fn error_per_step(
    dir: &Path,
    stem: &str,
    title: &str,
    series: &[(&str, &[Vec<f64>])],
) -> Result<()> {
    let from_start: Vec<(&str, &[Vec<f64>], usize)> =
        series.iter().map(|(l, r)| (*l, *r, 0)).collect();
    plots::error_per_step(
        &dir.join(format!("{stem}_error.png")),
        &format!("{title}: error per step"),
        "error (m)",
        &from_start,
    )
}

#[derive(Serialize)]
struct ContextRow {
    step: usize,
    label: usize,
    active: usize,
    ratio_0: f64,
    ratio_1: f64,
}

/// `context_switch.csv` and fig. 14.
pub fn context_switch(dir: &Path, r: &ContextSwitchResult, class_names: &[&str]) -> Result<()> {
    write_rows(
        &dir.join("context_switch.csv"),
        (0..r.labels.len()).map(|t| ContextRow {
            step: t + 1,
            label: r.labels[t],
            active: r.active[t],
            ratio_0: r.ratios[t].first().copied().unwrap_or(0.0),
            ratio_1: r.ratios[t].get(1).copied().unwrap_or(0.0),
        }),
    )?;
    plots::memory_ratio(
        &dir.join("context_switch.png"),
        &format!(
            "class shares in the memory (n = {}); turned after step {}",
            r.spec.config.memory, r.spec.turn_step
        ),
        class_names,
        &r.ratios,
        r.switch_step,
    )
}
