//! The prestress from the fluid (paper §2.3.1): `valsalva prestress CASE --from-fluid` on a
//! steady flow through the elastic tube (`cases/verify/prestressed-tube.toml`) and, in the full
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
use crate::case::Case;
use crate::check::{find_participant, participant_tool};
use crate::output::Summary;
use crate::prestress::rigid_wall_traction;
use crate::supervisor::ProcessLauncher;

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

/// The rigid-wall flow, S₀ to `tolerance`, and the coupled runs with and without it: the rows.
fn pair(base: &Case, tag: &str, tolerance: f64, guard: f64, s: &Setup) -> Result<Vec<Row>, String> {
    let mut base = base.clone();
    let artery = find_participant(&base, "artery", None).map_err(|e| e.to_string())?;
    let mut launcher = ProcessLauncher::new(s.bin_dir.clone(), protocol::ipc::default_root());
    launcher.participant_timeout = 600.0;
    let dir = s.out.join(format!("{tag}-prestress"));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    if base.design.is_some() {
        base.build_design(&dir.join("design"))
            .map_err(|e| e.to_string())?;
    }
    let traction = dir.join("lumen_force.h5");
    let flow = rigid_wall_traction(
        &base,
        artery,
        &dir.join("rigid-flow"),
        &traction,
        &mut launcher,
        false,
    )
    .map_err(|e| format!("the rigid-wall flow: {e}"))?;
    let s0 = dir.join("prestress.h5");
    let args: Vec<String> = [
        "prestress",
        "--traction",
        &traction.display().to_string(),
        "--out",
        &s0.display().to_string(),
        "--tolerance",
        &tolerance.to_string(),
        "--max-iterations",
        "60",
    ]
    .iter()
    .map(|a| (*a).to_string())
    .collect();
    let status = participant_tool(&base, &launcher, artery, &args).map_err(|e| e.to_string())?;
    if !status.success() {
        return Err(format!("artery-proc prestress failed ({status})"));
    }
    let plain = ok(s.run(&base, &format!("{tag}-unprestressed")))?;
    let mut pre = base.clone();
    pre.participant[artery].params.insert(
        "prestress".into(),
        toml::Value::String(s0.display().to_string()),
    );
    let prestressed = ok(s.run(&pre, &format!("{tag}-prestressed")))?;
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
                flow.nodes
            ),
            flow.resultant[2],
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
