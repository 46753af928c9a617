//! The coupled valve step (`valsalva bench valve-step`): the closing valve in the rigid M0
//! root (`cases/immersed/closing-valve-m0.toml`, fluid and valve as two processes under the
//! coupler) with the paper's leaflet mesh (`leaflet_elements = [21, 29]`, 3 × 609 cubic
//! elements with the extension, 33,120 immersed quadrature points), run as a user runs it for
//! a few steps.
//!
//! Reported: seconds and block passes per step, the fluid's assembly, linear solves and point
//! location per step, and where the run's wall time went (fluid, valve, coupler compute,
//! exchange, the coupler waiting on the participants, start-up), against the targets of
//! issue 18: at most 30 s per step on this 2-core machine, coupler and exchange under 1 %.
//! A missed target is printed as missed; the benchmark itself fails only if the run does.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::Serialize;

use crate::case::Case;
use crate::output::Summary;
use crate::verify::Setup;

/// Seconds per step the issue asks for.
pub const TARGET_STEP_SECONDS: f64 = 30.0;
/// Largest share of the wall time for the coupler's compute and all exchange.
pub const TARGET_COUPLER_SHARE: f64 = 0.01;
/// The paper's leaflet mesh (cubic elements per leaflet with its extension: 21 × 29 = 609).
pub const PAPER_LEAFLET_ELEMENTS: [usize; 2] = [21, 29];

/// One step of the run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StepRow {
    /// Step index.
    pub step: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Block (coupling) passes.
    pub passes: u32,
    /// The fluid's assembly, s.
    pub fluid_assembly: f64,
    /// The fluid's linear solves, s.
    pub fluid_linear: f64,
    /// The fluid's location of the immersed points and their basis rows, s.
    pub fluid_locate: f64,
    /// The fluid's Newton corrections in the window.
    pub fluid_newton: f64,
}

/// Where the wall time went, as shares of it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Split {
    /// Each participant's physics (name, share).
    pub solve: Vec<(String, f64)>,
    /// The coupler's acceleration, convergence tests, multiplier update and output.
    pub coupler: f64,
    /// Writing and reading fields and messages, the coupler's and every participant's.
    pub exchange: f64,
    /// The coupler blocked on the participants, less their physics (start-up, scheduling).
    pub waiting: f64,
    /// Before the first step: design, start-up, initialization.
    pub startup: f64,
}

/// The benchmark's result.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Report {
    /// The case file.
    pub case: String,
    /// Leaflet elements per direction.
    pub leaflet_elements: [usize; 2],
    /// Per step.
    pub steps: Vec<StepRow>,
    /// Mean seconds per step.
    pub seconds_per_step: f64,
    /// Mean passes per step.
    pub passes_per_step: f64,
    /// The run's wall time, s.
    pub wall_time: f64,
    /// Shares of the wall time.
    pub split: Split,
    /// `seconds_per_step ≤ TARGET_STEP_SECONDS`.
    pub step_target_met: bool,
    /// `coupler + exchange < TARGET_COUPLER_SHARE`.
    pub coupler_target_met: bool,
}

fn series_at(sum: &Summary, key: &str, i: usize) -> f64 {
    sum.series
        .get(key)
        .and_then(|v| v.get(i))
        .copied()
        .unwrap_or(f64::NAN)
}

/// The report of a finished run's summary.
pub fn report(case: &str, leaflet_elements: [usize; 2], sum: &Summary) -> Report {
    let steps: Vec<StepRow> = sum
        .step_records
        .iter()
        .enumerate()
        .map(|(i, r)| StepRow {
            step: r.step,
            seconds: r.seconds,
            passes: r.iterations,
            fluid_assembly: series_at(sum, "fluid.fluid_assembly_seconds", i),
            fluid_linear: series_at(sum, "fluid.fluid_linear_seconds", i),
            fluid_locate: series_at(sum, "fluid.fluid_locate_seconds", i),
            fluid_newton: series_at(sum, "fluid.fluid_newton_per_window", i),
        })
        .collect();
    let n = steps.len().max(1) as f64;
    let stepping: f64 = steps.iter().map(|s| s.seconds).sum();
    let wall = sum.wall_time.max(f64::MIN_POSITIVE);
    let solve: Vec<(String, f64)> = sum
        .participants
        .iter()
        .map(|(name, p)| (name.clone(), p.timings.solve / wall))
        .collect();
    let physics: f64 = sum.participants.values().map(|p| p.timings.solve).sum();
    let exchange = sum.coupler.exchange
        + sum
            .participants
            .values()
            .map(|p| p.timings.exchange)
            .sum::<f64>();
    let coupler = sum.coupler.compute + sum.coupler.output;
    let split = Split {
        solve,
        coupler: coupler / wall,
        exchange: exchange / wall,
        waiting: (sum.coupler.waiting - physics).max(0.0) / wall,
        startup: (sum.wall_time - stepping).max(0.0) / wall,
    };
    let seconds_per_step = stepping / n;
    Report {
        case: case.into(),
        leaflet_elements,
        seconds_per_step,
        passes_per_step: steps.iter().map(|s| f64::from(s.passes)).sum::<f64>() / n,
        wall_time: sum.wall_time,
        step_target_met: seconds_per_step <= TARGET_STEP_SECONDS,
        coupler_target_met: split.coupler + split.exchange < TARGET_COUPLER_SHARE,
        split,
        steps,
    }
}

fn met(ok: bool) -> &'static str {
    if ok { "met" } else { "MISSED" }
}

