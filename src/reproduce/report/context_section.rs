//! The context section's report (`templates/context_report.md`): targets,
//! the switching benchmark per rule, unknown-world detection, the
//! calibrations and the fig. 14 replica.

use anyhow::Result;
use serde::Serialize;

use super::template;
use crate::reproduce::context_evidence::{ContextEvidenceReport, SwitchingResult, UnknownResult};

#[derive(Serialize)]
struct SwitchRow {
    name: String,
    steps: usize,
    switches: usize,
    lag_median: String,
    lag_p95: String,
    missed: usize,
    spurious: usize,
    spurious_per_10k: String,
    accuracy: String,
    unknown: usize,
    seconds: String,
}

#[derive(Serialize)]
struct UnknownRow {
    world: String,
    rule: String,
    detected: String,
    late: String,
    false_alarms: String,
    recovery: String,
}

#[derive(Serialize)]
struct CalibrationRow {
    world: String,
    variance: String,
    unknown_mse: String,
    inflation: String,
    samples: usize,
}

#[derive(Serialize)]
struct ClassifierRow {
    temperature: String,
    samples: usize,
    accuracy: String,
    nll_raw: String,
    nll: String,
    ece_raw: String,
    ece: String,
}

#[derive(Serialize)]
struct BinRow {
    bin: String,
    n_raw: usize,
    conf_raw: String,
    acc_raw: String,
    n: usize,
    conf: String,
    acc: String,
}

#[derive(Serialize)]
struct ContextReportContext {
    models_dir: String,
    worlds: String,
    seed: u64,
    hazard: f64,
    unknown_z: f64,
    sequences: usize,
    steps: usize,
    unknown_visits: usize,
    calibration_frames: usize,
    both: SwitchRow,
    switching: Vec<SwitchRow>,
    unknown: Vec<UnknownRow>,
    unknown_detected: String,
    unknown_late: String,
    false_unknown: String,
    calibrations: Vec<CalibrationRow>,
    classifier: ClassifierRow,
    reliability: Vec<BinRow>,
    fig14_turn: usize,
    fig14_vote: String,
    fig14_filter: String,
    fig14_unknown: String,
    seconds: String,
}

