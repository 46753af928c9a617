//! The valve over a cardiac cycle, the README's main job: `cases/valve/demo.toml` (the design
//! x* in the rigid default root, the LV waveform at the inlet, −(p0 + RQ)n at the outlet,
//! fluid and leaflets as processes) run as a user runs it, and judged by issue 19's criteria
//! for the demo: the valve opens before 0.2 s, its Gorlin EOA at peak systole is in the
//! physiological range 3.0–4.5 cm², it closes by about 0.4 s (forward flow under a tenth of
//! its peak by 0.42 s), and every leaflet is in contact at every step of diastole
//! (0.40–0.86 s); the lumen's mass balance holds at every step. The EOA and the largest CA
//! over diastole are reported next to the paper's x* (3.92 and 4.54 cm², deforming wall, M1),
//! the forward and regurgitant volumes and the cost per step beside them. The quick version
//! runs the first three steps (the valve starting to open) and asserts the mass balance and the
//! passes.

use super::{Row, Setup, ok, series};
use crate::case::Case;
use crate::cycle::CycleFigures;
use crate::output::Summary;

const CASE: &str = "valve-cycle";

/// The paper's x* (deforming wall, M1/SM1): EOA and CA, cm².
const PAPER_EOA: f64 = 3.92;
const PAPER_CA: f64 = 4.54;

/// The lumen's mass balance over a rigid-wall run: the largest |inflow + outflow| (outward)
/// over its steps, relative to the largest face flow; and that flow.
pub(super) fn mass_balance(sum: &Summary) -> Result<(f64, f64), String> {
    let (qi, qo) = (
        series(sum, "fluid.inlet_flow_rate")?,
        series(sum, "fluid.outlet_flow_rate")?,
    );
    let scale = qi.iter().chain(qo).fold(0.0_f64, |m, q| m.max(q.abs()));
    let worst = qi
        .iter()
        .zip(qo)
        .fold(0.0_f64, |m, (a, b)| m.max((a + b).abs()));
    Ok((worst / scale.max(f64::MIN_POSITIVE), scale))
}

/// The fraction of the diastole's steps at which some leaflet has no contact.
fn unsealed_fraction(sum: &Summary, case: &Case) -> Result<f64, String> {
    let spec = case.cycle.as_ref().ok_or("the demo case has no [cycle]")?;
    let [d0, d1] = spec.diastole();
    let dt = case.time.dt;
    let leaflets: Vec<&[f64]> = spec
        .ca_leaflets
        .iter()
        .map(|k| series(sum, k))
        .collect::<Result<_, _>>()?;
    let n = leaflets.iter().map(|l| l.len()).min().unwrap_or(0);
    let steps: Vec<usize> = (0..n)
        .filter(|&k| (d0..=d1).contains(&((k + 1) as f64 * dt)))
        .collect();
    if steps.is_empty() {
        return Err(format!("the run did not reach diastole ({d0} s)"));
    }
    let open = steps
        .iter()
        .filter(|&&k| leaflets.iter().any(|l| l[k] <= 0.0))
        .count();
    Ok(open as f64 / steps.len() as f64)
}

/// `valve-cycle`: full, the demo's whole cycle (344 steps, hours on two cores); quick, its
/// first three steps (about a minute).
pub(super) fn check(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let mut case = Case::load(&s.cases.join("../valve/demo.toml")).map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    if quick {
        case.time.steps = Some(3);
        let sum = ok(s.run(&case, "valve-cycle-quick"))?;
        // Reached: balance 1.7e-6 (the coarse lumen's; M0's opening case 7.4e-8), 3 passes
        // per step (3, 3, 3; 9, 7, 5 before the band of scaled τ_M and the absolute measure).
        let (balance, scale) = mass_balance(&sum)?;
        rows.push(
            Row::new(
                CASE,
                format!(
                    "3 steps: inflow + outflow (outward) at every step / the largest ({scale:.3} \
                     cm³/s)"
                ),
                balance,
                0.0,
                1e-5,
            )
            .guard(5e-6),
        );
        rows.push(Row::at_most(
            CASE,
            "3 steps: coupling passes per step (IQN-ILS on the leaflets' qp_velocity)",
            sum.mean_iterations,
            5.0,
        ));
        let f = sum.cycle.clone().unwrap_or_default();
        rows.push(Row::reported(
            CASE,
            "3 steps: forward volume so far, mL",
            f.forward_volume,
            0.0,
        ));
        return Ok(rows);
    }
    let sum = ok(s.run(&case, "valve-cycle"))?;
    let f: CycleFigures = sum.cycle.clone().ok_or("the run has no cycle figures")?;
    let (balance, scale) = mass_balance(&sum)?;
    let nan = f64::NAN;
    rows.push(Row::new(
        CASE,
        format!("inflow + outflow (outward) at every step / the largest ({scale:.1} cm³/s)"),
        balance,
        0.0,
        1e-5,
    ));
    rows.push(Row::at_most(
        CASE,
        "opening time (forward flow past a tenth of its peak), s",
        f.t_open.unwrap_or(nan),
        0.2,
    ));
    rows.push(Row::new(
        CASE,
        "Gorlin EOA at peak systole in the physiological range 3.0–4.5 cm²",
        f.eoa_peak_systole.unwrap_or(nan),
        3.75,
        0.2,
    ));
    rows.push(Row::at_most(
        CASE,
        "closing time (forward flow back under a tenth of its peak), s (by about 0.4)",
        f.t_close.unwrap_or(nan),
        0.42,
    ));
    rows.push(Row::at_most(
        CASE,
        "diastole (0.40–0.86 s): fraction of its steps with a leaflet out of contact",
        unsealed_fraction(&sum, &case)?,
        0.0,
    ));
    for (what, v, r) in [
        (
            "Gorlin EOA at peak systole, cm² (the paper's x*, deforming wall, M1)",
            f.eoa_peak_systole.unwrap_or(nan),
            PAPER_EOA,
        ),
        (
            "largest CA over diastole, cm² (the paper's x*)",
            f.ca_max_diastole.unwrap_or(nan),
            PAPER_CA,
        ),
        (
            "largest CA over diastole by pair count, cm² (the paper's x*)",
            f.ca_pairs_max_diastole.unwrap_or(nan),
            PAPER_CA,
        ),
        (
            "the valve's open area at peak systole, cm² (against its Gorlin EOA)",
            f.open_area_peak_systole.unwrap_or(nan),
            f.eoa_peak_systole.unwrap_or(nan),
        ),
        ("forward volume, mL", f.forward_volume, 0.0),
        ("regurgitant volume, mL", f.regurgitant_volume, 0.0),
        (
            "regurgitant fraction (regurgitant / forward volume)",
            f.regurgitant_fraction.unwrap_or(nan),
            0.0,
        ),
        ("coupling passes per step", sum.mean_iterations, 0.0),
        (
            // Each step's own wall time (summary.json's step records, kept across resumes).
            "wall seconds per step",
            sum.step_records.iter().map(|r| r.seconds).sum::<f64>()
                / sum.step_records.len().max(1) as f64,
            0.0,
        ),
    ] {
        rows.push(Row::reported(CASE, what, v, r));
    }
    Ok(rows)
}