fn print(r: &Report) {
    println!(
        "coupled valve step: {} with {} × {} cubic elements per leaflet, {} steps",
        r.case,
        r.leaflet_elements[0],
        r.leaflet_elements[1],
        r.steps.len()
    );
    println!(
        "{:>5} {:>9} {:>7} {:>15} {:>13} {:>12} {:>7}",
        "step", "seconds", "passes", "fluid assembly", "fluid linear", "fluid locate", "Newton"
    );
    for s in &r.steps {
        println!(
            "{:>5} {:>9.2} {:>7} {:>15.2} {:>13.2} {:>12.3} {:>7}",
            s.step,
            s.seconds,
            s.passes,
            s.fluid_assembly,
            s.fluid_linear,
            s.fluid_locate,
            s.fluid_newton
        );
    }
    let pct = |x: f64| 100.0 * x;
    let solve: Vec<String> = r
        .split
        .solve
        .iter()
        .map(|(n, s)| format!("{n} {:.1} %", pct(*s)))
        .collect();
    println!(
        "wall time {:.1} s: {}, coupler {:.3} %, exchange {:.3} %, waiting {:.2} %, start-up {:.1} %",
        r.wall_time,
        solve.join(", "),
        pct(r.split.coupler),
        pct(r.split.exchange),
        pct(r.split.waiting),
        pct(r.split.startup)
    );
    println!(
        "seconds per step {:.2} (target ≤ {TARGET_STEP_SECONDS}: {}); passes per step {:.2}",
        r.seconds_per_step,
        met(r.step_target_met),
        r.passes_per_step
    );
    println!(
        "coupler + exchange {:.3} % of the wall time (target < {} %: {})",
        pct(r.split.coupler + r.split.exchange),
        pct(TARGET_COUPLER_SHARE),
        met(r.coupler_target_met)
    );
}

/// The closing case next to `cases/verify`.
fn default_case() -> PathBuf {
    crate::verify::default_cases().join("../immersed/closing-valve-m0.toml")
}

/// `valsalva bench valve-step`: runs `case` (default: the closing valve) for `steps` steps
/// (default 3) into `out`, with the paper's leaflet mesh unless `case_mesh`.
pub fn main(
    json: bool,
    case: Option<&Path>,
    steps: Option<u64>,
    out: &Path,
    case_mesh: bool,
) -> ExitCode {
    let path = case.map_or_else(default_case, Path::to_path_buf);
    let mut c = match Case::load(&path) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("valsalva bench valve-step: {e}");
            return ExitCode::FAILURE;
        }
    };
    c.time.steps = Some(steps.unwrap_or(3));
    let Some(design) = c.design.as_mut() else {
        eprintln!(
            "valsalva bench valve-step: {} has no [design] (the leaflet mesh is set there)",
            path.display()
        );
        return ExitCode::FAILURE;
    };
    if !case_mesh {
        design.leaflet_elements = PAPER_LEAFLET_ELEMENTS;
    }
    let elements = design.leaflet_elements;
    let setup = Setup {
        cases: crate::verify::default_cases(),
        out: out.into(),
        bin_dir: None,
        resume: false,
    };
    match setup.run(&c, "valve-step") {
        Ok(sum) => {
            let r = report(&path.display().to_string(), elements, &sum);
            if json {
                println!("{}", serde_json::to_string_pretty(&r).unwrap_or_default());
            } else {
                print(&r);
            }
            ExitCode::SUCCESS
        }
        Err((e, _)) => {
            eprintln!("valsalva bench valve-step: the run failed: {e}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::{ParticipantSummary, StepRecord};
    use protocol::message::Timings;

    /// The shares of a summary whose times are known add up: physics + coupler + exchange +
    /// waiting over the steps, and start-up before them.
    #[test]
    fn the_split_accounts_for_the_wall_time() {
        let mut sum = Summary {
            wall_time: 100.0,
            ..Default::default()
        };
        for (k, s) in [(0u64, 30.0), (1, 28.0), (2, 32.0)] {
            sum.step_records.push(StepRecord {
                step: k,
                iterations: 4 + k as u32,
                seconds: s,
                ..Default::default()
            });
        }
        for (name, solve, exchange) in [("fluid", 70.0, 0.2), ("valve", 15.0, 0.1)] {
            sum.participants.insert(
                name.into(),
                ParticipantSummary {
                    timings: Timings {
                        solve,
                        exchange,
                        waiting: 0.0,
                    },
                    ..Default::default()
                },
            );
        }
        sum.coupler.compute = 0.6;
        sum.coupler.exchange = 0.2;
        sum.coupler.waiting = 88.0;
        sum.series
            .insert("fluid.fluid_assembly_seconds".into(), vec![10.0, 9.0, 11.0]);
        let r = report("case", [21, 29], &sum);
        assert_eq!(r.seconds_per_step, 30.0);
        assert_eq!(r.passes_per_step, 5.0);
        assert!(r.step_target_met);
        assert_eq!(r.steps[2].fluid_assembly, 11.0);
        assert!(r.steps[2].fluid_linear.is_nan());
        let s = &r.split;
        assert!((s.startup - 0.10).abs() < 1e-12);
        assert!((s.exchange - 0.005).abs() < 1e-12);
        assert!((s.coupler - 0.006).abs() < 1e-12);
        assert!((s.waiting - 0.03).abs() < 1e-12);
        assert!(!r.coupler_target_met, "1.1 % is not under 1 %");
        let physics: f64 = s.solve.iter().map(|(_, x)| x).sum();
        assert!((physics + s.coupler + s.exchange + s.waiting + s.startup - 1.0).abs() < 0.03);
    }
}