/// A share with two decimals (the targets are fractions of a percent).
fn fine(x: f64) -> String {
    format!("{:.2}%", 100.0 * x)
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

fn switch_row(r: &SwitchingResult) -> SwitchRow {
    let q = |q: f64| r.lag_quantile(q).map_or("-".into(), |l| l.to_string());
    SwitchRow {
        name: r.rule.name().into(),
        steps: r.steps,
        switches: r.switches,
        lag_median: q(0.5),
        lag_p95: q(0.95),
        missed: r.missed,
        spurious: r.spurious,
        spurious_per_10k: format!("{:.1}", 1e4 * ratio(r.spurious, r.steps)),
        accuracy: fine(ratio(r.correct_steps, r.steps)),
        unknown: r.unknown_steps,
        seconds: format!("{:.0}", r.seconds),
    }
}

fn unknown_row(u: &UnknownResult) -> UnknownRow {
    let mut rec = u.recovery.clone();
    rec.sort_unstable();
    UnknownRow {
        world: u.world.clone(),
        rule: u.rule.name().into(),
        detected: format!(
            "{} ({} / {})",
            fine(ratio(u.detected_within_3, u.visits)),
            u.detected_within_3,
            u.visits
        ),
        late: format!(
            "{} ({} / {})",
            fine(ratio(u.late_flagged, u.late_frames)),
            u.late_flagged,
            u.late_frames
        ),
        false_alarms: format!(
            "{} ({} / {})",
            fine(ratio(u.known_flagged, u.known_steps)),
            u.known_flagged,
            u.known_steps
        ),
        recovery: match (rec.get(rec.len() / 2), rec.last()) {
            (Some(m), Some(x)) => format!("{m} / {x}"),
            _ => "-".into(),
        },
    }
}

/// The markdown of the context section's `report.md` (an error only when
/// the template does not fit its context: a bug).
pub fn render_context(r: &ContextEvidenceReport, models_dir: &str) -> Result<String> {
    let both = r
        .switching
        .iter()
        .find(|s| s.rule == crate::reproduce::context_evidence::RuleVariant::Both)
        .map(switch_row)
        .ok_or_else(|| anyhow::anyhow!("no filter run in the switching benchmark"))?;
    let filter_unknown: Vec<&UnknownResult> = r
        .unknown
        .iter()
        .filter(|u| u.rule == crate::reproduce::context_evidence::RuleVariant::Both)
        .collect();
    let sum = |f: fn(&UnknownResult) -> usize| filter_unknown.iter().map(|u| f(u)).sum::<usize>();
    let both_switch = r
        .switching
        .iter()
        .find(|s| s.rule == crate::reproduce::context_evidence::RuleVariant::Both);
    let (fu, ks) = both_switch.map_or((0, 0), |s| (s.unknown_steps, s.steps));
    let false_unknown_n = fu + sum(|u| u.known_flagged);
    let known_n = ks + sum(|u| u.known_steps);
    let e = aifnav_agent::context::EvidenceConfig::default();
    let cals = r
        .calibrations
        .iter()
        .map(|c| {
            let f = c.calibration.fit_mse;
            CalibrationRow {
                world: c.world.clone(),
                variance: f.map_or("-".into(), |f| format!("{:.3e}", f.mean)),
                unknown_mse: f.map_or("-".into(), |f| {
                    format!(
                        "{:.3e}",
                        (f.log_mean + e.unknown_z * f.log_sd).exp().max(f.max)
                    )
                }),
                inflation: format!("{:.1}", c.calibration.inflation),
                samples: f.map_or(0, |f| f.samples),
            }
        })
        .collect();
    let c = &r.classifier;
    let reliability = r.reliability[0]
        .iter()
        .zip(&r.reliability[1])
        .map(|(a, b)| BinRow {
            bin: format!("[{:.1}, {:.1})", a.lo, a.hi),
            n_raw: a.count,
            conf_raw: format!("{:.3}", a.confidence),
            acc_raw: format!("{:.3}", a.accuracy),
            n: b.count,
            conf: format!("{:.3}", b.confidence),
            acc: format!("{:.3}", b.accuracy),
        })
        .collect();
    let step = |s: Option<usize>| s.map_or("- (never)".into(), |s| s.to_string());
    let [vote, filter] = &r.fig14;
    template::render(
        "context_report.md",
        &ContextReportContext {
            models_dir: models_dir.into(),
            worlds: r.worlds.join(", "),
            seed: r.config.seed,
            hazard: e.hazard,
            unknown_z: e.unknown_z,
            sequences: r.config.sequences,
            steps: r.config.steps,
            unknown_visits: r.config.unknown_visits,
            calibration_frames: r.config.calibration_frames,
            both,
            switching: r.switching.iter().map(switch_row).collect(),
            unknown: r.unknown.iter().map(unknown_row).collect(),
            unknown_detected: format!(
                "{} of {} visits",
                fine(ratio(sum(|u| u.detected_within_3), sum(|u| u.visits))),
                sum(|u| u.visits)
            ),
            unknown_late: fine(ratio(sum(|u| u.late_flagged), sum(|u| u.late_frames))),
            false_unknown: format!(
                "{} ({false_unknown_n} of {known_n} steps)",
                fine(ratio(false_unknown_n, known_n))
            ),
            calibrations: cals,
            classifier: ClassifierRow {
                temperature: format!("{:.4}", c.temperature),
                samples: c.samples,
                accuracy: fine(c.accuracy),
                nll_raw: format!("{:.4}", c.nll[0]),
                nll: format!("{:.4}", c.nll[1]),
                ece_raw: format!("{:.4}", c.ece[0]),
                ece: format!("{:.4}", c.ece[1]),
            },
            reliability,
            fig14_turn: vote.spec.turn_step,
            fig14_vote: step(vote.switch_step),
            fig14_filter: step(filter.switch_step),
            fig14_unknown: if filter.unknown_steps.is_empty() {
                String::new()
            } else {
                format!("; it called steps {:?} unknown", filter.unknown_steps)
            },
            seconds: format!("{:.0}", r.seconds),
        },
    )
}
