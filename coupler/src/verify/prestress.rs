//! The prestress from the fluid (paper §2.3.1), computed inside the run (`[prestress]`, the
//! path of `valsalva prestress CASE --from-fluid` and of the paper's setup) on a steady flow through the elastic tube (`cases/verify/prestressed-tube.toml`) and, in the full
//! check, through the M0 aortic root under the peak systolic load
//! (`cases/fsi/aortic-root-m0.toml`), then the coupled fluid–artery run of the same case with
//! and without S₀.
//!
//! The imaged configuration is the loaded one: with S₀ in balance with the lumen traction of
//! the rigid-wall flow (eq. 6), the coupled run under the same loads must settle where it
//! started. The row asserts the criterion, the prestressed wall's largest
//! displacement at the end of the run below 1e-2 of the unprestressed wall's, with its
//! regression guard; both maxima are reported.

use super::{Row, Setup, ok, series};
use crate::case::{Case, PrestressSpec};
use crate::output::Summary;
use crate::prestress::read_traction;

const CASE: &str = "prestressed-tube";

/// The last step's largest wall displacement of a run.
fn last_max(sum: &Summary) -> Result<f64, String> {
    series(sum, "artery.artery_max_displacement")?
        .last()
        .copied()
        .ok_or_else(|| "no steps".to_string())
}

/// `fsi-prestress`: the tube (quick: 20 steps); the full check adds the M0 aortic root
/// (`cases/fsi/aortic-root-m0.toml`, about 45 min).
pub(super) fn check(quick: bool, s: &Setup) -> Result<Vec<Row>, String> {
    let mut tube: Case = s.load(CASE)?;
    if quick {
        // 20 steps (0.1 s): three of the flow's time constants.
        tube.time.steps = Some(20);
    }
    // Reached: 1.3e-5 (30 steps), 7.6e-5 (20 steps, quick).
    let mut rows = pair(&tube, CASE, 1e-4, if quick { 2e-4 } else { 4e-5 }, s)?;
    if !quick {
        let path = s.cases.join("../fsi/aortic-root-m0.toml");
        let root = Case::load(&path).map_err(|e| e.to_string())?;
        // Reached: 2.5e-3 after 20 steps (the flow still settling), S₀ to 1e-3.
        rows.extend(pair(&root, "aortic-root-m0", 1e-3, 7.5e-3, s)?);
    }
    Ok(rows)
}

/// The coupled runs without S₀ and with it computed inside the run (`[prestress]`: the
/// rigid-wall flow of the case itself, S₀ to `tolerance`), as `valsalva run` does: the rows.
fn pair(base: &Case, tag: &str, tolerance: f64, guard: f64, s: &Setup) -> Result<Vec<Row>, String> {
    let plain = ok(s.run(base, &format!("{tag}-unprestressed")))?;
    let mut pre = base.clone();
    pre.prestress = Some(PrestressSpec {
        case: None,
        artery: None,
        tolerance,
        max_iterations: 60,
    });
    let pre_tag = format!("{tag}-prestressed");
    let prestressed = ok(s.run(&pre, &pre_tag))?;
    let traction = s
        .out
        .join(&pre_tag)
        .join(crate::prestress::DIR)
        .join("s0-lumen_force.h5");
    let (nodes, resultant) = read_traction(&traction).map_err(|e| e.to_string())?;
    let (d0, d1) = (last_max(&plain)?, last_max(&prestressed)?);
    let steps = plain.steps;
    Ok(vec![
        Row::new(
            tag,
            format!(
                "after {steps} steps: largest wall displacement with S₀ from the rigid-wall \
                 flow / without (both coupled under the same flow)"
            ),
            d1 / d0,
            0.0,
            1e-2,
        )
        .guard(guard),
        Row::reported(
            tag,
            format!("unprestressed wall: largest displacement after {steps} steps, cm"),
            d0,
            0.0,
        ),
        Row::reported(
            tag,
            format!("prestressed wall: largest displacement after {steps} steps, cm"),
            d1,
            0.0,
        ),
        Row::reported(
            tag,
            format!(
                "rigid-wall flow: axial resultant of the lumen traction on {} nodes, dyn",
                nodes
            ),
            resultant[2],
            0.0,
        ),
        Row::reported(
            tag,
            "prestressed run: IQN-ILS coupling iterations per window at 1e-6 (against the \
             unprestressed run's)",
            prestressed.mean_iterations,
            plain.mean_iterations,
        ),
    ])
}
